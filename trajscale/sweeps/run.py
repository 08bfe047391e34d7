"""Running a sweep: every run checked, then run on workers or in this process.

:func:`sweep` loads the sweep, checks every run's config (each parsed, and
built once for each distinct thing the build checks), then runs those not
yet in the result file, on:

- worker processes of this machine, one per core, started from this one
  after the checks (the default, ``backend="processes"``:
  :mod:`trajscale.sweeps.pool`, no Dask);
- a :class:`distributed.LocalCluster` of one single-threaded process per
  core (``backend="dask"``, with its dashboard);
- an existing Dask cluster: a ``scheduler`` address or a ``client``;
- this process alone (``workers=1``).

At most a few runs per worker are handed out at a time, and each row goes
to disk as it comes (:mod:`trajscale.sweeps.table`), so memory does not
grow with the number of runs. A worker that dies is replaced and its run
given to another (up to Dask's ``allowed-failures``, 3 by default; beyond,
the run is a ``failed`` row), and each death is reported. Dask
(:mod:`trajscale.sweeps.cluster`) and pandas are imported when a sweep
needs them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ConfigError, TrajscaleError
from .cases import (
    RunOptions,
    build_signature,
    check_here,
    parse_config,
    run_case,
)
from .cluster import import_dask
from .spec import Sweep, case_key, load_sweep
from .table import TIMING_COLUMNS, ResultStore, import_table_libraries, read_table

__all__ = [
    "SweepInterrupted",
    "SweepProgress",
    "SweepResult",
    "BACKENDS",
    "import_dask",
    "sweep",
]

#: Where a local sweep runs (``workers`` > 1, no scheduler or client).
BACKENDS = ("processes", "dask")


@dataclass(frozen=True)
class SweepProgress:
    """Where a sweep is, for a progress bar.

    Attributes:
        total: Runs to do now (those already in the file left out).
        done: Runs finished now.
        failed: Of those, the ones that did not run (``error`` or ``failed``).
        elapsed: Time since the first run was handed out [s].
    """

    total: int
    done: int
    failed: int
    elapsed: float

    @property
    def eta(self) -> float | None:
        """Time left at the rate so far [s], ``None`` before the first run ends."""
        if self.done == 0:
            return None
        return (self.total - self.done) * self.elapsed / self.done


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the result file holds every run finished.

    Attributes:
        path: The result file (``None`` without one).
        done: Runs in it.
        total: Runs of the sweep (within the limit).
    """

    def __init__(self, path: Path | None, done: int, total: int) -> None:
        super().__init__(f"{done} of {total} runs in {path}")
        self.path, self.done, self.total = path, done, total


@dataclass
class SweepResult:
    """What a sweep did.

    Attributes:
        sweep: The :class:`~trajscale.sweeps.spec.Sweep`.
        table: One row per run (pandas DataFrame), sorted by run index.
        path: The result file, ``None`` if none was asked for.
        total: Runs of the sweep within the limit.
        ran: Runs run now.
        resumed: Runs found done in the result file.
        builds: Scenarios built (robot, path, time-law, gains), checks and
            runs, in every process.
        processes: Processes that ran cases.
        wall_time: The whole sweep, checks included [s].
        dashboard: The Dask dashboard's address, if there was one.
        lost_workers: A line per worker that died during the sweep.
        repeated: Runs whose config is another run's (the same values twice).
        run_time: The runs run now, their times added [s].
        cpu_time: The CPU time of the runs run now, added: ``run_time``
            less the time they waited for a core [s].
    """

    sweep: Sweep
    table: Any
    path: Path | None
    total: int
    ran: int
    resumed: int
    builds: int
    processes: int
    wall_time: float
    dashboard: str | None = None
    lost_workers: list[str] = field(default_factory=list)
    repeated: int = 0
    run_time: float = 0.0
    cpu_time: float = 0.0

    def comparable(self):
        """The table without its measured times: equal wherever it ran."""
        return self.table.drop(
            columns=[c for c in TIMING_COLUMNS if c in self.table.columns]
        )

    def summary(self) -> str:
        """The summary text :func:`trajscale.sweeps.summary.summarize` gives."""
        from .summary import summarize

        return summarize(self)

    def write_figure(self, path: str | os.PathLike) -> Path:
        """The summary figure as a PNG (needs matplotlib)."""
        from .figure import write_summary_figure

        return write_summary_figure(self, path)


