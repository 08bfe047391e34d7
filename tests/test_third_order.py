"""Third-order scaling on robots: the limits of a real arm in the commands.

Integration tests of issue 9: joint acceleration, jerk and torque-rate
limits (``robot.limits`` or a named profile), the path-state tables they
become (checked against finite differences), the viable set's look-ahead
(checked against the closed form on a straight segment), and the scaled
motion on the paper's XY path and on the Panda's Cartesian line: every
limit held on the commanded series by differences, as the arm's own
controller checks it, an exact stop at the path end for references 1 to
100 times too fast, and an arrival within 10 % of TOPP-RA's minimum time
(a lower bound: it has no jerk limit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import toppra_ref

from trajscale import RobotModelError, load_robot, scale_trajectory
from trajscale._resources import configs_dir
from trajscale.jerkfilter import ConstantJerkLimits, JerkFilter, JerkStatus
from trajscale.path import Ellipse, Segment
from trajscale.pathlimits import PathLimits, _tables
from trajscale.viability import PathJerkLimits, ViableSet

pytestmark = pytest.mark.integration

ELLIPSE = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])


@pytest.fixture(scope="module")
def xy_jerk():
    return load_robot("prismatic_xy", limits={"acceleration": 2.0, "jerk": 50.0})


@pytest.fixture(scope="module")
def franka():
    from trajscale import load_config

    return load_config(configs_dir() / "panda_franka.yaml").build()


def test_limits_and_profiles_load_with_their_keys():
    r = load_robot("panda", limits={"profile": "franka"})
    np.testing.assert_array_equal(r.acceleration_limit, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(r.jerk_limit[:2], [7500, 3750])
    np.testing.assert_array_equal(r.torque_rate_limit, np.full(7, 1000.0))
    assert r.third_order
    over = load_robot("panda", limits={"profile": "franka", "jerk": 100.0})
    np.testing.assert_array_equal(over.jerk_limit, np.full(7, 100.0))
    plain = load_robot("panda")
    assert not plain.third_order and np.all(np.isinf(plain.acceleration_limit))
    with pytest.raises(RobotModelError, match="7 joints"):
        load_robot("ur5", limits={"profile": "franka"})
    with pytest.raises(RobotModelError, match="did you mean 'franka'"):
        load_robot("panda", limits={"profile": "frank"})
    with pytest.raises(RobotModelError, match="robot.limits.jerk"):
        load_robot("panda", limits={"jerk": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -7.0]})


@pytest.mark.slow
def test_tables_have_the_exact_x_derivatives(franka):
    robot, path = franka.robot, franka.path
    xs = np.linspace(0.0123, path.x_final - 0.0123, 9)
    h = 1e-7
    t0, tp, tm = (_tables(robot, path, xs + d) for d in (0.0, h, -h))
    for k, dk in ((3, 7), (4, 8), (5, 9), (6, 10)):  # A, B, G, F and their '
        fd = (tp[:, k] - tm[:, k]) / (2 * h)
        np.testing.assert_allclose(t0[:, dk], fd, rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_jerk_and_torque_rate_are_the_time_derivatives(franka):
    # Along x(t) with a constant path jerk, the tables' jerk and torque rate
    # (at exactly x, t = 0) against time differences of the joint
    # acceleration and of Pinocchio's computed torque (RNEA and friction).
    import pinocchio as pin

    robot, path = franka.robot, franka.path
    model, data = robot.model, robot.new_data()
    x0, v0, a0, j0 = 0.31, 0.7, 1.5, 40.0

    def joint(t):
        x = x0 + v0 * t + a0 * t * t / 2 + j0 * t**3 / 6
        v, a = v0 + a0 * t + j0 * t * t / 2, a0 + j0 * t
        q, d1, d2 = (arr[0] for arr in path.sample([x]))
        qd, qdd = d1 * v, d1 * a + d2 * v * v
        tau = pin.rnea(model, data, q, qd, qdd) + robot.damping * qd
        return qdd, tau

    h = 1e-6
    (acc_p, tau_p), (acc_m, tau_m) = joint(h), joint(-h)
    c = _tables(robot, path, np.array([x0]))[0]
    d1, d2, d3, A, B, G, F, Ap, Bp, Gp, Fp = c
    jerk = d1 * j0 + 3 * d2 * v0 * a0 + d3 * v0**3
    rate = A * j0 + (Ap * v0 + 2 * B * v0 + F) * a0 + Bp * v0**3 + Fp * v0**2 + Gp * v0
    np.testing.assert_allclose(jerk, (acc_p - acc_m) / (2 * h), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rate, (tau_p - tau_m) / (2 * h), rtol=1e-5, atol=1e-4)


@pytest.mark.slow
def test_viable_top_matches_the_closed_form_on_a_segment():
    # No gravity, no torque limit to speak of: constant path bounds, whose
    # viable set ConstantJerkLimits has in closed form.
    robot = load_robot(
        "prismatic_xy",
        limits={"acceleration": 2.0, "jerk": 50.0, "torque_limit": 1e6, "damping": 0.0},
    )
    path = Segment([0.0, 0.0], [0.8, 0.0], x_final=0.8)
    tables = PathLimits(robot, path, grid=500)
    vset = ViableSet(tables)
    m = tables.margins
    exact = ConstantJerkLimits(
        0.65 * (1 - m.velocity),
        -2 * (1 - m.acceleration),
        2 * (1 - m.acceleration),
        -50 * (1 - m.jerk),
        50 * (1 - m.jerk),
        x_final=0.8,
        reserve=m.jerk_reserve,
    )
    for x in (0.3, 0.6, 0.7, 0.75, 0.78):
        assert vset.top(x) == pytest.approx(exact.viable_velocity(x), rel=0.01)
        assert vset.top(x) <= exact.viable_velocity(x) * (1 + 1e-9)


def run_filter(robot, path, limits, speed, n_max=12000, T=1e-3):
    """The jerk filter alone on ``limits``; rows (x, v, a) from rest."""
    f = JerkFilter(T)
    rows = [(0.0, 0.0, 0.0)]
    status = 0
    for k in range(n_max):
        r = min(speed * k * T, path.x_final)
        f.step(r, speed if r < path.x_final else 0.0, 0.0, limits)
        rows.append((f.x, f.x_dot, f.x_ddot))
        status |= f.status_code
        if f.x == path.x_final and f.x_dot == 0.0 and f.x_ddot == 0.0:
            break
    return np.array(rows), status


def commanded_usage(robot, path, rows, T=1e-3):
    """Joint limit usage of the desired series, by differences at ``T``."""
    x, v, a = rows.T
    q_dot = path.sample(x)[1] * v[:, None]
    acc = np.diff(q_dot, axis=0) / T
    jerk = np.diff(acc, axis=0) / T
    return {
        "velocity": (np.abs(q_dot) / robot.velocity_limit).max(),
        "acceleration": (np.abs(acc) / robot.acceleration_limit).max(),
        "jerk": (np.abs(jerk) / robot.jerk_limit).max(),
    }


@pytest.mark.slow
@pytest.mark.parametrize("factor", [1, 3, 10, 100])
def test_xy_path_with_jerk_any_reference_speed(xy_jerk, factor):
    # r(t) = factor * 2 pi / T_slow: 1x is about the speed the limits allow
    # on average, 100x far beyond.
    limits = PathJerkLimits.cached(xy_jerk, ELLIPSE, grid=800)
    speed = factor * 1.0
    rows, status = run_filter(xy_jerk, ELLIPSE, limits, speed)
    x_f = ELLIPSE.x_final
    assert rows[-1, 0] == x_f and rows[-1, 1] == 0.0 and rows[-1, 2] == 0.0
    assert np.all(np.diff(rows[:, 0]) >= 0.0) and np.all(rows[:, 0] <= x_f)
    assert not status & JerkStatus.INFEASIBLE
    usage = commanded_usage(xy_jerk, ELLIPSE, rows)
    assert max(usage.values()) <= 1.0 + 1e-9, usage
    if factor >= 10:  # the reference is far too fast: as fast as the limits
        t_star = toppra_ref.min_time(
            load_robot("prismatic_xy", limits={"acceleration": 2.0}), ELLIPSE
        )
        assert (len(rows) - 1) * 1e-3 <= 1.10 * t_star


@pytest.mark.slow
@pytest.mark.parametrize("speed", [0.2, 0.5])
def test_a_reference_that_reaches_the_end_at_speed_is_stopped_in_time(xy_jerk, speed):
    """A time-law slow enough to be tracked exactly that arrives at the path's
    end at speed (as the paper's own does, at pi/6 rad/s) and is then held:
    the filter must brake before the reference does, within every limit, and
    stop exactly at the end, never past it."""
    limits = PathJerkLimits.cached(xy_jerk, ELLIPSE, grid=800)
    rows, status = run_filter(xy_jerk, ELLIPSE, limits, speed, n_max=40000)
    x_f = ELLIPSE.x_final
    assert rows[-1, 0] == x_f and rows[-1, 1] == 0.0 and rows[-1, 2] == 0.0
    assert np.all(rows[:, 0] <= x_f)
    assert not status & JerkStatus.INFEASIBLE, JerkStatus(status)
    usage = commanded_usage(xy_jerk, ELLIPSE, rows)
    assert max(usage.values()) <= 1.0 + 1e-9, usage
    # Tracked exactly until the braking that the end asks for.
    t_ref_end = x_f / speed
    assert (len(rows) - 1) * 1e-3 >= t_ref_end


@pytest.mark.slow
def test_panda_franka_closed_loop_is_a_motion_a_real_panda_accepts(franka):
    res = scale_trajectory(configs_dir() / "panda_franka.yaml")
    m = res.metrics
    # Commanded series at 1 kHz, by differences: every higher-order limit.
    for key in ("acceleration_usage", "jerk_usage", "torque_rate_usage"):
        assert m[key] <= 1.0, (key, m[key])
    assert m["torque_excess"] == 0.0 and m["velocity_excess"] == 0.0
    # The simulated arm itself: within 1 % of its velocity and torque limits.
    assert m["velocity_usage_actual"] <= 1.01
    assert (np.abs(res.tau) / res.robot.torque_limit).max() <= 1.01
    assert m["infeasible_steps"] == 0
    assert res.x[-1] == pytest.approx(res.path.x_final, abs=1e-12)
    t_star = toppra_ref.min_time(franka.robot, franka.path)
    assert t_star < m["t_arrival"] <= 1.10 * t_star, (m["t_arrival"], t_star)


def test_acceleration_limits_alone_narrow_the_second_order_bounds():
    # Without jerk or torque-rate limits the paper's filter runs, with the
    # joint acceleration limit in its bounds and guard.
    from trajscale import simulate
    from trajscale.timelaw import Linear

    robot = load_robot("prismatic_xy", limits={"acceleration": 2.0})
    assert not robot.third_order
    res = simulate(
        robot,
        ELLIPSE,
        Linear(10.0, 2 * math.pi),
        kp=[200, 200],
        kv=[60, 60],
        duration=7.0,
        guard=True,
    )
    m = res.metrics
    assert m["acceleration_usage"] <= 1.0 + 1e-9
    assert m["infeasible_steps"] == 0 and m["torque_excess"] == 0.0
    t_star = toppra_ref.min_time(robot, ELLIPSE)
    assert t_star <= m["t_arrival"] <= 1.01 * t_star


@pytest.mark.slow
def test_a_fault_stop_brakes_within_the_jerk_limits_then_resumes(franka):
    # Positions lost 0.25 s into the run: the third-order filter brakes along
    # the path (a stop, BAD_MEASUREMENT then FAULT_STOP), its commands within
    # every higher-order limit; resume() takes it to the end.
    import faultsim as fs

    from trajscale import ScalerStatus

    class PositionsLost(fs.Fault):
        active = True

        def readings(self, k, q, q_dot):
            return (q * np.nan if self.active and k >= 250 else q), q_dot

    fault = PositionsLost()
    scaler = fs.make(franka)
    plant = fs.plant_for(franka)
    rec = fs.run(scaler, plant, 600, fault)
    assert rec.seen(ScalerStatus.FAULT_STOP) and rec.seen(ScalerStatus.BAD_MEASUREMENT)
    assert fs.at_rest(plant, franka.robot, tol=1e-2)
    assert fs.within_limits(rec, franka.robot)
    robot, T = franka.robot, scaler.period
    q_dot_d = np.array([c.q_dot_d for c in rec.commands])
    acc = np.diff(q_dot_d, axis=0) / T
    assert (np.abs(acc) / robot.acceleration_limit).max() <= 1.0
    assert (np.abs(np.diff(acc, axis=0) / T) / robot.jerk_limit).max() <= 1.0
    fault.active = False
    rec = fs.run(scaler, plant, 900, fault, resume_at=(600,), start=600)
    assert rec.status[-1] & ScalerStatus.FINISHED
    assert fs.at_rest(plant, franka.robot, tol=1e-2)


# ---- approach legs in third order


def command_usage(commands, tau_cmd, robot, T=1e-3):
    """Peak limit usage of a command series by differences at ``T``.

    Velocity, acceleration and jerk from the differences of ``q_d`` (the
    accelerations and jerks also from those of ``q_dot_d``), torque rate from
    those of ``tau_cmd``.
    """
    q_d = np.array([c.q_d for c in commands])
    q_dot_d = np.array([c.q_dot_d for c in commands])
    vel = np.diff(q_d, axis=0) / T
    acc = [np.diff(vel, axis=0) / T, np.diff(q_dot_d, axis=0) / T]
    jerk = [np.diff(a, axis=0) / T for a in acc]
    rate = np.diff(np.asarray(tau_cmd), axis=0) / T

    def peak(series, limit):
        return max(float((np.abs(s) / limit).max()) for s in series)

    return {
        "velocity": peak([vel], robot.velocity_limit),
        "acceleration": peak(acc, robot.acceleration_limit),
        "jerk": peak(jerk, robot.jerk_limit),
        "torque_rate": peak([rate], robot.torque_rate_limit),
    }


@pytest.mark.slow  # the franka fixture: a build of seconds
def test_approach_bounds_hold_every_limit_along_the_segment(franka):
    # Against the limits at 201 postures and over the extreme states of the
    # bounds (not the 17 postures the bounds were found at).
    from trajscale.legs import approach_jerk_limits, approach_plan
    from trajscale.pathlimits import LimitMargins

    robot, m = franka.robot, LimitMargins()
    rng = np.random.default_rng(5)
    q_to = franka.path.evaluate(0.3)[0]
    for _ in range(3):
        d = rng.normal(size=robot.n)
        q_from = q_to + rng.uniform(0.05, 0.5) * d / np.linalg.norm(d)
        segment, law = approach_plan(robot, q_from, q_to)
        b = approach_jerk_limits(robot, segment, law.v_max, margins=m)
        assert b.vel_max == law.v_max and b.x_final == segment.x_final
        c = _tables(robot, segment, np.linspace(0.0, segment.x_final, 201))
        d1, _, _, A, B, G, F, Ap, Bp, _, Gp = (c[:, k] for k in range(11))
        for v in (0.0, 0.5 * b.vel_max, b.vel_max):
            for a in (-b.acc_max, b.acc_max):
                acc = np.abs(d1 * a) / robot.acceleration_limit
                tau = np.abs(A * a + B * v * v + G + F * v) / robot.torque_limit
                assert acc.max() <= 1.0 - m.acceleration + 1e-12
                assert tau.max() <= (1.0 - m.torque) * (1.0 + 1e-3)
                for j in (-b.jerk_max, b.jerk_max):
                    rate = A * j + (Ap * v + 2 * B * v + F) * a + Bp * v**3 + Gp * v
                    assert np.abs(d1 * j).max() <= robot.jerk_limit.min()
                    usage = np.abs(rate) / robot.torque_rate_limit
                    assert usage.max() <= (1.0 - m.torque_rate) * (1.0 + 1e-3)


def approach_span(rec):
    """First and last period of the approach, from the status."""
    from trajscale import ScalerStatus

    hits = np.flatnonzero(rec.status & ScalerStatus.APPROACH)
    assert hits.size, "no approach"
    assert np.all(np.diff(hits) == 1)  # one approach, then the path
    return int(hits[0]), int(hits[-1])


def check_third_order_approach(rec, scaler, robot, q_from, q_to):
    """The approach is jerk-limited within its bounds and ends at rest at q_to."""
    from trajscale.legs import approach_jerk_limits, approach_plan

    first, last = approach_span(rec)
    cmds = rec.commands[first : last + 1]
    segment, law = approach_plan(scaler._plan, q_from, q_to)
    margins = scaler.jerk_limits.limits.margins
    b = approach_jerk_limits(scaler._plan, segment, law.v_max, margins=margins)
    jerks = np.array([c.x_dddot for c in cmds])
    assert np.abs(jerks).max() > 0.5 * b.jerk_max  # the third order ran it
    assert np.abs(jerks).max() <= b.jerk_max * (1 + 1e-9)
    np.testing.assert_allclose(cmds[0].q_d, q_from, atol=1e-12)
    np.testing.assert_allclose(cmds[-1].q_d, q_to, atol=1e-12)
    assert cmds[-1].x_dot == 0.0 and cmds[-1].x_ddot == 0.0
    nxt = rec.commands[last + 1]  # the path's first command: at rest, there
    np.testing.assert_allclose(nxt.q_d, q_to, atol=1e-12)
    return first, last


@pytest.mark.slow
def test_a_start_off_the_path_is_approached_in_third_order(franka):
    # Off the start by 0.05 rad on two joints: the first readings held
    # where the arm is while the start check decides, refused and held, then
    # the approach and the path: every higher-order limit held by
    # differences from the first command on (the torque's from the arm at
    # rest under its gravity torque, the first command's own).
    import faultsim as fs

    from trajscale import ScalerStatus

    q_start = franka.path.evaluate(0.0)[0]
    q0 = q_start + np.array([0, 0.05, 0, 0.05, 0, 0, 0])
    scaler = fs.make(franka, start_tolerance=0.01)
    plant = fs.plant_for(franka, q0=q0)
    held = fs.run(scaler, plant, 100)
    assert held.status[-1] & ScalerStatus.OFF_PATH
    rec = fs.run(scaler, plant, 1250, resume_at=(100,), start=100)
    q_hold = held.commands[-1].q_d
    first, _ = check_third_order_approach(rec, scaler, franka.robot, q_hold, q_start)
    assert first == 0
    usage = command_usage(
        held.commands + rec.commands,
        np.vstack([held.tau_cmd, rec.tau_cmd]),
        franka.robot,
    )
    assert max(usage.values()) <= 1.0, usage
    np.testing.assert_allclose(held.commands[0].q_d, q0, atol=1e-12)  # held there
    assert rec.status[-1] & ScalerStatus.FINISHED
    assert fs.at_rest(plant, franka.robot, tol=1e-2)


@pytest.mark.slow  # the franka fixture: a build of seconds
def test_a_resume_after_a_torque_off_approaches_in_third_order(franka):
    # Every reading lost mid-path: torque off, the brakes stop the arm off
    # its path; resume() approaches it and runs to the end, every limit held
    # by differences from the first command after the brakes.
    import faultsim as fs

    from trajscale import ScalerStatus

    class AllLost(fs.Fault):
        active = True

        def readings(self, k, q, q_dot):
            if self.active and k >= 250:
                return q * np.nan, q_dot * np.nan
            return q, q_dot

    fault = AllLost()
    scaler = fs.make(franka)
    plant = fs.plant_for(franka)
    rec = fs.run(scaler, plant, 400, fault)
    assert rec.status[-1] & ScalerStatus.TORQUE_OFF
    q_braked = plant.q.copy()
    fault.active = False
    rec = fs.run(scaler, plant, 950, fault, resume_at=(400,), start=400)
    first, last = approach_span(rec)
    q_to = franka.path.evaluate(rec.commands[last + 1].x)[0]  # where it resumes
    check_third_order_approach(rec, scaler, franka.robot, q_braked, q_to)
    # The torque sent (the computed one through the torque-rate stage).
    sent = [c.tau for c in rec.commands[first:]]
    usage = command_usage(rec.commands[first:], sent, franka.robot)
    assert max(usage.values()) <= 1.0, usage
    assert rec.status[-1] & ScalerStatus.FINISHED
    assert fs.at_rest(plant, franka.robot, tol=1e-2)


# ---- a lagging arm: the lead governor, FINISHED latched


def franka_run(duration, plant=None, third_order=None, margin=None):
    """panda_franka.yaml with a plant the scaler does not know."""
    import yaml

    from trajscale.config import Config

    data = yaml.safe_load((configs_dir() / "panda_franka.yaml").read_text())
    data["simulation"]["duration"] = duration
    if plant is not None:
        data["simulation"]["plant"] = plant
    data["filter"] = {}
    if third_order is not None:
        data["filter"]["third_order"] = third_order
    if margin is not None:
        data["filter"]["margin"] = margin
    return scale_trajectory(Config.from_dict(data))


def lead_of(res):
    """How far ``x`` runs ahead of the true arm's nearest path point, in joint
    space along the path [rad], at every period."""
    from trajscale.legs import PathLocator

    loc = PathLocator(res.path)
    out = []
    for x, q in zip(res.x, res.q, strict=True):
        near = loc.locate(q, x - 0.1, x + 0.1)[0]
        out.append((x - near) * np.linalg.norm(res.path.evaluate(x)[1]))
    return np.array(out)


@pytest.mark.slow
def test_a_lagging_arm_holds_the_path_parameter_back():
    """Armature 0.1 and damping 1 in the plant, unknown to the scaler: the
    arm lags (0.096 rad along the path, e_max 0.137 rad, measured without
    the governor) while x runs on. With the lead governor (the default
    ``lead`` 0.05 rad), x stays within the lead of the measured arm, the
    error falls, every commanded acceleration and jerk limit holds by
    differences, the stop at the end is exact and FINISHED latches once the
    arm rests there."""
    from trajscale import ScalerStatus
    from trajscale.legs import LEAD

    plant = {"armature": 0.1, "damping": 1.0}
    # The disturbance estimate off: with it the arm lags 2e-3 rad at most.
    off = {"disturbance": 0.0}
    free = franka_run(1.0, plant, {"lead": 100.0}, off)  # no governor, in effect
    held = franka_run(1.7, plant, None, off)
    lead_free, lead_held = lead_of(free).max(), lead_of(held).max()
    assert lead_free > 1.2 * LEAD  # the arm does lag (0.072 rad)
    assert lead_held <= 1.05 * LEAD, lead_held
    m = held.metrics
    # (0.076 against 0.103 rad with the default gains of a rate-limited arm)
    assert m["e_max"] <= 0.8 * free.metrics["e_max"], (m["e_max"], free.metrics)
    for key in ("acceleration_usage", "jerk_usage"):
        assert m[key] <= 1.0, (key, m[key])
    # The torque rate of the feedback on a mismatched arm (1.02 here, 1.03
    # without the governor) is not the governor's: it lowers it, no more.
    assert m["torque_rate_usage"] <= free.metrics["torque_rate_usage"]
    assert m["torque_excess"] == 0.0 and m["velocity_excess"] == 0.0
    assert m["infeasible_steps"] == 0
    assert held.x[-1] == held.path.x_final
    # Slower than the nominal run (0.898 s), but it arrives.
    assert free.metrics["t_arrival"] < m["t_arrival"] < 1.5
    fin = (held.scaler_status.astype(int) & int(ScalerStatus.FINISHED)) != 0
    first = int(np.argmax(fin))
    assert fin.any() and fin[first:].all()
    assert held.t[first] > m["t_arrival"]
    capped = int(JerkStatus.LEAD_CAPPED)
    assert np.any(held.status.astype(int) & capped)
    assert not np.any(free.status.astype(int) & capped)


@pytest.mark.slow
def test_nominal_panda_franka_never_meets_the_governor(franka):
    """Without model error the arm follows within the noise: the governor
    (half the lead, 0.025 rad, before it acts) never caps the filter, so
    the run is the ungoverned one's, bit for bit."""
    a = franka_run(1.0)
    b = franka_run(1.0, third_order={"lead": 100.0})
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.tau_cmd, b.tau_cmd)
    np.testing.assert_array_equal(a.vel_max, b.vel_max)
    assert not np.any(a.status.astype(int) & int(JerkStatus.LEAD_CAPPED))
    assert a.metrics["t_arrival"] == pytest.approx(0.898, abs=1e-9)


