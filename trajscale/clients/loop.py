"""The online loop on a robot, written once against :class:`RobotClient`.

:func:`run_on_robot` runs a config on a real (or served) robot: it reads the
arm's state, approaches the path's start from wherever the arm is with the
scaler's own jerk-limited approach leg (the scaler refuses a start off the
path and holds, :meth:`~trajscale.OnlineScaler.resume` plans the approach),
then follows the path with a fresh :class:`~trajscale.OnlineScaler` (the one
``trajscale run`` simulates, or the unscaled reference) inside the robot's
read / send cycle, on the robot's own clock, and ends the motion at rest
(``FINISHED``). A robot that compensates gravity itself is sent the command
less ``g(q)`` at the measured posture. The path's part is recorded as a
:class:`~trajscale.scaling.ScalingResult` of the measured state, scored by
the same :func:`~trajscale.scaling.compute_metrics` as a simulated run.

Each period's Python work (from the state read to the torque handed to the
client) is measured, and the periods the robot's clock skipped are counted.
The loop's thread runs the motion at a real-time priority (``SCHED_FIFO``,
:data:`LOOP_PRIORITY`) where the operating system grants it, as libfranka's
``RealtimeConfig.kEnforce`` does, and at its own priority otherwise: on a
shared machine a loop at the ordinary priority misses its budget (measured
on 2 cores at a load of 7 to 12, against franka-sim: see the README).
"""

from __future__ import annotations

import gc
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..command import ScalerStatus
from ..online import OnlineScaler
from ..scaling import ScalingResult, compute_metrics, scaler_options
from .base import RobotClient, RobotClientError

__all__ = ["RobotRun", "run_on_robot"]

#: Longest approach onto the path's start [s] before the run gives up.
APPROACH_TIMEOUT = 20.0

#: The loop thread's real-time priority (``SCHED_FIFO``, 1 to 99) during the
#: motion, where the operating system grants it.
LOOP_PRIORITY = 80

#: Farthest a joint may be from the path's start [m or rad] for the run to
#: start on the path without an approach.
ON_START = 1e-3

_FAULT = int(ScalerStatus.FAULT_STOP)
_OFF_PATH = int(ScalerStatus.OFF_PATH)
_APPROACH = int(ScalerStatus.APPROACH)
_FINISHED = int(ScalerStatus.FINISHED)
_TORQUE_OFF = int(ScalerStatus.TORQUE_OFF)

# The phases of a run.
_APPROACHING, _PATH = 1, 2


@dataclass
class RobotRun:
    """What a run on a robot did, measured.

    Attributes:
        outcome: ``"FINISHED"`` (at rest at the path's end), ``"reflex"``,
            ``"lost"`` or ``"refused"`` (the robot or its link failed: see
            ``error``), ``"fault stop"`` (the scaler stopped the arm: see
            the scaler's status), ``"torque off"`` or ``"timeout"``.
        result: The path's part (from the first period on the path), as a
            simulated run records it, from the measured state (``q`` and
            ``q_meas`` alike); ``None`` if the arm never reached the path.
        error: The robot's failure, or ``None``.
        approach_time: Time from the first period to the path's start [s]
            (0 when the arm started on it).
        work: Python work of each period, from the state read to the torque
            handed to the client [s] (the scaler, the gravity, the record).
        lost_cycles: Periods the robot's clock skipped between two reads.
        t: Robot time of each period from the first [s].
        q: Measured joint positions of every period [m or rad].
        q_dot: Measured joint velocities [m/s or rad/s].
        q_d: Desired joint positions of every period [m or rad] (the
            approach's, then the path's).
        tau_sent: Torque sent each period [N or N m] (less gravity for a
            robot that compensates it).
        scaler_status: :class:`~trajscale.ScalerStatus` bits per period.
        metrics: The result's metrics and the run's own (``outcome``,
            ``reflex``, ``approach_time``, ``periods``, ``lost_cycles``,
            ``work_us_mean``, ``work_us_p50``, ``work_us_p99``,
            ``work_us_max``, ``torque_sent_usage``, ``torque_rate_sent_usage``,
            ``realtime_priority``: the loop's ``SCHED_FIFO`` priority, or
            ``None`` where it ran at its ordinary one).
    """

    outcome: str
    result: ScalingResult | None
    error: RobotClientError | None
    approach_time: float
    work: np.ndarray
    lost_cycles: int
    t: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_d: np.ndarray
    tau_sent: np.ndarray
    scaler_status: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)


