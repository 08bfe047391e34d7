"""Unit tests: the compiled online period against its pure-Python references.

``trajscale._period`` (``trajscale/_period_c/``) compiles the measurement
screen, the torque residual, the bounds estimator's arithmetic, the limit
monitor's test and the evaluation of splines and ellipses. Each is driven
here with the same random inputs as its reference (readings with noise,
jumps, sensor steps, NaN, wrong shapes and skipped periods; torques;
random robot states on several robots and paths): the screen and the
residual agree bit for bit, the estimator and the paths to 1e-12 relative
(their matrix products sum in another order than NumPy's; the acceleration
bounds, differences of torques, to 1e-12 of their own scale). With
``TRAJSCALE_PURE_PYTHON=1`` the compiled classes are the references
themselves, which the first test checks.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from trajscale import load_robot
from trajscale._compiled import PURE_PYTHON_ENV
from trajscale._compiled import period as _period
from trajscale.bounds import BoundsEstimator
from trajscale.guard import VelocityGuard
from trajscale.monitor import (
    LimitMonitor,
    MeasurementScreen,
    PyMeasurementScreen,
    PyTorqueResidual,
    TorqueResidual,
    all_within,
)
from trajscale.path import Ellipse, Segment, Spline

PURE = os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0")
compiled = pytest.mark.skipif(
    _period is None, reason="trajscale._period not built (or disabled)"
)
T = 1e-3


def test_the_period_kernels_are_built_unless_disabled():
    """A ``pip install -e .`` with a compiler builds them; the variable
    alone turns them off."""
    if PURE:
        assert _period is None
        assert MeasurementScreen is PyMeasurementScreen
        assert TorqueResidual is PyTorqueResidual
    else:
        assert _period is not None
        assert MeasurementScreen.__mro__[1].__module__ == "trajscale._period"
        assert TorqueResidual.__mro__[1].__module__ == "trajscale._period"


def close(a, b, rtol=1e-12, scale=None) -> None:
    """Equal to ``rtol`` of each entry, or of ``scale`` where one is given
    (a bound that is a difference of large torques carries their rounding)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if scale is None:
        scale = np.maximum(np.abs(a), np.abs(b))
    assert np.all((a == b) | (np.abs(a - b) <= rtol * scale + 1e-300)), (a, b)


def readings(rng, n: int, periods: int):
    """A motion with noise and every kind of fault, and its period numbers."""
    k, q, v = 0, rng.uniform(-1.0, 1.0, n), np.zeros(n)
    offset = np.zeros(n)
    noise = rng.choice([0.0, 1e-5, 1e-3])
    for _ in range(periods):
        a = rng.normal(0.0, 2.0, n)
        v = np.clip(v + a * T, -1.5, 1.5)
        q = q + v * T
        qm = q + offset + rng.uniform(-noise, noise, n)
        vm = v + rng.uniform(-10 * noise, 10 * noise, n)
        roll = rng.random()
        if roll < 0.02:  # a sensor step, kept
            offset[rng.integers(n)] += rng.choice([-0.3, 0.2])
        elif roll < 0.04:
            qm = qm.copy()
            qm[rng.integers(n)] = math.nan
        elif roll < 0.06:
            vm = vm.copy()
            vm[rng.integers(n)] = math.inf
        elif roll < 0.08:  # one wild reading
            qm = qm + rng.choice([-1.0, 1.0]) * 0.5
        elif roll < 0.09:
            qm = qm.tolist()  # a list, as a caller may send
        elif roll < 0.095:
            qm = qm[:-1]  # the wrong size
        elif roll < 0.1:
            vm = "garbage"
        skip = 1 if rng.random() > 0.02 else int(rng.integers(2, 6))
        k += skip
        yield qm, vm, k


