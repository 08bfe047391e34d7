"""Cost of the ATLS filter: microseconds per ``VSFilter.step`` call.

Run with ``python benchmarks/bench_filter.py``. Prints, for a few regimes,
the median over several runs of the time per call of ``VSFilter.step`` (the
compiled kernel where it is built: ``trajscale.filter.IMPLEMENTATION``) and
of the offline ``filter_reference`` per sample, each next to its ratio to
baselines measured in the same run: the pure-Python law (``PyVSFilter``,
``py_filter_reference``), a bare Python double-integrator update (the floor
any pure-Python filter pays) and the literal transcription of the paper's
equations used by the tests (``tests/reference_vsf.py``).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

from trajscale import Bounds, VSFilter, filter_reference
from trajscale import filter as vsf
from trajscale.filter import PyVSFilter, py_filter_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import reference_vsf  # noqa: E402

T = 1e-3
N = 20000
RUNS = 7


def scenario(name):
    """Reference arrays and bounds for one regime."""
    t = np.arange(N) * T
    b = Bounds(-2.0, 1.0, 0.0, 0.5)
    if name == "tracking (locked on r)":
        r = 0.3 * t
    elif name == "velocity-limited (r too fast)":
        r = 0.9 * t
    elif name == "jumps (bang-bang transients)":
        r = 0.2 * t + 0.5 * (np.floor(t / 2.0) % 2)
    elif name == "outside the domain (U- > 0)":
        b = Bounds(0.5, 1.0, 0.0, 0.5)
        r = 0.3 * t
    rd = np.r_[np.diff(r) / T, 0.0]
    return r.tolist(), rd.tolist(), b


def time_step(r, rd, b, cls=VSFilter):
    f = cls(T)
    step = f.step
    t0 = time.perf_counter()
    for k in range(N):
        step(r[k], rd[k], b)
    return (time.perf_counter() - t0) / N


def time_bare(r, rd, b):
    """A double integrator and nothing else: x += T xd + T^2/2 u."""
    state = [0.0, 0.0]

    def step(r, rd, b):
        u = b.acc_max if r > state[0] else b.acc_min
        state[0] += T * state[1] + 0.5 * T * T * u
        state[1] += T * u
        return u

    t0 = time.perf_counter()
    for k in range(N):
        step(r[k], rd[k], b)
    return (time.perf_counter() - t0) / N


def time_literal(r, rd, b):
    x = xd = 0.0
    args = b.as_tuple()
    t0 = time.perf_counter()
    for k in range(N):
        u = reference_vsf.control(T, x, xd, r[k], rd[k], *args)
        x, xd = reference_vsf.advance(T, x, xd, u)
    return (time.perf_counter() - t0) / N


def time_offline(r, rd, b, fn=filter_reference):
    r, rd = np.asarray(r), np.asarray(rd)
    t0 = time.perf_counter()
    fn(r, rd, b, T)
    return (time.perf_counter() - t0) / N


def median_us(fn, *args):
    return statistics.median(fn(*args) for _ in range(RUNS)) * 1e6


def main():
    print(
        f"VSFilter.step ({vsf.IMPLEMENTATION}), {N} calls per run, median of "
        f"{RUNS} runs, Python {sys.version.split()[0]}"
    )
    head = (
        f"{'regime':32s} {'step [us]':>10s} {'Python [us]':>12s} {'x Python':>9s} "
        f"{'bare [us]':>10s} {'x bare':>7s} {'literal [us]':>13s} "
        f"{'offline [ns]':>13s} {'x Python':>9s}"
    )
    print(head)
    print("-" * len(head))
    for name in (
        "tracking (locked on r)",
        "velocity-limited (r too fast)",
        "jumps (bang-bang transients)",
        "outside the domain (U- > 0)",
    ):
        r, rd, b = scenario(name)
        step = median_us(time_step, r, rd, b)
        py = median_us(time_step, r, rd, b, PyVSFilter)
        offline = median_us(time_offline, r, rd, b)
        offline_py = median_us(time_offline, r, rd, b, py_filter_reference)
        bare = median_us(time_bare, r, rd, b)
        lit = (
            f"{median_us(time_literal, r, rd, b):13.2f}"
            if b.in_domain
            else f"{'n/a':>13s}"
        )
        print(
            f"{name:32s} {step:10.3f} {py:12.2f} {step / py:9.3f} {bare:10.2f} "
            f"{step / bare:7.2f} {lit} {offline * 1e3:13.1f} "
            f"{offline / offline_py:9.4f}"
        )


if __name__ == "__main__":
    main()
