"""Unit and property tests of the ATLS filter (paper Section III).

Each property is one requirement of the paper's Problem 2, checked over
random asymmetric bounds and references. Minimum times come from an
independent linear program (``mintime.py``); the control law is compared
with a literal transcription of the equations (``reference_vsf.py``).
"""

from __future__ import annotations

import math

import filter_fuzz
import numpy as np
import pytest
import reference_vsf as ref
from hypothesis import given, settings
from hypothesis import strategies as st
from mintime import feasible

from trajscale import Bounds, FilterStatus, VSFilter, filter_reference
from trajscale.filter import PyVSFilter, _law_y

INF = math.inf


def magnitude(lo: float = -1.5, hi: float = 1.5):
    """Positive floats spread over decades, 10**lo .. 10**hi."""
    return st.floats(lo, hi).map(lambda e: 10.0**e)


@st.composite
def domain_bounds(draw, vel_min=None, acc=(-1.5, 1.5), vel=(-1.0, 1.0)):
    """In-domain bounds with independent (asymmetric) acceleration sides;
    ``acc`` and ``vel`` give the decades the magnitudes span."""
    um = -draw(magnitude(*acc))
    up = draw(magnitude(*acc))
    vmin = draw(st.sampled_from([0.0, -0.5])) if vel_min is None else vel_min
    vmax = vmin + draw(magnitude(*vel))
    return Bounds(um, up, vmin, vmax)


def run(f: VSFilter, rs, rds, bounds):
    """Drive ``f``; return arrays of x, x_dot (before each step) and u."""
    xs, xds, us = [], [], []
    for k, (r, rd) in enumerate(zip(rs, rds, strict=True)):
        xs.append(f.x)
        xds.append(f.x_dot)
        us.append(f.step(r, rd, bounds[k] if isinstance(bounds, list) else bounds))
    return np.array(xs), np.array(xds), np.array(us)


def run_until_locked(f, r0, rd, b, tol=1e-9, locked=60, n_max=20000):
    """Track ``r0 + rd t``; stop once locked for ``locked`` periods.

    Returns the hook index and the arrays of errors ``y``, ``yd`` and
    commands ``u`` (``None`` for the index if it never locked).
    """
    ys, us = [], []
    last_bad = -1
    T = f.dt
    for k in range(n_max):
        r = r0 + rd * T * k
        y, yd = f.x - r, f.x_dot - rd
        ys.append(y)
        if abs(y) > tol or abs(yd) > tol:
            last_bad = k
        elif k - last_bad >= locked:
            return last_bad + 1, np.array(ys), np.array(us)
        us.append(f.step(r, rd, b))
    return None, np.array(ys), np.array(us)


def assert_minimum_time(k, T, y0, yd0, rd, b, slack):
    """The filter hooked after ``k`` periods: ``k`` must be feasible for the
    LP (a sanity check of both) and ``k - slack - 1`` must not (at most
    ``slack`` periods slower than the optimum)."""
    args = (T, y0, yd0, rd, b.acc_min, b.acc_max, b.vel_min, b.vel_max)
    assert feasible(k, *args), "the filter beat the LP: one of them is wrong"
    if k - slack - 1 >= 0:
        assert not feasible(k - slack - 1, *args), f"slower than optimum + {slack}"


def lock_tolerance(r_max, T):
    """Command noise once locked: rounding of ``y`` amplified by ``1/T^2``."""
    return 50 * np.finfo(float).eps * (1.0 + r_max) / T**2


# --------------------------------------------------------------------------
# Arguments


def test_rejects_nonsense_arguments():
    b = Bounds(-1.0, 1.0, 0.0, 1.0)
    for dt in (0.0, -1e-3, math.nan, INF):
        with pytest.raises(ValueError, match="dt"):
            VSFilter(dt)
    with pytest.raises(ValueError, match="x_dot"):
        VSFilter(1e-3, x_dot=math.nan)
    f = VSFilter(1e-3)
    with pytest.raises(ValueError, match="r ="):
        f.step(math.nan, 0.0, b)
    with pytest.raises(ValueError, match="r_dot"):
        f.step(0.0, INF, b)
    with pytest.raises(ValueError, match="NaN"):
        f.step(0.0, 0.0, Bounds(math.nan, 1.0, 0.0, 1.0))
    assert (f.x, f.x_dot) == (0.0, 0.0), "a rejected step must not move the state"