@pytest.mark.slow
@compiled
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_screen_is_the_reference_bit_for_bit(name):
    robot = load_robot(name)
    rng = np.random.default_rng(hash(name) % 2**32)
    for trial in range(3):
        tol = 10.0 * robot.velocity_limit * T + 0.05 * (trial != 1)
        a = MeasurementScreen(robot, T, tol)
        b = PyMeasurementScreen(robot, T, tol)
        for i, (q, v, k) in enumerate(readings(rng, robot.n, 1500)):
            assert a.screen(q, v, k) == b.screen(q, v, k), i
            for x, y in ((a.q, b.q), (a.q_dot, b.q_dot)):
                assert (x is None) == (y is None)
                if x is not None:
                    np.testing.assert_array_equal(x, y)
            assert a.offset == b.offset and a.offset_set == b.offset_set
            assert (a.position_run, a.velocity_run, a.run_jumped) == (
                b.position_run,
                b.velocity_run,
                b.run_jumped,
            )
            assert a.noise_q.mean == b.noise_q.mean
            assert a.noise_q.count == b.noise_q.count
            assert a.noise_v.mean == b.noise_v.mean
            assert a.tolerance(3 * T) == b.tolerance(3 * T)
            roll = rng.random()
            if roll < 0.003:
                a.rebase(), b.rebase()
            elif roll < 0.005:
                a.reset_offset(), b.reset_offset()
            elif roll < 0.007:
                a.clear_runs(), b.clear_runs()


@compiled
def test_the_residual_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(4)
    limit = np.array([87.0, 87.0, 12.0, 1.5])
    a, b = TorqueResidual(limit, T), PyTorqueResidual(limit, T)
    hits = 0
    for k in range(4000):
        bias = 2.0 * (k > 1500)  # a persistent torque the model misses
        corr = rng.normal(0.0, 0.5, 4) + bias
        model = rng.normal(5.0, 1.0, 4)
        out = a.update(corr, model)
        assert out == b.update(corr, model)
        hits += out
        assert a.value == b.value and a.level == b.level
        assert a.persists == b.persists
        if k == 3000:
            a.reset(), b.reset()
    assert hits > 0  # the bias was found: the comparison saw both outcomes


def estimators(robot, path, **kw):
    fast = BoundsEstimator(robot, path, 200.0, 30.0, **kw)
    ref = BoundsEstimator(robot, path, 200.0, 30.0, **kw)
    ref._use_py()
    return fast, ref


@pytest.mark.slow
@compiled
@pytest.mark.parametrize(
    ("name", "weighted", "guard", "friction"),
    [
        ("panda", False, False, False),
        ("ur5", True, True, False),
        ("panda", [1, 0] * 3 + [1], False, False),
        ("ur5", False, False, True),
        ("panda", True, False, True),
    ],
)
def test_the_estimator_is_the_reference(name, weighted, guard, friction):
    """Random states along a spline: bounds, terms, joints and the command.

    With Coulomb friction, one joint the path does not move (no friction
    torque) and a third of the states at rest (the bounds' friction then
    differs from the command's).
    """
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    lo, hi = robot.position_lower, robot.position_upper
    mid, span = 0.5 * (lo + hi), 0.3 * (hi - lo)
    pts = mid + span * rng.uniform(-1.0, 1.0, (5, robot.n))
    if friction:
        robot.friction = np.linspace(0.2, 1.5, robot.n)
        pts[:, 2] = pts[0, 2]
    path = Spline(pts, x_final=1.0)
    if robot.n == 7:  # joint acceleration limits on some joints
        robot.acceleration_limit = np.where(np.arange(7) % 2 == 0, 10.0, np.inf)
    kw = {"inertia_weighted": weighted}
    if guard:
        kw |= {"guard": VelocityGuard(robot, path, grid=200), "period": T}
    fast, ref = estimators(robot, path, **kw)
    for _ in range(300):
        x = rng.uniform(-0.05, 1.05)
        xd = rng.uniform(0.0, 2.0) if not friction or rng.uniform() > 0.3 else 0.0
        q = path.evaluate(min(max(x, 0.0), 1.0))[0] + rng.normal(0.0, 0.01, robot.n)
        qd = rng.normal(0.0, 0.5, robot.n)
        a, b = fast.update(x, xd, q, qd), ref.update(x, xd, q, qd)
        acc = [a.acc_min, a.acc_max]
        close(acc, [b.acc_min, b.acc_max], scale=max(np.abs(acc).max(), 1.0))
        close(a.vel_max, b.vel_max)
        assert a.vel_min == b.vel_min == 0.0
        for attr in ("q_path", "dq_path", "ddq_path", "b2", "b2_ff", "v_path"):
            close(getattr(fast, attr), getattr(ref, attr))
        # b1 = H Gamma' sums in another order than NumPy's: an entry that
        # cancels carries the rounding of the largest.
        close(fast.b1, ref.b1, scale=np.abs(ref.b1).max())
        assert fast.torque_joint == ref.torque_joint
        assert fast.velocity_joint == ref.velocity_joint
        u = rng.uniform(-5.0, 5.0)
        ca, cb = fast.command(u), ref.command(u)
        for i in (0, 1, 3, 4):
            close(ca[i], cb[i])
        assert ca[2] == cb[2]
        fast.terms(x, xd, q, qd), ref.terms(x, xd, q, qd)
        close(fast.b2, ref.b2)


