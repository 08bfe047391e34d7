"""Robots: a Pinocchio model and the limits a scaling run needs.

A :class:`Robot` owns the Pinocchio model of a fixed-base manipulator with
one-degree-of-freedom joints (revolute or prismatic), together with its joint
torque limits [N or N m], velocity limits [m/s or rad/s], position limits
[m or rad] and viscous friction [N s/m or N m s/rad], read from the URDF
(``effort``, ``velocity``, ``lower``/``upper``, ``<dynamics damping>``) and
overridable from YAML. A robot may also carry joint acceleration [m/s^2 or
rad/s^2], jerk [m/s^3 or rad/s^3] and torque-rate [N/s or N m/s] limits,
which URDF cannot express: they come from YAML or from a named limits
profile (``robots/limit_profiles.yaml``, the manufacturers' figures), and
turn on the third-order scaling. Consumers make their own
``pinocchio.Data`` with :meth:`Robot.new_data`.

:func:`load_robot` takes a URDF file, a MuJoCo MJCF file (``.xml`` whose
root is ``<mujoco>``, or ``.mjcf``: :mod:`trajscale._mjcf`), the name of a
URDF in the project's ``robots/`` folder, or an example-robot-data name
(``panda``, ``ur5``, ...). The joints' armature, viscous and Coulomb
friction come from the file and from ``robot.dynamics`` or a profile of
``robots/dynamics_profiles.yaml`` (:mod:`trajscale.dynamics`).
"""

from __future__ import annotations

import difflib
import functools
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from . import _profiles
from ._mjcf import build_mjcf, is_mjcf
from ._packaged import package_registry, packaged_model
from ._resources import robots_dir
from ._robot_checks import (
    HIGHER_ORDER_LIMITS,
    LIMIT_KEYS,  # noqa: F401 (re-exported)
    MAX_JOINTS,  # noqa: F401 (re-exported)
    _check_claim,
    _check_joints,
    _check_limits,
    _check_masses,
    _check_size,
    _per_joint,
)
from ._robot_model import _build_urdf, _lock
from .dynamics import resolve_dynamics
from .exceptions import RobotModelError

__all__ = ["Robot", "available_robots", "limit_profiles", "load_robot"]

#: The limits profiles' file in ``robots/``.
LIMIT_PROFILES = "limit_profiles.yaml"


#: Short names a profile or ``robot.limits`` may use for the URDF limits.
LIMIT_ALIASES = {"torque": "torque_limit", "velocity": "velocity_limit"}


