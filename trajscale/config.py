"""YAML run configurations, validated up front.

A config names a robot, a path, a time-law, the controller and the
simulation. :func:`load_config` reads and checks it before anything runs:
unknown keys (with the closest valid name), wrong types, missing fields,
non-finite or out-of-range numbers (beyond :data:`MAX_MAGNITUDE`), a
simulation of no period or of too many, all raise
:class:`~trajscale.ConfigError` naming the key, the file and the line.
:meth:`Config.build` then loads the robot and checks what needs it: gains of
the right length, a path with one value per joint inside the joint position
limits, a time-law from 0 to the path's end, with the guard on a path that
can be followed at some speed, and a plant step stable for the robot's
damping.

Numbers may be written as arithmetic on ``pi`` and ``e`` (``2*pi``,
``pi/12``); they are parsed, never ``eval``-ed.

Example::

    robot: {urdf: prismatic_xy}
    path: {type: ellipse, center: [0.4, 0], axis_a: [-0.4, 0], axis_b: [0, 0.8]}
    time_law: {type: linear, rate: 1.0, x_final: 2*pi}
    controller: {kp: 200, kv: 60, period: 1.0e-3}
"""

from __future__ import annotations

import difflib
import inspect
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._files import InputFileError, read_capped
from ._numbers import parse_number
from ._yaml import YamlLoadError, load_yaml
from .cartesian import CARTESIAN_PATH_TYPES
from .exceptions import ConfigError, TrajscaleError
from .path import JOINT_PATH_TYPES, Path
from .plant import (
    INTEGRATORS,
    NOISE_DISTRIBUTIONS,
    MeasurementNoise,
    Payload,
    PlantMismatch,
)
from .timelaw import TIME_LAW_TYPES, TimeLaw

__all__ = ["Config", "Scenario", "load_config", "parse_number"]


#: YAML ``path.type`` names: joint-space and Cartesian paths.
PATH_TYPES = {**JOINT_PATH_TYPES, **CARTESIAN_PATH_TYPES}

# --------------------------------------------------------------------------
# The parsed config


@dataclass(frozen=True)
class RobotConfig:
    """``robot:`` section, or one entry of ``robots:``.

    ``urdf`` is a file, a name in ``robots/``, or an example-robot-data name.
    An entry of ``robots:`` also has a ``name``, a ``base`` placement
    ``{xyz: [m], rpy: [rad]}`` in the world, its own ``path``, and may have
    its own ``kp`` and ``kv``.
    """

    urdf: str
    end_effector: str | None = None
    limits: Mapping[str, Any] = field(default_factory=dict)
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    name: str = ""
    base: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    path: Mapping[str, Any] | None = None
    kp: tuple[float, ...] | None = None
    kv: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ControllerConfig:
    """``controller:`` section: gains and the control period [s].

    ``kp`` [N/m or N m/rad] and ``kv`` [N s/m or N m s/rad]: one number for
    every joint, or one per joint (of every robot, in order).
    """

    kp: tuple[float, ...] | None
    kv: tuple[float, ...] | None
    period: float = 1e-3


@dataclass(frozen=True)
class SimulationConfig:
    """``simulation:`` section: simulated time [s], plant step [s], noise.

    ``integrator`` is the plant's, ``"adaptive"`` (the default) or
    ``"rk4"`` (:data:`~trajscale.plant.INTEGRATORS`): ``max_step`` is the
    fixed-step RK4's step, wherever the adaptive one leaves a period to it.

    ``plant`` says how the simulated robot differs from the model the
    scaler uses (``None``: it does not): a ``payload`` at the tool (``mass``
    [kg], ``com`` [m] and ``inertia`` [kg m^2] in the tool frame, an
    optional ``frame``), a ``mass_scale`` and a ``friction_scale`` (one
    number, or one per joint).
    """

    duration: float | None = None
    max_step: float = 1e-4
    velocity_saturation: bool = True
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    plant: PlantMismatch | None = None
    integrator: str = "adaptive"


@dataclass(frozen=True)
class FilterConfig:
    """``filter:`` section.

    ``enabled`` scales the time-law at all; ``guard`` is the look-ahead
    velocity guard (:mod:`trajscale.guard`): ``False`` for the paper's filter
    alone, else the options of :class:`~trajscale.guard.VelocityGuard`
    (empty for its defaults). On unless a config says ``guard: false``.
    ``third_order`` holds the options of the third-order scaling, used when
    the robot has jerk or torque-rate limits (``grid``, ``rows`` and
    ``margins``, see :meth:`trajscale.viability.PathJerkLimits.cached`).
    """

    enabled: bool = True
    guard: Mapping[str, Any] | None = field(default_factory=dict)
    third_order: Mapping[str, Any] = field(default_factory=dict)
    #: :class:`~trajscale.online.Margin` options: ``torque``, ``velocity``
    #: (fractions of the limits) and ``observer`` [1/s]; empty for none.
    margin: Mapping[str, float] = field(default_factory=dict)

    @property
    def guard_option(self) -> bool | dict:
        """``guard`` as :func:`trajscale.simulate` takes it.

        ``False``, ``True`` for the defaults, or a dict of options.
        """
        if self.guard is None:
            return False
        return dict(self.guard) or True


