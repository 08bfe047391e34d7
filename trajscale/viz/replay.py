"""A meshcat replay of scaling runs, written as one self-contained HTML file.

:func:`write_replay` draws, for each run, the robot's visual geometry
(through Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer`), the
desired path of each tool frame of :attr:`Robot.tool_frames` (forward
kinematics of ``Gamma`` on a fine grid of ``x``) and the actual trace of that
frame (forward kinematics of the simulated ``q``), both as tubes a few pixels
wide, and a marker on the desired point ``Gamma(x(t))``, over a floor; a
meshcat animation plays the motion in real time, in a loop. Several runs
(typically with and without the filter) stand side by side, each under its
own meshcat prefix, with its own trace colour.

The page has a side panel: the legend (each run's tool error [m] and
joint-space path error [joint units]), a play/pause button, a time slider
and readout, the playback speed, and strip charts of :data:`PANELS` with a
cursor at the time shown. The camera is aimed, when the page opens, at the
box of all the runs, from a distance that fits that box in the window.

The page is built in-process: a :class:`meshcat.Visualizer` is given a
window that records the scene instead of sending it to a meshcat server
(meshcat's default window starts a ZeroMQ/tornado server subprocess and
prints its URL), and its :meth:`~meshcat.Visualizer.static_html` embeds
meshcat's JavaScript and the scene, so the file opens offline.
"""

from __future__ import annotations

import functools
import html
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import TrajscaleError
from ._charts import PANELS, Panel, PanelLine, _frame_rows, _panels
from ._common import frame_positions, tool_frames
from ._meshes import MESH_TRIANGLES, _Meshes  # noqa: F401 (MESH_TRIANGLES re-exported)
from ._page import _StaticScene

if TYPE_CHECKING:
    from ..scaling import ScalingResult

__all__ = ["PANELS", "Panel", "PanelLine", "import_meshcat", "write_replay"]

#: Animation frame rate of a replay [frames/s]; the 1 kHz series is subsampled.
REPLAY_FPS = 40.0
#: The last pose is held this long [s] before the replay loops.
HOLD_AT_END = 1.0
#: Most points per drawn line (desired path, actual trace), before thinning.
LINE_POINTS = 2000
#: Radius of the path tubes, as a fraction of the scene's size (clipped to
#: :data:`LINE_RADIUS_RANGE` [m]); the desired path is half as thick.
LINE_RADIUS = 0.003
LINE_RADIUS_RANGE = (0.001, 0.02)
#: Sides of a path tube.
LINE_SIDES = 8
#: Trace colours of successive runs (0xRRGGBB): blue, red, green, purple, ...
RUN_COLORS = (0x1F77B4, 0xD62728, 0x2CA02C, 0x9467BD, 0xFF7F0E, 0x8C564B)
#: Colour of the desired paths.
DESIRED_COLOR = 0x303030
#: Opacity of the actual traces, so that the desired path shows inside them.
TRACE_OPACITY = 0.55
#: Radius of the marker on the desired point, as a fraction of the scene's size.
MARKER_RADIUS = 0.012
#: Colour of the floor; it extends this fraction of the scene's size around it.
FLOOR_COLOR = 0xE4E4E0
FLOOR_GRID_COLOR = 0xA8A8A8
FLOOR_MARGIN = 0.35
#: Direction of the initial view: elevation above the horizontal and azimuth
#: from the normal of the side-by-side axis [deg].
CAMERA_ELEVATION = 28.0
CAMERA_AZIMUTH = 30.0
#: Elevation [deg] for a flat scene (the paper's XY table), seen from higher.
CAMERA_ELEVATION_FLAT = 55.0
#: Largest share of the view's width and height the framed box takes.
CAMERA_FILL = 0.88
#: Vertical field of view of the camera [deg] (meshcat's is 75).
CAMERA_FOV = 45.0
#: Most points per strip-chart line (one per animation frame, at most).
PANEL_POINTS = 600


