"""The bounds a third-order filter works within, and the kernel's setup.

:class:`JerkLimits` is what :class:`~trajscale.jerkfilter.JerkFilter` reads
each period (its :class:`LocalLimits` at a position, the viable set);
:class:`ConstantJerkLimits` is the closed-form case (tests, examples, the
end zone of :class:`~trajscale.viability.ViableSet`).

:class:`JerkKernelSetup` is the one seam of the compiled step
(``trajscale._jerk``, transcribing :class:`~trajscale.jerkfilter.PyJerkFilter`):
every number the kernel reads of a limits object, given by that object's
``kernel_setup()`` (:meth:`ConstantJerkLimits.kernel_setup`,
:meth:`~trajscale.viability.PathJerkLimits.kernel_setup`), from its own
tables. The kernel copies them; it reads no other attribute and writes into
no Python object but Ruckig's inputs, as the reference does.

Units: ``x`` [path units], velocities [path units/s], accelerations [path
units/s^2], jerks [path units/s^3].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = [
    "ConstantJerkLimits",
    "JerkKernelSetup",
    "JerkLimits",
    "KernelConstant",
    "KernelLocalTables",
    "KernelViableTables",
    "LocalLimits",
    "stop_distance",
]


class LocalLimits(Protocol):
    """The bounds at one path position (see :meth:`JerkLimits.local`).

    Attributes:
        velocity_bound: ``xdot+`` [path units/s].
        velocity_slope: ``d xdot+ / dx`` [1/s].
    """

    velocity_bound: float
    velocity_slope: float

    def acceleration_bounds(self, v: float) -> tuple[float, float]:
        """``[U-, U+]`` at path velocity ``v`` [path units/s^2]."""

    def jerk_bounds(self, v: float, a: float) -> tuple[float, float]:
        """``[J-, J+]`` at ``(v, a)`` [path units/s^3]."""


class JerkLimits(Protocol):
    """The bounds a :class:`JerkFilter` works within (units as the module).

    Attributes:
        x_final: End of the path [path units]; the filter stops there.
        end_zone: ``None``, or ``(x_start, bounds)``: from ``x_start`` on,
            the filter stops by its nominal law within the constant
            ``bounds`` (a :class:`ConstantJerkLimits`), whose viable set
            :meth:`viable` is there.
        jerk_reserve: Fraction of the jerk bounds the viable set leaves
            unused; the nominal law plans without it as well, and only the
            shield, catching up, uses the whole bounds.
    """

    x_final: float
    end_zone: tuple[float, ConstantJerkLimits] | None
    #: Fraction of the jerk bounds the viable set leaves for the filter's
    #: period-long steps; the nominal law plans without it too.
    jerk_reserve: float

    def local(self, x: float) -> LocalLimits:
        """The per-period bounds at ``x``."""

    def viable(self, x: float, v: float) -> tuple[float, float]:
        """Viable accelerations at ``(x, v)`` [path units/s^2].

        From ``(x, v, a)`` with ``a`` inside, every bound can be held up to
        a stop at ``x_final``; ``lo > hi`` where none is.
        """

    def viable_velocity(self, x: float) -> float:
        """The largest viable path velocity at ``x`` [path units/s]."""


@dataclass(frozen=True)
class KernelConstant:
    """Constant bounds as the kernel reads them (:class:`ConstantJerkLimits`).

    Attributes:
        vel_max: ``xdot+`` [path units/s].
        acc_min: ``U-`` [path units/s^2].
        acc_max: ``U+`` [path units/s^2].
        jerk_min: ``J-`` [path units/s^3].
        jerk_max: ``J+`` [path units/s^3].
        x_final: End of the path [path units] (``inf``: none).
        jerk_down: The viable set's lowering jerk, ``-J- (1 - reserve)`` > 0.
        jerk_up: The viable set's raising jerk, ``J+ (1 - reserve)`` > 0.
    """

    vel_max: float
    acc_min: float
    acc_max: float
    jerk_min: float
    jerk_max: float
    x_final: float
    jerk_down: float
    jerk_up: float

    def numbers(self) -> tuple[float, ...]:
        """The fields in their order."""
        return (
            self.vel_max,
            self.acc_min,
            self.acc_max,
            self.jerk_min,
            self.jerk_max,
            self.x_final,
            self.jerk_down,
            self.jerk_up,
        )


@dataclass(frozen=True)
class KernelLocalTables:
    """:meth:`~trajscale.pathlimits.PathLimits.local`'s tables, for the kernel.

    Attributes:
        velocity_cap: ``xdot+`` per grid point [path units/s], ``(grid + 1,)``.
        acceleration_rows: ``(coef, limit, b, g, f)`` rows, ``(grid + 1, k, 5)``.
        jerk_rows: ``(coef, limit, pa, pf, p3, p2, p1)`` rows,
            ``(grid + 1, k, 7)``.
        inv_dx: ``1 / dx`` [1/path units].
        x_final: End of the path [path units].
        last: The last grid index (``grid``).
    """

    velocity_cap: np.ndarray
    acceleration_rows: np.ndarray
    jerk_rows: np.ndarray
    inv_dx: float
    x_final: float
    last: int


@dataclass(frozen=True)
class KernelViableTables:
    """:class:`~trajscale.viability.ViableSet`'s tables, for the kernel.

    Attributes:
        v_top_15: ``v_top ** 1.5`` per grid point, ``(grid + 1,)``.
        lo: Lowest viable ``a`` per grid point and row [path units/s^2].
        hi: Highest viable ``a`` per grid point and row [path units/s^2].
        rows: Velocity rows above ``v = 0``.
        zone: First grid index of the end zone.
        inv_dx: ``1 / dx`` [1/path units].
        last: The last grid index.
        end_zone: ``(x_start, KernelConstant)`` of the end zone, or ``None``.
    """

    v_top_15: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    rows: int
    zone: int
    inv_dx: float
    last: int
    end_zone: tuple[float, KernelConstant] | None


@dataclass(frozen=True)
class JerkKernelSetup:
    """Everything the compiled step reads of one :class:`JerkLimits`.

    Either ``constant`` (a :class:`ConstantJerkLimits`) or ``local`` and
    ``viable`` (a :class:`~trajscale.viability.PathJerkLimits`).

    Attributes:
        x_final: End of the path [path units].
        jerk_reserve: :attr:`JerkLimits.jerk_reserve`.
        constant: The constant bounds, or ``None``.
        local: The per-period bounds' tables, or ``None``.
        viable: The viable set's tables, or ``None``.
    """

    x_final: float
    jerk_reserve: float
    constant: KernelConstant | None = None
    local: KernelLocalTables | None = None
    viable: KernelViableTables | None = None


class ConstantJerkLimits:
    """Constant bounds, with their exact viable set: for tests and examples.

    Args:
        vel_max: ``xdot+`` [path units/s] (``xdot- = 0``).
        acc_min: ``U-`` < 0 [path units/s^2].
        acc_max: ``U+`` > 0 [path units/s^2].
        jerk_min: ``J-`` < 0 [path units/s^3].
        jerk_max: ``J+`` > 0 [path units/s^3].
        x_final: End of the path [path units] (``inf``: no end).
        reserve: Fraction of the jerk bounds the viable set leaves unused,
            so that the filter's period-long steps, which meet a boundary
            up to one period late, still have room to follow it.

    The viable accelerations at ``(x, v)`` are those from which the
    jerk-limited motion, with the jerk bounds shrunk by ``reserve``, can
    bring ``a`` back to 0 before ``v`` passes ``vel_max`` or below 0, and
    stop by ``x_final``. It is its own :meth:`local` bounds.
    """

    end_zone = None
    velocity_slope = 0.0

    def __init__(
        self,
        vel_max: float,
        acc_min: float,
        acc_max: float,
        jerk_min: float,
        jerk_max: float,
        x_final: float = math.inf,
        reserve: float = 0.05,
    ) -> None:
        if not (vel_max > 0 and acc_min < 0 < acc_max and jerk_min < 0 < jerk_max):
            raise ValueError(
                "expected vel_max > 0, acc_min < 0 < acc_max, jerk_min < 0 < jerk_max"
            )
        if not 0.0 <= reserve < 1.0:
            raise ValueError(f"reserve = {reserve!r}: expected a fraction in [0, 1)")
        self.jerk_reserve = float(reserve)
        self._jd = -jerk_min * (1.0 - reserve)  # the viable set's jerks
        self._ju = jerk_max * (1.0 - reserve)
        self.vel_max = self.velocity_bound = float(vel_max)
        self.acc_min, self.acc_max = float(acc_min), float(acc_max)
        self.jerk_min, self.jerk_max = float(jerk_min), float(jerk_max)
        self.x_final = float(x_final)

    def local(self, x):
        return self

    def kernel_constant(self) -> KernelConstant:
        """These bounds and their viable set's jerks, for the kernel."""
        return KernelConstant(
            self.vel_max,
            self.acc_min,
            self.acc_max,
            self.jerk_min,
            self.jerk_max,
            self.x_final,
            self._jd,
            self._ju,
        )

    def kernel_setup(self) -> JerkKernelSetup | None:
        """The compiled step's setup; ``None`` for a subclass (not transcribed)."""
        if type(self) is not ConstantJerkLimits:
            return None
        return JerkKernelSetup(
            self.x_final, self.jerk_reserve, constant=self.kernel_constant()
        )

    def acceleration_bounds(self, v):
        return self.acc_min, self.acc_max

    def jerk_bounds(self, v, a):
        return self.jerk_min, self.jerk_max

    def viable_velocity(self, x):
        if not math.isfinite(self.x_final):
            return self.vel_max
        room = self.x_final - x
        if room <= 0.0:
            return 0.0
        if self._stoppable(self.vel_max, room):
            return self.vel_max
        good, bad = 0.0, self.vel_max
        for _ in range(60):
            mid = 0.5 * (good + bad)
            if self._stoppable(mid, room):
                good = mid
            else:
                bad = mid
        return good

    def _stoppable(self, v, room):
        lo = max(self.acc_min, -math.sqrt(2.0 * self._ju * v))
        return self.stop_distance(v, lo) <= room

    def stop_distance(self, v: float, a: float) -> float:
        """Shortest distance to rest from ``(v, a)`` [path units].

        Within the viable set's (reserved) jerk bounds; ``inf`` if ``a`` is so
        negative that ``v`` would pass 0 first.
        """
        return stop_distance(v, a, self._jd, self._ju, -self.acc_min)

    def viable(self, x, v):
        if v < -1e-12 or v > self.vel_max * (1 + 1e-12):
            return math.inf, -math.inf
        v = min(max(v, 0.0), self.vel_max)
        hi = min(self.acc_max, math.sqrt(2.0 * self._jd * (self.vel_max - v)))
        lo = max(self.acc_min, -math.sqrt(2.0 * self._ju * v))
        if math.isfinite(self.x_final):
            room = self.x_final - x
            if room < 0.0 or self.stop_distance(v, lo) > room * (1 + 1e-12) + 1e-15:
                return math.inf, -math.inf
            if self.stop_distance(v, hi) > room:
                good, bad = lo, hi
                for _ in range(60):
                    mid = 0.5 * (good + bad)
                    if self.stop_distance(v, mid) <= room:
                        good = mid
                    else:
                        bad = mid
                hi = good
        return lo, hi


