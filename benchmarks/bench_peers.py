"""trajscale next to its peers on a reference ten times too fast.

Run with ``python benchmarks/bench_peers.py`` (needs the ``bench`` extra:
``pip install -e ".[bench]"``, i.e. toppra and ruckig). One table, two cases:
the paper's Section IV robot and ellipse (``configs/paper_xy.yaml``) and a
Panda spline (the path, limits and gains of ``configs/panda_spline.yaml``).
The reference is ``r(t) = rate t`` held at ``x_final``: ``rate = 10`` rad/s
on the ellipse (the case of issue 6), ``10 x_final / T*`` on the Panda.

Rows:

* TOPP-RA: the offline minimum traversal time ``T*`` under the same joint
  velocity and torque limits (``_peers.toppra_min_time``; no closed loop).
  Its torque and velocity excesses are those of its own solution, sampled
  at ten instants per grid interval (on average), with the plant's model:
  RNEA plus the viscous friction, which TOPP-RA cannot model (its size is
  printed below the table, with the convergence of ``T*`` in the grid).
* trajscale, no guard: the paper's filter, ``trajscale.simulate``.
* trajscale, guard: ``trajscale.simulate(..., guard=True)``, the look-ahead
  velocity guard; "n/a" if this trajscale has none.
* Ruckig scaler: the same closed loop with a 1-DoF Ruckig re-planned every
  period from that period's bounds, targeting the path end at rest
  (``_peers.RuckigScaler`` documents the choices and the fallbacks).
* no scaling: the reference fed straight to the controller
  (``simulate(..., use_filter=False)``).

Columns: ``arrival``, the first instant ``x`` reaches ``x_final`` [s], and
its ratio to ``T*``; ``e_max``, the largest ``||Gamma(x_k) - q(t_k)||``
[m or rad]; the worst excess over the limits of the computed torque before
saturation [N or N m] and of the desired joint velocity ``Gamma'(x) xdot``
[m/s or rad/s] (0: never above); ``infeasible``, the periods whose bounds
are empty or where a limit could not be held (``FilterStatus.INFEASIBLE``;
for the Ruckig and unscaled rows, the empty intervals of the recorded
bounds), with the first one; ``loop``, wall time per period of the whole
closed loop (bounds, scaler, torque, plant); ``scaler``, wall
time per period of the scaler alone (``VSFilter.step`` replayed on the
row's recorded bounds, or ``RuckigScaler.step``); how the run ended. Each
online run lasts until the robot is at rest at the path end
(``_peers.at_rest``) or until ``3 T* + 2 s``; at the first non-finite value
the row stops there and says so.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import sys
import time
from dataclasses import dataclass

import numpy as np

import trajscale
from trajscale import Bounds, VSFilter
from trajscale._resources import configs_dir
from trajscale.config import load_config
from trajscale.timelaw import Linear

try:
    import _peers
except ImportError as exc:  # toppra or ruckig missing
    sys.exit(f"bench_peers needs the bench extra ({exc}): pip install -e '.[bench]'")

SPEEDUP = 10.0  # the reference is this many times too fast
GRID = 4000  # TOPP-RA grid intervals; T* is also solved on GRID // 2
SAMPLES_PER_INTERVAL = 10  # dense check of the TOPP-RA solution
CASES = (
    # name, config, reference rate [path units/s] (None: SPEEDUP x_final / T*)
    ("paper XY", "paper_xy.yaml", 10.0),
    ("Panda spline", "panda_spline.yaml", None),
)


@dataclass
class Row:
    """One line of the table; None prints as "-"."""

    name: str
    arrival: float | None = None
    e_max: float | None = None
    torque_excess: float | None = None
    velocity_excess: float | None = None
    infeasible: str | None = None
    loop_us: float | None = None
    scaler_us: float | None = None
    scaler_replayed_exactly: bool = True
    end: str = ""


def main() -> None:
    versions = ", ".join(
        f"{pkg} {importlib.metadata.version(pkg)}"
        for pkg in ("trajscale", "toppra", "ruckig", "pin", "numpy")
    )
    print(f"Peers on a reference {SPEEDUP:g}x too fast ({versions})")
    has_guard = "guard" in inspect.signature(trajscale.simulate).parameters
    tables, notes = [], []
    start = time.perf_counter()
    for name, file, rate in CASES:
        rows, case_notes, t_star = run_case(name, file, rate, has_guard)
        tables.append((name, t_star, rows))
        notes += case_notes
    print_table(tables)
    for line in notes:
        print(line)
    print(f"total {time.perf_counter() - start:.0f} s")


def run_case(name: str, file: str, rate: float | None, has_guard: bool):
    cfg = load_config(configs_dir() / file)
    sc = cfg.build()
    robot, path = sc.robot, sc.path
    gains = sc.gains
    period = cfg.controller.period
    units = robot.units()
    notes = [f"{name} ({', '.join(units)}):"]

    plan = _peers.toppra_min_time(robot, path, GRID)
    coarse = _peers.toppra_min_time(robot, path, GRID // 2)
    t_star = plan.duration
    check = _peers.check_plan(robot, plan, SAMPLES_PER_INTERVAL * GRID + 1)
    notes.append(
        f"  T* = {t_star:.5f} s on {GRID} grid intervals, {coarse.duration:.5f} s "
        f"on {GRID // 2} (difference {t_star - coarse.duration:+.2e} s); "
        f"solution sampled at {SAMPLES_PER_INTERVAL * GRID + 1} instants: "
        f"worst torque excess {check['torque_excess']:+.2e} {units[2]} "
        f"({check['torque_excess_rigid']:+.2e} without friction; friction at "
        f"most {check['friction']:.1e} {units[2]}, "
        f"{check['friction'] / robot.torque_limit.min():.1e} of the smallest "
        f"limit), worst velocity excess {check['velocity_excess']:+.2e} "
        f"{units[1]} (negative: a margin)"
    )
    rows = [
        Row(
            "TOPP-RA (offline)",
            arrival=t_star,
            torque_excess=max(0.0, check["torque_excess"]),
            velocity_excess=max(0.0, check["velocity_excess"]),
            end=f"offline, {GRID} intervals, solved in {plan.solve_time:.2f} s",
        )
    ]

    rate = SPEEDUP * path.x_final / t_star if rate is None else rate
    law = Linear(rate, path.x_final)
    cap = round((3.0 * t_star + 2.0) / period) * period
    notes.append(
        f"  reference r(t) = {rate:.4g} t held at {path.x_final:.4g} "
        f"(reaches it at {law.duration:.3f} s); online runs capped at {cap:.2f} s"
    )
    common = dict(
        **gains, period=period, duration=cap, max_step=cfg.simulation.max_step
    )

    def simulate(**options):
        return trajscale.simulate(robot, path, law, **common, **options)

    rows.append(filter_row("trajscale, no guard", lambda: simulate(), law, period))
    if has_guard:
        rows.append(
            filter_row("trajscale, guard", lambda: simulate(guard=True), law, period)
        )
    else:
        rows.append(Row("trajscale, guard", end="n/a (guard not available)"))
    ruckig_row, ruckig_note = run_ruckig(robot, path, common)
    rows.append(ruckig_row)
    notes.append(ruckig_note)
    rows.append(
        filter_row("no scaling", lambda: simulate(use_filter=False), law, period)
    )
    return rows, notes, t_star


def filter_row(name: str, run, law, period: float) -> Row:
    """A row from a ``trajscale.simulate`` run, cut at its first NaN."""
    try:
        res = run()
    except Exception as exc:  # a row reports the error, never crashes
        return Row(name, end=f"error: {type(exc).__name__}: {exc}")
    bad = _peers.first_nonfinite(res)
    if bad == 0:
        return Row(name, end="NaN at 0.000 s, stopped there")
    if bad is not None:
        res = _peers.truncated(res, bad)
    row = online_row(name, res)
    if res.use_filter:
        row.scaler_us, row.scaler_replayed_exactly = replay_filter(res, law, period)
    if bad is not None:
        row.end = f"NaN at {bad * period:.3f} s, stopped there"
    return row


def online_row(name: str, res) -> Row:
    m = res.metrics
    if res.use_filter:
        bits = res.status & int(trajscale.FilterStatus.INFEASIBLE)
    else:
        bits = np.array(
            [
                _peers.infeasible_bits(lo, hi)
                for lo, hi in zip(res.acc_min, res.acc_max, strict=True)
            ]
        ) & int(trajscale.FilterStatus.INFEASIBLE)
    hits = np.flatnonzero(bits)
    infeasible = f"{hits.size} from {res.t[hits[0]]:.3f} s" if hits.size else "0"
    rest = _peers.rest_time(res)
    return Row(
        name,
        arrival=m["t_arrival"],
        e_max=m["e_max"],
        torque_excess=m["torque_excess"],
        velocity_excess=m["velocity_excess"],
        infeasible=infeasible,
        loop_us=m["us_per_period"],
        end=f"at rest at {rest:.3f} s" if rest is not None else "cap, not at rest",
    )


def replay_filter(res, law, period: float) -> tuple[float, bool]:
    """us per ``VSFilter.step`` on the run's recorded references and bounds.

    Returns:
        The time per step [us], and whether the replay reproduced the run's
        ``x`` exactly (the guard's stop at the path end, for one, is not
        replayed).
    """
    n = res.t.size
    r = [law.r(k * period) for k in range(n + 1)]
    r_dot = [(r[k + 1] - r[k]) / period for k in range(n)]
    bounds = [
        Bounds(lo, hi, 0.0, vh)
        for lo, hi, vh in zip(
            res.acc_min.tolist(),  # Python floats, as in the run
            res.acc_max.tolist(),
            res.vel_max.tolist(),
            strict=True,
        )
    ]
    f = VSFilter(period)
    xs = np.empty(n)
    for k in range(n):
        xs[k] = f.x
        f.step(r[k], r_dot[k], bounds[k])
    f = VSFilter(period)
    step = f.step
    start = time.perf_counter()
    for k in range(n):
        step(r[k], r_dot[k], bounds[k])
    us = 1e6 * (time.perf_counter() - start) / max(1, n)
    return us, bool(np.array_equal(xs, res.x))


def run_ruckig(robot, path, common) -> tuple[Row, str]:
    name = "Ruckig scaler"
    try:
        run = _peers.simulate_ruckig(robot, path, **common)
    except Exception as exc:  # a row reports the error, never crashes
        return Row(name, end=f"error: {type(exc).__name__}: {exc}"), ""
    steps = run.result.t.size
    if steps == 0:
        return Row(name, end="NaN at 0.000 s, stopped there"), ""
    row = online_row(name, run.result)
    row.scaler_us = 1e6 * run.scaler.step_time / max(1, steps)
    if run.nan_at is not None:
        row.end = f"NaN at {run.nan_at:.3f} s, stopped there"
    note = (
        f"  Ruckig scaler: {steps} periods, {run.scaler.mirrored} planned with a "
        f"mirrored acceleration limit (bounds excluding 0), {run.scaler.errors} "
        "Ruckig errors (braked instead)"
    )
    return row, note


def print_table(tables) -> None:
    head = (
        f"{'case':13s} {'row':20s} {'arrival [s]':>11s} {'/T*':>6s} "
        f"{'e_max':>9s} {'tau excess':>10s} {'qdot exc.':>9s} "
        f"{'infeasible':>18s} {'loop [us]':>9s} {'scaler [us]':>11s}  end of run"
    )
    print(head)
    print("-" * len(head))
    for case, t_star, rows in tables:
        for row in rows:
            ratio = None if row.arrival is None else row.arrival / t_star
            scaler = _fmt(row.scaler_us, ".2f")
            if not row.scaler_replayed_exactly:
                scaler += "*"
            print(
                f"{case:13s} {row.name:20s} {_fmt(row.arrival, '.3f'):>11s} "
                f"{_fmt(ratio, '.3f'):>6s} {_fmt(row.e_max, '.3e'):>9s} "
                f"{_fmt(row.torque_excess, '.3g'):>10s} "
                f"{_fmt(row.velocity_excess, '.3g'):>9s} "
                f"{row.infeasible or '-':>18s} {_fmt(row.loop_us, '.0f'):>9s} "
                f"{scaler:>11s}  {row.end}"
            )
    print(
        "Units per case below (position, velocity, torque). *: the replay of "
        "VSFilter.step did not reproduce the run's x exactly."
    )


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


if __name__ == "__main__":
    main()
