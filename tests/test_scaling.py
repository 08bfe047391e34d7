"""Integration tests: the paper's Section IV, and the online object.

``configs/paper_xy.yaml`` run in closed loop must reproduce the published
figures (READING-NOTES): ``e_max`` = 0.1619 m without the filter (within 1 %)
and 1.824e-4 m with it (within 2 %), with the commanded path acceleration
inside ``[U-, U+]`` at every step and the commanded torques within 15 N.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from trajscale import (
    FilterStatus,
    MeasurementNoise,
    OnlineScaler,
    load_config,
    scale_trajectory,
    simulate,
)
from trajscale._resources import configs_dir

pytestmark = pytest.mark.integration

PAPER = configs_dir() / "paper_xy.yaml"


@pytest.fixture(scope="module")
def with_filter():
    return scale_trajectory(PAPER)


@pytest.fixture(scope="module")
def without_filter():
    return scale_trajectory(PAPER, use_filter=False)


@pytest.mark.slow
def test_paper_without_filter(without_filter):
    m = without_filter.metrics
    assert m["e_max"] == pytest.approx(0.1619, rel=0.01)
    # Fig. 5: the unscaled reference asks for more than the robot has.
    assert m["torque_excess"] > 5.0
    assert m["velocity_excess"] > 0.1
    np.testing.assert_allclose(without_filter.x, without_filter.r)


def test_paper_with_filter(with_filter):
    res = with_filter
    m = res.metrics
    assert m["e_max"] == pytest.approx(1.824e-4, rel=0.02)
    # The commanded xddot is inside [U-, U+] at every step, exactly.
    assert np.all(res.x_ddot >= res.acc_min)
    assert np.all(res.x_ddot <= res.acc_max)
    assert np.all(res.x_dot >= 0.0)
    # Commanded torques within 15 N before saturation (to rounding).
    assert np.abs(res.tau_cmd).max() <= 15.0 * (1 + 1e-9)
    assert m["torque_excess"] == 0.0 and m["saturated_steps"] == 0
    assert m["infeasible_steps"] == 0


def test_paper_tracking_is_lost_and_regained_as_in_fig7(with_filter):
    m = with_filter.metrics
    # Lost when the velocity bound of joint 2 becomes active, about 3.35 s.
    assert m["tracking_lost_at"][0] == pytest.approx(3.35, abs=0.02)
    # Caught up, overtook r when rdot dropped at 6 s, hooked before 8 s.
    regained = m["tracking_regained_at"][0]
    assert 6.0 < regained < 8.0
    t, x, r = with_filter.t, with_filter.x, with_filter.r
    between = (t > 6.2) & (t < regained - 0.05)
    assert np.any(x[between] > r[between])  # x waited ahead of r
    assert np.all(
        np.abs(x[(t > regained) & (t < 7.99)] - r[(t > regained) & (t < 7.99)]) < 1e-6
    )
    # Before the loss the filter is a pass-through: x = r, up to the sampling
    # of r's velocity by forward differences (a few 1e-7 rad on the parabola).
    early = t < 3.3
    np.testing.assert_allclose(x[early], r[early], atol=1e-6)


def test_paper_velocity_bound_is_touched_not_crossed(with_filter):
    """While joint 2 rides its velocity limit (3.35 s to about 4.1 s) the
    bound xdot+ falls along the path, and the filter, which sees the bound of
    the current sample only, follows it one period late: xdot exceeds xdot+
    by a fraction of a percent, only while r_dot is saturated to the bound.
    (The look-ahead guard removes this lag.)"""
    res = with_filter
    excess = res.x_dot - res.vel_max
    above = excess > 1e-12
    assert np.all(excess <= 2e-3 * res.vel_max)
    assert np.all(res.status[above] & int(FilterStatus.RDOT_SATURATED))
    assert np.all((res.t[above] > 3.3) & (res.t[above] < 4.2))
    assert res.metrics["velocity_excess"] < 2e-3  # [m/s], of 0.65 m/s


def test_paper_with_noise_against_the_published_figure():
    """The paper's 1.079e-2 m with noise (``benchmarks/study_noise.py``):
    the error from the true q is well below it; the largest component of the
    error from the measured q is the noise half-width (0.01 m) plus at most
    the true error, the definition that comes closest to the paper's."""
    res = scale_trajectory(PAPER, noise=True)
    m = res.metrics
    assert np.isfinite(m["e_max"])
    assert m["e_max"] < 0.5 * 1.079e-2
    assert m["infeasible_steps"] == 0
    a = load_config(PAPER).simulation.noise.q
    measured = m["e_max_measured_component"]
    assert 0.999 * a - m["e_max_component"] <= measured <= a + m["e_max_component"]
    assert measured > 1.079e-2  # above the paper's, on this seed and all 20 studied


