"""Robot loading: every named robot loads and is the robot it claims.

The entries are read from the data (``robots/*.urdf``,
``robots/example_robot_data.yaml`` and ``robots/limit_profiles.yaml``), so a
new robot is tested by adding it, and must then be added to
:data:`PUBLISHED`: what its maker publishes, against which it is checked.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
import yaml

from trajscale import RobotModelError, available_robots, load_robot
from trajscale._resources import robots_dir

BUILT_IN = sorted(p.stem for p in robots_dir().glob("*.urdf"))
REGISTRY = sorted(
    yaml.safe_load((robots_dir() / "example_robot_data.yaml").read_text())
) + sorted(yaml.safe_load((robots_dir() / "installed_packages.yaml").read_text()))
PROFILES = yaml.safe_load((robots_dir() / "limit_profiles.yaml").read_text())
PI = math.pi
DEG = PI / 180.0


def _ur(d1, a2, a3, d4, d5, d6):
    """The tool0 of a UR at q = 0 from its DH parameters: (radius, height).

    UR's DH frames: at q = 0 the arm is stretched along x, so tool0 is at
    ``(a2 + a3, -(d4 + d6), d1 - d5)`` in a base frame the URDF may turn
    about z; the distance from the z axis and the height do not turn.
    """
    return math.hypot(a2 + a3, d4 + d6), d1 - d5


#: The published figures: model name, moving joints, limits (torque [N m],
#: velocity [rad/s], position [rad]) and where the tool frame is at q = 0
#: (distance from the base's z axis and height [m]), with their sources.
PUBLISHED = {
    # Franka Control Interface documentation (limits; Craig's DH parameters:
    # a = 0.0825, -0.0825, 0.088, d = 0.333, 0.316, 0.384, flange 0.107,
    # and the hand's TCP 0.1034 m beyond the flange).
    "panda": {
        "model": "panda",
        "joints": 7,
        "torque": [87] * 4 + [12] * 3,
        "velocity": [2.175] * 4 + [2.61] * 3,
        "lower": [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        "upper": [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        "tool": (0.088, 0.333 + 0.316 + 0.384 - 0.107 - 0.1034),
    },
    # Franka Research 3, FCI documentation ("Robot and interface
    # specifications": joint limits; the kinematics are the Panda's, the
    # tool frame fr3_link7 0.107 m before the flange).
    "fr3": {
        "model": "fr3",
        "joints": 7,
        "torque": [87] * 4 + [12] * 3,
        "velocity": [2.62] * 4 + [5.26, 4.18, 5.26],
        "lower": [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159],
        "upper": [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159],
        "tool": (0.088, 0.333 + 0.316 + 0.384),
    },
    # User manuals of the CB3 arms (speeds) and UR's "max. joint torques"
    # and DH-parameter articles; the elbow's +-180 deg as in UR's ROS
    # description (the arm cannot turn it further).
    "ur3": {
        "model": "ur3",
        "joints": 6,
        "torque": [56, 56, 28, 12, 12, 12],
        "velocity": [PI] * 3 + [2 * PI] * 3,
        "lower": [-2 * PI, -2 * PI, -PI, -2 * PI, -2 * PI, -2 * PI],
        "upper": [2 * PI, 2 * PI, PI, 2 * PI, 2 * PI, 2 * PI],
        "tool": _ur(0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
    },
    "ur5": {
        "model": "ur5",
        "joints": 6,
        "torque": [150, 150, 150, 28, 28, 28],
        "velocity": [PI] * 6,
        "lower": [-2 * PI, -2 * PI, -PI, -2 * PI, -2 * PI, -2 * PI],
        "upper": [2 * PI, 2 * PI, PI, 2 * PI, 2 * PI, 2 * PI],
        "tool": _ur(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    },
    "ur5_limited": {
        "model": "ur5",
        "joints": 6,
        "torque": [150, 150, 150, 28, 28, 28],
        "velocity": [PI] * 6,
        "lower": [-PI] * 6,
        "upper": [PI] * 6,
        "tool": _ur(0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823),
    },
    "ur10": {
        "model": "ur10",
        "joints": 6,
        "torque": [330, 330, 150, 56, 56, 56],
        "velocity": [2 * PI / 3] * 2 + [PI] * 4,
        "lower": [-2 * PI, -2 * PI, -PI, -2 * PI, -2 * PI, -2 * PI],
        "upper": [2 * PI, 2 * PI, PI, 2 * PI, 2 * PI, 2 * PI],
        "tool": _ur(0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
    },
    # UFACTORY's xArm 7 user manual (180 deg/s; joint ranges) and its
    # published kinematics (xarm_ros: joint origins 0.267, 0.293, 0.0525,
    # 0.0775, 0.3425, 0.076, 0.097 m). No torque limits are published.
    "xarm7": {
        "model": "UF_ROBOT",
        "joints": 7,
        "velocity": [PI] * 7,
        "lower": [-2 * PI, -118 * DEG, -2 * PI, -11 * DEG, -2 * PI, -97 * DEG, -2 * PI],
        "upper": [2 * PI, 120 * DEG, 2 * PI, 225 * DEG, 2 * PI, PI, 2 * PI],
        "tool": (0.0525 + 0.0775 + 0.076, 0.267 + 0.293 - 0.3425 - 0.097),
    },
    # Unitree's Z1 specification: joint ranges; its developer guide's joint
    # coordinates (J6 0.0128 m behind the base axis, J4 0.057 m above J2).
    "z1": {
        "model": "z1_description",
        "joints": 6,
        "lower": [-150 * DEG, 0.0, -165 * DEG, -87 * DEG, -77 * DEG, -160 * DEG],
        "upper": [150 * DEG, 170 * DEG, 0.0, 87 * DEG, 77 * DEG, 160 * DEG],
    },
    # Kinova's Jaco 2 DH parameters for the spherical-wrist 6-joint arm
    # (D1 0.2755, D2 0.41, D3 0.2073, D6 0.16, e2 0.0098 m): the URDF's zero
    # posture is the DH one, folded. Its limits are not checked (the URDF's).
    "kinova": {
        "model": "kinova",
        "joints": 6,
        "tool": (0.0098, 0.2755 - 0.41 + 0.2073 - 0.16),
    },
    # Feetech's STS3215 (12 V): 30 kg cm stall torque. Otherwise load-tested
    # only: no kinematic parameters are published beside the CAD.
    "so100": {"model": "so_arm100", "joints": 6, "torque": [30 * 0.0980665] * 6},
    "so101": {"model": "so101_new_calib", "joints": 5, "torque": [30 * 0.0980665] * 5},
    # Load-tested only: the continuous joints' limits are the registry's.
    "bravo7": {"model": "bravo7_no_ee", "joints": 6, "torque": [9.0] * 6},
    # Load-tested only (the URDF's limits).
    "talos_arm": {"model": "talos", "joints": 7},
    # Rethink's SDK hardware specification: the bend joints' and S0's ranges
    # (S0 +-97.494 deg, S1 -123 to 60, E1 -2.864 to 150, W1 -90 to 120); the
    # twist joints E0, W0, W2 and the limits are the URDF's.
    "baxter_left": {
        "model": "baxter",
        "joints": 7,
        "lower": [-1.7016, -2.147, -3.0542, -0.05, -3.059, -1.5707, -3.059],
        "upper": [1.7016, 1.047, 3.0542, 2.618, 3.059, 2.094, 3.059],
    },
    "baxter_right": {
        "model": "baxter",
        "joints": 7,
        "lower": [-1.7016, -2.147, -3.0542, -0.05, -3.059, -1.5707, -3.059],
        "upper": [1.7016, 1.047, 3.0542, 2.618, 3.059, 2.094, 3.059],
    },
    # No maker: the registry's own limits for a URDF that has none.
    "double_pendulum": {
        "model": "2dof_planar",
        "joints": 2,
        "torque": [5.0, 5.0],
        "velocity": [6.0, 6.0],
    },
    # The paper's Section IV robot (15 N, 0.65 m/s; +-1 m holds its ellipse).
    "prismatic_xy": {
        "model": "prismatic_xy",
        "joints": 2,
        "torque": [15.0, 15.0],
        "velocity": [0.65, 0.65],
        "lower": [-1.0, -1.0],
        "upper": [1.0, 1.0],
        "tool": (0.0, 0.1),
    },
}


@pytest.mark.parametrize("name", BUILT_IN + REGISTRY)
def test_every_known_robot_loads_with_usable_limits(name):
    robot = load_robot(name)
    assert name in available_robots()
    assert robot.n >= 1 and robot.model.nq == robot.model.nv == robot.n
    for arr in (robot.torque_limit, robot.velocity_limit):
        assert arr.shape == (robot.n,) and np.all(np.isfinite(arr) & (arr > 0))
    assert np.all(robot.position_lower <= robot.position_upper)
    assert np.all(robot.damping >= 0)
    robot.frame_id()  # the default end-effector frame exists


@pytest.mark.parametrize("name", BUILT_IN + REGISTRY)
def test_every_known_robot_is_the_robot_it_claims(name):
    assert name in PUBLISHED, f"add the published figures of '{name}' to PUBLISHED"
    facts = PUBLISHED[name]
    robot = load_robot(name)
    assert robot.model.name == facts["model"]
    assert robot.n == facts["joints"]
    for key, attr, tol in (
        ("torque", "torque_limit", 0.0),
        ("velocity", "velocity_limit", 0.0),
        # URDFs give the published degrees to 1e-3 rad or better.
        ("lower", "position_lower", 5e-4),
        ("upper", "position_upper", 5e-4),
    ):
        if key in facts:
            value = getattr(robot, attr)
            np.testing.assert_allclose(value, facts[key], rtol=1e-6, atol=tol)
    if "tool" in facts:
        data = robot.new_data()
        pin.framesForwardKinematics(robot.model, data, np.zeros(robot.n))
        x, y, z = data.oMf[robot.frame_id()].translation
        if name == "panda":  # the flange, before the hand
            x, y, z = data.oMf[robot.frame_id("panda_link8")].translation
            z -= 0.1034
        np.testing.assert_allclose((math.hypot(x, y), z), facts["tool"], atol=1e-6)


def test_z1_joints_are_where_unitree_puts_them():
    robot = load_robot("z1")
    data = robot.new_data()
    pin.forwardKinematics(robot.model, data, np.zeros(robot.n))
    xz = np.array([data.oMi[j].translation[[0, 2]] for j in range(1, 7)])
    np.testing.assert_allclose(
        xz[:, 0], [0, 0, -0.35, -0.132, -0.06, -0.0128], atol=3e-3
    )
    np.testing.assert_allclose(xz[3:, 1] - xz[1, 1], 0.057, atol=1e-9)


def test_example_robot_data_ur3_entry_is_the_ur5_and_ours_is_not():
    """The bug the registry's ``loader`` works around, as installed."""
    from example_robot_data import robots_loader

    assert robots_loader.ROBOTS["ur3"].urdf_filename != "ur3_robot.urdf"
    robot = load_robot("ur3")
    assert robot.urdf_path.name == "ur3_robot.urdf" and robot.model.name == "ur3"
    assert load_robot("ur5").model.name == "ur5"


