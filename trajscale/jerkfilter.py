"""Third-order automatic time-law scaler: the jerk-limited filter.

The paper's filter (:mod:`trajscale.filter`) drives a double integrator, so
its acceleration jumps between ``U-`` and ``U+`` from one period to the
next; the joint accelerations and torques a robot is sent jump with it. A
:class:`JerkFilter` drives a triple integrator ``(x, xdot, xddot)`` with a
jerk ``xdddot`` held over each period, and keeps, besides the velocity and
acceleration bounds, jerk bounds that may depend on the state. It knows
nothing about robots: the bounds come from a :class:`JerkLimits` object,
for a robot :class:`trajscale.viability.PathJerkLimits`.

Each period:

1. a nominal jerk tracks the reference: the time-optimal jerk-limited
   motion (Ruckig) that brings the tracking error ``(x - r, xdot - rdot,
   xddot - rddot)`` to zero, within this period's velocity, acceleration
   and jerk bounds, is followed for one period. It tracks ``r`` exactly
   once hooked and recovers any delay in minimum time for those bounds;
   ``rdot`` is saturated into the velocity bounds as in the paper's (31);
2. a shield keeps the state viable: the next state must lie in
   :meth:`JerkLimits.viable`, the accelerations from which every limit can
   still be held up to a stop at the path end (the look-ahead that a
   jerk limit needs, since ``xddot`` cannot jump when a bound ahead
   falls). If the nominal state is not viable, the largest jerk whose
   state is, at most the nominal one and at least the lower jerk bound,
   is applied instead; and the smallest, for the lower side;
3. the jerk is held within this period's jerk bounds.

Units: ``x`` [path units], ``x_dot`` [path units/s], ``x_ddot`` [path
units/s^2], jerk [path units/s^3], ``dt`` [s].

:meth:`JerkFilter.step` never raises on bounds; what it met is in
:attr:`JerkFilter.status` (:class:`JerkStatus`). NaN or infinite
references raise :class:`ValueError`, as for :class:`trajscale.VSFilter`.
"""

from __future__ import annotations

import contextlib
import enum
import math
import weakref

from ._compiled import kernel
from .filter import flag_names
from .jerklimits import (
    ConstantJerkLimits,
    JerkKernelSetup,
    JerkLimits,
    LocalLimits,
    stop_distance,
)

__all__ = [
    "IMPLEMENTATION",
    "ConstantJerkLimits",
    "JerkFilter",
    "JerkKernelSetup",
    "JerkLimits",
    "JerkStatus",
    "LocalLimits",
    "PyJerkFilter",
    "stop_distance",
]

_jerk = kernel("_jerk")

#: Which :class:`JerkFilter` this install runs: ``"C"`` (the compiled step
#: ``trajscale._jerk``, bit-for-bit :class:`PyJerkFilter`) or ``"Python"``.
IMPLEMENTATION = "Python" if _jerk is None else "C"

_MAX_ABS = 1e100


class JerkStatus(enum.IntFlag):
    """What the jerk filter met and did at one step; ``OK`` (0) normally.

    The bits are disjoint from :class:`trajscale.FilterStatus`'s but for
    ``RDOT_SATURATED`` and ``LIMIT_CONFLICT``, which mean the same, so a run's
    status series can hold either. ``str()`` gives the names.
    """

    OK = 0
    #: ``r_dot`` was outside ``[0, xdot+]`` and was saturated.
    RDOT_SATURATED = 1
    #: The look-ahead lowered (or raised) the nominal jerk: the motion rides
    #: the boundary of what can still be stopped within every limit.
    LOOK_AHEAD = 256
    #: The jerk bounds of the period were empty; their middle was used.
    JERK_EMPTY = 512
    #: No admissible jerk kept the state viable (a disturbance, a model
    #: change, or rounding where the viable set is a sliver): the admissible
    #: jerk nearest to the viable ones was used, every bound of the period
    #: held. A warning, not an infeasibility.
    NOT_VIABLE = 1024
    #: The nominal (Ruckig) computation failed; the shield's jerk was used.
    NOMINAL_FAILED = 2048
    #: Asked to brake: the nominal law brought the velocity to 0.
    BRAKE = 4096
    #: The period's bounds conflicted (the acceleration or velocity bound
    #: could not be held within the jerk bounds): one was exceeded.
    LIMIT_CONFLICT = 8192
    #: The lead governor's ceiling (``v_cap``) stood for the velocity bound:
    #: the arm lags and the filter is held back to it.
    LEAD_CAPPED = 16384
    #: Either of the bits that mean a limit could not be held.
    INFEASIBLE = JERK_EMPTY | LIMIT_CONFLICT

    def __str__(self) -> str:
        return flag_names(self)