def test_bounds_is_frozen_and_compares_by_value():
    b = Bounds(-2.0, 1.0, 0.0, 0.5)
    assert b == Bounds(-2.0, 1.0, 0.0, 0.5)
    assert b.in_domain
    assert not Bounds(-2.0, INF, 0.0, 0.5).in_domain
    with pytest.raises(AttributeError):
        b.acc_min = 0.0  # type: ignore[misc]


# --------------------------------------------------------------------------
# Readable examples


def test_rest_to_rest_is_bang_bang_with_asymmetric_bounds():
    """From rest to a fixed target: full U+, then full U-, then locked."""
    T, um, up = 0.01, -4.0, 1.0
    f = VSFilter(T)
    b = Bounds(um, up, 0.0, INF)
    n = 200
    _, xd, u = run(f, [1.0] * n, [0.0] * n, b)
    accel = np.flatnonzero(u > 0)
    decel = np.flatnonzero(u < 0)
    # Accelerating, then braking; never the other way round.
    assert accel.max() < decel.min()
    # Apart from the single-step transients, only U+, 0, U- are used.
    inner = np.setdiff1d(np.arange(n), [accel.max(), decel.min(), decel.max()])
    assert set(np.round(u[inner], 12)) <= {up, 0.0, um}
    # Braking is four times harder, so it lasts about a quarter as long.
    assert len(decel) == pytest.approx(len(accel) / 4, abs=2)
    assert f.x == pytest.approx(1.0, abs=1e-12)
    assert f.x_dot == pytest.approx(0.0, abs=1e-12)
    # Continuous-time minimum time for comparison: t* = sqrt(2 D (1/U+ + 1/|U-|)).
    t_star = math.sqrt(2 * 1.0 * (1 / up + 1 / -um))
    t_hook = T * (decel.max() + 1)
    assert t_star <= t_hook <= t_star + 3 * T


def test_velocity_limited_ramp_tracks_after_catching_up():
    """A reference faster than vel_max is followed at vel_max, then hooked."""
    T = 1e-3
    b = Bounds(-2.0, 3.0, 0.0, 0.5)
    t = np.arange(6000) * T
    r = np.where(t < 1.0, 0.8 * t, 0.8 + 0.2 * (t - 1.0))
    trace = filter_reference(r, None, b, T)
    assert trace.x_dot.max() <= 0.5 + 1e-12
    fast = (t > 0.3) & (t < 1.0)
    assert np.allclose(trace.x_dot[fast], 0.5)
    assert FilterStatus(int(trace.status[500])) & FilterStatus.RDOT_SATURATED
    assert np.abs(trace.x[-1000:] - r[-1000:]).max() < 1e-9


# --------------------------------------------------------------------------
# Problem 2, requirement 1: the acceleration bound holds exactly.


@st.composite
def bound_schedule(draw, n):
    """Per-step bounds with U- <= 0 <= U+, including zeros and infinities."""
    side = st.one_of(magnitude(), st.just(0.0), st.just(INF))
    out = []
    b = None
    for _ in range(n):
        if b is None or draw(st.integers(0, 9)) == 0:
            vmax = draw(st.one_of(magnitude(-1.0, 1.0), st.just(INF)))
            b = Bounds(-draw(side), draw(side), 0.0, vmax)
        out.append(b)
    return out


@pytest.mark.slow
@given(
    bounds=bound_schedule(60),
    jumps=st.lists(st.floats(-5, 5), min_size=60, max_size=60),
    rdot=st.floats(-3, 3),
    x0=st.floats(-2, 2),
    xd0=st.floats(0, 2),
    dt=st.sampled_from([1e-3, 1e-2, 0.1]),
)
def test_acceleration_inside_bounds_exactly(bounds, jumps, rdot, x0, xd0, dt):
    f = VSFilter(dt, x0, xd0)
    r = 0.0
    for k, b in enumerate(bounds):
        r += jumps[k] if k % 20 == 7 else rdot * dt
        u = f.step(r, rdot, b)
        assert math.isfinite(u)
        assert b.acc_min <= u <= b.acc_max
        assert math.isfinite(f.x) and math.isfinite(f.x_dot)


