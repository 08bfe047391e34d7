"""Default gains (trajscale.gains): accepted, tracking and robust on every arm.

Integration tests. On every arm of the registry, a seeded random joint spline
with a time-law ten times faster than its velocity limits allow: the default
gains pass the build-time check and the arm tracks the path and arrives; the
sampled loop stays stable with each joint's inertia ten times the model's
(checked with SciPy's matrix exponential, independently of the module's);
a user's too-weak gains are still refused, with the hint.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
import yaml

from trajscale import (
    ConfigError,
    InfeasibleError,
    Linear,
    MeasurementNoise,
    Spline,
    load_robot,
    simulate,
)
from trajscale._resources import configs_dir, robots_dir
from trajscale.bounds import BoundsEstimator
from trajscale.config import Config
from trajscale.control import bandwidth_gains, feedback_problem
from trajscale.gains import BANDWIDTH_PERIODS, NOISE_SHARE, default_gains
from trajscale.guard import VelocityGuard
from trajscale.plant import PlantMismatch

pytestmark = pytest.mark.integration

T = 1e-3
REGISTRY = sorted(
    yaml.safe_load((robots_dir() / "example_robot_data.yaml").read_text())
)


def _spline(robot, seed: int = 13) -> Spline:
    """Four waypoints in the middle 30 % of the joint ranges.

    Joints whose friction takes their whole torque stay still. A path that
    gravity forbids at any speed (the guard's pre-pass refuses it) is drawn
    again, in a range half as wide after ten, then around the zero
    posture (the Bravo 7's shoulder cannot hold its arm out level).
    """
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    middle, quarter = (lo + hi) / 2, lo + 0.25 * (hi - lo)
    for mid, width in ((middle, 0.15), (middle, 0.075), (quarter, 0.1)):
        half = width * (hi - lo)
        for _ in range(10):
            waypoints = rng.uniform(mid - half, mid + half, (4, robot.n))
            # A joint whose Coulomb friction takes its whole torque (TALOS's
            # gripper: 1 N m of each in its URDF) cannot move: held still.
            stuck = robot.friction >= robot.torque_limit
            waypoints[:, stuck] = mid[stuck]
            path = Spline(waypoints, x_final=1.0)
            try:
                VelocityGuard.cached(robot, path)
            except InfeasibleError:
                continue
            if _startable(robot, path):
                return path
    raise AssertionError(f"no feasible random spline for {robot.name}")


def _startable(robot, path, samples: int = 41) -> bool:
    """Whether the arm can start from rest anywhere along ``path``.

    With Coulomb friction a posture can be held (static friction helps) and
    yet not be left forward: gravity and the friction of the motion beyond
    a torque limit (TALOS's shoulder near its 22.32 N m). Such a path is
    reached only by braking into it; not what this test is about.
    """
    zero = np.zeros(robot.n)
    kbe = BoundsEstimator(robot, path, zero, zero)
    for x in np.linspace(0.0, path.x_final, samples):
        if not kbe.update(float(x), 0.0, path.evaluate(float(x))[0], zero).acc_max > 0:
            return False
    return True


def _fastest(robot, path) -> float:
    """Path speed the velocity limits allow everywhere [1/s] (an upper bound)."""
    xs = np.linspace(0.0, path.x_final, 200)
    slope = np.max([np.abs(path.evaluate(float(x))[1]) for x in xs], axis=0)
    return float(np.min(robot.velocity_limit / np.maximum(slope, 1e-12)))


def _loop_radius(h_model, h_true, damping, kp, kv) -> float:
    """Spectral radius of the held loop, discretised with SciPy's expm."""
    n = h_true.shape[0]
    h_inv = np.linalg.inv(h_true)
    a = np.zeros((3 * n, 3 * n))
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, n : 2 * n] = -h_inv * damping
    a[n : 2 * n, 2 * n :] = h_inv
    step = scipy.linalg.expm(a * T)
    gains = np.hstack([h_model * kp, h_model * kv])
    loop = step[: 2 * n, : 2 * n] - step[: 2 * n, 2 * n :] @ gains
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


@pytest.mark.slow
@pytest.mark.parametrize("name", REGISTRY)
def test_default_gains_hold_a_too_fast_spline_on_every_arm(name):
    robot = load_robot(name)
    path = _spline(robot)
    gains = default_gains(robot, path, T)
    assert len(gains.kp) == len(gains.kv) == robot.n
    assert np.all(gains.bandwidth >= BANDWIDTH_PERIODS / T * gains.scale - 1e-9)
    assert gains.spectral_radius < 1.0
    assert feedback_problem(robot, path, **gains.gains, period=T) is None
    # Ten times faster than the velocity limits allow: the filter scales it.
    rate = 10.0 * _fastest(robot, path) * path.x_final
    res = simulate(
        robot,
        path,
        Linear(rate, path.x_final),
        **gains.gains,
        duration=12.0 * path.x_final / rate + 1.0,
        guard=True,
    )
    m = res.metrics
    assert m["t_arrival"] is not None, f"{name} did not arrive"
    # The model's friction is a sign, the plant's a regularised one (soft
    # on a light joint: the xArm 7's wrist, 1 N m on 1.4e-4 kg m^2, 1.4e-2
    # rad where it reverses): arms with Coulomb friction in their URDF.
    limit = 2e-2 if np.any(robot.friction > 0.0) else 5e-3
    assert m["e_max"] < limit, f"{name}: path error {m['e_max']:.3g} rad"


@pytest.mark.slow
@pytest.mark.parametrize("name", REGISTRY)
def test_default_gains_stay_stable_with_ten_times_the_inertia(name):
    robot = load_robot(name)
    path = _spline(robot, seed=5)
    gains = default_gains(robot, path, T)
    kp, kv = np.asarray(gains.kp), np.asarray(gains.kv)
    data = robot.new_data()
    worst = 0.0
    for x in np.linspace(0.0, path.x_final, 9):
        h = pin.crba(robot.model, data, path.evaluate(float(x))[0])
        h = np.triu(h) + np.triu(h, 1).T
        # Every joint's rotor inertia 9 x its diagonal at once (the module
        # checks them one at a time), the whole arm 10 x, and half of it.
        for h_true in (h + 9.0 * np.diag(np.diag(h)), 10.0 * h, 0.5 * h):
            worst = max(worst, _loop_radius(h, h_true, robot.damping, kp, kv))
    assert worst < 1.0


def test_the_ur10_holds_its_path_with_ten_times_the_inertia_unmodelled():
    robot = load_robot("ur10")
    rng = np.random.default_rng(3)
    start = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])
    path = Spline(start + rng.uniform(-0.1, 0.1, (4, robot.n)), x_final=1.0)
    gains = default_gains(robot, path, T)
    h = pin.crba(robot.model, robot.new_data(), path.evaluate(0.0)[0])
    rate = 0.3 * _fastest(robot, path)  # within what the true arm can do
    res = simulate(
        robot,
        path,
        Linear(rate, 1.0),
        **gains.gains,
        duration=1.0 / rate + 1.0,
        mismatch=PlantMismatch(armature=9.0 * np.diag(h)),  # 10 x each joint
    )
    assert res.metrics["t_arrival"] is not None
    # Held (rad): 8.9e-2 with the disturbance estimate on, whose torque the
    # arm, ten times heavier everywhere, cannot always have (saturated in
    # 520 periods); 3.0e-2 with it off. Stable either way, and it settles.
    assert res.metrics["e_max"] < 0.1
    assert np.max(np.abs(res.q_dot[-1])) < 1e-3  # at rest: the loop settled


