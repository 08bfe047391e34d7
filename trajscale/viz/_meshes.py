"""The replay's robot meshes: loaded as triangles and simplified, once per replay."""

from __future__ import annotations

import numpy as np

#: Triangles per robot above which meshes are simplified (vertex clustering).
MESH_TRIANGLES = 40_000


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
