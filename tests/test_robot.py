"""Robot loading: every registry entry and built-in URDF loads; errors say why.

The entries are read from the data (``robots/*.urdf`` and
``robots/example_robot_data.yaml``), so a new robot is tested by adding it.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from trajscale import RobotModelError, available_robots, load_robot
from trajscale._resources import robots_dir

BUILT_IN = sorted(p.stem for p in robots_dir().glob("*.urdf"))
REGISTRY = sorted(
    yaml.safe_load((robots_dir() / "example_robot_data.yaml").read_text())
)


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
