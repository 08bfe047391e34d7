"""The online object under measurement and clock faults: defined behaviour,
a status, and never an exception in the per-period path (unit and short
integration tests; the closed-loop fault-injection suite is test_faults.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import MeasurementNoise, OnlineScaler, Plant, ScalerStatus, load_config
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_a_run_of_bad_samples_stops_the_robot_along_its_path(paper):
    scaler, plant, sc = make(paper, fault_limit=20)

    def corrupt(k, q, qd):
        return (np.full(2, math.nan), qd) if k >= 2000 else (q, qd)

    cmds = run(scaler, plant, 4500, corrupt)
    assert not cmds[2018].status & ScalerStatus.FAULT_STOP
    assert all(c.status & ScalerStatus.FAULT_STOP for c in cmds[2019:])
    # The cause is named; the velocities, still read, are integrated.
    assert cmds[2019].status & ScalerStatus.BAD_MEASUREMENT
    assert scaler.fault == ScalerStatus.BAD_MEASUREMENT
    assert not any(c.status & ScalerStatus.TORQUE_OFF for c in cmds)
    stopped = cmds[-1]
    assert stopped.x_dot == 0.0 and stopped.x_ddot == 0.0
    # Feedback held the true arm on the path where it stopped.
    assert np.abs(plant.q - stopped.q_d).max() < 1e-4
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
    # A gap of hours is not caught up: the clock is realigned to it, the
    # filter restarted from the measured state, the robot stopped.
    cmd = scaler.update(*plant.measure(), t=3600.0)
    assert cmd.status & ScalerStatus.FAULT_STOP and cmd.status & ScalerStatus.LONG_GAP
    assert scaler.k == round((3600.0 - scaler.clock.t0) / 1e-3) + 1
    assert np.abs(sc.path.evaluate(cmd.x)[0] - plant.q).max() < 1e-3
    scaler.resume()
    for k in range(1, 50):  # resume() is effective: no more stale or stop
        cmd = scaler.update(*plant.measure(), t=3600.0 + k * 1e-3)
        plant.advance(cmd.tau, 1e-3)
        assert cmd.status & ~int(ScalerStatus.TORQUE_SATURATED) == 0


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


def test_no_torque_before_the_first_usable_sample(paper):
    scaler, plant, sc = make(paper)
    cmd = scaler.update(np.array([1e20, 0.0]), np.zeros(2))  # beyond its limits
    assert cmd.status & ScalerStatus.BAD_MEASUREMENT
    assert (
        cmd.status & ScalerStatus.TORQUE_OFF
        and not cmd.status & ScalerStatus.FAULT_STOP
    )
    assert abs(cmd.x) < 1e-9 and np.all(cmd.tau == 0.0)
    cmd = scaler.update(*plant.measure())  # the robot is where the path starts
    assert cmd.status == ScalerStatus.OK


def test_absolute_clock_gives_the_same_run(paper):
    """t = time.monotonic() style: the first t is the origin. The commands
    are those of t = None, exactly; an explicit t0 does the same."""
    runs = []
    for clock in (None, lambda k: 81234.5 + k * 1e-3, lambda k: 7.0 + k * 1e-3):
        options = {"t0": 7.0} if clock is not None and clock(0) == 7.0 else {}
        scaler, plant, _ = make(paper, **options)
        taus = []
        for k in range(600):
            cmd = scaler.update(*plant.measure(), t=None if clock is None else clock(k))
            assert cmd.status & ~int(ScalerStatus.TORQUE_SATURATED) == 0
            plant.advance(cmd.tau, 1e-3)
            taus.append(cmd.tau)
        runs.append(np.array(taus))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_a_slipped_clock_is_stale_once(paper):
    scaler, plant, _ = make(paper)
    flags = []
    for k in range(300):
        t = 50.0 + k * 1e-3 - (0.6e-3 if k >= 100 else 0.0)  # slips back once
        cmd = scaler.update(*plant.measure(), t=t)
        plant.advance(cmd.tau, 1e-3)
        flags.append(cmd.status & ScalerStatus.STALE_TIME)
    assert flags[100] and not any(flags[:100]) and not any(flags[101:])


def test_finished_once_the_measured_arm_rests_at_the_end_then_latched(paper):
    sc, (kp, kv) = paper
    scaler = OnlineScaler(
        sc.robot, sc.path, sc.time_law, kp, kv, 1e-3, guard=True, start_tolerance=0.01
    )
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    for _ in range(8300):
        cmd = scaler.update(*plant.measure())
        if cmd.status & ScalerStatus.FINISHED:  # the true arm is at rest there
            assert np.abs(plant.q_dot).max() <= 0.01 * 0.65
            assert np.abs(plant.q - cmd.q_d).max() <= 0.01
        plant.advance(cmd.tau, 1e-3)
    assert cmd.status & ScalerStatus.FINISHED
    # Latched: the measured arm moving again does not clear it...
    q_end = sc.path.evaluate(sc.path.x_final)[0]
    moving = scaler.update(q_end, np.array([0.05, 0.0]))
    assert moving.status & ScalerStatus.FINISHED
    # ... until a resume: the measured arm then decides again.
    scaler.resume()
    moving = scaler.update(q_end, np.array([0.05, 0.0]))
    assert not moving.status & ScalerStatus.FINISHED
    away = scaler.update(q_end + [0.04, 0.0], np.zeros(2))  # not a jump
    assert not away.status & (ScalerStatus.FINISHED | ScalerStatus.JUMP)
    for _ in range(10):
        cmd = scaler.update(q_end, np.zeros(2))
    assert cmd.status & ScalerStatus.FINISHED
    assert scaler.update(q_end + [0.04, 0.0], np.zeros(2)).status & (
        ScalerStatus.FINISHED
    )


@pytest.mark.parametrize("scale", [3.0, 10.0])
def test_noise_3x_gives_no_jump_and_10x_no_stop(paper, scale):
    """The jump tolerance follows the measured noise: at 3 and 10 times the
    config's noise, no jump is flagged and nothing stops (3 s of the run;
    beyond, at 10 times, the paper's gains lose the arm: see the README)."""
    sc, (kp, kv) = paper
    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3)
    noise = MeasurementNoise(q=0.01 * scale, q_dot=0.04 * scale, seed=5)
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0], noise=noise)
    cmds = run(scaler, plant, 3000)
    bits = int(np.bitwise_or.reduce([c.status for c in cmds]))
    assert not bits & (ScalerStatus.JUMP | ScalerStatus.FAULT_STOP)
    # Six times the mean |d| of uniform noise of half-width a, 2 a / 3.
    tol = scaler.screen.tolerance(1e-3)
    np.testing.assert_allclose(tol, 6.0 * (2.0 / 3.0) * 0.01 * scale, rtol=0.1)