@dataclass(frozen=True)
class Scenario:
    """The objects a config builds.

    Attributes:
        robot: The robot (several robots joined into one, for ``robots:``).
        path: The path (the robots' paths stacked, for ``robots:``).
        time_law: The reference ``r(t)``.
        kp: Proportional gains per joint [N/m or N m/rad].
        kv: Derivative gains per joint [N s/m or N m s/rad].
    """

    robot: Any
    path: Path
    time_law: TimeLaw
    kp: tuple[float, ...]
    kv: tuple[float, ...]


@dataclass(frozen=True)
class Config:
    """A validated run configuration (see the module docstring).

    Attributes:
        robots: The robot, or the robots scaled together on one path
            parameter (``robots:`` in YAML).
        path: The path of a single robot (``None`` with ``robots:``, where
            each robot has its own).
    """

    robots: tuple[RobotConfig, ...]
    path: Mapping[str, Any] | None
    time_law: Mapping[str, Any]
    controller: ControllerConfig
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    name: str = ""
    description: str = ""
    source: str | None = None
    lines: Mapping[str, int] = field(default_factory=dict, repr=False, compare=False)

    @property
    def robot(self) -> RobotConfig:
        """The (first) robot."""
        return self.robots[0]

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None, lines=None) -> Config:
        """Validate a loaded mapping (as from YAML) into a :class:`Config`.

        Raises:
            ConfigError: Naming the key, and the file and line if known.
        """
        return _Parser(source, lines or {}).config(data)

    def build(self) -> Scenario:
        """Load the robots, build the paths and time-law, check them together.

        Raises:
            TrajscaleError: A robot, path or time-law problem, with the key
                and the config file's line where known.
        """
        try:
            time_law = _build(TIME_LAW_TYPES, self.time_law)
            robot, path, kp, kv = (
                self._single() if self.path is not None else self._members()
            )
            self._check_end(path, time_law)
            self._check_work(robot, time_law)
            third = self.filter.enabled and robot.third_order
            if self.filter.enabled and self.filter.guard is not None and not third:
                # The guard's one-time pre-pass (cached for the run) finds a
                # path that cannot be followed at any speed, here, located.
                from .guard import VelocityGuard

                VelocityGuard.cached(robot, path, **dict(self.filter.guard))
            if third:
                # Likewise the third order's viable set (its look-ahead).
                from .viability import PathJerkLimits

                PathJerkLimits.cached(
                    robot,
                    path,
                    period=self.controller.period,
                    **dict(self.filter.third_order),
                )
            self._check_simulation(robot, path, time_law)
            self._check_plant(robot)
        except TrajscaleError as exc:
            raise self._located(exc) from exc
        return Scenario(robot=robot, path=path, time_law=time_law, kp=kp, kv=kv)

    def _check_work(self, robot, time_law: TimeLaw) -> None:
        """Bounds on the work of the run, before any of it is done.

        A simulable number of periods and plant steps when the duration
        defaults to the time-law's, time series that fit
        :data:`MAX_RECORD_BYTES` for the robot's joints, and a guard
        pre-pass within :data:`MAX_GUARD_PAIRS`.
        """
        sim, period = self.simulation, self.controller.period
        if sim.duration is None:
            problem = _periods_problem(time_law.duration + 2.0, period, sim.max_step)
            if problem:
                raise ConfigError(
                    f"the default simulated time (the time-law's "
                    f"{time_law.duration:g} s + 2 s): {problem[0]}",
                    key="simulation.duration",
                    hint="set simulation.duration; " + problem[1],
                )
        duration = time_law.duration + 2.0 if sim.duration is None else sim.duration
        problem = _record_problem(duration, period, robot.n)
        if problem:
            raise ConfigError(
                problem,
                key="simulation.duration",
                hint="shorten simulation.duration (or the time-law), or lengthen "
                "controller.period",
            )
        if self.filter.enabled and self.filter.guard is not None:
            from .guard import VelocityGuard

            default = inspect.signature(VelocityGuard).parameters["grid"].default
            problem = _guard_problem(robot.n, self.filter.guard.get("grid", default))
            if problem:
                raise ConfigError(
                    problem,
                    key="filter.guard.grid",
                    hint="lower filter.guard.grid (default "
                    f"{default}), or turn the guard off (filter.guard: false)",
                )

    def _check_simulation(self, robot, path: Path, time_law: TimeLaw) -> None:
        """What the simulation needs of the robot and time-law.

        A Runge-Kutta step that is stable for the robot's damping (else the
        simulated robot blows up, or silently drifts).
        """
        import pinocchio as pin

        sim, period = self.simulation, self.controller.period
        if not np.any(robot.damping):
            return
        h = period / max(1, math.ceil(period / sim.max_step - 1e-9))  # as Plant
        data = robot.new_data()
        damping = np.diag(robot.damping)
        worst, x_worst = 0.0, 0.0
        for x in np.linspace(0.0, path.x_final, 9):
            mass = pin.crba(robot.model, data, path.evaluate(float(x))[0])
            mass = np.triu(mass) + np.triu(mass, 1).T
            try:
                rates = np.linalg.eigvals(np.linalg.solve(mass, damping))
            except np.linalg.LinAlgError:  # a singular inertia: not ours to judge
                continue
            rate = float(np.max(np.abs(rates)))
            if rate > worst:
                worst, x_worst = rate, float(x)
        if h * worst > _RK4_STABLE:
            raise ConfigError(
                f"the plant's Runge-Kutta step of {h:g} s is unstable with the "
                f"robot's damping: step x damping / inertia = {h * worst:.3g} "
                f"(above {_RK4_STABLE}) at x = {x_worst:.4g}",
                key="simulation.max_step",
                hint=f"lower simulation.max_step to {_RK4_STABLE / worst:.2g} s or "
                "less, or reduce robot.limits.damping",
            )

    def _check_plant(self, robot) -> None:
        """The plant's differences must fit the robot: lengths, the frame."""
        plant = self.simulation.plant
        if plant is None:
            return
        key = "simulation.plant"
        n = robot.n
        for name in ("mass_scale", "friction_scale"):
            value = getattr(plant, name)
            if isinstance(value, tuple) and len(value) != n:
                raise ConfigError(
                    f"{len(value)} values for the {n} joints of robot '{robot.name}'",
                    key=f"{key}.{name}",
                    hint="give one number, or one per joint in the order "
                    + ", ".join(robot.joint_names),
                )
        payload = plant.payload
        if payload is None:
            return
        if payload.frame is not None and not robot.model.existFrame(payload.frame):
            close = difflib.get_close_matches(payload.frame, robot.frame_names(), n=3)
            raise ConfigError(
                f"robot '{robot.name}' has no frame '{payload.frame}'",
                key=f"{key}.payload.frame",
                hint=f"did you mean {', '.join(close)}?"
                if close
                else "leave it out for the robot's tool frame",
            )
        if payload.frame is None and not robot.tool_frames:
            raise ConfigError(
                f"robot '{robot.name}' has no tool frame to hold the payload",
                key=f"{key}.payload.frame",
                hint="name the frame that holds it",
            )

    def _member(self, spec: RobotConfig, path_spec, prefix: str, base):
        """Robot and path of one robot; error keys prefixed with ``prefix``."""
        from .robot import load_robot

        folder = os.path.dirname(self.source) if self.source else None
        try:
            robot = load_robot(
                spec.urdf,
                limits=spec.limits,
                locked_joints=spec.locked_joints,
                end_effector=spec.end_effector,
                base_dir=folder,
            )
            path = _build(PATH_TYPES, path_spec, robot=robot, base=base)
            n = robot.n
            if path.n != n:
                raise ConfigError(
                    f"the path has {path.n} joints, robot '{robot.name}' has {n}",
                    key="path",
                    hint=f"give {n} values in every path vector, in the order "
                    + ", ".join(robot.joint_names),
                )
            path.check_limits(
                robot.position_lower, robot.position_upper, robot.joint_names
            )
        except TrajscaleError as exc:
            raise _rekeyed(exc, prefix) from exc
        return robot, path

    def _single(self):
        robot, path = self._member(self.robot, self.path, "", None)
        return robot, path, *self._resolve_gains([robot.n])

    def _members(self):
        """The robots of ``robots:``, joined into one, with their paths stacked."""
        from .path import Stacked
        from .robot import combine_robots

        members, paths, bases = [], [], []
        for i, spec in enumerate(self.robots):
            base = _placement(spec.base)
            robot, path = self._member(spec, spec.path, f"robots[{i}].", base)
            members.append(robot)
            paths.append(path)
            bases.append(base)
        names = [spec.name for spec in self.robots]
        robot = combine_robots(members, names, bases)
        return robot, Stacked(paths), *self._resolve_gains([m.n for m in members])

    def _resolve_gains(self, sizes: list[int]) -> tuple[tuple[float, ...], ...]:
        """``(kp, kv)`` for all joints, broadcast.

        Each robot's own gains, else the controller's (one number, or one
        per joint of all robots).
        """
        total = sum(sizes)
        out = []
        for name in ("kp", "kv"):
            top = getattr(self.controller, name)
            gains: list[float] = []
            offset = 0
            for i, n in enumerate(sizes):
                own = getattr(self.robots[i], name)
                if own is not None:
                    key, g = f"robots[{i}].{name}", own
                elif top is not None:
                    key = f"controller.{name}"
                    g = top[offset : offset + n] if len(top) == total > 1 else top
                else:
                    raise ConfigError(
                        "missing",
                        key=f"controller.{name}",
                        hint=f"give {name} in 'controller' or for every robot",
                    )
                if len(g) == 1:
                    gains += list(g) * n
                elif len(g) == n:
                    gains += list(g)
                else:
                    want = f"one number or {n}" + (
                        f" (or {total} for all robots)" if len(sizes) > 1 else ""
                    )
                    raise ConfigError(
                        f"{len(g)} gains for a robot with {n} joints",
                        key=key,
                        hint=f"give {want}",
                    )
                offset += n
            out.append(tuple(gains))
        return tuple(out)

    def _check_end(self, path: Path, time_law: TimeLaw) -> None:
        x_end = time_law.x_final
        if abs(x_end - path.x_final) > 1e-9 * max(1.0, path.x_final):
            raise ConfigError(
                f"the time-law ends at r = {x_end:.9g}, the path at "
                f"x_final = {path.x_final:.9g}",
                key="time_law",
                hint="make the time-law end where the path does",
            )

    def _located(self, exc: TrajscaleError) -> TrajscaleError:
        if exc.source is not None or self.source is None:
            return exc
        line = _line_of(self.lines, exc.key)
        return type(exc)(
            exc.message, key=exc.key, source=self.source, line=line, hint=exc.hint
        )

    def gains(self, n: int) -> tuple[list[float], list[float]]:
        """``(kp, kv)`` of a single robot with ``n`` joints, broadcast.

        For several robots use the ``kp`` and ``kv`` of :meth:`build`.
        """
        kp, kv = self._resolve_gains([n])
        return list(kp), list(kv)


