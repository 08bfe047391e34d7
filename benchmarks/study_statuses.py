"""What the statuses report on arms outside the catalogue (issue 13).

Six arms of the registry that no config uses, five random joint-space
splines each (four waypoints drawn within the middle 60 % of the joint
ranges, seeded), a linear time-law ten times faster than the robot manages
(the run's own arrival time with a reference 100 times too fast, divided by
ten), the look-ahead guard on, the default bandwidth gains. For each run:
the steps that must brake or must accelerate (zero acceleration excluded,
the interval not empty: ``FilterStatus.MUST_BRAKE``, ``MUST_ACCELERATE``),
the ``INFEASIBLE`` steps, and among those the ones whose recorded bounds
were not empty and where no limit was exceeded (a false alarm: there must be
none), with the worst torque and velocity excess. A path that gravity
forbids at any speed (the guard refuses it) is drawn again.

    python benchmarks/study_statuses.py        # about a minute here
"""

from __future__ import annotations

import sys
import time

import numpy as np

from trajscale import (
    FilterStatus,
    InfeasibleError,
    Linear,
    Spline,
    load_robot,
    simulate,
)
from trajscale.control import DEFAULT_BANDWIDTH, DEFAULT_DAMPING, bandwidth_gains

ARMS = ["ur3", "ur10", "ur5_limited", "xarm7", "z1", "talos_arm"]
PATHS = 5
_INF = int(FilterStatus.INFEASIBLE)


def random_spline(robot, rng) -> Spline:
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    mid, half = (lo + hi) / 2, 0.3 * (hi - lo)
    return Spline(rng.uniform(mid - half, mid + half, (4, robot.n)), x_final=1.0)


def run(robot, path, rate: float, duration: float):
    kp, kv = bandwidth_gains(robot.n, DEFAULT_BANDWIDTH, DEFAULT_DAMPING)
    return simulate(
        robot,
        path,
        Linear(rate, path.x_final),
        kp=kp,
        kv=kv,
        inertia_weighted=True,
        duration=duration,
        guard=True,
    )


def false_alarms(res) -> int:
    """``INFEASIBLE`` steps with a non-empty interval and no limit exceeded."""
    robot = res.robot
    flagged = (res.status & _INF) != 0
    empty = res.acc_max < res.acc_min
    torque = np.any(np.abs(res.tau_cmd) > robot.torque_limit * (1 + 1e-9), axis=1)
    q_dot_next = np.vstack([res.q_dot_d[1:], res.q_dot_d[-1:]])
    speed = np.any(np.abs(q_dot_next) > robot.velocity_limit * (1 + 1e-9), axis=1)
    return int(np.count_nonzero(flagged & ~empty & ~torque & ~speed))


def main() -> int:
    start = time.perf_counter()
    print(
        "| arm | path | arrival [s] | must brake | must accelerate | infeasible "
        "| false alarms | torque excess | velocity excess |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    totals, refused = np.zeros(4, dtype=int), {}
    for arm in ARMS:
        robot = load_robot(arm)
        rng = np.random.default_rng(13)
        for i in range(PATHS):
            while True:  # a path gravity forbids at any speed is drawn again
                path = random_spline(robot, rng)
                try:
                    probe = run(robot, path, 100.0, 10.0)
                    break
                except InfeasibleError:
                    refused[arm] = refused.get(arm, 0) + 1
            t_arrival = probe.metrics["t_arrival"] or 10.0
            res = run(robot, path, 10.0 / t_arrival, t_arrival + 1.0)
            m = res.metrics
            row = (
                m["must_brake_steps"],
                m["must_accelerate_steps"],
                m["infeasible_steps"],
                false_alarms(res),
            )
            totals += row
            print(
                f"| {arm} | {i} | {m['t_arrival'] or float('nan'):.3f} | "
                + " | ".join(str(v) for v in row)
                + f" | {m['torque_excess']:.3g} | {m['velocity_excess']:.3g} |",
                flush=True,
            )
    print(
        f"\n{len(ARMS) * PATHS} runs: {totals[0]} steps must brake, {totals[1]} "
        f"must accelerate, {totals[2]} infeasible, {totals[3]} false alarms "
        f"({time.perf_counter() - start:.0f} s); paths the guard refused as "
        f"infeasible at any speed, drawn again: {refused or 'none'}"
    )
    return 1 if totals[3] else 0


if __name__ == "__main__":
    sys.exit(main())
