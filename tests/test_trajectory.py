"""Trajectories out and waypoints in (unit and integration tests).

A run written as a joint trajectory and read back gives its ``q_d`` and
``q_dot_d`` and its time stamps exactly; resampled, its points lie on the
path with the velocities and accelerations of the filter's own law, and the
effort is the inverse dynamics of that motion. A spline's waypoints from a
CSV or ``.npy`` file give the path the same waypoints inline give.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
import yaml

from trajscale import PathError, TrajscaleError, load_config, scale_trajectory
from trajscale._resources import configs_dir
from trajscale.cli import main
from trajscale.config import Config
from trajscale.trajectory import (
    joint_trajectory,
    read_trajectory,
    read_waypoints,
    write_trajectory,
)


@pytest.fixture(scope="module")
def run():
    """The double pendulum's spline, 0.3 s: a short run that moves."""
    data = yaml.safe_load((configs_dir() / "double_pendulum.yaml").read_text())
    data["simulation"]["duration"] = 0.3
    return scale_trajectory(Config.from_dict(data))


@pytest.mark.parametrize("ext", ["json", "csv"])
def test_a_trajectory_read_back_is_the_run(run, tmp_path, ext):
    f = tmp_path / f"traj.{ext}"
    written = write_trajectory(run, f)
    back = read_trajectory(f)
    assert back.joint_names == run.robot.joint_names
    np.testing.assert_array_equal(back.time_from_start, written.time_from_start)
    np.testing.assert_array_equal(back.time_from_start, np.arange(300) * 10**6)
    np.testing.assert_allclose(back.positions, run.q_d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.velocities, run.q_dot_d, rtol=0, atol=1e-12)
    for field in ("accelerations", "effort"):
        np.testing.assert_array_equal(getattr(back, field), getattr(written, field))


def test_the_json_has_the_message_fields(run, tmp_path):
    f = tmp_path / "traj.json"
    write_trajectory(run, f)
    msg = json.loads(f.read_text())
    assert set(msg) == {"header", "joint_names", "points"}
    point = msg["points"][123]
    assert set(point) == {
        "positions",
        "velocities",
        "accelerations",
        "effort",
        "time_from_start",
    }
    assert point["time_from_start"] == {"sec": 0, "nanosec": 123_000_000}
    assert len(point["positions"]) == 2


def test_accelerations_and_effort_are_those_of_the_motion(run):
    traj = joint_trajectory(run)
    # Joint accelerations: Gamma'' xdot^2 + Gamma' xddot, against an
    # independent difference of the commanded velocities (exact on a period
    # where the acceleration is constant, to O(T) in general).
    k = np.arange(50, 250)
    fd = (run.q_dot_d[k + 1] - run.q_dot_d[k]) / 1e-3
    assert np.max(np.abs(fd - traj.accelerations[k])) < 0.05 * np.abs(fd).max()
    # The effort: the model's inverse dynamics of (q, qdot, qddot).
    robot, data = run.robot, run.robot.new_data()
    for j in (0, 100, 200):
        q, qd, qdd = traj.positions[j], traj.velocities[j], traj.accelerations[j]
        m = pin.crba(robot.model, data, q)
        tau = m @ qdd + pin.rnea(robot.model, data, q, qd, 0 * qd)
        np.testing.assert_allclose(traj.effort[j], tau + robot.damping * qd, atol=1e-12)


def test_a_resampled_trajectory_follows_the_path(run):
    coarse, fine = joint_trajectory(run), joint_trajectory(run, period=2.5e-4)
    assert fine.time_from_start[1] == 250_000
    # Every fourth point is a control instant: the same motion there.
    np.testing.assert_allclose(fine.positions[::4], coarse.positions, atol=1e-12)
    np.testing.assert_allclose(fine.velocities[::4], coarse.velocities, atol=1e-12)
    # In between, as the cubic Hermite interpolation of the control instants
    # (positions and velocities at both ends of each period) has them, and
    # the velocities integrate to the positions (trapezoids).
    T, q, v = 1e-3, coarse.positions, coarse.velocities
    for j, s in ((1, 0.25), (2, 0.5), (3, 0.75)):
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        hermite = h00 * q[:-1] + h10 * T * v[:-1] + h01 * q[1:] + h11 * T * v[1:]
        np.testing.assert_allclose(fine.positions[j:-4:4], hermite, atol=1e-9)
    dq = np.diff(fine.positions[:400], axis=0)
    mean_v = 0.5 * (fine.velocities[1:400] + fine.velocities[:399]) * 2.5e-4
    assert np.max(np.abs(dq - mean_v)) < 1e-9