#: Largest magnitude of a finite number in a config (beyond, arithmetic on
#: the values can overflow: a torque of kp * error * inertia, say).
MAX_MAGNITUDE = 1e15

#: Largest config file [bytes]; configs are a few kB. The YAML within is
#: bounded too (:mod:`trajscale._yaml`).
MAX_CONFIG_BYTES = 256 * 2**10

#: Most control periods, and plant steps per period, a simulation may take.
MAX_PERIODS = 10**6  # 1000 s at 1 kHz; the run keeps every period in memory
MAX_STEPS_PER_PERIOD = 10**4
#: Most plant Runge-Kutta steps of one simulation (periods x steps per
#: period): 1e6 periods at the default 10 steps each, twice over. A step
#: costs 10 to 50 us here, so a run takes at most about 10 minutes.
MAX_PLANT_STEPS = 2 * 10**7
#: Largest time series a simulation records [bytes]: 8 x periods x
#: (6 x joints + 9) (positions, velocities, desired ones, torques, scalars).
MAX_RECORD_BYTES = 2**29
#: Most pairs of torque constraints the guard's pre-pass may compare: grid
#: points x joints^2 (each pass compares every lower bound of a grid point
#: with every upper one; up to 13 passes with friction).
MAX_GUARD_PAIRS = 3 * 10**8
#: Largest ``step * damping / inertia`` of the plant's Runge-Kutta method:
#: RK4 is stable on ``v' = -lambda v`` up to ``h lambda = 2.78``.
_RK4_STABLE = 2.5


