"""The paths the online object follows: the path, or a move onto it.

* :class:`Leg` is one of them with its bounds estimator, its filter and its
  reference (which can be frozen for a stop, and re-timed for a resume);
* :class:`PathLocator` finds the path parameter whose point is nearest a
  measured posture, to start again from where the arm stopped (after a
  long gap or a torque off);
* :func:`approach_plan` is the move from a posture off the path onto it: a
  straight joint-space :class:`~trajscale.path.Segment` with a trapezoidal
  time-law slow enough to be feasible at rest everywhere along it (a
  fraction of the velocity limits and of the acceleration the torque limits
  leave against gravity). The online object scales it with the filter like
  any path, so the bounds hold during the approach too;
* :func:`approach_jerk_limits` are its bounds in the third order: constant
  ones, for a :class:`~trajscale.jerkfilter.JerkFilter`, within which the
  joint acceleration, jerk, torque and torque-rate limits hold all along it;
* :func:`lead_cap` is the third order's lead governor: the velocity ceiling
  that keeps the path parameter from running ahead of a lagging arm.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .bounds import BoundsEstimator
from .dynamics import coulomb
from .exceptions import ConfigError
from .filter import Bounds, VSFilter, _new_bounds
from .jerkfilter import ConstantJerkLimits, JerkFilter
from .path import Path, Segment
from .pathlimits import LimitMargins, _interval, _tables
from .robot import Robot
from .timelaw import TimeLaw, Trapezoidal

__all__ = [
    "LEAD",
    "LEAD_TIME",
    "Leg",
    "PathLocator",
    "approach_jerk_limits",
    "approach_plan",
    "lead_cap",
    "lead_options",
]

#: The third order's lead governor (:func:`trajscale.legs.lead_cap`), by
#: default: how far ``q_d`` may run ahead of the measured arm along the path
#: [m or rad, joint space], and the time constant of its return [s].
LEAD = 0.05
LEAD_TIME = 0.05


class Leg:
    """A path the online object follows, with its estimator, filter, reference.

    Args:
        path: The path.
        time_law: Its reference ``r(t)``.
        estimator: The bounds estimator on ``path``.
        filt: The filter that scales ``time_law`` on it.
        x_end: Where the filter stops exactly [path units] (``inf``: nowhere).
        approach: Whether it is an approach onto the path.
        jerk_limits: The bounds of a third-order ``filt``
            (:class:`~trajscale.jerkfilter.JerkFilter`); ``None`` for the
            paper's filter.

    Attributes:
        t_origin: The reference runs on ``t - t_origin`` [s].
        jerk: Path jerk of the last step [path units/s^3] (0 in second order).
        lead: In the third order, how far ``q_d`` may run ahead of the
            measured arm along the path [m or rad, joint space] before the
            lead governor (:func:`lead_cap`) slows the filter; ``None``: no
            governor (the filter follows the nominal dynamics only).
        lead_time: The governor's time constant [s].
        finished: ``FINISHED`` was set on this leg: it stays set (latched)
            until a resume or a new leg.
    """

    def __init__(
        self, path, time_law, estimator, filt, x_end, approach=False, jerk_limits=None
    ):
        self.path = path
        self.jerk_limits = jerk_limits
        self.jerk = 0.0
        self.time_law = time_law
        self.estimator = estimator
        self.filter = filt
        self.x_end = x_end  # the filter stops exactly here (inf: nowhere)
        self.approach = approach
        self.t_origin = 0.0  # the reference runs on t - t_origin
        self.lead: float | None = None  # the lead governor (third order)
        self.lead_time = LEAD_TIME
        self.finished = False  # FINISHED latched
        self._locator: PathLocator | None = None  # built on first use

    @classmethod
    def approach_to(
        cls,
        robot,
        q_from,
        q_to,
        kp,
        kv,
        t,
        period,
        inertia_weighted=False,
        third_order: LimitMargins | None = None,
    ) -> Leg | None:
        """The approach from ``q_from`` to ``q_to`` starting at ``t`` [s].

        ``None`` where :func:`approach_plan` (or, in the third order,
        :func:`approach_jerk_limits`) finds none. The gains are the
        estimator's (``inertia_weighted`` as for it). With ``third_order``
        (the margins of the limits) a :class:`~trajscale.jerkfilter.JerkFilter`
        runs it to its end as fast as :func:`approach_jerk_limits` let it,
        no faster than the trapezoid's cruise; else the paper's filter scales
        the trapezoid within the estimator's bounds.
        """
        plan = approach_plan(robot, q_from, q_to)
        if plan is None:
            return None
        segment, law = plan
        kbe = BoundsEstimator(
            robot, segment, kp, kv, period=period, inertia_weighted=inertia_weighted
        )
        if third_order is None:
            filt, limits = VSFilter(period), None
        else:  # as fast as the bounds let it, at most the cruise
            limits = approach_jerk_limits(
                robot, segment, law.v_max, margins=third_order
            )
            if limits is None:
                return None
            filt, law = JerkFilter(period), _Target(segment.x_final)
        leg = cls(
            segment, law, kbe, filt, segment.x_final, approach=True, jerk_limits=limits
        )
        leg.t_origin = t
        return leg

    def resync(self, q, q_dot=None, ahead: float = 0.05) -> None:
        """Restart the filter where the arm is: nearest ``x``, its velocity.

        The search looks from 5 % of the path behind the filter's ``x`` to
        ``ahead`` of it (fractions of ``x_final``); the path velocity is the
        measured joint velocity projected on ``Gamma'`` (at rest without
        ``q_dot``), never negative.
        """
        path, f = self.path, self.filter
        if self._locator is None:
            self._locator = PathLocator(path)
        span = path.x_final
        x = self._locator.locate(q, f.x - 0.05 * span, f.x + ahead * span)[0]
        x_dot = 0.0
        if q_dot is not None:
            dg = path.evaluate(x)[1]
            x_dot = max(0.0, float(dg @ q_dot) / max(float(dg @ dg), 1e-300))
        f.reset(x, x_dot)

    def reference(self, t: float, period: float, frozen: bool) -> tuple[float, float]:
        """``r_k`` and its forward difference; frozen at ``x`` in a stop."""
        if frozen:
            return self.filter.x, 0.0
        t = t - self.t_origin
        r = min(self.time_law.r(t), self.x_end)
        r_next = min(self.time_law.r(t + period), self.x_end)
        return r, (r_next - r) / period  # forward difference, held (paper)

    def reference3(self, t: float) -> tuple[float, float, float]:
        """``r``, ``r_dot``, ``r_ddot`` for the third order, held at the end."""
        r, r_dot, r_ddot = self.time_law.evaluate(t - self.t_origin)
        if r >= self.x_end:
            return self.x_end, 0.0, 0.0
        return r, r_dot, r_ddot

    def step(self, t, period, q, q_dot, frozen, extra):
        """Bounds and one filter step; ``extra`` torque counted in the bounds.

        In the third order the estimator gives the torque's dynamic terms
        only: the jerk filter plans on the nominal dynamics within the
        margins, and a stop (``frozen``) brakes it to rest. It follows the
        measured arm through the lead governor (:attr:`lead`,
        :func:`lead_cap`): where ``q_d`` runs ahead of the arm, the filter's
        velocity is capped.
        """
        f, kbe = self.filter, self.estimator
        x, x_dot = f.x, f.x_dot
        if self.jerk_limits is not None:
            kbe.terms(x, x_dot, q, q_dot)
            if callable(extra):  # the third order plans on the nominal terms
                extra()
            r, r_dot, r_ddot = self.reference3(t)
            v_cap = math.inf
            if self.lead is not None and not frozen:
                v_cap = lead_cap(
                    kbe.q_path.tolist(), kbe.dq_path.tolist(), q.tolist(),
                    q_dot.tolist(), self.lead, self.lead_time,
                )  # fmt: skip
            self.jerk = f.step(
                r, r_dot, r_ddot, self.jerk_limits, brake=frozen, v_cap=v_cap
            )
            lo, hi, v_max = f.bounds
            return x, x_dot, f.a_mean, r, _new_bounds(lo, hi, 0.0, v_max), f.status_code
        bounds = kbe.update(x, x_dot, q, q_dot)
        if callable(extra):  # a torque that needs this period's terms
            extra = extra()
        if extra is not None:
            lo, hi = kbe.path_acceleration_bounds(x_dot, extra)
            bounds = _new_bounds(lo, hi, 0.0, bounds.vel_max)
        r, r_dot = self.reference(t, period, frozen)
        u = f.step(r, r_dot, bounds)
        if f.x >= self.x_end:  # the exact stop at the path end
            f.x, f.x_dot = self.x_end, 0.0
        return x, x_dot, u, r, bounds, f.status_code

    def coast(self, t: float, period: float, frozen: bool, bounds: Bounds) -> None:
        """One filter step without a measurement (a missed period)."""
        f = self.filter
        if self.jerk_limits is not None:
            r, r_dot, r_ddot = self.reference3(t)
            self.jerk = f.step(r, r_dot, r_ddot, self.jerk_limits, brake=frozen)
            return
        r, r_dot = self.reference(t, period, frozen)
        f.step(r, r_dot, bounds)
        if f.x >= self.x_end:
            f.x, f.x_dot = self.x_end, 0.0

    def retime(self, t: float) -> None:
        """Run the reference on from where the filter is, at time ``t``."""
        law, x = self.time_law, self.filter.x
        lo, hi = 0.0, law.duration
        if law.r(hi) <= x:
            lo = hi
        for _ in range(60):  # r is non-decreasing: bisection
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if law.r(mid) < x else (lo, mid)
        self.t_origin = t - hi

    def done(self, t: float) -> bool:
        """At the end of the path and of the time-law, at rest."""
        f = self.filter
        return (
            f.x_dot == 0.0
            and f.u == 0.0
            and t - self.t_origin >= self.time_law.duration
            and f.x >= self.path.x_final
        )


def lead_cap(g, dg, q, q_dot, lead: float, lead_time: float) -> float:
    """The lead governor: a velocity ceiling for the third order's filter.

    The arm's point on the path, to first order from the filter's ``x``
    (one Gauss-Newton step), is ``x - ahead`` with ``ahead = Gamma'.(Gamma
    - q) / |Gamma'|^2``, and its path velocity ``Gamma'.q_dot / |Gamma'|^2``.
    While ``ahead`` stays under half the allowed lead (``lead / |Gamma'|``
    in path units) there is no ceiling; beyond, the ceiling is the arm's
    path velocity plus ``(allowed - ahead) / lead_time``, so that the lead
    settles at the allowed one, and at least a creep of a twentieth of
    ``allowed / lead_time``, so that an arm that cannot close the lead (a
    static error along the path) does not trap the filter short of the end.
    The sums run joint by joint in order (the compiled period's are the
    same, bit for bit).

    Args:
        g: ``Gamma(x)`` at the filter's ``x`` [m or rad], a sequence of floats.
        dg: ``Gamma'(x)`` [m or rad per path unit].
        q: Measured joint positions [m or rad].
        q_dot: Measured joint velocities [m/s or rad/s].
        lead: The allowed lead [m or rad, joint space along the path].
        lead_time: Time constant [s] of the lead's return to ``lead``.

    Returns:
        The ceiling [path units/s], ``inf`` where there is none.
    """
    num = vel = den = 0.0
    for gi, di, qi, vi in zip(g, dg, q, q_dot, strict=True):
        num += di * (gi - qi)
        vel += di * vi
        den += di * di
    if not den > 1e-300:
        return math.inf
    ahead = num / den
    room = lead / math.sqrt(den)
    if not ahead > 0.5 * room:
        return math.inf
    return max(vel / den + (room - ahead) / lead_time, 0.05 * room / lead_time)


def lead_options(lead, lead_time) -> tuple[float | None, float]:
    """``third_order``'s ``lead`` [m or rad] (``None``: off) and ``lead_time`` [s].

    Raises:
        ConfigError: Either is not a finite number > 0 (``lead`` may be
            ``None``).
    """
    out = []
    for name, value, unit in (
        ("lead", lead, "m or rad"),
        ("lead_time", lead_time, "s"),
    ):
        if value is None and name == "lead":
            out.append(None)
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if not (number > 0.0 and math.isfinite(number)):
            raise ConfigError(
                f"{value!r} {unit}: expected a finite number > 0",
                key=f"third_order.{name}",
                hint="None turns the lead governor off" if name == "lead" else None,
            )
        out.append(number)
    return out[0], out[1]


class PathLocator:
    """Nearest point of a path to a posture.

    Args:
        path: The path.
        samples: Points of the coarse search along ``[0, x_final]``.
    """

    def __init__(self, path: Path, samples: int = 512) -> None:
        self.path = path
        self.xs = np.linspace(0.0, path.x_final, samples)
        self.qs = path.positions(self.xs)

    def locate(
        self, q: np.ndarray, x_lo: float = 0.0, x_hi: float = math.inf
    ) -> tuple[float, float]:
        """``(x, distance)``: the parameter nearest ``q`` and how far it is.

        The nearest sample within ``[x_lo, x_hi]`` (a window, for paths
        that pass a posture twice), refined by a few Gauss-Newton steps on
        ``|Gamma(x) - q|^2``, kept within the window and ``[0, x_final]``.

        Args:
            q: Joint positions [m or rad].
            x_lo: Start of the window [path units].
            x_hi: End of the window [path units].

        Returns:
            ``x`` [path units] and ``|Gamma(x) - q|`` [m or rad].
        """
        path = self.path
        x_lo, x_hi = max(x_lo, 0.0), min(x_hi, path.x_final)
        if not x_lo <= x_hi:
            x_lo = x_hi = min(max(x_lo, 0.0), path.x_final)
        inside = (self.xs >= x_lo) & (self.xs <= x_hi)
        if np.any(inside):
            xs, qs = self.xs[inside], self.qs[inside]
            i = int(np.argmin(np.einsum("ij,ij->i", qs - q, qs - q)))
            x = float(xs[i])
        else:
            x = 0.5 * (x_lo + x_hi)
        for _ in range(4):
            g, dg, _ = path.evaluate(x)
            norm2 = float(dg @ dg)
            if norm2 <= 0.0:
                break
            x = min(max(x + float(dg @ (q - g)) / norm2, x_lo), x_hi)
        return x, float(np.linalg.norm(path.evaluate(x)[0] - q))


def approach_plan(
    robot: Robot,
    q_from: np.ndarray,
    q_to: np.ndarray,
    *,
    speed: float = 0.25,
    share: float = 0.5,
    samples: int = 9,
) -> tuple[Segment, Trapezoidal] | None:
    """A feasible move from ``q_from`` to ``q_to`` [m or rad], or ``None``.

    Args:
        robot: The robot and its limits.
        q_from: Start posture, at rest.
        q_to: End posture (on the path).
        speed: Cruise speed as a fraction of the joint velocity limits.
        share: Acceleration as a fraction of the smallest one the torque
            limits allow at rest along the segment (gravity included, and
            the Coulomb friction of the motion along it).
        samples: Postures along the segment where that is evaluated.

    Returns:
        The segment (parameter: its joint-space length [m or rad]) and its
        time-law; ``None`` if the postures coincide or gravity alone takes a
        joint beyond its torque limit somewhere on the way.
    """
    delta = np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
    length = float(np.linalg.norm(delta))
    if not length > 1e-12:
        return None
    unit = delta / length
    moving = np.abs(unit) > 1e-12
    v_path = float(np.min(robot.velocity_limit[moving] / np.abs(unit[moving])))
    model, data = robot.model, robot.new_data()
    tau = robot.torque_limit
    # The Coulomb friction of the motion along the segment, a constant torque.
    rubbing = coulomb(robot.friction, unit) if np.any(robot.friction > 0) else 0.0
    accel = np.inf
    for s in np.linspace(0.0, length, samples):
        q = q_from + s * unit
        b1 = pin.crba(model, data, q) @ unit
        g = pin.computeGeneralizedGravity(model, data, q) + rubbing
        act = np.abs(b1) > 1e-12 * np.abs(b1).max()
        hi = (np.sign(b1[act]) * tau[act] - g[act]) / b1[act]  # U+ per joint
        lo = (-np.sign(b1[act]) * tau[act] - g[act]) / b1[act]  # U- per joint
        accel = min(accel, float(np.min(hi)), float(-np.max(lo)))
    if not accel > 0.0:
        return None
    segment = Segment(q_from, q_to, x_final=length)
    return segment, Trapezoidal(length, speed * v_path, share * accel)


class _Target(TimeLaw):
    """The reference at ``x_final`` from the start [path units].

    The third-order approach's: its filter goes there as fast as its bounds
    let it (time-optimal, jerk-limited). Tracking a trapezoid instead, whose
    acceleration steps, it left its viable set near the end (measured on the
    Panda: a jerk up to 3 times its bound).
    """

    duration = 0.0

    def __init__(self, x_final: float) -> None:
        self._x_final = float(x_final)

    def evaluate(self, t):
        return self._x_final, 0.0, 0.0


def approach_jerk_limits(
    robot: Robot,
    segment: Segment,
    speed: float,
    *,
    margins: LimitMargins | None = None,
    samples: int = 17,
) -> ConstantJerkLimits | None:
    """Third-order bounds of an approach: constant, for a jerk filter.

    On the straight segment ``q = q_from + x u`` (``u`` a unit vector,
    ``Gamma'' = Gamma''' = 0``) the joint acceleration is ``u xddot`` and the
    joint jerk ``u xdddot``, exactly; the torque is ``A xddot + B xdot^2 + G
    + F xdot`` and its rate ``A xdddot + (A' xdot + 2 B xdot + F) xddot + B'
    xdot^3 + G' xdot`` (the coefficients of :mod:`trajscale.pathlimits`).
    The bounds: ``xdot <= speed``; ``|xddot|`` up to the largest
    acceleration within the joint acceleration limits and within the torque
    limits at every speed up to ``speed``; ``|xdddot|`` up to the largest
    jerk within the joint jerk limits for which the torque rate, each of its
    terms at its worst (``|xddot|`` up to that acceleration, ``xdot`` up to
    ``speed``), stays within its limit. Each limit is shrunk by its margin;
    the torque terms are taken at ``samples`` postures along the segment;
    the viable set keeps the margins' jerk reserve.

    Args:
        robot: The robot and its limits.
        segment: The approach (parameter: its length [m or rad]).
        speed: Largest path velocity [m/s or rad/s], as slow as the
            second-order approach's cruise (:func:`approach_plan`).
        margins: Fractions of the limits kept in reserve.
        samples: Postures along the segment where the torque terms are taken.

    Returns:
        The bounds (ending at rest at the segment's end); ``None`` if the
        limits leave no (finite) acceleration or jerk.
    """
    m = margins or LimitMargins()
    c = _tables(robot, segment, np.linspace(0.0, segment.x_final, samples))
    unit = np.abs(c[0, 0])
    A, B, G, F, Ap, Bp, Gp = (c[:, k] for k in (3, 4, 5, 6, 7, 8, 9))
    moving = unit > 1e-12 * unit.max()
    v = float(speed)

    def along(limit):  # the path bound of |u_i| y <= limit_i, moving joints
        return float(np.min(limit[moving] / unit[moving]))

    a = along(robot.acceleration_limit * (1.0 - m.acceleration))
    # The torque's speed terms are extreme at rest, at v or between.
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.clip(np.nan_to_num(-F / (2.0 * B), nan=0.0), 0.0, v)
    tau = robot.torque_limit * (1.0 - m.torque)
    for s in (0.0, v, vertex):
        lo, hi = _interval(A, G + B * s * s + F * s, tau)
        a = min(a, float(np.min(hi)), float(-np.max(lo)))
    if not (a > 0.0 and math.isfinite(a)):
        return None
    drift = (np.abs(Ap) * v + 2.0 * np.abs(B) * v + np.abs(F)) * a
    drift += np.abs(Bp) * v**3 + np.abs(Gp) * v
    room = robot.torque_rate_limit * (1.0 - m.torque_rate) - drift
    if np.any(room <= 0.0):
        return None
    live = np.abs(A) > 1e-12 * np.abs(A).max()
    jerk = along(robot.jerk_limit * (1.0 - m.jerk))
    if np.any(live):
        jerk = min(jerk, float(np.min(room[live] / np.abs(A[live]))))
    if not math.isfinite(jerk):
        return None
    return ConstantJerkLimits(
        v, -a, a, -jerk, jerk, x_final=segment.x_final, reserve=m.jerk_reserve
    )
