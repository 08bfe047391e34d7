"""The look-ahead velocity guard and the exact stop at the path end.

Unit tests of the controllable velocity profile against closed forms, and
integration tests of references 1, 3, 10 and 100 times too fast on the
paper's path and on a Panda path: no NaN, no infeasible step, torques within
the limits before saturation, and a stop at rest exactly at ``x_final``.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from trajscale import FilterStatus, InfeasibleError, load_config, load_robot, simulate
from trajscale._resources import configs_dir
from trajscale.guard import VelocityGuard, _PathLines
from trajscale.path import Segment
from trajscale.timelaw import Linear

M = np.array([23.90 + 3.88, 3.88])


@pytest.fixture(scope="module")
def paper():
    cfg = load_config(configs_dir() / "paper_xy.yaml")
    sc = cfg.build()
    return sc, cfg.gains(2)


@pytest.fixture(scope="module")
def panda():
    sc = load_config(configs_dir() / "panda_spline.yaml").build()
    return sc, sc.gains


def test_braking_curve_of_a_straight_line_is_the_closed_form():
    """No gravity, no curvature: xdot_c^2 = 2 a (x_f - x), capped by the joint
    velocities, with a the deceleration the weakest joint allows (friction,
    which helps braking, is given no credit)."""
    robot = load_robot("prismatic_xy")
    path = Segment([0.0, -0.5], [0.6, 0.3])  # Gamma' = (0.6, 0.8)
    margin = 0.05
    guard = VelocityGuard(robot, path, margin=margin, grid=500)
    dg = np.array([0.6, 0.8])
    tau = 15.0 * (1 - margin)
    decel = (tau / (M * dg)).min()
    v_joint = (0.65 / dg).min()
    xs = np.linspace(0, 1, 101)
    expected = np.sqrt(np.minimum(2 * decel * (1 - xs), v_joint**2))
    got = np.array([guard(x) for x in xs])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert guard(1.0) == 0.0 and guard(1.5) == 0.0


def test_end_velocity_is_honoured():
    robot = load_robot("prismatic_xy")
    path = Segment([0.0, -0.5], [0.6, 0.3])
    guard = VelocityGuard(robot, path, end_velocity=0.2)
    assert guard(1.0) == pytest.approx(0.2)


def test_paper_profile_gives_the_toppra_minimum_time(paper):
    """A forward pass at full acceleration under xdot_c (margin 0) crosses
    the path in TOPP-RA's T* = 6.032 s (issue 6's figure)."""
    sc, _ = paper
    guard = VelocityGuard(sc.robot, sc.path, margin=0.0, grid=2000)
    xs, _ = guard.profile()
    lines = _PathLines(sc.robot, sc.path, xs, 0.0)
    a, b, g = lines.a, lines.b, lines.g  # g: gravity (no Coulomb friction here)
    dx = xs[1] - xs[0]
    s, total = 0.0, 0.0
    for i in range(xs.size - 1):
        act = np.abs(a[i]) > 1e-12
        ai, rest = a[i][act], (g[i] + b[i] * s)[act]
        u = np.min(np.maximum((15 - rest) / ai, (-15 - rest) / ai))
        s_next = min(s + 2 * dx * u, guard.s_max[i + 1])
        total += 2 * dx / (math.sqrt(s) + math.sqrt(max(s_next, 0.0)))
        s = s_next
    assert total == pytest.approx(6.032, abs=0.005)


@pytest.mark.slow
def test_prepass_is_cached_and_quick(panda):
    sc, _ = panda
    t0 = time.perf_counter()
    g1 = VelocityGuard.cached(sc.robot, sc.path, grid=1000)
    assert VelocityGuard.cached(sc.robot, sc.path, grid=1000) is g1
    assert VelocityGuard.cached(sc.robot, sc.path, grid=500) is not g1
    assert time.perf_counter() - t0 < 10.0  # generous: timing is a benchmark's job


def test_a_copy_of_the_robot_with_its_limits_shares_its_guard(panda):
    # Unit. Each run's plan is a new copy of the robot (its limits less the
    # margins): a sweep's runs with the same limits build one guard, not one
    # a run; other limits, another guard.
    sc, _ = panda
    g1 = VelocityGuard.cached(sc.robot, sc.path, grid=500)
    same = dataclasses.replace(sc.robot)
    assert same is not sc.robot and VelocityGuard.cached(same, sc.path, grid=500) is g1
    slower = dataclasses.replace(sc.robot, velocity_limit=0.9 * sc.robot.velocity_limit)
    g2 = VelocityGuard.cached(slower, sc.path, grid=500)
    assert g2 is not g1
    assert np.all(g2.profile()[1] <= g1.profile()[1] + 1e-12)


def test_a_path_gravity_forbids_is_reported():
    robot = load_robot("double_pendulum", limits={"torque_limit": 0.5})
    path = Segment([0.5, 0.0], [1.5, 0.0])  # held sideways against gravity
    with pytest.raises(InfeasibleError, match="cannot be followed"):
        VelocityGuard(robot, path)


def _check_run(res, x_final):
    m = res.metrics
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.x))
    assert m["infeasible_steps"] == 0
    assert not np.any(res.status & int(FilterStatus.INFEASIBLE))
    assert m["torque_excess"] == 0.0
    assert res.x.max() <= x_final  # never past the end
    assert res.x[-1] == pytest.approx(x_final, abs=1e-9)
    assert res.x_dot[-1] == 0.0
    return m


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("factor", [1, 3, 10, 100])
def test_paper_path_references_too_fast(paper, factor):
    sc, (kp, kv) = paper
    law = Linear(factor * 1.0, 2 * math.pi)  # the robot manages about 1 rad/s
    res = simulate(sc.robot, sc.path, law, kp=kp, kv=kv, duration=8.0, guard=True)
    m = _check_run(res, 2 * math.pi)
    assert m["e_max"] <= 1.824e-4
    if factor >= 3:
        assert m["t_arrival"] <= 1.005 * 6.032


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("factor", [1, 3, 10, 100])
def test_panda_path_references_too_fast(panda, factor):
    sc, gains = panda
    law = Linear(factor * 0.8, 1.0)  # about 1.3 s at best: 0.8 /s is feasible-ish
    res = simulate(sc.robot, sc.path, law, **gains, duration=2.5, guard=True)
    m = _check_run(res, 1.0)
    assert m["e_max"] < 5e-3


@pytest.mark.integration
def test_without_the_guard_the_paper_filter_is_trapped(paper):
    """The issue's motivating case, r = 3 t: without look-ahead the state
    passes the feasible velocity curve; the documented policy keeps every
    number finite, and reports what happened: from about 1.81 s (issue 6)
    the robot must accelerate (U- > 0), soon beyond its velocity bound (a
    limit that cannot be held), then the interval empties: infeasible."""
    sc, (kp, kv) = paper
    res = simulate(
        sc.robot, sc.path, Linear(3.0, 2 * math.pi), kp=kp, kv=kv, duration=8.0
    )
    m = res.metrics
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.tau_cmd))
    must = np.flatnonzero(res.status & int(FilterStatus.MUST_ACCELERATE))
    assert 1.7 < res.t[must[0]] < 1.9
    empty = res.acc_max < res.acc_min
    np.testing.assert_array_equal(must, np.flatnonzero((res.acc_min >= 0) & ~empty))
    bad = np.flatnonzero(res.status & int(FilterStatus.INFEASIBLE))
    assert m["infeasible_steps"] == bad.size > 100 and res.t[bad[0]] > res.t[must[0]]
    # Each infeasible step: an empty interval, or a bound the command broke.
    conflict = (res.status & int(FilterStatus.LIMIT_CONFLICT)) != 0
    np.testing.assert_array_equal(bad, np.flatnonzero(empty | conflict))
    over = res.x_dot[1:] > res.vel_max[:-1] * (1 + 1e-12)
    high = np.any(np.abs(res.tau_cmd) > sc.robot.torque_limit * (1 + 1e-9), axis=1)
    assert np.all((over | high[:-1])[conflict[:-1] & ~empty[:-1]])
    assert m["e_max"] > 1e-2


@pytest.mark.slow
@pytest.mark.integration
def test_a_motion_riding_the_boundary_must_brake_and_is_not_infeasible():
    """Issue 13: a Unitree Z1 spline with a reference several times too
    fast. Where the optimal motion rides the torque boundary, zero
    acceleration is excluded but the interval is not empty (the friction and
    gravity at that speed exceed a limit): the robot must brake, and does,
    within its bounds. Reported ``MUST_BRAKE``, never ``INFEASIBLE``."""
    from trajscale import Spline
    from trajscale.control import bandwidth_gains

    robot = load_robot("z1")
    path = Spline(
        [
            [-0.749, 1.125, -0.897, -0.744, 0.161, 0.766],
            [-0.98, 0.692, -1.829, 0.287, 0.1, -1.173],
            [-0.212, 1.785, -1.573, 0.243, 0.754, 0.613],
            [-0.34, 0.927, -1.706, 0.02, 0.631, 0.923],
        ]
    )
    kp, kv = bandwidth_gains(robot.n, 50.0, 3.0)
    res = simulate(
        robot, path, Linear(5.0, 1.0), kp=kp, kv=kv, inertia_weighted=True,
        duration=2.0, guard=True,
    )  # fmt: skip
    m = res.metrics
    must = (res.status & int(FilterStatus.MUST_BRAKE)) != 0
    assert m["must_brake_steps"] == must.sum() > 20
    assert m["infeasible_steps"] == 0 and m["torque_excess"] == 0.0
    # The flag is what the bounds were: U+ <= 0 <= ... and U- <= U+.
    boundary = (res.acc_max <= 0.0) & (res.acc_min <= res.acc_max)
    np.testing.assert_array_equal(must, boundary)
    # Braking within them, a joint at its torque limit at some of them.
    assert np.all(res.acc_min[must] <= res.x_ddot[must])
    assert np.all(res.x_ddot[must] <= res.acc_max[must])
    usage = np.max(np.abs(res.tau_cmd[must]) / robot.torque_limit, axis=1)
    assert usage.max() == pytest.approx(1.0, abs=1e-9)
    assert res.x[-1] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("case", ["panda", "paper"])
def test_the_grid_computed_in_chunks_gives_the_same_profile(
    case, panda, paper, monkeypatch
):
    """Chunking bounds the memory (issues 10 and 22), it must not change the
    answer: the pairs of lines and the grid points a chunk at a time, on the
    Panda and on the paper's robot (viscous friction: several passes)."""
    import trajscale.guard as guard_module

    sc, _ = panda if case == "panda" else paper
    options = {"grid": 60, "margin": 0.05}
    whole = VelocityGuard(sc.robot, sc.path, **options)
    chunked = []
    for pairs, rows in ((1, 2**11), (7 * 49, 2**11), (2**16, 1), (2**16, 7)):
        monkeypatch.setattr(guard_module, "_PAIRS_PER_CHUNK", pairs)
        monkeypatch.setattr(guard_module, "_ROWS_PER_CHUNK", rows)
        chunked.append(VelocityGuard(sc.robot, sc.path, **options))
    assert len(guard_module._PathLines(sc.robot, sc.path, whole.xs, 0.05).chunks()) > 1
    for other in chunked:
        np.testing.assert_array_equal(other.s_max, whole.s_max)
        np.testing.assert_array_equal(other.s_min, whole.s_min)
        assert list(other._s) == list(whole._s)


