"""Unit tests: the compiled plant integrators against the pure-Python ones.

``Plant`` runs its Dormand-Prince steps and its fixed-step RK4 in the C
kernel ``trajscale._plant`` where it is built
(``trajscale.plant.IMPLEMENTATION == "C"``), around the same
``pinocchio.aba`` calls as the Python reference in ``trajscale/plant.py``.
Both are driven here with the same random states and torques on arms of
7, 6 and 2 joints, clear of the velocity limits and pushed into them (the
saturation's holds and clips acting): states agree to 1e-12 relative,
and the step counts and the periods left to the RK4 exactly. A subprocess
checks the pure-Python fallback (``TRAJSCALE_PURE_PYTHON=1``).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import trajscale.plant as plant_module
from trajscale import Plant, load_robot
from trajscale.filter import PURE_PYTHON_ENV

PURE = os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0")
ROBOTS = ("panda", "ur5", "double_pendulum")


def test_the_kernel_is_built_unless_disabled():
    plant = Plant(load_robot("panda"), np.zeros(7))
    if PURE:
        assert plant_module.IMPLEMENTATION == "Python" and plant._kernel is None
    else:
        assert plant_module.IMPLEMENTATION == "C"
        assert type(plant._kernel).__module__ == "trajscale._plant"
        assert plant._step._kernel is plant._kernel


def pair(monkeypatch, robot, integrator="adaptive"):
    """The same plant twice: the compiled integrators (where built), the
    Python ones."""
    fast = Plant(robot, pin.neutral(robot.model), integrator=integrator)
    with monkeypatch.context() as m:
        m.setattr(plant_module, "_plant", None)
        slow = Plant(robot, pin.neutral(robot.model), integrator=integrator)
    assert slow._kernel is None
    return fast, slow


def close(a, b):
    """Equal to 1e-12 relative to the vector's magnitude (at least 1)."""
    scale = max(1.0, float(np.abs(b).max()))
    return float(np.abs(a - b).max()) <= 1e-12 * scale


def random_period(rng, robot, at_limit: bool):
    """A state and a held torque: random, or some joints at their velocity
    limit and pushed outward by a large torque."""
    n, vmax, tmax = robot.n, robot.velocity_limit, robot.torque_limit
    q = pin.neutral(robot.model) + rng.uniform(-1.0, 1.0, n)
    v = rng.uniform(-0.5, 0.5, n) * vmax
    g = pin.rnea(robot.model, robot.model.createData(), q, np.zeros(n), np.zeros(n))
    tau = g + rng.uniform(-0.3, 0.3, n) * tmax
    if at_limit:
        pinned = rng.random(n) < 0.5
        sign = np.where(rng.random(n) < 0.5, 1.0, -1.0)
        v = np.where(pinned, sign * vmax, v)
        tau = np.where(pinned, g + sign * tmax, tau)
    return q, v, np.clip(tau, -tmax, tmax)


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["adaptive", "rk4"])
@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_and_python_periods_agree(monkeypatch, name, integrator):
    robot = load_robot(name)
    fast, slow = pair(monkeypatch, robot, integrator)
    rng = np.random.default_rng(11)
    saturated = 0
    for k in range(60):
        q, v, tau = random_period(rng, robot, at_limit=k % 3 == 2)
        for p in (fast, slow):
            p.q, p.q_dot = q.copy(), v.copy()
            p.advance(tau, 1e-3)
        assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot), k
        if integrator == "rk4":  # the RK4 bit for bit, as the docs say
            np.testing.assert_array_equal(fast.q, slow.q, strict=True)
            np.testing.assert_array_equal(fast.q_dot, slow.q_dot, strict=True)
        saturated += int(np.any(np.abs(slow.q_dot) == robot.velocity_limit))
        assert fast.rk4_periods == slow.rk4_periods
        if integrator == "adaptive":
            assert fast._step.sub == slow._step.sub
    assert saturated >= 5  # the saturation acted: clips at the limit
    if integrator == "adaptive":
        # Periods near the limits go to the RK4, the others do not.
        assert 5 <= fast.rk4_periods < 60


