"""Unit tests of the simulated plant: RK4 against closed forms and SciPy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from scipy.integrate import solve_ivp

from trajscale import (
    MeasurementNoise,
    Payload,
    Plant,
    PlantMismatch,
    ScalerStatus,
    load_robot,
)
from trajscale._resources import configs_dir
from trajscale.config import Config
from trajscale.plant import COULOMB_VELOCITY
from trajscale.scaling import run_config

M = np.array([23.90 + 3.88, 3.88])  # joint-space masses of the XY robot [kg]
B = np.array([1.5e-3, 2.8e-3])  # [N s/m]


@pytest.fixture(scope="module")
def xy():
    return load_robot("prismatic_xy")


def test_constant_force_with_friction_matches_closed_form(xy):
    """m qddot = F - B qdot: exponential approach to F / B."""
    q0, v0 = np.array([0.1, -0.2]), np.array([0.05, -0.1])
    force = np.array([0.3, -0.2])  # small enough to stay below 0.65 m/s
    plant = Plant(xy, q0, v0)
    t = 0.0
    for _ in range(200):
        plant.advance(force, 1e-3)
        t += 1e-3
    k = B / M
    v_inf = force / B
    v = v_inf + (v0 - v_inf) * np.exp(-k * t)
    q = q0 + v_inf * t - (v0 - v_inf) * np.expm1(-k * t) / k  # expm1: k is tiny
    np.testing.assert_allclose(plant.q_dot, v, rtol=1e-10)
    np.testing.assert_allclose(plant.q, q, rtol=1e-10)
    assert plant.t == pytest.approx(0.2)


def test_panda_matches_scipy_at_tight_tolerance():
    robot = load_robot("panda")
    model, data = robot.model, robot.model.createData()
    q0 = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.5, 0.7])
    v0 = np.array([0.3, -0.2, 0.4, 0.1, -0.5, 0.2, 0.6])
    tau = pin.rnea(model, data, q0, np.zeros(7), np.zeros(7)) + 2.0
    plant = Plant(robot, q0, v0, velocity_saturation=False)
    for _ in range(20):
        plant.advance(tau, 1e-3)

    def rhs(_, s):
        q, v = s[:7], s[7:]
        return np.r_[v, pin.aba(model, data, q, v, tau - robot.damping * v)]

    sol = solve_ivp(rhs, (0, 0.02), np.r_[q0, v0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.q, sol.y[:7, -1], atol=1e-10)
    np.testing.assert_allclose(plant.q_dot, sol.y[7:, -1], atol=1e-9)


def test_velocity_saturates_at_the_limit_and_can_come_back(xy):
    plant = Plant(xy, np.zeros(2))
    push = np.array([15.0, 15.0])
    peak = 0.0
    for _ in range(500):  # 15 N on 3.88 kg: far past 0.65 m/s without the limit
        plant.advance(push, 1e-3)
        peak = max(peak, np.abs(plant.q_dot).max())
    assert peak <= 0.65
    assert plant.q_dot[1] == pytest.approx(0.65)
    for _ in range(10):
        plant.advance(-push, 1e-3)
    assert plant.q_dot[1] < 0.65 - 0.03  # braking is not blocked by the limit


def test_noise_is_seeded_bounded_and_off_by_default(xy):
    q = np.array([0.2, 0.3])
    clean = Plant(xy, q)
    np.testing.assert_array_equal(clean.measure()[0], q)
    nz = MeasurementNoise(q=0.01, q_dot=0.04, seed=7)
    a, b = Plant(xy, q, noise=nz), Plant(xy, q, noise=nz)
    samples = np.array([a.measure()[0] for _ in range(2000)])
    np.testing.assert_array_equal(samples[0], b.measure()[0])
    assert np.abs(samples - q).max() <= 0.01
    assert np.ptp(samples[:, 0]) > 0.019  # about 2e-2 peak to peak


def test_gaussian_noise_has_its_standard_deviation_and_is_seeded(xy):
    q, v = np.array([0.2, 0.3]), np.array([0.1, -0.1])
    nz = MeasurementNoise(q=0.01, q_dot=0.04, seed=3, distribution="gaussian")
    a, b = Plant(xy, q, v, noise=nz), Plant(xy, q, v, noise=nz)
    pairs = [a.measure() for _ in range(4000)]
    np.testing.assert_array_equal(pairs[0][1], b.measure()[1])
    dq = np.array([p[0] for p in pairs]) - q
    dv = np.array([p[1] for p in pairs]) - v
    # 8000 draws each: the sample mean within 4 standard errors of 0, the
    # sample standard deviation within 5 % (its standard error is 0.8 %).
    for d, sigma in ((dq, 0.01), (dv, 0.04)):
        assert abs(d.mean()) < 4 * sigma / np.sqrt(d.size)
        assert d.std() == pytest.approx(sigma, rel=0.05)
        assert np.abs(d).max() > 3 * sigma  # not bounded like the uniform one
    assert not np.any(dq[1:] == dq[:-1])  # white: a new draw every sample


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"distribution": "normal"}, "one of uniform, gaussian"),
        ({"q": -0.01}, "q = -0.01 must be finite, >= 0"),
        ({"q_dot": float("inf")}, "q_dot = inf"),
    ],
)
def test_noise_rejects_unknown_distributions_and_bad_amplitudes(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MeasurementNoise(**kwargs)


def test_mass_scale_scales_the_mass_matrix_and_gravity():
    robot = load_robot("panda")
    heavy = PlantMismatch(mass_scale=1.3).apply(robot)
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.1, 1.7, 0.8])
    zero = np.zeros(robot.n)
    m, d = robot.model, robot.new_data()
    m2, d2 = heavy.model, heavy.new_data()
    np.testing.assert_allclose(pin.crba(m2, d2, q), 1.3 * pin.crba(m, d, q), rtol=1e-12)
    g = pin.rnea(m, d, q, zero, zero)
    np.testing.assert_allclose(pin.rnea(m2, d2, q, zero, zero), 1.3 * g, atol=1e-12)
    assert heavy.model is not robot.model and robot.model.inertias[1].mass < (
        heavy.model.inertias[1].mass
    )
    per_joint = PlantMismatch(mass_scale=[1, 1, 1, 1, 1, 1, 2.0]).apply(robot)
    assert per_joint.model.inertias[7].mass == 2.0 * robot.model.inertias[7].mass
    assert per_joint.model.inertias[6].mass == robot.model.inertias[6].mass


def test_payload_adds_its_mass_where_the_tool_is(xy):
    """On the XY robot the tool rides joint y, which rides joint x: a payload
    of 2 kg adds 2 kg to both joint-space masses, and nothing across."""
    plant = PlantMismatch(payload=Payload(mass=2.0, com=(0.1, 0.0, 0.0))).apply(xy)
    h = pin.crba(plant.model, plant.new_data(), np.zeros(2))
    np.testing.assert_allclose(h, np.diag(M + 2.0), atol=1e-12)


def test_friction_scale_and_bad_scales(xy):
    plant = PlantMismatch(friction_scale=[3.0, 0.5]).apply(xy)
    np.testing.assert_allclose(plant.damping, B * [3.0, 0.5])
    np.testing.assert_allclose(plant.model.damping, B * [3.0, 0.5])
    np.testing.assert_allclose(xy.damping, B)  # the model is untouched
    with pytest.raises(ValueError, match="mass_scale"):
        PlantMismatch(mass_scale=[1.0, 2.0, 3.0]).apply(xy)
    with pytest.raises(ValueError, match="> 0"):
        PlantMismatch(friction_scale=-1.0).apply(xy)
    with pytest.raises(ValueError, match="frame 'hand'"):
        PlantMismatch(payload=Payload(mass=1.0, frame="hand")).apply(xy)


def test_brakes_stop_each_joint_at_its_torque_limit_deceleration(xy):
    """Constant deceleration tau_max / H_ii to rest, then held: closed form."""
    v0 = np.array([0.5, -0.3])
    plant = Plant(xy, np.zeros(2), v0, velocity_saturation=False)
    decel = xy.torque_limit / M
    t_stop = np.abs(v0) / decel
    for _ in range(40):
        plant.advance(np.array([15.0, 15.0]), 1e-3, brake=True)  # tau ignored
    t = 0.04
    moving = t < t_stop
    expect_v = np.where(moving, v0 - np.sign(v0) * decel * t, 0.0)
    travel = np.where(moving, t, t_stop)
    expect_q = v0 * travel - np.sign(v0) * 0.5 * decel * travel**2
    np.testing.assert_allclose(plant.q_dot, expect_v, atol=1e-12)
    np.testing.assert_allclose(plant.q, expect_q, atol=1e-12)
    for _ in range(1000):  # x stops after 0.93 s
        plant.advance(np.zeros(2), 1e-3, brake=True)
    np.testing.assert_array_equal(plant.q_dot, 0.0)
    q_held = plant.q.copy()
    plant.advance(np.zeros(2), 0.5, brake=True)
    np.testing.assert_array_equal(plant.q, q_held)


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("name", sorted(p.name for p in configs_dir().glob("*.yaml")))
def test_adaptive_periods_stay_within_1e9_of_the_rk4_on_every_config(name):
    """Each period of a closed-loop run made with the fixed-step RK4 at the
    config's max_step, integrated again from the same state and torque by
    the adaptive integrator: positions and velocities within 1e-9 (m or
    rad, per second too) of the RK4's, and every period clear of the
    velocity limits by the fast step (near them, the RK4 itself)."""
    cfg = Config.from_dict(
        yaml.safe_load((configs_dir() / name).read_text()), source=name
    )
    cfg = cfg.model_copy(
        update={"simulation": cfg.simulation.model_copy(update={"integrator": "rk4"})}
    )
    sc = cfg.build()
    res = run_config(cfg, sc, duration=0.5)
    T = cfg.controller.period
    plant = Plant(
        sc.robot,
        res.q[0],
        max_step=cfg.simulation.max_step,
        velocity_saturation=cfg.simulation.velocity_saturation,
        mismatch=cfg.simulation.plant,
    )
    off = (res.scaler_status & int(ScalerStatus.TORQUE_OFF)) != 0
    # Periods where a joint comes within 5 % of its velocity limit, where
    # the saturation can act and the RK4 itself may be needed.
    near = np.abs(res.q_dot) >= 0.95 * sc.robot.velocity_limit
    near = np.any(near[:-1] | near[1:], axis=1)
    worst, fell_back = 0.0, np.zeros(res.t.size - 1, dtype=bool)
    for k in range(res.t.size - 1):
        plant.q, plant.q_dot = res.q[k].copy(), res.q_dot[k].copy()
        before = plant.rk4_periods
        plant.advance(res.tau[k], T, brake=bool(off[k]))
        fell_back[k] = plant.rk4_periods > before
        worst = max(
            worst,
            float(np.abs(plant.q - res.q[k + 1]).max()),
            float(np.abs(plant.q_dot - res.q_dot[k + 1]).max()),
        )
    assert worst <= 1e-9
    # The fast step everywhere clear of the velocity limits (the catalogue's
    # time-optimal runs ride them for long stretches: there the RK4 runs),
    # and, where the true arm has Coulomb friction, clear of rest too (its
    # regularised sign is stiff within a few COULOMB_VELOCITY of zero).
    true = plant.robot
    if np.any(true.friction > 0.0):
        slow = np.abs(res.q_dot) <= 100.0 * COULOMB_VELOCITY
        near = near | np.any(slow[:-1] | slow[1:], axis=1)
    assert np.any(~near) and not np.any(fell_back & ~near)


def test_saturated_periods_of_the_xy_robot_match_the_rk4(xy):
    """Pushed into its velocity limits, held there, pulled back, then random
    forces: each period of the exact step, from the RK4's state, within
    1e-12 of the RK4's own period (holds, clips and releases included), and
    none of them left to the RK4."""
    rng = np.random.default_rng(3)
    fast = Plant(xy, np.zeros(2))
    rk4 = Plant(xy, np.zeros(2), integrator="rk4")
    worst, at_limit = 0.0, 0
    for k in range(1500):
        if k < 600:
            tau = np.array([15.0, 15.0 if k % 200 < 150 else -15.0])
        else:
            tau = rng.uniform(-15.0, 15.0, 2)
        fast.q, fast.q_dot = rk4.q.copy(), rk4.q_dot.copy()
        fast.advance(tau, 1e-3)
        rk4.advance(tau, 1e-3)
        at_limit += int(np.any(np.abs(rk4.q_dot) == xy.velocity_limit))
        worst = max(
            worst,
            float(np.abs(fast.q - rk4.q).max()),
            float(np.abs(fast.q_dot - rk4.q_dot).max()),
        )
    assert worst <= 1e-12
    assert at_limit > 150
    assert fast.rk4_periods == 0


def near_limit_period(rng, robot):
    """A state with one joint just inside its velocity limit (by 1e-7 to
    3e-2 of it) and a random held torque: the saturation may act within
    the period, or the velocity may turn back before the limit."""
    n, vmax, tmax = robot.n, robot.velocity_limit, robot.torque_limit
    q = pin.neutral(robot.model) + rng.uniform(-1.0, 1.0, n)
    v = rng.uniform(-0.5, 0.5, n) * vmax
    j = rng.integers(n)
    v[j] = rng.choice([-1.0, 1.0]) * vmax[j] * (1.0 - 10.0 ** rng.uniform(-7, -1.5))
    g = pin.rnea(robot.model, robot.model.createData(), q, np.zeros(n), np.zeros(n))
    return q, v, np.clip(g + rng.uniform(-0.3, 0.3, n) * tmax, -tmax, tmax)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_near_the_limits_the_fast_step_stays_where_the_rk4_would_not_saturate(
    name,
):
    """Periods starting just inside a velocity limit: where the adaptive
    plant keeps its Dormand-Prince result (its dense output inside the
    limits at the RK4's grid points) the RK4 with its saturation gives
    exactly the RK4 without it (nothing held, nothing clipped) and the two
    plants agree within 1e-9; the periods where the saturation acts go to
    the RK4, and only those (the criterion is tight here). Both kinds
    occur."""
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    n, T = robot.n, 1e-3
    fast = Plant(robot, np.zeros(n))
    rk4 = Plant(robot, np.zeros(n), integrator="rk4")
    free = Plant(robot, np.zeros(n), integrator="rk4", velocity_saturation=False)
    kept = acted = 0
    for _ in range(80):
        q, v, tau = near_limit_period(rng, robot)
        for p in (fast, rk4, free):
            p.q, p.q_dot = q.copy(), v.copy()
        before = fast.rk4_periods
        for p in (fast, rk4, free):
            p.advance(tau, T)
        saturated = not (
            np.array_equal(rk4.q, free.q) and np.array_equal(rk4.q_dot, free.q_dot)
        )
        acted += saturated
        if fast.rk4_periods == before:
            kept += 1
            assert not saturated
            assert float(np.abs(fast.q - rk4.q).max()) <= 1e-9
            assert float(np.abs(fast.q_dot - rk4.q_dot).max()) <= 1e-9
    assert kept >= 10 and acted >= 10
    assert kept + acted == 80
