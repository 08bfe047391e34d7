"""Automatic time-law scaler: the discrete-time variable-structure filter.

This module is the paper's Section III (eqs. 17-31) and knows nothing about
robots. A :class:`VSFilter` is a double integrator ``(x, x_dot)`` driven by a
bang-zero-bang control law. At every sample it receives the reference ``r_k``,
the reference velocity ``r_dot_k`` (a forward difference held over the
period) and the :class:`Bounds` of the period, and returns the acceleration
``u_k`` applied over the coming period. It tracks ``r`` whenever the bounds
allow it and recovers any delay in minimum time otherwise.

Units: ``x`` is in path units (for instance [rad] for an angle-parametrised
path), ``x_dot`` in [path units/s], ``u`` in [path units/s^2], ``dt`` in [s].

Outside the paper's domain
--------------------------
The paper proves the law for ``U- < 0 < U+``, finite bounds and
``vel_min <= r_dot <= vel_max``. The filter never raises for bounds outside
that domain; it applies the policy below and reports it in
:attr:`VSFilter.status` (a :class:`FilterStatus` flag set, see there):

* ``r_dot`` outside ``[vel_min, vel_max]`` is saturated into it, as the paper
  prescribes after (31): tracking is lost and regained when ``r_dot`` is
  feasible again.
* ``vel_max < vel_min``: the velocity interval is empty; ``vel_max`` is raised
  to ``vel_min`` (never moving backward along the path wins).
* An infinite acceleration bound is replaced, for the control law, by a finite
  surrogate large enough that the unconstrained two-step deadbeat reply lies
  inside it: the filter then tracks ``r`` deadbeat, which is the limit of the
  paper's law for an unbounded acceleration. Infinite velocity bounds need no
  surrogate.
* ``U+ <= 0`` or ``U- >= 0`` with ``U- <= U+``: zero acceleration is
  excluded but the interval is not empty, so the robot must brake
  (``MUST_BRAKE``) or must accelerate (``MUST_ACCELERATE``): the normal state
  of a motion that rides the boundary of what the robot can do, not an
  infeasibility. The law is evaluated with the offending side replaced by the
  mirror of the other one, and its reply is then clipped into ``[U-, U+]``.
  The acceleration bounds win over the velocity ceiling: if the robot must
  accelerate (``U- > 0``) the filter does.
* ``U+ < U-``: the acceleration interval is empty and no reply respects it.
  The filter brakes with ``u = -max(|U-|, |U+|)``, because slowing down along
  the path is what enlarges the interval again.
* Whatever the case, the velocity floor comes last: from ``x_dot >= vel_min``
  the filter never goes below ``vel_min``.
* A limit that cannot be held, ``LIMIT_CONFLICT``: the floor took the reply
  above ``U+`` (the robot must brake harder than ``U+`` allows to stay at or
  above ``vel_min``), or ``U- > 0`` took ``x_dot`` beyond ``vel_max``.

``FilterStatus.INFEASIBLE`` is an empty interval (``ACC_EMPTY``,
``VEL_EMPTY``) or a limit that cannot be held (``LIMIT_CONFLICT``): the
steps where no reply keeps every bound.

Numerics
--------
The law is written in the paper's coordinates ``(z, z_dot)``, velocities
divided by ``T |U|``. Where those lose the digits of the reply (bounds that
differ by more than 64 times in the branch (30), or subnormal coordinates)
the same law is evaluated in velocity units (``_law_y``); where they under-
or overflow it is too, flagged ``NUMERIC_FALLBACK``. So from inside its
velocity bounds ``x_dot`` stays at or below ``vel_max`` to 1e-12 of
``max(|vel_min|, |vel_max|)`` for every finite bound, and exactly where
``vel_max`` is subnormal (a rounding step past it is clipped), whenever
``U- <= 0`` (``benchmarks/fuzz_filter.py``: 1e7 random
steps, periods from 1e-6 to 1 s); runs that stay within the ratio of 64,
the paper's case among them, are bit-for-bit those of the printed law.

NaN anywhere, infinite ``r``/``r_dot`` or magnitudes beyond ``1e100`` raise
:class:`ValueError`: those are bugs in the caller, not bounds. So do bounds
that would take the state beyond ``1e100`` (the state is left as it was),
and a period ``dt`` outside ``[1e-100, 1e100]`` s.

Implementation
--------------
:class:`VSFilter` and :func:`filter_reference` run the compiled kernel
``trajscale._vsf`` (``trajscale/_vsf.c``) where the install built it, and
:class:`PyVSFilter` (:mod:`trajscale._pyvsf`, the readable reference) where
it did not or the environment variable ``TRAJSCALE_PURE_PYTHON`` is set;
:data:`IMPLEMENTATION` tells which. The kernel transcribes the reference's
functions operation by operation, without floating-point contraction: both
give the same bits (``tests/test_filter_parity.py``). The bounds, statuses
and traces both use are in :mod:`trajscale._filter_types`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._compiled import PURE_PYTHON_ENV, kernel  # noqa: F401 (PURE_PYTHON_ENV: re-exported)
from ._filter_types import (  # noqa: F401 (flag_names, _bound_flags: re-exported)
    Bounds,
    FilterStatus,
    FilterTrace,
    _bound_flags,
    flag_names,
)
from ._pyvsf import (  # noqa: F401 (_law_y: re-exported, for the tests)
    _MAX_ABS,
    PyVSFilter,
    _check_finite,
    _law_y,
    _reference_inputs,
    py_filter_reference,
)

__all__ = [
    "IMPLEMENTATION",
    "Bounds",
    "FilterStatus",
    "FilterTrace",
    "PyVSFilter",
    "VSFilter",
    "filter_reference",
    "py_filter_reference",
]


_vsf = kernel("_vsf")

#: Which law :class:`VSFilter` and :func:`filter_reference` run: ``"C"``
#: (the compiled kernel ``trajscale._vsf``, bit-for-bit the reference) or
#: ``"Python"`` (:class:`PyVSFilter`, the readable reference, used where the
#: extension is not built or :data:`PURE_PYTHON_ENV` is set).
IMPLEMENTATION = "Python" if _vsf is None else "C"


def _step_error(code, r, r_dot, bounds, lo, hi, vlo, vhi, u, x_next, xd_next):
    """Raise the :class:`ValueError` of :meth:`PyVSFilter.step` for the kernel.

    ``code``: 1 ``r`` not finite, 2 ``r_dot``, 3 a bound is NaN, 4 the state
    would leave +-1e100, 5 a velocity floor of +inf; ``bounds`` is ``None``
    for a row of a table.
    """
    if code == 1:
        _check_finite("r", r)
    if code == 2:
        _check_finite("r_dot", r_dot)
    if bounds is None:
        bounds = Bounds(lo, hi, vlo, vhi)
    if code == 3:
        raise ValueError(f"{bounds!r}: a bound is NaN")
    if code == 5:
        raise ValueError(
            f"{bounds!r}: a velocity floor of +inf would take the state "
            f"beyond +-{_MAX_ABS:g}"
        )
    raise ValueError(
        f"{bounds!r} with u = {u!r}: the step would take the state to "
        f"x = {x_next!r}, x_dot = {xd_next!r}, beyond +-{_MAX_ABS:g}"
    )


if _vsf is not None:
    _vsf.configure(Bounds, _step_error)
    #: ``Bounds(lo, hi, vlo, vhi)``, a tenth of its cost (the per-period path).
    _new_bounds = _vsf.new_bounds

    class VSFilter(_vsf.VSFilterCore):  # noqa: D101 (the reference's)
        __doc__ = PyVSFilter.__doc__
        __slots__ = ()
        # The state (x, x_dot, u, the status bits) and step() are the
        # kernel's; the rest is the reference's, the same functions.
        __init__ = PyVSFilter.__init__
        dt = PyVSFilter.dt
        status = PyVSFilter.status
        reset = PyVSFilter.reset

else:
    _new_bounds = Bounds
    VSFilter = PyVSFilter  # type: ignore[misc]


def filter_reference(
    r: Sequence[float] | np.ndarray,
    r_dot: Sequence[float] | np.ndarray | None,
    bounds: Bounds | Sequence[Bounds] | np.ndarray,
    dt: float,
    x: float = 0.0,
    x_dot: float = 0.0,
) -> FilterTrace:
    """Filter a whole sampled reference offline.

    With the compiled kernel (:data:`IMPLEMENTATION` ``"C"``) the loop runs
    in C, tens of millions of samples a second (``benchmarks/bench_filter.py``);
    the result is bit-for-bit :func:`py_filter_reference`'s.

    Args:
        r: Reference samples ``r_k`` [path units], one per period.
        r_dot: Reference velocity per sample [path units/s]; ``None`` takes the
            forward difference of ``r`` (the last one held).
        bounds: One :class:`Bounds` for every sample, a sequence of them (one
            per sample), or an array of shape ``(len(r), 4)`` whose rows are
            ``(acc_min, acc_max, vel_min, vel_max)`` (units as the fields of
            :class:`Bounds`), the cheapest form for long references.
        dt: Sampling period [s].
        x: Initial path position [path units].
        x_dot: Initial path velocity [path units/s].

    Returns:
        A :class:`FilterTrace` of the same length as ``r``.

    Raises:
        ValueError: Inputs of the wrong shape, or what :meth:`VSFilter.step`
            raises at some sample.
    """
    if _vsf is None:
        return py_filter_reference(r, r_dot, bounds, dt, x, x_dot)
    r_arr, rd_arr, single, seq, table = _reference_inputs(r, r_dot, bounds, dt)
    n = r_arr.shape[0]
    f = VSFilter(dt, x, x_dot)
    xs, xds, us = np.empty(n), np.empty(n), np.empty(n)
    st = np.empty(n, dtype=np.int64)
    _vsf.run(
        f,
        r_arr,
        rd_arr,
        single if seq is None else tuple(seq),
        table,
        xs,
        xds,
        us,
        st,
    )
    return FilterTrace(x=xs, x_dot=xds, x_ddot=us, status=st)