@compiled
def test_a_non_finite_torque_raises_as_the_reference():
    robot = load_robot("panda")
    path = Segment(np.zeros(7), np.full(7, 0.3))
    fast, ref = estimators(robot, path)
    q = np.zeros(7)
    for kbe in (fast, ref):
        kbe.update(0.1, 0.2, q, q)
        with pytest.raises(FloatingPointError):
            kbe.command(math.inf)


@compiled
def test_paths_evaluate_as_their_references():
    rng = np.random.default_rng(3)
    paths = [
        Spline(rng.normal(0.0, 1.0, (7, 3)), x_final=2.0),
        Spline(rng.normal(0.0, 1.0, (5, 6)), x_final=0.5, ends="not-a-knot"),
        Spline(rng.normal(0.0, 1.0, (2, 2)), x_final=1.5),
        Ellipse([0.4, 0.0], [-0.4, 0.0], [0.0, 0.8]),
    ]
    for path in paths:
        # Each derivative to 1e-12 of its size along the path (a natural
        # end's Gamma'' = 0 is a cancellation, its rounding of that size).
        sizes = [np.abs(d).max() for d in path.sample(np.linspace(0, path.x_final, 99))]
        for x in np.r_[rng.uniform(-0.5, path.x_final + 0.5, 500), 0.0, path.x_final]:
            out = zip(path.evaluate(x), path._py_evaluate(x), sizes, strict=True)
            for a, b, size in out:
                close(a, b, scale=size)


@compiled
def test_the_limit_monitor_trips_as_its_reference():
    robot = load_robot("ur5")
    path = Segment(np.zeros(6), np.full(6, 0.5))
    mon = LimitMonitor(robot, path, 0.05)
    rng = np.random.default_rng(5)
    tripped = 0
    for _ in range(2000):
        q = rng.uniform(mon.low - 0.1, mon.high + 0.1)
        v = rng.normal(0.0, 1.0, 6)
        assert mon.tripped(q, v) == mon._py_tripped(q, v)
        tripped += mon.tripped(q, v) >= 0
    assert 0 < tripped < 2000
    within = 0
    for _ in range(2000):  # FINISHED's test, against NumPy's
        a, b, tol = rng.normal(0, 1, 6), rng.normal(0, 1, 6), rng.uniform(0, 6, 6)
        if rng.random() < 0.05:
            a[rng.integers(6)] = math.nan
        for other in (b, None):
            d = np.abs(a - (0.0 if other is None else other))
            assert all_within(a, other, tol) == bool(np.all(d <= tol))
        within += all_within(a, b, tol)
    assert 0 < within < 2000


@compiled
def test_the_jerk_filters_local_bounds_are_the_reference_bit_for_bit():
    """On the Panda with its jerk and torque-rate limits, at random path
    positions (and beyond the ends) and states."""
    from trajscale.pathlimits import PathLimits, PyLocalBounds

    robot = load_robot("panda")  # with Franka's published third-order limits
    robot.acceleration_limit = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    robot.jerk_limit = np.array([7500.0, 3750, 5000, 6250, 7500, 10000, 10000])
    robot.torque_rate_limit = np.full(7, 1000.0)
    rng = np.random.default_rng(11)
    pts = 0.5 * (robot.position_lower + robot.position_upper) + 0.4 * rng.uniform(
        -1.0, 1.0, (4, robot.n)
    )
    limits = PathLimits(robot, Spline(pts), grid=300)
    checked = 0
    for x in np.r_[rng.uniform(-0.1, 1.1, 300), 0.0, 1.0]:
        a, b = limits.local(x), PyLocalBounds(limits, x)
        assert (a.velocity_bound, a.velocity_slope) == (
            b.velocity_bound,
            b.velocity_slope,
        ) or (math.isnan(a.velocity_bound) and math.isnan(b.velocity_bound))
        for _ in range(5):
            v, acc = rng.uniform(0.0, 2.0), rng.normal(0.0, 5.0)
            assert a.acceleration_bounds(v) == b.acceleration_bounds(v)
            assert a.jerk_bounds(v, acc) == b.jerk_bounds(v, acc)
            checked += math.isfinite(a.jerk_bounds(v, acc)[1])
    assert checked > 0