# --------------------------------------------------------------------------
# Requirement 3: velocity bounds kept, or reached in minimum time.


@pytest.mark.slow
@given(
    bounds=st.lists(domain_bounds(vel_min=0.0), min_size=1, max_size=4),
    rdots=st.lists(st.floats(-2, 20), min_size=4, max_size=4),
    x0=st.floats(-3, 3),
    frac=st.floats(0, 1),
)
def test_velocity_stays_inside_once_inside(bounds, rdots, x0, frac):
    """Acceleration bounds vary; velocity bounds stay; x_dot never leaves."""
    vmin, vmax = bounds[0].vel_min, bounds[0].vel_max
    sched = [
        Bounds(b.acc_min, b.acc_max, vmin, vmax) for b in bounds for _ in range(40)
    ]
    f = VSFilter(1e-2, x0, vmin + frac * (vmax - vmin))
    r = 0.0
    for k, b in enumerate(sched):
        rd = rdots[k * len(rdots) // len(sched)]
        f.step(r, rd, b)
        r += rd * 1e-2
        assert vmin <= f.x_dot <= vmax * (1 + 1e-12)


@pytest.mark.slow
@given(
    b=domain_bounds(vel_min=0.0),
    excess=magnitude(-1.0, 1.5),
    y0=st.floats(-1, 1),
    rd_frac=st.floats(0, 1),
    above=st.booleans(),
)
def test_velocity_returns_inside_in_minimum_steps(b, excess, y0, rd_frac, above):
    """Started outside (or after a sudden change), x_dot comes back with the
    full acceleration every step, so in ceil(excess / (T |U|)) steps."""
    T = 1e-2
    xd0 = b.vel_max + excess if above else b.vel_min - excess
    rd = b.vel_min + rd_frac * (b.vel_max - b.vel_min)
    f = VSFilter(T, y0, xd0)
    full = b.acc_min if above else b.acc_max
    n_min = math.ceil(excess / (T * abs(full)) - 1e-9)
    steps = 0
    tol = 1e-9 * (1.0 + excess)  # rounding of n additions of T * U
    while not (b.vel_min - tol <= f.x_dot <= b.vel_max + tol):
        u = f.step(steps * T * rd, rd, b)
        assert f.status & FilterStatus.VEL_OUTSIDE
        steps += 1
        if steps < n_min:
            assert u == full
        assert steps <= n_min
    assert steps == n_min


# --------------------------------------------------------------------------
# Requirement 4: a feasible reference is hooked in minimum time (deadbeat).


LP_BOUNDS = {"acc": (-1.0, 1.0), "vel": (-1.0, 0.5)}  # keeps the LPs small


@pytest.mark.slow
@settings(max_examples=60)
@given(
    b=domain_bounds(**LP_BOUNDS),
    rd_frac=st.floats(0.1, 0.9),
    # Zero, or beyond the lock tolerance (1e-9): an error below it counts as
    # hooked at k = 0, where the LP still asks for exactly zero.
    dist=st.one_of(st.just(0.0), st.floats(1e-6, 0.5)),
    xd_frac=st.floats(0, 1),
    behind=st.booleans(),
)
def test_feasible_reference_hooked_in_minimum_time(b, rd_frac, dist, xd_frac, behind):
    T = 1e-2
    rd = b.vel_min + rd_frac * (b.vel_max - b.vel_min)
    # Not approaching the reference: behind and no faster, or ahead and no
    # slower. From such states the hook needs no overshoot.
    if behind:
        y0, xd0 = -dist, b.vel_min + xd_frac * (rd - b.vel_min)
    else:
        y0, xd0 = dist, rd + xd_frac * (b.vel_max - rd)
    k, y, u = run_until_locked(VSFilter(T, y0, xd0), 0.0, rd, b)
    assert k is not None, "never hooked"
    # Never faster than the optimum, at most the two single-step transients
    # of Section III slower (in practice: exactly the optimum, see below).
    assert_minimum_time(k, T, y0, xd0 - rd, rd, b, slack=2)
    # No overshoot: the error keeps its sign until the hook.
    assert np.all(np.sign(y0) * y[:k] >= -1e-9)
    # Locked: the command is zero and the error stays at rounding level.
    assert np.abs(u[k:]).max() <= lock_tolerance(abs(rd) * T * len(u), T)


@pytest.mark.slow
def test_hooks_exactly_at_the_lp_optimum_on_fixed_cases():
    """The paper's deadbeat claim, stated sharply on a few fixed cases."""
    T = 1e-2
    cases = [
        (Bounds(-0.5, 3.0, 0.0, 1.0), 0.3, -0.7, 0.0),
        (Bounds(-6.0, 0.2, 0.0, 0.8), 0.5, -0.2, 0.1),
        (Bounds(-1.0, 1.0, 0.0, 2.0), 0.0, -0.9, 0.0),
        (Bounds(-0.05, 8.0, 0.0, 0.4), 0.1, 0.05, 0.4),
    ]
    for b, rd, y0, xd0 in cases:
        k, _, _ = run_until_locked(VSFilter(T, y0, xd0), 0.0, rd, b)
        assert_minimum_time(k, T, y0, xd0 - rd, rd, b, slack=0)


# --------------------------------------------------------------------------
# Requirement 5 and 2: lost and hooked again; bounds honoured at once.


@pytest.mark.slow
@settings(max_examples=40)
@given(
    b=domain_bounds(vel_min=0.0, **LP_BOUNDS),
    rd_frac=st.floats(0.05, 0.95),
    jump=st.floats(-0.4, 0.4).filter(lambda v: abs(v) > 1e-3),
)
def test_jumping_reference_is_hooked_again_in_minimum_time(b, rd_frac, jump):
    T = 1e-2
    rd = rd_frac * b.vel_max
    k_jump = 20
    f = VSFilter(T, 0.0, rd)
    r = lambda k: rd * T * k + (jump if k >= k_jump else 0.0)  # noqa: E731
    for k in range(k_jump):
        f.step(r(k), rd, b)
    assert f.x == pytest.approx(r(k_jump) - jump, abs=1e-9)
    y0, yd0 = f.x - r(k_jump), f.x_dot - rd
    k, _, _ = run_until_locked(f, r(k_jump), rd, b)
    assert k is not None, "never hooked"
    assert_minimum_time(k, T, y0, yd0, rd, b, slack=2)


@pytest.mark.slow
@settings(max_examples=40)
@given(
    b=domain_bounds(vel_min=0.0, **LP_BOUNDS),
    fast=st.floats(1.2, 5.0),
    slow_frac=st.floats(0.1, 0.9),
    n_fast=st.integers(5, 60),
)
def test_segment_faster_than_bounds_is_hooked_as_soon_as_feasible(
    b, fast, slow_frac, n_fast
):
    """r runs at ``fast * vel_max`` for a while, then slower than vel_max."""
    T = 1e-2
    v_fast, v_slow = fast * b.vel_max, slow_frac * b.vel_max
    f = VSFilter(T)
    r = 0.0
    for _ in range(n_fast):
        f.step(r, v_fast, b)
        assert f.status & FilterStatus.RDOT_SATURATED
        assert f.x_dot <= b.vel_max * (1 + 1e-12)
        r += v_fast * T
    y0, yd0 = f.x - r, f.x_dot - v_slow
    k, _, _ = run_until_locked(f, r, v_slow, b)
    assert k is not None, "never hooked"
    assert_minimum_time(k, T, y0, yd0, v_slow, b, slack=2)


@pytest.mark.slow
@given(
    b1=domain_bounds(vel_min=0.0),
    b2=domain_bounds(vel_min=0.0),
    k_change=st.integers(1, 40),
)
def test_bounds_changed_mid_transient_apply_from_next_step(b1, b2, k_change):
    T = 1e-2
    f = VSFilter(T)
    for k in range(80):
        b = b1 if k < k_change else b2
        xd_before = f.x_dot
        u = f.step(1.0, 0.0, b)
        assert b.acc_min <= u <= b.acc_max
        if xd_before > b.vel_max:
            # Outside the new velocity bound: full braking at once.
            assert u == b.acc_min or f.x_dot <= b.vel_max * (1 + 1e-12)


# --------------------------------------------------------------------------
# Agreement with a literal transcription of (17)-(31).


@pytest.mark.slow
@given(
    bounds=st.lists(domain_bounds(), min_size=1, max_size=5),
    refs=st.lists(
        st.tuples(st.floats(-3, 3), st.floats(-3, 6)), min_size=5, max_size=5
    ),
    x0=st.floats(-2, 2),
    xd0=st.floats(-1, 3),
    dt=st.sampled_from([1e-3, 1e-2, 5e-2]),
)
def test_agrees_with_literal_transcription(bounds, refs, x0, xd0, dt):
    f = VSFilter(dt, x0, xd0)
    x, xd = x0, xd0
    r = 0.0
    n = 100
    for k in range(n):
        b = bounds[k * len(bounds) // n]
        jump, rd = refs[k * len(refs) // n]
        if k % 20 == 0:
            r += jump
        u_ref = ref.control(dt, x, xd, r, rd, *b.as_tuple())
        u = f.step(r, rd, b)
        scale = max(abs(b.acc_min), b.acc_max)
        assert u == pytest.approx(u_ref, rel=1e-9, abs=1e-11 * scale)
        x, xd = ref.advance(dt, x, xd, u_ref)
        assert f.x == pytest.approx(x, rel=1e-9, abs=1e-12)
        f.x, f.x_dot = x, xd  # keep both on the same trajectory
        r += rd * dt


# --------------------------------------------------------------------------
# The velocity ceiling at every magnitude (issue 10): the paper's coordinates
# lose the reply for strongly asymmetric or subnormal bounds.


def test_tiny_braking_bound_keeps_the_ceiling_issue_repro():
    """``|U-| = 1e-24``: the printed (30) cancelled and gave u = U+ = 756,
    x_dot = 15.8 vel_max. The braking parabola from 88 behind is
    ``sqrt(2 |U-| 88) = 1.3e-11``, so the reply brings x_dot to r_dot."""
    rd = 0.008614272750885759
    f = VSFilter(2e-4, 0, 0.0069)
    u = f.step(88.0, rd, Bounds(-1e-24, 756, 0, 0.01))
    assert 0.0 < u < 756.0
    assert f.x_dot == pytest.approx(rd + math.sqrt(2e-24 * 88.0), rel=1e-12)
    assert f.x_dot <= 0.01


def test_subnormal_braking_bound_keeps_a_zero_ceiling_issue_repro():
    """The old fallback gave x_dot = 0.8 with vel_max = 0."""
    f = VSFilter(0.04)
    u = f.step(0, 0, Bounds(-5e-324, 20, 0, 0))
    assert u == 0.0 and f.x_dot == 0.0 and f.x == 0.0
    assert f.status & FilterStatus.NUMERIC_FALLBACK


def test_subnormal_ceiling_after_rounding_issue20_repro():
    """``T u`` rounded to a whole subnormal step past ``vel_max = 5e-324``
    (x_dot was 1e-323): the ceiling now holds exactly, in both laws."""
    for cls in (VSFilter, PyVSFilter):
        f = cls(1.8, 0.0, 0.0)
        f.step(0.0, 7e9, Bounds(0.0, 0.02, 0.0, 5e-324))
        assert f.x_dot <= 5e-324, cls


@pytest.mark.slow
@given(
    k=st.integers(1, 2**20),
    lo=st.sampled_from([0.0, -5e-324, -1e-310, -1.0]),
    hi=st.floats(1e-3, 1e3),
    dt=st.floats(1e-4, 2.0),
    rd=st.floats(0.0, 1e10),
    frac=st.floats(0.0, 1.0),
)
def test_subnormal_velocity_ceiling_holds(k, lo, hi, dt, rd, frac):
    """Subnormal ``vel_max``: ``x_dot`` never rounds above it (issue 20)."""
    vmax = 5e-324 * k
    for cls in (VSFilter, PyVSFilter):
        f = cls(dt, 0.0, frac * vmax)
        for _ in range(5):
            f.step(f.x, rd, Bounds(lo, hi, 0.0, vmax))
            assert 0.0 <= f.x_dot <= vmax, cls


@pytest.mark.slow
@given(
    am=st.one_of(
        st.floats(-39.0, -19.0).map(lambda e: -(10.0**e)),
        st.integers(1, 2**40).map(lambda k: -5e-324 * k),
    ),
    ap=magnitude(-3.0, 6.0),
    vmax=st.one_of(
        magnitude(-6.0, 3.0), st.integers(0, 2**30).map(lambda k: 5e-324 * k)
    ),
    frac=st.floats(0.0, 1.0),
    y0=st.floats(-1e3, 1e3),
    rd_frac=st.floats(0.0, 2.0),
    dt=st.sampled_from([2e-4, 1e-3, 0.04]),
)
def test_velocity_ceiling_holds_for_tiny_and_subnormal_bounds(
    am, ap, vmax, frac, y0, rd_frac, dt
):
    """Property variant of the repros: x_dot <= vel_max to 1e-12 of it."""
    b = Bounds(am, ap, 0.0, vmax)
    f = VSFilter(dt, y0, min(frac * vmax, vmax))
    rd = rd_frac * vmax
    for k in range(20):
        u = f.step(k * dt * rd, rd, b)
        assert am <= u <= ap
        assert 0.0 <= f.x_dot <= vmax * (1.0 + 1e-12)


@pytest.mark.slow
def test_velocity_ceiling_fuzz_short():
    """The fuzz of ``benchmarks/fuzz_filter.py`` (1e7 steps), shortened."""
    done, failures = filter_fuzz.run(seed=20240610, steps=30_000)
    assert done >= 30_000
    assert failures == []


@pytest.mark.slow
@given(
    b=domain_bounds(acc=(-3.0, 3.0)),
    y=st.floats(-5, 5),
    xd_frac=st.floats(-0.5, 1.5),
    rd=st.floats(-3, 6),
    dt=st.sampled_from([1e-3, 1e-2, 5e-2]),
)
def test_velocity_form_of_the_law_agrees_with_the_transcription(b, y, xd_frac, rd, dt):
    """``_law_y`` (the law in velocity units, used where the paper's
    coordinates lose digits) is the same law as the printed equations."""
    lo, hi, vlo, vhi = b.as_tuple()
    xd = vlo + xd_frac * (vhi - vlo)
    u_ref = ref.control(dt, y, xd, 0.0, rd, lo, hi, vlo, vhi)
    rds = min(max(rd, vlo), vhi)
    u = _law_y(dt, y, xd - rds, rds, vlo, vhi, lo, hi)
    scale = max(-lo, hi)
    assert u == pytest.approx(u_ref, rel=1e-9, abs=1e-9 * scale)


# --------------------------------------------------------------------------
# Outside the paper's domain: the documented policy.


@pytest.mark.slow
@given(
    lo=st.one_of(st.floats(-50, 50), st.just(-INF), st.just(INF)),
    hi=st.one_of(st.floats(-50, 50), st.just(-INF), st.just(INF)),
    vmin=st.sampled_from([0.0, -1.0]),
    vmax=st.one_of(st.floats(-2, 5), st.just(INF)),
    r=st.floats(-1e6, 1e6),
    rd=st.floats(-1e3, 1e3),
    x0=st.floats(-1e6, 1e6),
    xd0=st.floats(-10, 10),
)
def test_any_bounds_give_finite_output_and_respect_the_floor(
    lo, hi, vmin, vmax, r, rd, x0, xd0
):
    f = VSFilter(1e-3, x0, xd0)
    b = Bounds(lo, hi, vmin, vmax)
    for _ in range(5):
        xd_before = f.x_dot
        u = f.step(r, rd, b)
        assert math.isfinite(u) and math.isfinite(f.x) and math.isfinite(f.x_dot)
        if xd_before >= vmin:
            assert f.x_dot >= vmin
        if lo <= hi and lo <= 0.0 <= hi:
            assert lo <= u <= hi
        r += rd * 1e-3


def test_empty_interval_brakes():
    f = VSFilter(1e-3, 0.0, 1.0)
    b = Bounds(2.0, 1.5, 0.0, 5.0)  # U+ < U-
    u = f.step(10.0, 1.0, b)
    assert u == -2.0
    assert f.status & FilterStatus.ACC_EMPTY
    assert f.status & FilterStatus.INFEASIBLE
    assert f.x_dot < 1.0
    # Braking stops at the velocity floor.
    for _ in range(2000):
        f.step(10.0, 1.0, b)
    assert f.x_dot == 0.0


def test_no_brake_interval_follows_the_lower_bound():
    f = VSFilter(1e-3, 0.0, 1.0)
    u = f.step(0.0, 0.0, Bounds(0.5, 3.0, 0.0, 5.0))  # ahead, but U- > 0
    assert u == 0.5
    assert f.status & FilterStatus.ACC_NO_BRAKE


def test_no_accel_interval_slows_down_until_the_floor():
    f = VSFilter(1e-3, 0.0, 0.002)
    b = Bounds(-3.0, -1.0, 0.0, 5.0)  # the robot must brake
    us = [f.step(100.0, 1.0, b) for _ in range(4)]
    assert us[0] == -1.0
    assert f.status & FilterStatus.ACC_NO_ACCEL
    assert f.x_dot == 0.0  # stopped at the floor instead of going backward
    assert us[-1] == 0.0


def test_a_boundary_held_is_not_infeasible_a_limit_broken_is():
    """Zero acceleration excluded with room left: the robot must brake (or
    accelerate), held. Infeasible: where no reply keeps every bound."""
    f = VSFilter(1e-3, 0.0, 1.0)
    f.step(100.0, 6.0, Bounds(-3.0, -1.0, 0.0, 5.0))  # must brake, can
    assert f.status == FilterStatus.MUST_BRAKE | FilterStatus.RDOT_SATURATED
    assert not f.status & FilterStatus.INFEASIBLE
    assert str(f.status) == "RDOT_SATURATED|MUST_BRAKE"
    f = VSFilter(1e-3, 0.0, 0.0005)
    f.step(100.0, 1.0, Bounds(-3.0, -1.0, 0.0, 5.0))  # would go backward
    assert f.x_dot == 0.0 and f.u > -1.0  # the floor beat U+
    assert f.status & FilterStatus.LIMIT_CONFLICT and f.status & FilterStatus.INFEASIBLE
    f = VSFilter(1e-3, 0.0, 0.5)
    f.step(0.0, 0.0, Bounds(2.0, 3.0, 0.0, 1.0))  # must accelerate, can
    assert f.status == FilterStatus.MUST_ACCELERATE
    f = VSFilter(1e-3, 0.0, 1.0)
    f.step(0.0, 0.0, Bounds(2.0, 3.0, 0.0, 1.0))  # ... beyond vel_max
    assert f.x_dot > 1.0 and f.status & FilterStatus.INFEASIBLE
    assert FilterStatus.ACC_NO_BRAKE is FilterStatus.MUST_ACCELERATE  # old names


@pytest.mark.slow
@settings(max_examples=400)
@given(
    lo=st.floats(-50.0, 50.0),
    width=st.one_of(st.just(0.0), st.floats(-5.0, 50.0)),
    vmax=st.floats(0.0, 3.0),
    share=st.floats(0.0, 1.0),
    r=st.floats(-2.0, 2.0),
    r_dot=st.floats(-1.0, 4.0),
)
def test_infeasible_is_exactly_an_empty_interval_or_a_bound_broken(
    lo, width, vmax, share, r, r_dot
):
    """From a velocity inside ``[0, vel_max]``, whatever the bounds."""
    T, hi = 1e-3, lo + width
    f = VSFilter(T, 0.0, share * vmax)
    u = f.step(r, r_dot, Bounds(lo, hi, 0.0, vmax))
    rounding = 1e-12 * vmax  # the law's, documented
    broken = not lo <= u <= hi or f.x_dot > vmax + rounding
    expected = hi < lo or broken
    assert bool(f.status & FilterStatus.INFEASIBLE) == expected, (u, f.x_dot)
    if hi >= lo:
        must = FilterStatus.MUST_ACCELERATE if lo >= 0 else FilterStatus(0)
        must |= FilterStatus.MUST_BRAKE if hi <= 0 else FilterStatus(0)
        assert (
            f.status & (FilterStatus.MUST_BRAKE | FilterStatus.MUST_ACCELERATE) == must
        )


def test_statuses_print_their_names():
    from trajscale import ScalerStatus
    from trajscale.jerkfilter import JerkStatus

    assert str(ScalerStatus(24)) == "STALE_TIME|FAULT_STOP" == f"{ScalerStatus(24)}"
    assert str(ScalerStatus(0)) == "OK" and str(FilterStatus(0)) == "OK"
    assert str(FilterStatus(12 | 2**20)) == "MUST_ACCELERATE|MUST_BRAKE|0x100000"
    assert str(JerkStatus.INFEASIBLE) == "JERK_EMPTY|LIMIT_CONFLICT"
    assert FilterStatus.LIMIT_CONFLICT == JerkStatus.LIMIT_CONFLICT  # one meaning


def test_infinite_bounds_give_the_two_step_deadbeat():
    """Unbounded acceleration: the limit of the law is the two-step deadbeat."""
    T = 1e-3
    f = VSFilter(T, 0.0, 0.0)
    b = Bounds(-INF, INF, -INF, INF)
    r = [1.0 + 0.5 * T * k for k in range(10)]
    for k in range(2):
        u = f.step(r[k], 0.5, b)
        assert math.isfinite(u)
    assert f.status & FilterStatus.INFINITE_BOUND
    assert f.x == pytest.approx(r[2], abs=1e-9)
    assert f.x_dot == pytest.approx(0.5, abs=1e-6)
    for k in range(2, 10):
        f.step(r[k], 0.5, b)
        assert f.x == pytest.approx(r[k + 1] if k < 9 else r[9] + 0.5 * T, abs=1e-9)


def test_empty_velocity_interval_keeps_the_floor():
    f = VSFilter(1e-2, 0.0, 0.0)
    b = Bounds(-1.0, 1.0, 0.5, 0.2)
    for _ in range(100):
        f.step(0.0, 0.0, b)
    assert f.status & FilterStatus.VEL_EMPTY
    assert f.x_dot == pytest.approx(0.5)


# --------------------------------------------------------------------------
# The offline helper


def test_filter_reference_equals_the_step_loop():
    T = 1e-3
    t = np.arange(3000) * T
    r = np.sin(3 * t) + t
    rd = np.r_[np.diff(r) / T, (r[-1] - r[-2]) / T]
    bs = [Bounds(-1.0 - k % 7, 2.0, 0.0, 1.5) for k in range(len(t))]
    trace = filter_reference(r, rd, bs, T, x=0.2)
    f = VSFilter(T, x=0.2)
    x, xd, u = run(f, r, rd, bs)
    np.testing.assert_array_equal(trace.x, x)
    np.testing.assert_array_equal(trace.x_dot, xd)
    np.testing.assert_array_equal(trace.x_ddot, u)
    default = filter_reference(r, None, bs, T, x=0.2)
    np.testing.assert_array_equal(default.x, trace.x)


def test_filter_reference_checks_lengths():
    with pytest.raises(ValueError, match="one per"):
        filter_reference([0.0, 1.0], None, [Bounds(-1, 1, 0, 1)], 1e-3)
    with pytest.raises(ValueError, match="r_dot"):
        filter_reference([0.0, 1.0], [0.0], Bounds(-1, 1, 0, 1), 1e-3)