def write_replay(
    results: ScalingResult | Sequence[ScalingResult],
    path: str | os.PathLike,
    *,
    title: str | None = None,
    fps: float = REPLAY_FPS,
) -> Path:
    """Write a self-contained meshcat HTML replay of one or several runs.

    Args:
        results: One :class:`~trajscale.ScalingResult` or several (for
            instance the run with the filter and the run without it), shown
            side by side in that order, from left to right.
        path: The HTML file to write; its folder is created if needed.
        title: Page title and legend heading; default: the robot's name.
        fps: Animation frame rate [frames/s].

    Returns:
        The path written.

    Raises:
        TrajscaleError: No result given, meshcat missing, or the file cannot
            be written.
    """
    runs = _as_runs(results)
    if not (math.isfinite(fps) and fps > 0.0):
        raise TrajscaleError(f"fps = {fps!r} must be > 0")
    meshcat, mg, animation, tf = import_meshcat()

    scene = _StaticScene()
    vis = meshcat.Visualizer(window=scene)
    viz_class = _visualizer_class()
    boxes = [_bounding_box(run) for run in runs]
    axis, offsets = _layout(boxes)
    shifted = [(b[0] + o, b[1] + o) for b, o in zip(boxes, offsets, strict=True)]
    lo = np.min([b[0] for b in shifted], axis=0)
    hi = np.max([b[1] for b in shifted], axis=0)
    size = float(max(np.max(hi - lo), 0.2))
    radius = float(np.clip(LINE_RADIUS * size, *LINE_RADIUS_RANGE))
    anim = animation.Animation(default_framerate=fps)
    labels = _labels(runs)
    meshes = _Meshes()
    legend = []
    for i, run in enumerate(runs):
        color = RUN_COLORS[i % len(RUN_COLORS)]
        _add_run(
            vis,
            anim,
            run,
            _RunStyle(f"run{i}", offsets[i], color, radius, MARKER_RADIUS * size),
            fps,
            viz_class,
            meshes,
            mg,
            tf,
        )
        legend.append((color, labels[i], run))
    _add_floor(vis, mg, tf, lo, hi)
    _drop_static_clips(anim)
    duration = max(_duration(run) for run in runs)
    # Every clip lasts the longest run plus the hold, so that all loop together.
    scene.clip_duration = duration + HOLD_AT_END
    vis.set_animation(anim, play=True)

    heading = title or runs[0].robot.name
    scene.title = f"trajscale replay: {heading}"
    scene.legend = _legend(heading, legend, offsets, axis)
    scene.setup = {
        "box": [lo.tolist(), hi.tolist()],
        "direction": _view_direction(axis, shifted).tolist(),
        "fill": CAMERA_FILL,
        "fov": CAMERA_FOV,
        "duration": duration,
        "hold": HOLD_AT_END,
        "runs": [f"run{i}" for i in range(len(runs))],
        "colors": [f"#{c:06x}" for c, _, _ in legend],
    }
    scene.setup["panels"], scene.setup["times"] = _panels(runs, fps)
    text = vis.static_html()
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise TrajscaleError(f"cannot write '{out}': {exc.strerror}") from None
    return out


def _duration(run) -> float:
    """Time [s] from the first to the last sample of a run."""
    return float(run.t[-1] - run.t[0]) if run.t.size else 0.0


# --------------------------------------------------------------------------
# Inputs and imports


def _as_runs(results) -> list:
    runs = [results] if hasattr(results, "robot") else list(results)
    if not runs:
        raise TrajscaleError("nothing to replay: no result given")
    return runs