@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_and_python_runs_agree_step_counts_included(monkeypatch, name):
    """A run of 150 periods from one state, the torque changing each period
    (the step count per period carried from one to the next): the same
    states, the same step counts, the same periods left to the RK4."""
    robot = load_robot(name)
    fast, slow = pair(monkeypatch, robot)
    rng = np.random.default_rng(5)
    q0, v0, _ = random_period(rng, robot, at_limit=False)
    n, counts = robot.n, set()
    for p in (fast, slow):
        p.q, p.q_dot = q0.copy(), v0.copy()
    data = robot.model.createData()
    for _ in range(150):
        # A stiff PD about q0 plus gravity, with a random kick: step counts
        # of more than one where the kick is large.
        g = pin.rnea(robot.model, data, slow.q, np.zeros(n), np.zeros(n))
        kick = rng.uniform(-0.4, 0.4, n) * robot.torque_limit
        tau = g + 400.0 * (q0 - slow.q) - 40.0 * slow.q_dot + kick
        tau = np.clip(tau, -robot.torque_limit, robot.torque_limit)
        fast.advance(tau, 1e-3)
        slow.advance(tau, 1e-3)
        assert fast._step.sub == slow._step.sub
        counts.add(slow._step.sub)
    assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot)
    assert fast.rk4_periods == slow.rk4_periods
    assert len(counts) >= 2  # the step count moved within the run


def test_the_step_count_is_found_again_after_a_hard_period():
    """A period of violent dynamics asks for many steps; the calm periods
    after it go back to one step, and every result is the one-period
    Dormand-Prince solution to within its tolerance (against SciPy)."""
    from scipy.integrate import solve_ivp

    robot = load_robot("panda")
    model, data = robot.model, robot.model.createData()
    q0 = np.array([0.1, -0.5, 0.2, -2.0, 0.1, 1.5, 0.7])
    g = pin.rnea(model, data, q0, np.zeros(7), np.zeros(7))
    plant = Plant(robot, q0, velocity_saturation=False)
    seen = []
    for k in range(12):
        tau = g + (robot.torque_limit * 0.9 * (-1) ** k if k < 3 else 0.0)
        q, v = plant.q.copy(), plant.q_dot.copy()
        plant.advance(tau, 1e-3)
        seen.append(plant._step.sub)

        def rhs(_, s, tau=tau):
            return np.r_[
                s[7:], pin.aba(model, data, s[:7], s[7:], tau - robot.damping * s[7:])
            ]

        ref = solve_ivp(rhs, (0, 1e-3), np.r_[q, v], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(plant.q, ref.y[:7, -1], atol=1e-10)
        np.testing.assert_allclose(plant.q_dot, ref.y[7:, -1], atol=1e-9)
    assert max(seen[:3]) > 1 and seen[-1] == 1
    assert plant.rk4_periods == 0


@pytest.mark.slow
def test_the_pure_python_fallback_runs_on_its_own():
    """With the environment variable set the kernel is not imported, and a
    period gives the same numbers."""
    code = (
        "import numpy as np, sys, trajscale.plant as p\n"
        "from trajscale import load_robot\n"
        "assert p.IMPLEMENTATION == 'Python'\n"
        "assert 'trajscale._plant' not in sys.modules\n"
        "r = load_robot('ur5')\n"
        "pl = p.Plant(r, np.full(6, 0.3), np.full(6, 0.2))\n"
        "pl.advance(np.array([5.0, -60.0, -20.0, 1.0, 1.0, 0.5]), 1e-3)\n"
        "print(' '.join(repr(float(x)) for x in np.r_[pl.q, pl.q_dot]))\n"
    )
    env = dict(os.environ, **{PURE_PYTHON_ENV: "1"})
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    theirs = np.array([float(x) for x in out.stdout.split()])
    plant = Plant(load_robot("ur5"), np.full(6, 0.3), np.full(6, 0.2))
    plant.advance(np.array([5.0, -60.0, -20.0, 1.0, 1.0, 0.5]), 1e-3)
    assert close(np.r_[plant.q, plant.q_dot], theirs)


def coupled_prismatic():
    """Two prismatic joints whose axes are not orthogonal, the second out
    of the horizontal plane, with friction: a mass matrix, a friction map
    and a gravity term that couple the joints (the XY robot's are
    diagonal)."""
    xy = load_robot("prismatic_xy")
    model = pin.Model()
    box = pin.Inertia.FromBox
    j1 = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "a")
    model.appendBodyToJoint(j1, box(5.0, 0.2, 0.2, 0.2), pin.SE3.Identity())
    axis = np.array([0.6, 0.48, 0.64])
    j2 = model.addJoint(
        j1, pin.JointModelPrismaticUnaligned(axis), pin.SE3.Identity(), "b"
    )
    model.appendBodyToJoint(j2, box(2.0, 0.1, 0.1, 0.1), pin.SE3.Identity())
    damping = np.array([2.0, 3.0])
    model.damping = damping
    return dataclasses.replace(xy, model=model, damping=damping)