def test_noiseless_run_measures_the_true_state(with_filter):
    """Without noise the measured-q errors are the true-q ones, exactly."""
    res = with_filter
    np.testing.assert_array_equal(res.q_meas, res.q)
    np.testing.assert_array_equal(res.q_dot_meas, res.q_dot)
    m = res.metrics
    assert m["e_max_measured"] == m["e_max"]
    assert m["e_max_measured_component"] == m["e_max_component"]
    # Largest component <= Euclidean <= sqrt(n) x largest component.
    assert m["e_max_component"] <= m["e_max"] <= np.sqrt(2) * m["e_max_component"]


@pytest.mark.slow
@pytest.mark.parametrize("use_filter", [True, False])
def test_the_plant_integrators_agree_on_the_paper_figures(
    use_filter, with_filter, without_filter
):
    """The adaptive plant (the default: here the exact step of the XY
    robot's linear dynamics) and the fixed-step RK4 at the config's 1e-4 s
    give the same e_max, well beyond the paper's 4 digits."""
    cfg = load_config(PAPER)
    rk4 = cfg.model_copy(
        update={"simulation": cfg.simulation.model_copy(update={"integrator": "rk4"})}
    )
    assert cfg.simulation.integrator == "adaptive"
    res = scale_trajectory(rk4, use_filter=use_filter)
    default = with_filter if use_filter else without_filter
    assert default.metrics["e_max"] == pytest.approx(res.metrics["e_max"], rel=1e-6)
    np.testing.assert_allclose(default.q, res.q, rtol=0.0, atol=1e-7)


def short_noisy_run(noise: MeasurementNoise, duration: float = 1.0):
    """The paper case with ``noise``, ``duration`` [s] long."""
    cfg = load_config(PAPER)
    sc = cfg.build()
    kp, kv = cfg.gains(sc.robot.n)
    return simulate(
        sc.robot,
        sc.path,
        sc.time_law,
        kp=kp,
        kv=kv,
        duration=duration,
        noise=noise,
        guard=cfg.filter.guard_option,
    )


@pytest.fixture(scope="module")
def noisy():
    return short_noisy_run(load_config(PAPER).simulation.noise)


def test_path_errors_match_an_independent_computation(noisy):
    """The four path errors, recomputed from ``Gamma`` and the recorded
    series element by element."""
    res = noisy
    gamma = [res.path.evaluate(float(x))[0] for x in res.x]
    found = {}
    for key, qs in (("e_max", res.q), ("e_max_measured", res.q_meas)):
        diffs = [
            [g_i - q_i for g_i, q_i in zip(g, q, strict=True)]
            for g, q in zip(gamma, qs, strict=True)
        ]
        found[key] = max(np.sqrt(sum(d * d for d in row)) for row in diffs)
        found[key + "_component"] = max(abs(d) for row in diffs for d in row)
    m = res.metrics
    for key, value in found.items():
        assert m[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    # The noise makes the measured errors the larger ones here.
    assert m["e_max_measured"] > 3 * m["e_max"]
    assert m["e_max_measured_component"] > 3 * m["e_max_component"]


@pytest.mark.slow
def test_tool_error_matches_an_independent_computation():
    """``e_tool_max`` of a run of two arms (two tool frames), recomputed
    sample by sample from fresh frame placements."""
    import pinocchio as pin

    from trajscale.scaling import run_config

    cfg = load_config(configs_dir() / "two_pandas.yaml")
    sc = cfg.build()
    res = run_config(cfg, sc, duration=0.2)
    model = sc.robot.model
    frames = [sc.robot.frame_id(f) for f in sc.robot.tool_frames]
    assert len(frames) == 2

    def placement(q, f):
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        return np.array(data.oMf[f].translation)

    worst = 0.0
    for q_d, q in zip(res.q_d, res.q, strict=True):
        for f in frames:
            d = placement(q_d, f) - placement(q, f)
            worst = max(worst, float(np.sqrt(d @ d)))
    assert worst > 0.0
    assert res.metrics["e_tool_max"] == pytest.approx(worst, rel=1e-12)


def test_recorded_measurement_is_what_the_scaler_was_fed(noisy):
    """A fresh scaler fed the recorded ``q_meas``, ``q_dot_meas`` gives the
    run's commands exactly; the recorded noise is the config's (uniform,
    half-width 0.01 m and 0.04 m/s)."""
    res = noisy
    cfg = load_config(PAPER)
    sc = cfg.build()
    kp, kv = cfg.gains(sc.robot.n)
    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3)
    for k in range(res.t.size):
        cmd = scaler.update(res.q_meas[k], res.q_dot_meas[k])
        assert cmd.x_ddot == res.x_ddot[k]
        np.testing.assert_array_equal(cmd.tau_cmd, res.tau_cmd[k])
    noise_q, noise_v = res.q_meas - res.q, res.q_dot_meas - res.q_dot
    assert np.abs(noise_q).max() <= 0.01 and np.ptp(noise_q) > 0.0198
    assert np.abs(noise_v).max() <= 0.04 and np.ptp(noise_v) > 0.079
    assert set(res.series()) >= {"q_meas", "q_dot_meas"}


