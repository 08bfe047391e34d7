"""Several robots on one path parameter: joined models, shared bounds."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from trajscale import BoundsEstimator, load_robot
from trajscale.path import Ellipse, Segment, Stacked
from trajscale.robot import combine_robots


@pytest.fixture(scope="module")
def pair():
    a, b = load_robot("prismatic_xy"), load_robot("panda")
    bases = [pin.SE3(np.eye(3), np.array([0.0, 1.0, 0.0])), pin.SE3.Identity()]
    return a, b, combine_robots([a, b], ["xy", "arm"], bases)


def test_joined_model_is_block_diagonal_and_keeps_the_limits(pair):
    a, b, joined = pair
    assert joined.n == 9 and joined.joint_names[0] == "xy/joint_x"
    q = np.r_[0.2, -0.1, 0.3, -0.5, 0.1, -2.0, 0.2, 1.7, 0.4]
    h = pin.crba(joined.model, joined.new_data(), q)
    np.testing.assert_allclose(h[:2, 2:], 0.0, atol=1e-12)
    np.testing.assert_allclose(h[:2, :2], pin.crba(a.model, a.new_data(), q[:2]))
    np.testing.assert_allclose(h[2:, 2:], pin.crba(b.model, b.new_data(), q[2:]))
    np.testing.assert_array_equal(
        joined.torque_limit, np.r_[a.torque_limit, b.torque_limit]
    )
    assert joined.tool_frames == ["xy/tool", "arm/panda_hand_tcp"]
    data = joined.new_data()
    pin.framesForwardKinematics(joined.model, data, q)
    p = data.oMf[joined.frame_id("xy/tool")].translation
    np.testing.assert_allclose(p, [0.2, 1.0 - 0.1, 0.1])  # moved by its base


def test_shared_bounds_are_the_intersection_of_each_robots(pair):
    a, b, joined = pair
    pa = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])
    pb = Segment(
        [0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8],
        [0.8, 0.3, -0.5, -1.4, 0.6, 2.2, -0.3],
        x_final=2 * np.pi,
    )
    both = BoundsEstimator(joined, Stacked([pa, pb]), 100.0, 10.0)
    one = BoundsEstimator(a, pa, 100.0, 10.0)
    two = BoundsEstimator(b, pb, 100.0, 10.0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, xd = rng.uniform(0, 2 * np.pi), rng.uniform(0, 1)
        qa = pa.evaluate(x)[0] + rng.normal(0, 1e-3, 2)
        qb = pb.evaluate(x)[0] + rng.normal(0, 1e-3, 7)
        va, vb = rng.normal(0, 0.1, 2), rng.normal(0, 0.1, 7)
        bab = both.update(x, xd, np.r_[qa, qb], np.r_[va, vb])
        ba, bb = one.update(x, xd, qa, va), two.update(x, xd, qb, vb)
        assert bab.acc_max == pytest.approx(min(ba.acc_max, bb.acc_max), rel=1e-12)
        assert bab.acc_min == pytest.approx(max(ba.acc_min, bb.acc_min), rel=1e-12)
        assert bab.vel_max == pytest.approx(min(ba.vel_max, bb.vel_max), rel=1e-12)


def test_stacked_paths_must_share_their_parameter_range():
    from trajscale import PathError

    with pytest.raises(PathError, match="same x_final"):
        Stacked([Segment([0.0], [1.0]), Segment([0.0], [1.0], x_final=2.0)])
