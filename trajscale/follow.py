"""One tracking period of the online object, and the seam of its kernel.

The period :class:`~trajscale.online.OnlineScaler` runs while it tracks the
path (or brakes along it) is defined here in Python; its common case is
also compiled (``trajscale/_period_c/follow.c``, ``FollowCore``), a
transcription of that reference, equal to it bit for bit
(``tests/test_period_parity.py``). The kernel gets what it needs through one
explicit setup, :class:`FollowSetup`, built once by the scaler; per period it
takes the readings and the main leg's state and returns the
:class:`~trajscale.command.Command`; it sets no Python attribute (the
filter is stepped through its API), and
:meth:`FollowPeriod._apply_follow` keeps what else the period changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .command import Command, ScalerStatus
from .command import _Bits as _F
from .filter import FilterStatus
from .jerkfilter import JerkStatus
from .modes import _STOP, _TRACK
from .monitor import all_within

__all__ = ["FollowPeriod", "FollowSetup"]

#: The filter status bits of an infeasible step (either order's filter).
_INFEASIBLE = int(FilterStatus.INFEASIBLE) | int(JerkStatus.INFEASIBLE)


class FollowPeriod:
    """The tracking period of :class:`~trajscale.online.OnlineScaler` (a base).

    Not used alone: its methods run on the scaler's state. The period is
    :meth:`_py_follow`; where the compiled common case ran instead,
    :meth:`_apply_follow` keeps what it returned.
    """

    def _py_follow(self, q, q_dot, flags: int) -> Command:
        """Track (or brake along) the current leg: bounds, filter, torque.

        The Python reference of the compiled common case (``FollowCore``),
        and the period wherever that does not apply.
        """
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
        b2_ff = kbe.b2_ff if comp is None else kbe.b2_ff + comp
        start = kbe.start_friction(u)  # in tau_cmd: the feed-forward's
        if start is not None:
            b2_ff = b2_ff + start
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
            b2_ff=b2_ff,
            x_dddot=leg.jerk,
        )

    def _apply_follow(self, leg, cmd: Command) -> None:
        """Keep what the compiled period computed and wrote nowhere.

        The bounds of the period (held through a stop or a missed period),
        the leg's path jerk and its ``FINISHED`` latch, and the paper
        filter's exact stop at the leg's ``x_end``
        (:meth:`~trajscale.legs.Leg.step`), as the reference makes them.

        Args:
            leg: The main leg, the one the kernel ran.
            cmd: The period's :class:`~trajscale.command.Command`.
        """
        self._bounds = cmd.bounds
        if cmd.status & _FINISHED:
            leg.finished = True  # latched: until a resume or a new leg
        if self.jerk_limits is not None:
            leg.jerk = cmd.x_dddot
            return
        f = leg.filter
        if f.x >= leg.x_end:  # the exact stop at the path end
            f.x, f.x_dot = leg.x_end, 0.0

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


@dataclass(frozen=True)
class FollowSetup:
    """What the compiled tracking period (``FollowCore``) is given, once.

    ``FollowCore(setup)`` reads every field by name at construction, never
    per period; the parts it steps are the scaler's own (their compiled
    cores: the kernel runs their C code directly, the filter through its
    public API).

    Attributes:
        screen: The scaler's :class:`~trajscale.screen.MeasurementScreen`
            (compiled).
        estimator: The main leg's :class:`~trajscale.bounds.BoundsEstimator`
            (compiled).
        residual: The scaler's :class:`~trajscale.monitor.TorqueResidual`
            (compiled).
        filter: The main leg's filter, a :class:`~trajscale.filter.VSFilter`
            or, in the third order, a :class:`~trajscale.jerkfilter.JerkFilter`:
            stepped and read through its API (``step``, ``x``, ``x_dot``,
            ``u``, ``status_code``; ``a_mean`` and ``bounds`` in the third
            order).
        time_law: The main leg's reference ``r(t)``
            (:class:`~trajscale.timelaw.TimeLaw`).
        command: The class of what a period returns
            (:class:`~trajscale.command.Command`), called with its fields in
            order.
        jerk_limits: The third order's bounds
            (:class:`~trajscale.viability.PathJerkLimits`); ``None`` for the
            paper's filter.
        loop: The state and disturbance estimates
            (:class:`~trajscale.estimates.LoopEstimates`, compiled); ``None``:
            neither.
        stage: The torque-rate stage (:class:`~trajscale.command.CommandStage`,
            compiled); ``None``: no torque-rate limit.
        period: Control period ``T`` [s].
        duration: Duration of ``time_law`` [s].
        x_final: End of the path [path units].
        position_low: Position per joint below which a joint moving further
            out trips the limit monitor [m or rad]
            (:attr:`~trajscale.monitor.LimitMonitor.low`).
        position_high: Likewise above [m or rad].
        start_tolerance: Largest distance per joint of the arm from ``q_d``
            at the path end for ``FINISHED`` [m or rad].
        v_floor: Velocity per joint under which the arm is at rest for
            ``FINISHED`` (at least four times the measured velocity noise)
            [m/s or rad/s].
        lead: The third order's lead governor: how far ``q_d`` may run ahead
            of the measured arm [m or rad] (:func:`~trajscale.legs.lead_cap`);
            ``None``: no governor.
        lead_time: The governor's time constant [s].
        sensor_offset_flag: The :class:`~trajscale.command.ScalerStatus` bit
            set while a sensor offset is subtracted.
        saturated_flag: The bit of a saturated torque.
        infeasible_flag: The bit of an infeasible filter step.
        mismatch_flag: The bit of the torque residual's mismatch.
        finished_flag: The bit of ``FINISHED``.
        rate_limited_flag: The bit of the torque-rate stage acting.
        infeasible_status: The filter status bits that make a step infeasible
            (:class:`~trajscale.filter.FilterStatus` and
            :class:`~trajscale.jerkfilter.JerkStatus` ``INFEASIBLE``).
    """

    screen: Any
    estimator: Any
    residual: Any
    filter: Any
    time_law: Any
    command: Any
    jerk_limits: Any
    loop: Any
    stage: Any
    period: float
    duration: float
    x_final: float
    position_low: np.ndarray
    position_high: np.ndarray
    start_tolerance: np.ndarray
    v_floor: np.ndarray
    lead: float | None
    lead_time: float
    infeasible_status: int
    sensor_offset_flag: int = int(ScalerStatus.SENSOR_OFFSET)
    saturated_flag: int = int(ScalerStatus.TORQUE_SATURATED)
    infeasible_flag: int = int(ScalerStatus.INFEASIBLE)
    mismatch_flag: int = int(ScalerStatus.MODEL_MISMATCH)
    finished_flag: int = int(ScalerStatus.FINISHED)
    rate_limited_flag: int = int(ScalerStatus.RATE_LIMITED)


_FINISHED = int(ScalerStatus.FINISHED)