@dataclass(eq=False)
class Robot:
    """A fixed-base manipulator model with its limits.

    Attributes:
        model: Pinocchio model; ``nq == nv == n``, one DoF per joint.
        name: Short name (file stem or example-robot-data name).
        source: Where the model came from (a path or ``example-robot-data:NAME``).
        urdf_path: The URDF file, for replays and validation.
        package_dirs: Folders that resolve ``package://`` mesh URIs.
        torque_limit: ``tau_max`` per joint [N or N m]; ``|tau_i| <= tau_max_i``.
        velocity_limit: ``qdot_max`` per joint [m/s or rad/s].
        position_lower: Lower joint limits [m or rad]; ``-inf`` if none.
        position_upper: Upper joint limits [m or rad]; ``+inf`` if none.
        damping: Viscous friction coefficients [N s/m or N m s/rad].
        joint_names: Names of the ``n`` joints, in model order.
        locked_joints: Joints of the URDF held fixed, with their positions.
        acceleration_limit: ``qddot_max`` per joint [m/s^2 or rad/s^2];
            ``inf`` where none.
        jerk_limit: ``qdddot_max`` per joint [m/s^3 or rad/s^3]; ``inf``
            where none.
        torque_rate_limit: ``taudot_max`` per joint [N/s or N m/s]; ``inf``
            where none.
        armature: Rotor inertia reflected at each joint [kg or kg m^2],
            added to the mass matrix's diagonal (``model.armature``, which
            Pinocchio's CRBA, RNEA and ABA include); default the model's.
        friction: Coulomb friction per joint [N or N m]: a torque
            ``friction_i sign(qdot_i)`` opposing the motion; default the
            model's (``model.friction``).
    """

    model: pin.Model
    name: str
    source: str
    urdf_path: Path | None
    package_dirs: list[str]
    torque_limit: np.ndarray
    velocity_limit: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    damping: np.ndarray
    joint_names: list[str]
    locked_joints: dict[str, float] = field(default_factory=dict)
    acceleration_limit: np.ndarray | None = None
    jerk_limit: np.ndarray | None = None
    torque_rate_limit: np.ndarray | None = None
    armature: np.ndarray | None = None
    friction: np.ndarray | None = None
    default_frame: str | None = None
    #: Frames whose traces replays draw: the tool of each arm.
    tool_frames: list[str] = field(default_factory=list)
    _visual_builder: Callable[[], pin.GeometryModel] | None = field(
        default=None, repr=False
    )
    _visual: pin.GeometryModel | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not self.tool_frames and self.default_frame:
            self.tool_frames = [self.default_frame]
        for attr in HIGHER_ORDER_LIMITS.values():
            if getattr(self, attr) is None:
                setattr(self, attr, np.full(self.model.nv, np.inf))
        # The model carries the armature (Pinocchio's algorithms read it)
        # and the Coulomb friction, as it carries the viscous damping.
        for attr in ("armature", "friction"):
            value = getattr(self, attr)
            if value is None:
                value = getattr(self.model, attr)
            value = np.array(value, dtype=float).reshape(self.model.nv)
            setattr(self, attr, value)
            setattr(self.model, attr, value.copy())

    @property
    def third_order(self) -> bool:
        """Whether a jerk or torque-rate limit is set (third-order scaling)."""
        return bool(
            np.isfinite(self.jerk_limit).any()
            or np.isfinite(self.torque_rate_limit).any()
        )

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.model.nv

    def new_data(self) -> pin.Data:
        """A fresh ``pinocchio.Data`` for this model."""
        return self.model.createData()

    def visual_model(self) -> pin.GeometryModel:
        """The visual geometry matching :attr:`model` (built once, on demand).

        Reads the URDF's meshes; used by replays only.

        Raises:
            RobotModelError: The geometry cannot be built (missing meshes).
        """
        if self._visual is None:
            if self._visual_builder is None:
                self._visual = pin.GeometryModel()
            else:
                try:
                    self._visual = self._visual_builder()
                except (ValueError, RuntimeError, OSError) as exc:
                    raise RobotModelError(
                        f"cannot build the visual geometry of robot "
                        f"'{self.name}': {_loader_message(exc)}",
                        hint="check the mesh files the URDF refers to",
                    ) from exc
        return self._visual

    def frame_id(self, frame: str | None = None) -> int:
        """Index of a frame of the model (default: the robot's tool frame).

        Raises:
            RobotModelError: No such frame, with the closest names.
        """
        frame = frame or self.default_frame
        if frame is None:
            raise RobotModelError(
                f"robot '{self.name}' has no default end-effector frame",
                hint="set robot.end_effector in the config to one of "
                + ", ".join(self.frame_names()[-5:]),
            )
        if not self.model.existFrame(frame):
            close = difflib.get_close_matches(frame, self.frame_names(), n=3)
            raise RobotModelError(
                f"robot '{self.name}' has no frame '{frame}'",
                hint=(f"did you mean {', '.join(close)}?" if close else None)
                or "frames: " + ", ".join(self.frame_names()),
            )
        # A name can be both a joint frame and a body frame: take the body.
        matches = [i for i, f in enumerate(self.model.frames) if f.name == frame]
        bodies = [i for i in matches if self.model.frames[i].type == pin.FrameType.BODY]
        return (bodies or matches)[0]

    def frame_names(self) -> list[str]:
        """Names of the model's frames."""
        return [f.name for f in self.model.frames]

    @property
    def prismatic(self) -> np.ndarray:
        """Per joint, whether it is prismatic (else revolute)."""
        prefix = len("JointModel")
        return np.array(
            [
                self.model.joints[i].shortname()[prefix:].startswith("P")
                for i in range(1, self.model.njoints)
            ]
        )

    def units(self) -> tuple[str, str, str]:
        """Units of joint position, velocity and torque, for display.

        ``("m", "m/s", "N")`` for an all-prismatic robot, ``("rad", "rad/s",
        "N m")`` for an all-revolute one, both joined with ``|`` if mixed.
        """
        linear, angular = ("m", "m/s", "N"), ("rad", "rad/s", "N m")
        if self.prismatic.all():
            return linear
        if not self.prismatic.any():
            return angular
        return tuple(f"{a}|{b}" for a, b in zip(linear, angular, strict=True))