def import_meshcat():
    """Import meshcat's modules for a replay.

    Returns:
        ``meshcat``, ``meshcat.geometry``, ``meshcat.animation`` and
        ``meshcat.transformations``.

    Raises:
        TrajscaleError: meshcat is missing, with how to install it.
    """
    try:
        with warnings.catch_warnings():
            # meshcat's server module, imported with it, uses a pyzmq API
            # that warns; a replay never starts that server.
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
            import meshcat.animation as animation
            import meshcat.geometry as mg
            import meshcat.transformations as tf
    except ImportError as exc:
        raise TrajscaleError(
            f"replays need meshcat, which cannot be imported ({exc})",
            hint='pip install "meshcat>=0.3"',
        ) from None
    return meshcat, mg, animation, tf


@functools.cache
def _visualizer_class():
    """Pinocchio's MeshcatVisualizer, with meshes sent as (simplified) triangles.

    Pinocchio embeds mesh files whole (a Panda's Collada files weigh 10 MB);
    this subclass sends the triangles Pinocchio already loaded instead,
    simplified to :data:`MESH_TRIANGLES` per robot when they are more.
    """
    import meshcat.geometry as mg
    from pinocchio.visualize import MeshcatVisualizer

    class _Visualizer(MeshcatVisualizer):
        #: The meshes, loaded and simplified once per replay.
        meshes: _Meshes
        #: Clustering cell of the meshes [m]; 0 keeps them as they are.
        mesh_cell = 0.0

        def loadMeshFromFile(self, geometry_object):  # noqa: N802 (overrides)
            tris = self.meshes.simplified(geometry_object, self.mesh_cell)
            if tris is None:
                return super().loadMeshFromFile(geometry_object)
            vertices, faces = tris
            # Pinocchio scales mesh nodes by meshScale; coal already did.
            scale = np.asarray(geometry_object.meshScale, dtype=float)
            return mg.TriangularMeshGeometry(vertices / scale, faces)

    return _Visualizer


# --------------------------------------------------------------------------
# One run


@dataclass(frozen=True)
class _RunStyle:
    """Where and how a run is drawn."""

    prefix: str  # meshcat path of the run
    offset: np.ndarray  # [m], the run's shift beside the others
    color: int  # 0xRRGGBB of its trace
    radius: float  # [m], of its trace tube
    marker: float  # [m], radius of the ball on the desired point


def _add_run(vis, anim, run, style, fps, viz_class, meshes, mg, tf) -> None:
    """Robot, paths and animation of one run under ``style.prefix``."""
    robot, prefix = run.robot, style.prefix
    geom = robot.visual_model()
    viz = viz_class(robot.model, visual_model=geom)
    viz.meshes = meshes
    viz.mesh_cell = meshes.cell(geom)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=f"{prefix}/robot")
    vis[prefix].set_transform(tf.translation_matrix(style.offset))
    viz.display(run.q[0])

    frames = tool_frames(robot)
    xs = np.linspace(0.0, run.path.x_final, LINE_POINTS)
    desired = frame_positions(robot, run.path.positions(xs), frames)
    step = max(1, int(math.ceil(run.q.shape[0] / LINE_POINTS)))
    rows = np.r_[np.arange(0, run.q.shape[0], step), run.q.shape[0] - 1]
    actual = frame_positions(robot, run.q[rows], frames)
    marker = mg.Sphere(style.marker)
    marker_material = mg.MeshPhongMaterial(color=style.color, opacity=0.6)
    for name in frames:
        vis[f"{prefix}/desired/{name}"].set_object(
            mg.Mesh(
                _tube(desired[name], 0.5 * style.radius),
                mg.MeshLambertMaterial(color=DESIRED_COLOR),
            )
        )
        vis[f"{prefix}/actual/{name}"].set_object(
            mg.Mesh(
                _tube(actual[name], style.radius),
                mg.MeshLambertMaterial(color=style.color, opacity=TRACE_OPACITY),
            )
        )
        vis[f"{prefix}/target/{name}"].set_object(marker, marker_material)

    idx = _frame_rows(run.t, fps)
    targets = frame_positions(robot, run.q_d[idx], frames)
    for k, row in enumerate(idx):
        with anim.at_frame(vis, k) as frame:
            viz.viewer = frame
            viz.display(run.q[row])
            for name in frames:
                frame[f"{prefix}/target/{name}"].set_transform(
                    tf.translation_matrix(targets[name][k])
                )
    viz.viewer = vis
    for name in frames:
        vis[f"{prefix}/target/{name}"].set_transform(
            tf.translation_matrix(targets[name][0])
        )


