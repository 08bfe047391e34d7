"""Replays and figures (integration): short closed-loop runs, files checked.

The replay is decoded back into meshcat's commands to check what it holds;
the figures are checked as PNG files (their look was checked by eye).
"""

from __future__ import annotations

import base64
import json
import math
import pathlib
import re
import struct
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import umsgpack
import yaml

import trajscale
from trajscale import TrajscaleError, load_robot
from trajscale._resources import configs_dir
from trajscale.cli import main
from trajscale.config import Config
from trajscale.viz import write_figures, write_replay
from trajscale.viz._charts import _per_frame
from trajscale.viz.plots import FIGURES, _joint_grid, _tags, figure_kinds
from trajscale.viz.replay import (
    HOLD_AT_END,
    REPLAY_FPS,
    _legend,
    _thin,
)

pytestmark = pytest.mark.integration

PAPER = configs_dir() / "paper_xy.yaml"
DURATION = 1.5  # [s]

#: Anything that would make the page load something from the network.
EXTERNAL = re.compile(
    r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//|url\(\s*["']?\s*(?:https?:)?//"""
    r"""|@import|<link\b|<iframe\b""",
    re.IGNORECASE,
)


def short_paper_dict() -> dict:
    """The paper's case, shortened, with a time-law the filter must slow down."""
    data = yaml.safe_load(PAPER.read_text())
    data["simulation"]["duration"] = DURATION
    data["time_law"] = {"type": "linear", "rate": 2.0, "x_final": "2*pi"}
    return data


@pytest.fixture(scope="module")
def paper_runs():
    cfg = Config.from_dict(short_paper_dict())
    return [
        trajscale.scale_trajectory(cfg),
        trajscale.scale_trajectory(cfg, use_filter=False),
    ]


@pytest.fixture()
def short_paper_file(tmp_path):
    f = tmp_path / "short.yaml"
    f.write_text(yaml.safe_dump(short_paper_dict()))
    return f


def page_commands(text: str) -> list[dict]:
    """The meshcat commands a replay page replays, decoded."""
    block = text.split("var commands = [", 1)[1].split("];", 1)[0]
    return [
        umsgpack.unpackb(base64.b64decode(item.strip().strip('"')))
        for item in block.split(",")
        if item.strip()
    ]


def objects(commands) -> set[str]:
    return {c["path"] for c in commands if c["type"] == "set_object"}


def animation(commands) -> dict:
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    return anim


def page_setup(text: str) -> dict:
    """What the page's player script is given (camera, duration, charts)."""
    return json.loads(text.split("var trajscaleSetup = ", 1)[1].split(";\n", 1)[0])


def tube_points(command: dict) -> np.ndarray:
    """The points a path tube passes through, ``(n, 3)`` [m]."""
    (geom,) = command["object"]["geometries"]
    assert geom["type"] == "TubeGeometry" and geom["radius"] > 0
    return np.array(geom["path"]["points"])


# --------------------------------------------------------------------------
# Replay


def test_replay_is_one_offline_file_with_both_runs_animated(paper_runs, tmp_path):
    out = write_replay(paper_runs, tmp_path / "sub" / "replay.html", title="short")
    text = out.read_text(encoding="utf-8")
    assert out.stat().st_size > 100_000  # meshcat's JavaScript is embedded
    assert text.count("<script") == 3 and "MeshCat.Viewer" in text
    assert not EXTERNAL.search(text), EXTERNAL.search(text)
    assert "<title>trajscale replay: short</title>" in text
    assert "with the filter (left)" in text and "without the filter (right)" in text

    commands = page_commands(text)
    paths = objects(commands)
    for prefix in ("/meshcat/run0", "/meshcat/run1"):
        # The robot's meshes, the desired path, the actual trace, the marker.
        assert any(p.startswith(prefix + "/robot/visuals/") for p in paths)
        for part in ("desired", "actual", "target"):
            assert f"{prefix}/{part}/tool" in paths
    # The second run stands beside the first.
    shift = [
        c["matrix"][12:15]
        for c in commands
        if c["type"] == "set_transform" and c["path"] == "/meshcat/run1"
    ]
    assert np.linalg.norm(shift[0]) > 1.0

    anim = animation(commands)
    assert anim["options"]["play"] is True
    # It loops for ever (THREE.LoopRepeat), every clip holding the end a while.
    assert anim["options"]["loopMode"] == 2201
    assert anim["options"]["repetitions"] == math.inf
    duration = paper_runs[0].t[-1]
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    for clip in clips.values():
        assert clip["duration"] == pytest.approx(duration + HOLD_AT_END, rel=1e-6)
    for prefix in ("/meshcat/run0", "/meshcat/run1"):
        clip = clips[f"{prefix}/target/tool"]
        assert clip["fps"] == REPLAY_FPS
        times = [k["time"] for k in clip["tracks"][0]["keys"]]
        # Real time: the last frame is shown at the end of the run.
        assert times[-1] / clip["fps"] == pytest.approx(duration, abs=1 / REPLAY_FPS)
        assert times == list(range(len(times)))
        assert any(p.startswith(prefix + "/robot/visuals/") for p in clips)