@pytest.mark.slow
def test_finished_never_clears_once_set_with_a_payload():
    """panda_line with a 1 kg payload the scaler does not know: FINISHED
    used to flicker (set at 0.592 s, cleared 0.598-0.654 s, set again)."""
    import yaml

    from trajscale import ScalerStatus
    from trajscale.config import Config

    data = yaml.safe_load((configs_dir() / "panda_line.yaml").read_text())
    data["simulation"].update(duration=1.0, plant={"payload": {"mass": 1.0}})
    res = scale_trajectory(Config.from_dict(data))
    fin = (res.scaler_status.astype(int) & int(ScalerStatus.FINISHED)) != 0
    first = int(np.argmax(fin))
    assert fin.any() and fin[first:].all(), res.t[first:][~fin[first:]][:5]
    assert first > 0 and res.t[first] >= res.metrics["t_arrival"]


@pytest.mark.slow  # the franka fixture: a build of seconds
def test_lead_options_are_checked_and_none_turns_the_governor_off(franka):
    from trajscale import ConfigError, OnlineScaler

    def make(**third):
        return OnlineScaler(
            franka.robot, franka.path, franka.time_law, **franka.gains,
            period=1e-3, third_order=third,
        )  # fmt: skip

    assert make()._main.lead == 0.05 and make()._main.lead_time == 0.05
    assert make(lead=None)._main.lead is None
    assert make(lead=0.1, lead_time=0.2)._main.lead_time == 0.2
    for bad in ({"lead": -1.0}, {"lead": math.nan}, {"lead_time": 0.0}, {"lead": "x"}):
        with pytest.raises(ConfigError, match=r"third_order\.lead"):
            make(**bad)