def stop_distance(v: float, a: float, jd: float, ju: float, floor: float) -> float:
    """Shortest distance to rest from ``(v, a)`` under constant bounds.

    The jerk within ``[-jd, ju]``, the acceleration above ``-floor`` (all
    three > 0). ``inf`` if ``a`` is so negative that ``v`` would pass 0
    first.
    """
    if a < 0.0 and a * a > 2.0 * ju * v * (1 + 1e-12) + 1e-300:
        return math.inf
    a_min = -math.sqrt(max(v + a * a / (2.0 * jd), 0.0) / (0.5 / jd + 0.5 / ju))
    if a_min > a:  # only the final ramp
        a_min = a
    if a_min >= -floor:
        t1, t2, t3 = (a - a_min) / jd, 0.0, -a_min / ju
    else:
        a_min = -floor
        t1 = (a + floor) / jd
        t3 = floor / ju
        t2 = (
            v + (a * a - floor * floor) / (2.0 * jd) - floor * floor / (2.0 * ju)
        ) / floor
        t2 = max(t2, 0.0)
    d = 0.0
    for dur, jerk in ((t1, -jd), (t2, 0.0), (t3, ju)):
        d += v * dur + 0.5 * a * dur * dur + jerk * dur**3 / 6.0
        v += a * dur + 0.5 * jerk * dur * dur
        a += jerk * dur
    return d
