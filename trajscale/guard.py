"""Look-ahead velocity guard: the controllable velocity profile of a path.

The paper's filter sees only the bounds of the current instant. Driven by a
reference much faster than the robot can go, it can reach a path velocity
from which no admissible deceleration remains (``U-`` becomes positive, or
``U+ < U-``), and then the path is lost whatever the filter does. The paper
points at the cure, "an appropriate reduction of ``xdot+``": this module
computes, once per robot, path and limits, the largest path velocity
``xdot_c(x)`` from which the robot can still brake along the rest of the path
and stop at its end (or pass it at a given end velocity) within its torque
and joint-velocity limits. The bounds estimator then caps ``xdot+`` with
``xdot_c`` evaluated one period ahead.

Method: the backward pass of TOPP-RA (Pham and Pham, "A New Approach to
Time-Optimal Path Parameterization based on Reachability Analysis", 2018).
On a grid ``x_0 .. x_N`` of the path, with ``s = xdot^2`` and the nominal
dynamics along the path (no tracking error),
``tau = a(x) xddot + b(x) s + g(x)``, where ``a = H Gamma'``,
``b = H Gamma'' + C(Gamma, Gamma') Gamma'`` and ``g`` the gravity torque,
joint acceleration limits, where the robot has them, add the lines
``qddot = Gamma' xddot + Gamma'' s`` (no friction, no gravity); the
controllable set ``K_i = [s_lo_i, s_hi_i]`` holds the ``s_i`` from which
some ``xddot`` admissible at ``x_i`` leads to ``s_{i+1} = s_i + 2 dx xddot``
inside ``K_{i+1}``. Each ``K_i`` is the projection of a polygon in
``(s, xddot)``, computed exactly from the pairs of its lower and upper
constraints. ``K_N = {end_velocity^2}``.

Margins, so that the online loop stays inside what the pre-pass promised:

* the torque limits are shrunk by ``margin`` (a fraction, 2 % by default)
  to leave room for the feedback terms ``Kp e + Kv edot`` that the nominal
  dynamics leave out;
* the viscous friction ``f xdot = F Gamma' xdot`` is not linear in ``s``;
  it is bounded by the tangent ``sqrt(s) <= (s + c) / (2 sqrt(c))``, exact
  at ``s = c`` and above ``sqrt(s)`` everywhere else. Any ``c`` gives a
  conservative pass; ``c`` is taken from the previous pass (the first one
  without friction) until the profile stops changing, a few passes, so the
  bound is tight where the profile lies;
* between grid points ``s`` is interpolated linearly, exact for braking at
  a constant deceleration.

Coulomb friction (``robot.friction``) is a constant torque along the path,
``friction_i sign(Gamma'_i)`` (the path moves forward, ``xdot >= 0``): it is
added to ``g`` as gravity is, at every grid point (not at the end's
holding check, where static friction only helps). Armature is in ``H``.
"""

from __future__ import annotations

import math
import weakref
from array import array

import numpy as np
import pinocchio as pin

from .dynamics import coulomb
from .exceptions import InfeasibleError
from .path import Path
from .robot import Robot

__all__ = ["VelocityGuard"]

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_FRICTION_PASSES = 12  # at most; the profile settles in a few
#: Grid points whose constraint lines are made at once: a build keeps the
#: path dynamics and its results for every grid point, the rest a chunk at
#: a time.
_ROWS_PER_CHUNK = 2**11
#: Constraint pairs compared at once (memory: a few arrays of this many
#: floats, about 4 MB in all).
_PAIRS_PER_CHUNK = 2**16


