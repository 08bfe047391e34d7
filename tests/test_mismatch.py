"""Model mismatch in closed loop: a plant 30 % heavier than the model
(``simulation.plant.mass_scale: 1.3``) is reported, and the margin option
keeps the true torque and velocity within 1 % of their limits with a path
error within 10 times the nominal run's (integration tests).

Runs through the config (``simulation.plant``, ``filter.margin``), with the
plant's velocity saturation off so that the true joint velocity is what the
controller achieves. The nominal run is the same config without the
mismatch and without the margins, over the same time.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from trajscale import (
    Linear,
    Margin,
    PlantMismatch,
    ScalerStatus,
    Segment,
    load_robot,
    scale_trajectory,
    simulate,
)
from trajscale._resources import configs_dir
from trajscale.config import Config

pytestmark = pytest.mark.integration

HEAVY = {"mass_scale": 1.3}
MARGIN = {"torque": 0.3, "velocity": 0.04, "observer": 400}
#: The Panda's gains of the paper's form, as the README's table measured it:
#: with them a heavier plant breaks the limits (the catalogue's bandwidth
#: gains, stiffer on the heavy joints, keep it within 1 %).
PANDA_GAINS = {"kp": [300, 300, 300, 300, 40, 40, 15], "kv": [20, 20, 20, 20, 3, 3, 1]}


def run(name, duration, plant=None, margin=None):
    data = yaml.safe_load((configs_dir() / f"{name}.yaml").read_text())
    if name == "panda_line":
        data["controller"] = {**PANDA_GAINS, "period": 1e-3}
    sim = data.setdefault("simulation", {})
    sim.update(duration=duration, velocity_saturation=False)
    sim.pop("noise", None)
    if plant is not None:
        sim["plant"] = plant
    if margin is not None:
        data["filter"] = {"guard": True, "margin": margin}
    return scale_trajectory(Config.from_dict(data))


def usage(res):
    robot = res.robot
    return (
        res.metrics["torque_usage"],
        float((np.abs(res.q_dot) / robot.velocity_limit).max()),
    )


@pytest.mark.slow
@pytest.mark.parametrize("name, duration", [("panda_line", 1.0), ("paper_xy", 5.0)])
def test_heavier_plant_is_reported_and_the_margin_keeps_the_limits(name, duration):
    nominal = run(name, duration)
    assert nominal.metrics["mismatch_steps"] == 0
    assert nominal.metrics["residual_max"] < 0.01
    heavy = run(name, duration, plant=HEAVY)
    assert heavy.metrics["mismatch_steps"] > 0  # reported ...
    assert heavy.metrics["residual_max"] > 0.1
    tau, vel = usage(heavy)  # ... and harmful without the margin
    assert tau > 1.01 or vel > 1.01
    margin = run(name, duration, plant=HEAVY, margin=MARGIN)
    assert margin.metrics["mismatch_steps"] > 0  # still reported
    tau, vel = usage(margin)
    assert tau <= 1.01 and vel <= 1.01, (tau, vel)
    assert margin.metrics["e_max"] <= 10.0 * nominal.metrics["e_max"]
    assert margin.metrics["infeasible_steps"] == 0
    first = np.flatnonzero(margin.scaler_status & ScalerStatus.MODEL_MISMATCH)[0]
    assert margin.t[first] < 0.6  # found within the first half second


@pytest.mark.slow
def test_margin_costs_little_on_the_nominal_plant():
    nominal = run("panda_line", 1.0)
    margin = run("panda_line", 1.0, margin=MARGIN)
    assert margin.metrics["mismatch_steps"] == 0
    assert margin.metrics["e_max"] <= nominal.metrics["e_max"] * 1.5
    # The 4 % velocity margin: about 4 % later at the end of the line.
    ratio = margin.metrics["t_arrival"] / nominal.metrics["t_arrival"]
    assert 1.0 < ratio < 1.1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur10", "xarm7"])
def test_held_out_arms_heavier_plant_reported_and_kept_within_limits(name):
    """Arms with no config in the catalogue, on a joint-space segment ten
    times too fast, gains from their own inertia."""
    robot = load_robot(name)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    mid, span = 0.5 * (lo + hi), np.minimum(hi - lo, 2 * np.pi)
    path = Segment(mid - 0.2 * span, mid + 0.2 * span, 1.0)
    h = np.diag(pin.crba(robot.model, robot.new_data(), path.evaluate(0.0)[0]))
    kv = 0.02 * h / 1e-3
    kp = kv**2 / (2 * h)
    common = dict(kp=kp, kv=kv, duration=1.0, guard=True, velocity_saturation=False)
    nominal = simulate(robot, path, Linear(10.0, 1.0), **common)
    heavy = simulate(
        robot,
        path,
        Linear(10.0, 1.0),
        mismatch=PlantMismatch(mass_scale=1.3),
        margin=Margin(**MARGIN),
        **common,
    )
    assert nominal.metrics["mismatch_steps"] == 0
    assert heavy.metrics["mismatch_steps"] > 0
    tau, vel = usage(heavy)
    assert tau <= 1.01 and vel <= 1.01, (tau, vel)
    assert heavy.metrics["e_max"] <= 10.0 * nominal.metrics["e_max"]