@pytest.mark.parametrize("name", ["prismatic_xy", "coupled"])
def test_compiled_and_python_exact_periods_agree(monkeypatch, name):
    """The exact period of constant-inertia robots, compiled and in Python,
    from the same states: pushed into the velocity limits, held there,
    pulled back, then random forces and random states at the limits. The
    states agree to 1e-12 relative, and the periods left to the RK4 are
    the same ones; the saturation's holds, clips and releases all act."""
    robot = coupled_prismatic() if name == "coupled" else load_robot(name)
    fast, slow = pair(monkeypatch, robot)
    assert type(slow._step).__name__ == "_ExactStep" and slow._step._core is None
    assert PURE or fast._step._core is not None
    vmax, tmax = robot.velocity_limit, robot.torque_limit
    data = robot.model.createData()
    rng = np.random.default_rng(7)
    at_limit = released = 0
    for k in range(900):
        if k < 400:
            tau = np.array([1.0, 1.0 if k % 200 < 150 else -1.0]) * tmax
        else:
            tau = rng.uniform(-1.0, 1.0, 2) * tmax
        if k >= 600 and k % 4 == 0:  # a random state, some joints at a limit
            slow.q = rng.uniform(-0.5, 0.5, 2)
            pick = rng.random(2) < 0.6
            slow.q_dot = np.where(pick, rng.choice([-1.0, 1.0], 2) * vmax, 0.3 * vmax)
            if k % 8 == 0:  # about balanced: holds that change within a step
                zero = np.zeros(2)
                g = pin.rnea(robot.model, data, slow.q, zero, zero)
                mass = pin.crba(robot.model, data, slow.q)
                mass = np.triu(mass) + np.triu(mass, 1).T
                # Barely pushed at the limits, pulled hard elsewhere.
                tiny = rng.uniform(-1.0, 1.0, 2) * 10.0 ** rng.uniform(-7.0, -3.0)
                eps = np.where(pick, tiny, rng.uniform(-5.0, 5.0, 2))
                tau = g + robot.damping * slow.q_dot + mass @ eps
        held = np.abs(slow.q_dot) >= vmax
        fast.q, fast.q_dot = slow.q.copy(), slow.q_dot.copy()
        fast.advance(tau, 1e-3)
        slow.advance(tau, 1e-3)
        assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot), k
        assert fast.rk4_periods == slow.rk4_periods, k
        at_limit += int(np.any(np.abs(slow.q_dot) == vmax))
        released += int(np.any(held & (np.abs(slow.q_dot) < vmax)))
    assert at_limit > 100 and released > 10
    # Holds that change sign within a step leave the period to the RK4
    # (the XY robot's joints are not coupled: there they never do).
    assert (slow.rk4_periods > 0) == (name == "coupled")


def test_compiled_and_python_exact_periods_agree_without_saturation(monkeypatch):
    robot = coupled_prismatic()
    fast = Plant(robot, np.zeros(2), velocity_saturation=False)
    with monkeypatch.context() as m:
        m.setattr(plant_module, "_plant", None)
        slow = Plant(robot, np.zeros(2), velocity_saturation=False)
    rng = np.random.default_rng(2)
    for _ in range(200):
        tau = rng.uniform(-1.0, 1.0, 2) * robot.torque_limit
        fast.advance(tau, 1e-3)
        slow.advance(tau, 1e-3)
    assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot)
    # Past the limits: nothing held or clipped.
    assert np.any(np.abs(slow.q_dot) > robot.velocity_limit)
    assert fast.rk4_periods == slow.rk4_periods == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two_pandas", "paper_xy"])
