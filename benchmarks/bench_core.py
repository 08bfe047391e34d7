"""Issue 11's table: the fast core, each figure against a baseline of the same run.

Run with ``python benchmarks/bench_core.py [--repeats N]`` (default 5). Every
figure is measured ``N`` times, interleaved with its baseline, and printed
as the median with the spread (min-max) over the repeats, and as a ratio to
the baseline measured in the same repeat:

* ``OnlineScaler.update``, Panda with the guard (``configs/panda_spline.yaml``,
  replayed on the readings of a closed-loop run, noise included), against
  Pinocchio's own CRBA + RNEA at the same postures (the two calls a period
  makes): the per-period cost in units of the dynamics it cannot avoid.
  The third-order update (``configs/panda_franka.yaml``) likewise.
* ``VSFilter.step`` from Python (the compiled kernel where it is built),
  against the pure-Python law (``PyVSFilter.step``) and a 1-DoF Ruckig
  ``update`` (``ruckig.Ruckig``, a dependency) on the same loop, both with
  its trajectory reused (``pass_to_input``) and re-planned every call.
* ``filter_reference`` offline, samples/s, one ``Bounds`` and an ``(n, 4)``
  table of per-sample bounds, against ``py_filter_reference``.
* The paper's 10 s closed loop (``configs/paper_xy.yaml``, ``simulate``: the
  loop and the metrics) and the Panda's (``panda_spline``, 10 s), against the
  same run with the fixed-step RK4 plant (``integrator="rk4"``, the plant of
  before issue 11) and the pure-Python filter where it matters.

The machine this project runs on is shared and noisy (two cores, other
jobs): compare the ratios, and run it when ``uptime`` shows a low load (it
prints the load before and after).
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time

import numpy as np
import pinocchio as pin
import ruckig

from trajscale import OnlineScaler, Plant, load_config, simulate
from trajscale import filter as vsf
from trajscale._resources import configs_dir
from trajscale.filter import Bounds, PyVSFilter, VSFilter


def kernels() -> str:
    """Which implementation each kernel runs (C where built, else Python)."""
    from trajscale import jerkfilter, plant
    from trajscale._compiled import period

    parts = {
        "filter": vsf.IMPLEMENTATION,
        "plant": plant.IMPLEMENTATION,
        "jerk filter": jerkfilter.IMPLEMENTATION,
        "period": "Python" if period is None else "C",
    }
    return ", ".join(f"{k} {v}" for k, v in parts.items())


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def spread(values, scale=1.0, fmt="{:.3g}") -> str:
    v = sorted(x * scale for x in values)
    med = statistics.median(v)
    return f"{fmt.format(med)} [{fmt.format(v[0])}-{fmt.format(v[-1])}]"


# ----------------------------------------------------------------- update


def replay_case(name: str, periods: int):
    """Scaler factories and the measured readings of a closed-loop run.

    Returns the robot, the config's scaler factory, the readings of its run,
    and the factory of the same scaler on the robot with its jerk and torque
    rate limits dropped (the second order, acceleration limits kept).
    """
    cfg = load_config(configs_dir() / name)
    sc = cfg.build()
    # The config's gains as it means them (the default gains are inertia
    # weighted, which turns the loop's estimates on, as in a run).
    gains = sc.gains
    second = copy.copy(sc.robot)
    second.jerk_limit = np.full(second.n, np.inf)
    second.torque_rate_limit = np.full(second.n, np.inf)

    def factory(model):
        def make():
            return OnlineScaler(
                model,
                sc.path,
                sc.time_law,
                **gains,
                period=cfg.controller.period,
                guard=cfg.filter.guard_option,
                third_order=dict(cfg.filter.third_order),
            )

        return make

    make = factory(sc.robot)
    scaler = make()
    plant = Plant(sc.robot, sc.path.evaluate(0.0)[0], noise=cfg.simulation.noise)
    readings = []
    for _ in range(periods):
        q, v = plant.measure()
        readings.append((q, v))
        cmd = scaler.update(q, v)
        plant.advance(cmd.tau, cfg.controller.period, brake=False)
    return sc.robot, make, readings, factory(second)


def time_update(make, readings) -> float:
    scaler = make()
    update = scaler.update
    t0 = time.perf_counter()
    for q, v in readings:
        update(q, v)
    return (time.perf_counter() - t0) / len(readings)


def time_crba_rnea(robot, readings) -> float:
    model, data = robot.model, robot.model.createData()
    crba, rnea = pin.crba, pin.rnea
    t0 = time.perf_counter()
    for q, v in readings:
        crba(model, data, q)
        rnea(model, data, q, v, v)
    return (time.perf_counter() - t0) / len(readings)


# ----------------------------------------------------------------- filter

N_STEPS = 100_000


def filter_inputs():
    t = np.arange(N_STEPS) * 1e-3
    r = 0.2 * t + 0.5 * (np.floor(t / 2.0) % 2)  # tracking, then jumps
    rd = np.r_[np.diff(r) / 1e-3, 0.0]
    return r.tolist(), rd.tolist(), Bounds(-2.0, 1.0, 0.0, 0.5)


def time_steps(cls, r, rd, b) -> float:
    f = cls(1e-3)
    step = f.step
    t0 = time.perf_counter()
    for k in range(N_STEPS):
        step(r[k], rd[k], b)
    return (time.perf_counter() - t0) / N_STEPS


def time_ruckig(replan: bool) -> float:
    otg = ruckig.Ruckig(1, 1e-3)
    inp, out = ruckig.InputParameter(1), ruckig.OutputParameter(1)
    inp.current_position, inp.current_velocity = [0.0], [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position, inp.target_velocity = [1e6], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [0.5], [1.0], [100.0]
    n = N_STEPS // 4
    t0 = time.perf_counter()
    for k in range(n):
        if replan:  # new limits every period, as a scaler's bounds
            inp.max_acceleration = [1.0 + 1e-6 * (k & 1)]
        otg.update(inp, out)
        out.pass_to_input(inp)
    return (time.perf_counter() - t0) / n


def time_offline(fn, r, bounds, n) -> float:
    t0 = time.perf_counter()
    fn(r, None, bounds, 1e-3)
    return n / (time.perf_counter() - t0)


# ------------------------------------------------------------ closed loops


def time_loop(name: str, duration: float, integrator: str) -> float:
    cfg = load_config(configs_dir() / name)
    sc = cfg.build()
    t0 = time.perf_counter()
    # The config's gains as the config means them (panda_spline's bandwidth
    # is inertia-weighted: its kp, kv alone make an unstable loop).
    simulate(
        sc.robot,
        sc.path,
        sc.time_law,
        **sc.gains,
        duration=duration,
        max_step=cfg.simulation.max_step,
        guard=cfg.filter.guard_option,
        integrator=integrator,
    )
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    reps = args.repeats
    print(
        f"trajscale kernels: {kernels()}; Python {sys.version.split()[0]}; "
        f"Pinocchio {pin.__version__}; load average {load()}; {reps} repeats, "
        "median [min-max]"
    )

    rows = []
    for label, name, periods in (
        ("update, Panda, guard", "panda_spline.yaml", 2000),
        ("update, Panda, third order", "panda_franka.yaml", 1000),
    ):
        robot, make, readings, make_second = replay_case(name, periods)
        up, base = [], []
        for _ in range(reps):
            up.append(time_update(make, readings))
            base.append(time_crba_rnea(robot, readings))
        ratio = [u / b for u, b in zip(up, base, strict=True)]
        rows.append(
            (
                f"OnlineScaler.{label} [us]",
                spread(up, 1e6),
                f"CRBA+RNEA {spread(base, 1e6)} us",
                spread(ratio, fmt="{:.1f}") + " x",
            )
        )

    # The third order against the second on the same robot, path, gains and
    # readings (panda_franka, the last case, without its jerk and torque-rate
    # limits).
    third, second = [], []
    for _ in range(reps):
        third.append(time_update(make, readings))
        second.append(time_update(make_second, readings))
    rows.append(
        (
            "OnlineScaler.update, panda_franka, 3rd [us]",
            spread(third, 1e6),
            f"the same, 2nd order {spread(second, 1e6)} us",
            spread([x / y for x, y in zip(third, second, strict=True)], fmt="{:.2f}")
            + " x",
        )
    )

    r, rd, b = filter_inputs()
    c, p, rk, rkp = [], [], [], []
    for _ in range(reps):
        c.append(time_steps(VSFilter, r, rd, b))
        p.append(time_steps(PyVSFilter, r, rd, b))
        rk.append(time_ruckig(False))
        rkp.append(time_ruckig(True))
    rows.append(
        (
            "VSFilter.step from Python [us]",
            spread(c, 1e6),
            f"PyVSFilter.step {spread(p, 1e6)} us",
            spread([x / y for x, y in zip(c, p, strict=True)], fmt="{:.2f}") + " x",
        )
    )
    rows.append(
        (
            "",
            "",
            f"Ruckig 1-DoF update {spread(rk, 1e6)} us (re-planned: "
            f"{spread(rkp, 1e6)} us)",
            spread([x / y for x, y in zip(c, rk, strict=True)], fmt="{:.2f}")
            + " x ("
            + spread([x / y for x, y in zip(c, rkp, strict=True)], fmt="{:.2f}")
            + " x)",
        )
    )

    n = 1_000_000
    ra = np.cumsum(np.full(n, 2e-4))
    table = np.tile(b.as_tuple(), (n, 1))
    table[::3, 3] = 0.3  # the bounds change from sample to sample
    one, tab, py = [], [], []
    for _ in range(reps):
        one.append(time_offline(vsf.filter_reference, ra, b, n))
        tab.append(time_offline(vsf.filter_reference, ra, table, n))
        py.append(time_offline(vsf.py_filter_reference, ra[:50_000], b, 50_000))
    rows.append(
        (
            "filter_reference [M samples/s]",
            spread(one, 1e-6),
            f"py_filter_reference {spread(py, 1e-6)} M/s",
            spread([x / y for x, y in zip(one, py, strict=True)], fmt="{:.0f}") + " x",
        )
    )
    rows.append(
        (
            "  with an (n, 4) table of bounds",
            spread(tab, 1e-6),
            "",
            spread([x / y for x, y in zip(tab, py, strict=True)], fmt="{:.0f}") + " x",
        )
    )

    for label, name in (
        ("paper's 10 s closed loop [s]", "paper_xy.yaml"),
        ("Panda 10 s closed loop [s]", "panda_spline.yaml"),
    ):
        fast, old = [], []
        for _ in range(reps):
            fast.append(time_loop(name, 10.0, "adaptive"))
            old.append(time_loop(name, 10.0, "rk4"))
        rows.append(
            (
                label,
                spread(fast),
                f"with the RK4 plant {spread(old)} s",
                spread([x / y for x, y in zip(fast, old, strict=True)], fmt="{:.2f}")
                + " x",
            )
        )

    head = ("figure", "measured", "baseline (same run)", "ratio")
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(4)]
    for row in [head, tuple("-" * w for w in widths), *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
