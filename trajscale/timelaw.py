"""Reference time-laws ``r(t)`` along the path.

A :class:`TimeLaw` gives the nominal path parameter ``r(t)`` [path units]
with its first and second time derivatives, for ``t`` in [s]. It starts at
``r(0) = 0`` and after :attr:`TimeLaw.duration` it is held at its final value
(``r_dot = 0``). The filter is fed ``r`` sampled at the control instants and
its forward difference; the run without the filter uses the exact
derivatives.

New time-laws are one class here plus a name in :data:`TIME_LAW_TYPES`.
"""

from __future__ import annotations

import abc
import bisect
import math
from collections.abc import Sequence

from .exceptions import PathError

__all__ = [
    "Linear",
    "PiecewisePolynomial",
    "TIME_LAW_TYPES",
    "TimeLaw",
    "Trapezoidal",
]


#: Largest magnitude of ``r``, ``r_dot``, ``r_ddot`` a time-law may reach
#: (the filter's own limit, :mod:`trajscale.filter`).
_MAX = 1e100
_MIN = -_MAX


class TimeLaw(abc.ABC):
    """A nominal time-law ``r(t)``, held after :attr:`duration`.

    Attributes:
        duration: Time [s] after which ``r`` is held at :attr:`x_final`.
    """

    duration: float

    @abc.abstractmethod
    def evaluate(self, t: float) -> tuple[float, float, float]:
        """The reference and its derivatives at time ``t`` [s].

        Returns:
            ``r(t)`` [path units], ``r_dot(t)`` [path units/s] and
            ``r_ddot(t)`` [path units/s^2].
        """

    def r(self, t: float) -> float:
        """``r(t)`` alone [path units]."""
        return self.evaluate(t)[0]

    @property
    def x_final(self) -> float:
        """The value ``r`` is held at [path units]."""
        return self.r(self.duration)


def _number(value, key: str) -> float:
    """``float(value)`` for a real number, else a :class:`PathError` on ``key``."""
    if not isinstance(value, bool):
        try:
            return float(value)
        except (TypeError, ValueError, OverflowError):
            pass
    raise PathError(f"expected a number, got {value!r}", key=key)


def _positive(name: str, value: float) -> float:
    v = _number(value, f"time_law.{name}")
    if not (math.isfinite(v) and v > 0.0):
        raise PathError(f"must be a number > 0, got {value!r}", key=f"time_law.{name}")
    return v


class PiecewisePolynomial(TimeLaw):
    """Polynomials in absolute time, one per interval, held after the last.

    ``r(t) = sum_i c_i t^i`` on ``[t_{j-1}, t_j]``: the paper's (32) is
    ``[0, 0, pi/12]`` up to 2 s, ``[-pi/3, pi/3]`` up to 6 s and
    ``[2 pi/3, pi/6]`` up to 8 s.

    Args:
        breaks: Interval ends ``t_1 < t_2 < ...`` [s]; the first starts at 0.
        coeffs: One coefficient list per interval, lowest power first
            [path units/s^i].

    Raises:
        PathError: Breaks not increasing, ``r(0) != 0``, or ``r`` jumping
            between two intervals.
    """

    def __init__(self, breaks: Sequence[float], coeffs: Sequence[Sequence[float]]):
        key = "time_law.pieces"
        self.breaks = [_number(b, f"{key}[{j}].until") for j, b in enumerate(breaks)]
        self.coeffs = []
        for j, cs in enumerate(coeffs):
            if isinstance(cs, (str, bytes)) or not hasattr(cs, "__iter__"):
                raise PathError(
                    f"expected a list of coefficients, got {cs!r}",
                    key=f"{key}[{j}].coeffs",
                )
            self.coeffs.append(
                [_number(c, f"{key}[{j}].coeffs[{i}]") for i, c in enumerate(cs)]
            )
        if not self.breaks or len(self.breaks) != len(self.coeffs):
            raise PathError(
                "give one 'until' time and one coefficient list per piece",
                key="time_law.pieces",
            )
        prev = 0.0
        for j, b in enumerate(self.breaks):
            if not (math.isfinite(b) and b > prev):
                raise PathError(
                    f"piece {j} ends at {b} s, not after {prev} s",
                    key=f"time_law.pieces[{j}].until",
                    hint="the 'until' times must increase from 0",
                )
            if not self.coeffs[j] or not all(math.isfinite(c) for c in self.coeffs[j]):
                raise PathError(
                    "coefficients must be a non-empty list of finite numbers",
                    key=f"time_law.pieces[{j}].coeffs",
                )
            prev = b
        self.duration = self.breaks[-1]
        r0 = self._poly(0, 0.0)[0]
        if abs(r0) > 1e-12:
            raise PathError(
                f"r(0) = {r0:.6g}, the time-law must start at 0",
                key="time_law.pieces[0].coeffs",
                hint="make the constant coefficient of the first piece 0",
            )
        for j, end in enumerate(self.breaks):  # overflow, sampled on each piece
            start = self.breaks[j - 1] if j else 0.0
            for i in range(17):
                t = start + (end - start) * i / 16
                if not all(_MIN <= v <= _MAX for v in self._poly(j, t)):
                    raise PathError(
                        f"r(t) or its derivatives overflow at t = {t:g} s",
                        key=f"time_law.pieces[{j}].coeffs",
                        hint="give coefficients and times of a sensible size",
                    )
        for j in range(1, len(self.breaks)):
            t = self.breaks[j - 1]
            left, right = self._poly(j - 1, t)[0], self._poly(j, t)[0]
            if abs(left - right) > 1e-9 * max(1.0, abs(left)):
                raise PathError(
                    f"r jumps from {left:.6g} to {right:.6g} at t = {t:g} s",
                    key=f"time_law.pieces[{j}].coeffs",
                    hint="each piece must start where the previous one ends",
                )

    @classmethod
    def from_config(cls, pieces) -> PiecewisePolynomial:
        """From YAML ``pieces: [{until: t [s], coeffs: [c0, c1, ...]}, ...]``."""
        if not isinstance(pieces, list) or not pieces:
            raise PathError(
                "expected a list of pieces {until: ..., coeffs: [...]}",
                key="time_law.pieces",
            )
        breaks, coeffs = [], []
        for j, piece in enumerate(pieces):
            if not isinstance(piece, dict) or set(piece) != {"until", "coeffs"}:
                raise PathError(
                    f"piece {j} must have exactly the keys 'until' and 'coeffs', "
                    f"got {piece!r}",
                    key=f"time_law.pieces[{j}]",
                )
            if not isinstance(piece["coeffs"], list):
                raise PathError(
                    "expected a list of coefficients, lowest power first",
                    key=f"time_law.pieces[{j}].coeffs",
                )
            breaks.append(piece["until"])
            coeffs.append(piece["coeffs"])
        return cls(breaks, coeffs)

    def _poly(self, j: int, t: float) -> tuple[float, float, float]:
        r = rd = rdd = 0.0
        for i in range(len(self.coeffs[j]) - 1, -1, -1):  # Horner, with derivatives
            rdd = rdd * t + 2.0 * rd
            rd = rd * t + r
            r = r * t + self.coeffs[j][i]
        return r, rd, rdd

    def evaluate(self, t):
        if t >= self.duration:
            return self._poly(len(self.breaks) - 1, self.duration)[0], 0.0, 0.0
        j = bisect.bisect_left(self.breaks, t) if t > 0.0 else 0
        return self._poly(j, max(t, 0.0))