def test_replay_camera_frames_every_run_and_a_floor_is_under_them(paper_runs, tmp_path):
    text = write_replay(paper_runs, tmp_path / "r.html").read_text(encoding="utf-8")
    setup = page_setup(text)
    lo, hi = (np.array(v) for v in setup["box"])
    commands = page_commands(text)
    transforms = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    objs = {c["path"]: c for c in commands if c["type"] == "set_object"}
    # The framed box holds both traces (shifted by their run's offset).
    centres = []
    for i in range(2):
        shift = transforms.get(f"/meshcat/run{i}", np.eye(4))[:3, 3]
        points = tube_points(objs[f"/meshcat/run{i}/actual/tool"]) + shift
        assert np.all(points >= lo - 1e-6) and np.all(points <= hi + 1e-6)
        centres.append(points.mean(axis=0))
    # Seen from above, with the first run on the left of the second.
    back = np.array(setup["direction"])
    assert np.linalg.norm(back) == pytest.approx(1.0) and back[2] > 0.2
    right = np.cross([0.0, 0.0, 1.0], back)
    assert (centres[1] - centres[0]) @ right > 0.5
    assert setup["duration"] == pytest.approx(paper_runs[0].t[-1])
    # The floor's top is under everything drawn.
    plate = objs["/meshcat/floor/plate"]["object"]["geometries"][0]
    top = transforms["/meshcat/floor/plate"][2, 3] + plate["depth"] / 2
    assert top <= lo[2] + 1e-9
    assert "/meshcat/floor/grid" in objs


def test_replay_strip_charts_follow_the_animation(paper_runs, tmp_path):
    text = write_replay(paper_runs, tmp_path / "r.html").read_text(encoding="utf-8")
    setup = page_setup(text)
    times = setup["times"]
    assert len(times) == 2 and times[0][1] == pytest.approx(1 / REPLAY_FPS)
    titles = [p["title"] for p in setup["panels"]]
    assert any("xdot" in t for t in titles) and any("torque" in t for t in titles)
    for panel in setup["panels"]:
        assert {line["run"] for line in panel["lines"]} == {0, 1}
        for line in panel["lines"]:
            assert len(line["y"]) == len(times[line["run"]])
        assert panel["hi"] > panel["lo"]
    # The xdot line of the run with the filter is the run's xdot at each frame.
    xdot = setup["panels"][0]["lines"][0]
    rows = np.rint(np.array(times[0]) / 1e-3).astype(int)
    np.testing.assert_allclose(xdot["y"], paper_runs[0].x_dot[rows], rtol=1e-3)


def test_strip_chart_peaks_keep_spikes_between_frames():
    values = np.zeros(101)
    values[37] = 5.0  # between the frames at rows 25 and 50
    rows = np.array([0, 25, 50, 75, 100])
    np.testing.assert_array_equal(_per_frame(values, rows, peak=False), 0.0)
    np.testing.assert_array_equal(_per_frame(values, rows, peak=True), [0, 0, 5, 0, 0])


@pytest.mark.slow
def test_thinning_keeps_the_polyline_within_its_tolerance():
    rng = np.random.default_rng(3)
    for _ in range(20):
        points = np.cumsum(rng.normal(size=(300, 3)) * 0.01, axis=0)
        points[100:120] = points[100]  # a pause: repeated points
        tol = 0.004
        kept = _thin(points, tol)
        np.testing.assert_array_equal(kept[0], points[0])
        np.testing.assert_array_equal(kept[-1], points[-1])
        assert len(kept) < len(points)
        # Every original point lies within tol of the kept polyline.
        a, b = kept[:-1], kept[1:]
        for p in points:
            seg = b - a
            s = np.clip(
                np.einsum("ij,ij->i", p - a, seg)
                / np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-300),
                0,
                1,
            )
            dist = np.linalg.norm(a + s[:, None] * seg - p, axis=1).min()
            assert dist <= tol * (1 + 1e-9)


