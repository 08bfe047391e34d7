"""Unit and property tests of the third-order scaler (robot-free).

With constant bounds the viable set is known in closed form
(:class:`ConstantJerkLimits`), so the filter's promises can be checked
directly: every bound held at every step, never backward, never past the
end, an exact stop there, references of any speed followed without being
trapped, and a stop within a few periods of the discrete-time minimum
(an independent linear program, ``mintime3.py``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mintime3 import min_steps

from trajscale.jerkfilter import ConstantJerkLimits, JerkFilter, JerkStatus

CASES = [
    # vel_max, acc_min, acc_max, jerk_min, jerk_max, x_final
    (1.0, -2.0, 1.5, -20.0, 15.0, 1.0),
    (0.5, -1.0, 3.0, -5.0, 40.0, 2.0),
    (2.0, -4.0, 4.0, -8.0, 8.0, 0.3),
]


@functools.cache
def optimum(case, T):
    """Discrete-time minimum of periods, rest to rest (the LP of mintime3)."""
    return min_steps(T, (0.0, 0.0, 0.0), case[5], *case[:5], n_max=600)


def drive(limits, T, reference, n_max=5000):
    """Run a filter from rest at 0; arrays of the states after each step."""
    f = JerkFilter(T)
    rows = []
    for k in range(n_max):
        r, rd, rdd = reference(k * T)
        f.step(r, rd, rdd, limits)
        rows.append((f.x, f.x_dot, f.x_ddot, f.status_code))
        if f.x == limits.x_final and f.x_dot == 0.0 and f.x_ddot == 0.0:
            break
    return np.array(rows)


def assert_within(limits, T, rows, x0=0.0, v0=0.0, a0=0.0):
    x, v, a = rows[:, 0], rows[:, 1], rows[:, 2]
    tol = 1e-9
    assert np.all(np.diff(np.r_[x0, x]) >= -1e-15), "moved backward"
    assert np.all(x <= limits.x_final + 1e-12)
    assert np.all(v >= 0.0) and np.all(v <= limits.vel_max * (1 + tol))
    assert np.all(a >= limits.acc_min * (1 + tol))
    assert np.all(a <= limits.acc_max * (1 + tol))
    jerk = np.diff(np.r_[a0, a]) / T
    assert np.all(jerk >= limits.jerk_min * (1 + tol)), jerk.min()
    assert np.all(jerk <= limits.jerk_max * (1 + tol)), jerk.max()


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("factor", [1, 3, 10, 100])
def test_stop_at_the_end_near_the_minimum_time(case, factor):
    # A reference `factor` times as fast as the velocity bound, rest to rest.
    T = 0.01
    limits = ConstantJerkLimits(*case[:5], x_final=case[5])
    speed = factor * case[0]

    def reference(t):
        r = min(speed * t, case[5])
        return r, (speed if r < case[5] else 0.0), 0.0

    rows = drive(limits, T, reference)
    assert rows[-1, 0] == case[5] and rows[-1, 1] == 0.0 and rows[-1, 2] == 0.0
    assert_within(limits, T, rows)
    best = optimum(case, T)
    # Within 3 % of the discrete-time optimum (the viable set keeps 5 % of
    # the jerk in reserve); Ruckig's switches inside a period may even beat
    # the optimum of jerks held over whole periods, by a period or so.
    assert best - 2 <= len(rows) <= math.ceil(1.03 * best), (len(rows), best)


@pytest.mark.parametrize("case", CASES)
def test_a_reference_accelerating_past_the_bounds_is_chased_at_them(case):
    # A trapezoidal reference at 50 x the acceleration bound (the r_ddot of
    # panda_franka's time-law): the nominal law still exists (its r_ddot is
    # saturated) and the filter arrives within a period of the run that has
    # the end as its reference from the start.
    T = 0.01
    limits = ConstantJerkLimits(*case[:5], x_final=case[5])
    a_ref = 50.0 * case[2]

    def reference(t):
        r = 0.5 * a_ref * t * t
        if r >= case[5]:
            return case[5], 0.0, 0.0
        return r, a_ref * t, a_ref

    rows = drive(limits, T, reference)
    assert rows[-1, 0] == case[5] and rows[-1, 1] == 0.0 and rows[-1, 2] == 0.0
    assert_within(limits, T, rows)
    status = rows[:, 3].astype(int)
    assert not np.any(status & int(JerkStatus.NOMINAL_FAILED))
    assert np.any(status & int(JerkStatus.RDOT_SATURATED))
    end = drive(limits, T, lambda t: (case[5], 0.0, 0.0))
    assert len(rows) <= len(end) + 1, (len(rows), len(end))


def test_a_feasible_reference_is_hooked_and_then_followed_exactly():
    T = 1e-3
    limits = ConstantJerkLimits(1.0, -3.0, 3.0, -50.0, 50.0, x_final=10.0)

    def reference(t):  # slow and smooth: within every bound
        w = 1.5
        return (
            0.05 + 0.4 * t + 0.05 * math.sin(w * t),
            0.4 + 0.05 * w * math.cos(w * t),
            -0.05 * w * w * math.sin(w * t),
        )

    rows = drive(limits, T, reference, n_max=4000)
    r = np.array([reference((k + 1) * T)[0] for k in range(len(rows))])
    err = np.abs(rows[:, 0] - r)
    hooked = int(np.argmax(err < 1e-9))
    assert 0 < hooked < 1500
    assert np.all(err[hooked:] < 1e-9), err[hooked:].max()
    assert_within(limits, T, rows)


def test_delay_is_recovered_when_the_reference_slows_down():
    # Too fast for 1 s (velocity bound), then slow: x catches r and locks.
    T = 1e-3
    limits = ConstantJerkLimits(1.0, -2.0, 2.0, -30.0, 30.0, x_final=20.0)

    def reference(t):
        if t < 1.0:
            return 2.0 * t, 2.0, 0.0
        return 2.0 + 0.3 * (t - 1.0), 0.3, 0.0

    rows = drive(limits, T, reference, n_max=8000)
    r = np.array([reference((k + 1) * T)[0] for k in range(len(rows))])
    lag = r - rows[:, 0]
    assert lag[999] > 0.5  # behind while the reference is too fast
    assert np.all(np.abs(lag[-1000:]) < 1e-9)  # then hooked for good
    assert_within(limits, T, rows)


@st.composite
def limits_and_state(draw):
    vmax = draw(st.floats(0.2, 3.0))
    acc_min = -draw(st.floats(0.3, 5.0))
    acc_max = draw(st.floats(0.3, 5.0))
    jerk_min = -draw(st.floats(3.0, 100.0))
    jerk_max = draw(st.floats(3.0, 100.0))
    limits = ConstantJerkLimits(vmax, acc_min, acc_max, jerk_min, jerk_max, 50.0)
    v = draw(st.floats(0.0, 1.0)) * vmax
    lo, hi = limits.viable(0.0, v)
    a = lo + draw(st.floats(0.0, 1.0)) * (hi - lo)
    return limits, v, a


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    limits_and_state(),
    st.lists(
        st.tuples(st.floats(-1.0, 5.0), st.floats(0.0, 4.0)), min_size=3, max_size=3
    ),
)
def test_random_references_keep_every_bound_from_any_viable_state(ls, pieces):
    # Piecewise-linear references of any speed, even backward jumps: the
    # filter stays within its bounds and viable, and never goes backward.
    limits, v0, a0 = ls
    T = 2e-3
    f = JerkFilter(T, 0.0, v0, a0)
    rows = []
    r = 0.0
    for offset, speed in pieces:
        r = max(r + offset, 0.0)
        for k in range(250):
            f.step(r + speed * k * T, speed, 0.0, limits)
            rows.append((f.x, f.x_dot, f.x_ddot, f.status_code))
        r += speed * 250 * T
    rows = np.array(rows)
    assert_within(limits, T, rows, 0.0, v0, a0)
    assert not np.any(rows[:, 3].astype(int) & JerkStatus.NOT_VIABLE)


def test_nan_reference_raises_and_keeps_the_state():
    f = JerkFilter(1e-3, 0.1, 0.2, 0.0)
    limits = ConstantJerkLimits(1.0, -1.0, 1.0, -10.0, 10.0)
    with pytest.raises(ValueError, match="finite"):
        f.step(math.nan, 0.0, 0.0, limits)
    assert (f.x, f.x_dot, f.x_ddot) == (0.1, 0.2, 0.0)


# A state of panda_franka's closed loop (issue 22) braking into the end along
# a path whose bounds ahead brake harder than this period's: [path units].
_AT_END = {
    "v_max": 1.126096925685763,
    "a_lo": -0.9726893912967802,
    "a_hi": 4.158311974985645,
    "jerk": 457.5422478676205,
    "x_dot": 1.0708327886639,
    "x_ddot": 3.473261236266726,
}


def _nominal_at_end(behind, x_end):
    """The reference's ``_nominal`` toward a reference at rest ``behind`` ahead,
    and how many times it asked Ruckig."""
    from trajscale.jerkfilter import PyJerkFilter

    s = _AT_END
    f = PyJerkFilter(1e-3, 1.0 - behind, s["x_dot"], s["x_ddot"])
    asked = []
    ruckig = f._ruckig
    f._ruckig = lambda inp: asked.append(1) or ruckig(inp)
    got = f._nominal(
        1.0, 0.0, 0.0, s["v_max"], s["a_lo"], s["a_hi"], -s["jerk"], s["jerk"], x_end
    )
    return got, len(asked), f


def test_a_stop_that_passes_the_end_does_not_ask_ruckig():
    # 0.588 behind the end, the hardest stop within this period's bounds
    # needs ~0.61: Ruckig's answer would pass the end. It is not asked.
    got, asked, _ = _nominal_at_end(0.588190093534632, 1.0)
    assert got is None and asked == 0
    # Asked (the end unknown), it fails as well: the state the skip spares.
    got, asked, f = _nominal_at_end(0.588190093534632, math.inf)
    assert got is None and asked == 1
    # With room to come back, its only profile passes the end and creeps back.
    inp = f._inp
    inp.min_velocity = [-1e-6]
    f._otg.update(inp, f._out)
    trajectory = f._out.trajectory
    assert trajectory.position_extrema[0].max > 1e-3
    assert trajectory.duration > 1e3  # [s]
    # Where the stop fits, Ruckig is asked and its state used.
    got, asked, _ = _nominal_at_end(0.65, 1.0)
    assert got is not None and asked == 1
    assert 1.0 - 0.65 < got[0] < 1.0
