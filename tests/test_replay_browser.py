"""Replays in a real browser (integration): headless Chromium over DevTools.

Each replay is opened at 1000 x 800 and must load without a JavaScript
error, draw every robot (the canvas changes where a robot is hidden), keep
every robot's box inside the camera's frame at every time checked (the box
of its meshes, read from the page's three.js scene, projected through the
page's camera), move the robots (two animation times show different poses
and different pictures), and put the marker of each tool on the forward
kinematics of the run's desired joint positions at that time.

The default suite opens one small replay; the catalogue (every config of
``configs/`` as ``trajscale run CONFIG --html`` writes it) is marked
``browser_catalogue`` and run by ``.ci/run``. Chromium comes from Debian's
``chromium`` package (``.ci/run`` installs it); ``$CHROMIUM`` names another
executable. With ``$TRAJSCALE_SCREENSHOTS`` set to a folder, the pages are
saved there as PNG files, to look at.
"""

from __future__ import annotations

import base64
import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from browser import Browser, find_chromium
from PIL import Image

import trajscale
from trajscale._resources import configs_dir
from trajscale.config import Config, load_config
from trajscale.viz import write_replay
from trajscale.viz._common import frame_positions, tool_frames
from trajscale.viz.replay import REPLAY_FPS

pytestmark = pytest.mark.integration

WIDTH, HEIGHT = 1000, 800
CONFIGS = sorted(p.name for p in configs_dir().glob("*.yaml"))

#: Per robot: its meshes' world matrices, the projected corners of their box
#: (normalised device coordinates, x and y in [-1, 1] inside the frame), and
#: the world position of each tool marker (meshcat's z-up coordinates).
PROBE = """
(() => {
  const THREE = MeshCat.THREE;
  const camera = viewer.camera;
  viewer.render();
  camera.updateMatrixWorld();
  camera.matrixWorldInverse.copy(camera.matrixWorld).invert();
  const out = {};
  for (const run of trajscale.setup.runs) {
    const node = viewer.scene_tree.find(["meshcat", run, "robot"]).object;
    node.updateMatrixWorld(true);
    const box = new THREE.Box3().setFromObject(node);
    const corners = [];
    for (const x of [box.min.x, box.max.x]) {
      for (const y of [box.min.y, box.max.y]) {
        for (const z of [box.min.z, box.max.z]) {
          const v = new THREE.Vector3(x, y, z).project(camera);
          corners.push([v.x, v.y, v.z]);
        }
      }
    }
    const poses = [];
    node.traverse((o) => { if (o.isMesh) { poses.push(o.matrixWorld.toArray()); } });
    const markers = {};
    const leaves = (node, name) => {
      for (const key in node.children) {
        if (key === "<object>") {
          const p = node.object.getWorldPosition(new THREE.Vector3());
          markers[name] = [p.x, -p.z, p.y];
        } else {
          leaves(node.children[key], name ? name + "/" + key : key);
        }
      }
    };
    leaves(viewer.scene_tree.find(["meshcat", run, "target"]), "");
    const base = viewer.scene_tree.find(["meshcat", run]).object
      .getWorldPosition(new THREE.Vector3());
    out[run] = {empty: box.isEmpty(), corners: corners, poses: poses,
                markers: markers, offset: [base.x, -base.z, base.y]};
  }
  return out;
})()
"""

FRAMES = "new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))"


@pytest.fixture(scope="module")
def browser():
    executable = find_chromium()
    if executable is None:
        pytest.fail(
            "the browser tests need Chromium: apt-get install chromium "
            "(bash .ci/run installs it), or set $CHROMIUM"
        )
    with Browser(executable) as b:
        yield b


def canvas(browser) -> np.ndarray:
    """The 3D view as rendered now, ``(height, width, 3)`` uint8."""
    url = browser.evaluate("viewer.capture_image()")
    data = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def frame_time(run, t: float) -> tuple[float, int]:
    """The animation frame at or before ``t`` [s]: its time [s] and row."""
    k = int(math.floor(t * REPLAY_FPS + 1e-9))
    period = float(run.t[1] - run.t[0])
    row = min(int(round(k / (REPLAY_FPS * period))), run.t.size - 1)
    return k / REPLAY_FPS, row


def seek(browser, t: float) -> dict:
    browser.evaluate(f"trajscale.seek({t!r})")
    browser.evaluate(FRAMES)
    return browser.evaluate(PROBE)