def test_an_end_the_torques_cannot_hold_at_rest_is_refused():
    """A random TALOS arm path (the statuses study's) whose end posture needs
    more than the shoulder's torque limit to hold against gravity: the
    backward pass, braked to rest by that gravity, accepts it, and the run
    would end falling back, infeasible at rest; the guard refuses it up
    front, naming the joint. Shortened by a few per cent, the end can be
    held and the path is accepted. Without the URDF's Coulomb friction (1 N m
    a joint): with it, moving into that end forward needs gravity and the
    friction, beyond the limit, and the backward pass refuses the path
    already (tests/test_dynamics.py)."""
    import pinocchio as pin

    from trajscale.path import Spline

    robot = load_robot("talos_arm", dynamics={"friction": 0.0})
    waypoints = np.array(
        [
            [1.124, 0.38, -0.653, -0.239, -0.233, 0.089, -0.3],
            [0.913, 0.28, -1.014, -0.075, -0.234, 0.376, -0.325],
            [0.845, -1.464, -1.52, -0.234, -0.566, -0.136, -0.41],
            [1.853, 0.934, -0.734, -0.538, 0.055, 0.199, -0.453],
        ]
    )
    path = Spline(waypoints, x_final=1.0)
    data = robot.new_data()

    def gravity(x):
        return pin.computeGeneralizedGravity(robot.model, data, path.evaluate(x)[0])

    over = np.abs(gravity(1.0)) / robot.torque_limit
    j = int(np.argmax(over))
    assert over[j] > 1.0  # the premise, from Pinocchio directly
    with pytest.raises(InfeasibleError, match="cannot hold the path's end") as e:
        VelocityGuard(robot, path)
    assert e.value.key == "path" and robot.joint_names[j] in str(e.value)
    # The last x where the end could be held: a path that stops there passes.
    xs = np.linspace(0.8, 1.0, 41)
    held = [x for x in xs if np.all(np.abs(gravity(x)) < robot.torque_limit)]
    shorter = Spline(path.sample(np.linspace(0.0, held[-1], 8))[0], x_final=1.0)
    VelocityGuard(robot, shorter)


