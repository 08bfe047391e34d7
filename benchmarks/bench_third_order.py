"""Third-order scaling against the offline optimum with the same limits (issue 9).

Run with ``python benchmarks/bench_third_order.py`` (needs the ``bench``
extra: toppra and casadi). Five cases, each with a reference ten times too
fast, in closed loop with the simulated plant:

* ``panda_franka``: ``configs/panda_franka.yaml`` (the Panda's Cartesian
  line with the manufacturer's velocity, acceleration, jerk, torque and
  torque-rate limits; its time-law of 10 m/s and 100 m/s^2);
* ``panda spline`` and ``panda spline 2``: the Panda with the same
  limits on ``configs/panda_spline.yaml``'s joint spline and on a second
  one (:data:`SPLINE_2`), on a time-law of 15 1/s and 600 1/s^2; both ride
  the joint velocity limits, so their plan keeps 0.5 % of them for the
  tracking error (``filter.margin.velocity``) instead of the default 2 %;
* ``xy jerk 50`` and ``xy jerk 500``: the paper's XY robot and ellipse
  (``configs/paper_xy.yaml``) with a joint acceleration limit of 2 m/s^2 and
  a jerk limit of 50 or 500 m/s^3, and ``r = 10 t`` held at ``2 pi``.

``--only speed`` skips the offline optimum and the closed loops: it times
``cfg.build()`` of each case with and without its jerk and torque-rate
limits (the third order's viable-set pre-pass and rehearsal against the
second order's preparation; a fresh config each time, so that nothing is
cached) and the third- against the second-order period of
``benchmarks/bench_core.py`` (the same readings), ratios in the same run.

Rows: TOPP-RA's ``T*`` with torque, velocity and acceleration limits (no
jerk: a lower bound), the direct collocation with every limit (the offline
optimum), trajscale's third-order scaler, and the paper's filter with the
guard and the acceleration limits only (the second order: what trajscale
sends when the config gives no jerk limit). Columns: arrival [s] (the first
instant ``x`` reaches ``x_final``; for the offline rows their duration) and
its ratio to the optimum and to ``T*``; the largest ratio to its limit of
the commanded joint acceleration, jerk and torque rate by differences at
the 1 kHz period, as the arm's controller checks them; the actual (plant)
joint velocity and torque against their limits; and the scaler's cost,
``OnlineScaler.update`` per period [us], measured in the same run for the
third and the second order.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import yaml
from _optimum import Limits, collocation_time, topp_ra_time

from trajscale._resources import configs_dir
from trajscale.config import Config
from trajscale.online import OnlineScaler
from trajscale.scaling import compute_metrics, run_config

#: The cases, in the table's order.
CASES = ("panda_franka", "panda spline", "panda spline 2", "xy jerk 50", "xy jerk 500")

#: The second Panda spline's waypoints [rad] (the first is panda_spline.yaml's).
SPLINE_2 = [
    [0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8],
    [0.6, 0.1, 0.3, -1.8, -0.4, 2.2, 1.2],
    [-0.5, 0.4, -0.2, -1.4, 0.3, 2.6, 0.3],
]


def config(case: str, *, jerk: bool = True) -> Config:
    """The config of a case; ``jerk=False`` drops the jerk and rate limits."""
    if case.startswith("panda"):
        name = "panda_franka" if case == "panda_franka" else "panda_spline"
        data = yaml.safe_load((configs_dir() / f"{name}.yaml").read_text())
        if name == "panda_spline":  # the manufacturer's limits, 10 x too fast
            data["robot"]["limits"] = "franka"
            data["time_law"].update(v_max=15.0, a_max=600.0)
            data["simulation"]["duration"] = 2.0
            if case == "panda spline 2":
                data["path"]["waypoints"] = SPLINE_2
            # The splines ride the joint velocity limits, of which the
            # disturbance estimate keeps 2 % free by default: 0.5 % here.
            data.setdefault("filter", {}).setdefault("margin", {})["velocity"] = 0.005
        if not jerk:  # the profile's velocity, acceleration and torque only
            data["robot"]["limits"] = {
                "velocity": [2.175] * 4 + [2.61] * 3,
                "acceleration": [15, 7.5, 10, 12.5, 15, 20, 20],
                "torque": [87] * 4 + [12] * 3,
            }
    else:
        data = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
        limits = {"acceleration": 2.0}
        if jerk:
            limits["jerk"] = float(case.split()[-1])
        data["robot"]["limits"] = limits
        data["time_law"] = {"type": "linear", "rate": 10.0, "x_final": "2*pi"}
        data["filter"] = {"guard": True}
        data["simulation"]["duration"] = 8.0
    return Config.from_dict(data, source=str(configs_dir() / "x.yaml"))


def timed_run(cfg, scenario) -> tuple[dict, float]:
    """The closed loop, with the time spent in ``OnlineScaler.update`` [us]."""
    res = run_config(cfg, scenario)
    # The update's own cost: replay the run's measurements through a fresh
    # scaler (the same inputs, the same commands), timing update alone.
    T = cfg.controller.period
    scaler = OnlineScaler(
        scenario.robot,
        scenario.path,
        scenario.time_law,
        scenario.kp,
        scenario.kv,
        T,
        inertia_weighted=scenario.inertia_weighted,
        guard=cfg.filter.guard_option,
        third_order=dict(cfg.filter.third_order),
    )
    steps = res.t.size
    start = time.perf_counter()
    for k in range(steps):
        scaler.update(res.q_meas[k], res.q_dot_meas[k])
    per_period = 1e6 * (time.perf_counter() - start) / steps
    return res, per_period


def build_times(case: str, repeats: int) -> tuple[list[float], list[float]]:
    """``cfg.build()`` of a case, third and second order, alternately [s]."""
    third, second = [], []
    for _ in range(repeats):
        for jerk, out in ((True, third), (False, second)):
            cfg = config(case, jerk=jerk)
            start = time.perf_counter()
            cfg.build()
            out.append(time.perf_counter() - start)
    return third, second


def speed(repeats: int) -> None:
    """The build and period ratios of the third order to the second."""
    import os

    from bench_core import replay_case, spread, time_update

    print(f"load average {os.getloadavg()[0]:.2f}; {repeats} repeats, median [min-max]")
    print("| case | 3rd-order build [s] | 2nd-order build [s] | ratio |")
    print("|---|---|---|---|")
    for case in ("panda_franka", "xy jerk 50", "xy jerk 500"):
        third, second = build_times(case, repeats)
        ratio = [a / b for a, b in zip(third, second, strict=True)]
        print(
            f"| {case} | {spread(third)} | {spread(second)} | "
            f"{spread(ratio, fmt='{:.2f}')} x |"
        )
    _, make, readings, make_second = replay_case("panda_franka.yaml", 1000)
    third, second = [], []
    for _ in range(repeats):
        third.append(time_update(make, readings))
        second.append(time_update(make_second, readings))
    ratio = [a / b for a, b in zip(third, second, strict=True)]
    print(
        f"| panda_franka period [us] | {spread(third, 1e6)} | {spread(second, 1e6)} "
        f"| {spread(ratio, fmt='{:.2f}')} x |"
    )
    print(f"load average {os.getloadavg()[0]:.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grid", type=int, default=1000, help="collocation grid")
    parser.add_argument(
        "--only", choices=["speed"], help="speed: the build and period ratios only"
    )
    parser.add_argument("--repeats", type=int, default=5, help="for --only speed")
    parser.add_argument("--cases", nargs="+", choices=CASES, help="these cases only")
    args = parser.parse_args(argv)
    if args.only == "speed":
        speed(args.repeats)
        return 0
    rows = []
    for case in args.cases or CASES:
        cfg = config(case)
        sc = cfg.build()
        robot, path = sc.robot, sc.path
        lim = {
            "acceleration": np.where(
                np.isfinite(robot.acceleration_limit), robot.acceleration_limit, 1e9
            ),
            "jerk": np.where(np.isfinite(robot.jerk_limit), robot.jerk_limit, 1e9),
        }
        rate = np.isfinite(robot.torque_rate_limit).any()
        if rate:
            lim["torque_rate"] = robot.torque_rate_limit
        t0 = time.perf_counter()
        star = topp_ra_time(robot, path, acceleration=lim["acceleration"])
        t1 = time.perf_counter()
        opt = collocation_time(
            robot, path, Limits.of(robot, **lim), grid=args.grid, torque_rate=rate
        )
        t2 = time.perf_counter()
        third, us3 = timed_run(cfg, sc)
        cfg2 = config(case, jerk=False)
        sc2 = cfg2.build()
        second, us2 = timed_run(cfg2, sc2)
        # The second order's commands measured against the full limits.
        second.robot = robot
        m2 = compute_metrics(second)
        for name, m, us, solve in (
            ("TOPP-RA T* (no jerk)", {"t_arrival": star.duration}, None, t1 - t0),
            ("collocation optimum", {"t_arrival": opt.duration}, None, t2 - t1),
            ("trajscale, third order", third.metrics, us3, None),
            ("paper's filter + guard, acc. limits", m2, us2, None),
        ):
            res = third if name.startswith("trajscale") else None
            if name.startswith("paper"):
                res = second
            rows.append((case, name, m, us, solve, res, robot, opt.duration))
        print(f"{case}: T* {star.duration:.4f} s, optimum {opt.duration:.4f} s")
    print_table(rows)
    return 0


def _usage(res, robot) -> tuple[str, str]:
    if res is None:
        return "-", "-"
    v = float((np.abs(res.q_dot) / robot.velocity_limit).max())
    tau = float((np.abs(res.tau) / robot.torque_limit).max())
    return f"{v:.4f}", f"{tau:.4f}"


def print_table(rows) -> None:
    head = (
        "| case | row | arrival [s] | / optimum | / T* | acceleration | jerk "
        "| torque rate | actual velocity | actual torque | update [us] |"
    )
    print(head)
    print("|" + "---|" * 11)
    stars = {}
    for case, name, m, _, _, _, _, _ in rows:
        if name.startswith("TOPP"):
            stars[case] = m["t_arrival"]
    for case, name, m, us, solve, res, robot, optimum in rows:
        t = m.get("t_arrival")

        def fmt(key, m=m):
            value = m.get(key)
            return "-" if value is None else f"{value:.3f}"

        v, tau = _usage(res, robot)
        arrival = "-" if t is None else f"{t:.4f}"
        ratio = "-" if t is None else f"{t / optimum:.4f}"
        ratio_star = "-" if t is None else f"{t / stars[case]:.4f}"
        cost = "-" if us is None else f"{us:.0f}"
        if solve is not None:
            cost = f"(solve {solve:.1f} s)"
        print(
            f"| {case} | {name} | {arrival} | {ratio} | {ratio_star} | "
            f"{fmt('acceleration_usage')} | {fmt('jerk_usage')} | "
            f"{fmt('torque_rate_usage')} | {v} | {tau} | {cost} |"
        )


if __name__ == "__main__":
    raise SystemExit(main())