@pytest.mark.slow  # the franka fixture: a build of seconds
def test_an_arm_that_never_follows_does_not_trap_the_governed_filter(franka):
    """Readings stuck at the start (the arm does not move at all): the lead
    governor holds x back to its creep (a twentieth of the allowed lead per
    ``lead_time``), never to rest, and the filter still reaches the end,
    where it stops exactly; every period returns a command."""
    from trajscale import OnlineScaler
    from trajscale.jerkfilter import JerkStatus

    scaler = OnlineScaler(
        franka.robot, franka.path, franka.time_law, **franka.gains, period=1e-3,
        third_order={"lead": 0.05, "lead_time": 0.002},
    )  # fmt: skip
    q0 = franka.path.evaluate(0.0)[0]
    zero = np.zeros(franka.robot.n)
    xs, bad = [], 0
    for _ in range(4000):
        cmd = scaler.update(q0, zero)
        xs.append(cmd.x)
        bad |= cmd.filter_status & int(JerkStatus.INFEASIBLE)
        if cmd.x == franka.path.x_final and cmd.x_dot == 0.0:
            break
    xs = np.array(xs)
    assert xs[-1] == franka.path.x_final, xs[-1]
    assert bad == 0
    # Held back: far slower than the free run's 0.898 s, never stopped.
    assert len(xs) > 1500
    assert np.all(np.diff(xs[100:-1]) > 0.0)
