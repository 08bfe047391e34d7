"""Joint-space paths ``q = Gamma(x)`` with exact derivatives.

A :class:`Path` maps the path parameter ``x`` in ``[0, x_final]`` [path
units] to joint positions [m or rad], and gives ``Gamma'(x)`` [joint units
per path unit], ``Gamma''(x)`` [joint units per path unit^2] and, for the
third-order scaling (joint jerk), ``Gamma'''(x)`` [joint units per path
unit^3] exactly.
Every path extends smoothly a little beyond its ends (the paper's run
overshoots ``x_final`` slightly); only ``[0, x_final]`` is checked against the
joint position limits.

New path types are one class here plus a name in :data:`JOINT_PATH_TYPES`
(Cartesian ones live in :mod:`trajscale.cartesian`).
"""

from __future__ import annotations

import abc
import bisect
import contextlib
import math
import os
from collections.abc import Sequence

import numpy as np

from ._compiled import period as _period
from .exceptions import PathError

__all__ = ["Ellipse", "JOINT_PATH_TYPES", "Path", "Segment", "Spline", "Stacked"]


class Path(abc.ABC):
    """A joint-space path ``Gamma: [0, x_final] -> R^n``.

    Attributes:
        x_final: End of the path parameter [path units].
        n: Number of joints.
    """

    x_final: float
    n: int

    @abc.abstractmethod
    def evaluate(self, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Gamma(x)``, ``Gamma'(x)``, ``Gamma''(x)`` at one parameter value.

        Args:
            x: Path parameter [path units].

        Returns:
            Three arrays of shape ``(n,)``: position [joint units], first and
            second derivative with respect to ``x``.
        """

    def sample(self, xs: Sequence[float] | np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`evaluate` at many points; arrays of shape ``(len(xs), n)``."""
        rows = [self.evaluate(float(x)) for x in np.asarray(xs, dtype=float)]
        return tuple(np.array([row[i] for row in rows]) for i in range(3))

    def positions(self, xs: Sequence[float] | np.ndarray) -> np.ndarray:
        """``Gamma(xs)``, shape ``(len(xs), n)`` [joint units]."""
        return self.sample(xs)[0]

    def third(self, xs: Sequence[float] | np.ndarray) -> np.ndarray:
        """``Gamma'''(xs)``, shape ``(len(xs), n)`` [joint units per path unit^3].

        The built-in paths give it exactly; this default, for a path that
        defines only :meth:`evaluate`, takes central differences of
        ``Gamma''`` (step ``1e-4 x_final``): exact for cubics, second-order
        accurate otherwise.
        """
        xs = np.asarray(xs, dtype=float)
        h = 1e-4 * self.x_final
        return (self.sample(xs + h)[2] - self.sample(xs - h)[2]) / (2.0 * h)

    def check_limits(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        joint_names: Sequence[str] | None = None,
        samples: int = 2001,
    ) -> None:
        """Check ``Gamma`` on ``[0, x_final]`` against joint position limits.

        Args:
            lower: Lower joint limits [joint units]; ``-inf`` for none.
            upper: Upper joint limits [joint units].
            joint_names: Names for the message.
            samples: Number of evenly spaced parameter values checked.

        Raises:
            PathError: Naming the first joint that leaves its limits, where
                and by how much.
        """
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        if lower.shape != (self.n,):
            raise PathError(
                f"the path has {self.n} joints but the robot has {lower.size}",
                key="path",
                hint="give one value per robot joint in every path vector",
            )
        xs = np.linspace(0.0, self.x_final, samples)
        q = self.positions(xs)
        over = q - upper
        under = lower - q
        worst = np.maximum(over, under)
        if np.all(worst <= 1e-12):
            return
        k, j = np.unravel_index(np.argmax(worst), worst.shape)
        name = joint_names[j] if joint_names is not None else f"joint {j}"
        side = "upper" if over[k, j] >= under[k, j] else "lower"
        limit = upper[j] if side == "upper" else lower[j]
        raise PathError(
            f"the path leaves the {side} position limit of {name}: "
            f"q = {q[k, j]:.6g} at x = {xs[k]:.6g}, limit {limit:.6g}",
            key="path",
            hint="move or shrink the path, or set robot.limits.position_" + side,
        )


def _floats(value, key: str, what: str) -> np.ndarray:
    """``value`` as a float array, or a :class:`PathError` naming ``key``."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise PathError(f"expected {what}, got {value!r}", key=key) from None


def _vector(name: str, value, n: int | None = None) -> np.ndarray:
    want = f"a list of {n} numbers" if n else "a list of numbers"
    arr = _floats(value, f"path.{name}", want)
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.size != n):
        raise PathError(f"expected {want}, got {value!r}", key=f"path.{name}")
    if not np.all(np.isfinite(arr)):
        raise PathError(f"values must be finite, got {value!r}", key=f"path.{name}")
    return arr


def _x_final(value: float) -> float:
    x_final = _floats(value, "path.x_final", "a number > 0")
    if x_final.ndim != 0:
        raise PathError(f"expected a number > 0, got {value!r}", key="path.x_final")
    x_final = float(x_final)
    if not (math.isfinite(x_final) and x_final > 0.0):
        raise PathError(f"x_final must be > 0, got {value!r}", key="path.x_final")
    return x_final


class Ellipse(Path):
    """``Gamma(x) = center + axis_a cos(x) + axis_b sin(x)``.

    The paper's Section IV path is ``center = [0.4, 0]``,
    ``axis_a = [-0.4, 0]``, ``axis_b = [0, 0.8]`` on ``[0, 2 pi]``.

    Args:
        center: Centre [joint units], one per joint.
        axis_a: Semi-axis along ``cos(x)`` [joint units].
        axis_b: Semi-axis along ``sin(x)`` [joint units].
        x_final: End of the parameter, an angle [rad]; ``2 pi`` closes it.
    """

    def __init__(self, center, axis_a, axis_b, x_final: float = 2.0 * math.pi):
        self.center = _vector("center", center)
        self.n = self.center.size
        self.axis_a = _vector("axis_a", axis_a, self.n)
        self.axis_b = _vector("axis_b", axis_b, self.n)
        self.x_final = _x_final(x_final)
        # [Gamma; Gamma'; Gamma''] = offset + basis @ [cos x, sin x]: one product.
        a, b = self.axis_a, self.axis_b
        self._basis = np.stack([np.r_[a, b, -a], np.r_[b, -a, -b]], axis=1)
        self._offset = np.r_[self.center, np.zeros(2 * self.n)]

    def evaluate(self, x):
        if _period is not None:  # compiled: _py_evaluate's numbers, a tenth the cost
            return _period.ellipse_evaluate(self.center, self.axis_a, self.axis_b, x)
        return self._py_evaluate(x)

    def _py_evaluate(self, x):
        out = self._offset + self._basis @ (math.cos(x), math.sin(x))
        n = self.n
        return out[:n], out[n : 2 * n], out[2 * n :]

    def sample(self, xs):
        xs = np.asarray(xs, dtype=float)[:, None]
        c, s = np.cos(xs), np.sin(xs)
        a, b = self.axis_a, self.axis_b
        return self.center + a * c + b * s, b * c - a * s, -(a * c + b * s)

    def third(self, xs):
        xs = np.asarray(xs, dtype=float)[:, None]
        return self.axis_a * np.sin(xs) - self.axis_b * np.cos(xs)  # -Gamma'


class Segment(Path):
    """The straight joint-space segment from ``start`` to ``end``.

    ``Gamma(x) = start + (end - start) x / x_final``.

    Args:
        start: Joint positions at ``x = 0`` [joint units].
        end: Joint positions at ``x = x_final`` [joint units].
        x_final: End of the parameter [path units].
    """

    def __init__(self, start, end, x_final: float = 1.0):
        self.start = _vector("start", start)
        self.n = self.start.size
        self.end = _vector("end", end, self.n)
        self.x_final = _x_final(x_final)
        self._slope = (self.end - self.start) / self.x_final
        if not np.any(self._slope):
            raise PathError("start and end are the same point", key="path.end")
        self._zero = np.zeros(self.n)

    def evaluate(self, x):
        return self.start + self._slope * x, self._slope.copy(), self._zero.copy()

    def sample(self, xs):
        xs = np.asarray(xs, dtype=float)[:, None]
        m = xs.shape[0]
        return (
            self.start + self._slope * xs,
            np.tile(self._slope, (m, 1)),
            np.zeros((m, self.n)),
        )

    def third(self, xs):
        return np.zeros((np.asarray(xs).shape[0], self.n))


class Spline(Path):
    """A cubic spline through joint-space waypoints (C2, exact).

    Knots are placed by cumulative chord length, scaled to ``[0, x_final]``,
    so ``x`` runs about evenly along the curve. Beyond the ends the end
    cubics are continued.

    End conditions: ``"natural"`` (``Gamma'' = 0`` at both ends, the
    default) keeps ``Gamma'`` nonzero at the ends of a few waypoints;
    ``"not-a-knot"`` (``Gamma'''`` continuous at the second and last but one
    knots) follows a sampled smooth curve without the end artefact of the
    natural condition, whose ``Gamma''`` must fall to zero in one segment
    (which is what the joint jerk sees). It needs four waypoints or more.

    Args:
        waypoints: At least two points, each with one value per joint
            [joint units]; consecutive points must differ.
        x_final: End of the parameter [path units].
        knots: Optional explicit knot parameters, increasing, from 0 to
            ``x_final``, one per waypoint.
        ends: ``"natural"`` or ``"not-a-knot"``.
    """

    def __init__(
        self, waypoints, x_final: float = 1.0, knots=None, ends: str = "natural"
    ):
        pts = _floats(
            waypoints, "path.waypoints", "a list of joint vectors of equal length"
        )
        if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] == 0:
            raise PathError(
                "waypoints must be a list of at least 2 joint vectors, "
                f"got {waypoints!r}",
                key="path.waypoints",
            )
        if not np.all(np.isfinite(pts)):
            raise PathError("waypoints must be finite", key="path.waypoints")
        self.n = pts.shape[1]
        self.x_final = _x_final(x_final)
        if knots is None:
            with np.errstate(all="ignore"):  # overflow: caught below
                chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            if np.any(chord == 0.0):
                k = int(np.flatnonzero(chord == 0.0)[0])
                raise PathError(
                    f"waypoints {k} and {k + 1} are the same point",
                    key="path.waypoints",
                )
            with np.errstate(all="ignore"):
                s = np.r_[0.0, np.cumsum(chord)]
                knots = s / s[-1] * self.x_final
        else:
            knots = _floats(knots, "path.knots", "a list of numbers")
            if (
                knots.shape != (pts.shape[0],)
                or not np.all(np.isfinite(knots))
                or np.any(np.diff(knots) <= 0)
                or abs(knots[0]) > 1e-12
                or abs(knots[-1] - self.x_final) > 1e-9 * self.x_final
            ):
                raise PathError(
                    "knots must increase from 0 to x_final, one per waypoint",
                    key="path.knots",
                )
        if ends not in _ENDS or (ends == "not-a-knot" and pts.shape[0] < 4):
            raise PathError(
                f"ends must be 'natural' or 'not-a-knot' (with 4 waypoints or "
                f"more), got {ends!r} with {pts.shape[0]} waypoints",
                key="path.ends",
            )
        self.ends = ends
        self.waypoints = pts
        self.knots = knots
        coef = None
        if np.all(np.isfinite(knots)):
            with np.errstate(all="ignore"), contextlib.suppress(np.linalg.LinAlgError):
                coef = _cubic(knots, pts, ends)  # (segments, 4, n)
        if coef is None or not np.all(np.isfinite(coef)):
            raise PathError(
                "the spline through these waypoints overflows",
                key="path.waypoints",
                hint="give joint positions of a sensible size [m or rad]",
            )
        self._coef = np.ascontiguousarray(coef, dtype=float)
        self._coef_seg = list(coef)  # one (4, n) block per segment
        self._knots_c = np.ascontiguousarray(knots, dtype=float)
        self._breaks = knots.tolist()

    @classmethod
    def from_config(
        cls,
        waypoints=None,
        waypoints_file: str | None = None,
        x_final: float = 1.0,
        knots=None,
        ends: str = "natural",
        robot=None,
        base_dir=None,
    ) -> Spline:
        """From YAML: ``waypoints`` inline, or a ``waypoints_file``.

        Args:
            waypoints: At least two points, each with one value per joint
                [joint units]; consecutive points must differ.
            waypoints_file: A ``.csv`` file (a waypoint a row, an optional
                header of joint names) or a ``.npy`` array of them, as a
                planner exports; relative to the config's folder
                (:func:`trajscale.trajectory.read_waypoints`).
            x_final: End of the parameter [path units].
            knots: Optional explicit knot parameters, increasing, from 0 to
                ``x_final``, one per waypoint.
            ends: ``"natural"`` or ``"not-a-knot"``.
            robot: The robot, whose joint names a file's header may give.
            base_dir: The config's folder.
        """
        if (waypoints is None) == (waypoints_file is None):
            raise PathError(
                "give either waypoints or a waypoints_file",
                key="path.waypoints",
                hint="waypoints: [[...], ...] inline, or waypoints_file: FILE",
            )
        if waypoints_file is not None:
            from .trajectory import read_waypoints

            file = os.path.join(base_dir or "", os.path.expanduser(waypoints_file))
            names = robot.joint_names if robot is not None else None
            waypoints = read_waypoints(file, names)
        return cls(waypoints, x_final=x_final, knots=knots, ends=ends)

    def _segment(self, x: float) -> int:
        i = bisect.bisect_right(self._breaks, x) - 1
        return min(max(i, 0), len(self._breaks) - 2)

    def evaluate(self, x):
        if _period is not None:  # compiled: _py_evaluate's numbers, a tenth the cost
            return _period.spline_evaluate(self._coef, self._knots_c, x)
        return self._py_evaluate(x)

    def _py_evaluate(self, x):
        i = self._segment(x)
        t = x - self._breaks[i]
        t2 = t * t
        # Rows: the monomials 1, t, t^2, t^3 and their first two derivatives
        # (a flat tuple is cheaper to convert than nested lists).
        powers = np.array(
            (1.0, t, t2, t2 * t, 0.0, 1.0, 2.0 * t, 3.0 * t2, 0.0, 0.0, 2.0, 6.0 * t)
        ).reshape(3, 4)
        out = powers @ self._coef_seg[i]
        return out[0], out[1], out[2]

    def _segments(self, xs: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.knots, xs, side="right") - 1
        return np.clip(idx, 0, len(self.knots) - 2)

    def sample(self, xs):
        xs = np.asarray(xs, dtype=float)
        idx = self._segments(xs)
        t = (xs - self.knots[idx])[:, None]
        c = self._coef[idx]
        c0, c1, c2, c3 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
        return (
            c0 + t * (c1 + t * (c2 + t * c3)),
            c1 + t * (2.0 * c2 + 3.0 * t * c3),
            2.0 * c2 + 6.0 * t * c3,
        )

    def third(self, xs):
        """``Gamma'''``: constant on each segment, it jumps at the knots."""
        return 6.0 * self._coef[self._segments(np.asarray(xs, dtype=float)), 3]


_ENDS = ("natural", "not-a-knot")


def _cubic(knots: np.ndarray, pts: np.ndarray, ends: str) -> np.ndarray:
    """Per-segment power coefficients of the cubic spline through ``pts``.

    Returns an array ``(m - 1, 4, n)``: on segment ``i``,
    ``S(x) = c0 + c1 t + c2 t^2 + c3 t^3`` with ``t = x - knots[i]``. The
    second derivatives at the knots solve the usual tridiagonal system
    (a Thomas sweep, linear in the number of knots), with the end rows of
    ``ends``.
    """
    m = knots.size
    h = np.diff(knots)
    slopes = np.diff(pts, axis=0) / h[:, None]
    second = np.zeros_like(pts)  # S'' at the knots
    if m > 2:
        k = m - 2  # interior unknowns S''_1 .. S''_{m-2}
        sub = h[:-1].copy()  # coefficient of S''_{i-1} in row i
        diag = 2.0 * (h[:-1] + h[1:])
        sup = h[1:].copy()  # of S''_{i+1}
        rhs = 6.0 * (slopes[1:] - slopes[:-1])
        if ends == "not-a-knot":
            # S''_0 = (1 + h0/h1) S''_1 - (h0/h1) S''_2, and the mirror at the end.
            r0, r1 = h[0] / h[1], h[-1] / h[-2]
            diag[0] += h[0] * (1.0 + r0)
            sup[0] -= h[0] * r0
            diag[-1] += h[-1] * (1.0 + r1)
            sub[-1] -= h[-1] * r1
        second[1:-1] = _tridiagonal(sub, diag, sup, rhs, k)
        if ends == "not-a-knot":
            second[0] = (1.0 + r0) * second[1] - r0 * second[2]
            second[-1] = (1.0 + r1) * second[-2] - r1 * second[-3]
    c0 = pts[:-1]
    c2 = second[:-1] / 2.0
    c3 = (second[1:] - second[:-1]) / (6.0 * h[:, None])
    c1 = slopes - h[:, None] * (2.0 * second[:-1] + second[1:]) / 6.0
    return np.stack([c0, c1, c2, c3], axis=1)


def _tridiagonal(sub, diag, sup, rhs, k: int) -> np.ndarray:
    """Solve the ``k x k`` tridiagonal system, right-hand sides ``(k, n)``.

    ``sub[i]`` multiplies unknown ``i - 1`` in row ``i`` (``sub[0]`` unused),
    ``sup[i]`` unknown ``i + 1`` (``sup[-1]`` unused).
    """
    c = np.empty(k)
    d = np.empty_like(rhs)
    c[0] = sup[0] / diag[0] if k > 1 else 0.0
    d[0] = rhs[0] / diag[0]
    for i in range(1, k):
        denom = diag[i] - sub[i] * c[i - 1]
        c[i] = sup[i] / denom if i < k - 1 else 0.0
        d[i] = (rhs[i] - sub[i] * d[i - 1]) / denom
    for i in range(k - 2, -1, -1):
        d[i] -= c[i] * d[i + 1]
    return d


class Stacked(Path):
    """Several paths on one parameter: ``Gamma = [Gamma_1; Gamma_2; ...]``.

    The path of several robots scaled together (see
    :func:`trajscale.robot.combine_robots`): every part must run over the
    same ``[0, x_final]``.

    Args:
        parts: The paths, in the order of the robots' joints.
    """

    def __init__(self, parts):
        self.parts = list(parts)
        if not self.parts:
            raise PathError("no paths to stack", key="robots")
        self.x_final = self.parts[0].x_final
        for i, part in enumerate(self.parts):
            if abs(part.x_final - self.x_final) > 1e-9 * max(1.0, self.x_final):
                raise PathError(
                    f"the path of robot {i} ends at x = {part.x_final:.6g}, "
                    f"the first one at {self.x_final:.6g}",
                    key=f"robots[{i}].path",
                    hint="robots scaled together share one path parameter: give "
                    "their paths the same x_final",
                )
        self.n = sum(part.n for part in self.parts)

    def evaluate(self, x):
        rows = [part.evaluate(x) for part in self.parts]
        return tuple(np.concatenate([row[i] for row in rows]) for i in range(3))

    def sample(self, xs):
        rows = [part.sample(xs) for part in self.parts]
        return tuple(np.hstack([row[i] for row in rows]) for i in range(3))

    def third(self, xs):
        return np.hstack([part.third(xs) for part in self.parts])


#: YAML ``path.type`` names of the joint-space paths and the classes they build
#: (:mod:`trajscale.cartesian` adds the Cartesian ones, see
#: ``trajscale.config.PATH_TYPES``).
JOINT_PATH_TYPES: dict[str, type[Path]] = {
    "ellipse": Ellipse,
    "segment": Segment,
    "spline": Spline,
}
