"""Local sweeps on a pool of worker processes started from this one.

The runs of a sweep on this machine do not need a scheduler: this process
checks every config (and builds each scenario once, as a serial sweep does),
then starts one worker process per core by ``fork`` where the platform has
it. A forked worker starts in milliseconds with everything this process has
imported and built: no imports, no builds, and nothing of a scenario is
pickled. Where there is no ``fork`` (Windows, or a process that must not
fork), the workers are spawned: they import trajscale and build each
scenario once, in their first run of it.

Each worker holds at most :data:`RUNS_PER_WORKER` runs (the one it runs and
the next), gets each run's varied values only (the base config is installed
once per worker, :func:`trajscale.sweeps.cases.install`) and sends back the
run's row. A worker that dies is replaced; the run it was running is given
to another worker up to :data:`ALLOWED_FAILURES` times (Dask's
``allowed-failures``), then written as a ``failed`` row; the run it held
next goes back to the queue. Each death is reported.

A worker's memory is kept from churning (issue 22, profiled in the
worker): this process's objects are moved out of the garbage collector's
reach before each fork (:func:`gc.freeze`), so a worker's collections do not
pass over, and copy, every page it shares with this process; and a worker
keeps the memory its runs free instead of giving it back to the system and
faulting it in again in its next run (:func:`keep_freed_memory`). Measured
while every panda_payload run built its velocity guard anew (before
``VelocityGuard.cached`` was keyed on the model): 2200 page faults a run on
a worker (8 ms of system time) against 580 serially, 11 with both (after
a worker's first run: 3000, the pages it shares and writes first). Runs
that build nothing: 17 a run serially, 26 to 31 on a worker either way.

Measured against a two-process ``LocalCluster`` on two cores (issue 22,
``benchmarks/bench_sweep.py``): see that benchmark's output.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import gc
import multiprocessing
import os
import signal
import sys
import uuid
from multiprocessing.connection import wait

from . import cases
from .cases import RunOptions, check_here

__all__ = [
    "ALLOWED_FAILURES",
    "KEEP_BYTES",
    "RUNS_PER_WORKER",
    "Pool",
    "keep_freed_memory",
    "start_method",
]

#: Runs a worker holds at once: the one it runs and the next, so it never
#: waits for this process between two runs.
RUNS_PER_WORKER = 2
#: Deaths of a worker a run may cause before it is a ``failed`` row (as
#: Dask's ``distributed.scheduler.allowed-failures``, 3 by default).
ALLOWED_FAILURES = 3
#: How long a worker has to leave when asked [s].
JOIN_SECONDS = 5.0
#: A worker's ``malloc`` serves blocks up to this size from its heap, and
#: keeps up to this much freed at the heap's top [bytes] (glibc's
#: ``M_MMAP_THRESHOLD``, its largest automatic value, and ``M_TRIM_THRESHOLD``).
KEEP_BYTES = 32 * 1024 * 1024

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's <malloc.h>


def keep_freed_memory() -> bool:
    """Make this process's ``malloc`` keep the memory it frees (glibc only).

    By default glibc gives large freed blocks back to the system and each
    next run of a sweep faults them in again, zeroed page by page (1500
    page faults a run in a worker, when each run built a velocity guard).
    Called in a worker only: it keeps its peak heap, up to
    :data:`KEEP_BYTES` more at the top.

    Returns:
        Whether it was set (``False`` without glibc's ``mallopt``).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return all(
        mallopt(option, KEEP_BYTES) == 1
        for option in (_M_MMAP_THRESHOLD, _M_TRIM_THRESHOLD)
    )


def start_method() -> str:
    """``"fork"`` where the platform has it (Linux), else ``"spawn"``.

    macOS has ``fork`` but its system libraries do not survive it (Python
    spawns there by default): spawn. ``TRAJSCALE_SWEEP_START`` (``fork``,
    ``forkserver`` or ``spawn``) overrides.
    """
    chosen = os.environ.get("TRAJSCALE_SWEEP_START")
    methods = multiprocessing.get_all_start_methods()
    if chosen in methods:
        return chosen
    return "fork" if "fork" in methods and sys.platform.startswith("linux") else "spawn"


