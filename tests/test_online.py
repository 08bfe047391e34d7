"""The online object under measurement faults: defined behaviour, a status,
and never an exception in the per-period path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import OnlineScaler, Plant, ScalerStatus, load_config
from trajscale._resources import configs_dir


@pytest.fixture(scope="module")
def paper():
    cfg = load_config(configs_dir() / "paper_xy.yaml")
    return cfg.build(), cfg.gains(2)


def make(paper, **kw):
    sc, (kp, kv) = paper
    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3, **kw)
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    return scaler, plant, sc


def run(scaler, plant, steps, corrupt=None):
    cmds = []
    for k in range(steps):
        q, qd = plant.measure()
        if corrupt is not None:
            q, qd = corrupt(k, q, qd)
        cmd = scaler.update(q, qd)
        assert np.all(np.isfinite(cmd.tau)) and np.all(np.isfinite(cmd.q_d))
        plant.advance(cmd.tau, 1e-3)
        cmds.append(cmd)
    return cmds


def test_clean_run_reports_ok_then_finished(paper):
    sc, (kp, kv) = paper
    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3, guard=True)
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    cmds = run(scaler, plant, 9000)
    assert cmds[0].status == ScalerStatus.OK
    assert not any(c.status & ScalerStatus.BAD_MEASUREMENT for c in cmds)
    assert cmds[-1].scaler_status & ScalerStatus.FINISHED


def test_nan_sample_is_replaced_by_the_propagated_state(paper):
    scaler, plant, _ = make(paper)
    bad = {500, 501, 700}

    def corrupt(k, q, qd):
        if k in bad:
            q = q.copy()
            q[1] = math.nan
        return q, qd

    cmds = run(scaler, plant, 1000, corrupt)
    for k in bad:
        assert cmds[k].status & ScalerStatus.BAD_MEASUREMENT
    assert not cmds[502].status & ScalerStatus.BAD_MEASUREMENT
    # The run is as good as a clean one: the fault was bridged.
    clean = run(*make(paper)[:2], 1000)
    assert abs(cmds[-1].x - clean[-1].x) < 1e-6


@pytest.mark.parametrize(
    "garbage",
    [None, "q", [1.0], [1.0, 2.0, 3.0], [[1.0, 2.0]], [math.inf, 0.0], object()],
)
def test_garbage_measurements_never_raise(paper, garbage):
    scaler, plant, _ = make(paper)
    run(scaler, plant, 10)
    cmd = scaler.update(garbage, garbage)
    assert cmd.status & ScalerStatus.BAD_MEASUREMENT
    assert np.all(np.isfinite(cmd.tau))


def test_jump_is_flagged_and_bridged(paper):
    scaler, plant, _ = make(paper)

    def corrupt(k, q, qd):
        return (q + np.array([0.3, 0.0]), qd) if k == 300 else (q, qd)

    cmds = run(scaler, plant, 400, corrupt)
    assert cmds[300].status & ScalerStatus.JUMP
    assert not cmds[301].status & ScalerStatus.JUMP
    assert np.abs(cmds[300].tau).max() < 15.0 + 1e-9


def test_a_run_of_bad_samples_stops_the_robot_along_its_path(paper):
    scaler, plant, sc = make(paper, fault_limit=20)

    def corrupt(k, q, qd):
        return (np.full(2, math.nan), qd) if k >= 2000 else (q, qd)

    cmds = run(scaler, plant, 4500, corrupt)
    assert not cmds[2018].status & ScalerStatus.FAULT_STOP
    assert all(c.status & ScalerStatus.FAULT_STOP for c in cmds[2019:])
    stopped = cmds[-1]
    assert stopped.x_dot == 0.0 and stopped.x_ddot == 0.0
    # Braking stayed within the bounds and on the path.
    for c in cmds[2019:]:
        assert c.bounds.acc_min <= c.x_ddot <= c.bounds.acc_max
        np.testing.assert_allclose(c.q_d, sc.path.evaluate(c.x)[0])
    x_stop = stopped.x
    assert x_stop < sc.time_law.r(4.5)  # it did not follow r any further
    scaler.resume()
    cmd = scaler.update(plant.measure()[0], plant.measure()[1])
    assert not cmd.status & ScalerStatus.FAULT_STOP


def test_missed_periods_are_caught_up(paper):
    scaler, plant, sc = make(paper)
    for k in range(100):
        cmd = scaler.update(*plant.measure(), t=k * 1e-3)
        plant.advance(cmd.tau, 1e-3)
    plant.advance(cmd.tau, 4e-3)  # four periods without a call
    cmd = scaler.update(*plant.measure(), t=0.104)
    assert cmd.status & ScalerStatus.MISSED_PERIOD
    assert scaler.k == 105
    assert cmd.r == pytest.approx(sc.time_law.r(0.104))
    assert abs(cmd.x - cmd.r) < 1e-5  # the filter moved on over the gap
    cmd = scaler.update(*plant.measure(), t=0.104)  # the same time again
    assert cmd.status & ScalerStatus.STALE_TIME
    cmd = scaler.update(*plant.measure(), t=math.nan)
    assert cmd.status & ScalerStatus.STALE_TIME
    # A gap of hours is not caught up: the clock is not to be trusted.
    cmd = scaler.update(*plant.measure(), t=3600.0)
    assert cmd.status & ScalerStatus.FAULT_STOP and scaler.k < 200


@settings(max_examples=60)
@given(
    q=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3),
    qd=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3),
    t=st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True)),
)
def test_update_never_raises_on_any_input(paper, q, qd, t):
    scaler, plant, _ = make(paper)
    run(scaler, plant, 3)
    cmd = scaler.update(q, qd, t=t)
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.abs(cmd.tau) <= 15.0 + 1e-9)
    assert math.isfinite(cmd.x) and math.isfinite(cmd.x_dot)


def test_first_sample_must_be_on_the_path_start(paper):
    scaler, plant, sc = make(paper)
    cmd = scaler.update(np.array([1e20, 0.0]), np.zeros(2))
    assert cmd.status & ScalerStatus.JUMP
    assert abs(cmd.x) < 1e-9 and np.all(np.abs(cmd.tau) <= 15.0)
    cmd = scaler.update(*plant.measure())  # the robot is where the path starts
    assert not cmd.status & (ScalerStatus.JUMP | ScalerStatus.BAD_MEASUREMENT)


def test_a_short_simulation_is_refused_clearly(paper):
    from trajscale import simulate

    sc, (kp, kv) = paper
    with pytest.raises(ValueError, match="shorter than one period"):
        simulate(sc.robot, sc.path, sc.time_law, kp=kp, kv=kv, duration=1e-4)
