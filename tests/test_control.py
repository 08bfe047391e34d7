"""The controller's gains: bandwidth form, and the build-time feedback check.

Unit and integration tests. The inertia-weighted form gives every joint the
closed loop of the scalar sampled system, whatever its inertia (against a
closed-loop simulation of the arm); the check's verdicts (unstable, too
weak) are those of the simulated loop on both sides of its threshold; and
the bandwidth gains of the catalogue hold the path within 2 x the hand-tuned
gains they replaced.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
import yaml

from trajscale import (
    ComputedTorque,
    ConfigError,
    Plant,
    load_config,
    load_robot,
    simulate,
)
from trajscale._resources import configs_dir
from trajscale.config import Config
from trajscale.control import (
    DEFAULT_BANDWIDTH,
    bandwidth_gains,
    feedback_problem,
)
from trajscale.gains import default_gains

T = 1e-3


def _data(name: str) -> dict:
    return yaml.safe_load((configs_dir() / f"{name}.yaml").read_text())


def _config(name: str, **controller) -> Config:
    data = _data(name)
    data["controller"] = {"period": T, **controller}
    return Config.from_dict(data, source=str(configs_dir() / f"{name}.yaml"))


def _scalar_response(kp: float, kv: float, steps: int) -> np.ndarray:
    """``e_k / e_0`` of ``eddot = -kp e_k - kv edot_k``, held over each period."""
    a = np.array([[1 - T * T * kp / 2, T - T * T * kv / 2], [-T * kp, 1 - T * kv]])
    z, out = np.array([1.0, 0.0]), []
    for _ in range(steps):
        out.append(z[0])
        z = a @ z
    return np.array(out)


def _hold_response(robot, q_d, kp, kv, weighted: bool, steps: int = 150):
    """Each joint's error, relative to its first, holding ``q_d``.

    The closed loop of :class:`ComputedTorque` around the plant, from an
    error of about 1e-4.
    """
    e0 = 1e-4 * np.resize([1.0, -2.0, 1.5, 3.0, -1.0, 2.0, -1.5], robot.n)
    ct = ComputedTorque(robot, kp, kv, inertia_weighted=weighted)
    plant = Plant(robot, q_d - e0, max_step=1e-4, velocity_saturation=False)
    zero, out = np.zeros(robot.n), []
    for _ in range(steps):
        out.append((q_d - plant.q) / e0)
        plant.advance(ct.torque(q_d, zero, zero, plant.q, plant.q_dot), T)
    return np.array(out)


def test_bandwidth_gives_every_joint_the_same_closed_loop():
    """UR5 without gravity or friction: each joint's error is the scalar loop's.

    With the paper's joint torques (the same kp, kv) it is not: each joint
    then has its own inertia's dynamics.
    """
    robot = load_robot("ur5")
    model = robot.model.copy()
    model.gravity = pin.Motion.Zero()
    robot = dataclasses.replace(robot, model=model)
    kp, kv = bandwidth_gains(6, 50.0, 1.0)
    q_d = np.array([0.3, -1.2, 1.4, -1.0, -1.5, 0.5])
    weighted = _hold_response(robot, q_d, kp, kv, True)
    expected = _scalar_response(kp[0], kv[0], weighted.shape[0])
    np.testing.assert_allclose(weighted, expected[:, None] * np.ones(6), atol=2e-3)
    plain = _hold_response(robot, q_d, 100.0, 20.0, False)
    spread = np.ptp(plain, axis=1).max()  # the joints' relative errors apart
    assert spread > 0.1 > 25 * np.ptp(weighted, axis=1).max()


@pytest.mark.slow
def test_the_check_says_the_loop_is_unstable_where_the_simulation_diverges(tmp_path):
    """The paper's form on the Panda spline: with kv above the check's
    threshold the arm held at the worst posture diverges, below it does not;
    the config names the joints of the light mode (joints 1 and 3 aligned)."""
    sc = _config("panda_spline").build()
    kp = np.array([300, 300, 300, 300, 40, 40, 15.0])
    kv = np.array([20, 20, 20, 20, 3, 3, 1.0])  # the catalogue's gains before

    def problem(f: float):
        return feedback_problem(sc.robot, sc.path, kp, f * kv, T)

    lo, hi = 1.0, 4.0
    assert problem(lo) is None and problem(hi).kind == "unstable"
    for _ in range(10):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if problem(mid) else (mid, hi)
    q_d = sc.path.evaluate(problem(hi).x)[0]
    below = _hold_response(sc.robot, q_d, kp, 0.9 * lo * kv, False, 300)
    above = _hold_response(sc.robot, q_d, kp, 1.1 * hi * kv, False, 300)
    assert np.abs(below[-50:]).max() < 2.0 and np.abs(above[-50:]).max() > 1e3
    data = _data("panda_spline")
    data["controller"] = {"kp": kp.tolist(), "kv": (1.1 * hi * kv).tolist()}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="unstable") as info:
        load_config(tmp_path / "c.yaml").build()
    err = info.value
    assert err.key == "controller.kv" and err.line
    assert "panda_joint1, panda_joint3" in err.message and "times lower" in err.hint


@pytest.mark.slow
def test_too_weak_gains_are_refused_as_the_arm_loses_its_path():
    """The issue's case (kp around 0.002): refused; simulated, the path is lost.

    Gains just strong enough by the check hold it within the tolerance.
    """
    cfg = _config("ur5_line", kp=0.002, kv=0.002)
    with pytest.raises(ConfigError, match="too weak to hold the path") as info:
        cfg.build()
    err = info.value
    assert err.key == "controller.kp" and "at least" in err.hint
    # The shoulder pan's 1 % of 150 N m against kp = 0.002 N m/rad.
    assert "moves shoulder_pan_joint 750 rad off it" in err.message
    sc = _config("ur5_line").build()
    weak = simulate(sc.robot, sc.path, sc.time_law, kp=0.002, kv=0.002, duration=1.5)
    assert weak.metrics["e_max"] > 0.05
    need = float(err.hint.split("at least ")[1].split(",")[0])
    enough = _config("ur5_line", kp=1.01 * need, kv=2 * math.sqrt(need))
    assert (
        feedback_problem(
            enough.build().robot, sc.path, 1.01 * need, 2 * math.sqrt(need), T
        )
        is None
    )


@pytest.mark.slow
def test_a_weak_bandwidth_is_refused_with_the_one_that_would_do():
    with pytest.raises(ConfigError, match="too weak") as info:
        _config("panda_line", bandwidth=2.0).build()
    assert info.value.key == "controller.bandwidth"
    assert "bandwidth at least" in info.value.hint
    with pytest.raises(ConfigError, match="unstable") as info:
        _config("panda_line", bandwidth=3000.0).build()
    assert info.value.key == "controller.bandwidth"


#: The per-joint gains the catalogue configs had before the bandwidth form.
HAND_TUNED = {
    "double_pendulum": ([20, 10], [1.0, 0.5]),
    "ur5_line": ([800, 800, 600, 150, 150, 30], [40, 40, 30, 8, 8, 1.5]),
}


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("name", sorted(HAND_TUNED))
def test_the_default_bandwidth_is_within_twice_the_hand_tuned_path_error(name):
    cfg = Config.from_dict(_data(name))
    assert "kp" not in cfg.controller.model_fields_set  # no hand-tuned number
    sc = cfg.build()
    assert all(sc.inertia_weighted)
    kp, kv = HAND_TUNED[name]
    common = dict(duration=1.0, guard=True)  # the motion and its stop: e_max
    hand = simulate(sc.robot, sc.path, sc.time_law, kp=kp, kv=kv, **common)
    band = simulate(sc.robot, sc.path, sc.time_law, **sc.gains, **common)
    assert band.metrics["e_max"] <= 2.0 * hand.metrics["e_max"]


@pytest.mark.slow
def test_gains_in_a_config_resolve_per_robot():
    # No gains at all: the default gains of the robot along the path, weighted.
    sc = _config("double_pendulum").build()
    assert sc.inertia_weighted == (True, True)
    chosen = default_gains(
        sc.robot, sc.path, T, noise=_config("double_pendulum").simulation.noise
    )
    assert sc.kp == pytest.approx(chosen.kp)
    assert sc.kv == pytest.approx(chosen.kv)
    # A damping alone: the bandwidth's default with it.
    sc = _config("double_pendulum", damping=2.0).build()
    assert sc.kp == pytest.approx([DEFAULT_BANDWIDTH**2] * 2)
    assert sc.kv == pytest.approx([2 * 2.0 * DEFAULT_BANDWIDTH] * 2)
    # Two arms: one with gains of its own in the paper's form.
    data = _data("two_pandas")
    data["robots"][1]["kp"] = [300, 300, 300, 300, 40, 40, 15]
    data["robots"][1]["kv"] = [20, 20, 20, 20, 3, 3, 1]
    sc = Config.from_dict(data).build()
    assert sc.inertia_weighted == (True,) * 7 + (False,) * 7
    assert sc.kp[7:] == (300, 300, 300, 300, 40, 40, 15)
    assert sc.kp[0] == pytest.approx(
        default_gains(
            sc.robot, sc.path, T, noise=Config.from_dict(data).simulation.noise
        ).kp[0]
    )
    data["robots"][1]["kv"] = 20.0  # kv T / H = 4 on the light wrist
    with pytest.raises(ConfigError, match="unstable.*right/panda_joint7") as info:
        Config.from_dict(data).build()
    assert info.value.key == "robots[1].kv"
    with pytest.raises(ConfigError, match="either kp and kv or a bandwidth") as info:
        _config("double_pendulum", kp=20, bandwidth=30)
    assert info.value.key == "controller.bandwidth"
    with pytest.raises(ConfigError, match="missing") as info:
        _config("double_pendulum", kp=20).build()
    assert info.value.key == "controller.kv"