def test_legend_gives_tool_error_in_m_and_path_error_in_joint_units():
    def run(units, e_max, e_tool):
        robot = SimpleNamespace(units=lambda: units)
        return SimpleNamespace(
            robot=robot, metrics={"e_max": e_max, "e_tool_max": e_tool}
        )

    text = _legend(
        "arm",
        [
            (
                0x1F77B4,
                "with the filter",
                run(("rad", "rad/s", "N m"), 3.03e-3, 2.06e-3),
            ),
            (0xD62728, "without the filter", run(("m", "m/s", "N"), 0.162, 0.161)),
        ],
        [np.zeros(3), np.array([0.0, 1.0, 0.0])],
        1,
    )
    assert "max tool error 0.00206 m" in text
    assert "max joint-space path error 0.00303 rad" in text
    assert "max joint-space path error 0.162 m" in text
    assert "(left)" in text and "(right)" in text


def test_replay_traces_are_the_forward_kinematics_of_the_runs(paper_runs, tmp_path):
    text = write_replay(paper_runs, tmp_path / "r.html").read_text(encoding="utf-8")
    commands = {c["path"]: c for c in page_commands(text) if c["type"] == "set_object"}

    def line(path):
        return tube_points(commands[path])

    for i, run in enumerate(paper_runs):
        actual = line(f"/meshcat/run{i}/actual/tool")
        # prismatic_xy: the tool is at (q1, q2) in the plane, 0.1 m up; the
        # tube passes through samples of the run, its ends included.
        np.testing.assert_allclose(actual[0], [*run.q[0], 0.1], atol=1e-6)
        np.testing.assert_allclose(actual[-1], [*run.q[-1], 0.1], atol=1e-6)
        np.testing.assert_allclose(actual[:, 2], 0.1, atol=1e-6)
        gaps = np.linalg.norm(actual[:, None, :2] - run.q[None, :, :], axis=2)
        assert gaps.min(axis=1).max() < 1e-6
        # The desired path is the paper's ellipse, all round.
        desired = line(f"/meshcat/run{i}/desired/tool")
        u, v = (desired[:, 0] - 0.4) / 0.4, desired[:, 1] / 0.8
        np.testing.assert_allclose(u**2 + v**2, 1.0, atol=1e-6)
        angles = np.unwrap(np.arctan2(v, -u))
        assert angles[-1] - angles[0] == pytest.approx(2 * math.pi, abs=1e-6)
    # Without the filter the robot lags behind: the traces differ.
    assert not np.allclose(
        line("/meshcat/run0/actual/tool")[-1], line("/meshcat/run1/actual/tool")[-1]
    )


def test_replay_of_one_result(paper_runs, tmp_path):
    text = write_replay(paper_runs[1], tmp_path / "one.html").read_text("utf-8")
    paths = objects(page_commands(text))
    assert "/meshcat/run0/actual/tool" in paths
    assert not any(p.startswith("/meshcat/run1") for p in paths)
    assert "<title>trajscale replay: prismatic_xy</title>" in text


def test_replay_needs_a_result(tmp_path):
    with pytest.raises(TrajscaleError, match="no result"):
        write_replay([], tmp_path / "none.html")


COMPOSITE_ARM = """
  <joint name="{p}_mount" type="fixed">
    <parent link="world"/><child link="{p}_base"/>
    <origin xyz="0 {y} 0" rpy="0 0 0"/>
  </joint>
  <link name="{p}_base">
    <visual><geometry><box size="1.2 0.1 0.04"/></geometry></visual>
  </link>
  <joint name="{p}_x" type="prismatic">
    <parent link="{p}_base"/><child link="{p}_carriage"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="15" velocity="0.65"/>
  </joint>
  <link name="{p}_carriage">
    <inertial><mass value="20"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.5"/></inertial>
    <visual><geometry><box size="0.1 0.8 0.04"/></geometry></visual>
  </link>
  <joint name="{p}_y" type="prismatic">
    <parent link="{p}_carriage"/><child link="{p}_slider"/>
    <origin xyz="0 0 0.04"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="15" velocity="0.65"/>
  </joint>
  <link name="{p}_slider">
    <inertial><mass value="4"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><sphere radius="0.03"/></geometry></visual>
  </link>
  <joint name="{p}_tool_joint" type="fixed">
    <parent link="{p}_slider"/><child link="{p}_tool"/>
    <origin xyz="0 0 0.05"/>
  </joint>
  <link name="{p}_tool"/>
"""