def _loader_message(exc: Exception) -> str:
    """A mesh loader's several-line message as one clause.

    coal's exceptions spell out the C++ file, function and line before the
    message; those lines go, the rest is joined with "; ".
    """
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    kept = [
        ln.removeprefix("message:").strip()
        for ln in lines
        if not ln.startswith(("From file:", "in function:", "at line:"))
    ]
    return "; ".join(kept) or type(exc).__name__


# --------------------------------------------------------------------------
# The registry of example-robot-data arms (data, in robots/).


@functools.cache
def _erd_registry() -> dict[str, dict]:
    path = robots_dir() / "example_robot_data.yaml"
    with open(path) as fh:
        return yaml.safe_load(fh) or {}


def limit_profiles() -> dict[str, str]:
    """Named limits profiles: ``{name: description}``.

    A config uses one as ``robot.limits: NAME``, or ``robot.limits:
    {profile: NAME, ...}`` with overrides.
    """
    return _profiles.descriptions(LIMIT_PROFILES)


def _profile_limits(name: str, robot_name: str, n: int) -> dict:
    """The limits of profile ``name``, checked against the robot."""
    return _profiles.values(LIMIT_PROFILES, "limits", name, robot_name, n)


def available_robots() -> dict[str, str]:
    """Robots loadable by name: ``{name: description}``.

    The URDF files of ``robots/`` and the example-robot-data arms of its
    registry. Other fixed-base example-robot-data names load too.
    """
    out = {
        p.stem: f"built-in URDF {p.name}" for p in sorted(robots_dir().glob("*.urdf"))
    }
    for name, entry in _erd_registry().items():
        out[name] = f"example-robot-data: {entry.get('description', name)}"
    for name, entry in package_registry().items():
        out[name] = f"{entry['package']}: {entry.get('description', name)}"
    return out


def _erd_loader(name: str):
    try:
        from example_robot_data import robots_loader
    except ImportError as exc:  # pragma: no cover - a runtime dependency
        raise RobotModelError(
            f"robot '{name}' needs example-robot-data, which is not installed",
            key="robot.urdf",
            hint="pip install example-robot-data-loaders",
        ) from exc
    return robots_loader.ROBOTS.get(name), robots_loader


def _erd_urdf(name: str) -> tuple[Path, list[str]] | None:
    """URDF path and package dirs of an example-robot-data robot, if any.

    The registry's ``loader`` (a loader class of example-robot-data) is used
    where it names one: example-robot-data's own entry for the name may load
    another robot (its ``ur3`` is the UR5).
    """
    loader, robots_loader = _erd_loader(name)
    cls = (_erd_registry().get(name) or {}).get("loader")
    if cls is not None:
        loader = getattr(robots_loader, str(cls), None)
        if loader is None:  # pragma: no cover - the registry is tested
            raise RobotModelError(
                f"example-robot-data has no loader '{cls}' for robot '{name}'",
                key="robot.urdf",
                hint="update example-robot-data-loaders",
            )
    if loader is None:
        return None
    fixed = bool((_erd_registry().get(name) or {}).get("fixed_base"))
    if not loader.urdf_filename or (loader.free_flyer and not fixed):
        raise RobotModelError(
            f"example-robot-data robot '{name}' is not a fixed-base URDF arm",
            key="robot.urdf",
            hint="trajscale scales paths of fixed-base manipulators",
        )
    rel = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    model_path = loader.model_path or robots_loader.getModelPath(rel)
    return Path(model_path, rel), [os.path.normpath(os.path.join(model_path, "../.."))]