class _Recorder:
    """Preallocated rows of every period (no allocation in the loop)."""

    SCALARS = (
        "t", "r", "x", "x_dot", "x_ddot", "x_dddot", "acc_min", "acc_max",
        "vel_max", "status", "scaler_status", "residual", "phase", "work",
    )  # fmt: skip
    VECTORS = ("q", "q_dot", "q_d", "q_dot_d", "tau_cmd", "tau", "tau_sent")

    def __init__(self, steps: int, n: int) -> None:
        self.k = 0
        # Written through once here: the first touch of fresh pages (huge
        # pages, zeroed on demand) took 8 ms of the first period.
        self.scalars = np.empty((steps, len(self.SCALARS)))
        self.vectors = np.empty((len(self.VECTORS), steps, n))
        self.scalars.fill(0.0)
        self.vectors.fill(0.0)

    def row(self, t, cmd, scaler, state, tau_sent, phase) -> None:
        k = self.k
        if k >= len(self.scalars):
            return
        b = cmd.bounds
        self.scalars[k, :13] = (
            t, cmd.r, cmd.x, cmd.x_dot, cmd.x_ddot, cmd.x_dddot, b.acc_min,
            b.acc_max, b.vel_max, cmd.filter_status, cmd.status,
            scaler.residual.level, phase,
        )  # fmt: skip
        v = self.vectors
        v[0, k], v[1, k], v[2, k], v[3, k] = state.q, state.q_dot, cmd.q_d, cmd.q_dot_d
        v[4, k], v[5, k], v[6, k] = cmd.tau_cmd, cmd.tau, tau_sent
        self.k = k + 1

    def work(self, seconds: float) -> None:
        if 0 < self.k <= len(self.scalars):
            self.scalars[self.k - 1, 13] = seconds

    def get(self, name: str) -> np.ndarray:
        if name in self.SCALARS:
            return self.scalars[: self.k, self.SCALARS.index(name)]
        return self.vectors[self.VECTORS.index(name), : self.k]


def _scaler(cfg, scenario, use_filter: bool, **options) -> OnlineScaler:
    """The scaler ``trajscale run`` simulates for ``cfg`` (no plant)."""
    return OnlineScaler(
        scenario.robot,
        scenario.path,
        scenario.time_law,
        **scaler_options(cfg, scenario, use_filter=use_filter),
        **options,
    )