def _periods_problem(
    duration: float, period: float, max_step: float | None = None
) -> tuple[str, str] | None:
    """``(message, hint)`` if ``duration`` [s] is too short or too long.

    That is, if it is not a simulable number of control periods of
    ``period`` [s], or, with the plant step ``max_step`` [s], more plant
    steps than :data:`MAX_PLANT_STEPS`; ``None`` if it is.
    """
    periods = duration / period
    if not periods > 0.5:  # simulate() runs round(duration / period) periods
        return (
            f"{duration:g} s is shorter than one control period "
            f"(controller.period = {period:g} s)",
            "simulate at least one period, or shorten controller.period",
        )
    if periods > MAX_PERIODS:
        return (
            f"{duration:g} s is {periods:.3g} control periods of {period:g} s, "
            f"more than the {MAX_PERIODS:.0e} a simulation may take",
            "shorten simulation.duration or lengthen controller.period",
        )
    if max_step is not None:
        steps = round(periods) * math.ceil(period / max_step - 1e-9)  # as Plant
        if steps > MAX_PLANT_STEPS:
            return (
                f"{duration:g} s in plant steps of at most {max_step:g} s is "
                f"{steps:.3g} Runge-Kutta steps, more than the "
                f"{MAX_PLANT_STEPS:.0e} a simulation may take",
                "shorten simulation.duration or raise simulation.max_step",
            )
    return None


def _record_problem(duration: float, period: float, joints: int) -> str | None:
    """Why the time series of a run would be too large, or ``None``."""
    periods = round(duration / period)
    size = 8 * periods * (6 * joints + 9)
    if size <= MAX_RECORD_BYTES:
        return None
    return (
        f"{periods} control periods of {joints} joints make time series of "
        f"{size / 2**20:.0f} MiB, more than the {MAX_RECORD_BYTES // 2**20} MiB "
        "a simulation may record"
    )


def _guard_problem(joints: int, grid: int) -> str | None:
    """Why the guard's pre-pass on ``grid`` intervals would be too long."""
    pairs = (grid + 1) * joints**2
    if pairs <= MAX_GUARD_PAIRS:
        return None
    return (
        f"a grid of {grid} intervals on a robot of {joints} joints makes "
        f"{pairs:.3g} constraint pairs per pass of the guard's pre-pass, more "
        f"than {MAX_GUARD_PAIRS:.0e}"
    )


def _rekeyed(exc: TrajscaleError, prefix: str) -> TrajscaleError:
    """``exc`` with its key moved under ``prefix`` (``robots[1].``)."""
    if not prefix or exc.source is not None:
        return exc
    key = (
        prefix + (exc.key or "").removeprefix("robot.")
        if exc.key
        else prefix.rstrip(".")
    )
    return type(exc)(exc.message, key=key, hint=exc.hint)


def _placement(base) -> Any:
    """``pinocchio.SE3`` of a ``base: {xyz, rpy}`` (identity if ``None``)."""
    import pinocchio as pin

    if base is None:
        return pin.SE3.Identity()
    xyz, rpy = base
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))


def _line_of(lines: Mapping[str, int], key: str | None) -> int | None:
    """Line of ``key`` or of its nearest enclosing key."""
    while key:
        if key in lines:
            return lines[key]
        cut = max(key.rfind("."), key.rfind("["))
        key = key[:cut] if cut > 0 else None
    return None


def _build(registry: Mapping[str, type], spec: Mapping[str, Any], **context):
    """An instance of ``registry[spec["type"]]`` from the other keys of ``spec``.

    The class's ``from_config`` is used where it has one, the class itself
    otherwise; either gets the ``context`` it asks for by name (the robot,
    its base placement).
    """
    cls = registry[spec["type"]]
    params = {k: v for k, v in spec.items() if k != "type"}
    factory = getattr(cls, "from_config", None) or cls
    accepted = inspect.signature(factory).parameters
    return factory(**params, **{k: v for k, v in context.items() if k in accepted})


