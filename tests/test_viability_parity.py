"""Unit tests: the compiled viable-set pre-pass against its Python reference.

``trajscale._jerk.viable_run`` transcribes the backward loop of
:meth:`~trajscale.viability.ViableSet._run` and ``viable_layer`` one layer
(:meth:`~trajscale.viability.ViableSet._layer`, over the nodes of
:meth:`~trajscale.pathlimits.PathLimits.packed_nodes`). Whole viable sets
(the Panda with Franka's limits, a UR5 with jerk and torque-rate limits, the
XY table with two jerk limits) and single layers on random rows (velocities
beyond the cap, an empty next point, joints whose coefficient vanishes, no
jerk limit at all) are the reference's, bit for bit (sign bits included).
"""

from __future__ import annotations

import numpy as np
import pytest

from trajscale import load_config, load_robot, viability
from trajscale._resources import configs_dir
from trajscale.path import Ellipse, Segment
from trajscale.pathlimits import PathLimits

compiled = pytest.mark.skipif(
    viability._jerk is None, reason="trajscale._jerk not built (or disabled)"
)


def same(x, y) -> bool:
    x, y = np.asarray(x, float), np.asarray(y, float)
    return x.shape == y.shape and x.tobytes() == y.tobytes()


def _franka(grid):
    cfg = load_config(configs_dir() / "panda_franka.yaml")
    sc = cfg.build()
    return PathLimits(sc.robot, sc.path, grid=grid)


def _ur5(grid):
    robot = load_robot("ur5", limits={"jerk": 400.0, "torque_rate": 2000.0})
    q0 = np.array([0.0, -1.2, 1.4, -1.8, -1.5, 0.2])
    path = Segment(q0, q0 + np.array([1.2, 0.5, -0.6, 0.4, 0.8, -1.0]))
    return PathLimits(robot, path, grid=grid)


def _xy(jerk):
    def make(grid):
        robot = load_robot(
            "prismatic_xy", limits={"acceleration": 2.0, "jerk": float(jerk)}
        )
        path = Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8])
        return PathLimits(robot, path, grid=grid)

    return make


def _torque_only(grid):
    """No jerk or rate limit: the jerk bounds are infinite."""
    robot = load_robot("ur5")
    q0 = np.array([0.0, -1.2, 1.4, -1.8, -1.5, 0.2])
    path = Segment(q0, q0 + np.array([0.6, 0.3, -0.3, 0.2, 0.4, -0.5]))
    return PathLimits(robot, path, grid=grid)


TABLES = {
    "panda_franka": (_franka, 60),
    "ur5": (_ur5, 50),
    "xy jerk 50": (_xy(50), 60),
    "xy jerk 500": (_xy(500), 40),
}


@compiled
@pytest.mark.parametrize("name", sorted(TABLES))
def test_whole_viable_sets_are_the_reference_bit_for_bit(name, monkeypatch):
    make, grid = TABLES[name]
    limits = make(grid)
    fast = viability.ViableSet(limits)
    monkeypatch.setattr(viability, "_jerk", None)
    slow = viability.ViableSet(limits)
    assert fast.v_top.shape == slow.v_top.shape == (grid + 1,)
    assert (fast.lo <= fast.hi).any()
    for field in ("v_top", "lo", "hi"):
        assert same(getattr(fast, field), getattr(slow, field)), field


def _with_dead_joints(limits: PathLimits, rng) -> PathLimits:
    """Coefficients zeroed at random points: joints that bound the state."""
    table = limits.table.copy()
    for k in (0, 3):  # d1 (acceleration, jerk) and A (torque, rate)
        points = rng.random(table.shape[0]) < 0.3
        table[points, k, rng.integers(limits.n)] = 0.0
    limits.table = table
    return limits


