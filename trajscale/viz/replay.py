"""A meshcat replay of scaling runs, written as one self-contained HTML file.

:func:`write_replay` draws, for each run, the robot's visual geometry
(through Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer`), the
desired path of each tool frame of :attr:`Robot.tool_frames` (forward
kinematics of ``Gamma`` on a fine grid of ``x``), the actual trace of that
frame (forward kinematics of the simulated ``q``) and a marker on the
desired point ``Gamma(x(t))``; a meshcat animation plays the motion in real
time. Several runs (typically with and without the filter) stand side by
side, each under its own meshcat prefix, with its own trace colour.

The page is built in-process: a :class:`meshcat.Visualizer` is given a
window that records the scene instead of sending it to a meshcat server
(meshcat's default window starts a ZeroMQ/tornado server subprocess and
prints its URL), and its :meth:`~meshcat.Visualizer.static_html` embeds
meshcat's JavaScript and the scene, so the file opens offline.
"""

from __future__ import annotations

import base64
import functools
import html
import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import TrajscaleError

if TYPE_CHECKING:
    from ..scaling import ScalingResult

__all__ = ["import_meshcat", "write_replay"]

#: Animation frame rate of a replay [frames/s]; the 1 kHz series is subsampled.
REPLAY_FPS = 40.0
#: Points per drawn line (desired path, actual trace).
LINE_POINTS = 2000
#: Triangles per robot above which meshes are simplified (vertex clustering).
MESH_TRIANGLES = 40_000
#: Trace colours of successive runs (0xRRGGBB): blue, red, green, purple, ...
RUN_COLORS = (0x1F77B4, 0xD62728, 0x2CA02C, 0x9467BD, 0xFF7F0E, 0x8C564B)
#: Colour of the desired paths.
DESIRED_COLOR = 0x303030
#: Radius of the marker on the desired point [m].
MARKER_RADIUS = 0.02
#: Vertical field of view of meshcat's default camera [deg].
_CAMERA_FOV = 75.0
#: Elevation of the initial camera above the horizontal [deg].
_CAMERA_ELEVATION = 40.0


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
    anim = animation.Animation(default_framerate=fps)
    labels = _labels(runs)
    meshes = _Meshes()
    legend = []
    for i, run in enumerate(runs):
        color = RUN_COLORS[i % len(RUN_COLORS)]
        _add_run(
            vis, anim, run, f"run{i}", offsets[i], color, fps, viz_class, meshes, mg, tf
        )
        legend.append((color, labels[i], run))
    _drop_static_clips(anim)
    vis.set_animation(anim, play=True, repetitions=1)
    _set_camera(vis, tf, boxes, offsets, axis)

    heading = title or runs[0].robot.name
    scene.title = f"trajscale replay: {heading}"
    scene.overlay = _overlay(heading, legend, offsets, axis)
    text = vis.static_html()
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise TrajscaleError(f"cannot write '{out}': {exc.strerror}") from None
    return out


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
# The scene, recorded in-process


class _StaticScene:
    """A meshcat window that keeps the scene and writes it as one HTML page.

    It stands in for meshcat's ZeroMQ window: :meth:`send` takes the same
    commands and keeps the latest object, transform and properties of each
    path (as meshcat's server does); :meth:`get_scene` returns the page that
    :meth:`meshcat.Visualizer.static_html` hands back.

    Attributes:
        title: The page title.
        overlay: HTML shown over the 3D view (the legend).
    """

    def __init__(self) -> None:
        self.title = "trajscale replay"
        self.overlay = ""
        self._objects: dict[str, bytes] = {}
        self._properties: dict[tuple[str, str], bytes] = {}
        self._transforms: dict[str, bytes] = {}
        self._animation: bytes | None = None

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        kind, path = data["type"], data.get("path", "")
        packed = umsgpack.packb(data, force_float_precision="single")
        if kind == "set_object":
            self._objects[path] = packed
        elif kind == "set_transform":
            self._transforms[path] = packed
        elif kind == "set_property":
            self._properties[(path, data["property"])] = packed
        elif kind == "set_animation":
            self._animation = packed
        elif kind == "delete":
            for table in (self._objects, self._transforms):
                for key in [k for k in table if _under(k, path)]:
                    del table[key]
            for key in [k for k in self._properties if _under(k[0], path)]:
                del self._properties[key]

    def get_scene(self) -> str:
        import meshcat

        js = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        commands = [
            *self._objects.values(),
            *self._properties.values(),
            *self._transforms.values(),
        ]
        if self._animation is not None:
            commands.append(self._animation)
        encoded = ",\n".join(
            f'"{base64.b64encode(c).decode("ascii")}"' for c in commands
        )
        return _PAGE.format(
            title=html.escape(self.title),
            overlay=self.overlay,
            meshcat_js=js.read_text(encoding="utf-8"),
            commands=encoded,
        )