def test_a_short_simulation_is_refused_clearly(paper):
    from trajscale import simulate

    sc, (kp, kv) = paper
    with pytest.raises(ValueError, match="shorter than one period"):
        simulate(sc.robot, sc.path, sc.time_law, kp=kp, kv=kv, duration=1e-4)


@pytest.mark.slow
@settings(max_examples=6, deadline=None)
@given(
    joint=st.integers(0, 1),
    size=st.floats(0.1, 0.5).flatmap(lambda v: st.sampled_from([v, -v])),
    k0=st.integers(200, 1500),
)
def test_any_encoder_step_is_measured_and_the_arm_stops_on_its_true_path(
    paper, joint, size, k0
):
    scaler, plant, sc = make(paper)

    def corrupt(k, q, qd):
        if k >= k0:
            q = q.copy()
            q[joint] += size
        return q, qd

    cmds = run(scaler, plant, k0 + 1500, corrupt)
    last = cmds[-1]
    assert (
        last.status & ScalerStatus.FAULT_STOP
        and last.status & ScalerStatus.SENSOR_OFFSET
    )
    expected = np.zeros(2)
    expected[joint] = size
    np.testing.assert_allclose(scaler.sensor_offset, expected, atol=1e-3)
    assert last.x_dot == 0.0
    assert np.abs(plant.q - sc.path.evaluate(last.x)[0]).max() < 2e-3