class _Bits:
    """:class:`JerkStatus` bits as plain ints, for the per-period path.

    ``IntFlag`` arithmetic costs about a microsecond an operation.
    """


for _flag in JerkStatus:
    setattr(_Bits, _flag.name, int(_flag))
_Bits.INFEASIBLE = int(JerkStatus.INFEASIBLE)


class PyJerkFilter:
    """A jerk-limited time-law scaler (see the module docstring).

    :class:`JerkFilter` is this class or, where the extension is built, the
    same step compiled (:data:`IMPLEMENTATION` tells which; the same states,
    jerks and status bits); this pure-Python one is the reference.

    Args:
        dt: Sampling period ``T`` [s], > 0.
        x: Initial path position [path units].
        x_dot: Initial path velocity [path units/s].
        x_ddot: Initial path acceleration [path units/s^2].

    Attributes:
        x: Path position at the current sample [path units].
        x_dot: Path velocity [path units/s].
        x_ddot: Path acceleration [path units/s^2].
        jerk: Mean jerk of the last period [path units/s^3].
        a_mean: Mean acceleration of the last period [path units/s^2].
        bounds: ``(U-, U+, xdot+)`` of the last step's start
            [path units/s^2, path units/s^2, path units/s].
    """

    def __init__(
        self, dt: float, x: float = 0.0, x_dot: float = 0.0, x_ddot: float = 0.0
    ) -> None:
        dt = float(dt)
        if not 1e-9 <= dt <= 1e3:
            raise ValueError(f"dt = {dt!r} s: expected a period from 1e-9 to 1e3 s")
        from ruckig import ControlInterface, InputParameter, OutputParameter, Ruckig

        self._dt = dt
        self._otg = Ruckig(1, dt)
        self._inp = InputParameter(1)
        self._out = OutputParameter(1)
        self._inp.target_position = [0.0]
        self._inp.target_velocity = [0.0]
        self._inp.target_acceleration = [0.0]
        # Where the reference outruns the velocity bound, the nominal law
        # tracks the bound itself: Ruckig's velocity interface.
        self._vel_inp = InputParameter(1)
        self._vel_inp.control_interface = ControlInterface.Velocity
        self._vel_inp.target_position = [0.0]
        self._vel_inp.max_velocity = [math.inf]
        self.reset(x, x_dot, x_ddot)

    @property
    def dt(self) -> float:
        """Sampling period ``T`` [s]."""
        return self._dt

    @property
    def u(self) -> float:
        """:attr:`a_mean`, as :attr:`trajscale.VSFilter.u` for the paper's."""
        return self.a_mean

    @property
    def status(self) -> JerkStatus:
        """What the last :meth:`step` met and did."""
        return JerkStatus(self._status)

    @property
    def status_code(self) -> int:
        """:attr:`status` as a plain int."""
        return self._status

    def reset(self, x: float = 0.0, x_dot: float = 0.0, x_ddot: float = 0.0) -> None:
        """Set the state [path units, /s, /s^2]."""
        for name, value in (("x", x), ("x_dot", x_dot), ("x_ddot", x_ddot)):
            if not -_MAX_ABS <= value <= _MAX_ABS:
                raise ValueError(f"{name} = {value!r}: expected a finite number")
        self.x, self.x_dot, self.x_ddot = float(x), float(x_dot), float(x_ddot)
        self.jerk = 0.0
        self.a_mean = self.x_ddot
        self.bounds = (-math.inf, math.inf, math.inf)
        self._status = 0
        self._conflict = False

    def step(
        self,
        r: float,
        r_dot: float,
        r_ddot: float,
        limits: JerkLimits,
        *,
        brake: bool = False,
        v_cap: float = math.inf,
    ) -> float:
        """Advance one period toward the reference, within ``limits``.

        Args:
            r: Reference ``r(t_k)`` [path units].
            r_dot: Reference velocity [path units/s].
            r_ddot: Reference acceleration [path units/s^2].
            limits: The bounds (see :class:`JerkLimits`).
            brake: Ignore the reference and bring the velocity to 0 along the
                path as fast as the bounds allow (a fault stop).
            v_cap: A velocity ceiling from outside [path units/s] (the lead
                governor of :func:`trajscale.legs.lead_cap`): where it is
                below the period's velocity bound it stands for that bound
                in the nominal law (a flat one), so that the filter slows to
                it; the shield and the viable set are unchanged. ``inf``
                (the default): no ceiling.

        Returns:
            The mean jerk over the period [path units/s^3]; :attr:`x`,
            :attr:`x_dot` and :attr:`x_ddot` then hold the next sample.

        Raises:
            ValueError: ``r``, ``r_dot`` or ``r_ddot`` not finite.
        """
        if not (
            -_MAX_ABS <= r <= _MAX_ABS
            and -_MAX_ABS <= r_dot <= _MAX_ABS
            and -_MAX_ABS <= r_ddot <= _MAX_ABS
        ):
            raise ValueError(
                f"r = {r!r}, r_dot = {r_dot!r}, r_ddot = {r_ddot!r}: "
                "expected finite numbers"
            )
        T = self._dt
        x, v, a = self.x, self.x_dot, self.x_ddot
        status = 0
        x_end = limits.x_final
        if r >= x_end:
            r, r_dot, r_ddot = x_end, 0.0, 0.0
        here = limits.local(x)
        v_max, v_slope = here.velocity_bound, here.velocity_slope
        if v_cap < v_max:  # the governor's ceiling: flat
            v_max, v_slope = max(v_cap, 0.0), 0.0
            status |= _Bits.LEAD_CAPPED
        outrun = r_dot >= v_max and r > x
        if r_dot > v_max:
            # Track the velocity bound itself, which moves along the path.
            r_dot, r_ddot = v_max, v_slope * v
            status |= _Bits.RDOT_SATURATED
        elif r_dot < 0.0:
            r_dot, r_ddot, status = 0.0, 0.0, status | _Bits.RDOT_SATURATED
        # The viable top a period ahead, where it is below the velocity bound,
        # is the nominal law's ceiling (and, outrun, its target): it then
        # rides the look-ahead's wall instead of bouncing off it.
        x_ahead = x + T * v
        top = limits.viable_velocity(x_ahead)
        v_ceiling = min(v_max, max(top, v))
        if outrun and top < r_dot:
            h = 1e-6 * (abs(x_ahead) + 1.0)
            slope = (limits.viable_velocity(x_ahead + h) - top) / h
            r_dot, r_ddot = top, slope * v
        j_lo, j_hi = here.jerk_bounds(v, a)
        if j_lo > j_hi:
            status |= _Bits.JERK_EMPTY
            j_lo = j_hi = 0.5 * (j_lo + j_hi)
        a_lo, a_hi = here.acceleration_bounds(v)
        self.bounds = (a_lo, a_hi, v_max)
        if not a_lo < r_ddot < a_hi:
            # A reference that speeds up (or slows down) harder than the bounds
            # allow cannot be tracked: it is taken at its present velocity, as
            # the paper's (31) saturates r_dot, so that the nominal law exists
            # and chases it at the bounds (without, Ruckig has no solution and
            # the shield's bang-bang jerk runs).
            r_ddot = 0.0
            status |= _Bits.RDOT_SATURATED
        # Near the end the limits are nearly constant: the nominal law's stop
        # within the end zone's constant bounds ends the motion exactly, and
        # the look-ahead has nothing to add.
        zone = limits.end_zone
        in_zone = zone is not None and x >= zone[0]
        plan = 1.0 - limits.jerk_reserve
        pj_lo, pj_hi = plan * j_lo, plan * j_hi
        bounds = (a_lo, a_hi, pj_lo, pj_hi)
        if brake:
            status |= _Bits.BRAKE
            nominal = self._nominal_velocity(0.0, 0.0, *bounds)
        elif in_zone:
            c = zone[1]
            inner = (
                max(a_lo, c.acc_min),
                min(a_hi, c.acc_max),
                max(pj_lo, c.jerk_min),
                min(pj_hi, c.jerk_max),
            )
            nominal = self._nominal(
                r, r_dot, r_ddot, v_max, *inner, x_end
            ) or self._nominal(r, r_dot, r_ddot, v_max, *bounds, x_end)
            if r < x_end and not _stops_in(nominal, c):
                # Tracking a reference that is still moving would overrun
                # the end (a time-law that reaches it at speed): the stop at
                # the end within the zone's bounds instead, time-optimal.
                nominal = (
                    self._nominal(x_end, 0.0, 0.0, v_max, *inner, x_end) or nominal
                )
        elif outrun:
            nominal = self._nominal_velocity(r_dot, r_ddot, *bounds)
        else:
            nominal = self._nominal(r, r_dot, r_ddot, v_ceiling, *bounds, x_end)
        if nominal is None:
            status |= _Bits.NOMINAL_FAILED
            j_nom = j_lo if a > 0.5 * (a_lo + a_hi) else j_hi
            state = None
        else:
            state = nominal
            j_nom = (state[2] - a) / T
            if not j_lo <= j_nom <= j_hi:
                j_nom = min(max(j_nom, j_lo), j_hi)
                state = None
        there = limits.local(state[0] if state is not None else x + T * v)
        soft = not in_zone
        if state is None or not self._admissible(state, there, limits, soft):
            # First with a look one period further (and half a period of
            # jerk kept under the viable top), so that a boundary that bends
            # is met one period early, not late.
            buffer = 0.5 * T * min(-j_lo, j_hi)
            j, ok = self._shield(j_nom, j_lo, j_hi, there, limits, buffer, soft)
            if not ok:
                j, ok = self._shield(j_nom, j_lo, j_hi, there, limits, 0.0, soft)
            if self._conflict:
                status |= _Bits.LIMIT_CONFLICT
            if not ok:
                status |= _Bits.NOT_VIABLE
            elif state is not None or j != j_nom:
                status |= _Bits.LOOK_AHEAD
            state = self._advance(j)
        x1, v1, a1 = state
        if v1 < 0.0:  # a stop inside the period
            if a1 < 0.0:  # held at rest: the acceleration jumps to 0
                status |= _Bits.LIMIT_CONFLICT
            v1, a1 = 0.0, max(a1, 0.0)
        if x1 < x:  # never backward, even inside a period that ends at rest
            x1 = x
        if x1 > x_end:  # never past the end (only a broken state gets here)
            x1, v1, a1 = x_end, 0.0, 0.0
            status |= _Bits.LIMIT_CONFLICT
        scale = 1e-7 * (1.0 + abs(x_end))
        if x1 >= x_end - scale and v1 * T <= scale:
            # At the end to rounding (Ruckig's own precision): exactly there,
            # if the last step's jerk allows it.
            j_snap = -a / T
            if j_lo - 1e-9 * abs(j_lo) <= j_snap <= j_hi + 1e-9 * abs(j_hi):
                x1, v1, a1 = x_end, 0.0, 0.0
                status &= ~(_Bits.NOT_VIABLE | _Bits.LIMIT_CONFLICT)
        self.jerk = (a1 - a) / T
        self.a_mean = 0.5 * (a + a1)
        self.x, self.x_dot, self.x_ddot = x1, v1, a1
        self._status = status
        return self.jerk

    # ---- pieces

    def _advance(self, j: float) -> tuple[float, float, float]:
        """The state after one period at constant jerk ``j``."""
        T = self._dt
        x, v, a = self.x, self.x_dot, self.x_ddot
        return (
            x + T * (v + T * (0.5 * a + T * j / 6.0)),
            v + T * (a + 0.5 * T * j),
            a + T * j,
        )

    def _admissible(self, state, there, limits: JerkLimits, soft: bool) -> bool:
        """Whether a next state is within the bounds (and, if ``soft``, viable).

        ``there`` holds the bounds at (about) the next position, where the
        period's jerk must hold as well.
        """
        x1, v1, a1 = state
        je_lo, je_hi = there.jerk_bounds(v1, a1)
        j = (a1 - self.x_ddot) / self._dt
        if not je_lo - 1e-9 * abs(je_lo) <= j <= je_hi + 1e-9 * abs(je_hi):
            return False
        if v1 < 0.0 or v1 > there.velocity_bound * (1.0 + 1e-9):
            return False
        a_lo, a_hi = there.acceleration_bounds(v1)
        tol = 1e-9 * (abs(a_lo) + abs(a_hi)) + 1e-12
        if not a_lo - tol <= a1 <= a_hi + tol:
            return False
        return not soft or _viable(limits, x1, v1, a1, tol)

    def _shield(
        self, j_nom, j_lo, j_hi, there, limits, buffer, soft
    ) -> tuple[float, bool]:
        """The jerk nearest to ``j_nom`` whose next state is viable.

        Hard bounds come first: the jerk bounds always, then the
        acceleration bounds, ``0 <= xdot <= xdot+`` and ``x <= x_final`` at
        the next sample as far as the jerk lets them. Within them, the next
        state should be viable: ``a + T j`` in the viable interval at the
        next ``(x, v)`` and ``v`` under the viable top. With ``buffer`` > 0
        [path units/s^2] the top is lowered by ``buffer T`` and the
        acceleration must also be one the period's hardest jerk brings back
        into the viable interval a period later (where the boundary falls,
        or rises, faster than the jerk follows). Both move little with ``j``
        (by ``T^2 j / 2`` in ``v``), so a few fixed-point passes settle
        ``j``. Returns ``(j, viable)``;
        when nothing admissible is viable, ``j`` is the admissible jerk
        nearest to the viable ones. With ``soft`` false only the hard bounds
        count.
        """
        T = self._dt
        v, a = self.x_dot, self.x_ddot
        inv_t, inv_t2 = 1.0 / T, 2.0 / (T * T)
        room = limits.x_final - self.x - T * (v + 0.5 * T * a)
        past_end = 6.0 * room / (T * T * T)  # the jerk that reaches x_final
        cap = there.velocity_bound
        # What depends on the next position, and the acceleration bounds
        # (which move with v^2 only), once: a step of the fixed point moves
        # x1 by T^3 j / 6 and v1 by T^2 j / 2.
        x1, v1, a1 = self._advance(j_nom)
        acc_lo, acc_hi = there.acceleration_bounds(v1)
        # The jerk must hold at the end of the period too, where the drift
        # terms of the bounds have moved with the state.
        je_lo, je_hi = there.jerk_bounds(v1, a1)
        if je_lo <= je_hi:
            j_lo, j_hi = max(j_lo, je_lo), min(j_hi, je_hi)
            if j_lo > j_hi:
                j_lo = j_hi = 0.5 * (j_lo + j_hi)
        hard_lo = max(j_lo, (acc_lo - a) * inv_t, -(v + T * a) * inv_t2)
        hard_hi = min(j_hi, (acc_hi - a) * inv_t, (cap - v - T * a) * inv_t2)
        hard_hi = min(hard_hi, past_end)
        if soft:
            top = limits.viable_velocity(x1) * (1.0 - 1e-10) - buffer * T
            top2 = limits.viable_velocity(x1 + T * v1) * (1.0 - 1e-10)
        self._conflict = hard_lo > hard_hi
        if self._conflict:
            hard_lo = hard_hi = min(max(0.5 * (hard_lo + hard_hi), j_lo), j_hi)
        j = j_nom
        tiny = 1e-9 * (abs(j_lo) + abs(j_hi) + abs(a) * inv_t)
        ok = False
        for _ in range(8):
            x1, v1, a1 = self._advance(j)
            if soft:
                soft_hi = (top - v - T * a) * inv_t2
                # One period further: from the next state the hardest brake
                # (the jerk bound, or the acceleration floor) must keep the
                # velocity under the top there too. A top that bends within a
                # period is then met in time, not one period late.
                lo, hi = limits.viable(x1, v1)
                floor = max(acc_lo, lo) if lo <= hi else acc_lo
                by_jerk = (top2 - v - 2.0 * T * a - 0.5 * T * T * j_lo) / (1.5 * T * T)
                by_floor = (top2 - v - 1.5 * T * a - 0.5 * T * floor) / (T * T)
                soft_hi = min(soft_hi, by_jerk, by_floor)
                if lo <= hi:
                    if buffer > 0.0:
                        # One period further: from the next state the period's
                        # hardest jerk must bring the acceleration back into
                        # the viable interval there. A boundary that bends
                        # faster than the jerk follows is met a period early;
                        # one that does not costs no acceleration.
                        lo2, hi2 = limits.viable(x1 + T * v1, v1 + T * a1)
                        b = min(buffer, 0.1 * (hi - lo))
                        if lo2 <= hi2:
                            # Where the boundary moves by more than the buffer
                            # in a period, the buffer as well.
                            b_lo = b if lo2 - lo > buffer else 0.0
                            b_hi = b if hi - hi2 > buffer else 0.0
                            lo = max(lo + b_lo, lo2 - T * j_hi)
                            hi = min(hi - b_hi, hi2 - T * j_lo)
                        else:
                            lo, hi = lo + b, hi - b
                    soft_lo = (lo - a) * inv_t
                    soft_hi = min(soft_hi, (hi - a) * inv_t)
                else:
                    soft_lo = -math.inf
                ok = soft_lo <= soft_hi and soft_lo <= hard_hi and soft_hi >= hard_lo
                want = (
                    min(max(j_nom, soft_lo), soft_hi) if soft_lo <= soft_hi else soft_hi
                )
            else:
                ok, want = True, j_nom
            j_new = min(max(want, hard_lo), hard_hi)
            if abs(j_new - j) <= tiny:
                j = j_new
                break
            j = j_new
        return j, ok

    def _ruckig_jerk(self, j_lo: float, j_hi: float) -> float:
        """The one jerk bound Ruckig takes [path units/s^3].

        That of the ramp that ends the current acceleration, which is what a
        stop or a hook is timed by.
        """
        a = self.x_ddot
        return j_hi if a < 0.0 else -j_lo if a > 0.0 else min(-j_lo, j_hi)

    def _ruckig(self, inp) -> bool:
        """One Ruckig update into ``self._out``; whether it gave a state."""
        try:
            result = self._otg.update(inp, self._out)
        except Exception:  # ruckig.RuckigError: inputs it cannot take
            return False
        return int(result) >= 0

    def _nominal_velocity(self, v_target, a_target, a_lo, a_hi, j_lo, j_hi):
        """The next state when tracking the velocity ``v_target``, or ``None``."""
        jerk = self._ruckig_jerk(j_lo, j_hi)
        if not (jerk > 0.0 and a_lo < 0.0 < a_hi):
            return None
        inp, out = self._vel_inp, self._out
        inp.current_position = [self.x]
        inp.current_velocity = [self.x_dot]
        inp.current_acceleration = [self.x_ddot]
        inp.target_velocity = [v_target]
        inp.target_acceleration = [min(max(a_target, 0.999 * a_lo), 0.999 * a_hi)]
        inp.max_acceleration = [a_hi]
        inp.min_acceleration = [a_lo]
        inp.max_jerk = [jerk]
        if not self._ruckig(inp):
            return None
        return out.new_position[0], out.new_velocity[0], out.new_acceleration[0]

    def _nominal(self, r, r_dot, r_ddot, v_max, a_lo, a_hi, j_lo, j_hi, x_end):
        """The next state of the position tracking law, or ``None``.

        Ruckig brings the tracking error to zero with this period's bounds,
        shifted by the reference's velocity and acceleration. ``None`` without
        asking it where the reference is at rest at the path end ``x_end``
        and the hardest stop within these bounds passes it (the shield's jerk
        then runs, as when Ruckig fails).
        """
        jerk = self._ruckig_jerk(j_lo, j_hi)
        min_acc, max_acc = a_lo - r_ddot, a_hi - r_ddot
        if not (jerk > 0.0 and min_acc < 0.0 < max_acc):
            return None
        y, y_dot, y_ddot = self.x - r, self.x_dot - r_dot, self.x_ddot - r_ddot
        room = 1e-9 * (v_max + 1e-9)  # Ruckig wants the target strictly inside
        if r >= x_end and r_dot <= room and min_acc <= y_ddot <= max_acc:
            # At rest at the end, which even the hardest stop within these
            # bounds passes: Ruckig's only profiles pass the end and come back
            # at -room, so it fails (after ~40 us) or returns a crawl of days.
            # The path's bounds ahead stop it in time: the shield's wall.
            over = stop_distance(y_dot, y_ddot, jerk, jerk, -min_acc)
            if over < math.inf and y + over > 1e-9 * (1.0 + abs(y)):
                return None
        inp, out = self._inp, self._out
        inp.current_position = [y]
        inp.current_velocity = [y_dot]
        inp.current_acceleration = [y_ddot]
        inp.max_velocity = [max(v_max - r_dot, room)]
        inp.min_velocity = [min(-r_dot, -room)]
        inp.max_acceleration = [max_acc]
        inp.min_acceleration = [min_acc]
        inp.max_jerk = [jerk]
        if not self._ruckig(inp):
            return None
        T = self._dt
        y, yd, ydd = out.new_position[0], out.new_velocity[0], out.new_acceleration[0]
        return (
            r + T * (r_dot + 0.5 * T * r_ddot) + y,
            r_dot + T * r_ddot + yd,
            r_ddot + ydd,
        )