@pytest.mark.slow
def test_ur5_line_copied_to_the_ur10_runs_with_the_defaults():
    # The issue: ur5_line.yaml with urdf: ur10 was refused at bandwidth 50.
    data = yaml.safe_load((configs_dir() / "ur5_line.yaml").read_text())
    data["robot"]["urdf"] = "ur10"
    data["controller"] = {"period": T}
    data["path"]["q_start"] = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0]
    sc = Config.from_dict(data).build()
    assert all(sc.inertia_weighted)
    res = simulate(sc.robot, sc.path, sc.time_law, **sc.gains, duration=1.5)
    assert res.metrics["t_arrival"] is not None
    assert res.metrics["e_max"] < 1e-3
    data["controller"] = {"period": T, "bandwidth": 50}
    with pytest.raises(ConfigError, match="too weak.*wrist_3_joint") as info:
        Config.from_dict(data).build()
    assert info.value.key == "controller.bandwidth"
    assert "times higher" in info.value.hint


def test_a_users_weak_gains_are_still_refused_with_the_hint():
    robot = load_robot("ur10")
    path = _spline(robot)
    kp, kv = bandwidth_gains(robot.n, 50.0)
    problem = feedback_problem(robot, path, kp, kv, T, inertia_weighted=True)
    assert problem is not None and problem.kind == "weak"
    assert "times higher" in problem.hint


