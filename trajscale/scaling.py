"""The control scheme of the paper's Fig. 1, online and in simulation.

:class:`OnlineScaler` is what a robot runs: one :meth:`~OnlineScaler.update`
per control period takes the measured joint state and returns the desired
``q_d``, ``qdot_d``, ``qddot_d``, the feed-forward torque and the saturated
computed torque. Inside, the kinematic bounds estimator turns the joint
limits into path bounds, the ATLS filter scales the reference time-law
within them, and the computed-torque law (9) is evaluated from the same
terms. :func:`simulate` closes the loop around a simulated :class:`Plant`
with that very object, and :func:`scale_trajectory` does it from a config.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from .bounds import BoundsEstimator
from .control import path_torque
from .filter import Bounds, FilterStatus, VSFilter
from .guard import VelocityGuard
from .path import Path
from .plant import MeasurementNoise, Plant
from .robot import Robot
from .timelaw import TimeLaw

__all__ = [
    "Command",
    "OnlineScaler",
    "ScalerStatus",
    "ScalingResult",
    "scale_trajectory",
    "simulate",
]

#: |x - r| [path units] above which tracking of r counts as lost.
TRACKING_TOLERANCE = 1e-6

#: Most periods :meth:`OnlineScaler.update` catches up after a gap in ``t``;
#: a longer gap stops the robot along its path.
MAX_CATCH_UP = 100


class ScalerStatus(enum.IntFlag):
    """What :meth:`OnlineScaler.update` met and did in one period.

    Several flags can be set at once; ``OK`` (0) is a normal period.
    """

    OK = 0
    #: ``q`` or ``q_dot`` was non-finite, of the wrong size, or a velocity
    #: beyond ten times its limit: the last good state, propagated in time,
    #: was used instead (the desired state once in a fault stop).
    BAD_MEASUREMENT = 1
    #: ``q`` jumped from the propagated last state (for the first sample:
    #: from the path's start) by more than the jump tolerance: handled as a
    #: bad measurement.
    JUMP = 2
    #: ``t`` skipped periods: the filter was advanced over them first (up to
    #: :data:`MAX_CATCH_UP` periods; a longer gap is a fault stop).
    MISSED_PERIOD = 4
    #: ``t`` was not finite or did not advance: handled as the next period.
    STALE_TIME = 8
    #: Too many bad measurements in a row: the reference is frozen and the
    #: filter brings the robot to rest along its path. Cleared by
    #: :meth:`OnlineScaler.resume`.
    FAULT_STOP = 16
    #: The computed torque exceeded a limit and was saturated.
    TORQUE_SATURATED = 32
    #: The bounds excluded zero acceleration or were empty
    #: (:attr:`~trajscale.FilterStatus.INFEASIBLE`).
    INFEASIBLE = 64
    #: At rest at the end of the path (and of the time-law).
    FINISHED = 128
    #: An unexpected error inside the period: the previous command, with
    #: zero desired velocity, was returned. The caller should stop.
    INTERNAL_ERROR = 256


@dataclass
class Command:
    """What :meth:`OnlineScaler.update` returns for one control period.

    Attributes:
        q_d: Desired joint positions ``Gamma(x_k)`` [m or rad].
        q_dot_d: Desired joint velocities ``Gamma'(x_k) xdot_k`` [m/s or rad/s].
        tau_cmd: Computed torque (8) before saturation [N or N m].
        tau: ``tau_cmd`` saturated to the torque limits [N or N m].
        x: Path parameter at this sample [path units].
        x_dot: Path velocity [path units/s].
        x_ddot: Path acceleration over the coming period [path units/s^2].
        r: Reference ``r(t_k)`` [path units].
        bounds: The estimator's bounds for this period.
        filter_status: :class:`~trajscale.FilterStatus` bits of the step.
        status: :class:`ScalerStatus` bits of the period.
        dq_path: ``Gamma'(x_k)`` [joint units per path unit].
        ddq_path: ``Gamma''(x_k)`` [joint units per path unit^2].
        b1: ``H(Gamma) Gamma'`` of the period [N or N m per path unit/s^2].
        b2_ff: Feed-forward part of ``b2`` [N or N m].
    """

    q_d: np.ndarray
    q_dot_d: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    x: float
    x_dot: float
    x_ddot: float
    r: float
    bounds: Bounds
    filter_status: int
    status: int
    dq_path: np.ndarray
    ddq_path: np.ndarray
    b1: np.ndarray
    b2_ff: np.ndarray

    @property
    def scaler_status(self) -> ScalerStatus:
        """:attr:`status` as a :class:`ScalerStatus`."""
        return ScalerStatus(self.status)

    @property
    def q_ddot_d(self) -> np.ndarray:
        """Desired joint accelerations [m/s^2 or rad/s^2].

        ``Gamma''(x) xdot^2 + Gamma'(x) xddot``.
        """
        return self.ddq_path * (self.x_dot * self.x_dot) + self.dq_path * self.x_ddot

    @property
    def tau_ff(self) -> np.ndarray:
        """Feed-forward torque: (8) without the feedback terms [N or N m]."""
        return self.b1 * self.x_ddot + self.b2_ff


class OnlineScaler:
    """Trajectory scaling for a real control loop, one call per period.

    Args:
        robot: The robot model and its limits.
        path: The joint-space path ``Gamma``.
        time_law: The reference ``r(t)``.
        kp: Proportional gains per joint [N/m or N m/rad].
        kv: Derivative gains per joint [N s/m or N m s/rad].
        period: Control period ``T`` [s].
        use_filter: Scale the time-law (``False``: follow ``r(t)`` as given,
            the paper's comparison run).
        guard: The look-ahead velocity guard (:mod:`trajscale.guard`):
            ``False`` for the paper's filter alone, ``True`` for the defaults,
            or a dict of :class:`~trajscale.guard.VelocityGuard` options
            (``margin``, ``grid``, ``end_velocity``). With the guard the
            reference is also clamped to the path end, so ``x`` stops at
            ``x_final`` whatever the time-law does there.
        jump_tolerance: Largest plausible change of a measured joint position
            from the last state propagated one period [m or rad], one number
            or one per joint; default ``10 qdot_max T + 0.05``.
        fault_limit: Bad measurements in a row after which the scaler stops
            the robot along its path (:attr:`ScalerStatus.FAULT_STOP`).

    :meth:`update` never raises. Each :class:`Command` carries a
    :class:`ScalerStatus`: bad measurements are replaced by the last good
    state propagated in time, skipped periods are caught up, and a run of
    bad measurements ends in a stop along the path.

    Example:
        >>> scaler = OnlineScaler(robot, path, time_law, kp, kv, 1e-3)
        >>> while running:
        ...     q, qdot = read_sensors()
        ...     cmd = scaler.update(q, qdot)
        ...     send_torque(cmd.tau)
    """

    def __init__(
        self,
        robot: Robot,
        path: Path,
        time_law: TimeLaw,
        kp,
        kv,
        period: float,
        *,
        use_filter: bool = True,
        guard: bool | dict = False,
        jump_tolerance=None,
        fault_limit: int = 20,
    ) -> None:
        if not (period > 0.0 and math.isfinite(period)):
            raise ValueError(f"period = {period!r} s must be > 0")
        self.robot = robot
        self.path = path
        self.time_law = time_law
        self.period = float(period)
        self.use_filter = use_filter
        self.guard = None
        if guard and use_filter:
            options = guard if isinstance(guard, dict) else {}
            self.guard = VelocityGuard.cached(robot, path, **options)
        self._x_end = path.x_final if self.guard is not None else math.inf
        self.estimator = BoundsEstimator(
            robot, path, kp, kv, guard=self.guard, period=self.period
        )
        self.filter = VSFilter(self.period)
        self._tau_max = robot.torque_limit
        self._tau_min = -robot.torque_limit
        self.k = 0
        n = robot.n
        if jump_tolerance is None:
            jump_tolerance = 10.0 * robot.velocity_limit * self.period + 0.05
        self.jump_tolerance = np.broadcast_to(
            np.asarray(jump_tolerance, dtype=float), (n,)
        ).copy()
        self.fault_limit = int(fault_limit)
        self._jump_tolerance = self.jump_tolerance.tolist()
        self._v_plausible = (10.0 * robot.velocity_limit).tolist()
        self._tau_max_l = robot.torque_limit.tolist()
        self._q_last: np.ndarray | None = None  # last state used, and when
        self._q_dot_last: np.ndarray | None = None
        self._k_last = -1
        self._bad_run = 0
        self._stopping = False
        self._bounds = Bounds(-math.inf, math.inf, 0.0, math.inf)
        self._last: Command | None = None

    def resume(self) -> None:
        """Leave a fault stop: track the time-law again from now on."""
        self._stopping = False
        self._bad_run = 0

    @property
    def t(self) -> float:
        """Time of the next sample [s]."""
        return self.k * self.period

    def update(self, q, q_dot, t: float | None = None) -> Command:
        """Run one control period at the measured state; never raises.

        Args:
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].
            t: Time of the measurement [s], on the scaler's clock (0 at the
                first period). ``None``: the next period, ``k T``.

        Returns:
            The :class:`Command` of the period, with its status; the filter
            is advanced to the next sample.
        """
        try:
            return self._update(q, q_dot, t)
        except Exception:  # the real-time path must not raise
            return self._internal_error()

    def _update(self, q, q_dot, t) -> Command:
        T = self.period
        flags = 0
        if t is not None:
            flags |= self._catch_up(t)
        q, q_dot, screen = self._screen(q, q_dot)
        flags |= screen
        if self._stopping:
            flags |= ScalerStatus.FAULT_STOP
        t_k = self.k * T
        law = self.time_law
        kbe = self.estimator
        f = self.filter
        if self.use_filter:
            x, x_dot = f.x, f.x_dot
            bounds = kbe.update(x, x_dot, q, q_dot)
            r, r_dot = self._reference(t_k)
            u = f.step(r, r_dot, bounds)
            status = f.status_code
            if f.x >= self._x_end:  # the exact stop at the path end (guard mode)
                f.x, f.x_dot = self._x_end, 0.0
        else:
            r, x_dot, u = law.evaluate(t_k)
            x = r
            bounds = kbe.update(x, x_dot, q, q_dot)
            status = 0
        self._bounds = bounds
        tau_cmd = path_torque(kbe.b1, kbe.b2, u)
        torques = tau_cmd.tolist()  # Python floats: cheaper than NumPy here
        if not all(map(math.isfinite, torques)):
            raise FloatingPointError("non-finite torque")  # -> INTERNAL_ERROR
        tau = np.minimum(np.maximum(tau_cmd, self._tau_min), self._tau_max)
        if any(abs(a) > m for a, m in zip(torques, self._tau_max_l, strict=True)):
            flags |= ScalerStatus.TORQUE_SATURATED
        if status & _INFEASIBLE:
            flags |= ScalerStatus.INFEASIBLE
        if x_dot == 0.0 and u == 0.0 and t_k >= law.duration and x >= self.path.x_final:
            flags |= ScalerStatus.FINISHED
        dg = kbe.dq_path
        self.k += 1
        cmd = Command(
            q_d=kbe.q_path,
            q_dot_d=dg * x_dot,
            tau_cmd=tau_cmd,
            tau=tau,
            x=x,
            x_dot=x_dot,
            x_ddot=u,
            r=r,
            bounds=bounds,
            filter_status=status,
            status=int(flags),
            dq_path=dg,
            ddq_path=kbe.ddq_path,
            b1=kbe.b1,
            b2_ff=kbe.b2_ff,
        )
        self._last = cmd
        return cmd

    def _reference(self, t: float) -> tuple[float, float]:
        """``r_k`` and its forward difference; frozen at ``x`` in a fault stop."""
        if self._stopping:
            return self.filter.x, 0.0
        T = self.period
        r = min(self.time_law.r(t), self._x_end)
        r_next = min(self.time_law.r(t + T), self._x_end)
        return r, (r_next - r) / T  # forward difference, held (paper)

    def _catch_up(self, t) -> int:
        """Align the period counter with ``t``; step over skipped periods."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            return ScalerStatus.STALE_TIME
        if not math.isfinite(t):
            return ScalerStatus.STALE_TIME
        k_t = round(t / self.period)
        if k_t < self.k:
            return ScalerStatus.STALE_TIME
        if k_t == self.k:
            return 0
        if k_t - self.k > MAX_CATCH_UP:
            # A gap this long means the clock or the loop cannot be trusted.
            self._stopping = self.use_filter
            return ScalerStatus.STALE_TIME | ScalerStatus.FAULT_STOP
        # Periods without a call: the filter moves on with the last bounds.
        if self.use_filter:
            for k in range(self.k, k_t):
                r, r_dot = self._reference(k * self.period)
                self.filter.step(r, r_dot, self._bounds)
                if self.filter.x >= self._x_end:
                    self.filter.x, self.filter.x_dot = self._x_end, 0.0
        self.k = k_t
        return ScalerStatus.MISSED_PERIOD

    def _screen(self, q, q_dot) -> tuple[np.ndarray, np.ndarray, int]:
        """The state to use, and the flags of a bad or jumping measurement.

        The checks run over Python floats: NumPy's reductions (``all``,
        ``any``) cost microseconds each on arrays this small.
        """
        n = self.robot.n
        flags = 0
        try:
            q = np.asarray(q, dtype=float)
            q_dot = np.asarray(q_dot, dtype=float)
            if q.shape != (n,) or q_dot.shape != (n,):
                raise ValueError("wrong size")
            ql, vl = q.tolist(), q_dot.tolist()
            plausible = zip(vl, self._v_plausible, strict=True)
            if not (
                all(map(math.isfinite, ql)) and all(-m <= v <= m for v, m in plausible)
            ):
                flags = ScalerStatus.BAD_MEASUREMENT
        except (TypeError, ValueError):
            flags = ScalerStatus.BAD_MEASUREMENT
        if not flags:
            # Against the last state propagated, or, for the first sample,
            # against the path's start: the robot must begin on its path.
            predicted = self._predicted()[0].tolist()
            if any(
                abs(a - b) > tol
                for a, b, tol in zip(ql, predicted, self._jump_tolerance, strict=True)
            ):
                flags = ScalerStatus.JUMP
        if flags:
            self._bad_run += 1
            if self._bad_run >= self.fault_limit and self.use_filter:
                self._stopping = True
            q, q_dot = self._predicted()
        else:
            self._bad_run = 0
        self._q_last, self._q_dot_last, self._k_last = q, q_dot, self.k
        return q, q_dot, flags

    def _predicted(self) -> tuple[np.ndarray, np.ndarray]:
        """A stand-in for a bad measurement.

        The last state used, propagated to now, over a short glitch; the
        desired state on the path (no feedback) if there is no history or
        the sensors are given up on (fault stop).
        """
        if self._q_last is None or self._stopping:
            g, dg, _ = self.path.evaluate(self.filter.x)
            return g, dg * self.filter.x_dot
        dt = (self.k - self._k_last) * self.period
        return self._q_last + self._q_dot_last * dt, self._q_dot_last.copy()

    def _internal_error(self) -> Command:
        """The previous command held still, flagged; a safe default if none."""
        flags = ScalerStatus.INTERNAL_ERROR
        self.k += 1
        last = self._last
        if last is None:
            n = self.robot.n
            g, dg, ddg = self.path.evaluate(0.0)
            zero = np.zeros(n)
            last = Command(
                q_d=g, q_dot_d=zero, tau_cmd=zero, tau=zero, x=0.0, x_dot=0.0,
                x_ddot=0.0, r=0.0, bounds=self._bounds, filter_status=0, status=0,
                dq_path=dg, ddq_path=ddg, b1=zero, b2_ff=zero,
            )  # fmt: skip
        cmd = Command(
            **{
                **last.__dict__,
                "q_dot_d": np.zeros_like(last.q_dot_d),
                "status": int(flags),
            }
        )
        self._last = cmd
        return cmd


