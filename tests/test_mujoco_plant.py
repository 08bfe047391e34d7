"""MuJoCo as the simulated robot (trajscale.mujoco_plant).

Unit tests: MuJoCo's mass matrix and bias forces against Pinocchio's CRBA and
RNEA at random postures (nominal, locked joints, and with a mismatch against
``PlantMismatch.apply``), the Coulomb friction, the brakes and the noise as the
built-in plant's, the errors. Integration tests (marked): short closed loops
whose MuJoCo arm agrees with the built-in plant's to 1e-9 rad, nominal and
mismatched, and the config and command-line route.
"""

from __future__ import annotations

import builtins
import dataclasses
import functools
import sys

import numpy as np
import pinocchio as pin
import pytest
import yaml

from trajscale import PlantMismatch, load_robot
from trajscale._resources import configs_dir
from trajscale.cli import main
from trajscale.config import load_config
from trajscale.exceptions import ConfigError, RobotModelError, TrajscaleError
from trajscale.plant import MeasurementNoise, Payload, Plant
from trajscale.scaling import run_config

mujoco = pytest.importorskip("mujoco")

from trajscale.mujoco_plant import (  # noqa: E402
    MujocoPlant,
    import_mujoco,
    mujoco_model,
)

ROBOTS = ["panda", "ur5", "prismatic_xy"]
MISMATCH = PlantMismatch(
    payload=Payload(
        1.0, com=(0.01, -0.02, 0.03), inertia=(0.01, 0.02, 0.015, 0.001, 0.0, 0.002)
    ),
    armature=0.1,
    damping=1.0,
    friction=0.5,
)


def _dynamics(model, qadr, vadr, q, v):
    """MuJoCo's ``M(q)`` and bias ``C(q, v) v + g(q)``, in the robot's order."""
    data = mujoco.MjData(model)
    data.qpos[qadr], data.qvel[vadr] = q, v
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    return mass[np.ix_(vadr, vadr)], data.qfrc_bias[vadr].copy()


def _pinocchio(robot, q, v):
    data = robot.new_data()
    h = pin.crba(robot.model, data, q)
    return np.triu(h) + np.triu(h, 1).T, pin.rnea(robot.model, data, q, v, 0 * v)


def _postures(robot, count=5, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.position_lower, -2.5)
    hi = np.minimum(robot.position_upper, 2.5)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-2.0, 2.0, robot.n)


def _agree(robot, model, qadr, vadr, tol=1e-12):
    for q, v in _postures(robot):
        m_mj, b_mj = _dynamics(model, qadr, vadr, q, v)
        m_pin, b_pin = _pinocchio(robot, q, v)
        assert np.abs(m_mj - m_pin).max() <= tol * np.abs(m_pin).max()
        assert np.abs(b_mj - b_pin).max() <= tol * max(1.0, np.abs(b_pin).max())


@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_and_bias_match_pinocchio(name):
    robot = load_robot(name)
    model, qadr, vadr = mujoco_model(robot)
    assert sorted(qadr) == list(range(robot.n)) == sorted(vadr)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(model.opt.gravity, robot.model.gravity.linear)
    _agree(robot, model, qadr, vadr)


@pytest.mark.parametrize(
    "name, locks",
    [
        ("panda", {"panda_finger_joint1": 0.03, "panda_joint7": 0.6}),
        ("ur5", {"wrist_3_joint": 0.7, "elbow_joint": -0.5}),
    ],
)
def test_locked_joints_are_welded_where_pinocchio_locks_them(name, locks):
    robot = load_robot(name, locked_joints=locks)
    model, qadr, vadr = mujoco_model(robot)
    assert model.nv == robot.n
    _agree(robot, model, qadr, vadr)


@pytest.mark.parametrize("name", ROBOTS)
def test_mismatch_applies_to_mujoco_as_to_pinocchio(name):
    robot = load_robot(name)
    before = [robot.model.inertias[j].mass for j in range(robot.model.njoints)]
    scale = np.linspace(0.8, 1.3, robot.n)
    mismatch = dataclasses.replace(MISMATCH, mass_scale=tuple(scale))
    model, qadr, vadr = mujoco_model(robot, mismatch)
    true = mismatch.apply(robot)
    _agree(true, model, qadr, vadr)
    np.testing.assert_array_equal(model.dof_armature[vadr], 0.1)
    np.testing.assert_array_equal(model.dof_damping[vadr], 1.0)
    np.testing.assert_array_equal(model.dof_frictionloss[vadr], 0.5)
    # The scaler's model is untouched.
    after = [robot.model.inertias[j].mass for j in range(robot.model.njoints)]
    assert after == before
    assert not robot.armature.any() and not robot.friction.any()
    nominal, _, _ = mujoco_model(robot)
    assert not np.allclose(nominal.body_mass.sum(), model.body_mass.sum())


