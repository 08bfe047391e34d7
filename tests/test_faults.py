"""Fault injection in closed loop: every fault stops the arm safely, and
``resume()`` brings it back to its path (integration tests).

The online object drives a simulated plant (velocity saturation off, so the
true joint velocity is what the controller achieves; brakes on torque off)
while a fault corrupts what it sees. For each fault: the fault is in the
status, the arm ends at rest, within its position limits, the applied
torque and the true joint velocity within their limits; then ``resume()``
and the arm follows its path again (to ``FINISHED`` on the Panda). The
Panda runs use the velocity margin (4 %), which keeps the true velocity
within its limit when the desired one rides it; the runs are short: the
whole Panda line takes 0.62 s.
"""

from __future__ import annotations

import math

import faultsim as fs
import numpy as np
import pytest
import yaml

from trajscale import Margin, ScalerStatus, load_config
from trajscale._resources import configs_dir
from trajscale.config import Config

pytestmark = pytest.mark.integration

S = ScalerStatus
K_FAULT = 250  # the fault starts 0.25 s into the Panda line (the issue's)


@pytest.fixture(scope="module")
def panda():
    """The Panda line with the paper-form gains the README's table used."""
    data = yaml.safe_load((configs_dir() / "panda_line.yaml").read_text())
    data["controller"] = {
        "kp": [300, 300, 300, 300, 40, 40, 15],
        "kv": [20, 20, 20, 20, 3, 3, 1],
        "period": 1e-3,
    }
    return Config.from_dict(data).build()


@pytest.fixture(scope="module")
def paper():
    return load_config(configs_dir() / "paper_xy.yaml").build()


class NaNs(fs.Fault):
    """From ``k0`` on (until cleared), the chosen readings are NaN."""

    def __init__(self, positions=True, velocities=True, k0=K_FAULT):
        self.positions, self.velocities, self.k0 = positions, velocities, k0
        self.active = True

    def readings(self, k, q, qd):
        if self.active and k >= self.k0:
            q = q * math.nan if self.positions else q
            qd = qd * math.nan if self.velocities else qd
        return q, qd


class Garbage(fs.Fault):
    """Position readings with 0.3 rad of random error."""

    def __init__(self):
        self.rng = np.random.default_rng(7)
        self.active = True

    def readings(self, k, q, qd):
        if self.active and k >= K_FAULT:
            q = q + self.rng.uniform(-0.3, 0.3, q.size)
        return q, qd


class Offset(fs.Fault):
    """An encoder offset of 0.2 rad on joint 2 from ``K_FAULT`` on, for good."""

    def readings(self, k, q, qd):
        if k >= K_FAULT:
            q = q.copy()
            q[1] += 0.2
        return q, qd


class Gap(fs.Fault):
    """200 periods without a call (the drive holds the last torque)."""

    def __init__(self, k0):
        self.k0 = k0

    def skip(self, k):
        return self.k0 <= k < self.k0 + 200


class Push(fs.Fault):
    """An external force on joint y, within what the drive can resist."""

    def push(self, k, n):
        return np.array([0.0, 8.0]) if 2200 <= k < 2500 else None


def check_safe_stop(rec, plant, robot, cause, *, velocity=True):
    """The fault in the status, the arm at rest, in its limits, torques too."""
    assert rec.seen(cause), f"{cause!r} never reported"
    last = int(rec.status[rec.called][-1])
    assert last & S.FAULT_STOP and last & cause
    assert fs.at_rest(plant, robot, tol=1e-2), np.abs(plant.q_dot).max()
    assert fs.within_limits(rec, robot)
    tau, vel = fs.peak_usage(rec, robot)
    assert tau <= 1.0 + 1e-12
    if velocity:
        assert vel <= 1.01, vel


def check_resumed(rec, plant, robot, *, finish=True):
    """After resume(): no stop, in limits, limits kept; finished at rest."""
    settled = rec.status[rec.called][10:]
    assert not np.any(settled & S.FAULT_STOP)
    assert fs.within_limits(rec, robot)
    tau, vel = fs.peak_usage(rec, robot)
    assert tau <= 1.0 + 1e-12 and vel <= 1.01, (tau, vel)
    if finish:
        assert rec.status[-1] & S.FINISHED
        assert fs.at_rest(plant, robot, tol=1e-2)


def panda_case(panda, fault, q0=None, **options):
    scaler = fs.make(panda, guard=True, margin=Margin(velocity=0.04), **options)
    plant = fs.plant_for(panda, q0=q0)
    return scaler, plant


@pytest.mark.slow
@pytest.mark.parametrize(
    "fault, cause",
    [
        (NaNs(), S.TORQUE_OFF),
        (NaNs(velocities=False), S.BAD_MEASUREMENT),
        (NaNs(positions=False), S.BAD_MEASUREMENT),
        (Garbage(), S.JUMP),
    ],
    ids=["all-readings-lost", "positions-lost", "velocities-lost", "garbage"],
)
def test_lost_or_garbage_readings_stop_the_arm_then_resume(panda, fault, cause):
    scaler, plant = panda_case(panda, fault)
    rec = fs.run(scaler, plant, 600, fault)
    check_safe_stop(rec, plant, panda.robot, cause)
    if cause == S.TORQUE_OFF:  # nothing trusted: zero torque, brakes held it
        assert np.all(rec.tau[rec.first(S.TORQUE_OFF) :] == 0.0)
    else:  # braked along the path with feedback: the true arm is on it
        x_stop = rec.x[-1]
        q_path = panda.path.evaluate(x_stop)[0]
        assert np.abs(plant.q - q_path).max() < 2e-3
    fault.active = False
    rec = fs.run(scaler, plant, 900, fault, resume_at=(600,), start=600)
    check_resumed(rec, plant, panda.robot)