def _viable(limits, x1: float, v1: float, a1: float, tol: float) -> bool:
    """Whether ``(x1, v1, a1)`` is in the viable set of ``limits``.

    ``tol`` [path units/s^2] on the acceleration; the velocity's relative
    tolerance is 1e-6.
    """
    if v1 > limits.viable_velocity(x1) * (1.0 + 1e-6):
        return False
    lo, hi = limits.viable(x1, v1)
    return lo - tol <= a1 <= hi + tol


def _stops_in(state, zone: ConstantJerkLimits) -> bool:
    """Whether a next state ``(x, v, a)`` can still stop within ``zone``."""
    if state is None:
        return True  # nothing to check: the shield takes over
    tol = 1e-9 * (abs(zone.acc_min) + abs(zone.acc_max))
    return _viable(zone, *state, tol)


# ---- the compiled step

_CORES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _compile_limits(limits):
    """The kernel's copy of ``limits`` (``trajscale._jerk.LimitsCore``).

    Built from the limits' :class:`~trajscale.jerklimits.JerkKernelSetup`
    (their ``kernel_setup()``): exactly a :class:`ConstantJerkLimits`, or
    exactly a :class:`~trajscale.viability.PathJerkLimits` with its own
    tables and viable set, whose every method the kernel transcribes.
    ``None`` for any other object (no ``kernel_setup``, or one that returns
    ``None``: a subclass, another implementation of :class:`JerkLimits`): the
    reference's step then runs. Built once per limits object.
    """
    try:
        return _CORES[limits]
    except (KeyError, TypeError):  # not yet, or not weakly referable
        pass
    make = getattr(limits, "kernel_setup", None)
    setup = make() if callable(make) else None
    core = None if setup is None else _limits_core(setup)
    with contextlib.suppress(TypeError):  # not weakly referable: built again
        _CORES[limits] = core
    return core


