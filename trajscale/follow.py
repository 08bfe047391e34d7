"""One tracking period of the online object, and the seam of its kernel.

The period :class:`~trajscale.online.OnlineScaler` runs while it tracks the
path (or brakes along it) is defined here in Python; its common case is
also compiled (``trajscale/_period_c/follow.c``, ``FollowCore``), a
transcription of that reference, equal to it bit for bit
(``tests/test_period_parity.py``). The kernel gets what it needs through one
explicit setup, :class:`FollowSetup`, built once by the scaler; per period it
takes the readings and the main leg's state and returns the
:class:`~trajscale.command.Command`, writing into no Python object:
:func:`apply_follow` keeps what the period changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .command import ScalerStatus

__all__ = ["FollowSetup", "apply_follow"]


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


def apply_follow(scaler, leg, cmd) -> None:
    """Keep what a compiled period computed and wrote nowhere.

    The bounds of the period (held through a stop or a missed period), the
    leg's path jerk and its ``FINISHED`` latch, and the paper filter's exact
    stop at the leg's ``x_end`` (:meth:`~trajscale.legs.Leg.step`), as the
    reference makes them.

    Args:
        scaler: The :class:`~trajscale.online.OnlineScaler`.
        leg: Its main leg, the one the kernel ran.
        cmd: The period's :class:`~trajscale.command.Command`.
    """
    scaler._bounds = cmd.bounds
    if cmd.status & _FINISHED:
        leg.finished = True  # latched: until a resume or a new leg
    if scaler.jerk_limits is not None:
        leg.jerk = cmd.x_dddot
        return
    f = leg.filter
    if f.x >= leg.x_end:  # the exact stop at the path end
        f.x, f.x_dot = leg.x_end, 0.0


_FINISHED = int(ScalerStatus.FINISHED)
