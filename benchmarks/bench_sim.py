"""Cost of a closed-loop run: the paper case and a Panda, 10 s each.

Run with ``python benchmarks/bench_sim.py``. For each case it prints the
wall time of a full 10 s simulation (1 ms control period, RK4 at 1e-4 s, so
40 forward-dynamics evaluations per period) and the time per period, next
to two baselines measured in the same run:

* Pinocchio alone: the 40 ``aba`` calls plus one ``crba`` and one ``rnea``
  that every period needs, with nothing around them. No Python
  implementation of this scheme can be cheaper; the ratio is our overhead.
* A plain NumPy RK4 plant (the obvious implementation), to show what the
  plant's list-and-buffer arithmetic buys.

Medians of 3 runs; the machine is shared, so compare ratios, not seconds.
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


def time_run(cfg: Config, use_filter: bool) -> float:
    sc = cfg.build()
    t0 = time.perf_counter()
    simulate(
        sc.robot,
        sc.path,
        sc.time_law,
        **sc.gains,
        duration=DURATION,
        use_filter=use_filter,
    )
    return time.perf_counter() - t0


def time_pinocchio_floor(cfg: Config, periods: int = 1000) -> float:
    """Seconds per period of the bare Pinocchio calls of one period."""
    robot = cfg.build().robot
    model, data = robot.model, robot.model.createData()
    q = pin.neutral(model)
    v = np.full(robot.n, 0.1)
    tau = np.ones(robot.n)
    aba, crba, rnea = pin.aba, pin.crba, pin.rnea
    t0 = time.perf_counter()
    for _ in range(periods):
        for _ in range(40):
            aba(model, data, q, v, tau)
        crba(model, data, q)
        rnea(model, data, q, v, tau)
    return (time.perf_counter() - t0) / periods


def time_numpy_plant(cfg: Config, periods: int = 300) -> float:
    """Seconds per period of a straightforward NumPy RK4 (10 steps)."""
    robot = cfg.build().robot
    model, data = robot.model, robot.model.createData()
    damping = robot.damping
    q = pin.neutral(model)
    v = np.full(robot.n, 0.1)
    tau = np.ones(robot.n)
    h = 1e-4

    def f(q, v):
        return pin.aba(model, data, q, v, tau - damping * v)

    t0 = time.perf_counter()
    for _ in range(periods):
        for _ in range(10):
            a1 = f(q, v)
            v2 = v + 0.5 * h * a1
            a2 = f(q + 0.5 * h * v, v2)
            v3 = v + 0.5 * h * a2
            a3 = f(q + 0.5 * h * v2, v3)
            v4 = v + h * a3
            a4 = f(q + h * v3, v4)
            q = q + h / 6 * (v + 2 * (v2 + v3) + v4)
            v = v + h / 6 * (a1 + 2 * (a2 + a3) + a4)
            v = np.clip(v, -robot.velocity_limit, robot.velocity_limit)
    return (time.perf_counter() - t0) / periods


def main() -> None:
    periods = int(DURATION / 1e-3)
    print(f"Closed-loop runs of {DURATION:g} s ({periods} periods), median of {RUNS}")
    head = (
        f"{'case':30s} {'run [s]':>8s} {'per period [us]':>16s} "
        f"{'Pinocchio floor [us]':>21s} {'x floor':>8s} {'NumPy RK4 plant [us]':>21s}"
    )
    print(head)
    print("-" * len(head))
    for name, file, use_filter in (
        ("paper XY, with filter", "paper_xy.yaml", True),
        ("paper XY, without filter", "paper_xy.yaml", False),
        ("Panda spline, with filter", "panda_spline.yaml", True),
    ):
        cfg = config(file)
        run = statistics.median(time_run(cfg, use_filter) for _ in range(RUNS))
        floor = statistics.median(time_pinocchio_floor(cfg) for _ in range(RUNS))
        numpy_plant = statistics.median(time_numpy_plant(cfg) for _ in range(RUNS))
        per = run / periods
        print(
            f"{name:30s} {run:8.2f} {per * 1e6:16.1f} {floor * 1e6:21.1f} "
            f"{per / floor:8.2f} {numpy_plant * 1e6:21.1f}"
        )


if __name__ == "__main__":
    main()