def test_a_registry_entry_that_loads_another_robot_is_refused(monkeypatch):
    import trajscale.robot as robot_module

    registry = dict(robot_module._erd_registry())
    registry["ur3"] = {**registry["ur3"], "loader": "UR5Loader"}
    monkeypatch.setattr(robot_module, "_erd_registry", lambda: registry)
    with pytest.raises(RobotModelError, match="model is 'ur5', not the 'ur3'"):
        load_robot("ur3")


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_every_limit_profile_is_as_published(name):
    published = {  # FCI documentation: joint-space limits
        "franka": {
            "velocity_limit": [2.175] * 4 + [2.61] * 3,
            "acceleration_limit": [15, 7.5, 10, 12.5, 15, 20, 20],
            "jerk_limit": [7500, 3750, 5000, 6250, 7500, 10000, 10000],
            "torque_limit": [87] * 4 + [12] * 3,
            "torque_rate_limit": [1000] * 7,
        },
        "fr3": {
            "velocity_limit": [2.62] * 4 + [5.26, 4.18, 5.26],
            "acceleration_limit": [10] * 7,
            "jerk_limit": [5000] * 7,
            "torque_limit": [87] * 4 + [12] * 3,
            "torque_rate_limit": [1000] * 7,
        },
    }
    assert name in published, f"add the published figures of profile '{name}'"
    robot = load_robot(PROFILES[name]["robot"], limits={"profile": name})
    assert robot.n == PROFILES[name]["joints"]
    for attr, values in published[name].items():
        np.testing.assert_allclose(getattr(robot, attr), values, rtol=1e-12)