def save(browser, name: str) -> None:
    folder = os.environ.get("TRAJSCALE_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        (Path(folder) / f"{name}.png").write_bytes(browser.screenshot())


def check_replay(browser, page: Path, runs, name: str) -> None:
    """Everything a person sees in a replay, checked in the browser."""
    browser.open(page, WIDTH, HEIGHT)
    browser.evaluate(
        "new Promise((r) => { const wait = () => window.trajscale && "
        "trajscale.started ? r() : setTimeout(wait, 20); wait(); })"
    )
    assert browser.errors == [], browser.errors
    setup = browser.evaluate("trajscale.setup")
    prefixes = setup["runs"]
    assert len(prefixes) == len(runs)
    size = browser.evaluate(
        "[viewer.renderer.domElement.width, viewer.renderer.domElement.height]"
    )
    assert size[0] >= 0.5 * WIDTH and size[1] == HEIGHT, size
    duration = max(float(run.t[-1] - run.t[0]) for run in runs)
    assert setup["duration"] == pytest.approx(duration)

    # Each robot is drawn: hiding it changes the picture (and not a few pixels).
    seek(browser, 0.0)
    shown = canvas(browser)
    assert len(np.unique(shown.reshape(-1, 3), axis=0)) > 100, "a blank canvas"
    for prefix in prefixes:
        node = f'viewer.scene_tree.find(["meshcat", "{prefix}", "robot"]).object'
        browser.evaluate(f"{node}.visible = false")
        hidden = canvas(browser)
        browser.evaluate(f"{node}.visible = true")
        changed = np.count_nonzero(np.abs(shown.astype(int) - hidden).max(axis=2) > 24)
        assert changed > 0.002 * shown.shape[0] * shown.shape[1], (prefix, changed)
    save(browser, f"{name}_start")

    # Times: evenly spread, the end, and each run's pose farthest from its start.
    times = {frame_time(runs[0], t)[0] for t in np.linspace(0.0, duration, 6)}
    farthest = []
    for run in runs:
        dense = np.arange(0.0, float(run.t[-1] - run.t[0]), 1.0 / REPLAY_FPS)
        rows = np.array([frame_time(run, t)[1] for t in dense])
        k = int(np.argmax(np.linalg.norm(run.q[rows] - run.q[0], axis=1)))
        farthest.append(float(dense[k]))
    times |= set(farthest)

    start = seek(browser, 0.0)
    seen = {}
    for t in sorted(times):
        probe = seek(browser, t)
        seen[t] = probe
        for prefix, run in zip(prefixes, runs, strict=True):
            robot = probe[prefix]
            assert not robot["empty"]
            ndc = np.array(robot["corners"])
            assert np.all(np.abs(ndc[:, :2]) <= 1.0), (prefix, t, ndc[:, :2])
            assert np.all(np.abs(ndc[:, 2]) < 1.0), (prefix, t, "behind the camera")
            # The markers are on the desired point of the run at this frame.
            time, row = frame_time(run, min(t, float(run.t[-1] - run.t[0])))
            frames = tool_frames(run.robot)
            wanted = frame_positions(run.robot, run.q_d[[row]], frames)
            for tool in frames:
                np.testing.assert_allclose(
                    np.array(robot["markers"][tool]) - robot["offset"],
                    wanted[tool][0],
                    atol=1e-4,
                    err_msg=f"{prefix} {tool} at t = {time}",
                )
    # Every robot is framed as a whole, not lost in a corner: together they
    # span most of the view's width or height.
    every = np.vstack(
        [np.array(p[prefix]["corners"])[:, :2] for p in seen.values() for prefix in p]
    )
    span = every.max(axis=0) - every.min(axis=0)
    assert max(span) > 0.8, span

    # Two animation times, two poses, two pictures.
    for prefix, t in zip(prefixes, farthest, strict=True):
        moved = seek(browser, t)[prefix]["poses"]
        before = start[prefix]["poses"]
        delta = max(
            np.max(np.abs(np.array(a) - np.array(b)))
            for a, b in zip(moved, before, strict=True)
        )
        assert delta > 1e-3, (prefix, t, delta)
    seek(browser, farthest[0])
    later = canvas(browser)
    save(browser, f"{name}_later")
    changed = np.count_nonzero(np.abs(later.astype(int) - shown).max(axis=2) > 24)
    assert changed > 0.001 * shown.shape[0] * shown.shape[1], changed

    # Playing moves the time on; no error all along.
    paused_at = browser.evaluate("trajscale.time()")
    assert paused_at == pytest.approx(farthest[0])
    moved_on = browser.evaluate(
        "new Promise((r) => { trajscale.play(); const t0 = performance.now();"
        f" const wait = () => trajscale.time() !== {paused_at!r} ? r(true) :"
        " performance.now() - t0 > 20000 ? r(false) : setTimeout(wait, 20);"
        " wait(); })"
    )
    assert moved_on, "the time did not move on in 20 s of playing"
    assert browser.errors == [], browser.errors


def short_paper_runs() -> list:
    data = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    data["simulation"]["duration"] = 1.5
    data["time_law"] = {"type": "linear", "rate": 2.0, "x_final": "2*pi"}
    cfg = Config.from_dict(data)
    return [
        trajscale.scale_trajectory(cfg),
        trajscale.scale_trajectory(cfg, use_filter=False),
    ]


@pytest.mark.slow
def test_small_replay_in_the_browser(browser, tmp_path):
    runs = short_paper_runs()
    page = write_replay(runs, tmp_path / "short.html", title="short paper case")
    check_replay(browser, page, runs, "short_paper")


@pytest.mark.slow  # and left to .ci/run by its own marker
@pytest.mark.browser_catalogue
@pytest.mark.parametrize("name", CONFIGS)
def test_catalogue_replay_in_the_browser(browser, name, tmp_path):
    cfg = load_config(configs_dir() / name)
    runs = [trajscale.scale_trajectory(cfg)]
    if cfg.filter.enabled:  # as `trajscale run CONFIG --html FILE` does
        runs.append(trajscale.scale_trajectory(cfg, use_filter=False))
    page = write_replay(runs, tmp_path / "replay.html", title=name)
    check_replay(browser, page, runs, Path(name).stem)
