"""Unit and integration tests of trajscale.clients: the loop against its seam.

A fake :class:`RobotClient` closes the loop around trajscale's own plant,
compensating gravity as libfranka does (it adds ``g(q)`` to the torque it is
sent), so the loop's approach, hand-over to the path, gravity convention,
recording and error handling are checked without a robot. The Franka client
against franka-sim is tests/test_franka.py.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

from trajscale.clients import JointState, RobotClient, RobotClientError, run_on_robot
from trajscale.config import load_config
from trajscale.exceptions import ConfigError
from trajscale.plant import Plant
from trajscale.scaling import run_config

pytestmark = pytest.mark.integration


class PlantClient(RobotClient):
    """The built-in plant behind the seam, gravity compensated like a Franka."""

    gravity_compensated = True

    def __init__(self, robot, q0, *, fail_at=None, refuse=False, period=1e-3):
        self.name = "plant"
        self.period = period
        self.robot = robot
        self.plant = Plant(robot, np.asarray(q0, dtype=float), max_step=1e-4)
        self.data = robot.new_data()
        self.fail_at, self.refuse = fail_at, refuse
        self.k = 0
        self.sent: list[np.ndarray] = []  # what the loop sent
        self.applied: list[np.ndarray] = []  # sent + g(q): what the arm got
        self.after_error = 0
        self.failed = False
        self.finished = False
        self.closed = False

    def _state(self) -> JointState:
        q, q_dot = self.plant.measure()
        return JointState(q.copy(), q_dot.copy(), 10.0 + self.k * self.period)

    def connect(self) -> JointState:
        if self.refuse:
            raise RobotClientError("no robot here", kind="refused")
        return self._state()

    def start(self) -> None:
        pass

    def read(self) -> JointState:
        if self.failed:
            self.after_error += 1
        if self.fail_at is not None and self.k == self.fail_at:
            self.failed = True
            raise RobotClientError(
                "reflex: joint_velocity_violation",
                kind="reflex",
                reflex=("joint_velocity_violation",),
            )
        return self._state()

    def send(self, tau) -> None:
        if self.failed:
            self.after_error += 1
        q, _ = self.plant.measure()
        g = pin.computeGeneralizedGravity(self.robot.model, self.data, q)
        self.sent.append(np.array(tau))
        self.applied.append(np.array(tau) + g)
        self.plant.advance(np.array(tau) + g, self.period)
        self.k += 1

    def finish(self, tau) -> None:
        self.send(tau)
        self.finished = True

    def close(self) -> None:
        self.closed = True


@pytest.fixture(scope="module")
def pendulum():
    cfg = load_config("configs/double_pendulum.yaml")
    return cfg, cfg.build()


def test_from_off_the_path_the_loop_approaches_then_finishes_as_simulated(pendulum):
    cfg, scenario = pendulum
    start = scenario.path.evaluate(0.0)[0]
    client = PlantClient(scenario.robot, start + np.array([0.25, -0.2]))
    run = run_on_robot(cfg, client, scenario=scenario, duration=3.0)
    assert run.outcome == "FINISHED" and run.error is None
    assert client.finished and client.closed
    assert run.approach_time > 0.1  # it moved onto the path first
    res = run.result
    assert np.max(np.abs(res.q[0] - start)) < 0.01  # at the start when handed over
    assert np.max(np.abs(res.q_dot[0])) < 0.05  # at rest
    # The torque the arm got is the scaler's: the loop sent it less g(q).
    on = len(client.applied) - len(res.t)
    assert np.allclose(np.array(client.applied[on:]), res.tau, atol=1e-9)
    # The path's part is the simulated run's, from rest at the start.
    sim = run_config(cfg, scenario)
    assert res.metrics["t_arrival"] == pytest.approx(sim.metrics["t_arrival"], rel=0.02)
    assert res.metrics["e_max"] < 10 * sim.metrics["e_max"] + 1e-4
    m = run.metrics
    assert m["outcome"] == "FINISHED" and m["reflex"] == []
    assert m["periods"] == len(client.sent) == run.t.size
    assert m["lost_cycles"] == 0
    assert 0 < m["work_us_mean"] <= m["work_us_p99"] <= m["work_us_max"]
    assert m["approach_time"] == pytest.approx(run.approach_time)


def test_on_the_path_start_there_is_no_approach(pendulum):
    cfg, scenario = pendulum
    client = PlantClient(scenario.robot, scenario.path.evaluate(0.0)[0])
    run = run_on_robot(cfg, client, scenario=scenario, duration=3.0)
    assert run.outcome == "FINISHED"
    assert run.approach_time == 0.0
    assert len(run.result.t) == run.t.size  # every period was on the path


def test_a_robot_error_ends_the_run_and_nothing_is_sent_after_it(pendulum):
    cfg, scenario = pendulum
    client = PlantClient(scenario.robot, scenario.path.evaluate(0.0)[0], fail_at=40)
    run = run_on_robot(cfg, client, scenario=scenario)
    assert run.outcome == "reflex"
    assert run.error.reflex == ("joint_velocity_violation",)
    assert run.metrics["reflex"] == ["joint_velocity_violation"]
    assert len(client.sent) == 40 and client.after_error == 0
    assert client.closed and not client.finished
    assert run.result is not None and len(run.result.t) == 40


def test_a_refused_connection_sends_nothing(pendulum):
    cfg, scenario = pendulum
    client = PlantClient(scenario.robot, scenario.path.evaluate(0.0)[0], refuse=True)
    run = run_on_robot(cfg, client, scenario=scenario)
    assert run.outcome == "refused" and run.result is None
    assert client.sent == [] and client.closed
    assert run.metrics["periods"] == 0


def test_a_period_other_than_the_robots_is_refused_up_front(pendulum):
    cfg, scenario = pendulum
    client = PlantClient(scenario.robot, scenario.path.evaluate(0.0)[0], period=2e-3)
    with pytest.raises(ConfigError, match="controller.period"):
        run_on_robot(cfg, client, scenario=scenario)
    assert client.sent == []


class WatchedClient(PlantClient):
    """Records the loop thread's scheduling policy and priority each period."""

    def read(self):
        self.policies.append((os.sched_getscheduler(0), os.sched_getparam(0)))
        return super().read()


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no sched_* here")
def test_the_motion_runs_at_the_granted_real_time_priority_then_restored(pendulum):
    from trajscale.clients.loop import LOOP_PRIORITY

    cfg, scenario = pendulum
    former = (os.sched_getscheduler(0), os.sched_getparam(0))
    client = WatchedClient(scenario.robot, scenario.path.evaluate(0.0)[0])
    client.policies = []
    run = run_on_robot(cfg, client, scenario=scenario, duration=0.2)
    granted = run.metrics["realtime_priority"]
    assert granted in (None, LOOP_PRIORITY)
    during = {(p, param.sched_priority) for p, param in client.policies}
    if granted is None:  # not permitted here: the thread's own scheduling
        assert during == {(former[0], former[1].sched_priority)}
    else:
        assert during == {(os.SCHED_FIFO, LOOP_PRIORITY)}
    assert (os.sched_getscheduler(0), os.sched_getparam(0)) == former  # restored
    # Not asked: the thread's own scheduling throughout.
    client = WatchedClient(scenario.robot, scenario.path.evaluate(0.0)[0])
    client.policies = []
    run = run_on_robot(
        cfg, client, scenario=scenario, duration=0.2, realtime_priority=None
    )
    assert run.metrics["realtime_priority"] is None
    assert {(p, a.sched_priority) for p, a in client.policies} == {
        (former[0], former[1].sched_priority)
    }


@pytest.mark.parametrize("priority", [0, 100, 50.0, "80"])
def test_a_bad_real_time_priority_is_refused_before_the_robot_is_touched(
    pendulum, priority
):
    from trajscale.exceptions import TrajscaleError

    cfg, scenario = pendulum
    client = PlantClient(scenario.robot, scenario.path.evaluate(0.0)[0])
    with pytest.raises(TrajscaleError, match="realtime_priority"):
        run_on_robot(cfg, client, scenario=scenario, realtime_priority=priority)
    assert client.sent == [] and not client.closed
