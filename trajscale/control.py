"""The computed-torque controller of the paper, eq. (8), and its gains.

``tau = H(q_d) qddot_d + c(q_d, qdot_d) + F qdot_d + g(q_d) + Kp e + Kv edot``
with ``e = q_d - q``, ``edot = qdot_d - qdot``; the output is then saturated
to the joint torque limits (:meth:`trajscale.OnlineScaler.update` does it,
once per period).

Along a path the same torque is ``b1 xddot + b2`` (9), with ``b1``, ``b2``
from :class:`~trajscale.bounds.BoundsEstimator`; :func:`path_torque` uses that
form so that the estimator and the controller share one dynamics
evaluation. :class:`ComputedTorque` evaluates (8) directly, for any desired
trajectory, and is the independent check of the shared form.

Gains come in two forms:

* the paper's per-joint ``Kp`` [N/m or N m/rad] and ``Kv`` [N s/m or
  N m s/rad], acting as joint torques;
* a bandwidth (:func:`bandwidth_gains`): the feedback is weighted by the
  inertia, ``H(q_d) (Kp e + Kv edot)`` with ``Kp = omega^2`` [1/s^2] and
  ``Kv = 2 zeta omega`` [1/s], so that every joint has the closed loop
  ``eddot + 2 zeta omega edot + omega^2 e = 0`` whatever its inertia (its
  viscous friction adds ``H^-1 F`` of damping).

:func:`check_feedback` checks either at build time: the sampled loop must be
stable at the control period at every posture along the path, and stiff
enough to hold the path within a tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .dynamics import coulomb
from .exceptions import ConfigError
from .robot import Robot

__all__ = [
    "DEFAULT_BANDWIDTH",
    "DEFAULT_DAMPING",
    "ComputedTorque",
    "FeedbackProblem",
    "bandwidth_gains",
    "check_feedback",
    "feedback_problem",
    "path_torque",
]

#: Natural frequency of the closed loop when a config gives no gains [rad/s].
DEFAULT_BANDWIDTH = 50.0
#: Damping ratio of the bandwidth form when none is given. Overdamped: the
#: velocity term absorbs the held torque of each period and the velocity
#: steps of an exact stop (measured on the catalogue: the path error is
#: about half that of critical damping, without amplifying the noise).
DEFAULT_DAMPING = 3.0
#: Unmodelled torque :func:`check_feedback` holds the path against, as a
#: fraction of each joint's torque limit.
DISTURBANCE = 0.01
#: Largest static path error :func:`check_feedback` accepts against it, by
#: default [m or rad].
DEFAULT_TOLERANCE = 0.05
#: Postures along the path :func:`check_feedback` samples.
SAMPLES = 65


def path_torque(b1: np.ndarray, b2: np.ndarray, x_ddot: float) -> np.ndarray:
    """Unsaturated computed torque along the path, eq. (9) [N or N m].

    Args:
        b1: ``H(Gamma) Gamma'`` from the estimator.
        b2: ``b2`` of (11), feedback terms included.
        x_ddot: Path acceleration applied over the period [path units/s^2].
    """
    return b1 * x_ddot + b2


def bandwidth_gains(
    n: int, bandwidth: float, damping: float = DEFAULT_DAMPING
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``(Kp, Kv)`` of the inertia-weighted form for ``n`` joints.

    Args:
        n: Number of joints.
        bandwidth: Natural frequency ``omega`` of the closed loop [rad/s]
            (one number, or one per joint).
        damping: Damping ratio ``zeta`` (one number, or one per joint).

    Returns:
        ``Kp = omega^2`` [1/s^2] and ``Kv = 2 zeta omega`` [1/s] per joint,
        for ``inertia_weighted=True``.
    """
    omega = np.broadcast_to(np.asarray(bandwidth, dtype=float), (n,))
    zeta = np.broadcast_to(np.asarray(damping, dtype=float), (n,))
    return tuple((omega * omega).tolist()), tuple((2.0 * zeta * omega).tolist())