def _tube(points: np.ndarray, radius: float):
    """A tube of ``radius`` [m] along a polyline ``(n, 3)`` [m], built by three.js.

    The polyline is thinned first (:func:`_thin`, to a quarter of the
    radius); three.js sweeps a circle along a Catmull-Rom curve through the
    points that remain.
    """
    return _tube_class()(_thin(points, 0.25 * radius), radius)


def _thin(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Ramer-Douglas-Peucker thinning of a polyline ``(n, 3)`` [m].

    Consecutive duplicates go first; every dropped point lies within
    ``tolerance`` [m] of the segment between the kept points around it, and
    the ends are kept.
    """
    moved = np.r_[True, np.any(np.diff(points, axis=0) != 0.0, axis=1)]
    pts = points[moved]
    if pts.shape[0] < 3:
        return pts if pts.shape[0] >= 2 else np.vstack([pts, pts])
    keep = np.zeros(pts.shape[0], dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, pts.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = pts[b] - pts[a]
        rel = pts[a + 1 : b] - pts[a]
        length2 = float(seg @ seg)
        if length2 > 0.0:
            s = np.clip(rel @ seg / length2, 0.0, 1.0)
            dist = np.linalg.norm(rel - s[:, None] * seg, axis=1)
        else:
            dist = np.linalg.norm(rel, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tolerance:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return pts[keep]


@functools.cache
def _tube_class():
    """A meshcat geometry lowered to three.js' ``TubeGeometry``."""
    import meshcat.geometry as mg

    class _Tube(mg.Geometry):
        """A tube along a Catmull-Rom curve through ``points`` [m]."""

        def __init__(self, points: np.ndarray, radius: float) -> None:
            super().__init__()
            self.points = np.asarray(points, dtype=float)
            self.radius = float(radius)

        def lower(self, object_data):
            n = self.points.shape[0]
            segments = int(min(4 * LINE_POINTS, max(16, 3 * (n - 1))))
            return {
                "uuid": self.uuid,
                "type": "TubeGeometry",
                "path": {
                    "type": "CatmullRomCurve3",
                    "points": self.points.tolist(),
                    "closed": False,
                    "curveType": "centripetal",
                    "tension": 0.5,
                    "arcLengthDivisions": segments,
                },
                "tubularSegments": segments,
                "radius": self.radius,
                "radialSegments": LINE_SIDES,
                "closed": False,
            }

    return _Tube


def _add_floor(vis, mg, tf, lo: np.ndarray, hi: np.ndarray) -> None:
    """A floor under everything drawn, with a grid on it; meshcat's own go.

    meshcat's 20 m grid passes behind the camera, where software WebGL
    drops lines; this grid covers the floor only.
    """
    size = float(max(np.max(hi - lo), 0.2))
    margin = FLOOR_MARGIN * size
    z = min(float(lo[2]), 0.0) - 1e-3 * size
    thickness = 0.01 * size
    x0, x1 = float(lo[0]) - margin, float(hi[0]) + margin
    y0, y1 = float(lo[1]) - margin, float(hi[1]) + margin
    vis["floor/plate"].set_object(
        mg.Box([x1 - x0, y1 - y0, thickness]),
        mg.MeshLambertMaterial(color=FLOOR_COLOR),
    )
    vis["floor/plate"].set_transform(
        tf.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, z - thickness / 2])
    )
    step = _grid_step(max(x1 - x0, y1 - y0))
    xs = np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step
    ys = np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step
    h = z + 1e-3 * size
    ends = [[(x, y0, h), (x, y1, h)] for x in xs] + [
        [(x0, y, h), (x1, y, h)] for y in ys
    ]
    vis["floor/grid"].set_object(
        mg.LineSegments(
            mg.PointsGeometry(np.asarray(ends, dtype=np.float32).reshape(-1, 3).T),
            mg.LineBasicMaterial(color=FLOOR_GRID_COLOR),
        )
    )
    for hidden in ("/Grid", "/Axes"):
        vis[hidden].set_property("visible", False)


