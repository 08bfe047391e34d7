"""Cost of a closed-loop run: the paper case and a Panda, 10 s each.

Run with ``python benchmarks/bench_sim.py``. For each case it prints the
wall time of a full 10 s simulation (1 ms control period) with the default
adaptive plant and, in the same run, with the fixed-step RK4 at 1e-4 s (40
forward-dynamics evaluations per period: the plant before issue 11), the
time per period, and the ratio of that to the bare Pinocchio CRBA + RNEA
calls every period needs (measured in the same run; no implementation of
the scheme can be cheaper). Medians of 3 runs; the machine is shared, so
compare ratios, not seconds (``benchmarks/bench_core.py`` prints issue 11's
whole table with the spread of the runs).

Then the plant alone: ``Plant.advance`` over the periods of a 2 s run,
each from the run's recorded state and torque, with the adaptive
integrator and with the fixed-step RK4, in microseconds a period, against
one bare ``pinocchio.aba`` call at the same states (the unit the
integrators are made of).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pinocchio as pin
import yaml

from trajscale import Plant, ScalerStatus, simulate
from trajscale._resources import configs_dir
from trajscale.config import Config

RUNS = 3
DURATION = 10.0


def config(name: str) -> Config:
    data = yaml.safe_load((configs_dir() / name).read_text())
    data["simulation"]["duration"] = DURATION
    return Config.from_dict(data, source=str(configs_dir() / name))


def time_run(cfg: Config, use_filter: bool, integrator: str) -> float:
    sc = cfg.build()
    t0 = time.perf_counter()
    simulate(
        sc.robot,
        sc.path,
        sc.time_law,
        **sc.gains,
        duration=DURATION,
        use_filter=use_filter,
        guard=cfg.filter.guard_option,
        integrator=integrator,
    )
    return time.perf_counter() - t0


def time_crba_rnea(cfg: Config, periods: int = 2000) -> float:
    """Seconds per period of the CRBA and RNEA calls of one period, bare."""
    robot = cfg.build().robot
    model, data = robot.model, robot.model.createData()
    q = pin.neutral(model)
    v = np.full(robot.n, 0.1)
    crba, rnea = pin.crba, pin.rnea
    t0 = time.perf_counter()
    for _ in range(periods):
        crba(model, data, q)
        rnea(model, data, q, v, v)
    return (time.perf_counter() - t0) / periods


def time_plant(cfg: Config, integrator: str, res) -> tuple[float, int]:
    """Seconds per period of ``Plant.advance`` from the recorded states, and
    the periods the adaptive integrator left to the RK4."""
    sc = cfg.build()
    sim = cfg.simulation
    plant = Plant(
        sc.robot,
        res.q[0],
        max_step=sim.max_step,
        velocity_saturation=sim.velocity_saturation,
        integrator=integrator,
    )
    off = (res.scaler_status & int(ScalerStatus.TORQUE_OFF)) != 0
    cases = list(zip(res.q, res.q_dot, res.tau, off, strict=True))
    period = cfg.controller.period
    t0 = time.perf_counter()
    for q, v, tau, brake in cases:
        plant.q, plant.q_dot = q, v
        plant.advance(tau, period, brake=bool(brake))
    return (time.perf_counter() - t0) / len(cases), plant.rk4_periods


def time_aba(cfg: Config, res) -> float:
    """Seconds per bare ``pinocchio.aba`` call at the recorded states."""
    robot = cfg.build().robot
    model, data, aba = robot.model, robot.model.createData(), pin.aba
    cases = list(zip(res.q, res.q_dot, res.tau, strict=True))
    t0 = time.perf_counter()
    for q, v, tau in cases:
        aba(model, data, q, v, tau)
    return (time.perf_counter() - t0) / len(cases)


def plant_table() -> None:
    print()
    print("The plant alone, Plant.advance from a 2 s run's states, median of", RUNS)
    head = (
        f"{'case':30s} {'adaptive [us]':>14s} {'RK4 [us]':>9s} {'x RK4':>6s} "
        f"{'one ABA [us]':>13s} {'x ABA':>6s} {'left to the RK4':>16s}"
    )
    print(head)
    print("-" * len(head))
    for name, file in (
        ("paper XY", "paper_xy.yaml"),
        ("Panda spline", "panda_spline.yaml"),
    ):
        cfg = config(file)
        sc = cfg.build()
        res = simulate(
            sc.robot,
            sc.path,
            sc.time_law,
            **sc.gains,
            duration=2.0,
            guard=cfg.filter.guard_option,
        )
        fast, rk4, aba = [], [], []
        for _ in range(RUNS):
            seconds, left = time_plant(cfg, "adaptive", res)
            fast.append(seconds)
            rk4.append(time_plant(cfg, "rk4", res)[0])
            aba.append(time_aba(cfg, res))
        a, r, b = (statistics.median(x) for x in (fast, rk4, aba))
        print(
            f"{name:30s} {a * 1e6:14.2f} {r * 1e6:9.1f} {a / r:6.3f} "
            f"{b * 1e6:13.2f} {a / b:6.1f} {left:9d} of {res.t.size}"
        )


def main() -> None:
    periods = int(DURATION / 1e-3)
    print(f"Closed-loop runs of {DURATION:g} s ({periods} periods), median of {RUNS}")
    head = (
        f"{'case':30s} {'run [s]':>8s} {'RK4 plant [s]':>14s} {'x RK4':>6s} "
        f"{'per period [us]':>16s} {'CRBA+RNEA [us]':>15s} {'x CRBA+RNEA':>12s}"
    )
    print(head)
    print("-" * len(head))
    for name, file, use_filter in (
        ("paper XY, with filter", "paper_xy.yaml", True),
        ("paper XY, without filter", "paper_xy.yaml", False),
        ("Panda spline, with filter", "panda_spline.yaml", True),
    ):
        cfg = config(file)
        runs, rk4 = [], []
        for _ in range(RUNS):
            runs.append(time_run(cfg, use_filter, "adaptive"))
            rk4.append(time_run(cfg, use_filter, "rk4"))
        run, old = statistics.median(runs), statistics.median(rk4)
        floor = statistics.median(time_crba_rnea(cfg) for _ in range(RUNS))
        per = run / periods
        print(
            f"{name:30s} {run:8.2f} {old:14.2f} {run / old:6.2f} {per * 1e6:16.1f} "
            f"{floor * 1e6:15.2f} {per / floor:12.1f}"
        )


if __name__ == "__main__":
    main()
    plant_table()
