"""Unit tests: the compiled third-order step against its pure-Python reference.

``trajscale._jerk`` (``trajscale/_jerk_c/``) transcribes
:meth:`~trajscale.jerkfilter.PyJerkFilter.step` and the bounds it reads (the
local bounds, the viable set's interval and top, the end zone's closed form),
calling Ruckig through its Python objects as the reference does. Driven
here with the same random states and references as the reference (the
Panda with Franka's limits, a UR5 with jerk and torque-rate limits, the
XY table, constant bounds; states over the whole path and its end zone,
beyond the viable set, references that outrun the velocity bound, brakes),
one step at a time and over whole runs, closed loop included: every state,
jerk, acceleration bound and status bit is the reference's, bit for bit.
With ``TRAJSCALE_PURE_PYTHON=1`` the compiled class is the reference
itself, which the first test checks.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from trajscale import OnlineScaler, load_config, load_robot
from trajscale._compiled import PURE_PYTHON_ENV
from trajscale._resources import configs_dir
from trajscale.jerkfilter import (
    IMPLEMENTATION,
    ConstantJerkLimits,
    JerkFilter,
    PyJerkFilter,
)
from trajscale.path import Ellipse, Segment
from trajscale.plant import Plant
from trajscale.viability import PathJerkLimits

PURE = os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0")
compiled = pytest.mark.skipif(
    IMPLEMENTATION != "C", reason="trajscale._jerk not built (or disabled)"
)
T = 1e-3


def test_the_jerk_kernel_is_built_unless_disabled():
    """A ``pip install -e .`` with a compiler builds it; the variable alone
    turns it off."""
    if PURE:
        assert IMPLEMENTATION == "Python" and JerkFilter is PyJerkFilter
    else:
        assert IMPLEMENTATION == "C"
        assert JerkFilter.__mro__[1].__module__ == "trajscale._jerk"


def bits(f) -> tuple:
    """Everything a step leaves, floats as their bit patterns."""
    values = (f.x, f.x_dot, f.x_ddot, f.jerk, f.a_mean, *f.bounds)
    return tuple(float(v).hex() for v in values) + (f.status_code,)


# ------------------------------------------------------------------ limits


_BUILT: dict = {}


def franka_scenario():
    """configs/panda_franka.yaml and its scenario, built once."""
    if "franka_scenario" not in _BUILT:
        cfg = load_config(configs_dir() / "panda_franka.yaml")
        _BUILT["franka_scenario"] = cfg, cfg.build()
    return _BUILT["franka_scenario"]


def _franka():
    cfg, sc = franka_scenario()
    return PathJerkLimits.cached(sc.robot, sc.path, **dict(cfg.filter.third_order))


def _ur5():
    robot = load_robot("ur5", limits={"jerk": 400.0, "torque_rate": 2000.0})
    q0 = np.array([0.0, -1.2, 1.4, -1.8, -1.5, 0.2])
    path = Segment(q0, q0 + np.array([1.2, 0.5, -0.6, 0.4, 0.8, -1.0]))
    return PathJerkLimits.cached(robot, path, grid=400)


def _xy():
    robot = load_robot("prismatic_xy", limits={"acceleration": 2.0, "jerk": 50.0})
    path = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])
    return PathJerkLimits.cached(robot, path, grid=300)


LIMITS = {
    "panda_franka": _franka,
    "ur5": _ur5,
    "xy": _xy,
    "constant": lambda: ConstantJerkLimits(1.0, -2.0, 1.5, -20.0, 15.0, 1.0),
    "constant_endless": lambda: ConstantJerkLimits(0.5, -1.0, 3.0, -5.0, 40.0),
}


def limits_of(name):
    if name not in _BUILT:
        _BUILT[name] = LIMITS[name]()
    return _BUILT[name]


def random_case(rng, limits):
    """A state (viable or not), a reference and a brake flag."""
    x_f = limits.x_final if math.isfinite(limits.x_final) else 2.0
    zone = limits.end_zone
    pick = rng.random()
    if zone is not None and pick < 0.3:  # the end zone, and just before it
        x = rng.uniform(zone[0] - 0.02 * x_f, x_f)
    elif pick < 0.35:
        x = x_f  # at the end
    else:
        x = rng.uniform(0.0, x_f)
    top = max(limits.viable_velocity(x), 1e-3)
    v = top * rng.choice([rng.uniform(0.0, 1.0), rng.uniform(0.9, 1.3), 0.0])
    lo, hi = limits.viable(x, v)
    if lo <= hi and rng.random() < 0.7:
        a = rng.uniform(lo, hi)
    else:
        a = rng.normal(0.0, 3.0) * rng.choice([1.0, 1.0, 30.0])
    cap = limits.local(x).velocity_bound
    r = x + rng.choice([rng.uniform(-0.02, 0.2), 0.0, 10.0 * x_f]) * x_f
    r_dot = cap * rng.choice([rng.uniform(-0.5, 1.0), rng.uniform(1.0, 5.0), 0.0])
    r_ddot = rng.normal(0.0, 2.0)
    return (x, v, a), (r, r_dot, r_ddot), bool(rng.random() < 0.1)


@pytest.mark.slow
@compiled
@pytest.mark.parametrize("name", sorted(LIMITS))
def test_random_steps_are_the_reference_bit_for_bit(name):
    limits = limits_of(name)
    rng = np.random.default_rng(11)
    fc, fp = JerkFilter(T), PyJerkFilter(T)
    seen = 0
    for _ in range(400):
        state, ref, brake = random_case(rng, limits)
        fc.reset(*state)
        fp.reset(*state)
        jc = fc.step(*ref, limits, brake=brake)
        jp = fp.step(*ref, limits, brake=brake)
        assert float(jc).hex() == float(jp).hex(), (state, ref, brake)
        assert bits(fc) == bits(fp), (state, ref, brake)
        seen |= fp.status_code
    # The cases reach every status bit (empty jerk bounds: on robots only).
    every = 1 | 256 | 1024 | 2048 | 4096 | 8192 | (0 if "constant" in name else 512)
    assert seen & every == every, seen


@pytest.mark.slow
@compiled
@pytest.mark.parametrize("name", sorted(LIMITS))
def test_random_velocity_caps_are_the_reference_bit_for_bit(name):
    """The lead governor's ceiling (``v_cap``): below the velocity bound,
    above it, at 0 and below, NaN, with and without a brake, and a cap the
    kernel does not read (an int: the reference's step)."""
    limits = limits_of(name)
    rng = np.random.default_rng(12)
    fc, fp = JerkFilter(T), PyJerkFilter(T)
    capped = 0
    for i in range(300):
        state, ref, brake = random_case(rng, limits)
        bound = limits.local(state[0]).velocity_bound
        v_cap = bound * rng.choice([rng.uniform(0.0, 1.0), rng.uniform(1.0, 2.0)])
        v_cap = [v_cap, v_cap, v_cap, 0.0, -1.0, math.nan, math.inf][i % 7]
        if i % 50 == 0:
            v_cap = 1  # a plain int
        fc.reset(*state)
        fp.reset(*state)
        jc = fc.step(*ref, limits, brake=brake, v_cap=v_cap)
        jp = fp.step(*ref, limits, v_cap=v_cap, brake=brake)
        assert float(jc).hex() == float(jp).hex(), (state, ref, brake, v_cap)
        assert bits(fc) == bits(fp), (state, ref, brake, v_cap)
        capped += fp.bounds[2] < bound
        assert bool(fp.status_code & 16384) == (fp.bounds[2] < bound)  # LEAD_CAPPED
    assert capped > 50  # the cap stood for the velocity bound that often


@pytest.mark.slow
@compiled
@pytest.mark.parametrize("name", sorted(LIMITS))
def test_whole_runs_are_the_reference_bit_for_bit(name):
    """From rest to the end, references far too fast and slow, a brake in
    the middle: the same sequence of steps (and of Ruckig calls)."""
    limits = limits_of(name)
    x_f = limits.x_final if math.isfinite(limits.x_final) else 1.0
    cap = limits.local(0.0).velocity_bound
    for speed in (0.3 * cap, 20.0 * cap):
        fc, fp = JerkFilter(T), PyJerkFilter(T)
        for k in range(3000):
            r = min(speed * k * T, x_f)
            ref = (r, speed if r < x_f else 0.0, 0.0)
            brake = 400 <= k < 450
            fc.step(*ref, limits, brake=brake)
            fp.step(*ref, limits, brake=brake)
            assert bits(fc) == bits(fp), (speed, k)
            if fp.x == x_f and fp.x_dot == 0.0 and fp.x_ddot == 0.0:
                break


@compiled
def test_limits_it_does_not_know_run_the_reference():
    class Shifted(ConstantJerkLimits):  # a subclass: its methods may differ
        def viable_velocity(self, x):
            return 0.5 * super().viable_velocity(x)

    limits = Shifted(1.0, -2.0, 1.5, -20.0, 15.0, 1.0)
    fc, fp = JerkFilter(T), PyJerkFilter(T)
    for k in range(300):
        fc.step(min(k * T, 1.0), 1.0, 0.0, limits)
        fp.step(min(k * T, 1.0), 1.0, 0.0, limits)
        assert bits(fc) == bits(fp)
    assert fp.x_dot <= 0.5 * 1.0  # the subclass's top, not the base class's


def test_bad_references_raise_as_the_reference():
    limits = limits_of("constant")
    for cls in (JerkFilter, PyJerkFilter):
        f = cls(T, 0.1, 0.2, 0.0)
        for bad in (math.nan, math.inf, 1e101):
            with pytest.raises(ValueError, match="expected finite numbers"):
                f.step(0.5, bad, 0.0, limits)
        with pytest.raises(TypeError):
            f.step(0.5, 0.0, 0.0, limits, True)  # brake is keyword-only
        assert (f.x, f.x_dot, f.x_ddot) == (0.1, 0.2, 0.0)
        f.step(1, 0, 0, limits)  # plain ints are numbers too
        assert f.x > 0.1


@pytest.mark.slow
@compiled
@pytest.mark.parametrize("case", ["plain", "fault_stop", "off_path"])
def test_the_closed_loop_is_the_reference_bit_for_bit(monkeypatch, case):
    """The Panda with Franka's limits, its plant and noise: every command
    of the compiled step is that of the reference, also through a fault
    stop (positions lost, then resumed) and a start off the path (refused,
    then the approach leg's constant bounds)."""
    import trajscale.jerkfilter as jerkfilter
    import trajscale.legs as legs

    cfg, sc = franka_scenario()  # one path: its viable set built once
    n = 500 if case == "plain" else 700

    def run(cls):
        monkeypatch.setattr(jerkfilter, "JerkFilter", cls)
        monkeypatch.setattr(legs, "JerkFilter", cls)
        kp, kv = cfg.gains(sc.robot.n)
        scaler = OnlineScaler(
            sc.robot, sc.path, sc.time_law, kp, kv, cfg.controller.period,
            guard=cfg.filter.guard_option, third_order=dict(cfg.filter.third_order),
            start_tolerance=0.01,
        )  # fmt: skip
        assert type(scaler.filter) is cls
        q0 = sc.path.evaluate(0.0)[0]
        if case == "off_path":
            q0 = q0 + np.array([0, 0.05, 0, 0.05, 0, 0, 0])
        plant = Plant(sc.robot, q0, noise=cfg.simulation.noise)
        out, filters = [], set()
        for k in range(n):
            q, v = plant.measure()
            if case == "fault_stop" and 150 <= k < 200:
                q = q * np.nan
            if (case, k) in (("fault_stop", 400), ("off_path", 100)):
                scaler.resume()
            cmd = scaler.update(q, v)
            filters.add(id(scaler._leg.filter))
            plant.advance(cmd.tau, cfg.controller.period, brake=False)
            out.append(
                (cmd.x, cmd.x_dot, cmd.x_ddot, cmd.r, cmd.status, cmd.filter_status)
                + tuple(cmd.tau)
                + tuple(cmd.q_d)
            )
        return np.array(out), len(filters)

    (ref, legs_ref), (fast, legs_fast) = run(PyJerkFilter), run(JerkFilter)
    assert np.array_equal(ref, fast)
    assert legs_ref == legs_fast == (2 if case == "off_path" else 1)
    assert ref[-1, 0] > 0.0
    if case == "fault_stop":
        from trajscale import ScalerStatus

        assert np.any(ref[:, 4].astype(int) & int(ScalerStatus.FAULT_STOP))


def test_a_copy_carries_the_state_as_the_reference_s_does():
    """``copy.copy`` (the state, the same Ruckig objects) steps on as the
    original; a deep copy fails alike (Ruckig's objects do not pickle)."""
    import copy

    limits = limits_of("constant")
    for cls in (JerkFilter, PyJerkFilter):
        f = cls(T, 0.1, 0.2, 0.3)
        f.step(0.5, 0.5, 0.0, limits)
        g = copy.copy(f)
        assert bits(g) == bits(f) and g.dt == f.dt
        f.step(0.6, 0.5, 0.0, limits)
        g.step(0.6, 0.5, 0.0, limits)
        assert bits(g) == bits(f)
        with pytest.raises(TypeError, match="pickle"):
            copy.deepcopy(f)