def load_config(path: str | os.PathLike) -> Config:
    """Read and validate a YAML config file.

    The file must be a regular file of at most :data:`MAX_CONFIG_BYTES`,
    in UTF-8, holding one YAML document within the bounds of
    :mod:`trajscale._yaml` (nesting, aliases expanded, long numbers).

    Raises:
        ConfigError: Missing, unreadable or oversized file, YAML syntax
            error, or any schema problem, with the file and line.
    """
    path = os.fspath(path)
    try:
        raw = read_capped(path, MAX_CONFIG_BYTES)
    except FileNotFoundError:
        raise ConfigError(
            f"config file '{path}' not found",
            hint="give the path to a YAML file; ready ones are in configs/",
        ) from None
    except InputFileError as exc:
        raise ConfigError(
            f"cannot read config file '{path}': {exc}",
            hint="give a YAML file (configs are a few kB; "
            f"at most {MAX_CONFIG_BYTES // 2**10} KiB)",
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text ({exc.reason} at byte {exc.start})",
            source=path,
            line=raw.count(b"\n", 0, exc.start) + 1,
        ) from None
    try:
        data, lines = load_yaml(text)
    except YamlLoadError as exc:
        raise ConfigError(
            f"not valid YAML: {exc.message}", source=path, line=exc.line
        ) from None
    return Config.from_dict(data, source=os.path.abspath(path), lines=lines)


# --------------------------------------------------------------------------
# Schema checks