@pytest.fixture(scope="module")
def composite_run(tmp_path_factory):
    """One robot model holding two XY arms, each with its own tool frame."""
    urdf = tmp_path_factory.mktemp("composite") / "two_arms.urdf"
    arms = COMPOSITE_ARM.format(p="left", y=0.0) + COMPOSITE_ARM.format(
        p="right", y=1.5
    )
    urdf.write_text(f'<robot name="two_arms"><link name="world"/>{arms}</robot>')
    robot = trajscale.load_robot(urdf)
    robot.tool_frames = ["left_tool", "right_tool"]
    path = trajscale.Ellipse(
        center=[0.2, 0.0, 0.2, 0.0],
        axis_a=[-0.2, 0.0, -0.2, 0.0],
        axis_b=[0.0, 0.3, 0.0, -0.3],
    )
    return trajscale.simulate(
        robot,
        path,
        trajscale.Linear(rate=2.0, x_final=2 * math.pi),
        kp=[200.0] * 4,
        kv=[60.0] * 4,
        duration=0.5,
    )


def test_replay_of_a_composite_robot_draws_every_tool(composite_run, tmp_path):
    text = write_replay(composite_run, tmp_path / "two.html").read_text("utf-8")
    commands = page_commands(text)
    paths = objects(commands)
    for tool in ("left_tool", "right_tool"):
        for part in ("desired", "actual", "target"):
            assert f"/meshcat/run0/{part}/{tool}" in paths
    clips = {a["path"] for a in animation(commands)["animations"]}
    assert {"/meshcat/run0/target/left_tool", "/meshcat/run0/target/right_tool"} <= (
        clips
    )


# --------------------------------------------------------------------------
# Figures


def png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


@pytest.mark.slow
def test_figures_are_readable_pngs(paper_runs, tmp_path):
    files = write_figures(paper_runs[0], tmp_path / "figs", title="short")
    kinds = figure_kinds(paper_runs[0].robot)
    assert [f.name for f in files] == [f"filter_{kind}.png" for kind in kinds]
    # No acceleration, jerk or torque-rate limit: no figure of them.
    assert set(FIGURES) - set(kinds) == {"acceleration", "jerk", "torque_rate"}
    for f in files:
        width, height = png_size(f)
        assert width >= 500 and height >= 400 and f.stat().st_size > 10_000


def test_figure_files_are_named_by_run():
    runs = [SimpleNamespace(use_filter=flag) for flag in (True, False, True)]
    assert _tags(runs) == ["filter_1", "no_filter", "filter_2"]


@pytest.mark.slow
def test_figures_of_a_robot_with_two_tools(composite_run, tmp_path):
    files = write_figures(composite_run, tmp_path)
    kinds = figure_kinds(composite_run.robot)
    assert [f.name for f in files] == [f"filter_{kind}.png" for kind in kinds]
    # Four joints: a grid of two columns, two rows.
    width, height = png_size(tmp_path / "filter_torque.png")
    assert width > 1.3 * png_size(tmp_path / "filter_x_dot.png")[0]
    assert height < 1.2 * width


def test_joint_panels_are_laid_out_in_a_grid():
    assert _joint_grid(2) == (2, 1)
    assert _joint_grid(7) == (4, 2)  # the Panda: 4 x 2, not a column of 7
    assert _joint_grid(14) == (5, 3)
    for n in range(1, 20):
        rows, cols = _joint_grid(n)
        assert rows * cols >= n > (rows - 1) * cols
        assert cols <= 3 and (rows <= 5 or n > 15)