class ComputedTorque:
    """Eq. (8) for an arbitrary desired trajectory.

    The feed-forward includes the viscous friction ``F qdot_d`` and the
    Coulomb friction of the desired velocity, ``friction_i sign(qdot_d_i)``
    (:func:`trajscale.dynamics.coulomb`: zero at rest), as
    :class:`~trajscale.bounds.BoundsEstimator`'s ``b2`` (the online torque
    adds the path direction's friction already in the period that starts
    from rest, :meth:`~trajscale.bounds.BoundsEstimator.start_friction`;
    this law has no path to take a direction from); the armature is in
    Pinocchio's RNEA and CRBA.

    Args:
        robot: The robot (model, damping, torque limits).
        kp: Proportional gains per joint [N/m or N m/rad; 1/s^2 weighted].
        kv: Derivative gains per joint [N s/m or N m s/rad; 1/s weighted].
        inertia_weighted: The feedback is ``H(q_d) (Kp e + Kv edot)``.
    """

    def __init__(self, robot: Robot, kp, kv, inertia_weighted: bool = False) -> None:
        self.robot = robot
        self._data = robot.new_data()
        n = robot.n
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (n,)).copy()
        self.kv = np.broadcast_to(np.asarray(kv, dtype=float), (n,)).copy()
        self.inertia_weighted = bool(inertia_weighted)

    def torque(
        self,
        q_d: np.ndarray,
        q_dot_d: np.ndarray,
        q_ddot_d: np.ndarray,
        q: np.ndarray,
        q_dot: np.ndarray,
    ) -> np.ndarray:
        """Unsaturated torque of (8) [N or N m].

        Args:
            q_d: Desired joint positions [m or rad].
            q_dot_d: Desired joint velocities [m/s or rad/s].
            q_ddot_d: Desired joint accelerations [m/s^2 or rad/s^2].
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].
        """
        robot = self.robot
        tau = pin.rnea(robot.model, self._data, q_d, q_dot_d, q_ddot_d)
        fb = self.kp * (q_d - q) + self.kv * (q_dot_d - q_dot)
        if self.inertia_weighted:
            fb = pin.crba(robot.model, self._data, q_d) @ fb
        tau = tau + robot.damping * q_dot_d
        if np.any(robot.friction > 0.0):
            tau = tau + coulomb(robot.friction, np.asarray(q_dot_d, dtype=float))
        return tau + fb


@dataclass(frozen=True)
class FeedbackProblem:
    """Why gains do not suit a robot along a path (:func:`feedback_problem`).

    Attributes:
        kind: ``"unstable"`` (the sampled loop diverges) or ``"weak"`` (it
            lets the path go by more than the tolerance).
        joints: Indices of the joints concerned (the largest components of
            the diverging mode, or the joint that strays farthest).
        x: Path parameter of the posture where it is worst [path units].
        gain: ``"kp"`` or ``"kv"``: the gain to change.
        message: What is wrong, with the figures.
        hint: How to fix it.
    """

    kind: str
    joints: tuple[int, ...]
    x: float
    gain: str
    message: str
    hint: str


def feedback_problem(
    robot: Robot,
    path,
    kp,
    kv,
    period: float,
    *,
    inertia_weighted=False,
    tolerance: float = DEFAULT_TOLERANCE,
    samples: int = SAMPLES,
) -> FeedbackProblem | None:
    """What is wrong with the feedback gains along ``path``, or ``None``.

    The error dynamics of the loop, ``H e_ddot + F e_dot = -K(e_k, edot_k)``
    with the feedback of the sampled state held over each period (the
    plant's friction acting on), are discretised exactly at ``period`` at
    ``samples`` postures along the path; the loop is *unstable* where a
    mode grows (spectral radius above 1). It is *weak* where the static
    error against an unmodelled torque of :data:`DISTURBANCE` of each
    joint's torque limit, ``|K_p^-1| d`` (``|(H K_p)^-1| d`` weighted, any
    signs), exceeds ``tolerance`` [m or rad].

    Args:
        robot: The robot (inertia, friction, torque limits).
        path: The path (postures sampled on ``[0, x_final]``).
        kp: Proportional gains per joint (see :class:`ComputedTorque`).
        kv: Derivative gains per joint.
        period: Control period [s].
        inertia_weighted: As for :class:`~trajscale.OnlineScaler`.
        tolerance: Largest static error accepted [m or rad].
        samples: Postures checked.
    """
    n = robot.n
    kp = np.broadcast_to(np.asarray(kp, dtype=float), (n,))
    kv = np.broadcast_to(np.asarray(kv, dtype=float), (n,))
    weighted = np.broadcast_to(np.asarray(inertia_weighted, dtype=bool), (n,))
    names = robot.joint_names
    data = robot.new_data()
    disturbance = DISTURBANCE * robot.torque_limit
    worst_rho, worst = 0.0, None
    static, x_static = np.zeros(n), np.zeros(n)
    for x in np.linspace(0.0, path.x_final, samples):
        h = pin.crba(robot.model, data, path.evaluate(float(x))[0])
        h = np.triu(h) + np.triu(h, 1).T
        try:
            h_inv = np.linalg.inv(h)
        except np.linalg.LinAlgError:  # a singular posture: not ours to judge
            continue
        # The feedback torque of the state (e, edot): W (Kp e + Kv edot).
        w = np.where(weighted[:, None], h, np.eye(n))
        loop = _sampled_loop(h_inv, robot.damping, w * kp, w * kv, period)
        values, vectors = np.linalg.eig(loop)
        k = int(np.argmax(np.abs(values)))
        rho = float(abs(values[k]))
        if rho > worst_rho:
            worst_rho, worst = rho, (float(x), np.abs(vectors[:n, k]), h)
        # Static error e = (W Kp)^-1 d, the worst signs of d.
        err = (
            np.abs(np.linalg.inv(w * kp)) @ disturbance
            if np.all(kp > 0.0)
            else np.where(kp > 0.0, 0.0, math.inf)
        )
        more = err > static
        static[more], x_static[more] = err[more], x
    if worst is not None and worst_rho > 1.0 + 1e-9:
        x, mode, h = worst
        joints = tuple(int(j) for j in np.flatnonzero(mode >= 0.5 * mode.max()))
        who = ", ".join(names[j] for j in joints)
        lightest = float(np.linalg.eigvalsh(h)[0])
        scale = _stable_scale(robot, h, kp, kv, weighted, period)
        lower = "a bandwidth" if weighted.all() else "gains"
        return FeedbackProblem(
            kind="unstable",
            joints=joints,
            x=x,
            gain="kv",
            message=f"the feedback loop is unstable at the control period of "
            f"{period:g} s: the mode of {who} grows {worst_rho:.4f} times a "
            f"period at x = {x:.4g} (the lightest mode's inertia, the least "
            f"eigenvalue of H, is {lightest:.3g} there)",
            hint=(
                f"{lower} about {1 / scale:.2g} times lower is stable"
                if scale is not None
                else f"lower the {lower}"
            )
            + "; kv T / H must stay well below 2 for every mode (T the "
            "period), a bandwidth well below 1 / T",
        )
    j = int(np.argmax(static))
    unit = "m" if robot.prismatic[j] else "rad"
    if static[j] > tolerance:
        need = static[j] / tolerance
        what = (
            f"a bandwidth at least {math.sqrt(need):.3g} times higher"
            if weighted[j]
            else f"kp of {names[j]} at least {need * kp[j]:.3g}"
            if math.isfinite(need)
            else f"kp of {names[j]} > 0"
        )
        return FeedbackProblem(
            kind="weak",
            joints=(j,),
            x=float(x_static[j]),
            gain="kp",
            message=f"the gains are too weak to hold the path: an unmodelled "
            f"torque of {100 * DISTURBANCE:g} % of the limits moves "
            f"{names[j]} {static[j]:.3g} {unit} off it at x = {x_static[j]:.4g}, "
            f"more than the tolerance of {tolerance:g} {unit}",
            hint=f"give {what}, or raise controller.tolerance",
        )
    return None