class VelocityGuard:
    """The controllable velocity profile ``xdot_c(x)`` of a path.

    Args:
        robot: The robot and its torque and velocity limits.
        path: The path, parametrised on ``[0, x_final]``.
        margin: Fraction of the torque limits left for the feedback terms.
        grid: Number of grid intervals along the path.
        end_velocity: Path velocity at ``x_final`` [path units/s]; 0 stops.

    Attributes:
        xs: Grid of the path parameter [path units], ``grid + 1`` points.
        s_max: Upper end of each controllable set, ``xdot_c^2``
            [(path units/s)^2].
        s_min: Lower end of each controllable set [(path units/s)^2].

    Raises:
        InfeasibleError: Some stretch of the path cannot be followed within
            the limits at any speed (for instance gravity alone exceeds a
            torque limit there).
    """

    def __init__(
        self,
        robot: Robot,
        path: Path,
        *,
        margin: float = 0.02,
        grid: int = 1000,
        end_velocity: float = 0.0,
    ) -> None:
        if not 0.0 <= margin < 1.0:
            raise ValueError(f"margin = {margin!r}: expected a fraction in [0, 1)")
        if grid < 2:
            raise ValueError(f"grid = {grid!r}: expected at least 2 intervals")
        if not (end_velocity >= 0.0 and math.isfinite(end_velocity)):
            raise ValueError(f"end_velocity = {end_velocity!r}: expected >= 0")
        self.x_final = path.x_final
        self.xs = np.linspace(0.0, path.x_final, grid + 1)
        self._dx = path.x_final / grid
        lines = _PathLines(robot, path, self.xs, margin)
        args = (self._dx, end_velocity**2)
        s_min, s_max = lines.backward_pass(None, 0.0, *args)
        for _ in range(_FRICTION_PASSES if lines.friction else 0):
            c = np.where(s_min <= s_max, s_max, 0.0)
            del s_min  # the build's memory: a few arrays of the grid at once
            floor = 1e-9 * max(float(c.max()), 1e-12)
            previous = s_max
            s_min, s_max = lines.backward_pass(c, floor, *args)  # s_min in c
            del c
            settled = all(  # np.allclose, a chunk at a time (its temporaries)
                np.allclose(s_max[at], previous[at], rtol=1e-4, atol=1e-12)
                for at in lines.chunks()
            )
            del previous
            if settled:
                break
        g_end = lines.g_end
        del lines
        self.s_min, self.s_max = s_min, s_max
        bad = np.flatnonzero(self.s_min > self.s_max)
        if bad.size:
            i = int(bad[-1])
            raise InfeasibleError(
                f"the path cannot be followed within the torque limits near "
                f"x = {self.xs[i]:.6g} (of {path.x_final:.6g}), at any speed",
                key="path",
                hint="check the path against gravity and the torque limits, or "
                "lower filter.guard.margin",
            )
        if self.s_min[0] > 1e-9 * max(1.0, float(self.s_max[0])):
            raise InfeasibleError(
                "the path cannot start from rest within the torque limits: at "
                f"x = 0 it needs a path velocity of at least "
                f"{math.sqrt(self.s_min[0]):.4g} (of at most "
                f"{math.sqrt(self.s_max[0]):.4g}) [path units/s]",
                key="path",
                hint="start the path at a posture the torque limits can hold at "
                "rest, or raise robot.limits.torque_limit",
            )
        if end_velocity == 0.0:
            _check_end_at_rest(robot, g_end)
        self._s = array("d", self.s_max)  # read by the kernels too
        self._inv_dx = 1.0 / self._dx
        self._n = grid

    @classmethod
    def cached(cls, robot: Robot, path: Path, **options) -> VelocityGuard:
        """A guard for ``(robot, path, options)``, computed once and reused."""
        per_path = _CACHE.setdefault(path, {})
        key = (  # the model, not the robot: a run's plan is a copy with margins
            id(robot.model),
            robot.torque_limit.tobytes(),
            robot.velocity_limit.tobytes(),
            robot.acceleration_limit.tobytes(),
            robot.friction.tobytes(),
            robot.damping.tobytes(),
            tuple(sorted(options.items())),
        )
        found = per_path.get(key)
        if found is None:  # the model kept with it: its id is not reused
            found = per_path[key] = (cls(robot, path, **options), robot.model)
        return found[0]

    def __call__(self, x: float) -> float:
        """``xdot_c(x)`` [path units/s]; 0 at and beyond the path end."""
        if x >= self.x_final:
            return math.sqrt(self._s[-1])
        if x <= 0.0:
            return math.sqrt(self._s[0])
        f = x * self._inv_dx
        i = int(f)
        if i >= self._n:
            return math.sqrt(self._s[-1])
        w = f - i
        s = self._s[i] + w * (self._s[i + 1] - self._s[i])
        return math.sqrt(s) if s > 0.0 else 0.0

    def profile(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid ``xs`` [path units] and ``xdot_c`` on it [path units/s]."""
        return self.xs, np.sqrt(np.maximum(self.s_max, 0.0))


def _check_end_at_rest(robot: Robot, gravity: np.ndarray) -> None:
    """The robot must hold the path's end at rest: gravity within its limits.

    The backward pass starts from the end at rest and never asks the end to
    hold still; a posture whose gravity torque [N or N m] exceeds a torque
    limit is reached (braked by that gravity) but not kept.
    """
    over = np.abs(gravity) - robot.torque_limit
    j = int(np.argmax(over))
    if over[j] > 0.0:
        raise InfeasibleError(
            f"the robot cannot hold the path's end at rest: gravity alone needs "
            f"{gravity[j]:.4g} at {robot.joint_names[j]}, beyond its torque limit "
            f"of {robot.torque_limit[j]:.4g} [N or N m]",
            key="path",
            hint="end the path at a posture the torque limits can hold, or raise "
            "robot.limits.torque_limit",
        )


class _PathLines:
    """The path's constraint lines on the grid, made a chunk of points at a time.

    Keeps, for every grid point, only the nominal path dynamics of the
    torque rows (``a``, ``b`` and ``g`` with the Coulomb friction, arrays
    ``(m, n)``); the viscous friction, the joint-velocity cap of ``s`` and
    the acceleration lines are made again from the path's derivatives for
    each chunk of :data:`_ROWS_PER_CHUNK` points, so a build holds about
    ``3 n + 4`` floats a grid point (``n`` joints) and a few chunks' temporaries.

    Attributes:
        friction: Whether the viscous friction is anywhere nonzero.
        g_end: The gravity torque at the path's end [N or N m].
    """

    def __init__(self, robot: Robot, path: Path, xs: np.ndarray, margin: float):
        self.robot, self.path, self.xs = robot, path, xs
        self.acc = np.isfinite(robot.acceleration_limit)
        tau = robot.torque_limit * (1.0 - margin)
        if self.acc.any():
            tau = np.r_[tau, robot.acceleration_limit[self.acc] * (1.0 - margin)]
        self.tau = tau
        lines = len(tau)
        self.rows = max(1, min(_ROWS_PER_CHUNK, _PAIRS_PER_CHUNK // (lines * lines)))
        model, data = robot.model, robot.new_data()
        m = len(xs)
        self.a = self.b = self.g = None
        self.friction = False
        for at in self.chunks():
            q, dq, ddq = path.sample(xs[at])
            n = q.shape[1]
            if self.a is None:
                self.a, self.b, self.g = (np.empty((m, n)) for _ in range(3))
            a, b, g = self.a[at], self.b[at], self.g[at]
            zero = np.zeros(n)
            for i in range(q.shape[0]):  # in grid order, with one data
                gi = pin.rnea(model, data, q[i], zero, zero)
                a[i] = pin.crba(model, data, q[i]) @ dq[i]
                b[i] = pin.rnea(model, data, q[i], dq[i], ddq[i]) - gi
                g[i] = gi
            if at.stop >= m:
                self.g_end = g[-1].copy()
            if np.any(robot.friction > 0.0):  # a constant torque along the path
                g[:] = g + np.array([coulomb(robot.friction, d) for d in dq])
            self.friction = self.friction or bool(np.any(robot.damping * dq))

    def chunks(self) -> list[slice]:
        """The grid's chunks, in grid order."""
        m = len(self.xs)
        return [slice(i, min(i + self.rows, m)) for i in range(0, m, self.rows)]

    def _chunk(self, at: slice, c: np.ndarray | None, floor: float):
        """One chunk's lines: ``u >= alpha + beta s``, ``u <= gam + delta s``.

        Joint ``j`` at grid point ``i`` must satisfy
        ``a u + b_lo s + g_lo >= tau_lo`` and ``a u + b_hi s + g_hi <= tau_hi``
        (the two sides differ by the friction bound, tangent at ``s = c``).
        Each side bounds ``u`` by a line in ``s``; ``s`` is admissible where
        every lower line lies below every upper one. Those pairs do not
        depend on the recursion: they give the chunk's ``upper`` and
        ``lower`` bounds of ``s`` here (``upper`` -1 where they are empty).
        """
        robot = self.robot
        _, dq, ddq = self.path.sample(self.xs[at])
        a, b, g = self.a[at], self.b[at], self.g[at]
        f = robot.damping * dq  # friction per unit xdot
        mag = np.abs(dq)
        with np.errstate(divide="ignore"):
            rho = np.where(
                mag > 1e-12 * mag.max(axis=1, keepdims=True),
                robot.velocity_limit / mag,
                np.inf,
            )
        s_vel = rho.min(axis=1) ** 2
        acc = self.acc
        if acc.any():
            # Joint acceleration limits are torque-like lines of their own:
            # qddot = Gamma' xddot + Gamma'' s, no friction, no gravity.
            a = np.hstack([a, dq[:, acc]])
            b = np.hstack([b, ddq[:, acc]])
            g = np.hstack([g, np.zeros((g.shape[0], int(acc.sum())))])
            f = np.hstack([f, np.zeros((f.shape[0], int(acc.sum())))])
        if c is None:  # the first pass: without friction
            b_lo = b_hi = b
            g_lo = g_hi = g
        else:
            # sqrt(s) <= (s + c) / (2 sqrt(c)): the tangent at s = c.
            root = np.sqrt(np.maximum(c[at], floor))[:, None]
            f_up, f_dn = np.maximum(f, 0.0), np.minimum(f, 0.0)
            b_lo = b + f_dn / (2 * root)  # s-coefficient of the lower torque bound
            b_hi = b + f_up / (2 * root)  # of the upper one
            g_lo = g + f_dn * root / 2
            g_hi = g + f_up * root / 2
        tau_hi = self.tau
        tau_lo = -tau_hi
        tiny = 1e-12 * np.abs(a).max(axis=1, keepdims=True)
        act = np.abs(a) > tiny
        safe = np.where(act, a, 1.0)
        pos = a > 0
        lo_c = (tau_lo - g_lo) / safe  # from the lower torque bound
        lo_s = -b_lo / safe
        hi_c = (tau_hi - g_hi) / safe  # from the upper torque bound
        hi_s = -b_hi / safe
        # An inactive joint contributes nothing here (a line at -inf / +inf).
        alpha = np.where(act, np.where(pos, lo_c, hi_c), -np.inf)
        beta = np.where(act, np.where(pos, lo_s, hi_s), 0.0)
        gam = np.where(act, np.where(pos, hi_c, lo_c), np.inf)
        delta = np.where(act, np.where(pos, hi_s, lo_s), 0.0)
        upper = s_vel.astype(float).copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            cc = beta[:, :, None] - delta[:, None, :]
            rhs = gam[:, None, :] - alpha[:, :, None]
            ratio = rhs / cc
            live = np.isfinite(rhs)
            upper = np.minimum(
                upper, np.where((cc > 0) & live, ratio, np.inf).min(axis=(1, 2))
            )
            lower = np.maximum(
                np.zeros(len(upper)),
                np.where((cc < 0) & live, ratio, -np.inf).max(axis=(1, 2)),
            )
            empty = np.any((cc == 0) & live & (rhs < 0), axis=(1, 2))
        del cc, rhs, ratio, live
        # Joints with a = 0 bound s directly: b s within [tau_lo - g, tau_hi - g].
        for i, j in zip(*np.nonzero(~act), strict=True):
            for coef, bound, sense in (
                (b_lo[i, j], tau_lo[j] - g_lo[i, j], -1.0),  # b_lo s >= bound
                (b_hi[i, j], tau_hi[j] - g_hi[i, j], 1.0),  # b_hi s <= bound
            ):
                coef, bound = sense * coef, sense * bound  # now coef s <= bound
                if coef > 0:
                    upper[i] = min(upper[i], bound / coef)
                elif coef < 0:
                    lower[i] = max(lower[i], bound / coef)
                elif bound < 0:
                    empty[i] = True
        upper[empty] = -1.0
        return alpha, beta, gam, delta, upper, lower, s_vel

    def backward_pass(self, c, floor: float, dx: float, s_end: float):
        """Controllable sets ``[s_min_i, s_max_i]``, from the path end backward.

        Args:
            c: Where the friction's tangent touches ``sqrt(s)``, per grid
                point (``None``: no friction, the first pass).
            floor: The least ``c`` used [(path units/s)^2].
            dx: The grid's step [path units].
            s_end: ``s`` at the end [(path units/s)^2].

        Returns:
            ``s_min`` and ``s_max``, arrays of the grid's length; ``s_min``
            is written over ``c`` (each chunk's ``c`` read before).
        """
        m = len(self.xs)
        s_min = np.empty(m) if c is None else c
        s_max = np.empty(m)
        inv2dx = 1.0 / (2.0 * dx)
        nxt_lo = nxt_hi = 0.0
        for at in reversed(self.chunks()):
            alpha, beta, gam, delta, upper, lower, s_vel = self._chunk(at, c, floor)
            # The recursion: reach K_{i+1}, s_min' <= s + 2 dx u <= s_max'.
            c_lo_l = (beta + inv2dx).tolist()  # joint lower line, next upper one
            c_up_l = (-inv2dx - delta).tolist()  # next lower line, joint upper ones
            alpha_l, gam_l = alpha.tolist(), gam.tolist()
            upper_l, lower_l = upper.tolist(), lower.tolist()
            rows = at.stop - at.start
            lo_out, hi_out = [0.0] * rows, [0.0] * rows
            first = rows - 1
            if at.stop == m:
                nxt_lo = nxt_hi = lo_out[-1] = hi_out[-1] = min(s_end, float(s_vel[-1]))
                first = rows - 2
            n = len(alpha_l[0]) if rows else 0
            for i in range(first, -1, -1):
                hi, lo = upper_l[i], lower_l[i]
                top, bottom = nxt_hi * inv2dx, nxt_lo * inv2dx
                for k in range(n):
                    # (c s <= r) from: joint k's lower line under the next
                    # set's upper line, then the next set's lower line under
                    # joint k's upper line.
                    for cf, r in (
                        (c_lo_l[i][k], top - alpha_l[i][k]),
                        (c_up_l[i][k], gam_l[i][k] - bottom),
                    ):
                        if r == math.inf:
                            continue
                        if cf > 0.0:
                            hi = min(hi, r / cf)
                        elif cf < 0.0:
                            lo = max(lo, r / cf)
                        elif r < 0.0:
                            hi = -1.0
                lo_out[i], hi_out[i] = nxt_lo, nxt_hi = lo, hi
                if lo > hi:  # empty: nothing before it is controllable either
                    s_min[at.start : at.start + i + 1] = lo
                    s_max[at.start : at.start + i + 1] = hi
                    s_min[at.start + i + 1 : at.stop] = lo_out[i + 1 :]
                    s_max[at.start + i + 1 : at.stop] = hi_out[i + 1 :]
                    s_min[: at.start] = lo
                    s_max[: at.start] = hi
                    return s_min, s_max
            s_min[at] = lo_out
            s_max[at] = hi_out
        return s_min, s_max