_INFEASIBLE = int(FilterStatus.INFEASIBLE)


@dataclass
class ScalingResult:
    """Time series and metrics of one closed-loop run.

    Arrays have one row per control instant ``t_k = k T``, ``k = 0..N-1``,
    holding the state measured at ``t_k`` and the command applied over
    ``[t_k, t_k + T)``.

    Attributes:
        t: Control instants [s].
        r: Reference ``r(t_k)`` [path units].
        x: Path parameter [path units].
        x_dot: Path velocity [path units/s].
        x_ddot: Path acceleration applied [path units/s^2].
        acc_min: ``U-`` [path units/s^2].
        acc_max: ``U+`` [path units/s^2].
        vel_max: ``xdot+`` [path units/s].
        q: True joint positions [m or rad], shape ``(N, n)``.
        q_dot: True joint velocities [m/s or rad/s].
        q_d: Desired joint positions ``Gamma(x_k)`` [m or rad].
        q_dot_d: Desired joint velocities [m/s or rad/s].
        tau_cmd: Computed torque before saturation [N or N m].
        tau: Applied (saturated) torque [N or N m].
        status: :class:`~trajscale.FilterStatus` bits per step.
        metrics: Summary figures, see :func:`compute_metrics`.
        robot: The robot simulated.
        path: The path followed.
        use_filter: Whether the time-law was scaled.
        wall_time: Wall-clock time of the loop [s].
    """

    t: np.ndarray
    r: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    acc_min: np.ndarray
    acc_max: np.ndarray
    vel_max: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_d: np.ndarray
    q_dot_d: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    status: np.ndarray
    robot: Robot
    path: Path
    use_filter: bool
    wall_time: float
    metrics: dict[str, Any] = field(default_factory=dict)

    def series(self) -> dict[str, np.ndarray]:
        """The time series by name, for ``numpy.savez`` or a CSV."""
        names = [
            "t",
            "r",
            "x",
            "x_dot",
            "x_ddot",
            "acc_min",
            "acc_max",
            "vel_max",
            "q",
            "q_dot",
            "q_d",
            "q_dot_d",
            "tau_cmd",
            "tau",
            "status",
        ]
        return {name: getattr(self, name) for name in names}


