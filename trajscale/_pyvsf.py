"""The filter's readable reference: :class:`PyVSFilter` and the law it evaluates.

The paper's Section III (eqs. 17-31), written for reading: the compiled
kernel ``trajscale._vsf`` (``trajscale/_vsf.c``) transcribes these functions
operation by operation, without floating-point contraction, and both give
the same bits (``tests/test_filter_parity.py``). :mod:`trajscale.filter`
documents the law, its policy outside the paper's domain and its numerics,
and runs the kernel where it is built, this module otherwise.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence

import numpy as np

from ._filter_types import (
    _ACC_EMPTY,
    _LIMIT_CONFLICT,
    _MUST,
    _NUMERIC_FALLBACK,
    _OUT_OF_DOMAIN,
    _RDOT_SATURATED,
    _VEL_EMPTY,
    _VEL_OUTSIDE,
    Bounds,
    FilterStatus,
    FilterTrace,
)

_INF = math.inf
_ceil = math.ceil
_floor = math.floor
_sqrt = math.sqrt
_MAX_ABS = 1e100  # largest magnitude accepted for r, r_dot and the state
#: How far beyond ``vel_max`` (relative to ``max(|vel_min|, |vel_max|)``) a
#: step's velocity may round before the ceiling clips it (the subnormals).
_CEILING_REL = 1e-12
#: Smallest normal double: below it a ``vel_max`` is held exactly.
_MIN_NORMAL = sys.float_info.min
#: Ratio of the acceleration bounds beyond which (30) is evaluated in
#: velocity units (:func:`_law_y`), where it does not cancel.
_ASYMMETRY = 64.0
#: Smallest T |U| [path units/s] the paper's coordinates are used with.
_TINY_QUANTUM = 2.0**-1000
#: Velocity bounds below this fraction of T |U| make the z coordinates subnormal.
_SUBNORMAL_Z = 2.0**-900


def _check_finite(name: str, value: float) -> float:
    value = float(value)
    if not -_MAX_ABS <= value <= _MAX_ABS:
        raise ValueError(
            f"{name} = {value!r}: expected a finite number within +-{_MAX_ABS:g}"
        )
    return value


class PyVSFilter:
    """The paper's nonlinear variable-structure filter (eqs. 17-31).

    :class:`VSFilter` is this class or, where the extension is built, the
    same law compiled (:data:`IMPLEMENTATION` tells which); this pure-Python
    one is the readable reference the compiled one is tested against.

    Args:
        dt: Sampling period ``T`` [s], > 0.
        x: Initial path position [path units].
        x_dot: Initial path velocity [path units/s].

    Attributes:
        x: Path position at the current sample [path units].
        x_dot: Path velocity at the current sample [path units/s].
        u: Acceleration applied over the last period [path units/s^2]
            (0 before the first step).

    Example:
        >>> f = VSFilter(dt=1e-3)
        >>> b = Bounds(acc_min=-2.0, acc_max=1.0, vel_min=0.0, vel_max=0.5)
        >>> u = f.step(r=1.0, r_dot=0.0, bounds=b)
        >>> u == b.acc_max
        True
    """

    __slots__ = ("_dt", "x", "x_dot", "u", "_status")

    def __init__(self, dt: float, x: float = 0.0, x_dot: float = 0.0) -> None:
        dt = float(dt)
        if not 1.0 / _MAX_ABS <= dt <= _MAX_ABS:
            raise ValueError(
                f"dt = {dt!r} s: the sampling period must be > 0, "
                f"from {1.0 / _MAX_ABS:g} to {_MAX_ABS:g} s"
            )
        self._dt = dt
        self.x = _check_finite("x", x)
        self.x_dot = _check_finite("x_dot", x_dot)
        self.u = 0.0
        self._status = 0

    @property
    def dt(self) -> float:
        """Sampling period ``T`` [s]."""
        return self._dt

    @property
    def status(self) -> FilterStatus:
        """What the last :meth:`step` met and did; ``OK`` inside the domain."""
        return FilterStatus(self._status)

    @property
    def status_code(self) -> int:
        """:attr:`status` as a plain int, cheaper in a loop."""
        return self._status

    def reset(self, x: float = 0.0, x_dot: float = 0.0) -> None:
        """Set the state to ``(x, x_dot)`` [path units, path units/s]."""
        self.x = _check_finite("x", x)
        self.x_dot = _check_finite("x_dot", x_dot)
        self.u = 0.0
        self._status = 0

    def step(self, r: float, r_dot: float, bounds: Bounds) -> float:
        """Advance one period.

        Args:
            r: Reference ``r_k`` at the current sample [path units].
            r_dot: Reference velocity ``r_dot_k`` [path units/s], the forward
                difference ``(r_{k+1} - r_k) / dt`` held over the period.
            bounds: Bounds of this period.

        Returns:
            ``u_k`` [path units/s^2], the acceleration applied over the coming
            period. On return :attr:`x` and :attr:`x_dot` hold sample ``k+1``
            by (17), and :attr:`status` tells whether the bounds were outside
            the paper's domain.

        Raises:
            ValueError: ``r`` or ``r_dot`` not finite (or beyond 1e100), a
                bound is NaN, or the bounds would take the state beyond
                1e100; the state is then left unchanged.
        """
        if not (-_MAX_ABS <= r <= _MAX_ABS and -_MAX_ABS <= r_dot <= _MAX_ABS):
            _check_finite("r", r)
            _check_finite("r_dot", r_dot)
        status = bounds._flags
        lo = bounds.acc_min
        hi = bounds.acc_max
        vlo = bounds.vel_min
        vhi = bounds.vel_max
        if status:
            if status < 0:
                raise ValueError(f"{bounds!r}: a bound is NaN")
            if vlo == _INF:  # no finite velocity is allowed
                raise ValueError(
                    f"{bounds!r}: a velocity floor of +inf would take the state "
                    f"beyond +-{_MAX_ABS:g}"
                )
            if status & _VEL_EMPTY:
                vhi = vlo
        T = self._dt
        x = self.x
        xd = self.x_dot

        # (31): the reference velocity is saturated into the velocity bounds.
        if r_dot > vhi:
            rd = vhi
            status |= _RDOT_SATURATED
        elif r_dot < vlo:
            rd = vlo
            status |= _RDOT_SATURATED
        else:
            rd = r_dot
        if xd < vlo or xd > vhi:
            status |= _VEL_OUTSIDE
        y = x - r
        yd = xd - rd

        am, ap = lo, hi
        try:
            if not status & _OUT_OF_DOMAIN:
                u = _law(T, y, yd, rd, vlo, vhi, lo, hi)
            elif status & _ACC_EMPTY:
                u = _brake(lo, hi, y, yd, T)
            else:
                am, ap = _law_bounds(lo, hi, y, yd, T)
                u = _law(T, y, yd, rd, vlo, vhi, am, ap)
        except (ZeroDivisionError, OverflowError, ValueError):
            u = math.nan  # under- or overflow at extreme magnitudes: see below
        if u != u:
            # The paper's (z, z_dot) plane under- or overflowed: the same law
            # in the (y, y_dot) plane, which keeps the velocity bounds.
            status |= _NUMERIC_FALLBACK
            u = _law_y(T, y, yd, rd, vlo, vhi, am, ap)
        if status & _OUT_OF_DOMAIN and not status & _ACC_EMPTY:
            # Inside the domain the reply lies in [U-, U+] already; outside,
            # where (am, ap) stood in for (lo, hi), it is clipped back.
            if u < lo:
                u = lo
            elif u > hi:
                u = hi
            if u == _INF or u == -_INF:
                u = math.copysign(_surrogate(y, yd, T), u)

        # The velocity floor comes last: never backward along the path.
        if xd >= vlo:
            floor = (vlo - xd) / T
            if u < floor:
                u = floor
        if status & _MUST and (u > hi or (lo > 0.0 and xd + T * lo > vhi)):
            status |= _LIMIT_CONFLICT  # the floor beat U+, or U- beat vel_max

        # State update (17): exact discretisation of the double integrator.
        xd_next = xd + T * u
        if xd >= vlo > xd_next:
            xd_next = vlo
        elif (
            xd <= vhi < xd_next
            and lo <= 0.0
            and (
                vhi < _MIN_NORMAL
                or xd_next - vhi > _CEILING_REL * max(abs(vlo), abs(vhi))
            )
        ):
            # Rounding in the subnormal range (T u rounded up to a whole
            # subnormal step beyond vel_max): there the ceiling holds
            # exactly. At ordinary magnitudes the reply is within 1e-12 of
            # it and this never acts (benchmarks/fuzz_filter.py), so runs
            # there keep their numbers bit for bit.
            xd_next = vhi
        x_next = x + T * xd + 0.5 * T * T * u
        if not (-_MAX_ABS <= x_next <= _MAX_ABS and -_MAX_ABS <= xd_next <= _MAX_ABS):
            raise ValueError(
                f"{bounds!r} with u = {u!r}: the step would take the state to "
                f"x = {x_next!r}, x_dot = {xd_next!r}, beyond +-{_MAX_ABS:g}"
            )
        self.x = x_next
        self.x_dot = xd_next
        self.u = u
        self._status = status
        return u


def _surrogate(y: float, yd: float, T: float) -> float:
    """Finite stand-in for an infinite acceleration bound [units/s^2].

    Twice the magnitude the two-step deadbeat reply needs, so the state lies
    inside the boundary layer and the law replies deadbeat.
    """
    s = 2.0 * (abs(y) / (T * T) + 2.0 * abs(yd) / T)
    return s if s > 0.0 else 1.0


def _law_bounds(
    lo: float, hi: float, y: float, yd: float, T: float
) -> tuple[float, float]:
    """Bounds ``am < 0 < ap`` for the law where ``lo <= hi`` leave the domain.

    A side of the wrong sign takes the mirror of the other side, an infinite
    side the deadbeat surrogate.
    """
    am = lo if -_INF < lo < 0.0 else None
    ap = hi if 0.0 < hi < _INF else None
    if am is None and ap is None:
        ap = _surrogate(y, yd, T)
        am = -ap
    elif am is None:
        am = -_surrogate(y, yd, T) if lo == -_INF else -ap
    elif ap is None:
        ap = _surrogate(y, yd, T) if hi == _INF else -am
    return am, ap


def _brake(lo: float, hi: float, y: float, yd: float, T: float) -> float:
    """Braking reply for an empty acceleration interval [units/s^2]."""
    mag = max(abs(lo), abs(hi))
    if mag == _INF:
        mag = _surrogate(y, yd, T)
    return -mag


def _law_y(
    T: float,
    y: float,
    yd: float,
    rd: float,
    vlo: float,
    vhi: float,
    am: float,
    ap: float,
) -> float:
    """Control law C, (18)-(30), evaluated in the ``(y, y_dot)`` plane.

    The same law as :func:`_law`, for finite ``am < 0 < ap``: (18)-(30)
    amount to ``u = clip((y_dot~ - y_dot) / T, am, ap)``, the one-step move
    onto the sliding surface ``y_dot~ = z_dot~ T |alpha|``, which is (28)
    with ``gamma = z`` capped by the velocity bound of its side, (26) being
    ``z_dot~ <= z_dot+`` (or ``>= z_dot-``) since (28) is monotonic. Here
    the surface is computed in velocity units, so nothing is divided by
    ``T |alpha|`` and multiplied back: it holds where the paper's
    coordinates under- or overflow (bounds of 1e-320 beside 1e2, velocities
    far below one period's acceleration) and where (30) cancels. ``x_dot``
    then stays within ``[vlo, vhi]`` from inside them, to rounding.
    """
    s = y / T + 0.5 * yd
    if s > 0.0:  # ahead: U+ is the side that brings y_dot back
        surface = -_descent(s, T, ap)
        floor = vlo - rd
        if surface < floor:
            surface = floor
    else:
        surface = _descent(-s, T, -am)
        ceiling = vhi - rd
        if surface > ceiling:
            surface = ceiling
    u = (surface - yd) / T
    if u < am:
        return am
    if u > ap:
        return ap
    return u


def _descent(d: float, T: float, a: float) -> float:
    """Speed of the sliding surface (28) at ``|s| = d`` [path units/s].

    ``quantum = T a``, for ``a = |alpha|``, is the velocity [path units/s]
    one period of the braking side changes; ``m`` of (27) is taken from
    ``d / quantum`` and the surface ``quantum (m - 1)/2 + d/m`` is a sum of
    two positive terms. Where ``d / quantum`` overflows or ``quantum``
    underflows (``m`` beyond 1e150) the surface is its limit
    ``sqrt(2 d T) sqrt(a)``, exact to ``1/m``, its factors kept apart so
    that a subnormal ``a`` still counts.
    """
    quantum = T * a
    q = d / quantum if quantum > 0.0 else _INF
    if q < 1.0:  # m = 1: the last step to the origin (0 * inf avoided)
        return d
    if q > 1e300:
        return _sqrt(2.0 * d * T) * _sqrt(a)
    if q != q:  # inf / inf (an infinite bound): no surface, the state check
        return math.nan  # of the step reports the state beyond 1e100
    m = _floor(0.5 * (1.0 + _sqrt(1.0 + 8.0 * q)))  # (27)
    return 0.5 * quantum * (m - 1) + d / m


def _law(
    T: float,
    y: float,
    yd: float,
    rd: float,
    vlo: float,
    vhi: float,
    am: float,
    ap: float,
) -> float:
    """Control law C, eqs. (18)-(30), for finite ``am < 0 < ap``.

    ``y = x - r`` and ``yd = x_dot - r_dot`` are the tracking errors, ``rd``
    the saturated reference velocity, all in path units and seconds. The two
    half-planes of (24) are written out, so each evaluates only the velocity
    bound of its own side, (20)-(21) on the left and (22)-(23) on the right.

    Where the paper's coordinates lose the digits of the reply, the law is
    evaluated by :func:`_law_y` instead, the same law in velocity units:

    * In the branch (30), ``sigma = zd - zt`` is the difference of two
      numbers of the size of ``zt |beta| / |alpha|`` for a result of the
      size of one: it loses ``log2(|beta| / |alpha|)`` bits, all of them for
      strongly asymmetric bounds (``U- = -1e-24``, ``U+ = 756``). And there
      the sign of ``sigma`` is not that of the branch test, so a rounding
      error of the wrong sign is multiplied by the other bound of (18):
      ``|alpha| / |beta|`` times too much. Either way the reply breaks the
      velocity bound it was built to keep. Where the two bounds differ by
      more than ``_ASYMMETRY`` (64) the branch goes to :func:`_law_y`;
      within that ratio the printed form is exact to about 64 ulps of the
      surface velocity (1e-14 relative), and runs inside it are bit-for-bit
      those of the printed equations.
    * ``T U`` not a normal number, or velocity bounds that are not zero but
      below ``2^-900`` of the velocity one period of acceleration changes:
      the ``z`` coordinates would be subnormal, their rounding as large as
      the bounds. NaN is returned and the caller falls back to
      :func:`_law_y` (``NUMERIC_FALLBACK``), as it does for an overflow.
    """
    t_am = T * am
    t_ap = T * ap
    v = vhi if vhi > -vlo else -vlo  # max(|vlo|, |vhi|)
    if (
        t_ap < _TINY_QUANTUM
        or -t_am < _TINY_QUANTUM
        or 0.0 < v < _SUBNORMAL_Z * (t_ap if t_ap > -t_am else -t_am)
    ):
        return math.nan  # z coordinates subnormal: the caller falls back
    s = y / T + 0.5 * yd
    if s > 0.0:
        # Right half-plane: [alpha beta] = [U+ U-].
        zdm = (vlo - rd) / t_ap  # (22)
        if zdm > -_INF:
            c = _ceil(-zdm)
            zm = c * (-zdm - 0.5 * (c - 1))  # (23)
        else:
            zm = _INF
        z = s / t_ap  # (25)
        g = zm if z > zm else z  # (26)
        if g == _INF:
            return math.nan  # overflow: the caller falls back to a bang reply
        m = _floor(0.5 * (1.0 + _sqrt(1.0 + 8.0 * g)))  # (27)
        half = 0.5 * (m - 1)
        zt = -g / m - half  # (28)
        w = yd / t_ap
        if w <= zt:  # (29)
            zd = w
        elif -am > _ASYMMETRY * ap or ap > _ASYMMETRY * -am:  # see above
            return _law_y(T, y, yd, rd, vlo, vhi, am, ap)
        else:  # (30)
            zd = -yd / t_am - (half + g / m) * (ap + am) / am
    else:
        # Left half-plane: [alpha beta] = [U- U+].
        zdp = (rd - vhi) / t_am  # (20)
        if zdp < _INF:
            c = _ceil(zdp)
            zp = -c * (zdp - 0.5 * (c - 1))  # (21)
        else:
            zp = -_INF
        z = -s / t_am  # (25)
        g = zp if z < zp else z  # (26)
        if g == -_INF:
            return math.nan
        m = _floor(0.5 * (1.0 + _sqrt(1.0 - 8.0 * g)))  # (27)
        half = 0.5 * (m - 1)
        zt = half - g / m  # (28)
        w = -yd / t_am
        if w >= zt:  # (29), as Appendix (37)
            zd = w
        elif ap > _ASYMMETRY * -am or -am > _ASYMMETRY * ap:  # see above
            return _law_y(T, y, yd, rd, vlo, vhi, am, ap)
        else:  # (30), as Appendix (38)
            zd = yd / t_ap + (half - g / m) * (ap + am) / ap
    sigma = zd - zt  # (19)
    if sigma >= 0.0:  # (18)
        return am * (sigma if sigma < 1.0 else 1.0)
    if sigma < 0.0:
        return -ap * (sigma if sigma > -1.0 else -1.0)
    return math.nan  # NaN from an overflow; the caller falls back


def py_filter_reference(
    r: Sequence[float] | np.ndarray,
    r_dot: Sequence[float] | np.ndarray | None,
    bounds: Bounds | Sequence[Bounds] | np.ndarray,
    dt: float,
    x: float = 0.0,
    x_dot: float = 0.0,
) -> FilterTrace:
    """:func:`filter_reference` on :class:`PyVSFilter`, the readable reference.

    Arguments and result as :func:`filter_reference`.
    """
    r_arr, rd_arr, single, seq, table = _reference_inputs(r, r_dot, bounds, dt)
    n = r_arr.shape[0]
    if table is not None:
        seq = [Bounds(*row) for row in table.tolist()]
    f = PyVSFilter(dt, x, x_dot)
    xs = np.empty(n)
    xds = np.empty(n)
    us = np.empty(n)
    st = np.empty(n, dtype=np.int64)
    step = f.step
    rl = r_arr.tolist()
    rdl = rd_arr.tolist()
    for k in range(n):
        xs[k] = f.x
        xds[k] = f.x_dot
        us[k] = step(rl[k], rdl[k], single if seq is None else seq[k])
        st[k] = f._status
    return FilterTrace(x=xs, x_dot=xds, x_ddot=us, status=st)


def _reference_inputs(r, r_dot, bounds, dt):
    """The checked inputs of :func:`filter_reference`.

    Returns ``(r, r_dot, single, seq, table)``: float64 arrays of the
    reference and its velocity, and the bounds as one :class:`Bounds`
    (``single``), a list of them (``seq``) or a contiguous ``(n, 4)`` float64
    array (``table``), the other two ``None``.
    """
    r_arr = np.ascontiguousarray(r, dtype=float)
    if r_arr.ndim != 1:
        raise ValueError(
            f"r has shape {r_arr.shape}: give a 1-D sequence of reference samples"
        )
    n = r_arr.shape[0]
    if r_dot is None:
        rd_arr = np.empty(n)
        if n > 1:
            rd_arr[:-1] = np.diff(r_arr) / dt
            rd_arr[-1] = rd_arr[-2]
        elif n:
            rd_arr[0] = 0.0
    else:
        rd_arr = np.ascontiguousarray(r_dot, dtype=float)
        if rd_arr.shape != r_arr.shape:
            raise ValueError(
                f"r_dot has shape {rd_arr.shape}, r has {r_arr.shape}: "
                "give one reference velocity per sample"
            )
    single = seq = table = None
    if isinstance(bounds, Bounds):
        single = bounds
    elif isinstance(bounds, np.ndarray):
        table = np.ascontiguousarray(bounds, dtype=float)
        if table.shape != (n, 4):
            raise ValueError(
                f"bounds has shape {bounds.shape} for {n} reference samples: "
                "give an array of shape (n, 4), rows (acc_min, acc_max, "
                "vel_min, vel_max)"
            )
    else:
        seq = list(bounds)
        if len(seq) != n:
            raise ValueError(
                f"{len(seq)} bounds for {n} reference samples: give one per "
                "sample or a single Bounds"
            )
    return r_arr, rd_arr, single, seq, table