def _limits_core(setup: JerkKernelSetup):
    """``trajscale._jerk.LimitsCore`` of a setup: its fields in C's order."""
    if setup.constant is not None:
        return _jerk.LimitsCore(
            setup.constant.numbers(), None, setup.x_final, setup.jerk_reserve
        )
    local, viable = setup.local, setup.viable
    end = viable.end_zone
    path = (
        local.velocity_cap,
        local.acceleration_rows,
        local.jerk_rows,
        local.inv_dx,
        local.x_final,
        local.last,
        viable.v_top_15,
        viable.lo,
        viable.hi,
        viable.rows,
        viable.zone,
        viable.inv_dx,
        viable.last,
        None if end is None else (end[0], end[1].numbers()),
    )
    return _jerk.LimitsCore(None, path, setup.x_final, setup.jerk_reserve)


if _jerk is not None:
    _jerk.configure(PyJerkFilter.step, _compile_limits)

    class JerkFilter(_jerk.JerkCore, PyJerkFilter):  # noqa: D101 (the reference's)
        __doc__ = PyJerkFilter.__doc__
        # The state (x, x_dot, x_ddot, jerk, a_mean, bounds, the status) and
        # step() are the kernel's; the rest is the reference's. A step on
        # limits the kernel does not know runs the reference's step.
        __init__ = PyJerkFilter.__init__

        def __getstate__(self):
            """The reference's attributes, for copy and pickle."""
            state = {name: getattr(self, name) for name in _KERNEL_STATE}
            state.update(self.__dict__)
            return state

        def __setstate__(self, state):
            for name, value in state.items():
                setattr(self, name, value)

    #: What the kernel holds of a filter (the reference's attributes).
    _KERNEL_STATE = (
        "x",
        "x_dot",
        "x_ddot",
        "jerk",
        "a_mean",
        "bounds",
        "_status",
        "_conflict",
        "_dt",
        "_otg",
        "_inp",
        "_out",
        "_vel_inp",
    )

else:
    JerkFilter = PyJerkFilter  # type: ignore[misc]