def test_prismatic_xy_is_the_paper_robot():
    robot = load_robot("prismatic_xy")
    import pinocchio as pin

    h = pin.crba(robot.model, robot.new_data(), np.zeros(2))
    np.testing.assert_allclose(h, np.diag([23.90 + 3.88, 3.88]))
    np.testing.assert_allclose(robot.damping, [1.5e-3, 2.8e-3])
    np.testing.assert_allclose(robot.torque_limit, [15, 15])
    np.testing.assert_allclose(robot.velocity_limit, [0.65, 0.65])
    g = pin.rnea(robot.model, robot.new_data(), np.zeros(2), np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(g, 0.0)  # horizontal plane: no gravity term
    assert robot.units() == ("m", "m/s", "N")


def test_panda_fingers_are_locked_and_limits_overridable():
    robot = load_robot(
        "panda", limits={"torque_limit": 10.0, "velocity_limit": [1] * 7}
    )
    assert robot.n == 7 and "panda_finger_joint1" not in robot.joint_names
    np.testing.assert_allclose(robot.torque_limit, 10.0)
    np.testing.assert_allclose(robot.velocity_limit, 1.0)
    np.testing.assert_allclose(robot.model.effortLimit, 10.0)


def test_urdf_file_by_path(tmp_path):
    src = (robots_dir() / "prismatic_xy.urdf").read_text()
    f = tmp_path / "copy.urdf"
    f.write_text(src)
    assert load_robot(f).n == 2
    assert load_robot("copy.urdf", base_dir=tmp_path).name == "copy"


@pytest.mark.parametrize(
    "spec, match",
    [
        ("pnda", "unknown robot 'pnda'.*did you mean panda"),
        ("missing/robot.urdf", "does not exist"),
        ("anymal", "not a fixed-base"),
    ],
)
def test_bad_robot_names(spec, match):
    with pytest.raises(RobotModelError, match=match):
        load_robot(spec)


def test_malformed_and_invalid_urdf(tmp_path):
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="x"><link name="a"/>')
    with pytest.raises(RobotModelError, match="not a readable URDF"):
        load_robot(broken)
    invalid = tmp_path / "invalid.urdf"
    invalid.write_text(
        '<robot name="x"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        "</joint></robot>"
    )
    with pytest.raises(RobotModelError, match="not a valid URDF.*limit"):
        load_robot(invalid)


def test_missing_limits_say_which_key_to_set(tmp_path):
    src = (
        (robots_dir() / "prismatic_xy.urdf")
        .read_text()
        .replace('effort="15.0"', 'effort="0"')
    )
    f = tmp_path / "nolimit.urdf"
    f.write_text(src)
    with pytest.raises(
        RobotModelError, match=r"torque limit.*robot\.limits\.torque_limit"
    ):
        load_robot(f)
    assert load_robot(f, limits={"torque_limit": 15}).torque_limit.tolist() == [15, 15]


def test_bad_overrides():
    with pytest.raises(RobotModelError, match="did you mean 'torque_limit'"):
        load_robot("prismatic_xy", limits={"torque_limits": 1.0})
    with pytest.raises(RobotModelError, match="list of 2 numbers"):
        load_robot("prismatic_xy", limits={"torque_limit": [1, 2, 3]})
    with pytest.raises(RobotModelError, match="no joint 'nope'"):
        load_robot("prismatic_xy", locked_joints={"nope": 0.0})
    with pytest.raises(RobotModelError, match="no frame 'tol'.*tool"):
        load_robot("prismatic_xy", end_effector="tol")