@compiled
def test_more_joints_than_the_kernels_stack_buffers():
    """Three Pandas joined (21 joints: the kernels' heap buffers): the screen
    bit for bit, the estimator to 1e-12, weighted per arm."""
    from trajscale.robot import combine_robots

    arm = load_robot("panda")
    robot = combine_robots([arm, arm, arm], ["a", "b", "c"])
    assert robot.n == 21
    rng = np.random.default_rng(21)
    tol = 10.0 * robot.velocity_limit * T + 0.05
    a, b = MeasurementScreen(robot, T, tol), PyMeasurementScreen(robot, T, tol)
    for q, v, k in readings(rng, robot.n, 400):
        assert a.screen(q, v, k) == b.screen(q, v, k)
        if a.q is not None:
            np.testing.assert_array_equal(a.q, b.q)
            np.testing.assert_array_equal(a.q_dot, b.q_dot)
        assert a.offset == b.offset and a.noise_q.mean == b.noise_q.mean
    r1, r2 = (
        TorqueResidual(robot.torque_limit, T),
        PyTorqueResidual(robot.torque_limit, T),
    )
    for _ in range(200):
        c, m = rng.normal(0, 1, 21), rng.normal(0, 5, 21)
        assert r1.update(c, m) == r2.update(c, m) and r1.value == r2.value
    mid = 0.5 * (robot.position_lower + robot.position_upper)
    pts = mid + 0.3 * rng.uniform(-1.0, 1.0, (4, 21))
    path = Spline(pts)
    fast, ref = estimators(robot, path, inertia_weighted=[True] * 7 + [False] * 14)
    for _ in range(50):
        x, xd = rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)
        q = path.evaluate(x)[0] + rng.normal(0.0, 0.01, 21)
        qd = rng.normal(0.0, 0.3, 21)
        ba, bb = fast.update(x, xd, q, qd), ref.update(x, xd, q, qd)
        acc = [ba.acc_min, ba.acc_max]
        close(acc, [bb.acc_min, bb.acc_max], scale=max(np.abs(acc).max(), 1.0))
        close(fast.b2, ref.b2)
        close(fast.command(0.3)[0], ref.command(0.3)[0])


def _replay(
    name: str, periods: int, faults: bool, mismatch=None, margin=None, dynamics=None
):
    """A closed-loop run's readings (with faults injected), and its scaler.

    ``mismatch``: a :class:`~trajscale.plant.PlantMismatch` the plant has
    and the scaler does not know; ``margin``: the scaler's; ``dynamics``:
    the config's ``robot.dynamics`` (known to the scaler and the plant).
    """
    import yaml

    from trajscale import OnlineScaler, Plant
    from trajscale._resources import configs_dir
    from trajscale.config import Config

    data = yaml.safe_load((configs_dir() / name).read_text())
    if dynamics is not None:
        data["robot"]["dynamics"] = dynamics
    cfg = Config.from_dict(data)
    sc = cfg.build()
    true = sc.robot if mismatch is None else mismatch.apply(sc.robot)

    def make(**kw):
        return OnlineScaler(
            sc.robot, sc.path, sc.time_law, **sc.gains, period=cfg.controller.period,
            guard=cfg.filter.guard_option, third_order=dict(cfg.filter.third_order),
            margin=margin, **kw,
        )  # fmt: skip

    scaler = make()
    plant = Plant(true, sc.path.evaluate(0.0)[0], noise=cfg.simulation.noise)
    rng = np.random.default_rng(len(name))
    readings = []
    for k in range(periods):
        q, v = plant.measure()
        if faults and k > 50:
            roll = rng.random()
            if roll < 0.02:
                q = q.copy()
                q[0] = math.nan
            elif roll < 0.03:
                q = q + 0.3  # a jump
            elif roll < 0.035:
                v = None  # garbage
            elif k == 400:
                plant.q = plant.q + 0.02  # a push
        readings.append((q, v))
        cmd = scaler.update(q, v)
        plant.advance(cmd.tau, cfg.controller.period, brake=False)
    return make, readings


