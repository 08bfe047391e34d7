"""Joint dynamics beyond the URDF's inertias: armature, viscous and Coulomb
friction (unit tests, and integration tests of the closed loop).

Loading (URDF ``<dynamics>``, MJCF, ``robot.dynamics``, the profiles of
``robots/dynamics_profiles.yaml``) and its errors; the estimator's bounds
and torque with Coulomb friction against Pinocchio by hand; the plant's
regularised friction against analytic facts; and the closed loop of
``configs/panda_line.yaml`` and ``ur5_line.yaml`` on an arm with armature
and friction, the model told them: path error within 2 x the nominal run's.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import yaml

import trajscale.plant as plant_module
from trajscale import ConfigError, Plant, RobotModelError, load_robot, scale_trajectory
from trajscale._resources import configs_dir, robots_dir
from trajscale.bounds import BoundsEstimator
from trajscale.config import Config
from trajscale.control import ComputedTorque
from trajscale.dynamics import coulomb, dynamics_profiles
from trajscale.path import Spline
from trajscale.pathlimits import PathLimits

HERE = __import__("pathlib").Path(__file__).parent
MJCF = HERE / "robots" / "two_link.xml"
MJCF_LIMITS = {"torque": [50, 30, 20], "velocity": 2.0}
PROFILES = yaml.safe_load((robots_dir() / "dynamics_profiles.yaml").read_text())
#: The true arm of the closed-loop tests, as simulation.plant and robot.dynamics.
TRUE_ARM = {"armature": 0.1, "damping": 1.0, "friction": 0.5}


# --------------------------------------------------------------------------
# Loading


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_every_dynamics_profile_loads_on_its_robot(name):
    entry = PROFILES[name]
    robot = load_robot(entry["robot"], dynamics=name)
    assert robot.n == entry["joints"]
    assert name in dynamics_profiles()
    for key, value in entry["dynamics"].items():
        expected = np.broadcast_to(np.asarray(value, dtype=float), (robot.n,))
        np.testing.assert_array_equal(getattr(robot, key), expected)
    # The model carries them: Pinocchio's CRBA has the armature.
    np.testing.assert_array_equal(robot.model.armature, robot.armature)
    np.testing.assert_array_equal(robot.model.damping, robot.damping)
    bare = load_robot(entry["robot"])
    q = pin.neutral(robot.model)
    h = pin.crba(robot.model, robot.new_data(), q)
    h0 = pin.crba(bare.model, bare.new_data(), q)
    np.testing.assert_allclose(np.diag(h - h0), robot.armature - bare.armature)


def test_panda_menagerie_profile_is_menageries_panda():
    robot = load_robot("panda", dynamics="panda_menagerie")
    np.testing.assert_array_equal(robot.armature, np.full(7, 0.1))
    np.testing.assert_array_equal(robot.damping, np.full(7, 1.0))


def test_urdf_dynamics_friction_and_damping_are_read(tmp_path):
    text = (robots_dir() / "prismatic_xy.urdf").read_text()
    assert 'damping="1.5e-3" friction="0.0"' in text
    path = tmp_path / "xy.urdf"
    path.write_text(
        text.replace('damping="1.5e-3" friction="0.0"', 'damping="0.7" friction="0.3"')
    )
    robot = load_robot(path)
    assert robot.friction[0] == 0.3 and robot.friction[1] == 0.0
    assert robot.damping[0] == 0.7
    assert robot.model.friction[0] == 0.3


def test_an_mjcf_loads_with_armature_damping_and_frictionloss():
    robot = load_robot(MJCF, limits=MJCF_LIMITS)
    assert robot.joint_names == ["shoulder", "elbow", "wrist"]
    np.testing.assert_array_equal(robot.armature, [0.05, 0.02, 0.05])
    np.testing.assert_array_equal(robot.damping, [0.5, 0.3, 0.5])
    np.testing.assert_array_equal(robot.friction, [0.2, 0.1, 0.2])
    np.testing.assert_array_equal(robot.position_lower, [-2.5, -2.5, -0.1])
    assert robot.default_frame == "tool" and robot.prismatic.tolist() == [0, 0, 1]
    robot.frame_id("tool")
    # robot.dynamics overrides the file; a locked joint goes with its values.
    told = load_robot(
        MJCF,
        limits={"torque": [50, 30], "velocity": 2.0},
        locked_joints={"wrist": 0.0},
        dynamics={"friction": 0.0, "armature": [0.0, 0.3]},
    )
    assert told.n == 2
    np.testing.assert_array_equal(told.armature, [0.0, 0.3])
    np.testing.assert_array_equal(told.friction, [0.0, 0.0])
    np.testing.assert_array_equal(told.damping, [0.5, 0.3])


def test_mjcf_problems_are_clear(tmp_path):
    with pytest.raises(RobotModelError, match="none in the MJCF") as info:
        load_robot(MJCF)
    assert info.value.key == "robot.limits.torque_limit"
    with pytest.raises(RobotModelError, match="no frame 'hand_tcp'") as info:
        load_robot(MJCF, limits=MJCF_LIMITS, end_effector="hand_tcp")
    assert info.value.key == "robot.end_effector"
    clash = tmp_path / "clash.xml"
    clash.write_text(MJCF.read_text().replace('body name="hand"', 'body name="wrist"'))
    with pytest.raises(RobotModelError, match="cannot lock") as info:
        load_robot(clash, limits=MJCF_LIMITS, locked_joints={"wrist": 0.0})
    assert info.value.key == "robot.locked_joints"
    doctype = tmp_path / "dtd.xml"
    doctype.write_text('<!DOCTYPE m [<!ENTITY a "b">]>\n' + MJCF.read_text())
    with pytest.raises(RobotModelError, match="DOCTYPE"):
        load_robot(doctype, limits=MJCF_LIMITS)
    negative = tmp_path / "neg.mjcf"
    negative.write_text(MJCF.read_text().replace('armature="0.02"', 'armature="-1"'))
    with pytest.raises(RobotModelError, match="armature must be finite and >= 0"):
        load_robot(negative, limits=MJCF_LIMITS)


@pytest.mark.parametrize(
    ("dynamics", "key", "match"),
    [
        ({"friction": -0.1}, "robot.dynamics.friction", "not finite and >= 0"),
        ({"armature": [0.1, 0.2]}, "robot.dynamics.armature", "list of 7 numbers"),
        ({"frction": 0.1}, "robot.dynamics.frction", "did you mean 'friction'"),
        ("panda_menagery", "robot.dynamics.profile", "did you mean 'panda_menagerie'"),
        ({"damping": float("nan")}, "robot.dynamics.damping", "not finite"),
    ],
)
def test_bad_dynamics_name_their_field(dynamics, key, match):
    with pytest.raises(RobotModelError, match=match) as info:
        load_robot("panda", dynamics=dynamics)
    assert info.value.key == key


def test_a_profile_for_another_robot_and_damping_twice_are_refused():
    with pytest.raises(RobotModelError, match="7 joints, robot 'ur5' has 6") as info:
        load_robot("ur5", dynamics="panda_menagerie")
    assert info.value.key == "robot.dynamics.profile"
    with pytest.raises(RobotModelError, match="both") as info:
        load_robot("panda", limits={"damping": 1.0}, dynamics={"damping": 2.0})
    assert info.value.key == "robot.dynamics.damping"


def config(name: str, duration: float, plant=None, dynamics=None) -> Config:
    data = yaml.safe_load((configs_dir() / f"{name}.yaml").read_text())
    data["simulation"]["duration"] = duration
    if plant is not None:
        data["simulation"]["plant"] = dict(plant)
    if dynamics is not None:
        data["robot"]["dynamics"] = dynamics
    return Config.from_dict(data)


def test_the_config_takes_dynamics_and_profiles():
    cfg = config(
        "panda_line", 0.1, dynamics={"profile": "panda_menagerie", "friction": 0.4}
    )
    assert cfg.robot.dynamics == {"profile": "panda_menagerie", "friction": 0.4}
    assert config("panda_line", 0.1, dynamics="panda_menagerie").robot.dynamics == {
        "profile": "panda_menagerie"
    }
    with pytest.raises(ConfigError, match="robot.dynamics.friction") as info:
        config("panda_line", 0.1, dynamics={"friction": -1})
    assert "0" in str(info.value)
    with pytest.raises(ConfigError, match="robot.dynamics"):
        config("panda_line", 0.1, dynamics={"armatur": 0.1})
    assert (
        "dynamics" in Config.model_json_schema()["$defs"]["RobotConfig"]["properties"]
    )


# --------------------------------------------------------------------------
# The model side


def test_coulomb_is_a_sign_with_a_relative_zero():
    f = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(
        coulomb(f, np.array([0.5, -2.0, 1e-13, 0.0])), [1, -2, 0, 0]
    )
    np.testing.assert_array_equal(coulomb(f, np.zeros(4)), np.zeros(4))


@pytest.mark.parametrize("compiled", [True, False])
def test_the_estimators_terms_and_bounds_with_friction_by_hand(compiled):
    """b2 = RNEA + F v + f sign(Gamma' xdot) (zero at rest); the bounds use
    f sign(Gamma') also at rest; torque limits then bound xddot."""
    robot = load_robot(
        "ur5", dynamics={"armature": 0.1, "friction": [0.5, 1, 2, 0.3, 0.2, 0.1]}
    )
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1.0, 1.0, (4, robot.n))
    pts[:, 1] = pts[0, 1]  # a joint the path does not move: no friction
    path = Spline(pts, x_final=1.0)
    est = BoundsEstimator(robot, path, 100.0, 10.0)
    if not compiled:
        est._use_py()
    data = robot.new_data()
    for x, xd in ((0.3, 0.0), (0.3, 0.8), (0.7, 1.5)):
        q, dq, ddq = path.evaluate(x)
        meas_q, meas_v = q + 0.01, dq * xd - 0.02
        bounds = est.update(x, xd, meas_q, meas_v)
        tau_ff = pin.rnea(robot.model, data, q, dq * xd, ddq * xd * xd)
        tau_ff = tau_ff + robot.damping * dq * xd
        sign = np.sign(dq) * (np.abs(dq) > 1e-9)
        assert sign[1] == 0.0 and np.count_nonzero(sign) == 5
        b2_ff = tau_ff + (robot.friction * sign if xd > 0 else 0.0)
        np.testing.assert_allclose(est.b2_ff, b2_ff, rtol=1e-12, atol=1e-12)
        fb = 100.0 * (q - meas_q) + 10.0 * (dq * xd - meas_v)
        np.testing.assert_allclose(est.b2, b2_ff + fb, rtol=1e-12, atol=1e-12)
        h = pin.crba(robot.model, data, q)
        b1 = (np.triu(h) + np.triu(h, 1).T) @ dq
        np.testing.assert_allclose(est.b1, b1, rtol=1e-12, atol=1e-12)
        b2_bounds = tau_ff + robot.friction * sign + fb
        hi = (
            np.where(
                b1 > 0, robot.torque_limit - b2_bounds, -robot.torque_limit - b2_bounds
            )
            / b1
        )
        lo = (
            np.where(
                b1 > 0, -robot.torque_limit - b2_bounds, robot.torque_limit - b2_bounds
            )
            / b1
        )
        assert bounds.acc_max == pytest.approx(hi.min(), rel=1e-10)
        assert bounds.acc_min == pytest.approx(lo.max(), rel=1e-10)


def test_computed_torque_adds_the_friction_of_the_desired_velocity():
    robot = load_robot("panda", dynamics={"friction": 0.7, "armature": 0.1})
    ct = ComputedTorque(robot, 0.0, 0.0)
    q = pin.neutral(robot.model) + 0.2
    v = np.array([0.3, -0.2, 0.0, 0.1, -1e-3, 0.5, 0.0])
    a = np.linspace(-1.0, 1.0, 7)
    expected = pin.rnea(robot.model, robot.new_data(), q, v, a) + robot.damping * v
    expected = expected + 0.7 * np.sign(v)
    np.testing.assert_allclose(
        ct.torque(q, v, a, q, v), expected, rtol=1e-13, atol=1e-13
    )
    at_rest = ct.torque(q, np.zeros(7), a, q, np.zeros(7))
    np.testing.assert_allclose(
        at_rest, pin.rnea(robot.model, robot.new_data(), q, 0 * v, a)
    )


def test_the_third_order_tables_carry_the_friction_as_gravity():
    bare = load_robot("ur5")
    robot = load_robot("ur5", dynamics={"friction": 0.8})
    path = Spline(
        np.linspace([0.0] * 6, [0.5, -0.4, 0.3, 0.2, -0.1, 0.6], 4), x_final=1.0
    )
    g0 = PathLimits(bare, path, grid=20).table[:, 5]
    g1 = PathLimits(robot, path, grid=20).table[:, 5]
    dq = path.sample(np.linspace(0.0, 1.0, 21))[1]
    np.testing.assert_allclose(g1 - g0, 0.8 * np.sign(dq), atol=1e-12)


# --------------------------------------------------------------------------
# The plant


@pytest.mark.parametrize("integrator", ["adaptive", "rk4"])
def test_a_sliding_joint_decelerates_at_friction_over_inertia(integrator):
    robot = load_robot(
        "prismatic_xy", limits={"damping": 0.0}, dynamics={"friction": [3.0, 1.0]}
    )
    plant = Plant(robot, np.zeros(2), np.array([0.5, 0.0]), integrator=integrator)
    mass = pin.crba(robot.model, robot.new_data(), np.zeros(2))[0, 0]
    for _ in range(100):
        plant.advance(np.zeros(2), 1e-3)
    # 0.1 s of deceleration 3 N / m; tanh(v / v_s) is 1 to 1e-300 here.
    assert plant.q_dot[0] == pytest.approx(0.5 - 3.0 / mass * 0.1, rel=1e-9)
    assert plant.q[0] == pytest.approx(0.5 * 0.1 - 0.5 * 3.0 / mass * 0.01, rel=1e-9)
    assert abs(plant.q_dot[1]) < 1e-12  # no torque: the other joint stays


@pytest.mark.parametrize("integrator", ["adaptive", "rk4"])
def test_a_joint_at_rest_below_the_friction_only_creeps(integrator):
    robot = load_robot(
        "prismatic_xy", limits={"damping": 0.0}, dynamics={"friction": 2.0}
    )
    vs = plant_module.COULOMB_VELOCITY
    held = Plant(robot, np.zeros(2), integrator=integrator)
    pushed = Plant(robot, np.zeros(2), integrator=integrator)
    creep = vs * math.atanh(0.5)
    for _ in range(200):
        held.advance(np.array([1.0, -1.0]), 1e-3)  # half the friction
        pushed.advance(np.array([3.0, 0.0]), 1e-3)  # 1.5 times it
    np.testing.assert_allclose(np.abs(held.q_dot), creep, rtol=1e-6)
    assert np.all(np.abs(held.q) <= creep * 0.2)
    mass = pin.crba(robot.model, robot.new_data(), np.zeros(2))[0, 0]
    # Beyond the friction: (3 - 2) N / m, and what the regularised sign
    # leaves while the velocity is below a few v_s (under v_s of speed).
    assert 0.0 < pushed.q_dot[0] - 1.0 / mass * 0.2 < vs
    # Without friction the same half torque would have moved it 1 / m t.
    assert 1.0 / mass * 0.2 > 20 * abs(held.q_dot[0])


def test_no_friction_keeps_the_exact_step_and_friction_leaves_it():
    bare = Plant(load_robot("prismatic_xy"), np.zeros(2))
    rubbing = Plant(load_robot("prismatic_xy", dynamics={"friction": 0.1}), np.zeros(2))
    assert type(bare._step) is plant_module._ExactStep
    assert type(rubbing._step) is plant_module._DormandPrince


# --------------------------------------------------------------------------
# Closed loop (integration)


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize(("name", "duration"), [("panda_line", 1.0), ("ur5_line", 0.8)])
def test_an_arm_with_armature_and_friction_told_tracks_as_the_nominal(name, duration):
    """The true arm has armature 0.1 kg m^2, damping 1 N m s/rad and Coulomb
    friction 0.5 N m on every joint: the model told the same tracks the
    path within 2 x the nominal run's error; untold, far worse."""
    nominal = scale_trajectory(config(name, duration)).metrics["e_max"]
    told = scale_trajectory(config(name, duration, TRUE_ARM, dict(TRUE_ARM)))
    untold = scale_trajectory(config(name, duration, TRUE_ARM)).metrics["e_max"]
    assert told.robot.friction.tolist() == [0.5] * told.robot.n
    assert told.metrics["x_final"] == pytest.approx(told.x[-1], abs=1e-6)
    assert told.metrics["e_max"] <= 2.0 * nominal
    assert untold > 10.0 * told.metrics["e_max"]


@pytest.mark.slow
def test_each_member_of_several_robots_takes_its_dynamics():
    from trajscale.scenario import build_scenario

    data = yaml.safe_load((configs_dir() / "two_pandas.yaml").read_text())
    data["robots"][1]["dynamics"] = {"profile": "panda_menagerie", "friction": 0.3}
    robot = build_scenario(Config.from_dict(data)).robot
    assert robot.n == 14
    np.testing.assert_array_equal(robot.armature, [0.0] * 7 + [0.1] * 7)
    np.testing.assert_array_equal(robot.friction, [0.0] * 7 + [0.3] * 7)
    np.testing.assert_array_equal(robot.model.armature, robot.armature)
    data["robots"][1]["dynamics"] = {"armature": [0.1] * 6}
    with pytest.raises(RobotModelError, match="list of 7") as info:
        build_scenario(Config.from_dict(data))
    assert info.value.key == "robots[1].dynamics.armature"


def test_the_guards_profile_brakes_with_the_friction():
    """From ``xdot_c(x_i)^2`` some admissible ``xddot`` (torque limits less
    the margin, friction ``f sign(Gamma')`` included, by hand) reaches the
    next grid point's set: the largest admissible deceleration ``U-`` is at
    most the one the profile asks for. The friction, which opposes the
    motion, helps braking: without it, by hand, the profile is too fast
    somewhere (the guard counted on it)."""
    from trajscale.guard import VelocityGuard

    robot = load_robot("ur5", dynamics={"friction": 6.0})
    path = Spline(
        np.linspace([0.0] * 6, [1.0, -0.8, 0.9, 0.6, -0.5, 1.2], 4), x_final=1.0
    )
    guard = VelocityGuard(robot, path, grid=100, margin=0.02)
    data, tau = robot.new_data(), robot.torque_limit * 0.98

    def excess(friction: float) -> float:
        worst = -np.inf
        for i in range(100):
            q, dq, ddq = path.evaluate(guard.xs[i])
            s = guard.s_max[i]
            a = pin.crba(robot.model, data, q)
            a = (np.triu(a) + np.triu(a, 1).T) @ dq
            rest = pin.rnea(robot.model, data, q, dq * math.sqrt(s), ddq * s)
            rest = rest + friction * np.sign(dq)
            lo = np.where(a > 0, -tau - rest, tau - rest) / a
            need = (guard.s_max[i + 1] - s) / (2.0 * guard._dx)
            worst = max(worst, lo.max() - need)
        return worst

    assert excess(6.0) <= 1e-9 * guard.s_max.max()
    assert excess(0.0) > 0.01


def test_talos_urdf_friction_makes_its_heavy_end_unreachable():
    """The TALOS arm's URDF has 1 N m of Coulomb friction a joint: moving into
    an end whose gravity the shoulder barely holds needs more than its limit
    (tests/test_guard.py holds the same path without the friction)."""
    from trajscale import InfeasibleError
    from trajscale.guard import VelocityGuard

    robot = load_robot("talos_arm")
    assert np.all(robot.friction == 1.0)
    waypoints = [
        [1.124, 0.38, -0.653, -0.239, -0.233, 0.089, -0.3],
        [0.913, 0.28, -1.014, -0.075, -0.234, 0.376, -0.325],
        [0.845, -1.464, -1.52, -0.234, -0.566, -0.136, -0.41],
        [1.853, 0.934, -0.734, -0.538, 0.055, 0.199, -0.453],
    ]
    with pytest.raises(InfeasibleError, match="at any speed"):
        VelocityGuard(robot, Spline(np.array(waypoints), x_final=1.0))


def test_the_momentum_observer_knows_the_friction_it_is_told():
    """A sliding joint of the XY robot: the observer told the Coulomb
    friction sees no residual; untold, the friction torque, -f sign(v)."""
    from trajscale.monitor import MomentumObserver

    told = load_robot(
        "prismatic_xy", limits={"damping": 0.0}, dynamics={"friction": 2.0}
    )
    untold = load_robot("prismatic_xy", limits={"damping": 0.0})
    plant = Plant(told, np.zeros(2), np.array([0.5, -0.3]))
    observers = [MomentumObserver(r, 1e-3, 50.0) for r in (told, untold)]
    for _ in range(150):
        for obs in observers:
            obs.update(plant.q, plant.q_dot, np.zeros(2))
        plant.advance(np.zeros(2), 1e-3)
    np.testing.assert_allclose(observers[0].estimate, 0.0, atol=1e-6)
    np.testing.assert_allclose(observers[1].estimate, [-2.0, 2.0], rtol=1e-3)
