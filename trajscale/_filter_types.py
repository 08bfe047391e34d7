"""The filter's vocabulary: the bounds of a period, the status of a step, a trace.

Shared by the readable reference (:mod:`trajscale._pyvsf`) and the compiled
kernel ``trajscale._vsf``, which mirrors the status bits and
:func:`_bound_flags`; :mod:`trajscale.filter` documents them and re-exports
the public names.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

_INF = math.inf

# Status bits, as plain ints for the hot path (FilterStatus mirrors them).
_RDOT_SATURATED = 1
_INFINITE_BOUND = 2
_ACC_NO_BRAKE = 4
_ACC_NO_ACCEL = 8
_ACC_EMPTY = 16
_VEL_EMPTY = 32
_VEL_OUTSIDE = 64
_NUMERIC_FALLBACK = 128
#: The same bit, with the same meaning, as ``JerkStatus.LIMIT_CONFLICT``.
_LIMIT_CONFLICT = 8192
_OUT_OF_DOMAIN = (
    _INFINITE_BOUND | _ACC_NO_BRAKE | _ACC_NO_ACCEL | _ACC_EMPTY | _VEL_EMPTY
)
_MUST = _ACC_NO_BRAKE | _ACC_NO_ACCEL


class FilterStatus(enum.IntFlag):
    """What the filter met and did at one step; ``OK`` (0) inside the domain.

    Several flags can be set at once; ``str()`` gives their names
    (``"MUST_BRAKE|RDOT_SATURATED"``). ``status & FilterStatus.INFEASIBLE``
    tells whether an interval was empty or a limit could not be held;
    ``MUST_BRAKE`` and ``MUST_ACCELERATE`` are the boundary of what the robot
    can do, held.
    """

    OK = 0
    #: ``r_dot`` was outside ``[vel_min, vel_max]`` and was saturated (31).
    RDOT_SATURATED = _RDOT_SATURATED
    #: At least one bound was infinite (a surrogate was used, see module doc).
    INFINITE_BOUND = _INFINITE_BOUND
    #: ``U- >= 0`` (zero acceleration excluded, the interval not empty): the
    #: robot must accelerate; the reply was clipped to ``U-`` at least.
    MUST_ACCELERATE = _ACC_NO_BRAKE
    #: ``U+ <= 0`` (zero acceleration excluded, the interval not empty): the
    #: robot must brake; the reply was clipped to ``U+`` at most.
    MUST_BRAKE = _ACC_NO_ACCEL
    #: ``U+ < U-``: empty acceleration interval; the filter braked.
    ACC_EMPTY = _ACC_EMPTY
    #: ``vel_max < vel_min``: empty velocity interval; ``vel_min`` was kept.
    VEL_EMPTY = _VEL_EMPTY
    #: ``x_dot`` was outside the velocity bounds at the start of the step.
    VEL_OUTSIDE = _VEL_OUTSIDE
    #: The paper's coordinates of the law would under- or overflow (extreme
    #: magnitudes): the same law was evaluated in velocity units.
    NUMERIC_FALLBACK = _NUMERIC_FALLBACK
    #: A bound could not be held: the reply went above ``U+`` to keep
    #: ``x_dot >= vel_min``, or ``U- > 0`` took ``x_dot`` beyond ``vel_max``.
    LIMIT_CONFLICT = _LIMIT_CONFLICT
    #: The steps where no reply keeps every bound: an empty interval or a
    #: limit that cannot be held.
    INFEASIBLE = _ACC_EMPTY | _VEL_EMPTY | _LIMIT_CONFLICT
    #: Former names of ``MUST_ACCELERATE`` and ``MUST_BRAKE``.
    ACC_NO_BRAKE = _ACC_NO_BRAKE
    ACC_NO_ACCEL = _ACC_NO_ACCEL

    def __str__(self) -> str:
        return flag_names(self)


def flag_names(flags: enum.Flag) -> str:
    """The names of the flags set, joined by ``|`` (``"OK"`` for none).

    For :class:`FilterStatus`, :class:`~trajscale.ScalerStatus` and the
    like, whose ``str()`` is a bare number on Python 3.11 and later.
    """
    value = int(flags)
    names, rest = [], value
    for member in type(flags):  # the named single bits, aliases left out
        bit = int(member)
        if bit and not bit & (bit - 1) and value & bit and rest & bit:
            names.append(member.name)
            rest &= ~bit
    if rest:
        names.append(hex(rest))
    return "|".join(names) or "OK"


@dataclass(frozen=True, slots=True)
class Bounds:
    """Bounds of one period on the path acceleration and velocity.

    Attributes:
        acc_min: ``U-``, lowest admissible path acceleration
            [path units/s^2]; ``-inf`` allowed.
        acc_max: ``U+``, highest admissible path acceleration
            [path units/s^2]; ``+inf`` allowed.
        vel_min: ``xdot-``, lowest admissible path velocity [path units/s];
            0 for a robot that must not move backward along its path.
        vel_max: ``xdot+``, highest admissible path velocity [path units/s];
            ``+inf`` allowed.
    """

    acc_min: float
    acc_max: float
    vel_min: float
    vel_max: float
    #: Status bits these bounds raise by themselves; -1 if one is NaN.
    _flags: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_flags", _bound_flags(*self.as_tuple()))

    def as_tuple(self) -> tuple[float, float, float, float]:
        """``(acc_min, acc_max, vel_min, vel_max)``."""
        return (self.acc_min, self.acc_max, self.vel_min, self.vel_max)

    @property
    def in_domain(self) -> bool:
        """Whether the paper's proofs cover these bounds.

        That is: all finite, ``U- < 0 < U+`` and ``vel_min <= vel_max``.
        """
        return self._flags == 0

    @classmethod
    def symmetric(cls, acc: float, vel: float) -> Bounds:
        """Bounds ``[-acc, acc]`` and ``[-vel, vel]`` (units as the fields)."""
        return cls(-acc, acc, -vel, vel)


def _bound_flags(lo: float, hi: float, vlo: float, vhi: float) -> int:
    """Status bits of a set of bounds alone (see :class:`FilterStatus`)."""
    if lo != lo or hi != hi or vlo != vlo or vhi != vhi:
        return -1
    flags = 0
    if _INF in (abs(lo), abs(hi), abs(vlo), abs(vhi)):
        flags |= _INFINITE_BOUND
    if vhi < vlo:
        flags |= _VEL_EMPTY
    if hi < lo:
        flags |= _ACC_EMPTY
    else:
        if lo >= 0.0:
            flags |= _ACC_NO_BRAKE
        if hi <= 0.0:
            flags |= _ACC_NO_ACCEL
    return flags


@dataclass(frozen=True)
class FilterTrace:
    """Output of :func:`filter_reference`, one entry per reference sample.

    Attributes:
        x: Path position at sample ``k`` [path units], before ``u[k]`` acts.
        x_dot: Path velocity at sample ``k`` [path units/s].
        x_ddot: Acceleration ``u_k`` applied over period ``k``
            [path units/s^2].
        status: :class:`FilterStatus` bits of each step, as ints.
    """

    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    status: np.ndarray
