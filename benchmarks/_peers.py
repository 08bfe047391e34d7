"""The peers of ``bench_peers.py``: TOPP-RA offline, Ruckig in trajscale's loop.

* :func:`toppra_min_time` is TOPP-RA's minimum traversal time ``T*`` of a
  path under the robot's joint velocity and torque limits, and
  :func:`check_plan` samples that solution densely to measure how far it
  leaves the limits between its grid points.
* :class:`RuckigScaler` puts a 1-DoF ``ruckig.Ruckig`` in the place of
  trajscale's ``VSFilter``, and :func:`simulate_ruckig` closes trajscale's
  loop around it (bounds estimator, computed torque, plant), recording a
  :class:`trajscale.ScalingResult` so that the same
  :func:`trajscale.scaling.compute_metrics` scores both scalers.
* :func:`first_nonfinite`, :func:`truncated` and :func:`rest_time` read any
  :class:`~trajscale.ScalingResult`; :func:`at_rest` is the one test of
  "at rest at the path end", used online and after the fact.

toppra and ruckig are the ``bench`` extra (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import ruckig
import toppra
import toppra.algorithm
import toppra.constraint

from trajscale import Bounds, FilterStatus, Path, Plant, Robot, ScalingResult
from trajscale.bounds import BoundsEstimator
from trajscale.control import path_torque
from trajscale.scaling import compute_metrics

#: The robot is at rest at the path end (:func:`at_rest`) when ``x`` has
#: reached ``x_final`` and ``xdot`` [path units/s], ``||Gamma(x) - q||``
#: [m or rad] and ``||qdot||`` [m/s or rad/s] are all below this.
REST_TOLERANCE = 1e-4

#: Stand-in for an infinite bound given to Ruckig [path units/s or /s^2].
_BIG = 1e6

_NO_BRAKE = int(FilterStatus.ACC_NO_BRAKE)
_NO_ACCEL = int(FilterStatus.ACC_NO_ACCEL)
_EMPTY = int(FilterStatus.ACC_EMPTY)


# --------------------------------------------------------------------------
# TOPP-RA


class _ToppraPath(toppra.interpolator.AbstractGeometricPath):
    """A trajscale :class:`~trajscale.Path` as a toppra geometric path.

    toppra then evaluates the exact ``Gamma``, ``Gamma'``, ``Gamma''``
    (no spline fit of the path).
    """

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


@dataclass
class ToppraPlan:
    """TOPP-RA's time-optimal rest-to-rest motion along a path.

    Attributes:
        duration: The minimum traversal time ``T*`` [s].
        gridpoints: Number of grid intervals of the path.
        solve_time: Wall time of the solve [s].
        trajectory: toppra's ``ParametrizeConstAccel``: ``trajectory(t, order)``
            gives joint positions, velocities, accelerations at times ``t``.
    """

    duration: float
    gridpoints: int
    solve_time: float
    trajectory: toppra.parametrizer.ParametrizeConstAccel


def toppra_min_time(robot: Robot, path: Path, gridpoints: int) -> ToppraPlan:
    """TOPP-RA under the robot's joint velocity and torque limits.

    The torque constraint calls Pinocchio's RNEA (rigid-body dynamics with
    gravity): toppra's torque model ``a(s) sddot + b(s) sdot^2 + c(s)`` has no
    term linear in ``sdot``, so the viscous friction is left out (see
    :func:`check_plan` for its size). Both constraints use toppra's
    interpolation discretisation and the output is parametrised at constant
    path acceleration between grid points: the default spline parametrizer
    and the collocation scheme overshoot the torque limits between points.

    Args:
        robot: The robot and its limits.
        path: The path, on ``[0, x_final]``.
        gridpoints: Number of equal grid intervals on the path.

    Returns:
        The :class:`ToppraPlan`.

    Raises:
        RuntimeError: TOPP-RA found no feasible parametrisation.
    """
    model, data = robot.model, robot.new_data()

    def inverse_dynamics(q, v, a):
        return pin.rnea(model, data, q, v, a)

    tau, vel = robot.torque_limit, robot.velocity_limit
    interp = toppra.constraint.DiscretizationType.Interpolation
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.c_[-vel, vel]),
        toppra.constraint.JointTorqueConstraint(
            inverse_dynamics,
            np.c_[-tau, tau],
            np.zeros(robot.n),  # no dry friction
            discretization_scheme=interp,
        ),
    ]
    start = time.perf_counter()
    instance = toppra.algorithm.TOPPRA(
        constraints,
        _ToppraPath(path),
        gridpoints=np.linspace(0.0, path.x_final, gridpoints + 1),
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    solve_time = time.perf_counter() - start
    if trajectory is None:
        raise RuntimeError(
            f"TOPP-RA found no parametrisation: {instance.problem_data.return_code}"
        )
    return ToppraPlan(float(trajectory.duration), gridpoints, solve_time, trajectory)


def check_plan(robot: Robot, plan: ToppraPlan, samples: int) -> dict[str, float]:
    """The plan's limit compliance, sampled at ``samples`` instants.

    The instants are evenly spaced in time over ``[0, T*]``.

    Returns:
        ``torque_excess`` [N or N m], the largest ``|tau_i| - tau_max_i``
        with ``tau = RNEA(q, qdot, qddot) + F qdot`` (the plant's model);
        ``torque_excess_rigid``, the same without the friction (TOPP-RA's
        model); ``friction`` [N or N m], the largest ``|F_i qdot_i|``;
        ``velocity_excess`` [m/s or rad/s], the largest
        ``|qdot_i| - qdot_max_i``. Negative excesses are margins.
    """
    model, data = robot.model, robot.new_data()
    ts = np.linspace(0.0, plan.duration, samples)
    traj = plan.trajectory
    q, qd, qdd = traj(ts), traj(ts, 1), traj(ts, 2)
    rigid = np.array(
        [pin.rnea(model, data, *row) for row in zip(q, qd, qdd, strict=True)]
    )
    friction = robot.damping * qd
    tau_max = robot.torque_limit
    return {
        "torque_excess": float((np.abs(rigid + friction) - tau_max).max()),
        "torque_excess_rigid": float((np.abs(rigid) - tau_max).max()),
        "friction": float(np.abs(friction).max()),
        "velocity_excess": float((np.abs(qd) - robot.velocity_limit).max()),
    }


# --------------------------------------------------------------------------
# Ruckig as the scaler


def infeasible_bits(acc_min: float, acc_max: float) -> int:
    """The :class:`~trajscale.FilterStatus` bits of ``[U-, U+]``, as the filter.

    ``ACC_EMPTY`` (infeasible) if ``U+ < U-``, else ``MUST_ACCELERATE`` if
    ``U- >= 0`` and ``MUST_BRAKE`` if ``U+ <= 0`` (a boundary, held).
    """
    if acc_max < acc_min:
        return _EMPTY
    return (_NO_BRAKE if acc_min >= 0.0 else 0) | (_NO_ACCEL if acc_max <= 0.0 else 0)


class RuckigScaler:
    """A 1-DoF Ruckig in the place of ``VSFilter``, re-planned every period.

    Each :meth:`step` sets Ruckig's limits from that period's bounds
    (``max_velocity = xdot+``, ``min_velocity = 0``, ``max_acceleration =
    U+``, ``min_acceleration = U-``, ``max_jerk`` 1000 times what reaches
    the larger acceleration bound in one period, so a jerk phase lasts
    1e-3 of a period) and its current state from the scaler's, targets the
    path end at rest, and calls ``update``. The scaler's next state is
    Ruckig's state one period ahead, and the path acceleration given to the
    computed torque is the mean one over the period,
    ``u = (v_Ruckig(t + T) - xdot) / T``, which lies in ``[U-, U+]`` because
    Ruckig's profile does. Where the policy below changes ``u``, the state
    advances instead by the exact double-integrator update, as
    ``VSFilter``'s (17).

    Target: the path end at rest, not the reference. The benchmark's
    reference is ten times too fast: it reaches the end at a tenth of ``T*``
    and is held there, so after the first tenth of the run both choices are
    the same target; before, the reference's state moves at ten times the
    feasible velocity, outside Ruckig's velocity limit, and Ruckig plans to a
    fixed state, not a moving one. Like the filter, Ruckig sees only the
    bounds of the current period (it plans as if they held for the rest of
    the path): no look-ahead along the path.

    Outside Ruckig's domain (it requires ``U- <= 0 <= U+``) the policy is
    trajscale's filter's own, so that the two scalers differ only inside the
    domain: if ``U+ < U-`` (empty), brake with ``-max(|U-|, |U+|)``; if
    ``U- >= 0`` or ``U+ <= 0``, plan with the offending limit replaced by the
    mirror of the other one, then clip ``u`` into ``[U-, U+]``. Infinite
    bounds are passed as ``1e6``. Past the path end (``x >= x_final``, where
    Ruckig, bound to ``xdot >= 0``, has no solution) the scaler brakes
    within ``[U-, U+]``. If Ruckig still raises or returns an error code
    (typically: even ``U-`` held constant cannot stop the motion at the end,
    and Ruckig does not overshoot), the step counts in :attr:`errors` and
    brakes as hard as ``[U-, U+]`` allows. Last, as in the filter, ``xdot``
    never goes below 0.

    Args:
        period: Control period ``T`` [s].
        x_final: Path end [path units], the target.

    Attributes:
        x: Path parameter [path units].
        x_dot: Path velocity [path units/s].
        u: Path acceleration of the last period [path units/s^2].
        errors: Steps where Ruckig raised or returned an error.
        mirrored: Steps planned with a mirrored acceleration limit.
        step_time: Wall time spent in :meth:`step` [s].
    """

    def __init__(self, period: float, x_final: float) -> None:
        self.period = period
        self.x_final = x_final
        self.x = 0.0
        self.x_dot = 0.0
        self.u = 0.0
        self.errors = 0
        self.mirrored = 0
        self.step_time = 0.0
        self._otg = ruckig.Ruckig(1, period)
        self._inp = ruckig.InputParameter(1)
        self._out = ruckig.OutputParameter(1)
        self._inp.target_position = [x_final]
        self._inp.target_velocity = [0.0]
        self._inp.target_acceleration = [0.0]
        self._inp.min_velocity = [0.0]

    def step(self, bounds: Bounds) -> float:
        """Advance one period within ``bounds``; returns ``u`` [path units/s^2]."""
        start = time.perf_counter()
        lo, hi = bounds.acc_min, bounds.acc_max
        x, v, T = self.x, self.x_dot, self.period
        brake = -v / T  # the acceleration that stops within this period
        planned = None
        if hi < lo:
            u = -max(abs(lo), abs(hi))
        elif x >= self.x_final:
            u = min(max(brake, lo), hi)
        else:
            am = lo if lo < 0.0 else -hi
            ap = hi if hi > 0.0 else -lo
            if am != lo or ap != hi:
                self.mirrored += 1
            planned = self._plan(x, v, max(am, -_BIG), min(ap, _BIG), bounds.vel_max)
            if planned is None:
                self.errors += 1
                u = brake
            else:
                u = (planned[1] - v) / T
            clipped = min(max(u, lo), hi)
            if clipped != u:
                planned, u = None, clipped
        if u < brake:  # never backward along the path
            planned, u = None, brake
        if planned is None:
            planned = (x + T * v + 0.5 * T * T * u, 0.0 if u == brake else v + T * u)
        self.x, self.x_dot = planned
        self.u = u
        self.step_time += time.perf_counter() - start
        return u

    def _plan(self, x, v, am, ap, vmax) -> tuple[float, float] | None:
        """Ruckig's state one period ahead, or None on error."""
        inp, out = self._inp, self._out
        inp.current_position = [x]
        inp.current_velocity = [v]
        inp.current_acceleration = [min(max(self.u, am), ap)]
        inp.max_velocity = [min(vmax, _BIG)]
        inp.max_acceleration = [ap]
        inp.min_acceleration = [am]
        inp.max_jerk = [1e3 * max(ap, -am) / self.period]
        try:
            result = self._otg.update(inp, out)
        except ruckig.RuckigError:
            return None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return None
        return out.new_position[0], out.new_velocity[0]


@dataclass
class RuckigRun:
    """A closed-loop run with :class:`RuckigScaler`.

    Attributes:
        result: The time series and metrics, as trajscale's.
        scaler: The scaler, with its counters.
        nan_at: Time of the first non-finite state or torque [s], the run
            stopped there; None if none.
        rest_at: Time the robot came to rest at the end [s], the run stopped
            there; None if the time cap came first.
    """

    result: ScalingResult
    scaler: RuckigScaler
    nan_at: float | None
    rest_at: float | None


def simulate_ruckig(
    robot: Robot,
    path: Path,
    *,
    kp,
    kv,
    period: float,
    duration: float,
    max_step: float,
    inertia_weighted=False,
) -> RuckigRun:
    """trajscale's closed loop with :class:`RuckigScaler` as the scaler.

    Per period, as :func:`trajscale.simulate`: measure the plant, bounds from
    :class:`~trajscale.BoundsEstimator` at the scaler state, ``u`` from the
    scaler, computed torque ``b1 u + b2`` saturated to the torque limits,
    plant advanced by one period. Stops at the first non-finite torque or
    state, when the robot is at rest at the end (:func:`at_rest`), or after
    ``duration`` [s].

    ``result.status`` holds :func:`infeasible_bits` of each period's bounds,
    so ``metrics["infeasible_steps"]`` counts as for the filter, and
    ``result.r`` the target ``x_final``. ``result.metrics`` is empty if the
    very first period was not finite.
    """
    n_max = int(round(duration / period))
    x_final = path.x_final
    scaler = RuckigScaler(period, x_final)
    kbe = BoundsEstimator(robot, path, kp, kv, inertia_weighted=inertia_weighted)
    plant = Plant(robot, path.evaluate(0.0)[0], max_step=max_step)
    tau_max = robot.torque_limit
    n = robot.n
    scalars = np.empty((n_max, 8))
    status = np.zeros(n_max, dtype=np.int64)
    vectors = np.empty((6, n_max, n))
    nan_at = rest_at = None
    k = 0
    start = time.perf_counter()
    while k < n_max:
        q, q_dot = plant.measure()
        x, x_dot = scaler.x, scaler.x_dot
        b = kbe.update(x, x_dot, q, q_dot)
        u = scaler.step(b)
        tau_cmd = path_torque(kbe.b1, kbe.b2, u)
        if not (np.all(np.isfinite(tau_cmd)) and np.all(np.isfinite(q_dot))):
            nan_at = k * period
            break
        tau = np.minimum(np.maximum(tau_cmd, -tau_max), tau_max)
        status[k] = infeasible_bits(b.acc_min, b.acc_max)
        scalars[k] = (k * period, x_final, x, x_dot, u, b.acc_min, b.acc_max, b.vel_max)
        vectors[:, k] = (q, q_dot, kbe.q_path, kbe.dq_path * x_dot, tau_cmd, tau)
        k += 1
        error = float(np.linalg.norm(kbe.q_path - q))
        if at_rest(x, x_dot, error, float(np.linalg.norm(q_dot)), x_final):
            rest_at = (k - 1) * period
            break
        plant.advance(tau, period)
    wall = time.perf_counter() - start
    s = scalars[:k].T
    result = ScalingResult(
        *(s[i].copy() for i in range(8)),
        *(vectors[i, :k].copy() for i in range(6)),
        q_meas=vectors[0, :k].copy(),  # noiseless: measured = true
        q_dot_meas=vectors[1, :k].copy(),
        status=status[:k].copy(),
        robot=robot,
        path=path,
        use_filter=True,
        wall_time=wall,
    )
    result.metrics = compute_metrics(result) if k else {}
    return RuckigRun(result, scaler, nan_at, rest_at)


# --------------------------------------------------------------------------
# Reading a ScalingResult


def first_nonfinite(res: ScalingResult) -> int | None:
    """Index of the first period with a non-finite state or torque, or None."""
    bad = ~(
        np.isfinite(res.x)
        & np.isfinite(res.x_dot)
        & np.isfinite(res.q).all(axis=1)
        & np.isfinite(res.q_dot).all(axis=1)
        & np.isfinite(res.tau_cmd).all(axis=1)
    )
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def truncated(res: ScalingResult, k: int) -> ScalingResult:
    """``res`` cut to its first ``k`` periods, with its metrics recomputed."""
    arrays = {
        f.name: getattr(res, f.name)[:k]
        for f in dataclasses.fields(res)
        if isinstance(getattr(res, f.name), np.ndarray)
    }
    cut = dataclasses.replace(
        res, **arrays, wall_time=res.wall_time * k / max(1, res.t.size)
    )
    cut.metrics = compute_metrics(cut)
    return cut


def at_rest(x, x_dot, error, speed, x_final: float):
    """Whether the robot is at rest at the path end; works on arrays too.

    Args:
        x: Path parameter [path units].
        x_dot: Path velocity [path units/s].
        error: ``||Gamma(x) - q||`` [m or rad].
        speed: ``||qdot||`` [m/s or rad/s].
        x_final: Path end [path units]; reached as in ``compute_metrics``,
            to 1e-9 of it.
    """
    arrived = x >= x_final - 1e-9 * max(1.0, x_final)
    tol = REST_TOLERANCE
    return arrived & (x_dot <= tol) & (error <= tol) & (speed <= tol)


def rest_time(res: ScalingResult) -> float | None:
    """First instant the robot is at rest at the path end [s], or None."""
    rest = at_rest(
        res.x,
        res.x_dot,
        np.linalg.norm(res.q_d - res.q, axis=1),
        np.linalg.norm(res.q_dot, axis=1),
        res.path.x_final,
    )
    idx = np.flatnonzero(rest)
    return float(res.t[idx[0]]) if idx.size else None
