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
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import pinocchio as pin
import yaml

from trajscale import simulate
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