def sweep(
    spec: Any,
    client: Any = None,
    *,
    out: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    limit: int | None = None,
    progress: Callable[[SweepProgress], None] | None = None,
    log: Callable[[str], None] | None = None,
    backend: str = "processes",
) -> SweepResult:
    """Run every case of a sweep on worker processes, Dask or this process.

    Args:
        spec: A sweep file, a bundled sweep's name, a mapping, or a
            :class:`~trajscale.sweeps.spec.Sweep`.
        client: A ``distributed.Client`` of an existing cluster.
        out: The result file (Parquet); runs already in it are not run
            again. ``None``: a temporary file, read into the result.
        workers: Worker processes of a local sweep (default: one per
            core); 1 runs in this process.
        scheduler: The address of an existing Dask scheduler
            (``tcp://host:8786``).
        limit: Run the first ``limit`` cases only.
        progress: Called with a :class:`SweepProgress` as runs finish.
        log: Called with a line of news (the dashboard, resumed runs, a
            worker lost).
        backend: Where a local sweep runs: ``"processes"``, worker
            processes started from this one (:mod:`trajscale.sweeps.pool`),
            or ``"dask"``, a ``LocalCluster``. Ignored with ``workers=1``,
            a ``scheduler`` or a ``client`` (those run on Dask).

    Returns:
        The :class:`SweepResult`.

    Raises:
        TrajscaleError: A sweep file or run config problem, found before
            any run; a missing package; a cluster that cannot be reached.
        SweepInterrupted: Ctrl-C; the result file holds every finished run.
    """
    start = time.perf_counter()
    say = log or (lambda line: None)
    chosen = [x is not None for x in (client, scheduler)]
    if sum(chosen) > 1 or (workers is not None and any(chosen)):
        raise ConfigError(
            "give at most one of workers, scheduler and client",
            hint="workers sizes a local cluster; scheduler and client use one "
            "that exists",
        )
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if limit is not None and (
        isinstance(limit, bool) or not isinstance(limit, int) or limit < 1
    ):
        raise ConfigError(f"limit must be an integer >= 1, got {limit!r}")
    if backend not in BACKENDS:
        raise ConfigError(
            f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}"
        )
    sw = load_sweep(spec)
    import_table_libraries()
    serial = workers == 1 and client is None and scheduler is None
    local = not serial and client is None and scheduler is None
    pool = local and backend == "processes"
    if not serial and not pool:
        import_dask()
    options = RunOptions(source=sw.base_source, lines=sw.base_lines, noise=sw.noise)
    keys, groups, repeated = _keys_and_checks(sw)
    total = len(sw) if limit is None else min(limit, len(sw))
    temporary = None
    if out is None:
        temporary = tempfile.mkdtemp(prefix="trajscale-sweep-")
        path = Path(temporary) / f"{sw.name}.parquet"
    else:
        path = Path(out)
    if serial:
        executor = _Serial()
    elif pool:
        from .pool import Pool

        executor = Pool(workers, say)
    else:
        from .cluster import DaskExecutor

        executor = DaskExecutor(client, scheduler, workers, say)
    try:
        metric_names = executor.check(sw, groups, options)
        _check_criteria(sw, metric_names)
        store = ResultStore(path, keys, sw.columns, sw.criteria)
        todo = [i for i in range(total) if keys[i] not in store.done]
        resumed = total - len(todo)
        if resumed and out is not None:
            say(
                f"{resumed} of {total} runs already in {path}: "
                f"running the other {len(todo)}"
            )
        if repeated:
            say(f"{repeated} runs repeat another run's config (the same values twice)")
        runner = _Runner(sw, keys, store, progress, len(todo))
        try:
            executor.run(todo, sw, options, runner)
        except KeyboardInterrupt:
            executor.cancel()
            rows = store.close()
            raise SweepInterrupted(None if temporary else path, rows, total) from None
        except BaseException:
            store.close()
            raise
        store.close()
        table = read_table(path)
    finally:
        executor.close()
        if temporary is not None:
            shutil.rmtree(temporary, ignore_errors=True)
    return SweepResult(
        sweep=sw,
        table=table,
        path=None if temporary else path,
        total=total,
        ran=runner.done,
        resumed=resumed,
        builds=executor.builds + runner.builds,
        processes=executor.processes(runner),
        wall_time=time.perf_counter() - start,
        dashboard=executor.dashboard,
        lost_workers=list(executor.lost),
        repeated=repeated,
        run_time=runner.run_time,
        cpu_time=runner.cpu_time,
    )