def _under(path: str, root: str) -> bool:
    root = root.rstrip("/")
    return not root or path == root or path.startswith(root + "/")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#legend {{
  position: absolute; left: 10px; top: 10px; max-width: 42em;
  padding: 8px 12px; background: rgba(255, 255, 255, 0.85);
  font: 13px sans-serif; color: #222; border-radius: 4px;
  pointer-events: none;
}}
#legend h1 {{ font-size: 15px; margin: 0 0 6px 0; }}
#legend .swatch {{
  display: inline-block; width: 22px; height: 4px; margin-right: 6px;
  vertical-align: middle;
}}
#legend p {{ margin: 3px 0; }}
#legend .note {{ color: #555; font-size: 12px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="legend">{overlay}</div>
<script>
{meshcat_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{commands}
];
for (const text of commands) {{
  const bin = atob(text);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) {{ bytes[i] = bin.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


# --------------------------------------------------------------------------
# One run


def _add_run(
    vis, anim, run, prefix, offset, color, fps, viz_class, meshes, mg, tf
) -> None:
    """Robot, lines and animation of one run under ``prefix``."""
    robot = run.robot
    geom = robot.visual_model()
    viz = viz_class(robot.model, visual_model=geom)
    viz.meshes = meshes
    viz.mesh_cell = meshes.cell(geom)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=f"{prefix}/robot")
    vis[prefix].set_transform(tf.translation_matrix(offset))
    viz.display(run.q[0])

    frames = _tool_frames(robot)
    xs = np.linspace(0.0, run.path.x_final, LINE_POINTS)
    desired = _frame_positions(robot, run.path.positions(xs), frames)
    step = max(1, int(math.ceil(run.q.shape[0] / LINE_POINTS)))
    rows = np.r_[np.arange(0, run.q.shape[0], step), run.q.shape[0] - 1]
    actual = _frame_positions(robot, run.q[rows], frames)
    marker = mg.Sphere(MARKER_RADIUS)
    marker_material = mg.MeshPhongMaterial(color=color, opacity=0.6)
    for name in frames:
        vis[f"{prefix}/desired/{name}"].set_object(
            mg.Line(
                mg.PointsGeometry(desired[name].T.astype(np.float32)),
                mg.LineBasicMaterial(color=DESIRED_COLOR, linewidth=2),
            )
        )
        vis[f"{prefix}/actual/{name}"].set_object(
            mg.Line(
                mg.PointsGeometry(actual[name].T.astype(np.float32)),
                mg.LineBasicMaterial(color=color, linewidth=2),
            )
        )
        vis[f"{prefix}/target/{name}"].set_object(marker, marker_material)

    idx = _frame_rows(run.t, fps)
    targets = _frame_positions(robot, run.q_d[idx], frames)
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


def _tool_frames(robot) -> list[str]:
    """The frames whose paths are drawn: the tools (else the model's last frame)."""
    model = robot.model
    frames = list(robot.tool_frames or [model.frames[len(model.frames) - 1].name])
    for name in frames:
        robot.frame_id(name)  # an unknown frame fails here, naming the frames
    return frames


def _frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Rows of the series shown at frames ``k / fps`` (real time)."""
    if t.size < 2:
        return np.zeros(1, dtype=int)
    period = float(t[1] - t[0])
    duration = float(t[-1] - t[0])
    n_frames = int(math.floor(duration * fps + 1e-9)) + 1
    rows = np.rint(np.arange(n_frames) / (fps * period)).astype(int)
    return np.minimum(rows, t.size - 1)


def _frame_positions(robot, qs: np.ndarray, frames: list[str]) -> dict:
    """World positions [m] of ``frames`` at each row of ``qs``, ``(len, 3)``."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    ids = {name: robot.frame_id(name) for name in frames}
    out = {name: np.empty((qs.shape[0], 3)) for name in frames}
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        for name, fid in ids.items():
            out[name][k] = data.oMf[fid].translation
    return out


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


def _triangles(geometry_object):
    """Vertices [m] and faces of a loaded mesh, or ``None`` if not a mesh."""
    geom = geometry_object.geometry
    if not (hasattr(geom, "num_tris") and hasattr(geom, "tri_indices")):
        return None
    if geom.num_tris == 0:
        return None
    vertices = np.asarray(geom.vertices(), dtype=float)
    faces = np.empty((geom.num_tris, 3), dtype=np.int64)
    for k in range(geom.num_tris):
        tri = geom.tri_indices(k)
        faces[k] = (tri[0], tri[1], tri[2])
    return vertices, faces


def _cluster(vertices: np.ndarray, faces: np.ndarray, cell: float):
    """Simplify a mesh by merging the vertices of each cubic cell of side ``cell``.

    Faces that collapse or repeat are dropped. ``cell = 0`` keeps the mesh.
    """
    if cell <= 0.0:
        return vertices, faces
    cells = np.floor(vertices / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse = np.unique(keys, return_inverse=True)
    counts = np.bincount(inverse)
    merged = np.stack(
        [np.bincount(inverse, weights=vertices[:, j]) / counts for j in range(3)],
        axis=1,
    )
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    f = f[keep]
    g = np.sort(f, axis=1)
    n = np.int64(counts.size)
    _, first = np.unique((g[:, 0] * n + g[:, 1]) * n + g[:, 2], return_index=True)
    return merged, f[np.sort(first)]


class _Meshes:
    """The robots' meshes as triangles, loaded and simplified once per replay."""

    def __init__(self) -> None:
        self._raw: dict = {}
        self._simplified: dict = {}

    @staticmethod
    def _key(obj):
        path = obj.meshPath
        if path and path not in ("BOX", "SPHERE", "CYLINDER", "CAPSULE", "CONE"):
            return (path, tuple(np.asarray(obj.meshScale, dtype=float)))
        return id(obj.geometry)

    def triangles(self, obj):
        """Vertices [m] and faces of a mesh (``None`` for a primitive)."""
        key = self._key(obj)
        if key not in self._raw:
            self._raw[key] = _triangles(obj)
        return self._raw[key]

    def simplified(self, obj, cell: float):
        """:meth:`triangles` clustered on cubes of side ``cell`` [m]."""
        key = (self._key(obj), cell)
        if key not in self._simplified:
            tris = self.triangles(obj)
            self._simplified[key] = None if tris is None else _cluster(*tris, cell)
        return self._simplified[key]

    def cell(self, geom_model) -> float:
        """Clustering cell [m] that brings a robot to :data:`MESH_TRIANGLES`."""
        objects = [
            obj for obj in geom_model.geometryObjects if self.triangles(obj) is not None
        ]
        total = sum(self.triangles(obj)[1].shape[0] for obj in objects)
        if total <= MESH_TRIANGLES:
            return 0.0
        cell = 1e-3
        while cell < 0.1:
            kept = sum(self.simplified(obj, cell)[1].shape[0] for obj in objects)
            if kept <= MESH_TRIANGLES:
                break
            cell *= 2.0**0.25
        return cell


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
        for name in _tool_frames(robot):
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


def _set_camera(vis, tf, boxes, offsets, axis) -> None:
    """Aim meshcat's camera at all the runs, the offset axis pointing right."""
    lo = np.min([b[0] + o for b, o in zip(boxes, offsets, strict=True)], axis=0)
    hi = np.max([b[1] + o for b, o in zip(boxes, offsets, strict=True)], axis=0)
    center = (lo + hi) / 2.0
    size = float(max(np.max(hi - lo), 0.5))
    distance = 0.75 * size / math.tan(math.radians(_CAMERA_FOV / 2.0))
    # Seen from +x, +y points right; seen from -y, +x points right.
    horizontal = np.array([1.0, 0.0, 0.0]) if axis == 1 else np.array([0.0, -1.0, 0.0])
    elev = math.radians(_CAMERA_ELEVATION)
    eye = distance * (
        math.cos(elev) * horizontal + np.array([0.0, 0.0, math.sin(elev)])
    )
    vis["/Cameras/default"].set_transform(tf.translation_matrix(center))
    # The camera node is y-up: (x, y, z) of the world is (x, z, -y) there.
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(eye[0]), float(eye[2]), float(-eye[1])]
    )


# --------------------------------------------------------------------------
# Legend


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


def _overlay(heading: str, legend, offsets, axis) -> str:
    lines = [f"<h1>{html.escape(heading)}</h1>"]
    where = ("left", "right") if len(legend) == 2 else None
    for i, (color, label, run) in enumerate(legend):
        unit = run.robot.units()[0]
        e_max = run.metrics.get("e_max")
        err = f", max path error {e_max:.3g} {unit}" if e_max is not None else ""
        side = f" ({where[i]})" if where else ""
        lines.append(
            f'<p><span class="swatch" style="background:#{color:06x}"></span>'
            f"actual tool trace, {html.escape(label)}{side}{html.escape(err)}</p>"
        )
    lines.append(
        f'<p><span class="swatch" style="background:#{DESIRED_COLOR:06x}"></span>'
        "desired path; a translucent ball marks the desired point Gamma(x(t))</p>"
    )
    if len(offsets) > 1:
        name = "xyz"[axis]
        shifts = ", ".join(f"{o[axis]:.2f}" for o in offsets)
        lines.append(
            f'<p class="note">Runs drawn side by side, shifted along {name} by '
            f"{shifts} m. Animation controls: Animations &gt; default (top "
            "right): play, pause, reset, time, timeScale.</p>"
        )
    else:
        lines.append(
            '<p class="note">Animation controls: Animations &gt; default (top '
            "right): play, pause, reset, time, timeScale.</p>"
        )
    return "\n".join(lines)