def test_bad_trajectory_requests_are_errors(run, tmp_path):
    with pytest.raises(TrajscaleError, match="cannot tell the format"):
        write_trajectory(run, tmp_path / "traj.yaml")
    with pytest.raises(TrajscaleError, match="whole number of nanoseconds"):
        joint_trajectory(run, period=-1.0)
    (tmp_path / "bad.json").write_text('{"points": 3}')
    with pytest.raises(TrajscaleError, match="not a trajectory"):
        read_trajectory(tmp_path / "bad.json")


def test_cli_writes_the_trajectory(tmp_path, capsys):
    data = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    data["simulation"]["duration"] = 0.2
    cfg = tmp_path / "short.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "t.csv"
    argv = ["run", str(cfg), "--trajectory", str(out), "--trajectory-period", "0.002"]
    assert main(argv) == 0
    assert "joint trajectory, 100 points" in capsys.readouterr().out
    assert read_trajectory(out).joint_names == ["joint_x", "joint_y"]
    # At the control period: the run's q_d and q_dot_d, as scale_trajectory
    # gives them, and its time stamps.
    assert main(["run", str(cfg), "--trajectory", str(tmp_path / "t.json")]) == 0
    back, res = read_trajectory(tmp_path / "t.json"), scale_trajectory(cfg)
    np.testing.assert_allclose(back.positions, res.q_d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.velocities, res.q_dot_d, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.t, np.arange(200) * 1e6 / 1e9)
    assert main(["run", str(cfg), "--trajectory", str(tmp_path / "t.txt")]) == 2
    assert "cannot tell the format" in capsys.readouterr().err


# --------------------------------------------------------------------------
# Waypoints from a file

WAYPOINTS = [[0.0, 0.0], [1.2, 0.6], [2.2, -0.4]]


def _pendulum(tmp_path, path: dict):
    data = yaml.safe_load((configs_dir() / "double_pendulum.yaml").read_text())
    data["path"] = path
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump(data))
    return load_config(f).build().path


@pytest.mark.slow
@pytest.mark.parametrize("form", ["csv", "csv with a header", "npy"])
def test_a_waypoints_file_gives_the_inline_path(tmp_path, form):
    points = np.array(WAYPOINTS)
    if form == "npy":
        np.save(tmp_path / "w.npy", points)
        name = "w.npy"
    else:
        header = "header" in form  # then the columns come swapped
        cols = points[:, ::-1] if header else points
        rows = [",".join(repr(v) for v in p) for p in cols.tolist()]
        head = ["joint2,joint1"] if header else []
        (tmp_path / "w.csv").write_text("\n".join(head + rows) + "\n")
        name = "w.csv"
    inline = _pendulum(tmp_path, {"type": "spline", "waypoints": WAYPOINTS})
    from_file = _pendulum(tmp_path, {"type": "spline", "waypoints_file": name})
    xs = np.linspace(0.0, 1.0, 101)
    for a, b in zip(inline.sample(xs), from_file.sample(xs), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "content, match",
    [
        (None, "not found"),
        ("", "the file is empty"),
        ("0,0\n1,x\n", "holds no waypoints"),
        ("elbow,joint1\n0,0\n1,1\n", "names elbow, not joints of the robot"),
    ],
)
def test_bad_waypoints_files_name_the_key(tmp_path, content, match):
    if content is not None:
        (tmp_path / "w.csv").write_text(content)
    with pytest.raises(PathError, match=match) as info:
        _pendulum(tmp_path, {"type": "spline", "waypoints_file": "w.csv"})
    assert info.value.key == "path.waypoints_file" and info.value.line


def test_waypoints_or_a_file_not_both(tmp_path):
    (tmp_path / "w.npy").write_bytes(b"")
    with pytest.raises(PathError, match="either waypoints or a waypoints_file"):
        _pendulum(
            tmp_path, {"type": "spline", "waypoints": WAYPOINTS, "waypoints_file": "w"}
        )
    with pytest.raises(PathError, match="cannot read waypoints from"):
        read_waypoints(tmp_path / "w.txt")
    assert math.isfinite(float(read_waypoints(_npy(tmp_path))[0, 0]))


def _npy(tmp_path):
    f = tmp_path / "ok.npy"
    np.save(f, np.array(WAYPOINTS))
    return f
