"""The online object: the control scheme of the paper's Fig. 1, one period a call.

:class:`OnlineScaler` is what a robot runs: one :meth:`~OnlineScaler.update`
per control period takes the measured joint state and returns the desired
``q_d``, ``qdot_d``, ``qddot_d``, the feed-forward torque and the saturated
computed torque. Inside, the kinematic bounds estimator turns the joint
limits into path bounds, the ATLS filter scales the reference time-law
within them, and the computed-torque law (9) is evaluated from the same
terms. :mod:`trajscale.scaling` closes the loop around a simulated plant with
this very object.

Each period runs, in order: the clock (``t`` against the period count), the
screening of the measurements (:mod:`trajscale.monitor`), the supervision
(faults that stop the robot, the start check, a resume), then, for the mode
the scaler is in, the bounds and the filter step and the torque, and last
the status. The modes:

* tracking the path (or the approach onto it, :mod:`trajscale.legs`);
* fault stop: the reference is frozen and the filter brakes along the path
  within the bounds, with feedback on the trusted state, then holds there;
* hold: a zero-velocity hold, with feedback, at a posture off the path (a
  start refused as off the path);
* torque off: nothing measured can be trusted; the torque is zero and the
  command asks for the brakes (``TORQUE_OFF``), ``q_d`` the last trusted
  posture within the limits and ``q_dot_d`` zero.

A fault stop, a hold or a torque off lasts until :meth:`OnlineScaler.resume`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ._compiled import period as _period
from .bounds import BoundsEstimator
from .command import Command, CommandStage, ScalerStatus
from .command import _Bits as _F
from .estimates import (
    ACCELERATION_NOISE,
    ACCELERATION_NOISE_RATE_LIMITED,
    LoopEstimates,
)
from .filter import Bounds, FilterStatus, VSFilter
from .follow import FollowSetup, apply_follow
from .guard import VelocityGuard
from .jerkfilter import JerkStatus
from .legs import LEAD, LEAD_TIME, Leg, lead_options
from .monitor import (
    LimitMonitor,
    MeasurementScreen,
    MomentumObserver,
    PeriodClock,
    TorqueResidual,
    all_within,
)
from .path import Path
from .robot import Robot
from .timelaw import TimeLaw

__all__ = ["Command", "Margin", "OnlineScaler", "ScalerStatus"]

#: Most periods :meth:`OnlineScaler.update` catches up after a gap in ``t``
#: (a longer gap realigns the clock and stops the robot along its path).
MAX_CATCH_UP = 100


@dataclass(frozen=True)
class Margin:
    """Room the plan leaves for what the model does not know.

    Attributes:
        torque: Fraction of the torque limits the look-ahead guard keeps
            free for the feedback and the model error (it raises the guard's
            own margin); without the guard, the per-period bounds use the
            limits shrunk by it. It must exceed the relative model error: a
            plant 30 % heavier needs 0.23 at least (1 - 1/1.3).
        velocity: Fraction of the joint velocity limits the plan keeps free
            for the tracking error, so that the true velocity stays within
            the limit when the desired one rides it. ``None`` (the
            default): 0.02 with the disturbance estimate on (a plant that
            clips its velocity at the limit, or a real arm that faults
            there, is met with the estimate's feedback noise otherwise),
            else 0.
        observer: Bandwidth [1/s] of a momentum observer whose estimate of
            the torque the model misses is fed forward and counted in the
            bounds (0: off). It removes the tracking error a payload or a
            mass error causes, but it feeds the velocity noise forward times
            ``observer H``: for clean velocity readings.
        disturbance: Bandwidth ``K`` [1/s] of the disturbance estimate
            (:class:`~trajscale.estimates.DisturbanceEstimate`): the torque
            the model misses (armature, friction, a payload), observed on the
            tracking error, fed forward and counted in the bounds. ``None``
            (the default): on, at ``4 sqrt(Kp)`` (4 times the bandwidth; at
            most ``0.4 / period``, ``0.2 / period`` with a torque-rate
            limit), with inertia-weighted feedback on every joint, off with
            the paper's gains; 0: off.
        estimate: Feed the feedback filtered joint positions and velocities
            (:class:`~trajscale.estimates.StateEstimate`, its gains set by
            the measured noise) rather than the raw readings. ``None``: on
            whenever the disturbance estimate is.
    """

    torque: float = 0.0
    velocity: float | None = None
    observer: float = 0.0
    disturbance: float | None = None
    estimate: bool | None = None

    def __post_init__(self) -> None:
        for name in ("torque", "velocity"):
            v = getattr(self, name)
            if v is None and name == "velocity":
                continue
            if not 0.0 <= v < 1.0:
                raise ValueError(
                    f"margin {name} = {v!r}: expected a fraction in [0, 1)"
                )
        if not (self.observer >= 0.0 and math.isfinite(self.observer)):
            raise ValueError(f"margin observer = {self.observer!r} 1/s: expected >= 0")
        d = self.disturbance
        if d is not None and not (d >= 0.0 and math.isfinite(d)):
            raise ValueError(f"margin disturbance = {d!r} 1/s: expected >= 0")


# The modes (see the module docstring).
_TRACK, _STOP, _HOLD, _OFF = range(4)
_INFEASIBLE = int(FilterStatus.INFEASIBLE) | int(JerkStatus.INFEASIBLE)
_STOPPED = {_STOP, _HOLD, _OFF}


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
        jump_tolerance: Smallest jump tolerance of a position reading from
            the last state propagated one period [m or rad], one number or
            one per joint; default ``10 qdot_max T + 0.05``. The tolerance
            used is the larger of this and six times the measured noise.
        fault_limit: Periods without a usable position (or velocity)
            reading after which the scaler stops the robot along its path
            (both: torque off); also the number of first readings averaged
            for the start check.
        t0: Time of the first period on the caller's clock [s]; default: the
            first ``t`` given to :meth:`update` (so ``time.monotonic()`` may
            be passed as it is).
        start_tolerance: Largest distance per joint of the first readings
            from the path's start, and of the final ones from its end for
            ``FINISHED`` [m or rad]; default ``jump_tolerance``.
        limit_margin: Distance from a position limit at which a joint moving
            out, beyond the path, stops the robot [m or rad].
        margin: A :class:`Margin` (or a dict of its fields) for model error.
        third_order: Options of the third-order scaling
            (:meth:`trajscale.viability.PathJerkLimits.cached`: ``grid``,
            ``rows``, ``margins``; and the lead governor's ``lead`` [m or
            rad], default :data:`~trajscale.legs.LEAD`, ``None`` for none,
            and ``lead_time`` [s], default
            :data:`~trajscale.legs.LEAD_TIME`, see
            :func:`~trajscale.legs.lead_cap`). It is on when the robot has a
            jerk or torque-rate limit (:attr:`~trajscale.Robot.third_order`):
            a :class:`~trajscale.jerkfilter.JerkFilter` then scales the
            time-law on the nominal dynamics, with the acceleration, jerk and
            torque-rate limits and a look-ahead of its own (the guard is not
            used), slowed where ``q_d`` runs more than ``lead`` ahead of the
            measured arm, and stops exactly at the path end; the approaches
            onto the path are jerk-limited too
            (:func:`~trajscale.legs.approach_jerk_limits`).
        inertia_weighted: Feedback in computed-torque form, ``H(q_d) (Kp e +
            Kv edot)`` with ``Kp`` [1/s^2] and ``Kv`` [1/s] (as
            :func:`~trajscale.control.bandwidth_gains` gives them): every
            joint then has the same closed-loop dynamics. ``True`` for every
            joint or one flag per joint; ``False``: the paper's ``Kp e + Kv
            edot``.

    :meth:`update` never raises: each :class:`Command` carries a
    :class:`ScalerStatus`.

    Example:
        >>> scaler = OnlineScaler(robot, path, time_law, kp, kv, 1e-3)
        >>> while running:
        ...     q, qdot = read_sensors()
        ...     cmd = scaler.update(q, qdot, t=time.monotonic())
        ...     send_torque(cmd.tau)  # brakes on if cmd.status & TORQUE_OFF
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
        t0: float | None = None,
        start_tolerance=None,
        limit_margin: float = 0.05,
        margin: Margin | dict | None = None,
        third_order: dict | None = None,
        inertia_weighted=False,
    ) -> None:
        if not (period > 0.0 and math.isfinite(period)):
            raise ValueError(f"period = {period!r} s must be > 0")
        self.robot = robot
        self.path = path
        self.time_law = time_law
        self.period = T = float(period)
        self.use_filter = use_filter
        self.margin = m = (
            margin if isinstance(margin, Margin) else Margin(**(margin or {}))
        )
        k_d = m.disturbance
        if k_d is None:  # default: on in the computed-torque form
            weighted = np.all(np.asarray(inertia_weighted, dtype=bool))
            k_d = 4.0 * math.sqrt(float(np.min(kp))) if weighted else 0.0
            # Under a torque-rate limit the torque cannot follow a faster
            # estimate, and the state estimate (trusting its prediction
            # more there) lags it: panda_real (armature, a payload) diverged
            # at 300 1/s and holds 8e-3 rad at 200.
            rated = np.any(np.isfinite(robot.torque_rate_limit))
            k_d = min(k_d, (0.2 if rated else 0.4) / T)
        v_margin = m.velocity
        if v_margin is None:
            v_margin = 0.02 if k_d > 0.0 else 0.0
        plan = robot  # the robot as the plan sees it: limits less the margins
        if v_margin or (m.torque and not guard):
            plan = dataclasses.replace(
                robot,
                torque_limit=robot.torque_limit * (1.0 - (0.0 if guard else m.torque)),
                velocity_limit=robot.velocity_limit * (1.0 - v_margin),
            )
        self._plan = plan
        #: The third-order bounds (``None`` in second order).
        self.jerk_limits = None
        if use_filter and plan.third_order:
            from .viability import PathJerkLimits

            options = dict(third_order or {})
            lead = lead_options(  # checked before the viable set is built
                options.pop("lead", LEAD), options.pop("lead_time", LEAD_TIME)
            )
            self.jerk_limits = PathJerkLimits.cached(plan, path, period=T, **options)
            guard = False  # the third order has a look-ahead of its own
        self.guard = None
        if guard and use_filter:
            options = dict(guard) if isinstance(guard, dict) else {}
            if m.torque:
                options["margin"] = max(options.get("margin", 0.02), m.torque)
            self.guard = VelocityGuard.cached(plan, path, **options)
        self._kp, self._kv, self._weighted = kp, kv, inertia_weighted
        self.estimator = BoundsEstimator(
            plan, path, kp, kv, guard=self.guard, period=T,
            inertia_weighted=inertia_weighted,
        )  # fmt: skip
        if self.jerk_limits is not None:
            from .jerkfilter import JerkFilter

            self.filter = JerkFilter(T)
        else:
            self.filter = VSFilter(T)
        exact = self.guard is not None or self.jerk_limits is not None
        x_end = path.x_final if exact else math.inf
        self._main = self._leg = Leg(
            path,
            time_law,
            self.estimator,
            self.filter,
            x_end,
            jerk_limits=self.jerk_limits,
        )
        if self.jerk_limits is not None:
            self._main.lead, self._main.lead_time = lead
        self._tau_max = robot.torque_limit
        self._tau_min = -robot.torque_limit
        self.estimator.saturate_at(self._tau_max)  # the actuator's, no margin
        self.k = 0
        n = robot.n
        if jump_tolerance is None:
            jump_tolerance = 10.0 * robot.velocity_limit * T + 0.05
        self.jump_tolerance = np.broadcast_to(
            np.asarray(jump_tolerance, dtype=float), (n,)
        ).copy()
        self.fault_limit = int(fault_limit)
        self.start_tolerance = (
            self.jump_tolerance.copy()
            if start_tolerance is None
            else np.broadcast_to(np.asarray(start_tolerance, dtype=float), (n,)).copy()
        )
        self.screen = MeasurementScreen(robot, T, self.jump_tolerance)
        # FINISHED's velocity floor per joint [m/s or rad/s].
        self._v_floor = (0.01 * robot.velocity_limit).tolist()
        self.limits = LimitMonitor(robot, path, limit_margin)
        self.residual = TorqueResidual(robot.torque_limit, T)
        self.observer = MomentumObserver(robot, T, m.observer) if m.observer else None
        on = k_d > 0.0 if m.estimate is None else bool(m.estimate)
        # The velocity [m/s or rad/s] from which a joint pushed outwards holds
        # its disturbance estimate (a plant that clips at the limit).
        v_hold = robot.velocity_limit
        #: The state and disturbance estimates
        #: (:class:`~trajscale.estimates.LoopEstimates`; ``None``: neither).
        rate = robot.torque_rate_limit
        rate_limited = rate is not None and bool(np.any(np.isfinite(rate)))
        self.estimates = (
            LoopEstimates(
                n, T, k_d, on, v_hold,
                acceleration_noise=ACCELERATION_NOISE_RATE_LIMITED
                if rate_limited else ACCELERATION_NOISE,
            )
            if k_d > 0.0 or on
            else None
        )  # fmt: skip
        #: The torque-rate stage (``None``: no torque-rate limit).
        self.stage = CommandStage(robot.torque_limit, rate, T) if rate_limited else None
        self.clock = PeriodClock(T, t0)
        self._mode = _TRACK
        self._cause = 0  # ScalerStatus bits of what stopped the robot
        self._gap = False  # a long gap was met by the clock this period
        self._start_sum = np.zeros(n)  # the first readings less Gamma(0)
        self._start_sq = np.zeros(n)
        self._start_count = 0
        self._start_unsure = False  # this reading is off the start, undecided
        self._pause_data = robot.new_data()
        self._rejoin = False  # resume() asked to rejoin the path
        self._refused_start = False  # ... and from its start
        self._from_hold = False  # ... and from a hold
        self._q_hold: np.ndarray | None = None
        self._g_hold = np.zeros(n)
        self._tau_applied = np.zeros(n)
        self._bounds = Bounds(-math.inf, math.inf, 0.0, math.inf)
        self._last: Command | None = None
        #: The compiled common period, where it applies (the filter on, no
        #: momentum observer) and trajscale._period is built; it runs the
        #: estimates and the stage too.
        self._fast = None
        if _period is not None and use_filter and self.observer is None:
            main = self._main
            self._fast = _period.FollowCore(
                FollowSetup(
                    screen=self.screen, estimator=self.estimator,
                    residual=self.residual, filter=self.filter,
                    time_law=time_law, command=Command,
                    jerk_limits=self.jerk_limits, loop=self.estimates,
                    stage=self.stage, period=T, duration=time_law.duration,
                    x_final=path.x_final, position_low=self.limits.low,
                    position_high=self.limits.high,
                    start_tolerance=self.start_tolerance,
                    v_floor=np.asarray(self._v_floor), lead=main.lead,
                    lead_time=main.lead_time, infeasible_status=_INFEASIBLE,
                )
            )  # fmt: skip

    # ------------------------------------------------------------------ API

    @property
    def t(self) -> float:
        """Time of the next sample on the scaler's clock [s] (0 at the first)."""
        return self.k * self.period

    @property
    def fault(self) -> ScalerStatus:
        """What stopped the robot (cause flags), ``OK`` when not stopped."""
        return ScalerStatus(self._cause if self._mode in _STOPPED else 0)

    @property
    def sensor_offset(self) -> np.ndarray:
        """Sensor steps found, subtracted from the position readings [m or rad]."""
        return np.array(self.screen.offset)

    def resume(self, accept_measurement: bool = False) -> None:
        """Leave a fault stop, a hold or a torque off: follow the path again.

        From a fault stop the reference runs on from where the robot
        stopped (it was frozen). From a hold or a torque off, the scaler
        first finds where the arm is, at the next period: on the path (the
        start of it after a refused start), tracking restarts from there at
        rest; off it, a slow approach onto it (``APPROACH``) comes first.
        The look-ahead guard is turned on if it was off (computed here,
        once): catching up from rest is where the filter alone can be
        trapped.

        Args:
            accept_measurement: Drop the sensor offset found so far and take
                the readings as they are (the arm may then be off the path,
                and approaches it).
        """
        if accept_measurement and any(self.screen.offset):
            self.screen.reset_offset()
            self._rejoin = True
        if self.guard is None and self.use_filter and self._mode in _STOPPED:
            self._use_guard()
        self._from_hold = self._mode == _HOLD
        if self._mode in (_HOLD, _OFF):
            self._rejoin = True
        elif self._mode == _STOP and not self._rejoin:
            self._leg.retime(self.k * self.period)
        self._mode = _TRACK
        self._cause = 0
        self._main.finished = self._leg.finished = False
        self.screen.clear_runs()
        self.residual.reset()
        if self.observer is not None:
            self.observer.reset()
        self._reset_estimates()

    def _use_guard(self) -> None:
        """Turn the look-ahead guard on (resuming without it can trap the filter).

        From rest behind its reference the filter catches up at the velocity
        bound, and the paper's filter alone can then reach a velocity from
        which the path cannot be braked along (see the README); a resume
        therefore always runs with the guard, computed here once.
        """
        options = {"margin": max(0.02, self.margin.torque)}
        self.guard = VelocityGuard.cached(self._plan, self.path, **options)
        self.estimator.guard = self.guard
        self._main.x_end = self.path.x_final

    def update(self, q, q_dot, t: float | None = None) -> Command:
        """Run one control period at the measured state; never raises.

        Args:
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].
            t: Time of the measurement [s] on the caller's clock (see
                ``t0``); ``None``: the next period.

        Returns:
            The :class:`Command` of the period, with its status; the filter
            is advanced to the next sample.
        """
        try:
            return self._update(q, q_dot, t)
        except Exception:  # the real-time path must not raise
            return self._internal_error()

    # ------------------------------------------------------------ a period

    def _update(self, q, q_dot, t) -> Command:
        flags = 0 if t is None else self._clock(t)
        fast = self._fast
        if (
            fast is not None
            and not flags
            and self._mode == _TRACK
            and self._leg is self._main
            and not self._rejoin
            and self._start_count >= self.fault_limit
        ):
            # The common case compiled (trajscale/_period_c/follow.c): this
            # method, _follow and Leg.step (second or third order), in their
            # order, over the same kernels. It hands back the screen's
            # verdict where the readings are not clean or a limit trips, and
            # the period goes on here.
            leg = self._main
            out = fast.run(q, q_dot, self.k, leg.t_origin, leg.x_end, leg.finished)
            if type(out) is not tuple:
                apply_follow(self, leg, out)  # what it computed, kept
                self.k += 1
                self._tau_applied = out.tau
                self._last = out
                return out
            bad, jump, step = out
        else:
            bad, jump, step = self.screen.screen(q, q_dot, self.k)
        if bad:
            flags |= _F.BAD_MEASUREMENT
        if jump:
            flags |= _F.JUMP
        q, q_dot = self.screen.q, self.screen.q_dot
        if q is not None:
            self._supervise(q, q_dot, step)
        if self.screen.offset_set:
            flags |= _F.SENSOR_OFFSET
        followed = False
        if q is None or self._mode == _OFF or self._rejoin:
            # No reading to start from (yet), or nothing trusted: torque off.
            cmd = self._torque_off(flags)
        elif self._mode == _HOLD:
            cmd = self._hold(q, q_dot, flags)
        elif (
            self._start_unsure
            and self._mode == _TRACK
            and self._start_count < self.fault_limit
        ):
            cmd = self._pause(q, q_dot, flags)
        else:
            cmd = self._follow(q, q_dot, flags)  # its torque staged there
            followed = True
        if self.stage is not None and not followed:
            self._stage_other(cmd)
        self.k += 1
        self._tau_applied = cmd.tau
        self._last = cmd
        return cmd

    def _clock(self, t) -> int:
        """Align the period count with ``t``; step over skipped periods."""
        k_t = self.clock.period_of(t, self.k)
        if k_t is None:
            return _F.STALE_TIME
        if k_t == self.k:
            return 0
        T = self.period
        if k_t - self.k > MAX_CATCH_UP:
            # Too long to catch up: the clock is realigned and the filter
            # restarts from the measured state (in _supervise).
            self.k = k_t
            self._gap = True
            return _F.MISSED_PERIOD
        if self.use_filter and self._mode in (_TRACK, _STOP):
            leg, frozen = self._leg, self._mode == _STOP
            for k in range(self.k, k_t):  # the filter moves on, last bounds
                leg.coast(k * T, T, frozen, self._bounds)
        self.k = k_t
        if self.observer is not None:
            self.observer.reset()
        self._reset_estimates()
        return _F.MISSED_PERIOD

    def _supervise(self, q, q_dot, step: bool) -> None:
        """Faults that stop the robot, the start check, a rejoin after resume."""
        s, limit = self.screen, self.fault_limit
        if self._mode == _OFF:
            return
        if s.position_run >= limit and s.velocity_run >= limit:
            self._stop(_F.TORQUE_OFF, _OFF)
            return
        cause = 0
        if step:
            cause |= _F.SENSOR_OFFSET
        if s.position_run >= limit:
            cause |= _F.JUMP if s.run_jumped else _F.BAD_MEASUREMENT
        if s.velocity_run >= limit:
            cause |= _F.BAD_MEASUREMENT
        if self._gap:
            self._gap = False
            cause |= _F.LONG_GAP
            self._resync(q, q_dot)
        if self.limits.tripped(q, q_dot) >= 0:
            cause |= _F.POSITION_LIMIT
        if self._rejoin and not cause and s.position_run == 0:
            self._rejoin = False
            self._start_count = self.fault_limit  # no start check again
            self._join(q)
        elif (
            self._start_count < self.fault_limit
            and self._mode == _TRACK
            and self._start_check(q)
        ):
            cause |= _F.OFF_PATH
        if cause:
            self._stop(cause, self._mode if self._mode == _HOLD else _STOP)

    def _start_check(self, q) -> bool:
        """Whether the first readings say the arm is off the path's start.

        A sequential test on the deviations from ``Gamma(0)``: decided as
        soon as their mean, give or take three standard errors, is clearly
        within or beyond ``start_tolerance`` (at the second reading without
        noise), else on the mean of ``fault_limit`` readings. Refused, the
        arm is held where it is (the mean of the readings); :meth:`resume`
        approaches the path's start.
        """
        dev = q - self.path.evaluate(0.0)[0]
        self._start_sum += dev
        self._start_sq += dev * dev
        n = self._start_count = self._start_count + 1
        mean = self._start_sum / n
        tol = self.start_tolerance
        self._start_unsure = False
        if n < self.fault_limit:
            if n < 2:
                self._start_unsure = bool(np.any(np.abs(dev) > tol))
                return False
            var = np.maximum(self._start_sq / n - mean * mean, 0.0) * n / (n - 1)
            half = 3.0 * np.sqrt(var / n)
            if np.all(np.abs(mean) + half <= tol):
                self._start_count = self.fault_limit  # on the path: done
                return False
            if not np.any(np.abs(mean) - half > tol):
                self._start_unsure = bool(np.any(np.abs(dev) > tol))
                return False  # not clear yet
        elif not np.any(np.abs(mean) > tol):
            return False
        self._start_count = self.fault_limit
        self._enter_hold(self.path.evaluate(0.0)[0] + mean)
        self.filter.reset(0.0, 0.0)
        self._refused_start = True
        return True

    def _stop(self, cause: int, mode: int) -> None:
        self._cause |= int(cause)
        self._mode = mode
        if mode == _OFF:
            self.filter.reset(self.filter.x, 0.0)
            self.screen.rebase()
            self.residual.reset()
            if self.observer is not None:
                self.observer.reset()
            self._reset_estimates()

    def _reset_estimates(self) -> None:
        """Forget the state and disturbance estimates (stops, gaps, resume)."""
        if self.estimates is not None:
            self.estimates.reset()

    def _follow(self, q, q_dot, flags: int) -> Command:
        """Track (or brake along) the current leg: bounds, filter, torque."""
        T = self.period
        leg = self._leg
        kbe = leg.estimator
        t_k = self.k * T
        comp = None
        if self.observer is not None:
            comp = -self.observer.update(q, q_dot, self._tau_applied)
        q_fb, v_fb = q, q_dot  # what the feedback sees
        est = self.estimates
        if est is not None:
            q_fb, v_fb = est.feedback(q, q_dot, self.screen)
        seen, found = comp, []
        if est is not None and est.bandwidth > 0.0 and self.use_filter:

            def comp_now():  # needs this period's H and desired velocity
                c = est.disturbance(kbe.h, kbe.v_path, v_fb)
                found.append(c)
                return c if seen is None else seen + c

            comp = comp_now
        if self.use_filter:
            x, x_dot, u, r, bounds, status = leg.step(
                t_k, T, q_fb, v_fb, self._mode == _STOP, comp
            )
            if found:
                comp = found[0] if seen is None else seen + found[0]
            else:
                comp = seen
        else:
            r, x_dot, u = self.time_law.evaluate(t_k)
            x = r
            bounds = kbe.update(x, x_dot, q_fb, v_fb)
            status = 0
        self._bounds = bounds
        # Non-finite torque: FloatingPointError -> INTERNAL_ERROR.
        tau_cmd, tau, saturated, correction, model_torque = kbe.command(u)
        if comp is not None:
            tau_cmd = tau_cmd + comp
            correction = correction + comp
            if not np.all(np.isfinite(tau_cmd)):
                raise FloatingPointError("non-finite torque")
            tau = np.minimum(np.maximum(tau_cmd, self._tau_min), self._tau_max)
            saturated = bool(np.any(np.abs(tau_cmd) > self._tau_max))
        if saturated:
            flags |= _F.TORQUE_SATURATED
        if status & _INFEASIBLE:
            flags |= _F.INFEASIBLE
        if self.stage is not None:
            tau, limited = self.stage.apply(tau)
            if limited:
                flags |= _F.RATE_LIMITED
        if est is not None:
            est.predict(
                kbe.dq_path, kbe.ddq_path, x_dot, u, tau, model_torque, comp, kbe.h
            )
        # The residual counts only while the scaled path is tracked: stops
        # and approaches have transients of their own, and the unscaled
        # comparison loses its path to the limits, not to the model.
        if (
            self.use_filter
            and self._mode == _TRACK
            and not leg.approach
            and self.residual.update(correction, model_torque)
        ):
            flags |= _F.MODEL_MISMATCH
        if leg.approach:
            flags |= _F.APPROACH
            if leg.done(t_k) and self._mode == _TRACK:
                self._leg = self._main  # on the path: track it from here
                self._main.retime(t_k + T)
        elif self._mode == _TRACK and (
            leg.finished or self._finished(t_k, x, u, q, q_dot, kbe)
        ):
            leg.finished = True  # latched: until a resume or a new leg
            flags |= _F.FINISHED
        dg = kbe.dq_path
        return Command(
            q_d=kbe.q_path,
            q_dot_d=kbe.v_path,
            tau_cmd=tau_cmd,
            tau=tau,
            x=x,
            x_dot=x_dot,
            x_ddot=u,
            r=r,
            bounds=bounds,
            filter_status=status,
            status=self._status(flags),
            dq_path=dg,
            ddq_path=kbe.ddq_path,
            b1=kbe.b1,
            b2_ff=kbe.b2_ff if comp is None else kbe.b2_ff + comp,
            x_dddot=leg.jerk,
        )

    def _stage_other(self, cmd: Command) -> None:
        """The torque-rate stage on a hold's, a pause's, a torque off's command."""
        if cmd.status & _F.TORQUE_OFF:
            if self.screen.q is not None:  # not before the first reading
                self.stage.reset(np.zeros(self.robot.n))  # the brakes hold
        else:
            cmd.tau, limited = self.stage.apply(cmd.tau)
            if limited:
                cmd.status |= _F.RATE_LIMITED

    def _finished(self, t, x, u, q, q_dot, kbe) -> bool:
        """The time-law and the filter at the end, the measured arm at rest there."""
        if self.use_filter:
            if not self._leg.done(t):
                return False
        elif not (t >= self.time_law.duration and x >= self.path.x_final):
            return False
        v_tol = [
            max(f, 4.0 * s)
            for f, s in zip(self._v_floor, self.screen.noise_v.mean, strict=True)
        ]
        return all_within(kbe.q_path, q, self.start_tolerance) and all_within(
            q_dot, None, v_tol
        )

    def _status(self, flags: int) -> int:
        if self._mode in _STOPPED:
            flags |= _F.FAULT_STOP | self._cause
        return int(flags)

    # --------------------------------------------------- stops and rejoining

    def _hold(self, q, q_dot, flags: int) -> Command:
        """Zero-velocity hold at ``_q_hold``, with feedback and gravity."""
        return self._hold_at(self._q_hold, self._g_hold, self._h_hold, q, q_dot, flags)

    def _pause(self, q, q_dot, flags: int) -> Command:
        """At rest where the arm is, while the start check decides.

        A first reading off the path's start is not yet a verdict (one noisy
        reading can be): the filter waits, and the command holds the arm
        where it is rather than pull it at the start (a torque step the
        third order's torque-rate limit would not allow).
        """
        robot, zero = self.robot, np.zeros(self.robot.n)
        data = self._pause_data
        q_hold = np.clip(q, robot.position_lower, robot.position_upper)
        g = pin.rnea(robot.model, data, q_hold, zero, zero)
        h = pin.crba(robot.model, data, q_hold)
        return self._hold_at(q_hold, g, h, q, q_dot, flags)

    def _hold_at(self, q_hold, g_hold, h_hold, q, q_dot, flags: int) -> Command:
        n = self.robot.n
        kbe = self.estimator
        if kbe.weighted is None:
            tau_cmd = g_hold + kbe.kp * (q_hold - q) - kbe.kv * q_dot
        else:
            tau_cmd = g_hold + kbe.feedback(h_hold, q_hold - q, -q_dot)
        tau = np.minimum(np.maximum(tau_cmd, self._tau_min), self._tau_max)
        if np.any(np.abs(tau_cmd) > self._tau_max):
            flags |= _F.TORQUE_SATURATED
        zero = np.zeros(n)
        return self._command(q_hold, tau_cmd, tau, g_hold, zero, flags)

    def _torque_off(self, flags: int) -> Command:
        """Zero torque; ``q_d`` the last trusted posture within the limits."""
        robot = self.robot
        q = self.screen.q
        if q is None:
            q = self.path.evaluate(self.filter.x)[0]
        q_d = np.clip(q, robot.position_lower, robot.position_upper)
        zero = np.zeros(robot.n)
        flags |= _F.TORQUE_OFF
        return self._command(q_d, zero, zero, zero, zero, flags)

    def _command(self, q_d, tau_cmd, tau, b2_ff, zero, flags) -> Command:
        f = self.filter
        return Command(
            q_d=q_d, q_dot_d=zero, tau_cmd=tau_cmd, tau=tau, x=f.x, x_dot=0.0,
            x_ddot=0.0, r=f.x, bounds=self._bounds, filter_status=0,
            status=self._status(flags), dq_path=zero, ddq_path=zero, b1=zero,
            b2_ff=b2_ff,
        )  # fmt: skip

    def _enter_hold(self, q_hold: np.ndarray) -> None:
        robot = self.robot
        self._q_hold = np.clip(q_hold, robot.position_lower, robot.position_upper)
        zero = np.zeros(robot.n)
        data = robot.new_data()
        self._g_hold = pin.rnea(robot.model, data, self._q_hold, zero, zero)
        self._h_hold = pin.crba(robot.model, data, self._q_hold).copy()
        self._mode = _HOLD

    def _resync(self, q, q_dot) -> None:
        """After a long gap: the filter restarts where the arm is measured."""
        self.residual.reset()
        if self.observer is not None:
            self.observer.reset()
        self._reset_estimates()
        if self.use_filter:
            self._leg.resync(q, q_dot, ahead=0.25)

    def _join(self, q) -> None:
        """Rejoin the path after a resume: from here at rest, or approach it."""
        if self._from_hold and self.jerk_limits is not None:
            q = self._q_hold  # the third order's q_d runs on from the hold's
        main = self._leg = self._main
        if self._refused_start:  # a refused start starts at the start
            self._refused_start = False
            main.filter.reset(0.0, 0.0)
        else:
            main.resync(q, q_dot=None, ahead=0.05)
        q_path = self.path.evaluate(main.filter.x)[0]
        t = self.k * self.period
        # Tracking starts from rest on the path: a start from off it makes
        # the feed-forward that of another posture (and light joints then
        # overshoot their velocity limits), so anything beyond the noise is
        # approached first.
        near = np.maximum(1e-3, 4.0 * np.asarray(self.screen.noise_q.mean))
        if np.all(np.abs(q_path - q) <= near):
            main.retime(t)
            return
        third = None if self.jerk_limits is None else self.jerk_limits.limits.margins
        leg = Leg.approach_to(
            self._plan, q, q_path, self._kp, self._kv, t, self.period,
            inertia_weighted=self._weighted, third_order=third,
        )  # fmt: skip
        if leg is None:  # not feasible: keep holding where the arm is
            self._enter_hold(q)
            self._stop(_F.OFF_PATH, _HOLD)
        else:
            leg.estimator.saturate_at(self._tau_max)
            leg.lead, leg.lead_time = self._main.lead, self._main.lead_time
            self._leg = leg

    def _internal_error(self) -> Command:
        """Torque off, latched: the scaler cannot be trusted this period."""
        self.k += 1
        try:
            self._stop(ScalerStatus.INTERNAL_ERROR, _OFF)
            cmd = self._torque_off(int(ScalerStatus.INTERNAL_ERROR))
        except Exception:  # even that failed: a bare zero-torque command
            self._mode = _OFF
            self._cause |= ScalerStatus.INTERNAL_ERROR
            zero = np.zeros(self.robot.n)
            cmd = Command(
                q_d=zero, q_dot_d=zero, tau_cmd=zero, tau=zero, x=0.0, x_dot=0.0,
                x_ddot=0.0, r=0.0, bounds=self._bounds, filter_status=0,
                status=int(ScalerStatus.INTERNAL_ERROR | ScalerStatus.TORQUE_OFF
                           | ScalerStatus.FAULT_STOP),
                dq_path=zero, ddq_path=zero, b1=zero, b2_ff=zero,
            )  # fmt: skip
        self._tau_applied = cmd.tau
        self._last = cmd
        return cmd