def run_on_robot(
    cfg,
    client: RobotClient,
    *,
    scenario=None,
    use_filter: bool = True,
    duration: float | None = None,
    approach_timeout: float = APPROACH_TIMEOUT,
    realtime_priority: int | None = LOOP_PRIORITY,
    on_period=None,
) -> RobotRun:
    """Run a config on a robot through ``client``.

    The motion ends with :meth:`~RobotClient.finish` (libfranka's
    ``motion_finished``) in every outcome but the robot's own error, after
    which nothing is sent: at rest on the path's end (``FINISHED``), or where
    a fault stop, a torque off or the time limit left the arm.

    Args:
        cfg: The :class:`~trajscale.config.Config`; its controller period
            must be the robot's.
        client: The robot's :class:`~trajscale.clients.base.RobotClient`
            (not yet connected).
        scenario: ``cfg.build()``, if already built.
        use_filter: Scale the time-law; ``False`` follows the unscaled
            reference (the approach is scaled all the same).
        duration: Longest time on the path [s]; default the config's
            simulation duration.
        approach_timeout: Longest approach onto the path's start [s].
        realtime_priority: The loop thread's ``SCHED_FIFO`` priority during
            the motion (restored after it), where the operating system grants
            it; ``None`` keeps the thread's own scheduling.
        on_period: Called as ``on_period(k, state)`` after each period's
            torque is sent (for tests: a stall, a fault).

    Returns:
        The :class:`RobotRun`; a reflex, a refused or a lost connection is
        its ``error`` (nothing is sent after it).

    Raises:
        TrajscaleError: The config cannot be built, its period is not the
            robot's, or ``realtime_priority`` is not from 1 to 99.
    """
    from ..exceptions import ConfigError, TrajscaleError

    scenario = cfg.build() if scenario is None else scenario
    robot = scenario.robot
    T = float(cfg.controller.period)
    if not math.isclose(T, client.period, rel_tol=1e-9):
        raise ConfigError(
            f"the control period {T} s is not the robot's {client.period} s",
            key="controller.period",
            hint=f"set controller.period: {client.period}",
        )
    duration = cfg.simulation.duration if duration is None else float(duration)
    if realtime_priority is not None and not (
        isinstance(realtime_priority, int) and 1 <= realtime_priority <= 99
    ):
        raise TrajscaleError(
            f"realtime_priority = {realtime_priority!r}: expected an integer "
            "SCHED_FIFO priority from 1 to 99, or None"
        )
    # Both scalers are built before the robot is touched: their tables take
    # far longer than a period.
    # The approach's scaler refuses any start beyond ON_START (the path's
    # scaler would take one within its start tolerance, with a torque step
    # of its feedback): it approaches from there.
    approach = _scaler(cfg, scenario, True, start_tolerance=ON_START)
    follow = _scaler(cfg, scenario, use_filter)
    rec = _Recorder(int((approach_timeout + duration) / T) + 10, robot.n)
    model, data = robot.model, robot.new_data()
    gravity = pin.computeGeneralizedGravity
    compensated = client.gravity_compensated
    q_start = scenario.path.evaluate(0.0)[0]

    outcome, error = "timeout", None
    t0 = t_path = last_tau = None
    clock = time.perf_counter
    collecting = gc.isenabled()
    restore = granted = None
    try:
        first = client.connect()
        on_path = bool(np.all(np.abs(first.q - q_start) <= ON_START))
        phase = _PATH if on_path else _APPROACHING
        scaler = follow if on_path else approach
        # What the arm holds before the first command: gravity (the robot's
        # own compensation) or nothing; the scaler's torque-rate stage
        # starts from it.
        held = gravity(model, data, first.q).copy() if compensated else None
        if not on_path:
            _plan_approach(approach, first)
        _applied(scaler, held)
        # No garbage collection inside the loop (a pause of milliseconds).
        gc.collect()
        gc.freeze()
        gc.disable()
        restore, granted = _realtime(realtime_priority)
        client.start()
        while True:
            state = client.read()
            began = clock()
            if t0 is None:
                t0 = state.t
                t_path = t0 if on_path else None
            cmd = scaler.update(state.q, state.q_dot, state.t)
            status = cmd.status
            if phase == _APPROACHING and not status & (_FAULT | _APPROACH):
                # At rest on the path's start: the path's own scaler from
                # here, as a simulated run starts.
                phase, scaler, t_path = _PATH, follow, state.t
                _applied(follow, last_tau)
                cmd = follow.update(state.q, state.q_dot, state.t)
                status = cmd.status
            tau = cmd.tau
            if compensated:
                tau = tau - gravity(model, data, state.q)
            t = state.t - t0
            done = True
            if status & _TORQUE_OFF:
                outcome = "torque off"
            elif phase == _APPROACHING and (status & _FAULT or t > approach_timeout):
                outcome = "fault stop" if status & _FAULT else "timeout"
            elif phase == _PATH and status & _FINISHED:
                outcome = "FINISHED"
            elif phase == _PATH and state.t - t_path > duration:
                outcome = "fault stop" if status & _FAULT else "timeout"
            else:
                done = False
            last_tau = cmd.tau
            rec.row(t, cmd, scaler, state, tau, phase)
            rec.work(clock() - began)  # the Python work, up to the send
            if done:
                client.finish(tau)
            else:
                client.send(tau)
            if done:
                break
            if on_period is not None:
                on_period(rec.k, state)
    except RobotClientError as exc:
        outcome, error = exc.kind, exc
    finally:
        client.close()
        if restore is not None:
            os.sched_setscheduler(0, *restore)
        if collecting:
            gc.enable()
        gc.unfreeze()
    run = _run(rec, robot, scenario.path, use_filter, follow, outcome, error,
               client.lost_cycles(), t_path, t0)  # fmt: skip
    run.metrics["realtime_priority"] = granted
    return run


def _realtime(priority: int | None):
    """Run the calling thread at ``SCHED_FIFO`` ``priority``, if granted.

    Returns:
        ``(restore, granted)``: the thread's former ``(policy, param)`` and
        the priority granted, or ``(None, None)`` (not asked, not permitted,
        or no such scheduler here).
    """
    if priority is None or not hasattr(os, "sched_setscheduler"):
        return None, None
    try:
        former = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except OSError:  # not permitted (no CAP_SYS_NICE, no RLIMIT_RTPRIO)
        return None, None
    return former, int(priority)