def simulate(
    robot: Robot,
    path: Path,
    time_law: TimeLaw,
    *,
    kp,
    kv,
    period: float = 1e-3,
    duration: float | None = None,
    max_step: float = 1e-4,
    noise: MeasurementNoise | None = None,
    use_filter: bool = True,
    guard: bool | dict = False,
    velocity_saturation: bool = True,
    progress: Callable[[float], None] | None = None,
) -> ScalingResult:
    """Close the loop of Fig. 1 around a simulated robot.

    Starts at rest on the path (``q = Gamma(0)``, ``x = xdot = 0``).

    Args:
        robot: The robot.
        path: The joint-space path.
        time_law: The reference ``r(t)``.
        kp: Proportional gains [N/m or N m/rad].
        kv: Derivative gains [N s/m or N m s/rad].
        period: Control and filter period [s].
        duration: Simulated time [s]; default: the time-law's duration + 2 s.
        max_step: Largest Runge-Kutta step of the plant [s].
        noise: Measurement noise, or ``None``.
        use_filter: Scale the time-law (``False``: the unscaled comparison).
        guard: Look-ahead velocity guard, as for :class:`OnlineScaler`.
        velocity_saturation: Saturate joint velocities in the plant.
        progress: Called with the fraction done, about every 1 %.

    Returns:
        The :class:`ScalingResult`.
    """
    if duration is None:
        duration = time_law.duration + 2.0
    n_steps = int(round(duration / period))
    if n_steps < 1:
        raise ValueError(
            f"duration = {duration!r} s is shorter than one period ({period!r} s)"
        )
    scaler = OnlineScaler(
        robot, path, time_law, kp, kv, period, use_filter=use_filter, guard=guard
    )
    q0 = path.evaluate(0.0)[0]
    plant = Plant(
        robot,
        q0,
        max_step=max_step,
        noise=noise,
        velocity_saturation=velocity_saturation,
    )
    n = robot.n
    scalars = np.empty((n_steps, 9))
    vectors = np.empty((6, n_steps, n))
    every = max(1, n_steps // 100)
    start = time.perf_counter()
    for k in range(n_steps):
        q_meas, q_dot_meas = plant.measure()
        cmd = scaler.update(q_meas, q_dot_meas)
        b = cmd.bounds
        scalars[k] = (
            k * period,
            cmd.r,
            cmd.x,
            cmd.x_dot,
            cmd.x_ddot,
            b.acc_min,
            b.acc_max,
            b.vel_max,
            cmd.filter_status,
        )
        vectors[0, k] = plant.q
        vectors[1, k] = plant.q_dot
        vectors[2, k] = cmd.q_d
        vectors[3, k] = cmd.q_dot_d
        vectors[4, k] = cmd.tau_cmd
        vectors[5, k] = cmd.tau
        plant.advance(cmd.tau, period)
        if progress is not None and k % every == 0:
            progress(k / n_steps)
    wall = time.perf_counter() - start
    if progress is not None:
        progress(1.0)
    s = scalars.T
    result = ScalingResult(
        t=s[0].copy(),
        r=s[1].copy(),
        x=s[2].copy(),
        x_dot=s[3].copy(),
        x_ddot=s[4].copy(),
        acc_min=s[5].copy(),
        acc_max=s[6].copy(),
        vel_max=s[7].copy(),
        status=s[8].astype(np.int64),
        q=vectors[0],
        q_dot=vectors[1],
        q_d=vectors[2],
        q_dot_d=vectors[3],
        tau_cmd=vectors[4],
        tau=vectors[5],
        robot=robot,
        path=path,
        use_filter=use_filter,
        wall_time=wall,
    )
    result.metrics = compute_metrics(
        result, x_end=scaler.filter.x if use_filter else None
    )
    return result


def compute_metrics(res: ScalingResult, x_end: float | None = None) -> dict[str, Any]:
    """Summary figures of a run.

    Keys: ``e_max`` [m or rad], the largest ``||Gamma(x_k) - q(t_k)||``;
    ``t_end`` [s]; ``x_final`` [path units]; ``torque_excess`` [N or N m],
    the largest ``|tau_cmd_i| - tau_max_i`` (0 if never exceeded by more
    than 1e-9 of the limit, i.e. rounding);
    ``torque_usage``, the largest ``|tau_cmd_i| / tau_max_i``;
    ``velocity_excess`` [m/s or rad/s], the largest ``|qdot_d_i| - qdot_max_i``
    (0 if never); ``saturated_steps``; ``infeasible_steps`` (filter status
    INFEASIBLE); ``tracking_lost_at`` / ``tracking_regained_at`` [s], the
    instants ``|x - r|`` crosses :data:`TRACKING_TOLERANCE`;
    ``t_arrival`` [s], the first instant ``x`` reaches the path end (None if
    never); ``us_per_period``, wall time per control period [us];
    ``e_tool_max`` [m], the largest distance between the desired and the
    actual position of a tool frame (``robot.tool_frames``);
    ``infeasible_intervals`` [s], the ``[start, end]`` of each stretch of
    infeasible steps.
    """
    robot = res.robot
    tau_max = robot.torque_limit
    err = np.linalg.norm(res.q_d - res.q, axis=1)
    # Excesses below 1e-9 of a limit are rounding, not excess.
    excess_tau = np.abs(res.tau_cmd) - tau_max * (1.0 + 1e-9)
    excess_vel = np.abs(res.q_dot_d) - robot.velocity_limit * (1.0 + 1e-9)
    lost = np.abs(res.x - res.r) > TRACKING_TOLERANCE
    change = np.flatnonzero(np.diff(lost.astype(np.int8)))
    lost_at = [float(res.t[i + 1]) for i in change if lost[i + 1]]
    regained_at = [float(res.t[i + 1]) for i in change if not lost[i + 1]]
    x_f = res.path.x_final
    arrived = np.flatnonzero(res.x >= x_f - 1e-9 * max(1.0, x_f))
    steps = res.t.size
    infeasible = (res.status & int(FilterStatus.INFEASIBLE)) != 0
    return {
        "e_max": float(err.max()),
        "t_end": float(res.t[-1] + (res.t[1] - res.t[0] if steps > 1 else 0.0)),
        "x_final": float(res.x[-1] if x_end is None else x_end),
        "torque_excess": float(max(0.0, excess_tau.max())),
        "torque_usage": float((np.abs(res.tau_cmd) / tau_max).max()),
        "velocity_excess": float(max(0.0, excess_vel.max())),
        "saturated_steps": int(np.count_nonzero(np.any(excess_tau > 0.0, axis=1))),
        "infeasible_steps": int(np.count_nonzero(infeasible)),
        "infeasible_intervals": _intervals(res.t, infeasible),
        "e_tool_max": _tool_error(robot, res.q_d, res.q),
        "tracking_lost_at": lost_at,
        "tracking_regained_at": regained_at,
        "t_arrival": float(res.t[arrived[0]]) if arrived.size else None,
        "us_per_period": 1e6 * res.wall_time / max(1, steps),
    }


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """``[start, end]`` times of the runs of ``True`` in ``mask``."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [
        [float(t[a]), float(t[b - 1])]
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _tool_error(robot: Robot, q_d: np.ndarray, q: np.ndarray) -> float | None:
    """Largest distance [m] between desired and actual tool positions."""
    if not robot.tool_frames:
        return None
    model, data = robot.model, robot.new_data()
    frames = [robot.frame_id(f) for f in robot.tool_frames]
    worst = 0.0
    for qd_k, q_k in zip(q_d, q, strict=True):
        pin.framesForwardKinematics(model, data, qd_k)
        wanted = [data.oMf[f].translation.copy() for f in frames]
        pin.framesForwardKinematics(model, data, q_k)
        for f, p in zip(frames, wanted, strict=True):
            worst = max(worst, float(np.linalg.norm(data.oMf[f].translation - p)))
    return worst


def scale_trajectory(
    config, *, use_filter: bool = True, noise: bool = False, progress=None
):
    """Run the closed loop described by a config: the front door.

    Args:
        config: A YAML file path or a loaded :class:`~trajscale.config.Config`.
        use_filter: Scale the time-law; ``False`` runs the unscaled reference.
        noise: Add the config's measurement noise.
        progress: Called with the fraction done.

    Returns:
        A :class:`ScalingResult`.

    Raises:
        TrajscaleError: For any problem with the config, robot or path.
    """
    from .config import Config, load_config

    cfg = config if isinstance(config, Config) else load_config(config)
    return run_config(
        cfg, cfg.build(), use_filter=use_filter, noise=noise, progress=progress
    )


def run_config(
    cfg,
    scenario,
    *,
    use_filter: bool = True,
    noise: bool = False,
    duration: float | None = None,
    progress=None,
) -> ScalingResult:
    """Simulate an already built config (``scenario = cfg.build()``).

    Args:
        cfg: The :class:`~trajscale.config.Config`.
        scenario: What ``cfg.build()`` returned (robot, path, time-law, gains).
        use_filter: Scale the time-law; ``False`` runs the unscaled reference.
        noise: Add the config's measurement noise.
        duration: Simulated time [s]; default: the config's.
        progress: Called with the fraction done.
    """
    sim = cfg.simulation
    return simulate(
        scenario.robot,
        scenario.path,
        scenario.time_law,
        kp=scenario.kp,
        kv=scenario.kv,
        period=cfg.controller.period,
        duration=sim.duration if duration is None else duration,
        max_step=sim.max_step,
        noise=sim.noise if noise else None,
        use_filter=use_filter and cfg.filter.enabled,
        guard=cfg.filter.guard_option,
        velocity_saturation=sim.velocity_saturation,
        progress=progress,
    )