@compiled
@pytest.mark.parametrize("name", ["panda_franka", "ur5", "torque only", "xy"])
def test_random_layers_are_the_reference_bit_for_bit(name):
    rng = np.random.default_rng(7)
    make = {"panda_franka": _franka, "ur5": _ur5, "torque only": _torque_only}.get(
        name, _xy(50)
    )
    limits = make(40)
    if name != "xy":
        limits = _with_dead_joints(limits, rng)
    packed = limits.packed_nodes()
    vs = viability.ViableSet.__new__(viability.ViableSet)
    vs.limits = limits
    rows = 8
    for trial in range(12):
        i = int(rng.integers(limits.xs.size - 1))
        vs._frac = np.linspace(0.0, 1.0, int(rng.choice([2, 9, 33])))
        cap = float(limits.velocity_cap[i]) * rng.choice([1.0, 0.3])
        v = np.sort(rng.uniform(0.0, 1.3, 6)) * cap
        v[0] = 0.0
        top = [0.0, 0.5 * cap, cap][trial % 3]
        lo = np.sort(rng.normal(-3.0, 2.0, rows + 1))
        hi = lo + rng.uniform(-0.5, 6.0, rows + 1)
        nxt = (top, lo, hi)
        ref = vs._layer(limits.node(i), limits.node(i + 1), v, nxt, cap)
        got = vs._layer(packed[i], packed[i + 1], v, nxt, cap)
        assert same(got[0], ref[0]) and same(got[1], ref[1]), (trial, got, ref)


@compiled
def test_bad_arguments_raise_type_errors():
    limits = _xy(50)(10)
    packed = limits.packed_nodes()
    row = np.zeros(4)
    with pytest.raises(TypeError, match="node"):
        viability._jerk.viable_layer(
            packed[0][:, :5].copy(), packed[1], row, row, row, row, 1.0, 1.0, 0.1
        )
    with pytest.raises(TypeError, match="9 arguments"):
        viability._jerk.viable_run(packed)


# ------------------------------------------------------------- the seam


def _imports(module: str) -> set[str]:
    """The trajscale modules ``module`` imports, at any level of its code."""
    import ast
    from pathlib import Path

    root = Path(viability.__file__).parent
    found = set()
    tree = ast.parse((root / f"{module}.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            name = node.module.split(".")[0]
            if (root / f"{name}.py").exists():
                found.add(name)
    return found


def test_no_import_circle_through_the_third_order_modules():
    """Issue 23: jerkfilter <-> viability was one; the limit types moved."""
    start = ("jerkfilter", "jerklimits", "viability", "pathlimits")
    for first in start:
        seen, todo = set(), [first]
        while todo:
            module = todo.pop()
            for dep in _imports(module):
                assert dep != first, f"{first} imports itself through {module}"
                if dep not in seen:
                    seen.add(dep)
                    todo.append(dep)
    assert "viability" not in _imports("jerkfilter")
    assert _imports("jerklimits") == set()


def test_the_kernel_setup_is_the_limits_own_tables():
    from dataclasses import FrozenInstanceError

    from trajscale.jerkfilter import ConstantJerkLimits, JerkKernelSetup
    from trajscale.viability import PathJerkLimits

    tables = _xy(50)(40)
    limits = PathJerkLimits(tables)
    setup = limits.kernel_setup()
    assert isinstance(setup, JerkKernelSetup) and setup.constant is None
    vs = limits.viable_set
    assert same(setup.viable.v_top_15, vs.v_top**1.5)
    assert same(setup.viable.lo, vs.lo) and same(setup.viable.hi, vs.hi)
    caps = [tables.velocity_bound(x) for x in tables.xs]  # at the grid points
    np.testing.assert_allclose(setup.local.velocity_cap, caps, rtol=1e-12)
    assert setup.x_final == tables.x_final == setup.local.x_final
    with pytest.raises(FrozenInstanceError):
        setup.x_final = 1.0

    class Sub(PathJerkLimits):
        pass

    assert Sub(tables, vs).kernel_setup() is None
    constant = ConstantJerkLimits(1.0, -2.0, 1.5, -20.0, 15.0, 1.0)
    numbers = constant.kernel_setup().constant.numbers()
    assert numbers[:6] == (1.0, -2.0, 1.5, -20.0, 15.0, 1.0)
    assert numbers[6:] == pytest.approx((19.0, 14.25))  # reserve 0.05

    class SubConstant(ConstantJerkLimits):
        pass

    assert SubConstant(1.0, -2.0, 1.5, -20.0, 15.0, 1.0).kernel_setup() is None
