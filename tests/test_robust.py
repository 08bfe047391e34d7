"""The true arm differs from the model, unknown to the scaler (integration).

Armature 0.1 kg m^2 with damping 1 N m s/rad, Coulomb friction 0.5 N m, a
1 kg payload at the tool, or the config's own sensor noise, on panda_line,
panda_franka and ur5_line, in the built-in plant and in MuJoCo: the
default disturbance estimate, state estimate and torque-rate stage
(:mod:`trajscale.estimates`, :class:`trajscale.CommandStage`) keep the path
error within 1e-2 rad, the arm at rest at the end, the torque limits, and
on panda_franka every Franka limit by differences of the commands sent at
1 kHz. Unit tests of the pieces first.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from trajscale import ScalerStatus, scale_trajectory
from trajscale._resources import configs_dir
from trajscale.command import CommandStage
from trajscale.config import Config
from trajscale.estimates import LoopEstimates, PyLoopEstimates, kalman_gain

ARMATURE = {"armature": 0.1, "damping": 1.0}
PAYLOAD = {"payload": {"mass": 1.0}}
FRICTION = {"friction": 0.5}


def test_kalman_gain_is_one_without_noise_and_falls_with_it():
    assert kalman_gain(1e-3, 0.0) == 1.0
    gains = [kalman_gain(1e-3, s) for s in (1e-4, 1e-3, 1e-2, 1e-1)]
    assert all(0.0 < g <= 1.0 for g in gains)
    assert gains == sorted(gains, reverse=True) and gains[-1] < 0.02


def test_command_stage_holds_rate_and_limits_whatever_the_input():
    rng = np.random.default_rng(0)
    limit, rate, T = np.array([5.0, 2.0]), np.array([100.0, 1e3]), 1e-3
    stage = CommandStage(limit, rate, T)
    first, limited = stage.apply(np.array([1.0, -1.0]))
    assert not limited and np.array_equal(first, [1.0, -1.0])  # no previous
    last, hits = first, 0
    for _ in range(2000):
        tau = np.clip(rng.normal(0.0, 10.0, 2), -limit, limit)
        sent, limited = stage.apply(tau)
        assert np.all(np.abs(sent - last) <= rate * T * (1 + 1e-12))
        assert np.all(np.abs(sent) <= limit)
        hits += limited
        last = sent
    assert hits > 1000


@pytest.mark.parametrize("cls", [LoopEstimates, PyLoopEstimates])
@pytest.mark.parametrize("inertia", [1.0, 10.0])
def test_disturbance_estimate_follows_a_constant_torque(cls, inertia):
    """A mass (the model's, or 10 times it) with a PD loop and a constant
    unknown torque w: the estimate converges to w at its bandwidth, and fed
    forward the error vanishes; the PD loop alone keeps w / kp of it."""
    T, K, w = 1e-3, 200.0, 3.0
    kp, kv, h = 2500.0, 300.0, np.eye(1)
    est = cls(1, T, K, False, [np.inf])
    e, e_dot, zero = 0.0, 0.0, np.zeros(1)
    for _ in range(1000):  # 1 s: 200 time constants
        # The desired state at rest, the arm moving: e_dot = 0 - (-e_dot).
        comp = est.disturbance(h, zero, np.array([-e_dot]))
        c = kp * e + kv * e_dot + comp[0]  # feedback plus compensation
        est.predict(zero, zero, 0.0, 0.0, np.array([c]), zero, comp, h)
        # inertia e_ddot = -(c + w), semi-implicit Euler at the period
        e_dot = e_dot - T * (c + w) / inertia
        e = e + T * e_dot
    assert abs(est.estimate[0] - w) < 1e-3 * w
    assert abs(e) < 1e-3 * w / kp


def run(name, plant=None, noise=False, engine="builtin", dynamics=None):
    data = yaml.safe_load((configs_dir() / f"{name}.yaml").read_text())
    sim = data.setdefault("simulation", {})
    sim["engine"] = engine
    if engine == "mujoco":
        sim["velocity_saturation"] = False  # a real arm does not clip
    if plant is not None:
        sim["plant"] = plant
    if dynamics is not None:
        data["robot"]["dynamics"] = dynamics
    return scale_trajectory(Config.from_dict(data), noise=noise)


def check(res, rest):
    m, robot = res.metrics, res.robot
    assert m["e_max"] <= 1e-2, m["e_max"]
    at_rest = np.abs(res.q_dot[-1]) / robot.velocity_limit
    assert at_rest.max() <= rest, at_rest
    assert np.all(np.abs(res.tau) <= robot.torque_limit * (1 + 1e-12))
    assert m["torque_usage"] <= 1.0 + 1e-6, m["torque_usage"]
    assert res.scaler_status[-1] & ScalerStatus.FINISHED
    if np.isfinite(robot.torque_rate_limit).any():
        rates = res.commanded_rates()
        for key, limit in (
            ("torque_rate", robot.torque_rate_limit),
            ("acceleration", robot.acceleration_limit),
            ("jerk", robot.jerk_limit),
        ):
            usage = np.nanmax(np.abs(rates[key]) / limit)
            assert usage <= 1.0 + 1e-9, (key, usage)


CONFIGS = ("panda_line", "panda_franka", "ur5_line")
ENGINES = ("builtin", "mujoco")


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("plant", [ARMATURE, FRICTION, PAYLOAD], ids=str)
@pytest.mark.parametrize("name", CONFIGS)
def test_mismatched_arm_tracks_within_1e_2_rad(name, plant, engine):
    """Issue 20's cases, each unknown to the scaler, in both engines."""
    check(run(name, plant, engine=engine), rest=1e-3)


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", CONFIGS)
def test_configs_own_noise_tracks_within_1e_2_rad(name, engine):
    check(run(name, noise=True, engine=engine), rest=1e-2)


@pytest.mark.slow
@pytest.mark.integration
def test_noise_on_a_path_riding_the_velocity_limit():
    """panda_spline rides a joint's velocity limit for half a second in a
    plant that clips the velocity there: the default velocity margin keeps
    the noisy feedback off the clip (without it the estimates diverged: e_max
    3.6 rad). With the default gains at 150 rad/s (no torque-rate limit, so
    no noise cap) it tracks within 1.35e-2 rad, at rest at the end."""
    res = run("panda_spline", noise=True)
    assert res.metrics["e_max"] <= 2e-2, res.metrics["e_max"]
    at_rest = np.abs(res.q_dot[-1]) / res.robot.velocity_limit
    assert at_rest.max() <= 1e-2, at_rest
    assert res.scaler_status[-1] & ScalerStatus.FINISHED


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("name", CONFIGS)
def test_model_told_the_armature_and_friction_tracks_as_the_nominal(name):
    """The true arm's armature, damping and friction given to the model
    (``robot.dynamics``): the path error within 2 x the nominal run's."""
    true = {**ARMATURE, **FRICTION}
    nominal = run(name).metrics["e_max"]
    told = run(name, true, dynamics=true).metrics["e_max"]
    assert told <= 2.0 * nominal, (told, nominal)


@pytest.mark.slow
@pytest.mark.integration
def test_an_exact_stop_at_speed_does_not_kick_the_disturbance_estimate():
    """panda_circle arrives at its end at 0.74 m/s and stops there in one
    period: a desired-velocity step the feed-forward did not make. Read as
    a torque, it drove the estimate to -4.5e3 N m and the arm (with a 1 kg
    payload) away from its path; it now moves the momentum's origin."""
    res = run("panda_circle", PAYLOAD)
    m = res.metrics
    # It ends at rest near its path (e_max 2.7 rad before), within 1.5e-2
    # rad and 7 % of a torque limit commanded beyond it (saturated).
    assert m["e_max"] < 2e-2, m["e_max"]
    assert m["torque_usage"] < 1.1, m["torque_usage"]
    assert np.abs(res.q_dot[-1]).max() / res.robot.velocity_limit.min() <= 1e-3
    assert res.scaler_status[-1] & ScalerStatus.FINISHED


@pytest.mark.slow
@pytest.mark.integration
def test_panda_line_armature_error_cut_by_the_estimate():
    """panda_line's wrist (joint 7, 6.7e-3 kg m^2 in the model) carries 16
    times its inertia with the 0.1 kg m^2 armature: the estimate cuts the
    error of the same gains more than three times (6.6e-3 rad against
    2.7e-2 without it; 0.169 rad with the former bandwidth 50 alone),
    stable, at rest."""
    on = run("panda_line", ARMATURE)
    data = yaml.safe_load((configs_dir() / "panda_line.yaml").read_text())
    data["simulation"]["plant"] = ARMATURE
    data["filter"] = {"margin": {"disturbance": 0}}
    off = scale_trajectory(Config.from_dict(data))
    assert on.metrics["e_max"] <= 1e-2
    assert on.metrics["e_max"] < off.metrics["e_max"] / 3.0
    assert np.abs(on.q_dot[-1]).max() / on.robot.velocity_limit.max() <= 1e-3
    assert on.scaler_status[-1] & ScalerStatus.FINISHED
