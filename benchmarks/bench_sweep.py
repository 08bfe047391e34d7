"""Sweeps: serial against a two-process LocalCluster, and memory over 10 000 runs.

``python benchmarks/bench_sweep.py`` (needs the ``sweep`` extra; about six
minutes on two cores):

1. Speed. The bundled ``panda_payload`` sweep (200 runs of panda_line, 2 s
   simulated each: a payload, a mass error and a noise seed drawn, without
   and with the margins), once in this process (``workers=1``, no Dask) and
   once on a LocalCluster of two single-threaded processes started by the
   sweep (``workers=2``), each timed whole: start, checks, runs, the file
   written. The tables must be equal but for the measured times. The
   per-run overhead of Dask is the workers' time not spent in a run, over
   the runs phase: ``(elapsed x workers - sum of run times) / runs``, as a
   fraction of the mean run time (the tail, where one worker waits for the
   other's last run, counts in it).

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


class Clock:
    """Progress callback: the runs phase's elapsed time, at its end."""

    def __init__(self):
        self.first = None
        self.elapsed = 0.0

    def __call__(self, p):
        if self.first is None:
            self.first = time.perf_counter()
        self.elapsed = p.elapsed


def speed(runs: int) -> None:
    spec = load_sweep("panda_payload")
    assert len(spec) == 200
    limit = None if runs >= 200 else runs
    results = {}
    for label, workers in (
        ("serial (workers=1, no Dask)", 1),
        ("LocalCluster, 2 processes", 2),
    ):
        clock = Clock()
        start = time.perf_counter()
        r = sweep("panda_payload", workers=workers, limit=limit, progress=clock)
        wall = time.perf_counter() - start
        t = r.table
        results[label] = (wall, clock, t, workers, clock.first - start)
        print(f"{label}: {wall:.1f} s, {len(t)} runs", flush=True)
    (
        (serial_label, (s_wall, s_clock, s_table, _, s_start)),
        (
            dask_label,
            (d_wall, d_clock, d_table, n, d_start),
        ),
    ) = results.items()
    pd.testing.assert_frame_equal(
        s_table.drop(columns=list(TIMING_COLUMNS)),
        d_table.drop(columns=list(TIMING_COLUMNS)),
        check_exact=True,
    )
    print("tables equal (but for the measured times)")
    s_mean = s_table["run_time"].mean()
    d_mean = d_table["run_time"].mean()
    busy = d_table["run_time"].sum()
    overhead = (d_clock.elapsed * n - busy) / len(d_table)
    print()
    print(f"| {len(d_table)} runs | {serial_label} | {dask_label} |")
    print("|---|---:|---:|")
    print(f"| whole sweep [s] | {s_wall:.1f} | {d_wall:.1f} |")
    print(f"| start and checks, to the first run [s] | {s_start:.1f} | {d_start:.1f} |")
    print(f"| runs phase [s] | {s_clock.elapsed:.1f} | {d_clock.elapsed:.1f} |")
    print(f"| mean run time [s] | {s_mean:.3f} | {d_mean:.3f} |")
    print(f"| speed-up, whole sweep | 1 | {s_wall / d_wall:.2f} |")
    print(
        f"| Dask overhead per run [ms] (% of a run) | - | {1e3 * overhead:.1f} "
        f"({100 * overhead / d_mean:.1f} %) |"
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
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    if args.only != "memory":
        speed(20 if args.quick else 200)
    if args.only != "speed":
        memory(1000 if args.quick else 10_000)
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
