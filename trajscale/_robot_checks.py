"""The checks of a built robot model and of its limits, naming joint and key.

:func:`trajscale.robot.load_robot` runs them on every model it builds: the
joints are one-degree-of-freedom ones, at most :data:`MAX_JOINTS`, each
moving joint carries mass, and every limit (the URDF's or a run's
override, :data:`LIMIT_KEYS`, :data:`HIGHER_ORDER_LIMITS`) is one that a
scaling run can use.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .exceptions import RobotModelError

#: Most moving joints of a robot (several robots together included).
MAX_JOINTS = 100

#: Limits a run can override, with the URDF attribute each replaces.
LIMIT_KEYS = {
    "torque_limit": "effort",
    "velocity_limit": "velocity",
    "position_lower": "lower",
    "position_upper": "upper",
    "damping": "dynamics damping",
}

#: Limits beyond URDF (``robot.limits`` keys, then the :class:`Robot`
#: attribute): none means unlimited. Any of them turns the third-order
#: scaling on.
HIGHER_ORDER_LIMITS = {
    "acceleration": "acceleration_limit",
    "jerk": "jerk_limit",
    "torque_rate": "torque_rate_limit",
}


def _check_joints(model: pin.Model, name: str) -> None:
    bad = [
        model.names[i]
        for i in range(1, model.njoints)
        if model.joints[i].nq != 1 or model.joints[i].nv != 1
    ]
    if bad or model.nq != model.nv:
        raise RobotModelError(
            f"robot '{name}' has joints that are not 1-DoF revolute or prismatic: "
            + ", ".join(bad),
            key="robot.locked_joints",
            hint="lock them (robot.locked_joints) or use a fixed-base model",
        )
    if model.nv == 0:
        raise RobotModelError(f"robot '{name}' has no moving joint", key="robot")
    _check_size(model.nv, name)


def _check_claim(entry: dict, model: pin.Model, name: str, urdf, locked) -> None:
    """The registry's robot is the one it claims: the URDF's name, its joints."""
    claims = {"model": model.name, "joints": model.nv}
    for what, actual in claims.items():
        claimed = entry.get(what)
        if claimed is None or claimed == actual or (what == "joints" and locked):
            continue
        raise RobotModelError(
            f"example-robot-data's '{name}' loads {urdf}, whose {what} is "
            f"{actual!r}, not the {claimed!r} of trajscale's registry",
            key="robot.urdf",
            hint="a change in example-robot-data: report it (robots/"
            "example_robot_data.yaml)",
        )


def _check_size(n: int, name: str) -> None:
    """At most :data:`MAX_JOINTS` joints: Pinocchio's data grows as ``n^3``."""
    if n > MAX_JOINTS:
        raise RobotModelError(
            f"robot '{name}' has {n} moving joints, more than the {MAX_JOINTS} "
            f"trajscale simulates (Pinocchio's data for n joints takes about "
            f"n^3 x 32 bytes: {n**3 * 32 / 2**30:.2g} GiB for {n}, and every "
            "run holds several)",
            key="robot.locked_joints",
            hint="lock the joints the path does not move (robot.locked_joints)",
        )


def _check_masses(model: pin.Model, name: str) -> None:
    """Refuse a robot whose joint-space inertia ``H(q)`` is singular.

    ``H`` is sampled at the neutral posture (within the position limits) and
    at two seeded random ones: a robot is refused only if ``H`` is singular
    at all three (a posture where it happens to be is not a robot's fault),
    naming the joints that move nothing.
    """
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    limited = np.isfinite(lo) & np.isfinite(hi) & (lo < hi)
    lo = np.where(limited, lo, -np.pi)
    hi = np.where(limited, hi, np.pi)
    rng = np.random.default_rng(0)
    postures = [np.clip(pin.neutral(model), lo, hi)]
    postures += [rng.uniform(lo, hi) for _ in range(2)]
    data = model.createData()
    idle = np.ones(model.nv, dtype=bool)
    for q in postures:
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        diag = np.diag(mass)
        scale = float(np.max(np.abs(diag)))
        idle &= diag <= 1e-12 * max(scale, 1e-300)
        moments = np.linalg.eigvalsh(mass) if np.all(np.isfinite(mass)) else [0.0]
        if scale > 0.0 and moments[0] > 1e-12 * scale:
            return
    names = [model.names[int(j) + 1] for j in np.flatnonzero(idle)]
    what = (
        (
            f"joints {', '.join(names)} move"
            if len(names) > 1
            else f"joint {names[0]} moves"
        )
        + " no mass: the links carried have no mass, or no inertia about the axis"
        if names
        else "its joint-space inertia H(q) is singular (joints that move the "
        "same masses the same way)"
    )
    raise RobotModelError(
        f"robot '{name}' cannot be simulated: {what}",
        key="robot.urdf",
        hint="give the links an <inertial> with mass > 0 and a positive inertia",
    )


def _per_joint(value, n: int, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
        raise RobotModelError(
            f"expected a number or a list of {n} numbers, got {value!r}", key=key
        )
    return np.full(n, float(arr)) if arr.ndim == 0 else arr.copy()


def _check_limits(values, joint_names, name, overrides, kind="URDF") -> None:
    for key in HIGHER_ORDER_LIMITS:
        arr = values[key]
        bad = [
            f"{j} ({v:g})"
            for j, v in zip(joint_names, arr, strict=True)
            if not (v > 0.0)  # inf: no limit
        ]
        if bad:
            raise RobotModelError(
                f"robot '{name}' has {key.replace('_', ' ')} limits that are not "
                "> 0 for " + ", ".join(bad),
                key=f"robot.limits.{key}",
                hint="give a number > 0, one per joint, or leave the limit out",
            )
    for key, positive in (("torque_limit", True), ("velocity_limit", True)):
        arr = values[key]
        bad = [
            f"{j} ({v:g})"
            for j, v in zip(joint_names, arr, strict=True)
            if not (np.isfinite(v) and v > 0.0)
        ]
        if bad and positive:
            given = (
                "given"
                if key in overrides
                else f"read from the URDF '{LIMIT_KEYS[key]}'"
                if kind == "URDF"
                else f"none in the {kind}, which has no {LIMIT_KEYS[key]} limits"
            )
            raise RobotModelError(
                f"robot '{name}' has no usable {key.replace('_', ' ')} for "
                + ", ".join(bad)
                + f" ({given}); the scaling needs finite limits > 0",
                key=f"robot.limits.{key}",
                hint=f"set robot.limits.{key} to a number or one per joint",
            )
    damping = values["damping"]
    if not np.all(np.isfinite(damping) & (damping >= 0.0)):
        raise RobotModelError(
            f"damping must be finite and >= 0, got {damping.tolist()}",
            key="robot.limits.damping",
        )
    lo, hi = values["position_lower"], values["position_upper"]
    if np.any(np.isnan(lo) | np.isnan(hi)) or np.any(lo > hi):
        raise RobotModelError(
            f"position limits must satisfy lower <= upper, got lower {lo.tolist()} "
            f"and upper {hi.tolist()}",
            key="robot.limits.position_lower",
        )
    if np.any(lo == np.inf) or np.any(hi == -np.inf):
        raise RobotModelError(
            "a lower position limit of +inf or an upper one of -inf leaves no "
            f"position, got lower {lo.tolist()} and upper {hi.tolist()}",
            key="robot.limits.position_lower"
            if np.any(lo == np.inf)
            else "robot.limits.position_upper",
            hint="no limit is -inf below and +inf above",
        )