def _applied(scaler: OnlineScaler, tau) -> None:
    """Tell the scaler's torque-rate stage the torque the arm has now.

    The scaler rate-limits its torque from the last it sent; a scaler that
    sent none (the path's, taking over from the approach's; the approach's,
    whose planning periods sent nothing) starts from the torque the arm has.
    A scaler without the stage is left as it is.
    """
    stage = getattr(scaler, "stage", None)
    if stage is not None and tau is not None:
        stage.reset(np.array(tau, dtype=float))


def _plan_approach(scaler: OnlineScaler, state) -> None:
    """Plan the approach from the arm's posture before torque control starts.

    The scaler refuses the start off the path (its start check, on the
    posture read at rest), :meth:`~trajscale.OnlineScaler.resume` asks for
    the approach, and the next period plans it: the planning (its bounds
    along the leg) takes several periods' time, spent here rather than in
    the robot's loop. The scaler's clock then follows the robot's from the
    first period read (its ``t0`` is not set yet).
    """
    for _ in range(scaler.fault_limit + 2):
        cmd = scaler.update(state.q, state.q_dot)
        if cmd.status & _FAULT and cmd.status & _OFF_PATH:
            scaler.resume()
            scaler.update(state.q, state.q_dot)  # plans the approach leg
            return


def _run(rec, robot, path, use_filter, follow, outcome, error, lost, t_path, t0):
    """The :class:`RobotRun` of the recorded periods."""
    phase = rec.get("phase")
    on = np.flatnonzero(phase == _PATH)
    result = None
    if on.size:
        s = slice(on[0], None)
        g = {name: rec.get(name)[s].copy() for name in rec.SCALARS + rec.VECTORS}
        result = ScalingResult(
            t=g["t"] - g["t"][0],
            r=g["r"],
            x=g["x"],
            x_dot=g["x_dot"],
            x_ddot=g["x_ddot"],
            acc_min=g["acc_min"],
            acc_max=g["acc_max"],
            vel_max=g["vel_max"],
            q=g["q"],
            q_dot=g["q_dot"],
            q_d=g["q_d"],
            q_dot_d=g["q_dot_d"],
            tau_cmd=g["tau_cmd"],
            tau=g["tau"],
            q_meas=g["q"].copy(),
            q_dot_meas=g["q_dot"].copy(),
            status=g["status"].astype(np.int64),
            scaler_status=g["scaler_status"].astype(np.int64),
            residual=g["residual"],
            x_dddot=g["x_dddot"],
            robot=robot,
            path=path,
            use_filter=use_filter,
            wall_time=float(g["work"].sum()),
        )
        result.metrics = compute_metrics(
            result, x_end=follow.filter.x if use_filter else None
        )
    work = rec.get("work").copy()
    t = rec.get("t").copy()
    tau_sent = rec.get("tau_sent").copy()
    metrics: dict[str, Any] = dict(result.metrics) if result is not None else {}
    metrics.update(_run_metrics(robot, t, work, tau_sent, lost))
    metrics["outcome"] = outcome
    metrics["reflex"] = list(error.reflex) if error is not None else []
    approach_time = 0.0 if t_path is None or t0 is None else float(t_path - t0)
    metrics["approach_time"] = approach_time if t_path is not None else None
    return RobotRun(
        outcome=outcome,
        result=result,
        error=error,
        approach_time=approach_time,
        work=work,
        lost_cycles=int(lost),
        t=t,
        q=rec.get("q").copy(),
        q_dot=rec.get("q_dot").copy(),
        q_d=rec.get("q_d").copy(),
        tau_sent=tau_sent,
        scaler_status=rec.get("scaler_status").astype(np.int64),
        metrics=metrics,
    )


def _run_metrics(robot, t, work, tau_sent, lost) -> dict[str, Any]:
    """Timing and the torque sent, against the robot's limits."""
    out: dict[str, Any] = {"periods": int(t.size), "lost_cycles": int(lost)}
    if work.size:
        us = 1e6 * work
        out.update(
            work_us_mean=float(us.mean()),
            work_us_p50=float(np.percentile(us, 50)),
            work_us_p99=float(np.percentile(us, 99)),
            work_us_max=float(us.max()),
        )
        out["torque_sent_usage"] = float((np.abs(tau_sent) / robot.torque_limit).max())
    if t.size > 1:
        dt = np.diff(t)
        rate = np.abs(np.diff(tau_sent, axis=0)) / np.maximum(dt, 1e-9)[:, None]
        limit = robot.torque_rate_limit
        finite = np.isfinite(limit)
        out["torque_rate_sent_usage"] = (
            float((rate[:, finite] / limit[finite]).max()) if finite.any() else None
        )
    return out