@pytest.mark.slow
def test_coinciding_curves_stay_visible(paper_runs, tmp_path):
    """The reference band shows on both sides of the line drawn over it."""
    from PIL import Image

    run = paper_runs[0]
    same = SimpleNamespace(**{**vars(run), "tau": run.tau_cmd.copy()})
    write_figures(same, tmp_path, title="same")
    image = np.asarray(Image.open(tmp_path / "filter_torque.png").convert("RGB"))
    # matplotlib's C1 (orange) at 35 % on white, and C0 (blue) solid.
    band = np.all(np.abs(image.astype(int) - [254, 212, 174]) <= 12, axis=2)
    line = np.all(np.abs(image.astype(int) - [31, 119, 180]) <= 40, axis=2)
    assert band.sum() > 1000 and line.sum() > 1000, (band.sum(), line.sum())


def test_figures_need_a_result(tmp_path):
    with pytest.raises(TrajscaleError, match="no result"):
        write_figures([], tmp_path)


def test_viz_imports_nothing_heavy():
    code = (
        "import sys, trajscale, trajscale.viz, trajscale.cli; "
        "trajscale.scale_trajectory; "
        "heavy = {'matplotlib', 'meshcat'} & set(sys.modules); "
        "assert not heavy, heavy"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# --------------------------------------------------------------------------
# Command line


@pytest.mark.slow
def test_cli_writes_replay_with_comparison_and_figures(short_paper_file, tmp_path):
    html, figs = tmp_path / "replay.html", tmp_path / "figs"
    args = ["run", str(short_paper_file), "--html", str(html), "--plots", str(figs)]
    assert main(args) == 0
    paths = objects(page_commands(html.read_text("utf-8")))
    assert "/meshcat/run1/actual/tool" in paths  # the unscaled comparison
    assert sorted(p.name for p in figs.iterdir()) == sorted(
        f"{tag}_{kind}.png"
        for tag in ("filter", "no_filter")
        for kind in figure_kinds(load_robot("prismatic_xy"))
    )


def test_cli_no_filter_replays_that_run_alone(short_paper_file, tmp_path):
    html = tmp_path / "replay.html"
    assert main(["run", str(short_paper_file), "--no-filter", "--html", str(html)]) == 0
    text = html.read_text("utf-8")
    assert "without the filter" in text and "with the filter" not in text
    assert not any(p.startswith("/meshcat/run1") for p in objects(page_commands(text)))


@pytest.mark.slow
@pytest.mark.parametrize(
    "module, option, hint",
    [
        ("matplotlib", "--plots", 'pip install "trajscale[plots]"'),
        ("meshcat", "--html", "pip install"),
    ],
)
def test_cli_missing_package_is_one_line_status_2(
    module, option, hint, short_paper_file, tmp_path
):
    code = (
        f"import sys; sys.modules[{module!r}] = None; "
        "from trajscale.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            code,
            "run",
            str(short_paper_file),
            option,
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and module in lines[0] and hint in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""  # it fails before simulating


@pytest.mark.slow
def test_a_robot_with_jerk_limits_gets_their_figures_and_panel(tmp_path):
    from trajscale import Ellipse, simulate
    from trajscale.timelaw import Linear

    robot = load_robot(
        "prismatic_xy", limits={"acceleration": 2.0, "jerk": 50.0, "torque_rate": 500.0}
    )
    path = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8], x_final=0.5)
    run = simulate(
        robot, path, Linear(2.0, 0.5), kp=[200, 200], kv=[60, 60], duration=0.6
    )
    assert set(figure_kinds(robot)) == set(FIGURES)
    files = write_figures(run, tmp_path / "figs")
    assert {f.name for f in files} >= {
        "filter_acceleration.png",
        "filter_jerk.png",
        "filter_torque_rate.png",
    }
    page = write_replay(run, tmp_path / "r.html").read_text("utf-8")
    assert "torque-rate usage" in page


def test_the_replay_page_files_are_package_data():
    """A non-editable install has the page: pyproject.toml ships every file."""
    import ast
    import fnmatch

    from trajscale.viz._page import PAGE_FILES

    text = (pathlib.Path(__file__).parents[1] / "pyproject.toml").read_text()
    section = text.split("[tool.setuptools.package-data]\n", 1)[1].split("\n[", 1)[0]
    line = next(x for x in section.splitlines() if x.startswith("trajscale ="))
    patterns = ast.literal_eval(line.split("=", 1)[1].strip())
    folder = pathlib.Path(trajscale.__file__).parent / "viz" / "replay_page"
    shipped = sorted(p.name for p in folder.iterdir())
    assert sorted(PAGE_FILES) == shipped
    for name in shipped:
        assert any(fnmatch.fnmatch(f"viz/replay_page/{name}", p) for p in patterns)