_ARMATURE = {"armature": 0.1, "damping": 1.0}  # the third order's lead governor
_PAYLOAD = {"payload": {"mass": 1.0}}  # FINISHED set, then latched
_FRICTION = {"friction": 0.5}


@pytest.mark.slow
@compiled
@pytest.mark.parametrize(
    ("name", "faults", "mismatch", "margin", "dynamics"),
    [
        ("panda_spline.yaml", True, None, None, None),  # the estimates on (default)
        ("panda_spline.yaml", True, None, {"disturbance": 0.0}, None),  # off
        ("paper_xy.yaml", False, None, None, None),
        ("ur5_line.yaml", True, None, None, None),
        ("panda_franka.yaml", True, None, None, None),  # the third order, the stage
        ("panda_franka.yaml", False, None, {"disturbance": 0.0}, None),  # the stage
        # The arm lags without the estimate: the lead governor caps.
        ("panda_franka.yaml", False, _ARMATURE, {"disturbance": 0.0}, None),
        ("panda_line.yaml", False, _PAYLOAD, None, None),
        ("panda_line.yaml", False, _FRICTION, None, None),  # Coulomb, plant only
        # Coulomb friction the model knows: the start from rest adds it.
        ("panda_franka.yaml", False, None, None, {**_ARMATURE, **_FRICTION}),
    ],
)
def test_the_compiled_common_period_is_the_python_one_bit_for_bit(
    name, faults, mismatch, margin, dynamics
):
    """The same readings through OnlineScaler with its compiled common period
    and without it (``_fast = None``: the Python period with the same
    kernels): every command equal, field by field, and the end state. With
    the state and disturbance estimates and the torque-rate stage (on by
    default in the computed-torque form, and with a torque-rate limit) and
    without; with a plant the scaler does not know, the third order's lead
    governor caps the filter (and the period's velocity bound) and FINISHED
    latches; with Coulomb friction the model knows, the start from rest."""
    from trajscale.jerkfilter import JerkStatus
    from trajscale.plant import Payload, PlantMismatch

    if mismatch is not None and "payload" in mismatch:
        mismatch = PlantMismatch(payload=Payload(**mismatch["payload"]))
    elif mismatch is not None:
        mismatch = PlantMismatch(**mismatch)
    make, readings = _replay(name, 1500, faults, mismatch, margin, dynamics)
    # The start from rest compiled too: one clean reading before the kernel.
    kw = {} if dynamics is None else {"fault_limit": 1}
    fast, slow = make(**kw), make(**kw)
    assert fast._fast is not None
    slow._fast = None
    capped = starts = 0
    for i, (q, v) in enumerate(readings):
        a, b = fast.update(q, v), slow.update(q, v)
        starts += a.x_dot == 0.0 and a.x_ddot > 0.0  # the start from rest
        if fast.jerk_limits is not None:
            below = a.bounds.vel_max < fast.jerk_limits.local(a.x).velocity_bound
            assert below == bool(a.filter_status & int(JerkStatus.LEAD_CAPPED))
            capped += below
        for field in a.__dataclass_fields__:
            x, y = getattr(a, field), getattr(b, field)
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=f"{field} at {i}")
            else:
                assert x == y, (field, i, x, y)
    assert (fast.k, fast.filter.x, fast.filter.x_dot) == (
        slow.k,
        slow.filter.x,
        slow.filter.x_dot,
    )
    assert fast.residual.value == slow.residual.value
    if fast.estimates is not None:
        assert np.array_equal(fast.estimates.estimate, slow.estimates.estimate)
    if mismatch is not None and name == "panda_franka.yaml":
        # The governor capped the filter: the period's velocity bound fell
        # below the path's own (the same in both).
        assert capped, "the lead governor never capped the filter"
    if dynamics is not None:  # the period that adds the friction ran
        assert starts, "no period started from rest"
    if mismatch is not None and name == "panda_line.yaml" and mismatch.payload:
        assert fast._main.finished and slow._main.finished


