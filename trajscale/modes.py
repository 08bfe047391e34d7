"""The online object's modes: the supervision, the stops, the rejoin.

:class:`ScalerModes` is a base of :class:`~trajscale.online.OnlineScaler`
(not used alone: its methods run on the scaler's state). Each period, after
the screen, :meth:`~ScalerModes._supervise` decides the faults that stop the
robot, the start check and a rejoin after a resume; the modes other than
tracking (see :mod:`trajscale.online`) make the period's command here:

* fault stop: the filter brakes along the path
  (:class:`~trajscale.follow.FollowPeriod`, frozen), then holds there;
* hold: a zero-velocity hold with feedback at a posture off the path;
* pause: at rest where the arm is while the start check decides;
* torque off: zero torque, the brakes asked for;

and a resume rejoins the path (from a hold or a torque off, through an
approach onto it if the arm is off it).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .command import Command, ScalerStatus
from .command import _Bits as _F
from .legs import Leg

__all__ = ["ScalerModes"]

# The modes (see trajscale.online's docstring).
_TRACK, _STOP, _HOLD, _OFF = range(4)
_STOPPED = {_STOP, _HOLD, _OFF}


class ScalerModes:
    """The supervision and the modes of :class:`~trajscale.online.OnlineScaler`."""

    # ---------------------------------------------------------- supervision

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

    def _status(self, flags: int) -> int:
        if self._mode in _STOPPED:
            flags |= _F.FAULT_STOP | self._cause
        return int(flags)

    # --------------------------------------------------- stops and rejoining

    def _stage_other(self, cmd: Command) -> None:
        """The torque-rate stage on a hold's, a pause's, a torque off's command."""
        if cmd.status & _F.TORQUE_OFF:
            if self.screen.q is not None:  # not before the first reading
                self.stage.reset(np.zeros(self.robot.n))  # the brakes hold
        else:
            cmd.tau, limited = self.stage.apply(cmd.tau)
            if limited:
                cmd.status |= _F.RATE_LIMITED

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
