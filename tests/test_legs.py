"""Unit tests of the legs the online object follows (trajscale.legs)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from trajscale import BoundsEstimator, Ellipse, VSFilter, load_config, load_robot
from trajscale._resources import configs_dir
from trajscale.legs import Leg, PathLocator, approach_plan, lead_cap


@pytest.fixture(scope="module")
def panda():
    return load_config(configs_dir() / "panda_line.yaml").build()


@pytest.mark.slow
def test_locator_finds_the_parameter_of_points_near_the_path(panda):
    path = panda.path
    loc = PathLocator(path)
    rng = np.random.default_rng(3)
    for x in rng.uniform(0.0, path.x_final, 20):
        g, dg, _ = path.evaluate(x)
        normal = rng.normal(size=g.size)
        normal -= dg * (normal @ dg) / (dg @ dg)  # off the path, not along it
        q = g + 1e-3 * normal / np.linalg.norm(normal)
        x_found, dist = loc.locate(q)
        assert x_found == pytest.approx(x, abs=1e-6)
        assert dist == pytest.approx(1e-3, rel=1e-3)


def test_locator_window_picks_the_pass_near_the_filter_on_a_closed_path():
    ellipse = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])  # start = end
    loc = PathLocator(ellipse)
    q = ellipse.evaluate(0.0)[0]
    assert loc.locate(q, 6.0, 7.0)[0] == pytest.approx(2 * math.pi, abs=1e-9)
    assert loc.locate(q, -1.0, 0.5)[0] == pytest.approx(0.0, abs=1e-9)


def test_approach_is_a_segment_slow_enough_at_rest(panda):
    robot = panda.robot
    q_to = panda.path.evaluate(0.0)[0]
    q_from = q_to + np.array([0.0, 0.1, 0.0, -0.1, 0.0, 0.0, 0.05])
    segment, law = approach_plan(robot, q_from, q_to, speed=0.25)
    np.testing.assert_allclose(segment.evaluate(0.0)[0], q_from)
    np.testing.assert_allclose(segment.evaluate(segment.x_final)[0], q_to)
    assert segment.x_final == pytest.approx(np.linalg.norm(q_to - q_from))
    # Cruise at a quarter of the joint velocity limits.
    speed = np.abs(segment.evaluate(0.0)[1]) * law.v_max / robot.velocity_limit
    assert speed.max() == pytest.approx(0.25, rel=1e-9)
    # At rest along it, the trapezoid's acceleration is within the bounds the
    # estimator gives (half of the smallest one, by default).
    kbe = BoundsEstimator(robot, segment, panda.kp, panda.kv, inertia_weighted=True)
    for s in np.linspace(0.0, segment.x_final, 7):
        b = kbe.update(s, 0.0, segment.evaluate(s)[0], np.zeros(robot.n))
        assert b.acc_min <= -law.a_max and law.a_max <= b.acc_max


def test_approach_is_refused_where_gravity_exceeds_a_torque_limit():
    robot = load_robot("double_pendulum")
    weak = dataclasses.replace(robot, torque_limit=robot.torque_limit * 1e-3)
    q_to = np.zeros(2)
    assert approach_plan(weak, np.array([0.5, 0.0]), q_to) is None
    assert approach_plan(robot, q_to, q_to) is None  # no distance to go


def test_retimed_leg_runs_on_from_the_filter(panda):
    kbe = BoundsEstimator(
        panda.robot, panda.path, panda.kp, panda.kv, inertia_weighted=True
    )
    f = VSFilter(1e-3, x=0.3)
    leg = Leg(panda.path, panda.time_law, kbe, f, panda.path.x_final)
    leg.retime(5.0)
    r, r_dot = leg.reference(5.0, 1e-3, frozen=False)
    assert r == pytest.approx(0.3, abs=1e-9) and r_dot > 0.0
    assert leg.reference(5.0, 1e-3, frozen=True) == (0.3, 0.0)
    assert leg.reference(4.0, 1e-3, frozen=False)[0] < 0.3


def test_second_order_approach_is_the_trapezoid_on_the_paper_filter(panda):
    # A start refused off the path, then resume(): the online approach is,
    # period by period and to the last bit, the leg built here as it always
    # was (the trapezoid of approach_plan on a VSFilter within the
    # estimator's bounds), stepped on the same measurements. The loop's
    # state and disturbance estimates off: the leg sees the readings as
    # they are and no compensation (tests/test_robust.py has them on).
    import faultsim as fs

    from trajscale import ScalerStatus

    q_start = panda.path.evaluate(0.0)[0]
    q0 = q_start + np.array([0.0, 0.1, 0.0, -0.1, 0.0, 0.0, 0.0])
    scaler = fs.make(panda, margin={"disturbance": 0.0})
    assert scaler.jerk_limits is None
    plant = fs.plant_for(panda, q0=q0)
    fs.run(scaler, plant, 100)
    rec = fs.run(scaler, plant, 600, resume_at=(100,), start=100)
    hits = np.flatnonzero(rec.status & ScalerStatus.APPROACH)
    first, last = int(hits[0]), int(hits[-1])
    assert last - first + 1 == hits.size and last < 599  # then the path
    T = scaler.period
    segment, law = approach_plan(scaler._plan, rec.q[first], q_start)
    kbe = BoundsEstimator(
        scaler._plan, segment, panda.kp, panda.kv, period=T,
        inertia_weighted=panda.inertia_weighted,
    )  # fmt: skip
    leg = Leg(segment, law, kbe, VSFilter(T), segment.x_final, approach=True)
    leg.t_origin = (100 + first) * T
    for i in range(first, last + 1):
        x, x_dot, u, _, bounds, _ = leg.step(
            (100 + i) * T, T, rec.q[i], rec.q_dot[i], False, None
        )
        cmd = rec.commands[i]
        assert (cmd.x, cmd.x_dot, cmd.x_ddot, cmd.x_dddot) == (x, x_dot, u, 0.0)
        assert cmd.bounds == bounds
        np.testing.assert_array_equal(cmd.q_d, kbe.q_path)
    assert leg.done((100 + last) * T)


def test_lead_cap_is_the_arms_path_velocity_plus_the_lead_it_has_left(panda):
    """The arm ``d`` behind ``Gamma(x)`` along the path and ``e`` off it:
    ``ahead = d / |Gamma'|`` whatever ``e``; no cap up to half the lead,
    then the arm's path velocity plus the room left over ``lead_time``, and
    at least the creep (a twentieth of ``lead / |Gamma'| / lead_time``)."""
    rng = np.random.default_rng(4)
    lead, tau = 0.05, 0.05
    for x in rng.uniform(0.0, panda.path.x_final, 20):
        g, dg, _ = panda.path.evaluate(x)
        norm = float(np.linalg.norm(dg))
        off = rng.normal(size=g.size)
        off -= dg * (off @ dg) / (dg @ dg)
        off *= 0.01 / np.linalg.norm(off)
        v_arm = rng.uniform(0.0, 0.5)  # [path units/s]
        q_dot = dg * v_arm + off  # the off-path part does not count
        room = lead / norm
        for d in (0.0, 0.4 * lead, 0.6 * lead, lead, 3.0 * lead):  # [rad]
            q = g - dg / norm * d + off
            cap = lead_cap(g.tolist(), dg.tolist(), q.tolist(), q_dot, lead, tau)
            if d <= 0.4 * lead:
                assert cap == math.inf
                continue
            want = max(v_arm + (room - d / norm) / tau, 0.05 * room / tau)
            assert cap == pytest.approx(want, rel=1e-9, abs=1e-12), (x, d)
    assert lead_cap([0.0], [0.0], [1.0], [0.0], lead, tau) == math.inf  # no Gamma'