def _grid_step(extent: float) -> float:
    """A round grid spacing [m] (1, 2 or 5 times a power of ten) of 8-20 cells."""
    for power in range(-3, 4):
        for mantissa in (1.0, 2.0, 5.0):
            step = mantissa * 10.0**power
            if extent / step <= 20.0:
                return step
    return 1e4


def _drop_static_clips(anim) -> None:
    """Drop animation tracks that never change (a prismatic link's rotation).

    The static transform set before the animation already holds them; a
    clip left without tracks (the base, say) goes too.
    """
    for node, clip in list(anim.clips.items()):
        for name, track in list(clip.tracks.items()):
            if all(v == track.values[0] for v in track.values):
                del clip.tracks[name]
        if not clip.tracks:
            del anim.clips[node]


# --------------------------------------------------------------------------
# Meshes

# --------------------------------------------------------------------------
# Layout and camera


def _bounding_box(run) -> tuple[np.ndarray, np.ndarray]:
    """World box [m] swept by a run's robot geometry and tool frames."""
    import pinocchio as pin

    robot = run.robot
    model, geom = robot.model, robot.visual_model()
    data, gdata = model.createData(), geom.createData()
    rows = np.unique(np.linspace(0, run.q.shape[0] - 1, 25).astype(int))
    points = []
    for row in rows:
        q = run.q[row]
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        pin.updateFramePlacements(model, data)
        for obj, placement in zip(geom.geometryObjects, gdata.oMg, strict=True):
            corners = _local_corners(obj)
            points.append(corners @ placement.rotation.T + placement.translation)
        for name in tool_frames(robot):
            points.append(data.oMf[robot.frame_id(name)].translation[None, :])
    if not points:
        return np.zeros(3), np.zeros(3)
    allp = np.vstack(points)
    return allp.min(axis=0), allp.max(axis=0)


