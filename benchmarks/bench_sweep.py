"""Sweeps: serial, two worker processes, a two-process LocalCluster; memory.

``python benchmarks/bench_sweep.py`` (needs the ``sweep`` extra; about ten
minutes on two cores):

1. Speed. The bundled ``panda_payload`` sweep (200 runs of panda_line, 2 s
   simulated each: a payload, a mass error and a noise seed drawn, without
   and with the margins), in this process (``workers=1``), on two worker
   processes forked from this one (``workers=2``, the default backend) and
   on a LocalCluster of two single-threaded processes started by the sweep
   (``workers=2, backend="dask"``), each timed whole: start, checks, runs,
   the file written; ``--repeats`` times, interleaved, so each backend sees
   the same load. The tables must be equal but for the measured times.
   Each run's time is its wall time in its process and its CPU time (the
   thread's: the wall time less the waits for a core, which the other
   helpers' load on this machine adds). The workers' time not in a run is
   ``(runs phase x workers - sum of run times) / runs`` (the tail, where
   one worker waits for the other's last run, counts in it). Right after
   the pool, two plain serial sweeps of half the runs each are started
   together as new processes: what this machine gives two processes that
   share nothing, the ceiling of any two workers here.

2. Memory. 10 000 runs of paper_xy of 5 ms simulated each (a payload mass
   drawn), on a two-process LocalCluster, results to a Parquet file. The
   resident memory of this process (the sweep's client) is sampled every
   0.1 s, and that of the workers at each tenth of the runs; flat memory
   is the same resident size at 10 % and at 100 % of the runs.

``--quick`` runs 20 and 1000 instead, to try the script.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time

import pandas as pd

from trajscale.sweeps import load_sweep, sweep
from trajscale.sweeps.table import TIMING_COLUMNS


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of a process [MB], from /proc."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


class Sampler(threading.Thread):
    """This process's resident memory every ``every`` seconds."""

    def __init__(self, every: float = 0.1):
        super().__init__(daemon=True)
        self.every, self.samples, self.stop = every, [], threading.Event()

    def run(self):
        while not self.stop.is_set():
            self.samples.append((time.perf_counter(), rss_mb()))
            self.stop.wait(self.every)


