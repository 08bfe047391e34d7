"""Unit tests: the compiled filter against the pure-Python reference.

``trajscale.VSFilter`` runs the C kernel ``trajscale._vsf`` where it is built
(``trajscale.filter.IMPLEMENTATION == "C"``); ``PyVSFilter`` is the readable
law it transcribes. Both are driven here with the same random inputs, inside
the paper's domain and outside it (infinite, one-signed, empty and subnormal
bounds, extreme periods), over single steps and runs: commands and states
are exactly equal (``==``: the same doubles, the kernel being built without
floating-point contraction, except that a zero may differ in its sign: the
kernel returns ``0.0`` where the reference's arithmetic gives ``-0.0``, for
instance ``u`` and ``x_dot`` from ``x_dot = -0.0``), statuses and errors
exactly. The batch
``filter_reference`` is checked against ``py_filter_reference`` the same way,
and a subprocess checks the pure-Python fallback
(``TRAJSCALE_PURE_PYTHON=1``).
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import filter as vsf
from trajscale.filter import (
    PURE_PYTHON_ENV,
    Bounds,
    PyVSFilter,
    VSFilter,
    filter_reference,
    py_filter_reference,
)

INF = math.inf
PURE = os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0")


def same(a: float, b: float) -> bool:
    """Exactly equal (``0.0 == -0.0``), or both NaN."""
    return a == b or (a != a and b != b)


def assert_same_bits(a, b) -> None:
    """Arrays exactly equal element by element (NaN where the other is NaN)."""
    np.testing.assert_array_equal(a, b, strict=True)


def test_the_kernel_is_built_unless_disabled():
    """A fresh ``pip install -e .`` with a compiler builds the kernel; the
    environment variable alone turns it off."""
    if PURE:
        assert vsf.IMPLEMENTATION == "Python" and VSFilter is PyVSFilter
    else:
        assert vsf.IMPLEMENTATION == "C"
        assert VSFilter is not PyVSFilter
        assert type(VSFilter(1e-3)).__mro__[1].__module__ == "trajscale._vsf"


# Magnitudes over the whole double range, subnormals included, with the
# paper's sizes weighted in.
def mag():
    return st.one_of(
        st.floats(1e-3, 1e3),
        st.floats(0.0, 1e100),
        st.floats(5e-324, 1e-300),
        st.sampled_from([0.0, 5e-324, 1e-320, 1e-24, 756.0, 1e100]),
    )


def signed():
    return st.one_of(mag(), mag().map(lambda v: -v))


def bound():
    return st.one_of(signed(), st.sampled_from([INF, -INF, 0.0, -0.0]))


@st.composite
def in_domain(draw):
    lo = -draw(st.floats(1e-3, 1e3))
    hi = draw(st.floats(1e-3, 1e3))
    vlo = draw(st.sampled_from([0.0, -0.5, -draw(st.floats(0.0, 10.0))]))
    vhi = vlo + draw(st.floats(1e-6, 10.0))
    return Bounds(lo, hi, vlo, vhi)


@st.composite
def any_bounds(draw):
    return Bounds(draw(bound()), draw(bound()), draw(bound()), draw(bound()))


def periods():
    return st.one_of(
        st.floats(1e-6, 1.0),
        st.sampled_from([1e-3, 1e-100, 1e100, 2.5e-4]),
    )


def finite(limit: float = 1e100):
    return st.one_of(st.floats(-10.0, 10.0), st.floats(-limit, limit))


def step_both(dt, x, xd, r, rd, b):
    """One step of each; ``(u, x, x_dot, status)`` or the error message."""
    out = []
    for cls in (VSFilter, PyVSFilter):
        f = cls(dt, x, xd)
        try:
            u = f.step(r, rd, b)
        except ValueError as exc:
            out.append(("error", str(exc), f.x, f.x_dot))
            continue
        out.append((u, f.x, f.x_dot, f.status_code))
    return out


def assert_same(c, p):
    if c[0] == "error" or p[0] == "error":
        assert c == p
        return
    assert all(same(a, b) for a, b in zip(c[:3], p[:3], strict=True)), (c, p)
    assert c[3] == p[3]


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(periods(), finite(), finite(), finite(), finite(), in_domain())
def test_one_step_in_the_domain(dt, x, xd, r, rd, b):
    assert_same(*step_both(dt, x, xd, r, rd, b))


@pytest.mark.slow
@settings(max_examples=600, deadline=None)
@given(periods(), finite(), finite(), finite(), finite(), any_bounds())
def test_one_step_anywhere(dt, x, xd, r, rd, b):
    """Out of the domain: infinite, one-signed, empty, subnormal bounds; the
    fallbacks of the law and the errors of the state beyond 1e100."""
    assert_same(*step_both(dt, x, xd, r, rd, b))


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(
    periods(),
    st.lists(
        st.tuples(finite(1e3), finite(1e3), st.one_of(in_domain(), any_bounds())),
        min_size=1,
        max_size=60,
    ),
)
def test_runs_agree_step_by_step(dt, steps):
    c, p = VSFilter(dt), PyVSFilter(dt)
    for r, rd, b in steps:
        try:
            uc = c.step(r, rd, b)
        except ValueError as exc:
            with pytest.raises(ValueError) as info:
                p.step(r, rd, b)
            assert str(info.value) == str(exc)
            continue
        up = p.step(r, rd, b)
        assert same(uc, up) and same(c.x, p.x) and same(c.x_dot, p.x_dot)
        assert c.status == p.status and c.u == uc


@pytest.mark.parametrize(
    "r, rd, b, match",
    [
        (INF, 0.0, Bounds(-1.0, 1.0, 0.0, 1.0), r"^r = inf: expected a finite"),
        (0.0, -INF, Bounds(-1.0, 1.0, 0.0, 1.0), r"^r_dot = -inf: expected"),
        (math.nan, 0.0, Bounds(-1.0, 1.0, 0.0, 1.0), r"^r = nan"),
        (2e100, 0.0, Bounds(-1.0, 1.0, 0.0, 1.0), r"^r = 2e\+100"),
        (0.0, 0.0, Bounds(-1.0, math.nan, 0.0, 1.0), r"a bound is NaN$"),
        (0.0, 0.0, Bounds(1e300, 1e300, 0.0, INF), r"beyond \+-1e\+100$"),
    ],
)
def test_the_same_value_errors(r, rd, b, match):
    for cls in (VSFilter, PyVSFilter):
        f = cls(1e-3, 0.25, 0.5)
        with pytest.raises(ValueError, match=match):
            f.step(r, rd, b)
        assert (f.x, f.x_dot, f.u, f.status_code) == (0.25, 0.5, 0.0, 0)
    messages = set()
    for cls in (VSFilter, PyVSFilter):
        with pytest.raises(ValueError) as info:
            cls(1e-3, 0.25, 0.5).step(r, rd, b)
        messages.add(str(info.value))
    assert len(messages) == 1


@pytest.mark.parametrize(
    "args, match",
    [((0.0,), "dt = 0.0 s"), ((1e-3, INF), "x = inf"), ((1e-3, 0.0, 1e101), "x_dot")],
)
def test_constructor_errors(args, match):
    for cls in (VSFilter, PyVSFilter):
        with pytest.raises(ValueError, match=match):
            cls(*args)


def test_state_is_a_plain_attribute_and_pickles():
    f = VSFilter(1e-3, 0.5, 0.1)
    f.step(1.0, 0.2, Bounds(-2.0, 1.0, 0.0, 0.5))
    f.x, f.x_dot = 0.75, 0.0  # the online object's exact stop does this
    assert (f.x, f.x_dot) == (0.75, 0.0)
    g = pickle.loads(pickle.dumps(f))
    assert type(g) is VSFilter
    assert (g.dt, g.x, g.x_dot, g.u, g.status) == (f.dt, f.x, f.x_dot, f.u, f.status)
    f.reset(0.1, 0.2)
    assert (f.x, f.x_dot, f.u, f.status_code) == (0.1, 0.2, 0.0, 0)


@st.composite
def references(draw):
    n = draw(st.integers(0, 300))
    dt = draw(st.sampled_from([1e-3, 1e-2, 0.1]))
    rate = draw(st.floats(0.0, 3.0))
    jump = draw(st.floats(0.0, 2.0))
    t = np.arange(n) * dt
    r = rate * t + jump * (np.floor(t / 0.2) % 2)
    kind = draw(st.sampled_from(["single", "list", "table"]))
    # A few drawn bounds, in an order drawn from a seeded generator.
    palette = draw(
        st.lists(st.one_of(in_domain(), any_bounds()), min_size=1, max_size=4)
    )
    pick = np.random.default_rng(draw(st.integers(0, 2**32))).integers(
        0, len(palette), 1 if kind == "single" else n
    )
    rows = [palette[i] for i in pick]
    if kind == "single":
        bounds = rows[0]
    elif kind == "list":
        bounds = rows
    else:
        bounds = np.array([b.as_tuple() for b in rows]).reshape(n, 4)
    r_dot = None if draw(st.booleans()) else np.r_[np.diff(r) / dt, 0.0][:n]
    return r, r_dot, bounds, dt, draw(finite(10.0)), draw(finite(10.0))


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(references())
def test_batch_agrees_with_the_reference(case):
    try:
        c = filter_reference(*case)
    except ValueError as exc:
        with pytest.raises(ValueError) as info:
            py_filter_reference(*case)
        assert str(info.value) == str(exc)
        return
    p = py_filter_reference(*case)
    for a, b in ((c.x, p.x), (c.x_dot, p.x_dot), (c.x_ddot, p.x_ddot)):
        assert_same_bits(a, b)
    np.testing.assert_array_equal(c.status, p.status)
    assert c.status.dtype == np.int64


def test_batch_equals_repeated_steps_and_rejects_bad_shapes():
    rng = np.random.default_rng(11)
    r = np.cumsum(rng.uniform(0.0, 2e-3, 2000))
    table = np.column_stack(
        [-rng.uniform(0.5, 2, 2000), rng.uniform(0.5, 2, 2000), np.zeros(2000),
         rng.uniform(0.2, 1, 2000)]
    )  # fmt: skip
    tr = filter_reference(r, None, table, 1e-3)
    f = PyVSFilter(1e-3)
    rd = np.r_[np.diff(r) / 1e-3, 0.0]
    rd[-1] = rd[-2]
    for k in range(r.size):
        assert (tr.x[k], tr.x_dot[k]) == (f.x, f.x_dot)
        assert tr.x_ddot[k] == f.step(r[k], rd[k], Bounds(*table[k]))
        assert tr.status[k] == f.status_code
    with pytest.raises(ValueError, match=r"shape \(3, 4\) for 2000"):
        filter_reference(r, None, table[:3], 1e-3)
    with pytest.raises(ValueError, match="1 bounds for 2000"):
        filter_reference(r, None, [Bounds(-1, 1, 0, 1)], 1e-3)
    with pytest.raises(ValueError, match="r_dot has shape"):
        filter_reference(r, r[:5], Bounds(-1, 1, 0, 1), 1e-3)
    with pytest.raises(ValueError, match="1-D"):
        filter_reference(table, None, Bounds(-1, 1, 0, 1), 1e-3)
    with pytest.raises(ValueError, match="a bound is NaN"):
        filter_reference(r[:3], None, np.full((3, 4), math.nan), 1e-3)


def test_the_pure_python_fallback_runs_on_its_own():
    """With the environment variable set, nothing of the kernel is used, and
    the law gives the same numbers (the paper's figures are checked under it
    by ``.ci/run``)."""
    code = (
        "import numpy as np, trajscale.filter as f, sys\n"
        "assert f.IMPLEMENTATION == 'Python' and f.VSFilter is f.PyVSFilter\n"
        "assert 'trajscale._vsf' not in sys.modules\n"
        "b = f.Bounds(-2.0, 1.0, 0.0, 0.5)\n"
        "tr = f.filter_reference(np.linspace(0, 3, 3000), None, b, 1e-3)\n"
        "print(repr(float(tr.x[-1])), repr(float(tr.x_dot.sum())))\n"
    )
    env = dict(os.environ, **{PURE_PYTHON_ENV: "1"})
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    b = Bounds(-2.0, 1.0, 0.0, 0.5)
    tr = filter_reference(np.linspace(0, 3, 3000), None, b, 1e-3)
    assert out.stdout.split() == [repr(float(tr.x[-1])), repr(float(tr.x_dot.sum()))]


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(st.tuples(bound(), bound(), bound(), st.one_of(bound(), st.just(math.nan))))
def test_the_kernel_builds_the_same_bounds(values):
    """The per-period path's ``_new_bounds`` is ``Bounds(...)``: fields,
    flags, equality, hash, repr."""
    a, b = vsf._new_bounds(*values), Bounds(*values)
    assert type(a) is Bounds
    assert a.as_tuple() == b.as_tuple() or math.isnan(values[3])
    assert a._flags == b._flags and repr(a) == repr(b)
    if not math.isnan(values[3]):
        assert a == b and hash(a) == hash(b)