@pytest.mark.slow
@pytest.mark.parametrize("distribution", ["uniform", "gaussian"])
def test_measured_error_is_the_noise_within_the_true_error_on_every_seed(
    distribution,
):
    """Seed spread on short runs. By the triangle inequality, on every seed
    the measured-q error is the largest noise sample to within the true-q
    error, in either norm; for uniform noise of half-width ``a`` the largest
    component of the noise is within 1 % of ``a`` over 2000 samples, so the
    measured largest-component error lies in ``[0.99 a - e, a + e]``. Seeds
    give different runs, and a seed repeats exactly."""
    a = 0.01
    runs = [
        short_noisy_run(
            MeasurementNoise(q=a, q_dot=0.04, seed=s, distribution=distribution)
        )
        for s in (1, 2, 3, 4, 5)
    ]
    for res in runs:
        m = res.metrics
        noise = res.q_meas - res.q
        for key, worst, e in (
            ("e_max_measured", np.linalg.norm(noise, axis=1).max(), m["e_max"]),
            ("e_max_measured_component", np.abs(noise).max(), m["e_max_component"]),
        ):
            assert worst - e - 1e-15 <= m[key] <= worst + e + 1e-15, key
        if distribution == "uniform":
            assert 0.99 * a <= np.abs(noise).max() <= a
            lo, hi = 0.99 * a - m["e_max_component"], a + m["e_max_component"]
            assert lo <= m["e_max_measured_component"] <= hi
        else:  # unbounded: beyond 2.5 standard deviations somewhere in 2000
            assert np.abs(noise).max() > 2.5 * a
    values = [r.metrics["e_max_measured_component"] for r in runs]
    assert len(set(values)) == len(values)
    again = short_noisy_run(
        MeasurementNoise(q=a, q_dot=0.04, seed=1, distribution=distribution)
    )
    np.testing.assert_array_equal(again.q_meas, runs[0].q_meas)
    assert again.metrics["e_max_measured"] == runs[0].metrics["e_max_measured"]


def test_online_object_is_the_simulation_code_path():
    """Driving OnlineScaler by hand gives the simulation's numbers exactly."""
    cfg = load_config(PAPER)
    sc = cfg.build()
    kp, kv = cfg.gains(sc.robot.n)
    res = simulate(sc.robot, sc.path, sc.time_law, kp=kp, kv=kv, duration=0.5)
    from trajscale import Plant

    scaler = OnlineScaler(sc.robot, sc.path, sc.time_law, kp, kv, 1e-3)
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0])
    for k in range(res.t.size):
        q, q_dot = plant.measure()
        cmd = scaler.update(q, q_dot)
        assert cmd.x == res.x[k] and cmd.x_ddot == res.x_ddot[k]
        np.testing.assert_array_equal(cmd.tau, res.tau[k])
        plant.advance(cmd.tau, 1e-3)
    # The command's derived fields are consistent with (3)-(4) and (8).
    np.testing.assert_allclose(
        cmd.q_ddot_d, cmd.ddq_path * cmd.x_dot**2 + cmd.dq_path * cmd.x_ddot
    )
    feedback = np.array(kp) * (cmd.q_d - q) + np.array(kv) * (cmd.q_dot_d - q_dot)
    np.testing.assert_allclose(cmd.tau_cmd - cmd.tau_ff, feedback, atol=1e-9)


def test_noise_study_script_runs_and_scores_what_simulate_gives(
    tmp_path, capsys, monkeypatch
):
    """``benchmarks/study_noise.py`` on two seeds of 0.3 s: its tables print,
    and its first model is the config's noise (uniform, half-width 0.01 m,
    0.04 m/s), scored as a direct run scores it."""
    script = Path(__file__).parents[1] / "benchmarks" / "study_noise.py"
    spec = importlib.util.spec_from_file_location("study_noise", script)
    study = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, study)  # for its dataclasses
    spec.loader.exec_module(study)
    js = tmp_path / "study.json"
    study.main(
        ["--seeds", "2", "--models", "0,2", "--duration", "0.3", "--json", str(js)]
    )
    text = capsys.readouterr().out
    assert "| uniform, A p-p |" in text and "| gaussian, A p-p = 6 sd |" in text
    runs = json.loads(js.read_text())
    direct = short_noisy_run(load_config(PAPER).simulation.noise, duration=0.3)
    assert runs["uniform, A p-p"][0]["seed"] == 1
    for key, value in runs["uniform, A p-p"][0]["all"].items():
        assert value == direct.metrics[key], key
