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
The supervision and the modes other than tracking are in
:mod:`trajscale.modes` (:class:`~trajscale.modes.ScalerModes`), the tracking
period, its compiled common case and that kernel's setup in
:mod:`trajscale.follow` (:class:`~trajscale.follow.FollowPeriod`), both
bases of :class:`OnlineScaler`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._compiled import period as _period
from .bounds import BoundsEstimator
from .command import Command, CommandStage, ScalerStatus
from .command import _Bits as _F
from .estimates import (
    ACCELERATION_NOISE,
    ACCELERATION_NOISE_RATE_LIMITED,
    LoopEstimates,
)
from .filter import Bounds, VSFilter
from .follow import _INFEASIBLE, FollowPeriod, FollowSetup
from .guard import VelocityGuard
from .legs import LEAD, LEAD_TIME, Leg, lead_options
from .modes import _HOLD, _OFF, _STOP, _STOPPED, _TRACK, ScalerModes
from .monitor import (
    LimitMonitor,
    MeasurementScreen,
    MomentumObserver,
    PeriodClock,
    TorqueResidual,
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


class OnlineScaler(ScalerModes, FollowPeriod):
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
            # method, _py_follow and Leg.step (second or third order), in their
            # order, over the same kernels. It hands back the screen's
            # verdict where the readings are not clean or a limit trips, and
            # the period goes on here.
            leg = self._main
            out = fast.run(q, q_dot, self.k, leg.t_origin, leg.x_end, leg.finished)
            if type(out) is not tuple:
                self._apply_follow(leg, out)  # what it computed, kept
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
            cmd = self._py_follow(q, q_dot, flags)  # its torque staged there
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