def _unknown_robot(spec: str) -> RobotModelError:
    names = list(available_robots())
    try:
        _, robots_loader = _erd_loader(spec)
        names += list(robots_loader.ROBOTS)
    except RobotModelError:
        pass
    close = difflib.get_close_matches(spec, list(dict.fromkeys(names)), n=3)
    return RobotModelError(
        f"unknown robot '{spec}': not a file, not a URDF in robots/, "
        "not an example-robot-data name",
        key="robot.urdf",
        hint=(f"did you mean {', '.join(close)}?" if close else "")
        + " built-in: "
        + ", ".join(available_robots()),
    )


# --------------------------------------------------------------------------
# Loading


def load_robot(
    spec: str | os.PathLike,
    *,
    limits: Mapping[str, float | Sequence[float]] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    end_effector: str | None = None,
    base_dir: str | os.PathLike | None = None,
    dynamics: str | Mapping | None = None,
) -> Robot:
    """Load a robot from a URDF or MJCF file, a ``robots/`` or example-robot-data name.

    Args:
        spec: A URDF path (relative paths resolve against ``base_dir``), the
            stem of a URDF in ``robots/`` (``"prismatic_xy"``), or an
            example-robot-data name (``"panda"``).
        limits: Overrides of :data:`LIMIT_KEYS` (``torque_limit``,
            ``velocity_limit``, ``position_lower``, ``position_upper``,
            ``damping``): a number for every joint, or one per joint.
        locked_joints: Joints to hold fixed, ``{name: position}`` [m or rad];
            merged over the registry's defaults (Panda fingers, for one).
        end_effector: Default frame for Cartesian paths and replays.
        base_dir: Folder that relative URDF paths are relative to.
        dynamics: Joint dynamics over the model file's
            (:mod:`trajscale.dynamics`): a profile name of
            ``robots/dynamics_profiles.yaml``, or ``{armature, damping,
            friction}`` (one number or one per joint, ``>= 0``) with an
            optional ``profile`` they override.

    Returns:
        The :class:`Robot`.

    Raises:
        RobotModelError: Missing file, unknown name, malformed URDF, joints
            that are not 1-DoF, or a limit missing or of the wrong sign.
    """
    spec_str = os.fspath(spec)
    registry_entry: dict = {}
    candidate = Path(spec_str).expanduser()
    if base_dir is not None and not candidate.is_absolute():
        candidate = Path(base_dir) / candidate
    suffixes = (".urdf", ".xml", ".mjcf")
    looks_like_file = spec_str.endswith(suffixes) or os.sep in spec_str
    if candidate.is_file() or (looks_like_file and candidate.exists()):
        urdf_path, package_dirs, name = (
            candidate,
            [str(candidate.parent)],
            candidate.stem,
        )
        source = str(candidate)
    elif looks_like_file:
        raise RobotModelError(
            f"URDF file '{spec_str}' does not exist",
            key="robot.urdf",
            hint=f"looked for {candidate.resolve()}",
        )
    elif (robots_dir() / f"{spec_str}.urdf").is_file():
        urdf_path = robots_dir() / f"{spec_str}.urdf"
        package_dirs, name, source = [str(robots_dir())], spec_str, str(urdf_path)
    elif spec_str in package_registry():
        urdf_path = packaged_model(spec_str)
        registry_entry = package_registry()[spec_str]
        package_dirs, name = [str(urdf_path.parent)], spec_str
        source = f"{registry_entry['package']}:{registry_entry['file']}"
    else:
        found = _erd_urdf(spec_str)
        if found is None:
            raise _unknown_robot(spec_str)
        urdf_path, package_dirs = found
        name, source = spec_str, f"example-robot-data:{spec_str}"
        registry_entry = _erd_registry().get(spec_str, {}) or {}

    mjcf = is_mjcf(urdf_path)
    if mjcf:
        full = build_mjcf(urdf_path)
    else:
        full = _build_urdf(urdf_path)

    locks = dict(registry_entry.get("locked_joints") or {})
    locks.update(locked_joints or {})
    model, lock_ids, q_ref = _lock(full, locks, name)
    _check_joints(model, name)
    _check_claim(registry_entry, model, name, urdf_path, bool(locked_joints))
    _check_masses(model, name)

    def build_visual() -> pin.GeometryModel:
        from ._urdf import check_meshes

        if mjcf:
            geom = pin.buildGeomFromMJCF(full, str(urdf_path), pin.GeometryType.VISUAL)
        else:
            check_meshes(urdf_path, package_dirs)
            geom = pin.buildGeomFromUrdf(
                full, str(urdf_path), pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
        if lock_ids:
            _, geom = pin.buildReducedModel(full, geom, lock_ids, q_ref)
        return geom

    n = model.nv
    overrides = dict(registry_entry.get("limits") or {})
    given = dict(limits or {})
    profile = given.pop("profile", None)
    if profile is not None:
        overrides.update(_profile_limits(str(profile), name, n))
    overrides.update(given)
    overrides = {LIMIT_ALIASES.get(k, k): v for k, v in overrides.items()}
    values = {
        "torque_limit": model.effortLimit.copy(),
        "velocity_limit": model.velocityLimit.copy(),
        "position_lower": model.lowerPositionLimit.copy(),
        "position_upper": model.upperPositionLimit.copy(),
        "damping": model.damping.copy(),
        **{key: np.full(n, np.inf) for key in HIGHER_ORDER_LIMITS},
    }
    for key, value in overrides.items():
        if key not in values:
            close = difflib.get_close_matches(key, list(values), n=1)
            raise RobotModelError(
                f"unknown limit '{key}'",
                key=f"robot.limits.{key}",
                hint=f"did you mean '{close[0]}'?"
                if close
                else "limits: " + ", ".join(values),
            )
        values[key] = _per_joint(value, n, f"robot.limits.{key}")
    joint_names = [model.names[i] for i in range(1, model.njoints)]
    told = resolve_dynamics(dynamics, name, joint_names)
    if "damping" in told and "damping" in overrides:
        raise RobotModelError(
            "viscous damping given both as robot.limits.damping and as "
            "robot.dynamics.damping",
            key="robot.dynamics.damping",
            hint="give it in one place (robot.dynamics)",
        )
    if "damping" in told:
        values["damping"] = told["damping"]
    _check_limits(values, joint_names, name, overrides, "MJCF" if mjcf else "URDF")
    # No position limits in the URDF reads as lower == upper == 0.
    free = (values["position_lower"] == 0.0) & (values["position_upper"] == 0.0)
    values["position_lower"][free] = -np.inf
    values["position_upper"][free] = np.inf
    # Keep the model consistent with the limits the run uses.
    model.effortLimit = values["torque_limit"]
    model.velocityLimit = values["velocity_limit"]
    model.damping = values["damping"]
    for key, attr in HIGHER_ORDER_LIMITS.items():
        values[attr] = values.pop(key)
    for key in ("armature", "friction"):  # default: the model file's
        values[key] = told.get(key)

    robot = Robot(
        model=model,
        name=name,
        source=source,
        urdf_path=urdf_path,
        package_dirs=package_dirs,
        joint_names=joint_names,
        locked_joints=locks,
        # Default tool frame: the registry's, else the model's last frame.
        default_frame=end_effector
        or registry_entry.get("end_effector")
        or model.frames[len(model.frames) - 1].name,
        _visual_builder=build_visual,
        **values,
    )
    if end_effector is not None:
        try:
            robot.frame_id(end_effector)  # fails early with the frame names
        except RobotModelError as exc:
            raise RobotModelError(
                exc.message, key="robot.end_effector", hint=exc.hint
            ) from None
    return robot


# --------------------------------------------------------------------------
# Several robots as one


def combine_robots(
    members: Sequence[Robot],
    names: Sequence[str],
    bases: Sequence[pin.SE3] | None = None,
) -> Robot:
    """Several robots in one scene, as one robot with all their joints.

    The models are joined under a common world with Pinocchio's
    ``appendModel``, each at its base placement, with every joint, frame and
    geometry name prefixed by ``"<name>/"``. The joined model's dynamics is
    block-diagonal: each arm moves exactly as alone. Scaling one path per
    arm with a shared path parameter then bounds ``x`` by every joint of
    every arm, so all stay on their paths together.

    Args:
        members: The robots, each loaded on its own.
        names: A distinct short name per robot (``"left"``, ``"right"``).
        bases: Placement of each robot's base in the world (default: all at
            the origin).

    Returns:
        A :class:`Robot` whose joints are the members' in order, whose limits
        are theirs concatenated and whose ``tool_frames`` are their tools.
    """
    if len(set(names)) != len(names) or not all(names):
        raise RobotModelError(
            f"robot names must be distinct and non-empty, got {list(names)}",
            key="robots",
        )
    bases = list(bases) if bases is not None else [pin.SE3.Identity()] * len(members)
    _check_size(sum(r.n for r in members), "+".join(names))
    model = pin.Model()
    for robot, name, base in zip(members, names, bases, strict=True):
        model = pin.appendModel(model, _prefixed(robot.model, name), 0, base)

    def build_visual() -> pin.GeometryModel:
        joined_model, joined_geom = pin.Model(), pin.GeometryModel()
        for robot, name, base in zip(members, names, bases, strict=True):
            joined_model, joined_geom = pin.appendModel(
                joined_model,
                _prefixed(robot.model, name),
                joined_geom,
                _prefixed_geometry(robot.visual_model(), name),
                0,
                base,
            )
        return joined_geom

    def cat(attr: str) -> np.ndarray:
        return np.concatenate([getattr(r, attr) for r in members])

    return Robot(
        model=model,
        name="+".join(names),
        source=", ".join(r.source for r in members),
        urdf_path=None,
        package_dirs=[d for r in members for d in r.package_dirs],
        torque_limit=cat("torque_limit"),
        velocity_limit=cat("velocity_limit"),
        position_lower=cat("position_lower"),
        position_upper=cat("position_upper"),
        damping=cat("damping"),
        armature=cat("armature"),
        friction=cat("friction"),
        **{attr: cat(attr) for attr in HIGHER_ORDER_LIMITS.values()},
        joint_names=[
            f"{n}/{j}"
            for r, n in zip(members, names, strict=True)
            for j in r.joint_names
        ],
        default_frame=f"{names[0]}/{members[0].default_frame}",
        tool_frames=[
            f"{n}/{f}"
            for r, n in zip(members, names, strict=True)
            for f in r.tool_frames
        ],
        _visual_builder=build_visual,
    )


def _prefixed(model: pin.Model, prefix: str) -> pin.Model:
    out = model.copy()
    for i in range(1, out.njoints):
        out.names[i] = f"{prefix}/{out.names[i]}"
    for i in range(len(out.frames)):
        frame = out.frames[i]
        frame.name = f"{prefix}/{frame.name}"
        out.frames[i] = frame
    return out


def _prefixed_geometry(geom: pin.GeometryModel, prefix: str) -> pin.GeometryModel:
    out = geom.copy()
    for obj in out.geometryObjects:
        obj.name = f"{prefix}/{obj.name}"
    return out