@pytest.mark.slow
@compiled
def test_the_compiled_period_unpacks_as_python_does():
    """A path and a time-law of the user's returning lists, not tuples: the
    compiled period takes them as the Python one does ("a, b, c = ..."), in
    the third order (``time_law.evaluate``) and with the estimator's path."""
    from trajscale import OnlineScaler, Plant, load_config
    from trajscale._resources import configs_dir

    cfg = load_config(configs_dir() / "panda_franka.yaml")
    sc = cfg.build()

    class ListLaw(type(sc.time_law)):
        def evaluate(self, t):
            return list(super().evaluate(t))

    class ListPath(type(sc.path)):
        def evaluate(self, x):
            return list(super().evaluate(x))

    sc.time_law.__class__, sc.path.__class__ = ListLaw, ListPath
    options = {"period": 1e-3, "third_order": dict(cfg.filter.third_order)}
    fast = OnlineScaler(sc.robot, sc.path, sc.time_law, **sc.gains, **options)
    slow = OnlineScaler(sc.robot, sc.path, sc.time_law, **sc.gains, **options)
    slow._fast = None
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    for _ in range(300):
        q, v = plant.measure()
        a, b = fast.update(q, v), slow.update(q, v)
        assert a.status == b.status == 0
        np.testing.assert_array_equal(a.tau, b.tau)
        plant.advance(a.tau, 1e-3)
    assert fast.filter.x == slow.filter.x > 0.0


class _Noise:
    def __init__(self, mean):
        self.mean = mean


class _Screen:
    """A screen's position noise scale, as the estimates read it."""

    def __init__(self, mean):
        self.noise_q = _Noise(mean)


@compiled
@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_loop_estimates_are_the_reference_bit_for_bit(noise):
    """Random readings, inertias, torques and resets through LoopCore and
    PyLoopEstimates: every feedback state, compensation, estimate and gain
    equal (both sum the products in the same order and solve by the same
    Cholesky); a joint pushed beyond its hold velocity, and an inertia not
    positive definite, in both."""
    from trajscale.estimates import LoopEstimates, PyLoopEstimates

    n = 7
    rng = np.random.default_rng(20)
    v_hold = np.full(n, 2.0)
    pair = [
        c(n, T, 200.0, True, v_hold, refresh=7)
        for c in (LoopEstimates, PyLoopEstimates)
    ]
    a = rng.normal(size=(n, n))
    h0 = a @ a.T + n * np.eye(n)
    held = 0
    for k in range(600):
        q = rng.normal(size=n) + noise * rng.uniform(-1, 1, n)
        v = 1.5 * rng.normal(size=n) + 10 * noise * rng.uniform(-1, 1, n)
        if k % 13 == 5:
            v[k % n] = 2.5  # beyond v_hold
        screen = _Screen(list(np.abs(rng.normal(size=n)) * noise))
        h = h0 + 0.1 * np.diag(rng.uniform(size=n))
        if k == 300:
            h = -h  # not positive definite: the prediction without H^-1
        v_path = rng.normal(size=n)
        dq, ddq, tau = rng.normal(size=(3, n))
        outs = []
        for est in pair:
            qf, vf = est.feedback(q, v, screen)
            comp = est.disturbance(h, v_path, vf)
            est.predict(dq, ddq, 0.7, -1.3, tau, 0.5 * tau, comp, h)
            outs.append((qf, vf, comp, est.estimate, est.alpha, est.beta))
        for x, y in zip(outs[0], outs[1], strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y)), k
        held += int(np.any(np.abs(vf) >= v_hold))
        if k % 151 == 150:
            for est in pair:
                est.reset()
    assert held > 20
    assert noise == 0.0 or min(pair[1].alpha) < 1.0  # the noise filtered


