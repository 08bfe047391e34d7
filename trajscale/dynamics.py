"""Joint dynamics beyond a URDF's inertias: armature, viscous and Coulomb friction.

Per joint ``i`` a :class:`~trajscale.robot.Robot` carries

* ``armature_i`` [kg m^2 or kg]: the rotor inertia reflected at the joint,
  added to the mass matrix's diagonal (``model.armature``, which Pinocchio's
  CRBA, RNEA and ABA include, so every consumer of ``H`` has it);
* ``damping_i`` [N m s/rad or N s/m]: viscous friction ``damping_i qdot_i``;
* ``friction_i`` [N m or N]: Coulomb friction ``friction_i sign(qdot_i)``.

They are read from the model file (URDF ``<dynamics damping friction>``,
MJCF ``armature``, ``damping``, ``frictionloss``) and can be replaced from
the config, ``robot.dynamics: {armature, damping, friction}`` (one number
for every joint or one per joint, each ``>= 0``), or by a named profile of
``robots/dynamics_profiles.yaml`` (``robot.dynamics: NAME`` or ``{profile:
NAME, ...overrides}``), as ``robot.limits`` names a limits profile.

:func:`coulomb` is the friction torque the model side uses (bounds, guard,
viable set, computed torque, observer): ``friction_i sign(v_i)``, zero where
``v_i`` is zero relative to the largest component.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping

import numpy as np

from . import _profiles
from .exceptions import RobotModelError

__all__ = ["DYNAMICS_KEYS", "coulomb", "dynamics_profiles", "resolve_dynamics"]

#: Keys of ``robot.dynamics`` and what they are.
#: The dynamics profiles' file in ``robots/``.
DYNAMICS_PROFILES = "dynamics_profiles.yaml"

DYNAMICS_KEYS = {
    "armature": "rotor inertia reflected at the joint [kg m^2 or kg]",
    "damping": "viscous friction [N m s/rad or N s/m]",
    "friction": "Coulomb friction [N m or N]",
}

#: Relative size below which a velocity component counts as zero in
#: :func:`coulomb` (as the bounds estimator's zero).
ZERO = 1e-12


def coulomb(friction: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """The Coulomb friction torque ``friction_i sign(v_i)`` [N m or N].

    A component of ``velocity`` at most :data:`ZERO` times the largest
    counts as zero (no friction torque): a joint the path does not move is
    not pushed by the rounding of ``Gamma'``.

    Args:
        friction: Coulomb friction per joint [N m or N], ``>= 0``.
        velocity: The direction of motion per joint (any units).
    """
    tiny = ZERO * float(np.max(np.abs(velocity), initial=0.0))
    sign = np.where(velocity > tiny, 1.0, np.where(velocity < -tiny, -1.0, 0.0))
    return friction * sign


def dynamics_profiles() -> dict[str, str]:
    """Named dynamics profiles: ``{name: description}``.

    A config uses one as ``robot.dynamics: NAME``, or ``robot.dynamics:
    {profile: NAME, ...}`` with overrides.
    """
    return _profiles.descriptions(DYNAMICS_PROFILES)


def _profile(name: str, robot_name: str, n: int) -> dict:
    return _profiles.values(DYNAMICS_PROFILES, "dynamics", name, robot_name, n)


def resolve_dynamics(
    spec: str | Mapping | None, robot_name: str, joint_names: list[str]
) -> dict[str, np.ndarray]:
    """The per-joint values ``robot.dynamics`` gives, checked.

    Args:
        spec: A profile name, a mapping of :data:`DYNAMICS_KEYS` (with an
            optional ``profile`` whose values it overrides), or ``None``.
        robot_name: The robot's name, for messages.
        joint_names: Its joints, in model order.

    Returns:
        ``{key: array of shape (n,)}`` for the keys given (the others keep
        the model file's values).

    Raises:
        RobotModelError: An unknown profile or key, a profile for another
            number of joints, a wrong number of values, or a value that is
            not finite and ``>= 0``; naming the ``robot.dynamics`` field.
    """
    if spec is None:
        return {}
    n = len(joint_names)
    given = {"profile": spec} if isinstance(spec, str) else dict(spec)
    profile = given.pop("profile", None)
    values = {} if profile is None else _profile(str(profile), robot_name, n)
    values.update({k: v for k, v in given.items() if v is not None})
    out = {}
    for key, value in values.items():
        field = f"robot.dynamics.{key}"
        if key not in DYNAMICS_KEYS:
            close = difflib.get_close_matches(key, list(DYNAMICS_KEYS), n=1)
            raise RobotModelError(
                f"unknown dynamics parameter '{key}'",
                key=field,
                hint=f"did you mean '{close[0]}'?"
                if close
                else "parameters: " + ", ".join(DYNAMICS_KEYS),
            )
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            arr = np.array([np.nan])
        if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
            raise RobotModelError(
                f"expected a number or a list of {n} numbers, got {value!r}",
                key=field,
                hint=f"one per joint, in the order {', '.join(joint_names)}",
            )
        arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
        bad = [
            f"{j} ({v:g})"
            for j, v in zip(joint_names, arr, strict=True)
            if not (np.isfinite(v) and v >= 0.0)
        ]
        if bad:
            raise RobotModelError(
                f"robot '{robot_name}' has {key} values that are not finite "
                "and >= 0 for " + ", ".join(bad),
                key=field,
                hint=f"{key}: {DYNAMICS_KEYS[key]}, a number >= 0 or one per joint",
            )
        out[key] = arr
    return out