def test_encoder_offset_is_corrected_stops_and_resumes_on_the_true_path(panda):
    fault = Offset()
    scaler, plant = panda_case(panda, fault)
    rec = fs.run(scaler, plant, 450, fault)
    check_safe_stop(rec, plant, panda.robot, S.SENSOR_OFFSET)
    np.testing.assert_allclose(scaler.sensor_offset, [0, 0.2, 0, 0, 0, 0, 0], atol=1e-3)
    # The true arm stopped on the true path (the run drifted 3.9 rad).
    q_path = panda.path.evaluate(rec.x[-1])[0]
    assert np.abs(plant.q - q_path).max() < 5e-3
    rec = fs.run(scaler, plant, 900, fault, resume_at=(450,), start=450)
    check_resumed(rec, plant, panda.robot)
    assert rec.status[-1] & S.SENSOR_OFFSET  # still corrected, and said
    q_end = panda.path.evaluate(panda.path.x_final)[0]
    assert np.abs(plant.q - q_end).max() < 5e-3


def test_start_off_the_path_is_refused_then_approached(panda):
    q0 = panda.path.evaluate(0.0)[0] + np.array([0, 0.1, 0, 0, 0, 0, 0])
    scaler, plant = panda_case(panda, None, q0=q0)
    rec = fs.run(scaler, plant, 200)
    check_safe_stop(rec, plant, panda.robot, S.OFF_PATH)
    assert np.abs(plant.q - q0).max() < 0.01  # held where it was
    rec = fs.run(scaler, plant, 1500, resume_at=(200,), start=200)
    assert rec.seen(S.APPROACH)
    check_resumed(rec, plant, panda.robot)
    q_end = panda.path.evaluate(panda.path.x_final)[0]
    assert np.abs(plant.q - q_end).max() < 5e-3


@pytest.mark.slow
@pytest.mark.parametrize("period", ["compiled", "python"])
def test_internal_error_turns_the_torque_off_then_resumes(panda, monkeypatch, period):
    """A bug inside the period (the time-law raising once, as any call of the
    period might), in the compiled common period and in the Python one."""
    scaler, plant = panda_case(panda, None)
    if period == "python":
        scaler._fast = None
    law = scaler._main.time_law
    r = law.r
    calls = {"n": 0}

    def failing(t):
        calls["n"] += 1
        if calls["n"] == 2 * K_FAULT:  # two calls a period
            raise RuntimeError("a bug")
        return r(t)

    monkeypatch.setattr(law, "r", failing)
    rec = fs.run(scaler, plant, 450)
    check_safe_stop(rec, plant, panda.robot, S.INTERNAL_ERROR)
    assert rec.status[K_FAULT] & S.TORQUE_OFF and rec.status[-1] & S.TORQUE_OFF
    rec = fs.run(scaler, plant, 900, resume_at=(450,), start=450)
    check_resumed(rec, plant, panda.robot)


def test_long_gap_realigns_the_clock_stops_and_resumes(paper):
    scaler = fs.make(paper)
    plant = fs.plant_for(paper)
    rec = fs.run(scaler, plant, 2500, Gap(1000))
    check_safe_stop(rec, plant, paper.robot, S.LONG_GAP)
    after = rec.called & (np.arange(2500) > 1200)
    assert not np.any(rec.status[after] & S.STALE_TIME)
    rec = fs.run(scaler, plant, 2000, resume_at=(2500,), start=2500)
    check_resumed(rec, plant, paper.robot, finish=False)
    assert rec.x[-1] > rec.x[0] + 0.5  # the path is followed again


def test_panda_long_gap_stops_the_arm_in_its_limits_then_resumes(panda):
    """The issue's 200 missed periods on the Panda line. The drive holds the
    last torque meanwhile (here an acceleration torque): the arm leaves its
    path at 2.5 times a velocity limit, uncontrolled; the scaler then stops
    it within its limits."""
    scaler, plant = panda_case(panda, None)
    rec = fs.run(scaler, plant, 1400, Gap(K_FAULT))
    check_safe_stop(rec, plant, panda.robot, S.LONG_GAP, velocity=False)
    _, vel = fs.peak_usage(rec, panda.robot)
    assert vel > 2.0  # what the missed calls did, before the scaler was back
    rec = fs.run(scaler, plant, 700, resume_at=(1400,), start=1400)
    check_resumed(rec, plant, panda.robot)


def test_position_limit_proximity_stops_the_arm_then_resumes():
    data = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    data["robot"]["limits"] = {"position_upper": [1.0, 0.85]}  # y peaks at 0.8
    sc = Config.from_dict(data).build()
    scaler = fs.make(sc)
    plant = fs.plant_for(sc)
    rec = fs.run(scaler, plant, 4000, Push())
    check_safe_stop(rec, plant, sc.robot, S.POSITION_LIMIT)
    assert rec.q[:, 1].max() < 0.85
    rec = fs.run(scaler, plant, 2000, resume_at=(4000,), start=4000)
    check_resumed(rec, plant, sc.robot, finish=False)
    assert rec.x[-1] > rec.x[0] + 0.5