def _serve(conn, sweep_id: str, base, options: RunOptions) -> None:
    """A worker: run what comes, send each run's result back, in order."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is this process's
    keep_freed_memory()
    cases.install(sweep_id, base, options)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        index, assignments = message
        conn.send((index, cases.run_installed(sweep_id, assignments)))


class _Worker:
    """A worker process, its end of the pipe and the runs it holds, in order."""

    def __init__(self, context, sweep_id: str, base, options: RunOptions) -> None:
        self.conn, child = context.Pipe()
        self.process = context.Process(
            target=_serve,
            args=(child, sweep_id, base, options),
            name="trajscale-sweep-worker",
            daemon=True,
        )
        # The objects this process has are the worker's too: out of its
        # collector's reach, whose passes would copy every page they sit on.
        frozen = context.get_start_method() == "fork"
        if frozen:
            gc.freeze()
        try:
            self.process.start()
        finally:
            if frozen:
                gc.unfreeze()
        child.close()
        self.held: collections.deque[int] = collections.deque()

    def stop(self, force: bool = False) -> None:
        with contextlib.suppress(OSError, ValueError):
            if not force:
                self.conn.send(None)
        self.process.join(0 if force else JOIN_SECONDS)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(JOIN_SECONDS)
        with contextlib.suppress(OSError):
            self.conn.close()


class Pool:
    """Runs a sweep on worker processes of this machine.

    An executor of :func:`trajscale.sweeps.run.sweep`, as its Dask one.

    Args:
        workers: Worker processes (default: one per core).
        say: Called with a line of news (the workers, a worker lost).
        method: The ``multiprocessing`` start method (default:
            :func:`start_method`).
    """

    dashboard = None

    def __init__(self, workers: int | None, say, method: str | None = None) -> None:
        self.n = workers or os.cpu_count() or 1
        self.say = say
        self.method = method or start_method()
        self.context = multiprocessing.get_context(self.method)
        self.sweep_id = f"pool-{uuid.uuid4().hex[:8]}"
        self.builds = 0
        self.lost: list[str] = []
        self._workers: list[_Worker] = []

    def check(self, sw, groups: dict[str, int], options: RunOptions) -> list[str]:
        """Check one run per build signature here (its scenario kept)."""
        names, built = check_here(sw, groups, options)
        self.builds += built
        return names

    def run(self, todo: list[int], sw, options: RunOptions, runner) -> None:
        """Run ``todo`` (run indices) on the workers; each row to ``runner``."""
        if not todo:
            return
        queue = collections.deque(todo)
        deaths: collections.Counter[int] = collections.Counter()
        args = (self.sweep_id, sw.base, options)
        self._workers = [
            _Worker(self.context, *args) for _ in range(min(self.n, len(todo)))
        ]
        self.say(
            f"{len(self._workers)} worker process"
            f"{'es' * (len(self._workers) != 1)} on this machine ({self.method})"
        )
        while True:
            for k in range(len(self._workers)):
                while queue and len(self._workers[k].held) < RUNS_PER_WORKER:
                    w, index = self._workers[k], queue.popleft()
                    try:
                        w.conn.send((index, sw.assignments(index)))
                    except OSError:  # it died: the run back first, then the next
                        queue.appendleft(index)
                        self._replace(w, queue, deaths, runner, args)
                        continue
                    w.held.append(index)
            busy = [w for w in self._workers if w.held]
            if not busy:
                return
            handles = [w.conn for w in busy] + [w.process.sentinel for w in busy]
            ready = set(wait(handles))
            for w in busy:
                if (w.conn in ready or w.process.sentinel in ready) and (
                    not self._receive(w, runner) or not w.process.is_alive()
                ):
                    self._replace(w, queue, deaths, runner, args)

    def _receive(self, w: _Worker, runner) -> bool:
        """Every result a worker has sent; ``False`` if its pipe is closed."""
        try:
            while w.conn.poll():
                index, result = w.conn.recv()
                w.held.popleft()
                runner(index, result)
        except (EOFError, OSError):
            return False
        return True

    def _replace(self, w: _Worker, queue, deaths, runner, args) -> None:
        """A worker died: its run struck, the next one queued again, a new worker."""
        w.process.join(JOIN_SECONDS)
        code = w.process.exitcode
        held = list(w.held)
        w.held.clear()
        w.stop(force=True)
        self._workers[self._workers.index(w)] = _Worker(self.context, *args)
        if not held:
            return
        running, rest = held[0], held[1:]
        deaths[running] += 1
        queue.extendleft(reversed(rest))
        line = (
            f"worker {w.process.pid} died (exit code {code}) while it held run "
            f"{running}: "
        )
        if deaths[running] > ALLOWED_FAILURES:
            line += f"it killed {deaths[running]} workers, a failed row"
            runner(
                running,
                {
                    "status": "failed",
                    "error": f"KilledWorker: run {running} killed "
                    f"{deaths[running]} worker processes (last exit code {code})",
                    "metrics": {},
                    "run_time": None,
                },
            )
        else:
            line += "given to another worker"
            queue.appendleft(running)
        self.lost.append(line)
        self.say(line)

    def cancel(self) -> None:
        for w in self._workers:
            w.stop(force=True)
        self._workers = []

    def processes(self, runner) -> int:
        return len(runner.pids)

    def close(self) -> None:
        for w in self._workers:
            w.stop()
        self._workers = []