@pytest.mark.slow
def test_the_noise_caps_the_bandwidth_and_not_below_the_check():
    """With a torque-rate limit (the Franka profile) the declared noise caps
    the bandwidths; without one it does not (the state estimate filters the
    noise, and stiffness holds the path against unmodelled inertia)."""
    noise = MeasurementNoise(q=1e-3, q_dot=1e-2)
    free = load_robot("panda")
    path = _spline(free)
    assert np.array_equal(
        default_gains(free, path, T, noise=noise).bandwidth,
        default_gains(free, path, T).bandwidth,
    )
    robot = load_robot("panda", limits={"profile": "franka"})
    quiet = default_gains(robot, path, T)
    noisy = default_gains(robot, path, T, noise=noise)
    assert np.all(noisy.bandwidth <= quiet.bandwidth + 1e-9)
    assert np.any(noisy.bandwidth < quiet.bandwidth - 1.0)
    assert feedback_problem(robot, path, **noisy.gains, period=T) is None
    # The noise's torque share, as the module bounds it, at most its cap.
    data = robot.new_data()
    spread = np.zeros(robot.n)
    for x in np.linspace(0.0, path.x_final, 65):
        h = pin.crba(robot.model, data, path.evaluate(float(x))[0])
        h = np.triu(h) + np.triu(h, 1).T
        spread = np.maximum(spread, np.abs(h).sum(axis=1) / robot.torque_limit)
    kp, kv = np.asarray(noisy.kp), np.asarray(noisy.kv)
    assert np.max(spread * (kp * noise.q + kv * noise.q_dot)) <= NOISE_SHARE + 1e-6


@pytest.mark.slow
def test_a_long_period_scales_the_bandwidths_until_stable_or_says_so():
    robot = load_robot("xarm7")
    path = _spline(robot)
    slow = default_gains(robot, path, 1e-2)  # 100 Hz
    assert 0.0 < slow.scale < 1.0 and slow.spectral_radius < 1.0
    assert feedback_problem(robot, path, **slow.gains, period=1e-2) is None
    unscaled = {
        "kp": np.asarray(slow.kp) / slow.scale**2,
        "kv": np.asarray(slow.kv) / slow.scale,
    }
    problem = feedback_problem(
        robot, path, **unscaled, period=1e-2, inertia_weighted=True
    )
    assert problem is None or problem.kind == "unstable"
    # Where no stable gains hold the path, the build names the period.
    data = yaml.safe_load((configs_dir() / "double_pendulum.yaml").read_text())
    data["controller"] = {"period": 4e-2}  # 25 Hz
    with pytest.raises(ConfigError, match="with the default gains") as info:
        Config.from_dict(data).build()
    assert info.value.key == "controller.period"