def test_payload_on_a_named_frame():
    robot = load_robot("panda")
    mismatch = PlantMismatch(
        payload=Payload(2.0, com=(0.05, 0, 0), frame="panda_link5")
    )
    model, qadr, vadr = mujoco_model(robot, mismatch)
    _agree(mismatch.apply(robot), model, qadr, vadr)


def test_an_mjcf_robot(tmp_path):
    """The Panda in MJCF (MuJoCo's own export), read by Pinocchio as well.

    The export rounds to 6 digits: the robot's model is Pinocchio's reading
    of the same file, its fingers locked at 2 cm.
    """
    from trajscale import mujoco_plant

    urdf_robot = load_robot("panda")
    spec = mujoco_plant._read_spec(mujoco, urdf_robot)
    mujoco_plant._strip(mujoco, spec)
    spec.compile()
    xml = tmp_path / "panda.xml"
    xml.write_text(spec.to_xml())
    full = pin.buildModelFromMJCF(str(xml))
    locks = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    q_ref = pin.neutral(full)
    for name, value in locks.items():
        q_ref[full.joints[full.getJointId(name)].idx_q] = value
    ids = [full.getJointId(name) for name in locks]
    model = pin.buildReducedModel(full, ids, q_ref)
    model.damping[:] = urdf_robot.damping
    robot = dataclasses.replace(
        urdf_robot, model=model, urdf_path=xml, locked_joints=locks
    )
    _agree(robot, *mujoco_model(robot))
    heavy = PlantMismatch(mass_scale=1.3, payload=Payload(1.0))
    _agree(heavy.apply(robot), *mujoco_model(robot, heavy))


def test_coulomb_friction_holds_below_and_slides_above():
    """The paper's XY robot (horizontal: no gravity work), 0.5 N of friction."""
    robot = load_robot("prismatic_xy")
    plant = MujocoPlant(robot, np.zeros(2), mismatch=PlantMismatch(friction=0.5))
    mass, c = 23.90 + 3.88, 1.5e-3  # [kg] moved by joint x, [N s/m]
    for force in (0.3, 1.0):
        plant.q, plant.q_dot = np.zeros(2), np.zeros(2)
        for _ in range(1000):
            plant.advance(np.array([force, 0.0]), 1e-3)
        # After 1 s: held (creep below 1e-8 m/s), or accelerated by the
        # force less the friction, against the viscous friction c.
        speed = max(0.0, force - 0.5) / c * (1.0 - np.exp(-c * 1.0 / mass))
        assert abs(plant.q_dot[0] - speed) < 1e-8 + 1e-6 * speed
        assert abs(plant.q_dot[1]) < 1e-12
    assert plant.t == pytest.approx(2.0)


def test_brakes_and_noise_are_the_builtin_plants():
    robot = load_robot("ur5")
    q0, v0 = np.array([0.1, -1.2, 1.4, -0.5, 0.3, 0.2]), np.linspace(-1, 1, 6)
    noise = MeasurementNoise(q=1e-3, q_dot=1e-2, seed=5, distribution="gaussian")
    ours = MujocoPlant(robot, q0, v0, noise=noise)
    theirs = Plant(robot, q0, v0, noise=noise)
    for _ in range(3):
        for a, b in zip(ours.measure(), theirs.measure(), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)  # same draws
        ours.advance(np.zeros(6), 1e-3, brake=True)
        theirs.advance(np.zeros(6), 1e-3, brake=True)
        np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-14)
        np.testing.assert_allclose(ours.q_dot, theirs.q_dot, rtol=0, atol=1e-12)
    assert np.abs(ours.q_dot).max() < np.abs(v0).max()
    # The state written back is the one MuJoCo integrates from.
    ours.advance(np.zeros(6), 1e-3)
    theirs.advance(np.zeros(6), 1e-3)
    np.testing.assert_allclose(ours.q, theirs.q, rtol=0, atol=1e-12)