@compiled
def test_command_stage_is_the_reference_bit_for_bit():
    from trajscale.command import CommandStage, PyCommandStage

    rng = np.random.default_rng(21)
    limit, rate = np.array([87.0, 87.0, 12.0]), np.array([1000.0, 1000.0, 500.0])
    pair = [c(limit, rate, T) for c in (CommandStage, PyCommandStage)]
    hits = 0
    for k in range(1000):
        tau = np.clip(rng.normal(0.0, 3.0, 3), -limit, limit)
        if k == 500:
            for st in pair:
                st.reset(np.zeros(3))
        outs = [st.apply(tau) for st in pair]
        assert np.array_equal(outs[0][0], outs[1][0]) and outs[0][1] == outs[1][1]
        hits += outs[0][1]
    assert hits > 100


@compiled
@pytest.mark.parametrize("name", ["panda_spline.yaml", "panda_franka.yaml"])
def test_the_compiled_period_writes_into_no_python_object(name):
    """``FollowCore.run`` returns what it computed: the scaler's kept bounds
    and the leg's ``jerk`` and ``finished`` are as they were after it (the
    filter alone moved, by its own ``step``), and ``_apply_follow`` then
    keeps the Command's bounds, as the Python period does."""
    from trajscale import OnlineScaler, Plant, load_config
    from trajscale._resources import configs_dir

    cfg = load_config(configs_dir() / name)
    sc = cfg.build()
    scaler = OnlineScaler(
        sc.robot, sc.path, sc.time_law, **sc.gains, period=cfg.controller.period,
        guard=cfg.filter.guard_option, third_order=dict(cfg.filter.third_order),
    )  # fmt: skip
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    for _ in range(60):  # past the start check: the common case runs
        q, v = plant.measure()
        plant.advance(scaler.update(q, v).tau, cfg.controller.period, brake=False)
    leg = scaler._main
    leg.jerk, leg.finished = 123.0, False
    before = scaler._bounds
    x0 = scaler.filter.x
    q, v = plant.measure()
    out = scaler._fast.run(q, v, scaler.k, leg.t_origin, leg.x_end, leg.finished)
    assert type(out) is not tuple, "the common case did not run"
    assert scaler._bounds is before and leg.jerk == 123.0 and leg.finished is False
    assert scaler.filter.x > x0  # stepped through its API
    scaler._apply_follow(leg, out)
    assert scaler._bounds is out.bounds
    assert leg.jerk == (123.0 if scaler.jerk_limits is None else out.x_dddot)


@compiled
def test_the_compiled_period_setup_names_what_is_wrong():
    """``FollowCore`` takes one :class:`~trajscale.follow.FollowSetup`; a
    missing field or a part that is not a compiled core is a clear error
    naming the field, raised at setup (never in a period)."""
    import dataclasses

    from trajscale import OnlineScaler, load_config
    from trajscale._resources import configs_dir
    from trajscale.command import Command
    from trajscale.follow import FollowSetup

    cfg = load_config(configs_dir() / "panda_spline.yaml")
    sc = cfg.build()
    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, **sc.gains, period=1e-3)
    m = scaler._main
    setup = FollowSetup(
        screen=scaler.screen, estimator=scaler.estimator, residual=scaler.residual,
        filter=scaler.filter, time_law=sc.time_law, command=Command,
        jerk_limits=None, loop=scaler.estimates, stage=None, period=1e-3,
        duration=sc.time_law.duration, x_final=sc.path.x_final,
        position_low=scaler.limits.low, position_high=scaler.limits.high,
        start_tolerance=scaler.start_tolerance, v_floor=np.ones(sc.robot.n),
        lead=m.lead, lead_time=m.lead_time, infeasible_status=1,
    )  # fmt: skip
    _period.FollowCore(setup)  # accepted
    with pytest.raises(TypeError, match="no field 'screen'"):
        _period.FollowCore(object())
    with pytest.raises(TypeError, match=r"FollowSetup\.estimator: expected a compiled"):
        _period.FollowCore(dataclasses.replace(setup, estimator=scaler.screen))
    with pytest.raises(ValueError, match="start_tolerance: expected 7 numbers"):
        _period.FollowCore(dataclasses.replace(setup, start_tolerance=[0.1, 0.2]))
    with pytest.raises(TypeError, match=r"FollowSetup\.command: expected a callable"):
        _period.FollowCore(dataclasses.replace(setup, command=1.0))
    with pytest.raises(RuntimeError, match="not set up"):
        _period.FollowCore.__new__(_period.FollowCore).run(0, 0, 0, 0.0, 0.0, False)
