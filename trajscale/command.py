"""What one period of the online object returns: the command, its status.

:meth:`trajscale.OnlineScaler.update` returns a :class:`Command` every
period, whatever happened; :class:`ScalerStatus` says what that was.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ._compiled import period as _period
from .filter import Bounds, flag_names

__all__ = ["Command", "CommandStage", "PyCommandStage", "ScalerStatus"]


class ScalerStatus(enum.IntFlag):
    """What :meth:`~trajscale.OnlineScaler.update` met and did in one period.

    Several flags can be set at once; ``OK`` (0) is a normal period, and
    ``str()`` gives the names (``"MISSED_PERIOD|FAULT_STOP"``). While
    the scaler is stopped (fault stop, hold or torque off), every command
    carries ``FAULT_STOP`` and the flags of the cause, until
    :meth:`~trajscale.OnlineScaler.resume`.
    """

    OK = 0
    #: ``q`` or ``q_dot`` was non-finite, of the wrong size, or implausible
    #: (a velocity beyond ten times its limit, a position far beyond its
    #: limits): the best estimate left was used instead. As a cause: a run of
    #: ``fault_limit`` of them.
    BAD_MEASUREMENT = 1
    #: The position reading jumped from the last state propagated in time by
    #: more than the jump tolerance (which adapts to the measurement noise)
    #: and was not used. As a cause: a run of ``fault_limit`` of them.
    JUMP = 2
    #: ``t`` skipped periods: the filter was advanced over them first (up to
    #: :data:`~trajscale.online.MAX_CATCH_UP` periods; a longer gap is
    #: ``LONG_GAP``).
    MISSED_PERIOD = 4
    #: ``t`` was not finite, or not after the last period's: handled as the
    #: next period (a ``t`` behind realigns the clock to it).
    STALE_TIME = 8
    #: Stopped: see the cause flags set with it. Cleared by
    #: :meth:`~trajscale.OnlineScaler.resume`.
    FAULT_STOP = 16
    #: The computed torque exceeded a limit and was saturated.
    TORQUE_SATURATED = 32
    #: No command kept every bound: an interval was empty or a limit could
    #: not be held (:attr:`~trajscale.FilterStatus.INFEASIBLE`,
    #: :attr:`~trajscale.jerkfilter.JerkStatus.INFEASIBLE`). A motion that
    #: must brake or must accelerate, riding the boundary of what the robot
    #: can do, is not infeasible (``FilterStatus.MUST_BRAKE`` and
    #: ``MUST_ACCELERATE`` in :attr:`Command.filter_status`).
    INFEASIBLE = 64
    #: At the end of the path and of the time-law, and the measured state is
    #: at rest there. Latched once set: it stays set (while tracking) until
    #: a :meth:`~trajscale.OnlineScaler.resume` or a new leg.
    FINISHED = 128
    #: An unexpected error inside the period: torque off, latched.
    INTERNAL_ERROR = 256
    #: A jump stayed at its new level: a sensor step, measured and
    #: subtracted from the readings from then on (set while it is). As a
    #: cause: the period it was found.
    SENSOR_OFFSET = 512
    #: A joint came within the limit margin of its position limit, outside
    #: the path, moving out (a cause).
    POSITION_LIMIT = 1024
    #: Nothing measured can be trusted (``fault_limit`` periods without a
    #: usable position or velocity reading), or before the first usable
    #: reading: zero torque, the brakes should hold the arm.
    TORQUE_OFF = 2048
    #: The arm is not on the path: a start refused (the first readings are
    #: farther than ``start_tolerance`` from the path's start) or a resume
    #: from off the path that cannot be planned.
    OFF_PATH = 4096
    #: Moving onto the path after a resume from off it.
    APPROACH = 8192
    #: The torque the model misses (the feedback the loop keeps needing,
    #: low-passed) is above its tolerance: the plant is not the model.
    MODEL_MISMATCH = 16384
    #: ``t`` jumped more than :data:`~trajscale.online.MAX_CATCH_UP`
    #: periods: the clock was realigned, the filter restarted from the
    #: measured state (a cause).
    LONG_GAP = 32768
    #: The torque sent was held to the torque-rate limit: the computed one
    #: (feed-forward and feedback, saturated) changed faster than
    #: ``robot.torque_rate_limit`` allows (:class:`CommandStage`).
    RATE_LIMITED = 65536

    def __str__(self) -> str:
        return flag_names(self)


@dataclass
class Command:
    """What :meth:`~trajscale.OnlineScaler.update` returns for one control period.

    Attributes:
        q_d: Desired joint positions ``Gamma(x_k)`` [m or rad].
        q_dot_d: Desired joint velocities ``Gamma'(x_k) xdot_k`` [m/s or rad/s].
        tau_cmd: Computed torque (8) before saturation [N or N m].
        tau: The torque sent: ``tau_cmd`` saturated to the torque limits
            and held to the torque-rate limit (:class:`CommandStage`)
            [N or N m].
        x: Path parameter at this sample [path units].
        x_dot: Path velocity [path units/s].
        x_ddot: Path acceleration over the coming period [path units/s^2]
            (with a jerk limit: its mean over the period).
        r: Reference ``r(t_k)`` [path units].
        bounds: The estimator's bounds for this period.
        filter_status: :class:`~trajscale.FilterStatus` bits of the step.
        status: :class:`ScalerStatus` bits of the period.
        dq_path: ``Gamma'(x_k)`` [joint units per path unit].
        ddq_path: ``Gamma''(x_k)`` [joint units per path unit^2].
        b1: ``H(Gamma) Gamma'`` of the period [N or N m per path unit/s^2].
        b2_ff: Feed-forward part of ``b2`` [N or N m] (with the margin's
            observer, its compensation included); the gravity torque of the
            posture in a hold, zero in a torque off.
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
    #: Path jerk over the coming period [path units/s^3] (third order; else 0).
    x_dddot: float = 0.0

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