def test_a_non_finite_state_is_not_reset(tmp_path, monkeypatch):
    """MuJoCo's automatic reset to the zero posture is off: NaN stays NaN."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT
    robot = load_robot("ur5")
    plant = MujocoPlant(robot, np.full(6, 0.3))
    plant.advance(np.full(6, np.nan), 1e-3)
    assert np.isnan(plant.q).all() and np.isnan(plant.q_dot).all()


@functools.lru_cache
def _loaded(name):
    """A catalogue config and what it builds (the simulation plays no part)."""
    cfg = load_config(configs_dir() / f"{name}.yaml")
    return cfg, cfg.build()


def _run(name, duration, **simulation):
    cfg, scenario = _loaded(name)
    sim = cfg.simulation.model_copy(update=simulation)
    cfg = cfg.model_copy(update={"simulation": sim})
    return run_config(cfg, scenario, duration=duration)


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("name", ["panda_line", "ur5_line"])
@pytest.mark.parametrize(
    "mismatch",
    [
        None,
        PlantMismatch(armature=0.1, damping=1.0),
        PlantMismatch(payload=Payload(1.0)),
    ],
    ids=["nominal", "armature_damping", "payload"],
)
def test_closed_loop_agrees_with_the_builtin_plant(name, mismatch):
    """0.3 s: the fast part of the motion, the scaling active."""
    runs = {
        (engine, integrator): _run(
            name,
            0.3,
            engine=engine,
            integrator=integrator,
            velocity_saturation=False,
            plant=mismatch,
        )
        for engine, integrator in (
            ("mujoco", "rk4"),
            ("builtin", "rk4"),
            ("builtin", "adaptive"),
        )
    }
    ours = runs["mujoco", "rk4"]
    assert np.abs(ours.q - runs["builtin", "rk4"].q).max() < 1e-12
    assert np.abs(ours.q - runs["builtin", "adaptive"].q).max() < 1e-9
    assert np.abs(ours.q_dot).max() > 0.5  # it moved
    if mismatch is not None:  # the true arm's error, unknown to the scaler
        # (the disturbance estimate takes most of it up: 7.6 times the
        # nominal error left on ur5_line with the payload)
        nominal = _run(name, 0.3, engine="mujoco")
        assert ours.metrics["e_max"] > 3 * nominal.metrics["e_max"]
        assert np.abs(ours.q - nominal.q).max() > 1e-6


def test_missing_mujoco_names_the_extra(monkeypatch):
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco":
            raise ImportError("No module named 'mujoco'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "mujoco")
    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(TrajscaleError, match=r"trajscale\[mujoco\]") as info:
        import_mujoco()
    assert info.value.key == "simulation.engine"
    robot = load_robot("prismatic_xy")
    with pytest.raises(TrajscaleError, match=r'pip install "trajscale\[mujoco\]"'):
        MujocoPlant(robot, np.zeros(2))


@pytest.mark.slow
def test_joined_robots_are_refused(tmp_path):
    cfg = load_config(configs_dir() / "two_pandas.yaml")
    robot = cfg.build().robot
    with pytest.raises(RobotModelError, match="no file of its own") as info:
        MujocoPlant(robot, np.zeros(robot.n))
    assert info.value.key == "simulation.engine"
    data = yaml.safe_load((configs_dir() / "two_pandas.yaml").read_text())
    data.setdefault("simulation", {})["engine"] = "mujoco"
    f = tmp_path / "two.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="joined under 'robots:'") as info:
        load_config(f)
    assert info.value.key == "simulation.engine"


def _yaml_with(tmp_path, simulation):
    data = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    data["simulation"].update(simulation)
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def test_config_engine_field(tmp_path):
    assert load_config(configs_dir() / "paper_xy.yaml").simulation.engine == "builtin"
    cfg = load_config(_yaml_with(tmp_path, {"engine": "mujoco"}))
    assert cfg.simulation.engine == "mujoco"
    with pytest.raises(ConfigError, match="unknown engine 'bullet'") as info:
        load_config(_yaml_with(tmp_path, {"engine": "bullet"}))
    assert info.value.key == "simulation.engine"
    with pytest.raises(ConfigError, match="no velocity saturation") as info:
        load_config(
            _yaml_with(tmp_path, {"engine": "mujoco", "velocity_saturation": True})
        )
    assert info.value.key == "simulation.velocity_saturation"
    off = {"engine": "mujoco", "velocity_saturation": False}
    assert not load_config(_yaml_with(tmp_path, off)).simulation.velocity_saturation


@pytest.mark.integration
def test_trajscale_run_with_mujoco(tmp_path, capsys):
    """The paper's robot for 1 s, through the command line, both engines."""
    metrics = {}
    for engine in ("mujoco", "builtin"):
        f = _yaml_with(
            tmp_path,
            {"engine": engine, "duration": 1.0, "velocity_saturation": False},
        )
        js = tmp_path / f"{engine}.json"
        assert main(["run", str(f), "--json", str(js)]) == 0
        metrics[engine] = yaml.safe_load(js.read_text())
    capsys.readouterr()
    assert metrics["mujoco"]["e_max"] == pytest.approx(
        metrics["builtin"]["e_max"], rel=1e-6
    )
    assert metrics["mujoco"]["e_max"] > 0.0


def test_simulate_checks_the_engine_first():
    from trajscale import simulate

    robot = load_robot("prismatic_xy")
    with pytest.raises(ValueError, match="engine 'bullet': expected one of builtin"):
        simulate(robot, None, None, kp=1, kv=1, engine="bullet")
    with pytest.raises(ValueError, match="no velocity saturation"):
        simulate(
            robot, None, None, kp=1, kv=1, engine="mujoco", velocity_saturation=True
        )
