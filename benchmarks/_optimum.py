"""Offline reference optimum of a rest-to-rest motion along a path (issue 9).

The figures an online scaler is measured against, for the limits of issue 9:
joint velocity, acceleration, jerk, torque and torque rate.

* :func:`topp_ra_time` is TOPP-RA (toppra) under torque, joint velocity and,
  optionally, joint acceleration limits: the time-optimal motion without
  jerk, a lower bound ``T*`` of any motion that also limits jerk.
* :func:`collocation_time` is a direct collocation of the minimum-time path
  parametrization in CasADi with IPOPT, with every limit: joint velocity,
  acceleration and jerk, torque, and torque rate.
* :func:`check_motion` resamples a motion finely and measures the worst
  ratio of each quantity to its limit, with Pinocchio directly (no table of
  the optimisation), so that "every limit held" is measured, not assumed.

The path ``q = Gamma(x)`` is any :class:`trajscale.Path`; its third
derivative ``Gamma'''`` is :func:`third_derivative`: exact for the splines
(``6 c3`` of each cubic segment, piecewise constant), the ellipse and the
segment, by differences of ``Gamma''`` otherwise.

Run ``python benchmarks/_optimum.py`` for the table of the Panda line and
the paper's XY ellipse (needs the ``bench`` extra: toppra and casadi).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint

from trajscale import Ellipse, Path, Robot, Segment, Spline
from trajscale.path import Stacked

#: The Franka Panda's published joint limits (velocity [rad/s], acceleration
#: [rad/s^2], jerk [rad/s^3], torque [N m], torque rate [N m/s]).
PANDA_LIMITS = {
    "velocity": [2.175] * 4 + [2.61] * 3,
    "acceleration": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
    "jerk": [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
    "torque": [87.0] * 4 + [12.0] * 3,
    "torque_rate": [1000.0] * 7,
}

_QUANTITIES = ("velocity", "acceleration", "jerk", "torque", "torque_rate")

#: Default grids: TOPP-RA's (its time converges from above in the grid, to
#: about 1e-4 here) and the collocation's (to about 2e-5).
TOPPRA_GRID = 16000
COLLOCATION_GRID = 2000


@dataclass
class Limits:
    """Joint limits, one value per joint; None for a limit not imposed.

    Attributes:
        velocity: ``|qdot_i|`` [m/s or rad/s].
        acceleration: ``|qddot_i|`` [m/s^2 or rad/s^2].
        jerk: ``|qdddot_i|`` [m/s^3 or rad/s^3].
        torque: ``|tau_i|`` [N or N m], ``tau`` the inverse dynamics plus the
            viscous friction ``F qdot``.
        torque_rate: ``|d tau_i / dt|`` [N/s or N m/s].
    """

    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    jerk: np.ndarray | None = None
    torque: np.ndarray | None = None
    torque_rate: np.ndarray | None = None

    @classmethod
    def of(cls, robot: Robot, **limits) -> Limits:
        """The robot's torque and velocity limits with ``limits`` over them.

        Args:
            robot: Gives ``torque`` and ``velocity`` unless ``limits`` does.
            **limits: Any field of :class:`Limits`: one number for every
                joint or one per joint; None leaves it out.

        Raises:
            ValueError: An unknown name, or a value of the wrong size, not
                finite or not positive.
        """
        values = {"velocity": robot.velocity_limit, "torque": robot.torque_limit}
        for name, value in limits.items():
            if name not in _QUANTITIES:
                raise ValueError(f"unknown limit {name!r}: expected {_QUANTITIES}")
            values[name] = value
        out = {}
        for name, value in values.items():
            if value is None:
                continue
            try:
                arr = np.broadcast_to(np.asarray(value, dtype=float), (robot.n,))
            except (TypeError, ValueError):
                raise ValueError(
                    f"limit {name} = {value!r}: expected one number or {robot.n}"
                ) from None
            if not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
                raise ValueError(f"limit {name} = {value!r}: expected finite, > 0")
            out[name] = arr.copy()
        return cls(**out)

    def items(self):
        """``(name, limit)`` of the limits imposed, in a fixed order."""
        return [
            (k, getattr(self, k)) for k in _QUANTITIES if getattr(self, k) is not None
        ]


@dataclass
class Optimum:
    """A time-optimal rest-to-rest motion along a path.

    The motion is ``x(t)`` on the nodes ``t`` with, between two nodes, the
    constant path jerk ``x_dddot`` of the collocation, or the constant path
    acceleration of TOPP-RA (``x_dddot`` zero, ``x_ddot`` the acceleration of
    the interval starting at the node).

    Attributes:
        duration: Traversal time [s].
        method: ``"toppra"`` or ``"collocation"``.
        grid: Number of path intervals of the discretisation.
        solve_time: Wall time [s]: TOPP-RA's run; the collocation's whole
            solve (its TOPP-RA start, coarser grids, tables, IPOPT), the
            final check excluded.
        status: The solver's return status.
        t: Times of the nodes [s].
        x: Path parameter of the nodes [path units].
        x_dot: Path velocity [path units/s] at the nodes.
        x_ddot: Path acceleration [path units/s^2] at the nodes.
        x_dddot: Path jerk [path units/s^3] on each interval.
        ratios: Worst ``|value| / limit`` of each limit imposed, over the
            motion resampled finely (:func:`check_motion`).
        worst_at: Where each worst ratio is, the time [s].
        third: How ``Gamma'''`` was obtained (:func:`third_derivative`).
        iterations: IPOPT iterations, over all rounds (0 for TOPP-RA).
        rounds: IPOPT solves (constraint generation).
        rows: Inequality rows in the last solve, of all the discretisation's.
        loose_duration: With ``strict``, the duration before the limits
            were shrunk (limits held at the checkpoints only) [s]; None if
            nothing was shrunk.
    """

    duration: float
    method: str
    grid: int
    solve_time: float
    status: str
    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    x_dddot: np.ndarray
    ratios: dict[str, float] = field(default_factory=dict)
    worst_at: dict[str, float] = field(default_factory=dict)
    third: str = ""
    iterations: int = 0
    rounds: int = 0
    rows: tuple[int, int] = (0, 0)
    loose_duration: float | None = None


# --------------------------------------------------------------------------
# The path's third derivative


_DIFFERENCES = "one-sided differences of Gamma'' over 1e-6 of the path"


def third_derivative(
    path: Path, xs: np.ndarray, side: int = 1
) -> tuple[np.ndarray, str]:
    """``Gamma'''(xs)`` [joint units per path unit^3], shape ``(len(xs), n)``.

    Args:
        path: The path.
        xs: Path parameters [path units].
        side: Where ``Gamma'''`` jumps (a spline's knots), the value on the
            right (``+1``) or on the left (``-1``) of the point.

    Returns:
        The values and how they were obtained, a sentence: exact (a spline's
        ``6 c3`` per segment, the ellipse's ``-Gamma'``, the segment's 0) or
        one-sided differences of ``Gamma''`` over 1e-6 of the path, on the
        side asked, for any other path.
    """
    xs = np.asarray(xs, dtype=float)
    if isinstance(path, Spline):  # CartesianPath too: the IK spline
        knots = path.knots
        idx = np.searchsorted(knots, xs, side="right" if side > 0 else "left") - 1
        idx = np.clip(idx, 0, knots.size - 2)
        return 6.0 * path._coef[idx, 3], "exact: 6 c3 of the spline's segments"
    if isinstance(path, Ellipse):
        return -path.sample(xs)[1], "exact: the ellipse's -Gamma'"
    if isinstance(path, Segment):
        return np.zeros((xs.size, path.n)), "exact: 0 on a segment"
    if isinstance(path, Stacked):
        parts = [third_derivative(p, xs, side) for p in path.parts]
        how = "; ".join(sorted({h for _, h in parts}))
        return np.hstack([v for v, _ in parts]), how
    h = 1e-6 * path.x_final * (1 if side > 0 else -1)
    return (path.sample(xs + h)[2] - path.sample(xs)[2]) / h, _DIFFERENCES


def _discontinuities(path: Path) -> np.ndarray:
    """Interior points of ``(0, x_final)`` where ``Gamma'''`` jumps."""
    if isinstance(path, Spline):
        return np.asarray(path.knots[1:-1], dtype=float)
    if isinstance(path, Stacked):
        pts = [_discontinuities(p) for p in path.parts]
        return np.unique(np.concatenate(pts)) if pts else np.empty(0)
    return np.empty(0)


# --------------------------------------------------------------------------
# Dynamics along the path


@dataclass
class PathDynamics:
    """The dynamics along the path at nodes ``xs``, arrays ``(m, n)``.

    ``tau = A xddot + B xdot^2 + G + Fr xdot`` with ``A = H Gamma'``
    (``acc_coef``), ``B = H Gamma'' + C(Gamma, Gamma') Gamma'``
    (``vel2_coef``), ``G`` the gravity torque (``gravity``) and ``Fr = F
    Gamma'`` the viscous friction (``friction``). Along a motion ``x(t)``,
    ``d tau / dt = A xdddot + (A' + 2 B) xdot xddot + B' xdot^3 + G' xdot
    + Fr' xdot^2 + Fr xddot``, ``'`` the derivative in ``x`` (the ``d_``
    fields), ``Fr' = F Gamma''``. ``B'`` holds ``H Gamma'''`` and jumps where
    ``Gamma'''`` does: ``d_vel2_coef_right`` and ``_left`` are its two sides,
    as ``d3_right`` and ``d3_left`` are those of ``Gamma'''`` (``d1``, ``d2``:
    ``Gamma'``, ``Gamma''``; ``q``: ``Gamma``). ``third`` says how
    ``Gamma'''`` was obtained (:func:`third_derivative`).
    """

    xs: np.ndarray
    q: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    d3_right: np.ndarray
    d3_left: np.ndarray
    acc_coef: np.ndarray
    vel2_coef: np.ndarray
    gravity: np.ndarray
    friction: np.ndarray
    d_acc_coef: np.ndarray
    d_vel2_coef_right: np.ndarray
    d_vel2_coef_left: np.ndarray
    d_gravity: np.ndarray
    d_friction: np.ndarray
    third: str


def path_dynamics(robot: Robot, path: Path, xs: np.ndarray) -> PathDynamics:
    """:class:`PathDynamics` at ``xs``, from Pinocchio's RNEA and derivatives.

    ``G' = dg/dq Gamma'``; ``A' = d(H w)/dq Gamma' + H Gamma''`` at
    ``w = Gamma'``; ``B' = d rnea/dq Gamma' + d rnea/dv Gamma'' + H Gamma'''
    - G'`` at ``(Gamma, Gamma', Gamma'')``: exact (no differences) given
    ``Gamma'''``.
    """
    model, data = robot.model, robot.new_data()
    xs = np.asarray(xs, dtype=float)
    q, d1, d2 = path.sample(xs)
    d3r, how = third_derivative(path, xs, +1)
    d3l, _ = third_derivative(path, xs, -1)
    m, n = q.shape
    out = {k: np.empty((m, n)) for k in ("A", "B", "G", "dA", "dBr", "dBl", "dG")}
    zero = np.zeros(n)
    for i in range(m):
        g = pin.rnea(model, data, q[i], zero, zero)
        dg_dq = pin.computeRNEADerivatives(model, data, q[i], zero, zero)[0].copy()
        hw = pin.rnea(model, data, q[i], zero, d1[i]) - g
        dhw_dq = pin.computeRNEADerivatives(model, data, q[i], zero, d1[i])[0] - dg_dq
        tau = pin.rnea(model, data, q[i], d1[i], d2[i])
        dq_, dv_, h = pin.computeRNEADerivatives(model, data, q[i], d1[i], d2[i])
        out["G"][i] = g
        out["A"][i] = hw
        out["B"][i] = tau - g
        out["dG"][i] = dg_dq @ d1[i]
        out["dA"][i] = dhw_dq @ d1[i] + h @ d2[i]
        db = dq_ @ d1[i] + dv_ @ d2[i] - out["dG"][i]
        out["dBr"][i] = db + h @ d3r[i]
        out["dBl"][i] = db + h @ d3l[i]
    F = robot.damping
    return PathDynamics(
        xs, q, d1, d2, d3r, d3l, out["A"], out["B"], out["G"], F * d1,
        out["dA"], out["dBr"], out["dBl"], out["dG"], F * d2, how,
    )  # fmt: skip


# --------------------------------------------------------------------------
# Checking a motion


def joint_motion(
    robot: Robot, path: Path, opt: Optimum, *, samples: int = 8
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The joint motion of ``opt``, resampled finely.

    Each interval between two nodes is resampled at ``samples + 1`` evenly
    spaced instants, its ends included, with the exact polynomial motion of
    the interval (constant jerk ``opt.x_dddot``). Joint velocity,
    acceleration and jerk come from ``Gamma``, ``Gamma'``, ``Gamma''``,
    ``Gamma'''`` at ``x(t)`` (``Gamma'''`` of the interval's side at its
    ends), torque ``rnea(q, qdot, qddot) + F qdot`` and torque rate
    ``dtau/dq qdot + dtau/dv qddot + H qdddot + F qddot`` from Pinocchio, not
    from the optimisation's tables.

    Returns:
        The instants ``t`` [s], shape ``(S,)``, and ``{name: values}`` with
        shape ``(S, n)`` for ``velocity``, ``acceleration``, ``jerk``,
        ``torque`` and ``torque_rate`` (joint units as in :class:`Limits`).
    """
    model, data = robot.model, robot.new_data()
    dt = np.diff(opt.t)
    frac = np.linspace(0.0, 1.0, samples + 1)
    tau_ = dt[:, None] * frac  # (N, S)
    x0, v0, a0, j = (opt.x[:-1, None], opt.x_dot[:-1, None], opt.x_ddot[:-1, None],
                     opt.x_dddot[:, None])  # fmt: skip
    x = x0 + v0 * tau_ + a0 * tau_**2 / 2 + j * tau_**3 / 6
    v = v0 + a0 * tau_ + j * tau_**2 / 2
    a = a0 + j * tau_
    jj = np.broadcast_to(j, x.shape)
    # Keep every sample on its interval's side of the nodes (Gamma''' jumps).
    x = np.clip(x, opt.x[:-1, None], opt.x[1:, None])
    xf, vf, af, jf = (arr.ravel() for arr in (x, v, a, jj))
    q, d1, d2 = path.sample(xf)
    d3r, _ = third_derivative(path, xf, +1)
    d3l, _ = third_derivative(path, xf, -1)
    at_end = np.broadcast_to(frac == 1.0, x.shape).ravel()
    d3 = np.where(at_end[:, None], d3l, d3r)
    qd = d1 * vf[:, None]
    qdd = d1 * af[:, None] + d2 * vf[:, None] ** 2
    qddd = d1 * jf[:, None] + 3 * d2 * (vf * af)[:, None] + d3 * vf[:, None] ** 3
    F = robot.damping
    tau = np.empty_like(q)
    rate = np.empty_like(q)
    for i in range(xf.size):
        dq_, dv_, h = pin.computeRNEADerivatives(model, data, q[i], qd[i], qdd[i])
        tau[i] = pin.rnea(model, data, q[i], qd[i], qdd[i]) + F * qd[i]
        rate[i] = dq_ @ qd[i] + dv_ @ qdd[i] + h @ qddd[i] + F * qdd[i]
    values = {
        "velocity": qd,
        "acceleration": qdd,
        "jerk": qddd,
        "torque": tau,
        "torque_rate": rate,
    }
    return (opt.t[:-1, None] + tau_).ravel(), values


def check_motion(
    robot: Robot,
    path: Path,
    limits: Limits,
    opt: Optimum,
    *,
    samples: int = 8,
) -> dict[str, tuple[float, np.ndarray, float]]:
    """Worst ``|value_i| / limit_i`` of each limit over the whole motion.

    On the motion resampled by :func:`joint_motion`.

    Returns:
        ``{name: (ratio, per_joint, t)}`` for each limit imposed: the worst
        ratio, the worst of each joint, and the instant [s] of the worst.
    """
    ts, values = joint_motion(robot, path, opt, samples=samples)
    out = {}
    for name, limit in limits.items():
        r = np.abs(values[name]) / limit
        k = int(np.argmax(r.max(axis=1)))
        out[name] = (float(r[k].max()), r.max(axis=0), float(ts[k]))
    return out


def _set_check(opt: Optimum, check: dict) -> None:
    opt.ratios = {k: r for k, (r, _, _) in check.items()}
    opt.worst_at = {k: t for k, (_, _, t) in check.items()}


# --------------------------------------------------------------------------
# TOPP-RA


class _ToppraPath(toppra.interpolator.AbstractGeometricPath):
    """A trajscale :class:`~trajscale.Path` as a toppra geometric path."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __call__(self, path_positions, order: int = 0):
        scalar = np.ndim(path_positions) == 0
        xs = np.atleast_1d(np.asarray(path_positions, dtype=float))
        out = self._path.sample(xs)[order]
        return out[0] if scalar else out

    @property
    def dof(self) -> int:
        return self._path.n

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self._path.x_final])


def topp_ra_time(
    robot: Robot,
    path: Path,
    *,
    acceleration=None,
    grid: int = TOPPRA_GRID,
    check: bool = True,
) -> Optimum:
    """TOPP-RA's minimum rest-to-rest time under torque, velocity, acceleration.

    The torque and joint velocity limits are the robot's; the torque is
    Pinocchio's RNEA, without the viscous friction (toppra's torque model has
    no term linear in ``xdot``). Interpolation discretisation on ``grid``
    equal intervals, output at constant path acceleration per interval
    (as ``_peers.toppra_min_time``).

    Args:
        robot: The robot and its torque and velocity limits.
        path: The path, on ``[0, x_final]``.
        acceleration: Joint acceleration limits [m/s^2 or rad/s^2], one
            number or one per joint; None for none.
        grid: Number of equal intervals of the path. The time converges
            from above in ``grid``, slowly where ``Gamma''`` is large (the
            Panda line with acceleration limits: 1.0483 s on 1000 intervals,
            1.0470 s on 3000, 1.0465 s on 16000, 1.0464 s on 32000; the CLI
            prints this refinement): the default is within about 1e-4 of the
            limit, a lower bound to that.
        check: Measure :attr:`Optimum.ratios` (velocity, acceleration if
            given, torque with the friction) on 4 samples per interval.

    Returns:
        The :class:`Optimum`; ``x_dddot`` is zero (the acceleration jumps at
        the nodes).

    Raises:
        RuntimeError: TOPP-RA found no parametrisation.
    """
    limits = Limits.of(robot, acceleration=acceleration)
    opt = _toppra(robot, path, limits, grid)
    if check:
        _set_check(opt, check_motion(robot, path, limits, opt, samples=4))
    return opt


def _toppra(robot: Robot, path: Path, limits: Limits, grid: int) -> Optimum:
    """TOPP-RA under ``limits``' velocity, torque and acceleration (if any)."""
    model, data = robot.model, robot.new_data()

    def inverse_dynamics(q, v, a):
        return pin.rnea(model, data, q, v, a)

    tau, vel = limits.torque, limits.velocity
    interp = toppra.constraint.DiscretizationType.Interpolation
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.c_[-vel, vel]),
        toppra.constraint.JointTorqueConstraint(
            inverse_dynamics, np.c_[-tau, tau], np.zeros(robot.n),
            discretization_scheme=interp,
        ),
    ]  # fmt: skip
    if limits.acceleration is not None:
        acc = limits.acceleration
        constraints.append(
            toppra.constraint.JointAccelerationConstraint(
                np.c_[-acc, acc], discretization_scheme=interp
            )
        )
    start = time.perf_counter()
    instance = toppra.algorithm.TOPPRA(
        constraints,
        _ToppraPath(path),
        gridpoints=np.linspace(0.0, path.x_final, grid + 1),
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    solve_time = time.perf_counter() - start
    pd = instance.problem_data
    if trajectory is None:
        raise RuntimeError(f"TOPP-RA found no parametrisation: {pd.return_code}")
    xs = np.asarray(pd.gridpoints, dtype=float).ravel()
    v = np.asarray(pd.sd_vec, dtype=float).ravel()
    dt = 2.0 * np.diff(xs) / (v[:-1] + v[1:])
    acc_int = np.diff(v) / dt
    opt = Optimum(
        duration=float(dt.sum()),
        method="toppra",
        grid=grid,
        solve_time=solve_time,
        status=str(pd.return_code),
        t=np.r_[0.0, np.cumsum(dt)],
        x=xs,
        x_dot=v,
        x_ddot=np.r_[acc_int, 0.0],
        x_dddot=np.zeros(grid),
        third="",
    )
    if abs(opt.duration - trajectory.duration) > 1e-9 * opt.duration:
        raise RuntimeError(
            f"toppra's duration {trajectory.duration} differs from its grid's "
            f"{opt.duration}"
        )
    return opt


# --------------------------------------------------------------------------
# Direct collocation


LINEAR_SOLVER = "mumps"
PRINT_LEVEL = 0
_ACTIVE = 0.5  # (quantity, joint) kept: |value| / limit this somewhere
_ROW_TOL = 1e-6  # a row left out is violated beyond this
_END_REFINE = 50.0
_COARSEST = 250  # intervals, the coarsest grid of the sequencing
_END_GROWTH = 0.2
_STRICT_ROUNDS = 3
_STRICT_TOL = 1e-6


def _nodes(path: Path, guess: Optimum, grid: int) -> np.ndarray:
    """``grid`` intervals even in ``x / x_final + t(x) / T`` along ``guess``.

    So that no interval is long in either path length or time. Every point
    where ``Gamma'''`` jumps becomes a node: it replaces the nearest node if
    that one is closer than half the spacing there, else it is added.
    """
    # The guess densely, with its exact motion in each interval (x ~ t^2 or
    # t^3 at the ends), then x at evenly spaced sigma.
    frac = np.linspace(0.0, 1.0, 33)[:-1]
    tau = np.diff(guess.t)[:, None] * frac
    x = (
        guess.x[:-1, None]
        + guess.x_dot[:-1, None] * tau
        + guess.x_ddot[:-1, None] * tau**2 / 2
        + guess.x_dddot[:, None] * tau**3 / 6
    )
    x = np.r_[np.minimum(x, path.x_final).ravel(), path.x_final]
    t = np.r_[(guess.t[:-1, None] + tau).ravel(), guess.duration]
    T = guess.duration
    # Finer towards both ends, where the motion starts from rest and stops:
    # there the spacing in time grows from T / grid / _END_REFINE at about
    # _END_GROWTH per interval up to the regular T / grid.
    h_min = T / grid / _END_REFINE
    ends = np.log1p(_END_GROWTH * t / h_min) - np.log1p(_END_GROWTH * (T - t) / h_min)
    sigma = x / path.x_final + t / T + 2.0 / grid / _END_GROWTH * ends
    xs = np.interp(np.linspace(sigma[0], sigma[-1], grid + 1), sigma, x)
    xs[0], xs[-1] = 0.0, path.x_final
    jumps = _discontinuities(path)
    jumps = jumps[(jumps > 0.0) & (jumps < path.x_final)]
    if jumps.size:
        k = np.clip(np.searchsorted(xs, jumps), 1, grid)
        near = np.where(jumps - xs[k - 1] < xs[k] - jumps, k - 1, k)
        spacing = 0.5 * (xs[np.minimum(near + 1, grid)] - xs[np.maximum(near - 1, 0)])
        close = np.abs(xs[near] - jumps) < 0.5 * spacing
        keep = np.ones(xs.size, dtype=bool)
        keep[near[close & (near > 0) & (near < grid)]] = False
        xs = np.union1d(xs[keep], jumps)
    return xs


def _state_at(opt: Optimum, xq: np.ndarray):
    """Time [s], ``xdot`` and ``xddot`` of the motion ``opt`` where it passes ``xq``.

    Exact: in the interval of each point, the root of the cubic ``x(t)``
    (increasing, as ``xdot >= 0``), by bisection.
    """
    k = np.clip(np.searchsorted(opt.x, xq, side="right") - 1, 0, opt.x.size - 2)
    x0, v, a, j = opt.x[k], opt.x_dot[k], opt.x_ddot[k], opt.x_dddot[k]
    lo, hi = np.zeros(xq.size), np.diff(opt.t)[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = x0 + v * mid + a * mid**2 / 2 + j * mid**3 / 6 < xq
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    tau = 0.5 * (lo + hi)
    return opt.t[k] + tau, v + a * tau + j * tau**2 / 2, a + j * tau


class _Collocation:
    """The discretised problem on the nodes ``xs`` (see :func:`collocation_time`).

    One CasADi function of one interval, mapped over the ``N`` intervals: its
    unknowns ``z = [xdot_k, xddot_k, xdot_k+1, xddot_k+1, dt_k, xdddot_k,
    theta_k]`` (scaled), ``theta`` the fractions of the interval's duration
    where it reaches its interior points, and its parameters the path
    dynamics at the interval's two ends (on its side of the knots) and
    interior points. The unknowns of the problem ``w`` are ``[xdot / v_ref
    (N + 1), xddot / a_ref (N + 1), dt / dt_ref (N), xdddot / j_ref (N),
    theta (N m)]``.
    """

    def __init__(self, robot, path, limits, xs, inner, T0):
        self.xs, self.limits = xs, limits
        N, n = xs.size - 1, robot.n
        self.N = N
        dx = np.diff(xs)
        self.dx = dx
        D = path_dynamics(robot, path, xs)
        self.third = D.third
        X0 = path.x_final
        self.v_ref, self.a_ref, self.dt_ref = X0 / T0, X0 / T0**2, T0 / N
        if limits.jerk is not None:
            reach = limits.jerk / np.maximum(np.abs(D.d1), 1e-9)
            self.j_ref = float(np.median(reach.min(axis=1)))
        else:
            self.j_ref = self.a_ref / self.dt_ref
        v_ref, a_ref, dt_ref, j_ref = self.v_ref, self.a_ref, self.dt_ref, self.j_ref
        self.fracs = fracs = np.asarray(inner, dtype=float)
        m = fracs.size
        P = path_dynamics(robot, path, (xs[:-1, None] + dx[:, None] * fracs).ravel())

        # Parameters of each interval: its length, then the tables of its
        # left end, right end and interior points, each 11 rows of n.
        def tables(T, k, side):
            right = side > 0
            cols = (
                T.d1, T.d2, T.d3_right if right else T.d3_left,
                T.acc_coef, T.vel2_coef, T.gravity, T.friction, T.d_acc_coef,
                T.d_vel2_coef_right if right else T.d_vel2_coef_left,
                T.d_gravity, T.d_friction,
            )  # fmt: skip
            return np.hstack([c[k] for c in cols])  # (len(k), 11 n)

        left, right = np.arange(N), np.arange(1, N + 1)
        inside = [tables(P, np.arange(i, N * m, m), 1) for i in range(m)]
        params = np.hstack(
            [dx[:, None], tables(D, left, 1), tables(D, right, -1), *inside]
        )

        # One interval, symbolically.
        z = ca.SX.sym("z", 6 + m)
        p = ca.SX.sym("p", params.shape[1])
        v0, a0, v1, a1 = v_ref * z[0], a_ref * z[1], v_ref * z[2], a_ref * z[3]
        dt, j, theta = dt_ref * z[4], j_ref * z[5], z[6:]
        h = p[0]
        eqs = [
            (v0 * dt + a0 * dt**2 / 2 + j * dt**3 / 6) / h - 1.0,
            (v1 - v0 - a0 * dt - j * dt**2 / 2) / (a_ref * dt_ref),
            (a1 - a0 - j * dt) / (j_ref * dt_ref),
        ]
        points = []  # (tables, v, a, quantities) of each point checked
        for i in range(m):
            tau = theta[i] * dt
            eqs.append(
                (v0 * tau + a0 * tau**2 / 2 + j * tau**3 / 6) / (fracs[i] * h) - 1
            )
            vm, am = v0 + a0 * tau + j * tau**2 / 2, a0 + j * tau
            points.append((2 + i, vm, am, _QUANTITIES))
        points = [
            (1, v1, a1, ("acceleration", "torque")),  # the right node
            (0, v0, a0, ("jerk", "torque_rate")),  # both ends, their sides
            (1, v1, a1, ("jerk", "torque_rate")),
            *points,
        ]
        ineqs, self._node_rows, labels = [], 0, []
        for which, v, a, names in points:
            t = p[1 + which * 11 * n : 1 + (which + 1) * 11 * n]
            d1, d2, d3, A, B, G, Fr, dA, dB, dG, dFr = (
                t[i * n : (i + 1) * n] for i in range(11)
            )
            for name in names:
                limit = getattr(limits, name)
                if limit is None:
                    continue
                if name == "velocity":
                    e = d1 * v
                elif name == "acceleration":
                    e = d1 * a + d2 * v**2
                elif name == "torque":
                    e = A * a + B * v**2 + G + Fr * v
                elif name == "jerk":
                    e = d1 * j + 3 * d2 * v * a + d3 * v**3
                else:  # torque rate
                    e = A * j + (dA + 2 * B) * v * a + dB * v**3 + dG * v
                    e = e + dFr * v**2 + Fr * a
                ineqs.append(e / ca.DM(limit))
                labels += [name] * n
            if which == 1 and names[0] == "acceleration":
                self._node_rows = sum(r.shape[0] for r in ineqs)
        interval = ca.Function(
            "interval", [z, p], [ca.vertcat(*eqs), ca.vertcat(*ineqs)]
        )
        mapped = interval.map(N)

        V, Acc = ca.MX.sym("v", N + 1), ca.MX.sym("a", N + 1)
        H, Jk = ca.MX.sym("h", N), ca.MX.sym("j", N)
        Th = ca.MX.sym("theta", N * m)
        Z = ca.vertcat(
            V[:-1].T, Acc[:-1].T, V[1:].T, Acc[1:].T, H.T, Jk.T, ca.reshape(Th, m, N)
        )
        g_eq, g_in = mapped(Z, ca.DM(params.T))
        self.w = ca.vertcat(V, Acc, H, Jk, Th)
        self.objective = ca.sum1(H) / N
        self.g_eq, self.g_in = ca.vec(g_eq), ca.vec(g_in)
        self.n_in = self.g_in.shape[0]
        # The group of each row, its quantity and joint: q * n + joint.
        quantity = np.array([_QUANTITIES.index(q) for q in labels])
        self.group = np.tile(quantity * n + np.arange(quantity.size) % n, N)
        self.ratios = ca.Function("ratios", [self.w], [self.g_in])
        # The last interval's right node is the path end, at rest: its
        # acceleration and torque rows are constants, never imposed.
        per = g_in.shape[0]
        self.fixed_out = np.zeros(self.n_in, dtype=bool)
        self.fixed_out[(N - 1) * per : (N - 1) * per + self._node_rows] = True

        # Simple bounds: joint velocity, rest at both ends, dt > 0, and
        # xdot >= 0 (freed by `start` from a close guess).
        with np.errstate(divide="ignore"):
            self.v_cap = np.min(limits.velocity / np.abs(D.d1), axis=1)
        v_lo, v_hi = np.zeros(N + 1), self.v_cap / v_ref
        v_lo[[0, -1]] = v_hi[[0, -1]] = 0.0
        a_lo, a_hi = np.full(N + 1, -np.inf), np.full(N + 1, np.inf)
        a_lo[[0, -1]] = a_hi[[0, -1]] = 0.0
        inf = np.full(N, np.inf)
        self.lbx = np.r_[v_lo, a_lo, np.full(N, 1e-6), -inf, np.zeros(N * m)]
        self.ubx = np.r_[v_hi, a_hi, inf, inf, np.ones(N * m)]

    def start(self, guess: Optimum) -> np.ndarray:
        """Scaled unknowns from a motion on other nodes.

        From a coarser collocation, its exact motion at these nodes and
        interior points (so the start satisfies the triple integrator
        wherever an interval lies within one of the guess's); from TOPP-RA,
        its profile ``xdot(x)`` a little slower, ``xddot = (xdot^2)' / 2``.
        """
        xs, N, m = self.xs, self.N, self.fracs.size
        if guess.method == "toppra":
            vg = np.minimum(0.95 * np.interp(xs, guess.x, guess.x_dot), self.v_cap)
            ag = 0.5 * np.gradient(vg**2, xs)
            vg[[0, -1]] = ag[[0, -1]] = 0.0
            dtg = 2.0 * self.dx / np.maximum(vg[:-1] + vg[1:], 1e-9)
            theta = np.tile(self.fracs, N)
        else:
            # No bound xdot >= 0 inside: the path equations keep the motion
            # forward, and IPOPT's push of the start off its bounds (1e-2 of
            # the scaled xdot) would wreck it near the ends, where xdot is
            # ~1e-6 or less.
            self.lbx[1:N] = -np.inf
            tg, vg, ag = _state_at(guess, xs)
            vg, ag = np.minimum(vg, self.v_cap), ag.copy()
            vg[[0, -1]] = ag[[0, -1]] = 0.0
            dtg = np.maximum(np.diff(tg), 1e-9 * guess.duration)
            inside = (xs[:-1, None] + self.dx[:, None] * self.fracs).ravel()
            t_in = _state_at(guess, inside)[0]
            theta = np.clip((t_in - np.repeat(tg[:-1], m)) / np.repeat(dtg, m), 0, 1)
        jg = np.diff(ag) / dtg
        return np.r_[
            vg / self.v_ref, ag / self.a_ref, dtg / self.dt_ref, jg / self.j_ref, theta
        ]

    def solve(self, w0, active, opts, verbose=False):
        """IPOPT by constraint generation, from ``w0`` with the rows ``active``.

        Solves with the rows ``active``; if the solution violates rows left
        out, solves again from ``w0`` with their whole groups (a quantity at
        one joint, all along the path), until it violates none left out.

        Returns:
            The scaled solution, the rows in the last solve, IPOPT's total
            iterations, the number of solves and the last return status.
        """
        n_eq = self.g_eq.shape[0]
        iterations, rounds = 0, 0
        active = active.copy()
        while True:
            rounds += 1
            rows = np.flatnonzero(active & ~self.fixed_out)
            nlp = {
                "x": self.w,
                "f": self.objective,
                "g": ca.vertcat(self.g_eq, self.g_in[rows.tolist()]),
            }
            solver = ca.nlpsol("collocation", "ipopt", nlp, opts)
            t0 = time.perf_counter()
            sol = solver(
                x0=w0, lbx=self.lbx, ubx=self.ubx,
                lbg=np.r_[np.zeros(n_eq), -np.ones(rows.size)],
                ubg=np.r_[np.zeros(n_eq), np.ones(rows.size)],
            )  # fmt: skip
            stats = solver.stats()
            iterations += int(stats["iter_count"])
            if verbose:
                print(
                    f"  N = {self.N}: round {rounds}, {rows.size} of {active.size} "
                    f"rows, {stats['iter_count']} iterations, "
                    f"{time.perf_counter() - t0:.1f} s, {stats['return_status']}"
                )
            if not stats["success"]:
                raise RuntimeError(
                    f"IPOPT did not converge on {self.N} intervals: "
                    f"{stats['return_status']}"
                )
            w = np.asarray(sol["x"]).ravel()
            r = np.abs(np.asarray(self.ratios(w)).ravel())
            over = ~active & (r > 1.0 + _ROW_TOL)
            if not np.any(over):
                return w, active, iterations, rounds, stats["return_status"]
            groups = np.unique(self.group[over])
            if verbose:
                n = self.limits.velocity.size
                names = [f"{_QUANTITIES[g // n]} {g % n}" for g in groups]
                print(f"    rows left out over their limit (worst {r[over].max():.4f}),"
                      f" adding {', '.join(names)}")  # fmt: skip
            active |= np.isin(self.group, groups)

    def groups_near(self, w) -> np.ndarray:
        """The rows of the groups within ``_ACTIVE`` of their limit at ``w``.

        Plus, for jerk and torque rate, the group of the most loaded joint,
        so that every interval keeps a row that bounds its jerk.
        """
        r = np.abs(np.asarray(self.ratios(w)).ravel())
        r[self.fixed_out] = 0.0
        keep = set(np.unique(self.group[r >= _ACTIVE]).tolist())
        n = self.limits.velocity.size
        for q in ("jerk", "torque_rate"):
            rows = self.group // n == _QUANTITIES.index(q)
            if np.any(rows):
                keep.add(int(self.group[rows][np.argmax(r[rows])]))
        return np.isin(self.group, sorted(keep))

    def motion(self, w) -> dict:
        """The :class:`Optimum` fields of a scaled solution."""
        N = self.N
        dts = w[2 * N + 2 : 3 * N + 2] * self.dt_ref
        return {
            "duration": float(dts.sum()),
            "t": np.r_[0.0, np.cumsum(dts)],
            "x": self.xs,
            "x_dot": w[: N + 1] * self.v_ref,
            "x_ddot": w[N + 1 : 2 * N + 2] * self.a_ref,
            "x_dddot": w[3 * N + 2 : 4 * N + 2] * self.j_ref,
        }


def collocation_time(
    robot: Robot,
    path: Path,
    limits: Limits,
    *,
    grid: int = COLLOCATION_GRID,
    inner=(0.5,),
    torque_rate: bool = True,
    coarse: int = 4,
    strict: bool = False,
    check: bool = True,
    tol: float = 1e-9,
    verbose: bool = False,
) -> Optimum:
    """Minimum rest-to-rest time along the path, by direct collocation.

    Discretisation: nodes ``x_0 = 0 < x_1 < ... < x_N = x_final`` fixed on
    the path, spread evenly in path length and time (by the coarser
    solution's ``t(x)``), finer towards both ends (the spacing in time grows
    from 1/50 of the regular one at the rest points), every knot of a spline
    a node. The unknowns are the path velocity ``xdot_k`` and acceleration
    ``xddot_k`` at each node, and the duration ``dt_k`` and the constant path
    jerk ``xdddot_k`` of each interval, tied by the exact triple integrator
    ``x_{k+1} - x_k = xdot_k dt_k + xddot_k dt_k^2 / 2 + xdddot_k dt_k^3 / 6``
    and its two lower rows. Rest to rest: ``xdot = xddot = 0`` at both ends
    (a jump of ``xddot`` would be an infinite jerk). Objective: ``sum dt_k``.

    Limits, with the dynamics of :func:`path_dynamics` tabulated exactly at
    fixed points of the path: at every node, joint velocity ``Gamma' xdot``,
    acceleration ``Gamma' xddot + Gamma'' xdot^2`` and torque ``A xddot +
    B xdot^2 + G + Fr xdot``; at both ends of each interval (with that
    interval's side of ``Gamma'''`` and ``B'``), joint jerk ``Gamma' xdddot
    + 3 Gamma'' xdot xddot + Gamma''' xdot^3`` and torque rate ``A xdddot +
    (A' + 2 B) xdot xddot + B' xdot^3 + G' xdot + Fr' xdot^2 + Fr xddot``;
    and all five at the ``inner`` fractions of each interval's length,
    reached at unknown instants of the interval (one more unknown and
    equation each). Checking inside the intervals is what stops the solution
    from bulging over the limits between nodes (checked at the nodes only,
    it rings node to node along the velocity limit and exceeds it by 0.1 to
    0.4 % between them); the whole motion is measured afterwards
    (:func:`check_motion`, :attr:`Optimum.ratios`).

    Solve: IPOPT (MUMPS, exact Hessian; one CasADi function of an interval,
    mapped over the intervals). Grid sequencing: the problem is first solved
    on ``grid // coarse`` intervals (recursively, while that is at least
    250), the coarsest from TOPP-RA's motion with the same torque, velocity
    and acceleration limits. The coarse solution gives the fine nodes, an
    exact start on them and the rows kept at first: those of every (limit,
    joint) within half its limit somewhere, and, for jerk and torque rate,
    at least the most loaded joint's, so that every interval keeps a bound
    on its jerk. If the solution violates a row left out, its (limit, joint)
    joins and the problem is solved again, so the result is the solution of
    the whole discretised problem.

    Args:
        robot: The robot (dynamics, viscous friction).
        path: The path, on ``[0, x_final]``.
        limits: The limits; ``velocity``, ``torque`` and ``jerk`` are
            required (without jerk limits, :func:`topp_ra_time` is the
            optimum).
        grid: Number of intervals (before the knots of a spline are merged
            in, each replacing the nearest node when close). The time
            converges from above, to about 2e-5 on the default 2000 on issue
            9's cases (the CLI's ``--refine``).
        inner: Fractions of each interval's length where the limits are
            checked too.
        torque_rate: Impose ``limits.torque_rate`` (if given).
        coarse: Ratio of successive grids in the sequencing; 0 or 1 solves
            on ``grid`` at once, from TOPP-RA.
        strict: Make every limit hold everywhere, between the checkpoints
            too (to 1e-6 of it on :func:`check_motion`'s resampling): shrink
            each joint's limits by the excess measured there and solve again
            on the same nodes, up to three times. The duration before is
            :attr:`Optimum.loose_duration`.
        check: Measure :attr:`Optimum.ratios` afterwards.
        tol: IPOPT's tolerance.
        verbose: Print each solve.

    Returns:
        The :class:`Optimum`.

    Raises:
        ValueError: ``limits`` lacks velocity, torque or jerk.
        RuntimeError: IPOPT did not converge.
    """
    if limits.velocity is None or limits.torque is None or limits.jerk is None:
        raise ValueError(
            "collocation_time needs velocity, torque and jerk limits (without "
            "jerk limits, topp_ra_time gives the optimum)"
        )
    if not torque_rate:
        limits = dataclasses.replace(limits, torque_rate=None)
    opts = {
        "ipopt.tol": tol,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.max_iter": 3000,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.print_level": PRINT_LEVEL,
        "ipopt.sb": "yes",
        "ipopt.linear_solver": LINEAR_SOLVER,
        "print_time": False,
    }
    start = time.perf_counter()
    if coarse > 1 and grid // coarse >= _COARSEST:
        guess = collocation_time(
            robot, path, limits, grid=grid // coarse, inner=inner, coarse=coarse,
            check=False, tol=tol, verbose=verbose,
        )  # fmt: skip
        # From a close start: a small barrier, kept monotone (IPOPT's
        # adaptive barrier rises first and walks far away from it).
        opts["ipopt.mu_strategy"], opts["ipopt.mu_init"] = "monotone", 1e-5
    else:
        guess = _toppra(robot, path, limits, 1000)
    problem = _Collocation(
        robot, path, limits, _nodes(path, guess, grid), inner, guess.duration
    )
    w0 = problem.start(guess)
    if guess.method == "toppra":
        active = np.ones(problem.n_in, dtype=bool)
    else:
        active = problem.groups_near(w0)
    warm = opts | {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-5}
    solved = problem.solve(w0, active, opts, verbose)
    loose, earlier, rounds = None, 0, 0  # iterations and solves before the last
    if strict:
        # Shrink each joint's limits by the excess measured between the
        # checkpoints and solve again from the solution, on the same nodes.
        shrunk = limits
        for _ in range(_STRICT_ROUNDS):
            opt = _optimum(problem, solved, start, guess)
            over = {
                name: np.maximum(per_joint, 1.0)
                for name, (worst, per_joint, _) in check_motion(
                    robot, path, limits, opt
                ).items()
                if worst > 1.0 + _STRICT_TOL
            }
            if not over:
                break
            loose = opt.duration if loose is None else loose
            shrunk = dataclasses.replace(
                shrunk, **{k: getattr(shrunk, k) / r for k, r in over.items()}
            )
            problem = _Collocation(robot, path, shrunk, problem.xs, inner, opt.duration)
            w0 = problem.start(opt)
            earlier, rounds = earlier + solved[2], rounds + solved[3]
            solved = problem.solve(w0, problem.groups_near(w0), warm, verbose)
    opt = _optimum(problem, solved, start, guess)
    opt.iterations += earlier
    opt.rounds += rounds
    opt.loose_duration = loose
    if check:
        _set_check(opt, check_motion(robot, path, limits, opt))
    return opt


def _optimum(problem: _Collocation, solved, start: float, guess: Optimum) -> Optimum:
    """The :class:`Optimum` of ``problem.solve``'s result."""
    w, active, iterations, rounds, status = solved
    return Optimum(
        **problem.motion(w),
        method="collocation",
        grid=problem.N,
        solve_time=time.perf_counter() - start,
        status=status,
        third=problem.third,
        iterations=iterations + guess.iterations,
        rounds=rounds,
        rows=(int(active.sum()), int(active.size)),
    )


# --------------------------------------------------------------------------
# The table of issue 9's cases


#: The figures of /work/shared/notes/third-order-scaling.md (measured
#: independently): ``(case, column) -> duration`` [s].
NOTED = {
    ("Panda line", "toppra"): 0.5726,
    ("Panda line", "toppra_acc"): 1.0470,
    ("Panda line", "jerk"): 1.0488,
    ("Panda line", "jerk_torque_rate"): 1.0598,
    ("XY, jerk 500", "toppra"): 6.0321,
    ("XY, jerk 500", "toppra_acc"): 6.1891,
    ("XY, jerk 500", "jerk"): 6.1927,
    ("XY, jerk 50", "toppra"): 6.0321,
    ("XY, jerk 50", "toppra_acc"): 6.1891,
    ("XY, jerk 50", "jerk"): 6.2287,
}
COLUMNS = {
    "toppra": "TOPP-RA, torque + velocity",
    "toppra_acc": "TOPP-RA, + acceleration",
    "jerk": "collocation, + jerk",
    "jerk_torque_rate": "+ jerk + torque rate",
}


def cases() -> dict[str, tuple[Robot, Path, Limits, bool]]:
    """Issue 9's cases: ``name -> (robot, path, limits, torque_rate)``.

    The Panda line of ``configs/panda_line.yaml`` (its IK spline) with
    :data:`PANDA_LIMITS`; the paper's XY robot and ellipse of
    ``configs/paper_xy.yaml`` with a joint acceleration limit of 2 m/s^2 and
    a jerk limit of 500 or 50 m/s^3 (no torque-rate limit).
    """
    from trajscale import load_config
    from trajscale._resources import configs_dir

    panda = load_config(configs_dir() / "panda_line.yaml").build()
    xy = load_config(configs_dir() / "paper_xy.yaml").build()
    return {
        "Panda line": (
            panda.robot, panda.path, Limits.of(panda.robot, **PANDA_LIMITS), True,
        ),
        "XY, jerk 500": (
            xy.robot, xy.path, Limits.of(xy.robot, acceleration=2.0, jerk=500.0), False,
        ),
        "XY, jerk 50": (
            xy.robot, xy.path, Limits.of(xy.robot, acceleration=2.0, jerk=50.0), False,
        ),
    }  # fmt: skip


def measure(
    robot, path, limits, torque_rate, *, toppra_grid, grid, strict=False
) -> dict[str, Optimum]:
    """The four solutions of one case, keyed as :data:`COLUMNS`."""
    out = {
        "toppra": topp_ra_time(robot, path, grid=toppra_grid),
        "toppra_acc": topp_ra_time(
            robot, path, acceleration=limits.acceleration, grid=toppra_grid
        ),
        "jerk": collocation_time(
            robot, path, limits, grid=grid, torque_rate=False, strict=strict
        ),
    }
    if torque_rate:
        out["jerk_torque_rate"] = collocation_time(
            robot, path, limits, grid=grid, strict=strict
        )
    return out


def _cell(opt: Optimum | None) -> str:
    if opt is None:
        return "-"
    return f"{opt.duration:.5f} s ({opt.solve_time:.1f} s)"


def main(argv=None) -> int:
    """Print the table of issue 9's cases, as measured; 1 if a check fails."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--grid", type=int, default=COLLOCATION_GRID,
        help=f"collocation intervals ({COLLOCATION_GRID})",
    )  # fmt: skip
    parser.add_argument(
        "--toppra-grid", type=int, default=TOPPRA_GRID,
        help=f"TOPP-RA intervals ({TOPPRA_GRID})",
    )  # fmt: skip
    parser.add_argument(
        "--strict", action="store_true", help="collocation_time(strict=True)"
    )
    parser.add_argument(
        "--refine", action="store_true",
        help="also the collocation on 250, 500, 1000 intervals (minutes)",
    )  # fmt: skip
    args = parser.parse_args(argv)

    results = {}
    for name, case in cases().items():
        results[name] = measure(
            *case, toppra_grid=args.toppra_grid, grid=args.grid,
            strict=args.strict,
        )  # fmt: skip
    print(
        f"Rest-to-rest minimum times [s] (wall time of each solve); TOPP-RA on "
        f"{args.toppra_grid} intervals, collocation on {args.grid}"
        + (", strict" if args.strict else "")
        + ".\n"
    )
    print("| path | " + " | ".join(COLUMNS.values()) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for name, row in results.items():
        cells = [_cell(row.get(col)) for col in COLUMNS]
        print(f"| {name} | " + " | ".join(cells) + " |")

    print(
        "\nEach solution resampled finely (check_motion): worst |value| / limit"
        " over the whole motion (TOPP-RA: its constant-acceleration motion; "
        "friction included in the torque).\n"
    )
    print(
        "| path | solution | intervals | rows kept | iterations | velocity | "
        "acceleration | jerk | torque | torque rate |"
    )
    print("|---" * 10 + "|")
    for name, row in results.items():
        for col, opt in row.items():
            rows = f"{opt.rows[0]} of {opt.rows[1]}" if opt.rows[1] else "-"
            ratios = [
                f"{opt.ratios[q]:.5f}" if q in opt.ratios else "-" for q in _QUANTITIES
            ]
            print(
                f"| {name} | {COLUMNS[col]} | {opt.grid} | {rows} | "
                f"{opt.iterations or '-'} | " + " | ".join(ratios) + " |"
            )

    # TOPP-RA against its grid (XY: the same for both jerk limits).
    print("\nTOPP-RA against its grid [s] (the notes' figures: 3000 intervals).\n")
    grids = sorted({1000, 3000, 8000, args.toppra_grid, 32000})
    print("| path | limits | " + " | ".join(str(g) for g in grids) + " |")
    print("|---" * (len(grids) + 2) + "|")
    noted_grid = {}
    for name, (robot, path, limits, _) in list(cases().items())[:2]:
        for label, acc in (("torque + velocity", None), ("+ acceleration", limits)):
            acc = None if acc is None else acc.acceleration
            ts = {g: topp_ra_time(robot, path, acceleration=acc, grid=g, check=False)
                  for g in grids}  # fmt: skip
            noted_grid[name, "toppra" if acc is None else "toppra_acc"] = ts[3000]
            cells = [f"{ts[g].duration:.5f}" for g in grids]
            print(f"| {name.split(',')[0]} | {label} | " + " | ".join(cells) + " |")

    if args.refine:
        print("\nCollocation against its grid [s] (solve time).\n")
        grids = sorted({250, 500, 1000, args.grid})
        print("| path | limits | " + " | ".join(str(g) for g in grids) + " |")
        print("|---" * (len(grids) + 2) + "|")
        for name, (robot, path, limits, rate) in cases().items():
            for col in ("jerk", "jerk_torque_rate")[: 1 + rate]:
                cells = []
                for g in grids:
                    if g == args.grid:
                        opt = results[name][col]
                    else:
                        opt = collocation_time(
                            robot, path, limits, grid=g, strict=args.strict,
                            torque_rate=col == "jerk_torque_rate", check=False,
                        )  # fmt: skip
                    cells.append(f"{opt.duration:.6f} ({opt.solve_time:.0f} s)")
                print(f"| {name} | {COLUMNS[col]} | " + " | ".join(cells) + " |")

    failures = _self_check(results, noted_grid) + _derivative_checks(results)
    print()
    for line in failures:
        print("FAIL:", line)
    print("self-check:", "failed" if failures else "ok")
    return 1 if failures else 0


def _derivative_checks(results) -> list[str]:
    """Derivatives against differences; prints them, returns the failures.

    Along each path, at 20 random points: ``Gamma'''`` (from the spline's
    coefficients or analytic) against central differences of ``Gamma''``,
    and ``A'``, ``B'``, ``G'``, ``Fr'`` of :func:`path_dynamics` (from
    Pinocchio's RNEA derivatives) against central differences of ``A``,
    ``B``, ``G``, ``Fr``. Along each collocation solution, on 64 samples
    per interval of 20 intervals: the joint jerk and torque rate of
    :func:`joint_motion` against differences in time of its joint
    acceleration and torque. Errors relative to the largest value.
    """
    rng = np.random.default_rng(9)
    failures, lines = [], []
    for name, (robot, path, _, _) in cases().items():
        if name == "XY, jerk 50":
            continue  # the same path as "XY, jerk 500"
        h = 1e-6 * path.x_final
        xs = np.sort(rng.uniform(0.01, 0.99, 20)) * path.x_final
        # Keep the differences inside one spline segment.
        jumps = _discontinuities(path)
        if jumps.size:
            near = np.abs(xs[:, None] - jumps).min(axis=1) < 2 * h
            xs = xs[~near]
        at, up, dn = (path_dynamics(robot, path, xs + d) for d in (0.0, h, -h))
        pairs = {  # label: (derivative, differentiated)
            "Gamma'''": ("d3_right", "d2"),
            "A'": ("d_acc_coef", "acc_coef"),
            "B'": ("d_vel2_coef_right", "vel2_coef"),
            "G'": ("d_gravity", "gravity"),
            "Fr'": ("d_friction", "friction"),
        }
        errors = {}
        for label, (deriv, of) in pairs.items():
            exact = getattr(at, deriv)
            diff = (getattr(up, of) - getattr(dn, of)) / (2 * h)
            scale = float(np.abs(exact).max())
            if scale > 0.0:  # (no gravity on the horizontal XY robot)
                errors[label] = float(np.abs(diff - exact).max()) / scale
        lines.append(
            f"{name.split(',')[0]} (Gamma''' {at.third}): "
            + ", ".join(f"{k} {v:.1e}" for k, v in errors.items())
        )
        failures += [
            f"{name}: {k} differs from differences by {v:.1e}"
            for k, v in errors.items()
            if v > 1e-5
        ]
    for name, row in results.items():
        robot, path = cases()[name][:2]
        for col in ("jerk", "jerk_torque_rate"):
            opt = row.get(col)
            if opt is None:
                continue
            k = np.linspace(10, opt.grid - 10, 20).astype(int)
            piece = dataclasses.replace(
                opt,
                t=np.concatenate([opt.t[[i, i + 1]] for i in k]),
                x=np.concatenate([opt.x[[i, i + 1]] for i in k]),
                x_dot=np.concatenate([opt.x_dot[[i, i + 1]] for i in k]),
                x_ddot=np.concatenate([opt.x_ddot[[i, i + 1]] for i in k]),
                x_dddot=np.concatenate([[opt.x_dddot[i], 0.0] for i in k])[:-1],
            )
            ts, values = joint_motion(robot, path, piece, samples=64)
            ts, keep = ts.reshape(-1, 65)[::2], slice(1, -1)
            errors = {}
            for rate, of in (("jerk", "acceleration"), ("torque_rate", "torque")):
                v = values[of].reshape(-1, 65, robot.n)[::2]
                r = values[rate].reshape(-1, 65, robot.n)[::2]
                diff = np.gradient(v, axis=1) / np.gradient(ts, axis=1)[..., None]
                scale = float(np.abs(r).max())
                errors[rate] = float(np.abs(diff - r)[:, keep].max()) / scale
            lines.append(
                f"{name}, {COLUMNS[col]}: joint jerk {errors['jerk']:.1e}, "
                f"torque rate {errors['torque_rate']:.1e}"
            )
            failures += [
                f"{name}, {COLUMNS[col]}: {k} differs from differences by {v:.1e}"
                for k, v in errors.items()
                if v > 1e-3
            ]
    print("\nDerivatives against differences (largest error / largest value):\n")
    for line in lines:
        print("-", line)
    return failures


def _self_check(results, noted_grid) -> list[str]:
    """What must hold of the tables; the failures, each a sentence.

    TOPP-RA on 3000 intervals reproduces the notes' figures (to 1e-4), and
    on the default grid is no slower; TOPP-RA with acceleration limits is a
    lower bound of the collocation with jerk (to 1e-4 of it), which is no
    faster with the torque-rate limit; the collocation's times are within
    5e-4 of the notes' and hold every limit to 1e-3 everywhere.
    """
    failures = []
    for (name, col), opt in noted_grid.items():
        noted = NOTED[name, col]
        if abs(opt.duration / noted - 1) > 1e-4:
            failures.append(
                f"{name}, {COLUMNS[col]} on 3000 intervals: {opt.duration:.5f} s, "
                f"noted {noted} s"
            )
        if results[name][col].duration > opt.duration * (1 + 1e-9):
            failures.append(f"{name}, {COLUMNS[col]}: slower on the finer grid")
    for name, row in results.items():
        lower = row["toppra_acc"].duration
        if row["toppra"].duration > lower * (1 + 1e-9):
            failures.append(f"{name}: TOPP-RA with acceleration limits is faster")
        for col in ("jerk", "jerk_torque_rate"):
            opt = row.get(col)
            if opt is None:
                continue
            if opt.duration < lower * (1 - 1e-4):
                failures.append(
                    f"{name}, {COLUMNS[col]}: {opt.duration:.5f} s below TOPP-RA's "
                    f"{lower:.5f} s with fewer limits"
                )
            worst = max(opt.ratios.values())
            if worst > 1.001:
                failures.append(
                    f"{name}, {COLUMNS[col]}: a limit exceeded {worst:.5f} times"
                )
        if "jerk_torque_rate" in row and (
            row["jerk_torque_rate"].duration < row["jerk"].duration * (1 - 1e-6)
        ):
            failures.append(f"{name}: faster with the torque-rate limit than without")
        for col in ("jerk", "jerk_torque_rate"):
            opt, noted = row.get(col), NOTED.get((name, col))
            if opt is not None and noted and abs(opt.duration / noted - 1) > 5e-4:
                failures.append(
                    f"{name}, {COLUMNS[col]}: {opt.duration:.5f} s, noted {noted} s"
                )
    return failures


if __name__ == "__main__":
    import sys

    sys.exit(main())