def test_a_start_the_torques_cannot_leave_from_rest_is_refused():
    """Held out horizontally by a shoulder too weak to carry it, the pendulum
    cannot leave that posture from rest within its limits: the controllable
    set at the start excludes rest (its slowest start is about 4 rad/s).
    Run, every one of its 4000 periods was infeasible and it never arrived;
    the guard now refuses it up front. With the catalogue's motors the same
    path starts from rest."""
    path = Segment([math.pi / 2, 0.0], [0.2, 0.0])
    weak = load_robot("double_pendulum", limits={"torque_limit": [0.6, 0.5]})
    with pytest.raises(InfeasibleError, match="cannot start from rest") as e:
        VelocityGuard(weak, path, grid=200)
    assert e.value.key == "path"
    strong = load_robot("double_pendulum", limits={"torque_limit": [1.2, 0.5]})
    guard = VelocityGuard(strong, path, grid=200)
    assert guard.s_min[0] == 0.0 < guard.s_max[0]


@pytest.mark.slow
def test_the_build_memory_grows_by_a_few_floats_a_grid_point(paper, monkeypatch):
    """Issue 22: a grid of 10^6 points on the paper's robot within 100 MB
    (benchmarks/bench_guard.py measures it). Here, the build's peak (Python
    and numpy allocations) grows by less than 120 bytes a grid point, the
    friction passes included (it was 1.3 kB); chunks of 256 points, so that
    both grids have full chunks (their temporaries are the same)."""
    import tracemalloc

    import trajscale.guard as guard_module

    monkeypatch.setattr(guard_module, "_ROWS_PER_CHUNK", 256)
    sc, _ = paper
    assert np.any(sc.robot.damping > 0)  # the passes with friction run
    peaks = {}
    for grid in (1000, 5000):
        tracemalloc.start()
        VelocityGuard(sc.robot, sc.path, grid=grid)
        peaks[grid] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    per_point = (peaks[5000] - peaks[1000]) / 4000
    assert 0 < per_point < 120, per_point