class Trapezoidal(TimeLaw):
    """Rest-to-rest trapezoidal velocity profile from 0 to ``x_final``.

    Accelerates at ``a_max``, cruises at ``v_max``, brakes at ``a_max``; a
    triangle when ``v_max`` is not reached.

    Args:
        x_final: Distance along the path [path units].
        v_max: Cruise velocity [path units/s].
        a_max: Acceleration and deceleration [path units/s^2].
    """

    def __init__(self, x_final: float, v_max: float, a_max: float):
        self._x_final = _positive("x_final", x_final)
        self.v_max = _positive("v_max", v_max)
        self.a_max = _positive("a_max", a_max)
        t_acc = self.v_max / self.a_max
        if self.a_max * (t_acc * t_acc) > self._x_final:  # triangle
            t_acc = math.sqrt(self._x_final / self.a_max)
            self.v_peak = self.a_max * t_acc
            t_cruise = 0.0
        else:
            self.v_peak = self.v_max
            t_cruise = (self._x_final - self.a_max * (t_acc * t_acc)) / self.v_max
        self.t_acc = t_acc
        self.t_cruise = t_cruise
        self.duration = 2.0 * t_acc + t_cruise

    @property
    def x_final(self) -> float:
        return self._x_final

    def evaluate(self, t):
        a, ta, tc, v = self.a_max, self.t_acc, self.t_cruise, self.v_peak
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < ta:
            return 0.5 * a * t * t, a * t, a
        if t < ta + tc:
            return 0.5 * a * ta * ta + v * (t - ta), v, 0.0
        if t < self.duration:
            s = self.duration - t
            return self._x_final - 0.5 * a * s * s, a * s, -a
        return self._x_final, 0.0, 0.0


class Linear(TimeLaw):
    """``r(t) = rate t`` until ``x_final``, then held.

    Args:
        rate: Velocity [path units/s].
        x_final: Value ``r`` is held at [path units].
    """

    def __init__(self, rate: float, x_final: float):
        self.rate = _positive("rate", rate)
        self._x_final = _positive("x_final", x_final)
        self.duration = self._x_final / self.rate

    @property
    def x_final(self) -> float:
        return self._x_final

    def evaluate(self, t):
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= self.duration:
            return self._x_final, 0.0, 0.0
        return self.rate * t, self.rate, 0.0


#: YAML ``time_law.type`` names and the classes they build.
TIME_LAW_TYPES: dict[str, type[TimeLaw]] = {
    "piecewise_polynomial": PiecewisePolynomial,
    "trapezoidal": Trapezoidal,
    "linear": Linear,
}
