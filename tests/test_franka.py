"""Integration tests of the Franka client against franka-sim (marked ``franka``).

Each test that needs the robot starts its own franka-sim on 127.0.0.1:1337
with both ``--enforce-*`` flags (tests/franka_server.py: the FR3 at its home
posture q = [0, 0, 0, -1.57, 0, 1.57, 0.785], the reflexes of the real
controller armed) and stops it, port 1337 freed, whatever happens. Each run
is real time: a second or two. Select them with ``-m franka``.

Besides configs/fr3_line.yaml (the issue's case), two variants of it start
on franka-sim's home posture, the flange moving along y from where the home
posture holds it, with a model whose Coulomb friction is zero and soft
gains (bandwidth 10 rad/s, a 500 N m/s torque-rate plan): the *slow* line
(6 cm at 5 cm/s) that the stall and the killed server interrupt, and the
*fast* one (30 cm at 10 m/s) whose unscaled reference the robot aborts.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import pytest
import yaml

from trajscale._packaged import packaged_model
from trajscale.cli import main
from trajscale.config import load_config
from trajscale.scaling import run_config

sys.path.insert(0, str(Path(__file__).parent))
from franka_server import FrankaSim, server_python  # noqa: E402

_WHEELS = (
    sys.version_info[:2] in ((3, 10), (3, 11), (3, 12))
    and sys.platform == "linux"
    and platform.machine() == "x86_64"
)
if not _WHEELS:  # pragma: no cover - the extra installs no pylibfranka here
    pytest.importorskip(
        "pylibfranka", reason="pylibfranka has no wheel for this Python"
    )
import pylibfranka  # noqa: E402, F401 - the franka extra installs it where it can

from trajscale.clients import FrankaClient, run_on_robot  # noqa: E402

pytestmark = [pytest.mark.franka, pytest.mark.integration]

ROOT = Path(__file__).resolve().parents[1]
FR3_LINE = ROOT / "configs" / "fr3_line.yaml"
HOME = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]  # franka-sim's, [rad]
#: libfranka's names of the reflexes a torque command can trip.
REFLEXES = {
    "controller_torque_discontinuity",
    "tau_J_range_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "joint_position_limits_violation",
    "self_collision_avoidance_violation",
    "communication_constraints_violation",
}


#: libfranka's position-dependent velocity limits of the FR3, per joint:
#: (max velocity [rad/s], velocity offset [rad/s], deceleration [rad/s^2])
#: (franka_description's fr3 <position_based_velocity_limits>, as franka-sim
#: enforces them with a 0.1 rad/s allowance on the measured velocity).
FR3_ENVELOPE = [
    (2.62, 0.30, 6.0), (2.62, 0.20, 2.585), (2.62, 0.20, 3.5), (2.62, 0.30, 4.0),
    (5.26, 0.35, 17.0), (4.18, 0.35, 5.5), (5.26, 0.35, 17.0),
]  # fmt: skip


@pytest.fixture(scope="module")
def fr3_line_simulated():
    cfg = load_config(FR3_LINE)
    return run_config(cfg, cfg.build())


@pytest.fixture
def franka_sim():
    python = server_python()
    if python is None:
        pytest.fail(
            "no franka-sim to run, and none could be installed: set "
            "FRANKA_SIM_PYTHON to a Python with franka-sim installed (pip install "
            "franka-sim, in a virtual environment of its own: it pins MuJoCo 3.2)"
        )
    server = FrankaSim(python, packaged_model("fr3"))
    server.start()
    try:
        yield server
    finally:
        server.stop()


def _flange_at_home() -> list[float]:
    """Where the home posture holds the flange (fr3_link7) [m], world frame."""
    import numpy as np
    import pinocchio as pin

    from trajscale import load_robot

    robot = load_robot("fr3", limits={"profile": "fr3"})
    data = robot.new_data()
    pin.framesForwardKinematics(robot.model, data, np.array(HOME))
    return data.oMf[robot.frame_id("fr3_link7")].translation.tolist()


def _home_line(tmp_path: Path, name: str, length: float, v_max: float, a_max: float):
    """A variant of fr3_line from the home posture (see the module docstring)."""
    data = yaml.safe_load(FR3_LINE.read_text())
    home = _flange_at_home()
    data["name"] = name
    data["robot"]["limits"]["torque_rate"] = 500.0
    data["robot"]["dynamics"] = {"friction": 0.0}
    data["path"].update(
        q_start=HOME,
        start=home,
        end=[home[0], home[1] + length, home[2]],
        samples=20,
    )
    data["time_law"].update(x_final=length, v_max=v_max, a_max=a_max)
    data["controller"]["bandwidth"] = 10.0
    data["simulation"]["duration"] = 2.0
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def slow_line(tmp_path_factory):
    path = _home_line(tmp_path_factory.mktemp("fr3"), "fr3_slow", 0.06, 0.05, 0.5)
    cfg = load_config(path)
    return path, cfg, cfg.build()


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_fr3_is_franky_sims_mjcf_with_the_fcis_limits():
    from trajscale import load_robot

    robot = load_robot("fr3", limits={"profile": "fr3"})
    assert robot.n == 7 and robot.source == "franky-sim:assets/fr3.xml"
    assert robot.armature.tolist() == [0.195] * 4 + [0.074] * 3
    assert robot.friction.tolist() == [1.137] * 4 + [0.763, 0.44, 0.248]
    assert robot.damping.tolist() == [0.21] * 7
    assert robot.velocity_limit.tolist() == [2.62] * 4 + [5.26, 4.18, 5.26]
    assert robot.torque_limit.tolist() == [87.0] * 4 + [12.0] * 3
    assert robot.acceleration_limit.tolist() == [10.0] * 7
    assert robot.jerk_limit.tolist() == [5000.0] * 7
    assert robot.torque_rate_limit.tolist() == [1000.0] * 7
    text = packaged_model("fr3").read_text()
    assert 'name="hand"' not in text and "<keyframe" not in text
    assert "finger_joint" not in text  # the arm alone, as franka-sim serves it


def test_fr3_line_keeps_clear_of_the_position_dependent_velocity_limits(
    fr3_line_simulated,
):
    import numpy as np

    res = fr3_line_simulated
    lower, upper = res.robot.position_lower, res.robot.position_upper
    v_max, offset, decel = (np.array(c) for c in zip(*FR3_ENVELOPE, strict=True))
    up = np.minimum(
        v_max, np.maximum(0, -offset + np.sqrt(2 * decel * (upper - res.q)))
    )
    down = np.minimum(
        v_max, np.maximum(0, -offset + np.sqrt(2 * decel * (res.q - lower)))
    )
    beyond = np.maximum(res.q_dot - up, -res.q_dot - down)
    assert beyond.max() < -0.5  # [rad/s]: every joint 0.5 rad/s inside at least
    assert res.metrics["t_arrival"] is not None


def test_a_refused_connection_is_one_line_and_status_2(slow_line, capsys):
    from franka_server import port_free

    assert port_free()  # no franka-sim running
    path, _, _ = slow_line
    assert main(["franka", str(path), "--host", "127.0.0.1"]) == 2
    out = capsys.readouterr()
    line = _one_error_line(out.err)
    assert "cannot connect to the Franka at 127.0.0.1" in line
    assert out.out == ""


@pytest.mark.parametrize("host", ["", "127.0.0.1:1337", "a host"])
def test_a_bad_address_is_refused_before_anything_runs(host, capsys):
    assert main(["franka", str(FR3_LINE), "--host", host]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "not a Franka's address" in line and "port 1337" in line


def test_a_slow_line_from_home_finishes_at_rest_with_its_timing(
    franka_sim, tmp_path, capsys
):
    path = _home_line(tmp_path, "fr3_slow", 0.06, 0.05, 0.5)
    metrics = tmp_path / "m.json"
    argv = ["franka", str(path), "--host", "127.0.0.1", "--json", str(metrics),
            "--out", str(tmp_path / "series")]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "fr3_slow: fr3 on franka 127.0.0.1, with the filter" in out
    assert "lost cycles" in out and "Python work per period" in out
    m = json.loads(metrics.read_text())
    assert m["outcome"] == "FINISHED" and m["reflex"] == []
    assert m["approach_time"] == 0.0  # home is the path's start
    assert m["t_arrival"] is not None and m["x_final"] == pytest.approx(0.06)
    assert m["lost_cycles"] >= 0 and m["periods"] > 1000
    # The period's Python work leaves libfranka's 1 ms budget.
    assert m["work_us_p99"] < 1000.0
    assert m["torque_sent_usage"] < 1.0 and m["torque_rate_sent_usage"] < 2.0
    assert (tmp_path / "series" / "series.npz").is_file()


def test_a_30_ms_stall_is_the_communication_reflex_and_nothing_follows(
    franka_sim, slow_line
):
    _, cfg, scenario = slow_line
    stalled = []

    def stall(k, state):
        if k == 300:
            stalled.append(k)
            time.sleep(0.030)

    run = run_on_robot(
        cfg, FrankaClient("127.0.0.1"), scenario=scenario, on_period=stall
    )
    assert stalled == [300]
    assert run.outcome == "reflex"
    assert run.error.reflex == ("communication_constraints_violation",)
    assert "communication_constraints_violation" in str(run.error)
    assert run.metrics["periods"] == 300  # nothing sent after the stall


def test_a_server_killed_mid_motion_is_one_line_and_status_2(
    franka_sim, slow_line, capsys, monkeypatch
):
    path, _, _ = slow_line
    sends = []
    send = FrankaClient.send

    def send_then_kill(self, tau):
        send(self, tau)
        sends.append(1)
        if len(sends) == 300:
            franka_sim.kill()

    monkeypatch.setattr(FrankaClient, "send", send_then_kill)
    metrics = Path(franka_sim.log.name).with_suffix(".json")
    assert (
        main(["franka", str(path), "--host", "127.0.0.1", "--json", str(metrics)]) == 2
    )
    line = _one_error_line(capsys.readouterr().err)
    assert "the connection to the Franka at 127.0.0.1 was lost" in line
    m = json.loads(metrics.read_text())
    assert m["outcome"] == "lost" and m["periods"] == len(sends) == 300


def test_the_unscaled_reference_is_aborted_by_a_reflex_then_recovered(
    franka_sim, tmp_path, capsys
):
    path = _home_line(tmp_path, "fr3_fast", 0.3, 10.0, 100.0)
    metrics = tmp_path / "m.json"
    argv = ["franka", str(path), "--host", "127.0.0.1", "--no-filter", "--json",
            str(metrics)]  # fmt: skip
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "stopped the motion with a reflex:" in line
    m = json.loads(metrics.read_text())
    assert m["outcome"] == "reflex" and m["reflex"]
    assert set(m["reflex"]) <= REFLEXES
    assert all(name in line for name in m["reflex"])
    assert m["approach_time"] == 0.0  # aborted on the path itself
    # The next motion, after libfranka's automatic error recovery: runs.
    slow = _home_line(tmp_path, "fr3_slow", 0.06, 0.05, 0.5)
    argv = ["franka", str(slow), "--host", "127.0.0.1", "--recover"]
    assert main(argv) == 0, capsys.readouterr().err
    assert "FINISHED" in capsys.readouterr().out


def test_fr3_line_from_home_finishes_on_its_path_as_simulated(
    fr3_line_simulated, franka_sim, tmp_path, capsys
):
    metrics = tmp_path / "m.json"
    code = main(
        ["franka", str(FR3_LINE), "--host", "127.0.0.1", "--json", str(metrics)]
    )
    err = capsys.readouterr().err
    m = json.loads(metrics.read_text())
    assert code == 0, err
    assert m["outcome"] == "FINISHED" and m["reflex"] == []
    assert m["approach_time"] > 0.0  # the line starts away from home
    assert m["e_max_measured_component"] <= 1e-2  # [rad], measured state
    assert m["t_arrival"] <= 1.10 * fr3_line_simulated.metrics["t_arrival"]
    assert m["work_us_p50"] <= m["work_us_p99"] < 1000.0
    assert m["lost_cycles"] >= 0 and m["periods"] > 1000
    # The torque sent (the command less g(q)) within the FR3's 1000 N m/s.
    rate_limit = fr3_line_simulated.robot.torque_rate_limit
    assert m["torque_rate_sent_usage"] * rate_limit.max() < 1000.0