class _Parser:
    def __init__(self, source: str | None, lines: Mapping[str, int]):
        self.source = source
        self.lines = lines

    def error(self, key: str, message: str, hint: str | None = None) -> ConfigError:
        return ConfigError(
            message,
            key=key,
            source=self.source,
            line=_line_of(self.lines, key),
            hint=hint,
        )

    def mapping(
        self, value, key: str, allowed: set[str], required: set[str] = frozenset()
    ):
        if not isinstance(value, Mapping):
            raise self.error(
                key or "config", f"expected a mapping of keys, got {_kind(value)}"
            )
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
                raise self.error(
                    f"{key}.{k}" if key else str(k),
                    "unknown key",
                    hint=f"did you mean '{close[0]}'?"
                    if close
                    else "valid keys: " + ", ".join(sorted(allowed)),
                )
        for k in sorted(required):
            if k not in value:
                raise self.error(
                    f"{key}.{k}" if key else k,
                    "missing",
                    hint=f"add '{k}' to the {key or 'top-level'} section",
                )
        return value

    def number(
        self, value, key: str, *, positive=False, nonnegative=False, finite=True
    ):
        try:
            v = parse_number(value)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        if finite and not math.isfinite(v):
            raise self.error(key, f"must be finite, got {_show(value)}")
        if v != v:
            raise self.error(key, f"expected a number, got {_show(value)}")
        if finite and abs(v) > MAX_MAGNITUDE:
            raise self.error(
                key,
                f"{v:g} is too large",
                hint=f"numbers of a config are physical values in SI units, "
                f"within +-{MAX_MAGNITUDE:g}",
            )
        if positive and not v > 0.0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if nonnegative and not v >= 0.0:
            raise self.error(key, f"must be >= 0, got {value!r}")
        return v

    def numbers(self, value, key: str, **checks) -> tuple[float, ...]:
        if isinstance(value, (list, tuple)):
            if not value:
                raise self.error(key, "expected at least one number, got []")
            return tuple(
                self.number(v, f"{key}[{i}]", **checks) for i, v in enumerate(value)
            )
        return (self.number(value, key, **checks),)

    def string(self, value, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {value!r}")
        return value

    def boolean(self, value, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def deep_numbers(self, value, key: str, depth: int = 0):
        """Numbers (or lists of them, nested) with expressions parsed."""
        if isinstance(value, (list, tuple, Mapping)) and depth >= _MAX_NESTING:
            raise self.error(key, f"lists nested more than {_MAX_NESTING} deep")
        if isinstance(value, (list, tuple)):
            return [
                self.deep_numbers(v, f"{key}[{i}]", depth + 1)
                for i, v in enumerate(value)
            ]
        if isinstance(value, Mapping):
            return {
                k: self.deep_numbers(v, f"{key}.{k}", depth + 1)
                for k, v in value.items()
            }
        if (
            isinstance(value, int)
            and not isinstance(value, bool)
            and abs(value) <= 2**53
        ):
            return value  # counts stay integers (samples, turns)
        return self.number(value, key)

    # ---- sections

    def config(self, data) -> Config:
        top = {"name", "description", "robot", "robots", "path", "time_law",
               "controller", "simulation", "filter"}  # fmt: skip
        data = self.mapping(data, "", top, {"time_law", "controller"})
        if ("robot" in data) == ("robots" in data):
            raise self.error(
                "robot",
                "give either 'robot' (with a top-level 'path') or 'robots' "
                "(a list, each with its own 'path')",
            )
        if "robot" in data:
            if "path" not in data:
                raise self.error("path", "missing", hint="add a 'path' section")
            robots = (self.robot(data["robot"], "robot"),)
            path = self.typed(data["path"], "path", PATH_TYPES)
        else:
            if "path" in data:
                raise self.error(
                    "path",
                    "with 'robots', each robot has its own path",
                    hint="move the path into the entries of 'robots'",
                )
            robots = self.robots(data["robots"])
            path = None
        controller = self.controller(data["controller"])
        simulation = self.simulation(data.get("simulation", {}))
        filter_section = self.filter(data.get("filter", {}))
        observer = filter_section.margin.get("observer", 0.0)
        if observer * controller.period >= 1.0:
            raise self.error(
                "filter.margin.observer",
                f"{observer:g} 1/s is not below 1 / controller.period = "
                f"{1.0 / controller.period:g} 1/s",
                hint="a discrete observer needs bandwidth x period < 1; "
                "try 0.4 / period",
            )
        if simulation.duration is not None:
            problem = _periods_problem(simulation.duration, controller.period)
            if problem:
                raise self.error("simulation.duration", *problem)
        steps = controller.period / simulation.max_step
        if steps > MAX_STEPS_PER_PERIOD:
            raise self.error(
                "simulation.max_step",
                f"{simulation.max_step:g} s makes {steps:.3g} plant steps per "
                f"control period of {controller.period:g} s, more than "
                f"{MAX_STEPS_PER_PERIOD:.0e}",
                hint="raise simulation.max_step or shorten controller.period",
            )
        if simulation.duration is not None:
            problem = _periods_problem(
                simulation.duration, controller.period, simulation.max_step
            )
            if problem:
                raise self.error("simulation.duration", *problem)
        return Config(
            robots=robots,
            path=path,
            time_law=self.typed(data["time_law"], "time_law", TIME_LAW_TYPES),
            controller=controller,
            simulation=simulation,
            filter=filter_section,
            name=self.string(data["name"], "name") if "name" in data else "",
            description=str(data.get("description", "")),
            source=self.source,
            lines=dict(self.lines),
        )

    def robots(self, value) -> tuple[RobotConfig, ...]:
        if not isinstance(value, list) or not value:
            raise self.error("robots", f"expected a list of robots, got {_kind(value)}")
        out = tuple(
            self.robot(v, f"robots[{i}]", member=True) for i, v in enumerate(value)
        )
        names = [r.name for r in out]
        for i, name in enumerate(names):
            if name in names[:i]:
                raise self.error(f"robots[{i}].name", f"'{name}' is used twice")
        return out

    def robot(self, value, key: str, member: bool = False) -> RobotConfig:
        from .robot import HIGHER_ORDER_LIMITS, LIMIT_ALIASES, LIMIT_KEYS

        allowed = {"urdf", "end_effector", "limits", "locked_joints"}
        required = {"urdf"}
        if member:
            allowed |= {"name", "base", "path", "kp", "kv"}
            required |= {"name", "path"}
        value = self.mapping(value, key, allowed, required)
        limits = {}
        if "limits" in value:
            lim = value["limits"]
            if isinstance(lim, str):  # a profile by name
                lim = {"profile": lim}
            names = {*LIMIT_KEYS, *HIGHER_ORDER_LIMITS, *LIMIT_ALIASES, "profile"}
            lim = self.mapping(lim, f"{key}.limits", names)
            for k, v in lim.items():
                lkey = f"{key}.limits.{k}"
                if k == "profile":
                    limits[k] = self.string(v, lkey)
                    continue
                if k in ("position_lower", "position_upper"):
                    nums = self.numbers(v, lkey, finite=False)
                elif k == "damping":
                    nums = self.numbers(v, lkey, nonnegative=True)
                else:
                    nums = self.numbers(v, lkey, positive=True)
                limits[k] = (
                    nums[0]
                    if len(nums) == 1 and not isinstance(v, list)
                    else list(nums)
                )
        locked = {}
        if "locked_joints" in value:
            lj = value["locked_joints"]
            if not isinstance(lj, Mapping):
                raise self.error(
                    f"{key}.locked_joints",
                    f"expected a mapping joint: position, got {_kind(lj)}",
                )
            for k, v in lj.items():
                locked[str(k)] = self.number(v, f"{key}.locked_joints.{k}")
        extra: dict[str, Any] = {}
        if member:
            extra["name"] = self.string(value["name"], f"{key}.name")
            if "/" in extra["name"]:
                raise self.error(f"{key}.name", "must not contain '/'")
            extra["path"] = self.typed(value["path"], f"{key}.path", PATH_TYPES)
            if "base" in value:
                base = self.mapping(value["base"], f"{key}.base", {"xyz", "rpy"})
                extra["base"] = tuple(
                    self.vector3(base.get(k, [0.0, 0.0, 0.0]), f"{key}.base.{k}")
                    for k in ("xyz", "rpy")
                )
            for g in ("kp", "kv"):
                if g in value:
                    extra[g] = self.numbers(value[g], f"{key}.{g}", nonnegative=True)
        return RobotConfig(
            urdf=self.string(value["urdf"], f"{key}.urdf"),
            end_effector=self.string(value["end_effector"], f"{key}.end_effector")
            if "end_effector" in value
            else None,
            limits=limits,
            locked_joints=locked,
            **extra,
        )

    def vector3(self, value, key: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.error(key, f"expected a list of 3 numbers, got {value!r}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def typed(self, value, key: str, registry: Mapping[str, type]) -> dict[str, Any]:
        """A ``type:``-tagged section whose keys are the class's parameters."""
        if not isinstance(value, Mapping):
            raise self.error(
                key, f"expected a mapping with a 'type', got {_kind(value)}"
            )
        if "type" not in value:
            raise self.error(
                f"{key}.type", "missing", hint="one of " + ", ".join(registry)
            )
        kind = value["type"]
        if not isinstance(kind, str) or kind not in registry:
            close = difflib.get_close_matches(str(kind), list(registry), n=1)
            raise self.error(
                f"{key}.type",
                f"unknown {key.replace('_', '-')} type {kind!r}",
                hint=f"did you mean '{close[0]}'?"
                if close
                else "one of " + ", ".join(registry),
            )
        cls = registry[kind]
        params = _parameters(cls)
        required = {p for p, has_default in params.items() if not has_default}
        self.mapping(value, key, set(params) | {"type"}, required)
        out: dict[str, Any] = {"type": kind}
        for k, v in value.items():
            if k == "type":
                continue
            if k not in _TEXT_PARAMS:
                out[k] = self.deep_numbers(v, f"{key}.{k}")
            else:  # a name, or null
                out[k] = None if v is None else self.string(v, f"{key}.{k}")
        return out

    def controller(self, value) -> ControllerConfig:
        value = self.mapping(value, "controller", {"kp", "kv", "period"})
        gains = {
            g: self.numbers(value[g], f"controller.{g}", nonnegative=True)
            if g in value
            else None
            for g in ("kp", "kv")
        }
        return ControllerConfig(
            **gains,
            period=self.number(
                value.get("period", 1e-3), "controller.period", positive=True
            ),
        )

    def simulation(self, value) -> SimulationConfig:
        value = self.mapping(
            value,
            "simulation",
            {
                "duration",
                "max_step",
                "velocity_saturation",
                "noise",
                "plant",
                "integrator",
            },
        )
        noise = MeasurementNoise()
        if "noise" in value:
            nz = self.mapping(
                value["noise"],
                "simulation.noise",
                {"q", "q_dot", "seed", "distribution"},
            )
            seed = nz.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise self.error(
                    "simulation.noise.seed", f"expected an integer >= 0, got {seed!r}"
                )
            distribution = nz.get("distribution", "uniform")
            if not isinstance(distribution, str):
                raise self.error(
                    "simulation.noise.distribution",
                    "expected "
                    + " or ".join(NOISE_DISTRIBUTIONS)
                    + f", got {_kind(distribution)}",
                )
            if distribution not in NOISE_DISTRIBUTIONS:
                close = difflib.get_close_matches(
                    distribution, list(NOISE_DISTRIBUTIONS), n=1
                )
                raise self.error(
                    "simulation.noise.distribution",
                    f"unknown distribution {_show(distribution)}",
                    hint=f"did you mean '{close[0]}'?"
                    if close
                    else "one of " + ", ".join(NOISE_DISTRIBUTIONS),
                )
            noise = MeasurementNoise(
                distribution=distribution,
                q=self.number(nz.get("q", 0.0), "simulation.noise.q", nonnegative=True),
                q_dot=self.number(
                    nz.get("q_dot", 0.0), "simulation.noise.q_dot", nonnegative=True
                ),
                seed=seed,
            )
        duration = value.get("duration")
        max_step = self.number(
            value.get("max_step", 1e-4), "simulation.max_step", positive=True
        )
        if duration is not None:
            duration = self.number(duration, "simulation.duration", positive=True)
            if duration > 1e5:
                raise self.error(
                    "simulation.duration", f"{duration:g} s is too long to simulate"
                )
        integrator = value.get("integrator", "adaptive")
        if not isinstance(integrator, str) or integrator not in INTEGRATORS:
            raise self.error(
                "simulation.integrator",
                f"unknown integrator {_show(integrator)}",
                hint="one of " + ", ".join(INTEGRATORS),
            )
        return SimulationConfig(
            duration=duration,
            max_step=max_step,
            integrator=integrator,
            velocity_saturation=self.boolean(
                value.get("velocity_saturation", True), "simulation.velocity_saturation"
            ),
            noise=noise,
            plant=self.plant(value["plant"]) if "plant" in value else None,
        )

    def plant(self, value) -> PlantMismatch:
        """``simulation.plant``: how the simulated robot differs from the model."""
        key = "simulation.plant"
        value = self.mapping(value, key, {"payload", "mass_scale", "friction_scale"})
        scales: dict[str, Any] = {}
        for name in ("mass_scale", "friction_scale"):
            if name in value:
                nums = self.numbers(value[name], f"{key}.{name}", positive=True)
                scales[name] = nums if isinstance(value[name], list) else nums[0]
        payload = None
        if "payload" in value:
            pk = f"{key}.payload"
            p = self.mapping(
                value["payload"], pk, {"mass", "com", "inertia", "frame"}, {"mass"}
            )
            payload = Payload(
                mass=self.number(p["mass"], f"{pk}.mass", positive=True),
                com=self.vector3(p.get("com", [0.0, 0.0, 0.0]), f"{pk}.com"),
                inertia=self.inertia(
                    p.get("inertia", [0.0, 0.0, 0.0]), f"{pk}.inertia"
                ),
                frame=self.string(p["frame"], f"{pk}.frame") if "frame" in p else None,
            )
        return PlantMismatch(payload=payload, **scales)

    def inertia(self, value, key: str) -> tuple[float, ...]:
        """A rotational inertia ``[ixx, iyy, izz]`` or with ``ixy, ixz, iyz``.

        It must be a physical one: positive semi-definite, its principal
        moments within the triangle inequality.
        """
        if not isinstance(value, list) or len(value) not in (3, 6):
            raise self.error(
                key,
                f"expected [ixx, iyy, izz] or [ixx, iyy, izz, ixy, ixz, iyz] "
                f"[kg m^2], got {_show(value)}",
            )
        nums = [self.number(v, f"{key}[{i}]") for i, v in enumerate(value)]
        ixx, iyy, izz, ixy, ixz, iyz = nums + [0.0] * (6 - len(nums))
        matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        moments = np.linalg.eigvalsh(matrix)
        scale = max(1e-300, float(np.abs(moments).max()))
        a, b, c = moments
        if a < -1e-12 * scale or a + b < c - 1e-9 * scale:
            raise self.error(
                key,
                f"not a physical inertia: principal moments "
                f"{', '.join(f'{m:.4g}' for m in moments)} kg m^2",
                hint="the moments must be >= 0 and each at most the sum of the "
                "other two",
            )
        return (ixx, iyy, izz, ixy, ixz, iyz)

    def filter(self, value) -> FilterConfig:
        value = self.mapping(
            value, "filter", {"enabled", "guard", "margin", "third_order"}
        )
        enabled = self.boolean(value.get("enabled", True), "filter.enabled")
        margins = self.margin(value["margin"]) if "margin" in value else {}
        third = self.third_order(value.get("third_order", {}))
        guard = value.get("guard", True)
        if isinstance(guard, bool):
            return FilterConfig(
                enabled=enabled,
                guard={} if guard else None,
                margin=margins,
                third_order=third,
            )
        options = self.mapping(
            guard, "filter.guard", {"margin", "grid", "end_velocity"}
        )
        out: dict[str, Any] = {}
        if "margin" in options:
            margin = self.number(
                options["margin"], "filter.guard.margin", nonnegative=True
            )
            if margin >= 1.0:
                raise self.error(
                    "filter.guard.margin", f"must be below 1, got {margin!r}"
                )
            out["margin"] = margin
        if "grid" in options:
            grid = options["grid"]
            if (
                isinstance(grid, bool)
                or not isinstance(grid, int)
                or not 2 <= grid <= 10**6
            ):
                raise self.error(
                    "filter.guard.grid",
                    f"expected an integer from 2 to 1e6, got {grid!r}",
                )
            out["grid"] = grid
        if "end_velocity" in options:
            out["end_velocity"] = self.number(
                options["end_velocity"], "filter.guard.end_velocity", nonnegative=True
            )
        return FilterConfig(
            enabled=enabled, guard=out, margin=margins, third_order=third
        )

    def margin(self, value) -> dict[str, float]:
        """``filter.margin``: fractions of the limits, an observer bandwidth."""
        key = "filter.margin"
        value = self.mapping(value, key, {"torque", "velocity", "observer"})
        out = {}
        for name in ("torque", "velocity"):
            if name in value:
                v = self.number(value[name], f"{key}.{name}", nonnegative=True)
                if v >= 1.0:
                    raise self.error(
                        f"{key}.{name}",
                        f"must be below 1, got {value[name]!r}",
                        hint="a fraction of the limits, 0.3 for 30 %",
                    )
                out[name] = v
        if "observer" in value:
            out["observer"] = self.number(
                value["observer"], f"{key}.observer", nonnegative=True
            )
        return out

    def third_order(self, value) -> dict[str, Any]:
        from dataclasses import fields

        from .pathlimits import LimitMargins

        key = "filter.third_order"
        value = self.mapping(value, key, {"grid", "rows", "margins"})
        out: dict[str, Any] = {}
        for name, low, high in (("grid", 10, 10**5), ("rows", 4, 256)):
            if name in value:
                n = value[name]
                if (
                    isinstance(n, bool)
                    or not isinstance(n, int)
                    or not low <= n <= high
                ):
                    raise self.error(
                        f"{key}.{name}",
                        f"expected an integer from {low} to {high}, got {n!r}",
                    )
                out[name] = n
        if "margins" in value:
            names = {f.name for f in fields(LimitMargins)}
            margins = self.mapping(value["margins"], f"{key}.margins", names)
            out["margins"] = {}
            for name, v in margins.items():
                m = self.number(v, f"{key}.margins.{name}", nonnegative=True)
                if m >= 1.0:
                    raise self.error(
                        f"{key}.margins.{name}", f"must be below 1, got {m!r}"
                    )
                out["margins"][name] = m
        return out


#: Deepest nesting of lists in a path or time-law parameter (a YAML file is
#: bounded by its loader; this bounds a dict built in Python, a list that
#: contains itself included).
_MAX_NESTING = 16

#: Parameters of path and time-law classes that are not numbers.
_TEXT_PARAMS = {"frame", "orientation", "ends"}


def _parameters(cls) -> dict[str, bool]:
    """Config parameters of a path or time-law class: ``{name: has_default}``."""
    fn = getattr(cls, "from_config", None) or cls.__init__
    sig = inspect.signature(fn)
    return {
        name: p.default is not inspect.Parameter.empty
        for name, p in sig.parameters.items()
        if name not in ("self", "cls", "robot", "base")
        and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
    }


def _show(value, width: int = 60) -> str:
    """``repr(value)``, cut to ``width`` characters (a 400-digit integer)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _kind(value) -> str:
    if value is None:
        return "nothing"
    return {dict: "a mapping", list: "a list", str: "a string"}.get(
        type(value), type(value).__name__
    ) + ("" if isinstance(value, (dict, list)) else f" ({value!r})")
