"""The velocity guard's memory and time against its grid (issue 22).

``python benchmarks/bench_guard.py [--grids 10000 100000 1000000]``: for
each grid, a fresh Python process builds ``VelocityGuard`` of the paper's
robot on its ellipse (``configs/paper_xy_guard.yaml``: the 2-joint
prismatic robot, viscous friction, so the friction passes run) and
reports:

* the peak of the memory Python and numpy allocate while it builds
  (``tracemalloc``, the build's own: what was allocated before is left
  out), in MB and bytes a grid point;
* the growth of the process's peak resident size (``ru_maxrss``) over its
  size before the build, which counts Pinocchio's C++ allocations too;
* what the guard keeps once built (``tracemalloc``, current);
* the build time [s].

Must hold (issue 22): a grid of 10^6 points within 100 MB.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time, tracemalloc
from trajscale import load_config
from trajscale._resources import configs_dir
from trajscale.guard import VelocityGuard

grid = int(sys.argv[1])
sc = load_config(configs_dir() / "paper_xy_guard.yaml").build()
robot, path = sc.robot, sc.path
VelocityGuard(robot, path, grid=100)  # every import and first call done

def rss_mb():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024

before = rss_mb()
peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
tracemalloc.start()
start = time.perf_counter()
guard = VelocityGuard(robot, path, grid=grid)
elapsed = time.perf_counter() - start
kept, peak = tracemalloc.get_traced_memory()
tracemalloc.stop()
peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({
    "grid": grid, "peak": peak / 1e6, "kept": kept / 1e6, "time": elapsed,
    "rss_growth": peak_rss - max(before, peak_before), "rss_before": before,
    "s_max_end": float(guard.s_max[grid // 2]),
}))
"""


def measure(grid: int) -> dict:
    """One guard of ``grid`` intervals built in a fresh process."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(grid)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(out.splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--grids", type=int, nargs="+", default=[10_000, 100_000, 1_000_000]
    )
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    print("| grid points | build peak [MB] | [B a point] | kept [MB] |", end=" ")
    print("peak RSS growth [MB] | build [s] |")
    print("|---:|---:|---:|---:|---:|---:|")
    for grid in args.grids:
        r = measure(grid)
        print(
            f"| {grid + 1} | {r['peak']:.1f} | {1e6 * r['peak'] / (grid + 1):.0f} | "
            f"{r['kept']:.1f} | {r['rss_growth']:.1f} | {r['time']:.2f} |",
            flush=True,
        )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