def _local_corners(obj) -> np.ndarray:
    """Corners of a geometry's box in its own frame [m] (its origin if none)."""
    try:
        obj.geometry.computeLocalAABB()
        box = obj.geometry.aabb_local
        lo, hi = np.asarray(box.min_), np.asarray(box.max_)
    except (AttributeError, RuntimeError):
        return np.zeros((1, 3))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return np.zeros((1, 3))
    return np.array(
        [
            [(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
            for i in (0, 1)
            for j in (0, 1)
            for k in (0, 1)
        ]
    )


def _layout(boxes) -> tuple[int, list[np.ndarray]]:
    """Side-by-side offsets [m]: along the horizontal axis the robots are thinner."""
    extent = np.max([hi - lo for lo, hi in boxes], axis=0)
    axis = 0 if extent[0] < extent[1] else 1
    spacing = extent[axis] + max(0.2, 0.15 * max(extent[0], extent[1]))
    offsets = []
    shift = 0.0
    for i, (lo, _hi) in enumerate(boxes):
        offset = np.zeros(3)
        if i:
            # Align the boxes' low sides, so unequal robots also stand apart.
            offset[axis] = shift + boxes[0][0][axis] - lo[axis]
        offsets.append(offset)
        shift += spacing
    return axis, offsets


def _view_direction(axis: int, boxes) -> np.ndarray:
    """Unit vector from the scene's centre towards the initial eye (world, z up).

    The eye faces the side-by-side axis, so that the runs stand from left to
    right in order, raised by :data:`CAMERA_ELEVATION` (up to
    :data:`CAMERA_ELEVATION_FLAT` for a scene much wider than it is high)
    and turned by up to
    :data:`CAMERA_AZIMUTH`, as far as the runs' boxes (``(lo, hi)`` [m],
    shifted) stay apart on the screen (not turned if they never do).
    """
    # Seen from +x, +y points right; seen from -y, +x points right.
    front = 0.0 if axis == 1 else -math.pi / 2.0
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    flatness = 1.0 - 2.0 * (hi[2] - lo[2]) / max(float(np.max(hi[:2] - lo[:2])), 1e-9)
    elevation = math.radians(
        CAMERA_ELEVATION
        + (CAMERA_ELEVATION_FLAT - CAMERA_ELEVATION)
        * float(np.clip(flatness, 0.0, 1.0))
    )
    size = max(float(np.max(hi - lo)) for lo, hi in boxes)
    best = (-math.inf, None)
    for degrees in (1.0, -1.0, 2 / 3, -2 / 3, 1 / 3, -1 / 3, 0.0):
        azimuth = front + math.radians(degrees * CAMERA_AZIMUTH)
        back = np.array(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ]
        )
        right = np.cross([0.0, 0.0, 1.0], back)
        gaps = [
            _extent_along(b, right)[0] - _extent_along(a, right)[1]
            for a, b in zip(boxes[:-1], boxes[1:], strict=True)
        ]
        gap = min(gaps, default=math.inf)
        if gap >= 0.05 * size:
            return back
        best = max(best, (gap, back), key=lambda item: item[0])
    return best[1]


def _extent_along(box, direction: np.ndarray) -> tuple[float, float]:
    """Smallest and largest ``corner . direction`` of a box ``(lo, hi)``."""
    lo, hi = box
    values = [
        float(np.dot([x, y, z], direction))
        for x in (lo[0], hi[0])
        for y in (lo[1], hi[1])
        for z in (lo[2], hi[2])
    ]
    return min(values), max(values)


# --------------------------------------------------------------------------
# Legend and strip charts


def _labels(runs) -> list[str]:
    labels = [
        "with the filter" if run.use_filter else "without the filter" for run in runs
    ]
    for label in set(labels):
        if labels.count(label) > 1:
            k = 0
            for i, other in enumerate(labels):
                if other == label:
                    k += 1
                    labels[i] = f"{label} ({k})"
    return labels


def _legend(heading: str, legend, offsets, axis) -> str:
    """The side panel's legend: per run, its trace colour and its errors."""
    lines = [f"<h1>{html.escape(heading)}</h1>"]
    where = ("left", "right") if len(legend) == 2 else None
    for i, (color, label, run) in enumerate(legend):
        side = f" ({where[i]})" if where else ""
        errors = []
        e_tool = run.metrics.get("e_tool_max")
        if e_tool is not None:
            errors.append(f"max tool error {e_tool:.3g} m")
        e_max = run.metrics.get("e_max")
        if e_max is not None:
            unit = run.robot.units()[0]
            errors.append(f"max joint-space path error {e_max:.3g} {unit}")
        detail = f": {'; '.join(errors)}" if errors else ""
        lines.append(
            f'<p><span class="swatch" style="background:#{color:06x}"></span>'
            f"<b>{html.escape(label)}{side}</b>{html.escape(detail)}</p>"
        )
    lines.append(
        f'<p><span class="swatch" style="background:#{DESIRED_COLOR:06x}"></span>'
        "desired path of the tool, inside each run's translucent actual trace; "
        "a ball marks the desired point Gamma(x(t))</p>"
    )
    if len(offsets) > 1:
        name = "xyz"[axis]
        shifts = ", ".join(f"{o[axis]:.2f}" for o in offsets)
        lines.append(
            f'<p class="note">Runs drawn side by side, shifted along {name} by '
            f"{shifts} m.</p>"
        )
    return "\n".join(lines)