def test_compiled_and_python_tool_errors_agree(monkeypatch, name):
    """The tool error's forward-kinematics loop (``scaling._tool_error``),
    looped in C and in Python over the same random postures: the same
    number, bit for bit (the same Pinocchio calls)."""
    import trajscale.scaling as scaling
    from trajscale import load_config
    from trajscale._resources import configs_dir

    robot = load_config(configs_dir() / f"{name}.yaml").build().robot
    rng = np.random.default_rng(4)
    q_d = pin.neutral(robot.model) + rng.uniform(-0.5, 0.5, (300, robot.n))
    q = q_d + rng.uniform(-1e-3, 1e-3, q_d.shape)
    fast = scaling._tool_error(robot, q_d, q)
    with monkeypatch.context() as m:
        m.setattr(scaling, "_plant", None)
        slow = scaling._tool_error(robot, q_d, q)
    assert fast == slow > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_xy", "panda_spline"])
def test_compiled_and_python_recordings_agree(monkeypatch, name):
    """``simulate``'s series recorded by the compiled recorder and by the
    Python: every series equal, bit for bit."""
    import trajscale.scaling as scaling
    from trajscale import load_config
    from trajscale._resources import configs_dir

    cfg = load_config(configs_dir() / f"{name}.yaml")
    sc = cfg.build()
    fast = scaling.run_config(cfg, sc, duration=0.3, noise=True)
    with monkeypatch.context() as m:
        m.setattr(scaling, "_plant", None)
        slow = scaling.run_config(cfg, sc, duration=0.3, noise=True)
    a, b = fast.series(), slow.series()
    assert a.keys() == b.keys() and len(a) == 20
    for key in a:
        assert a[key].dtype == b[key].dtype, key
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert np.ptp(a["x"]) > 0.0 and np.ptp(a["q_meas"]) > 0.0


@pytest.mark.parametrize("name", ("panda", "ur5"))
def test_compiled_and_python_agree_on_periods_near_the_limits(monkeypatch, name):
    """Periods starting just inside a velocity limit, where the bound from
    the step's ends fails and the dense output at the RK4's grid points
    decides: the same states, the same periods left to the RK4, and both
    decisions taken."""
    robot = load_robot(name)
    fast, slow = pair(monkeypatch, robot)
    rng = np.random.default_rng(13)
    n, vmax = robot.n, robot.velocity_limit
    decided = []
    grid_clear = plant_module._DormandPrince._grid_clear

    def spy(self, *args):
        decided.append(grid_clear(self, *args))
        return decided[-1]

    monkeypatch.setattr(plant_module._DormandPrince, "_grid_clear", spy)
    for k in range(40):
        q, v, tau = random_period(rng, robot, at_limit=False)
        j = rng.integers(n)
        v[j] = np.sign(v[j]) * vmax[j] * (1.0 - 10.0 ** rng.uniform(-7, -1.5))
        for p in (fast, slow):
            p.q, p.q_dot = q.copy(), v.copy()
            p.advance(tau, 1e-3)
        assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot), k
        assert fast.rk4_periods == slow.rk4_periods, k
    assert True in decided and False in decided


@pytest.mark.parametrize("integrator", ["adaptive", "rk4"])
@pytest.mark.parametrize("name", ["prismatic_xy", "ur5"])
def test_compiled_and_python_agree_with_coulomb_friction(monkeypatch, name, integrator):
    """The regularised Coulomb friction: the same periods, from states near
    rest (the friction's steep part) and sliding; a robot of constant
    inertia then runs the general integrator, not the exact step."""
    robot = load_robot(name)
    robot.friction = np.linspace(0.5, 2.0, robot.n)
    fast, slow = pair(monkeypatch, robot, integrator)
    if integrator == "adaptive":
        assert type(slow._step) is plant_module._DormandPrince
    rng = np.random.default_rng(3)
    for k in range(30):
        q, v, tau = random_period(rng, robot, at_limit=False)
        if k % 2:
            v = rng.uniform(-3.0, 3.0, robot.n) * plant_module.COULOMB_VELOCITY
        for p in (fast, slow):
            p.q, p.q_dot = q.copy(), v.copy()
            p.advance(tau, 1e-3)
        assert close(fast.q, slow.q) and close(fast.q_dot, slow.q_dot), k
        if integrator == "adaptive":
            assert fast._step.sub == slow._step.sub
