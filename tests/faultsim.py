"""Fault injection around the closed loop: the online object, a simulated plant.

Helper of ``tests/test_faults.py`` (not a test module). :func:`run` closes the
loop of :class:`~trajscale.OnlineScaler` around a :class:`~trajscale.Plant`
with the plant's velocity saturation off (the true joint velocity is then
what the controller achieves) and lets a :class:`Fault` corrupt what the
scaler sees: the readings, the calls (a missed call holds the last torque,
as a drive does), the clock, and the plant (an external push). The
simulation honours the scaler's torque off with the plant's brakes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trajscale import OnlineScaler, Plant, ScalerStatus
from trajscale.plant import MeasurementNoise, PlantMismatch

TORQUE_OFF = int(ScalerStatus.TORQUE_OFF)


class Fault:
    """No fault; subclasses override what they corrupt. ``k`` is the period."""

    def readings(self, k, q, q_dot):
        return q, q_dot

    def skip(self, k) -> bool:
        return False

    def clock(self, k, t):
        return t

    def push(self, k, n) -> np.ndarray | None:
        return None


@dataclass
class Record:
    """The run, one row per period."""

    q: np.ndarray  # true joint positions at the start of each period
    q_dot: np.ndarray  # true joint velocities
    tau: np.ndarray  # torque applied over the period (0 while braking)
    tau_cmd: np.ndarray  # unsaturated command
    status: np.ndarray  # ScalerStatus bits (0 for a skipped period)
    x: np.ndarray  # filter's path parameter
    called: np.ndarray  # whether update() was called
    commands: list = field(default_factory=list)

    def seen(self, flag) -> bool:
        return bool(np.any(self.status & int(flag)))

    def first(self, flag) -> int:
        hits = np.flatnonzero(self.status & int(flag))
        return int(hits[0]) if hits.size else -1


def make(scenario, period=1e-3, **options):
    """A scaler for a built config."""
    return OnlineScaler(
        scenario.robot,
        scenario.path,
        scenario.time_law,
        scenario.kp,
        scenario.kv,
        period,
        inertia_weighted=scenario.inertia_weighted,
        **options,
    )


def plant_for(scenario, q0=None, noise=None, mismatch=None, seed=0):
    q0 = scenario.path.evaluate(0.0)[0] if q0 is None else q0
    nz = None
    if noise is not None:
        nz = MeasurementNoise(q=noise[0], q_dot=noise[1], seed=seed)
    return Plant(
        scenario.robot,
        q0,
        noise=nz,
        velocity_saturation=False,
        mismatch=PlantMismatch(**mismatch) if mismatch else None,
    )


def run(scaler, plant, steps, fault=None, *, resume_at=(), t_clock=True, start=0):
    """Close the loop for ``steps`` periods; ``resume()`` at the given periods.

    With ``t_clock``, ``update`` gets the time (``fault.clock`` may change
    it); the plant always advances one period per period.
    """
    fault = fault or Fault()
    T = scaler.period
    n = scaler.robot.n
    rows = {
        k: np.zeros((steps, n)) for k in ("q", "q_dot", "tau", "tau_cmd")
    }  # fmt: skip
    status = np.zeros(steps, dtype=np.int64)
    xs = np.zeros(steps)
    called = np.zeros(steps, dtype=bool)
    commands = []
    tau = np.zeros(n)
    brake = False
    resumes = set(resume_at)
    for i in range(steps):
        k = start + i
        rows["q"][i], rows["q_dot"][i] = plant.q, plant.q_dot
        if k in resumes:
            scaler.resume()
        if not fault.skip(k):
            q, qd = fault.readings(k, *plant.measure())
            t = fault.clock(k, k * T) if t_clock else None
            cmd = scaler.update(q, qd, t=t)
            tau, brake = cmd.tau, bool(cmd.status & TORQUE_OFF)
            rows["tau_cmd"][i] = cmd.tau_cmd
            status[i], xs[i], called[i] = cmd.status, cmd.x, True
            commands.append(cmd)
        rows["tau"][i] = 0.0 if brake else tau
        push = fault.push(k, n)
        plant.advance(tau if push is None else tau + push, T, brake=brake)
    return Record(**rows, status=status, x=xs, called=called, commands=commands)


def at_rest(plant, robot, tol=1e-3) -> bool:
    """True joint velocities below ``tol`` of their limits."""
    return bool(np.all(np.abs(plant.q_dot) <= tol * robot.velocity_limit))


def within_limits(rec: Record, robot) -> bool:
    """True positions within the position limits over the whole run."""
    return bool(
        np.all(rec.q >= robot.position_lower) and np.all(rec.q <= robot.position_upper)
    )


def peak_usage(rec: Record, robot) -> tuple[float, float]:
    """Largest applied torque and true velocity, as fractions of the limits."""
    tau = np.abs(rec.tau) / robot.torque_limit
    vel = np.abs(rec.q_dot) / robot.velocity_limit
    return float(tau.max()), float(vel.max())