@pytest.mark.slow
@settings(max_examples=6, deadline=None)
@given(gap=st.integers(101, 2000), k0=st.integers(200, 1500), t0=st.floats(-1e6, 1e6))
def test_any_long_gap_on_any_clock_realigns_and_resume_is_effective(paper, gap, k0, t0):
    scaler, plant, sc = make(paper)
    cmd = None
    for k in range(k0 + gap + 400):
        if k0 <= k < k0 + gap:  # no call: the drive holds the last torque
            plant.advance(cmd.tau, 1e-3)
            continue
        if k == k0 + gap + 300:
            assert scaler.fault & ScalerStatus.LONG_GAP
            scaler.resume()
        cmd = scaler.update(*plant.measure(), t=t0 + k * 1e-3)
        plant.advance(cmd.tau, 1e-3)
        if k == k0 + gap:
            assert cmd.status & ScalerStatus.LONG_GAP
        if k > k0 + gap:
            assert not cmd.status & (
                ScalerStatus.STALE_TIME | ScalerStatus.MISSED_PERIOD
            )
        if k > k0 + gap + 300:
            assert not cmd.status & ScalerStatus.FAULT_STOP
    assert np.all(np.abs(plant.q) <= 1.0)  # within the position limits


@pytest.mark.slow
def test_resume_accepting_the_measurement_drops_the_offset_and_approaches(paper):
    """The readings after the step are taken as the truth: the arm, 0.2 m off
    the path in them, approaches it and then follows it (in that frame)."""
    scaler, plant, sc = make(paper)

    def corrupt(k, q, qd):
        return (q + np.array([0.0, 0.2]), qd) if k >= 500 else (q, qd)

    run(scaler, plant, 2500, corrupt)
    assert scaler.fault & ScalerStatus.SENSOR_OFFSET
    scaler.resume(accept_measurement=True)
    assert not np.any(scaler.sensor_offset)
    cmds = []
    for k in range(2500, 5000):
        q, qd = corrupt(k, *plant.measure())
        cmd = scaler.update(q, qd)
        plant.advance(cmd.tau, 1e-3)
        cmds.append(cmd)
    assert cmds[0].status & ScalerStatus.APPROACH
    assert not any(c.status & ScalerStatus.FAULT_STOP for c in cmds)
    last = cmds[-1]
    assert not last.status & ScalerStatus.APPROACH and last.x > 1.5
    # Tracking in the accepted frame: the true arm is 0.2 m below the path.
    np.testing.assert_allclose(plant.q + [0.0, 0.2], last.q_d, atol=2e-3)


def test_resume_while_nothing_is_trusted_keeps_the_torque_off(paper):
    scaler, plant, _ = make(paper)
    run(scaler, plant, 300)
    nan = np.full(2, math.nan)
    for _ in range(30):
        cmd = scaler.update(nan, nan)
    assert cmd.status & ScalerStatus.TORQUE_OFF and cmd.status & ScalerStatus.FAULT_STOP
    scaler.resume()  # too early: still nothing to go on
    for _ in range(30):
        cmd = scaler.update(nan, nan)
        assert cmd.status & ScalerStatus.TORQUE_OFF and np.all(cmd.tau == 0.0)
    assert scaler.fault & ScalerStatus.TORQUE_OFF  # and latched again
    scaler.resume()
    cmd = scaler.update(*plant.measure())  # readings back: the path rejoined
    assert not cmd.status & (ScalerStatus.TORQUE_OFF | ScalerStatus.FAULT_STOP)