class _Bits:
    """:class:`ScalerStatus` bits as plain ints, for the per-period path.

    ``IntFlag`` arithmetic costs about a microsecond an operation.
    """

    BAD_MEASUREMENT = int(ScalerStatus.BAD_MEASUREMENT)
    JUMP = int(ScalerStatus.JUMP)
    MISSED_PERIOD = int(ScalerStatus.MISSED_PERIOD)
    STALE_TIME = int(ScalerStatus.STALE_TIME)
    FAULT_STOP = int(ScalerStatus.FAULT_STOP)
    TORQUE_SATURATED = int(ScalerStatus.TORQUE_SATURATED)
    INFEASIBLE = int(ScalerStatus.INFEASIBLE)
    FINISHED = int(ScalerStatus.FINISHED)
    SENSOR_OFFSET = int(ScalerStatus.SENSOR_OFFSET)
    POSITION_LIMIT = int(ScalerStatus.POSITION_LIMIT)
    TORQUE_OFF = int(ScalerStatus.TORQUE_OFF)
    OFF_PATH = int(ScalerStatus.OFF_PATH)
    APPROACH = int(ScalerStatus.APPROACH)
    MODEL_MISMATCH = int(ScalerStatus.MODEL_MISMATCH)
    LONG_GAP = int(ScalerStatus.LONG_GAP)
    RATE_LIMITED = int(ScalerStatus.RATE_LIMITED)


class PyCommandStage:
    """The last stage of the torque sent: the torque-rate limit, every period.

    The readable reference; :class:`CommandStage` is the same compiled where
    ``trajscale._period`` is built, bit for bit.

    ``tau_k`` is the saturated computed torque moved at most ``rate T`` from
    the torque sent the period before, then held within the torque limits:
    ``|tau_k - tau_{k-1}| <= rate T`` and ``|tau_k| <= tau_max`` whatever the
    feedback does (the previous torque is within the limits, so both hold).
    The first torque after :meth:`reset` has no previous one (a start: the
    arm holds itself); after a torque off the previous one is zero.

    Args:
        torque_limit: Torque limits per joint [N or N m].
        torque_rate_limit: Torque-rate limits per joint [N/s or N m/s]
            (infinite: none for that joint).
        period: Control period [s].
    """

    def __init__(self, torque_limit, torque_rate_limit, period: float) -> None:
        self._limit = np.asarray(torque_limit, dtype=float)
        self._step = _step(torque_rate_limit, period)
        self.last: np.ndarray | None = None

    def reset(self, tau=None) -> None:
        """Forget the last torque sent (``None``), or set it [N or N m]."""
        self.last = None if tau is None else np.array(tau, dtype=float)

    def apply(self, tau: np.ndarray) -> tuple[np.ndarray, bool]:
        """The torque to send and whether the rate limit changed it.

        Args:
            tau: The saturated computed torque [N or N m].
        """
        last = self.last
        if last is None:
            self.last = tau
            return tau, False
        step = self._step
        sent = np.minimum(np.maximum(tau, last - step), last + step)
        limited = bool(np.any(sent != tau))
        if limited:
            limit = self._limit
            sent = np.minimum(np.maximum(sent, -limit), limit)
        self.last = sent
        return sent, limited


def _step(torque_rate_limit, period: float) -> np.ndarray:
    """The largest torque change in a period [N or N m].

    ``rate T`` a relative 1e-9 inside: differences in floating point hold it.
    """
    return np.asarray(torque_rate_limit, dtype=float) * (float(period) * (1.0 - 1e-9))


if _period is not None:

    class CommandStage(_period.StageCore):  # noqa: D101 (the reference's)
        __doc__ = PyCommandStage.__doc__

        def __init__(self, torque_limit, torque_rate_limit, period: float) -> None:
            limit = np.asarray(torque_limit, dtype=float)
            step = _step(torque_rate_limit, period)
            self._setup(
                torque_limit=limit, step=np.broadcast_to(step, limit.shape).copy()
            )

else:
    CommandStage = PyCommandStage  # type: ignore[misc]