def _keys_and_checks(sw: Sweep) -> tuple[list[str], dict[str, int], int]:
    """Every run's key, its config parsed; one run per build signature.

    Raises:
        TrajscaleError: A run whose config is wrong, located in the sweep.
    """
    keys: list[str] = []
    seen: dict[str, int] = {}
    groups: dict[str, int] = {}
    repeated = 0
    for i in range(len(sw)):
        data = sw.config(i)
        key = case_key(data, sw.noise)
        if key in seen:  # the same config again: a key of its own
            repeated += 1
            seen[key] += 1
            key = case_key({"again": seen[key], "config": data}, sw.noise)
        seen.setdefault(key, 0)
        keys.append(key)
        try:
            parse_config(data, sw.base_source, sw.base_lines)
        except TrajscaleError as exc:
            raise sw.locate(exc, i) from None
        groups.setdefault(build_signature(data), i)
    return keys, groups, repeated


def _check_criteria(sw: Sweep, metric_names: list[str]) -> None:
    import difflib

    from .._yaml import line_of

    for name in sw.criteria:
        if name not in metric_names:
            close = difflib.get_close_matches(name, metric_names, n=1)
            raise ConfigError(
                "not a metric of the runs",
                key=f"pass.{name}",
                source=sw.source,
                line=line_of(sw.lines, f"pass.{name}"),
                hint=f"did you mean '{close[0]}'?"
                if close
                else "metrics: " + ", ".join(metric_names),
            )


class _Runner:
    """Turns finished runs into rows, and counts them."""

    def __init__(
        self, sw: Sweep, keys: list[str], store: ResultStore, progress, total: int
    ):
        self.sw, self.keys, self.store, self.progress = sw, keys, store, progress
        self.total = total
        self.done = self.failed = self.builds = 0
        self.run_time = self.cpu_time = 0.0
        self.pids: set[int] = set()
        self.start = time.perf_counter()

    def __call__(self, index: int, result: dict[str, Any]) -> None:
        row = {"key": self.keys[index], "index": index, **self.sw.values(index)}
        row["status"] = result["status"]
        row["error"] = result["error"]
        row.update(result["metrics"])
        row["run_time"] = result["run_time"]
        self.store.add(row)
        self.done += 1
        self.failed += result["status"] != "ok"
        self.builds += bool(result.get("built"))
        self.run_time += result.get("run_time") or 0.0
        self.cpu_time += result.get("cpu_time") or 0.0
        if result.get("pid") is not None:
            self.pids.add(result["pid"])
        if self.progress is not None:
            self.progress(
                SweepProgress(
                    total=self.total,
                    done=self.done,
                    failed=self.failed,
                    elapsed=time.perf_counter() - self.start,
                )
            )


class _Serial:
    """Every run in this process, one after the other."""

    dashboard = None

    def __init__(self) -> None:
        self.builds = 0
        self.lost: list[str] = []

    def check(
        self, sw: Sweep, groups: dict[str, int], options: RunOptions
    ) -> list[str]:
        names, built = check_here(sw, groups, options)
        self.builds += built
        return names

    def run(
        self, todo: list[int], sw: Sweep, options: RunOptions, runner: _Runner
    ) -> None:
        for index in todo:
            runner(index, run_case(sw.config(index), options))

    def cancel(self) -> None:
        pass

    def processes(self, runner: _Runner) -> int:
        return 1

    def close(self) -> None:
        pass