def check_feedback(robot: Robot, path, kp, kv, period: float, **options) -> None:
    """Raise if the gains make the loop unstable or too weak (see above).

    Takes the arguments of :func:`feedback_problem`.

    Raises:
        ConfigError: Naming the joints and the gain (``controller.kp`` or
            ``controller.kv``), how far off and how to fix it.
    """
    problem = feedback_problem(robot, path, kp, kv, period, **options)
    if problem is not None:
        raise ConfigError(
            problem.message, key=f"controller.{problem.gain}", hint=problem.hint
        )


def _sampled_loop(h_inv, damping, k_p, k_v, period: float) -> np.ndarray:
    """The transition matrix of ``(e, edot)`` over one period.

    ``H eddot + F edot = -(K_p e_k + K_v edot_k)``, the feedback held over
    the period (zero-order hold), discretised exactly.
    """
    phi, gamma = _hold(h_inv, damping, period)
    return phi - gamma @ np.hstack([k_p, k_v])


def _hold(h_inv, damping, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, gamma)`` of ``H eddot + F edot = u``, ``u`` held a period.

    ``(e, edot)`` one period later is ``phi (e, edot) + gamma u``, exactly
    (``F`` the diagonal viscous friction).
    """
    n = h_inv.shape[0]
    a = np.zeros((3 * n, 3 * n))  # [e, edot, held torque]
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, n : 2 * n] = -h_inv * damping  # H^-1 F (F diagonal)
    a[n : 2 * n, 2 * n :] = h_inv
    step = _expm(a * period)
    return step[: 2 * n, : 2 * n], step[: 2 * n, 2 * n :]


def _stable_scale(robot, h, kp, kv, weighted, period) -> float | None:
    """The largest factor below 1 on the gains that is stable at ``h``.

    Both gains scale by it, or (every joint weighted) the bandwidth does:
    ``Kp`` by its square.
    """
    n = robot.n
    h_inv = np.linalg.inv(h)
    w = np.where(weighted[:, None], h, np.eye(n))
    square = bool(weighted.all())

    def stable(s: float) -> bool:
        k_p, k_v = (s * s if square else s) * w * kp, s * w * kv
        loop = _sampled_loop(h_inv, robot.damping, k_p, k_v, period)
        return float(np.max(np.abs(np.linalg.eigvals(loop)))) <= 1.0

    lo, hi = 1e-6, 1.0
    if not stable(lo):
        return None
    for _ in range(30):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _expm(a: np.ndarray) -> np.ndarray:
    """``exp(a)``: scaling and squaring of a Taylor series (16 terms)."""
    norm = float(np.max(np.sum(np.abs(a), axis=0))) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    a = a / 2.0**s
    out = term = np.eye(a.shape[0])
    for k in range(1, 17):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out