def cpu_seconds() -> float:
    """CPU time of this process and of its children that ended [s]."""
    me, kids = (
        resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


class Clock:
    """Progress callback: the runs phase's elapsed time, at its end."""

    def __init__(self):
        self.first = None
        self.elapsed = 0.0

    def __call__(self, p):
        if self.first is None:
            self.first = time.perf_counter()
        self.elapsed = p.elapsed


BACKENDS = (
    ("serial (workers=1)", {"workers": 1}),
    ("processes, 2 (the default)", {"workers": 2}),
    ("LocalCluster, 2 processes", {"workers": 2, "backend": "dask"}),
)


PLAIN = "two plain serial processes side by side, half the runs each"
HALF = """
import sys
from trajscale.sweeps import sweep
r = sweep("panda_payload", workers=1, limit=int(sys.argv[1]))
print(r.cpu_time / r.ran)
"""


def side_by_side(runs: int) -> tuple[float, float]:
    """Two serial sweeps of half the runs, new processes started together.

    What this machine gives two processes that share nothing: the ceiling
    of any two workers here (imports and the build included, as a sweep's).

    Returns:
        The wall time of both [s] and the mean CPU time of a run in them [s].
    """
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    start = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", HALF, str(runs // 2)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    cpu = [float(p.communicate()[0].split()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    return time.perf_counter() - start, sum(cpu) / len(cpu)


def speed(runs: int, repeats: int) -> None:
    spec = load_sweep("panda_payload")
    assert len(spec) == 200
    limit = None if runs >= 200 else runs
    figures: dict[str, list[dict]] = {label: [] for label, _ in BACKENDS}
    tables = {}
    ceiling: list[float] = []
    plain_cpu: list[float] = []
    for repeat in range(repeats):  # interleaved: the same load for each
        for label, where in BACKENDS:
            clock = Clock()
            cpu = cpu_seconds()
            start = time.perf_counter()
            r = sweep("panda_payload", limit=limit, progress=clock, **where)
            wall = time.perf_counter() - start
            cpu = cpu_seconds() - cpu
            t = r.table
            tables[label] = t
            figures[label].append(
                {
                    "wall": wall,
                    "start": clock.first - start,
                    "runs": clock.elapsed,
                    "mean": t["run_time"].mean(),
                    "max": t["run_time"].max(),
                    "cpu": r.cpu_time / r.ran,
                    "overhead": 1e3
                    * (clock.elapsed * where["workers"] - r.run_time)
                    / r.ran,
                    "total_cpu": cpu,
                    "builds": r.builds,
                    "load": os.getloadavg()[0],
                }
            )
            print(
                f"repeat {repeat + 1}, {label}: {wall:.1f} s, {len(t)} runs, "
                f"load {os.getloadavg()[0]:.1f}",
                flush=True,
            )
            if where == {"workers": 2}:  # next to the pool: the same load
                side, side_cpu = side_by_side(len(t))
                ceiling.append(side)
                plain_cpu.append(side_cpu)
                print(f"repeat {repeat + 1}, {PLAIN}: {side:.1f} s", flush=True)
    reference = tables[BACKENDS[0][0]].drop(columns=list(TIMING_COLUMNS))
    for t in tables.values():
        pd.testing.assert_frame_equal(
            reference, t.drop(columns=list(TIMING_COLUMNS)), check_exact=True
        )
    print("tables equal (but for the measured times)")
    serial = figures[BACKENDS[0][0]]

    def cell(label, name, fmt, ratio=None):
        values = [f[name] for f in figures[label]]
        text = " / ".join(format(v, fmt) for v in values)
        if ratio is not None:
            rs = [ratio(f, s) for f, s in zip(figures[label], serial, strict=True)]
            text += " (" + " / ".join(f"{x:.2f}" for x in rs) + ")"
        return text

    print(f"\n{len(reference)} runs, {repeats} repeat(s) (a / b: each repeat)")
    print("| | " + " | ".join(label for label, _ in BACKENDS) + " |")
    print("|---|" + "---:|" * len(BACKENDS))
    rows = (
        (
            "whole sweep [s] (speed-up)",
            "wall",
            ".1f",
            lambda f, s: s["wall"] / f["wall"],
        ),
        ("start and checks, to the first run [s]", "start", ".2f", None),
        ("runs phase [s]", "runs", ".1f", None),
        (
            "mean run time [s] (x serial)",
            "mean",
            ".3f",
            lambda f, s: f["mean"] / s["mean"],
        ),
        ("longest run [s]", "max", ".3f", None),
        (
            "mean CPU time of a run [s] (x serial)",
            "cpu",
            ".3f",
            lambda f, s: f["cpu"] / s["cpu"],
        ),
        ("workers' time not in a run, per run [ms]", "overhead", ".1f", None),
        ("CPU time of every process, whole sweep [s]", "total_cpu", ".1f", None),
        ("scenarios built, all processes", "builds", "d", None),
        ("load average (1 min) after", "load", ".1f", None),
    )
    for name, key, fmt, ratio in rows:
        cells = [cell(label, key, fmt, ratio) for label, _ in BACKENDS]
        print(f"| {name} | " + " | ".join(cells) + " |")
    speedups = [s["wall"] / c for s, c in zip(serial, ceiling, strict=True)]
    print(
        f"\n{PLAIN}: "
        + " / ".join(f"{c:.1f}" for c in ceiling)
        + " s, a speed-up of "
        + " / ".join(f"{x:.2f}" for x in speedups)
        + " over the serial sweep (this machine's ceiling for two workers); "
        + "mean CPU time of a run in them "
        + " / ".join(
            f"{c:.3f} s ({c / s['cpu']:.2f} x serial)"
            for c, s in zip(plain_cpu, serial, strict=True)
        )
    )


def memory(runs: int) -> None:
    from distributed import Client, LocalCluster

    spec = {
        "name": "memory",
        "base": "paper_xy",
        "set": {"simulation.duration": 0.005},
        "random": {
            "count": runs,
            "seed": 1,
            "values": {"simulation.plant.payload.mass": {"uniform": [0.1, 2.0]}},
        },
    }
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
    )
    client = Client(cluster)
    client.run(lambda: __import__("trajscale.scaling"))
    marks = []

    def progress(p):
        if p.done * 10 >= (len(marks) + 1) * p.total:
            workers = client.run(lambda: rss_mb())
            marks.append((p.done, rss_mb(), sorted(workers.values())))

    sampler = Sampler()
    before = rss_mb()
    sampler.start()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "memory.parquet")
        r = sweep(spec, client=client, out=out, progress=progress)
        size = os.path.getsize(out)
    wall = time.perf_counter() - start
    sampler.stop.set()
    sampler.join()
    after = rss_mb()
    client.close()
    cluster.close()
    peak = max(m for _, m in sampler.samples)
    print(
        f"\n{len(r.table)} runs in {wall:.1f} s ({1e3 * wall / runs:.1f} ms a run), "
        f"file {size / 1e6:.2f} MB"
    )
    print(
        f"client before the sweep {before:.0f} MB, peak {peak:.0f} MB, "
        f"after (table read back) {after:.0f} MB"
    )
    print("| runs done | client RSS [MB] | workers' RSS [MB] |")
    print("|---:|---:|---|")
    for done, client_mb, workers in marks:
        shown = ", ".join(f"{w:.0f}" for w in workers)
        print(f"| {done} | {client_mb:.0f} | {shown} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 and 1000 runs")
    ap.add_argument("--only", choices=("speed", "memory"))
    ap.add_argument("--repeats", type=int, default=2, help="speed: interleaved runs")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    if args.only != "memory":
        speed(20 if args.quick else 200, args.repeats)
    if args.only != "speed":
        memory(1000 if args.quick else 10_000)
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
