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
the controllable set ``K_i = [s_lo_i, s_hi_i]`` holds the ``s_i`` from which
some ``xddot`` admissible at ``x_i`` leads to ``s_{i+1} = s_i + 2 dx xddot``
inside ``K_{i+1}``. Each ``K_i`` is the projection of a polygon in
``(s, xddot)``, computed exactly from the pairs of its lower and upper
constraints. ``K_N = {end_velocity^2}``.

Margins, so that the online loop stays inside what the pre-pass promised:

* the torque limits are shrunk by ``margin`` (a fraction, 2 % by default)
  to leave room for the feedback terms ``Kp e + Kv edot`` that the nominal
  dynamics leave out;
* the viscous friction ``F Gamma' xdot`` (not linear in ``s``) is covered by
  its largest value at the joint velocity limits, taken off both torque
  limits;
* between grid points ``s`` is interpolated linearly, exact for braking at
  a constant deceleration.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
import pinocchio as pin

from .exceptions import InfeasibleError
from .path import Path
from .robot import Robot

__all__ = ["VelocityGuard"]

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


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
        a, b, g, s_vel = _path_dynamics(robot, path, self.xs)
        friction = robot.damping * robot.velocity_limit
        tau_hi = robot.torque_limit * (1.0 - margin) - friction
        tau_lo = -tau_hi
        self.s_min, self.s_max = _backward_pass(
            a, b, g, s_vel, tau_lo, tau_hi, self._dx, end_velocity**2
        )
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
        self._s = self.s_max.tolist()
        self._inv_dx = 1.0 / self._dx
        self._n = grid

    @classmethod
    def cached(cls, robot: Robot, path: Path, **options) -> VelocityGuard:
        """A guard for ``(robot, path, options)``, computed once and reused."""
        per_path = _CACHE.setdefault(path, {})
        key = (
            id(robot),
            robot.torque_limit.tobytes(),
            robot.velocity_limit.tobytes(),
            tuple(sorted(options.items())),
        )
        guard = per_path.get(key)
        if guard is None:
            guard = per_path[key] = cls(robot, path, **options)
        return guard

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


def _path_dynamics(robot: Robot, path: Path, xs: np.ndarray):
    """The path dynamics on the grid.

    Returns ``a``, ``b``, ``g`` (arrays ``(m, n)``) and the joint-velocity
    cap of ``s`` (``(m,)``).
    """
    model, data = robot.model, robot.new_data()
    q, dq, ddq = path.sample(xs)
    m, n = q.shape
    a = np.empty((m, n))
    b = np.empty((m, n))
    g = np.empty((m, n))
    zero = np.zeros(n)
    for i in range(m):
        gi = pin.rnea(model, data, q[i], zero, zero)
        a[i] = pin.crba(model, data, q[i]) @ dq[i]
        b[i] = pin.rnea(model, data, q[i], dq[i], ddq[i]) - gi
        g[i] = gi
    mag = np.abs(dq)
    with np.errstate(divide="ignore"):
        rho = np.where(
            mag > 1e-12 * mag.max(axis=1, keepdims=True),
            robot.velocity_limit / mag,
            np.inf,
        )
    s_vel = rho.min(axis=1) ** 2
    return a, b, g, s_vel


def _backward_pass(a, b, g, s_vel, tau_lo, tau_hi, dx, s_end):
    """Controllable sets ``[s_min_i, s_max_i]``, from the path end backward."""
    m, n = a.shape
    s_min = np.empty(m)
    s_max = np.empty(m)
    s_min[-1] = s_max[-1] = min(s_end, s_vel[-1])
    tiny = 1e-12 * np.abs(a).max(axis=1)
    inv2dx = 1.0 / (2.0 * dx)
    for i in range(m - 2, -1, -1):
        ai, bi, gi = a[i], b[i], g[i]
        act = np.abs(ai) > tiny[i]
        # Joint j: tau_lo - g <= a u + b s <= tau_hi - g. With a != 0 it
        # bounds u between two lines in s: u >= alpha + beta s, u <= gam + delta s.
        lo_t = (np.where(ai > 0, tau_lo, tau_hi) - gi)[act] / ai[act]
        hi_t = (np.where(ai > 0, tau_hi, tau_lo) - gi)[act] / ai[act]
        slope = -bi[act] / ai[act]
        # Reaching K_{i+1}: s_min' <= s + 2 dx u <= s_max'.
        alpha = np.r_[lo_t, s_min[i + 1] * inv2dx]
        beta = np.r_[slope, -inv2dx]
        gam = np.r_[hi_t, s_max[i + 1] * inv2dx]
        delta = np.r_[slope, -inv2dx]
        # alpha_k + beta_k s <= gam_l + delta_l s for every pair (k, l).
        c = beta[:, None] - delta[None, :]
        rhs = gam[None, :] - alpha[:, None]
        upper, lower = s_vel[i], 0.0
        pos, neg, zero = c > 0, c < 0, c == 0
        if pos.any():
            upper = min(upper, float((rhs[pos] / c[pos]).min()))
        if neg.any():
            lower = max(lower, float((rhs[neg] / c[neg]).max()))
        if np.any(rhs[zero] < 0):
            upper, lower = -1.0, 0.0  # parallel and disjoint: empty
        # Joints with a = 0 bound s directly: tau_lo - g <= b s <= tau_hi - g.
        for j in np.flatnonzero(~act):
            lo_s, hi_s = tau_lo[j] - gi[j], tau_hi[j] - gi[j]
            if bi[j] > 0:
                upper, lower = min(upper, hi_s / bi[j]), max(lower, lo_s / bi[j])
            elif bi[j] < 0:
                upper, lower = min(upper, lo_s / bi[j]), max(lower, hi_s / bi[j])
            elif not lo_s <= 0.0 <= hi_s:
                upper, lower = -1.0, 0.0
        s_min[i], s_max[i] = lower, upper
        if lower > upper:  # empty: nothing before it is controllable either
            s_min[: i + 1], s_max[: i + 1] = lower, upper
            break
    return s_min, s_max
