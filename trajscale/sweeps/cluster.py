"""Sweeps on Dask: a local cluster started here, or one that exists.

The executor of :func:`trajscale.sweeps.run.sweep` on dask.distributed. The
base config and the options go once to each worker (its plugin,
:mod:`trajscale.sweeps.plugin`, which imports what the runs need), each
task carries a run's varied values; while the checks run, every worker
builds the checked scenarios (:func:`trajscale.sweeps.cases.prepare_installed`),
so that its runs take as long as serial ones. At most
:data:`RUNS_PER_THREAD` runs per worker thread are handed to Dask at a
time; a worker that dies is replaced by Dask and each death reported.
Dask is imported when an executor is made, not with this module.
"""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time
import uuid
from typing import Any

from ..exceptions import TrajscaleError, one_line
from . import cases
from .cases import RunOptions

__all__ = [
    "CONNECT_TIMEOUT",
    "DaskExecutor",
    "POLL_SECONDS",
    "RUNS_PER_THREAD",
    "import_dask",
]

#: Runs handed to Dask at a time, per worker thread (at least 4 in all).
RUNS_PER_THREAD = 2
#: How long to try to reach a scheduler [s].
CONNECT_TIMEOUT = 10.0
#: How often the worker count and deaths are looked at [s].
POLL_SECONDS = 2.0


def import_dask():
    """``distributed``, or a one-line error naming the extra."""
    try:
        import distributed
    except ImportError:
        raise TrajscaleError(
            "sweeps on several processes need Dask (dask.distributed), which is "
            "not installed",
            hint='pip install "trajscale[sweep]" (or -e ".[sweep]" in a clone), '
            "or run in this process alone with --workers 1",
        ) from None
    return distributed


class DaskExecutor:
    """Runs on a Dask cluster: a local one started here, or one that exists."""

    def __init__(self, client, scheduler: str | None, workers: int | None, say) -> None:
        distributed = import_dask()
        self.say = say
        self.builds = 0
        self.lost: list[str] = []
        self._deaths: list[tuple[str, set]] = []
        self._seen: set[tuple[Any, str]] = set()
        self._lock = threading.Lock()
        self._cluster = None
        self._own = client is None
        self.nonce = uuid.uuid4().hex[:8]
        self._plugin = f"trajscale-sweep-{self.nonce}"
        self._installed = False
        self._pending: dict[Any, int] = {}
        self.dashboard: str | None = None
        if client is None and scheduler is not None:
            try:
                client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exc:
                raise TrajscaleError(
                    f"cannot reach the Dask scheduler at {scheduler}: "
                    f"{one_line(str(exc))}",
                    hint="start one with 'dask scheduler' and give the address it "
                    "prints (tcp://host:8786)",
                ) from None
        elif client is None:
            n = workers or os.cpu_count() or 1
            self._cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=_dashboard_address(),
            )
            client = distributed.Client(self._cluster)
        self.client = client
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    def _start(self) -> None:
        client = self.client
        if not client.scheduler_info().get("workers"):
            self.say(f"waiting for a Dask worker to join {client.scheduler.address}")
            client.wait_for_workers(1)
        try:
            info = client.run(cases.worker_info)
        except Exception as exc:
            raise TrajscaleError(
                f"the Dask workers cannot run trajscale: {type(exc).__name__}: "
                f"{one_line(str(exc))}",
                hint="install trajscale, the same version, in the workers' environment",
            ) from None
        from .. import __version__

        others = sorted({v["version"] for v in info.values()} - {__version__})
        if others:
            self.say(
                f"warning: workers run trajscale {', '.join(others)}, this is "
                f"{__version__}: results may differ"
            )
        self.dashboard = _dashboard(client)
        where = (
            "a local cluster" if self._cluster is not None else client.scheduler.address
        )
        self.say(f"Dask: {len(info)} worker{'s' * (len(info) != 1)} on {where}")
        if self.dashboard:
            self.say(f"Dask dashboard: {self.dashboard}")
        client.subscribe_topic("all", self._event)

    def _event(self, event) -> None:
        """A scheduler event: note the workers that died with our runs."""
        when, msg = event
        if not isinstance(msg, dict) or msg.get("action") != "remove-worker":
            return
        if msg.get("expected"):
            return
        ours = {k for k in msg.get("processing-tasks", ()) if _ours(k, self.nonce)}
        if ours:
            worker = str(msg.get("worker", "?"))
            with self._lock:
                if (when, worker) not in self._seen:
                    self._seen.add((when, worker))
                    self._deaths.append((worker, ours))

    def _report_deaths(self, final: bool = False) -> None:
        if final:  # events can come after the last result: ask for them all
            with contextlib.suppress(Exception):
                for event in self.client.get_events("all"):
                    self._event(event)
        with self._lock:
            deaths, self._deaths = self._deaths, []
        for worker, keys in deaths:
            runs = sorted(_index(k) for k in keys)
            shown = ", ".join(map(str, runs[:8])) + (" ..." if len(runs) > 8 else "")
            line = (
                f"worker {worker} died while it held {len(runs)} run(s) "
                f"({shown}): Dask gives them to another worker, up to the "
                "scheduler's allowed-failures"
            )
            self.lost.append(line)
            self.say(line)

    def _threads(self) -> int:
        try:
            workers = self.client.scheduler_info()["workers"].values()
            return max(1, sum(w.get("nthreads", 1) for w in workers))
        except Exception:
            return 1

    def check(self, sw, groups: dict[str, int], options: RunOptions) -> list[str]:
        self._install(sw, options)
        indices = list(groups.values())
        futures = [
            self.client.submit(
                cases.check_installed,
                self.nonce,
                sw.assignments(i),
                key=f"trajscale-check-{self.nonce}-{i}",
                pure=False,
            )
            for i in indices
        ]
        # Every worker builds the scenarios meanwhile, as a serial sweep's
        # checks do: its runs then take as long as serial ones.
        runs = [sw.assignments(i) for i in indices[: cases.CACHE_SIZE]]
        prepared = [
            self.client.submit(
                cases.prepare_installed,
                self.nonce,
                runs,
                key=f"trajscale-prepare-{self.nonce}-{k}",
                workers=[address],
                allow_other_workers=False,
                pure=False,
            )
            for k, address in enumerate(self._addresses())
        ]
        names: list[str] = []
        try:
            for i, future in zip(indices, futures, strict=True):
                checked = future.result()
                self.builds += checked["built"]
                if checked["error"] is not None:
                    raise sw.locate(checked["error"], i)
                names = names or checked["metrics"]
            for future in prepared:
                with contextlib.suppress(Exception):  # a worker lost: its runs build
                    self.builds += future.result()
        finally:
            self.client.cancel(futures + prepared)
        return names

    def _addresses(self) -> list[str]:
        try:
            return list(self.client.scheduler_info()["workers"])
        except Exception:
            return []

    def run(self, todo: list[int], sw, options: RunOptions, runner) -> None:
        distributed = import_dask()
        queue = iter(todo)
        window = max(4, RUNS_PER_THREAD * self._threads())
        done = distributed.as_completed()
        next_poll = time.monotonic() + POLL_SECONDS

        def submit(n: int) -> None:
            for _ in range(n):
                index = next(queue, None)
                if index is None:
                    return
                future = self.client.submit(
                    cases.run_installed,
                    self.nonce,
                    sw.assignments(index),
                    key=f"trajscale-run-{self.nonce}-{index}",
                    pure=False,
                )
                self._pending[future] = index
                done.add(future)

        submit(window)
        for future in done:
            index = self._pending.pop(future)
            try:
                result = future.result()
            except Exception as exc:  # the run killed its workers, or worse
                result = {
                    "status": "failed",
                    "error": one_line(f"{type(exc).__name__}: {exc}")[:2000],
                    "metrics": {},
                    "run_time": None,
                }
            future.release()
            runner(index, result)
            if time.monotonic() >= next_poll:
                next_poll = time.monotonic() + POLL_SECONDS
                window = max(4, RUNS_PER_THREAD * self._threads())
                self._report_deaths()
            submit(window - len(self._pending))
        self._report_deaths(final=True)

    def _install(self, sw, options: RunOptions) -> None:
        """The base config and options on every worker, once (and on new ones)."""
        from .plugin import SweepPlugin

        self.client.register_plugin(
            SweepPlugin(self.nonce, sw.base, options), name=self._plugin
        )
        self._installed = True

    def cancel(self) -> None:
        with contextlib.suppress(Exception):
            self.client.cancel(list(self._pending))
        self._pending.clear()

    def processes(self, runner) -> int:
        return len(runner.pids)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.unsubscribe_topic("all")
        if self._installed:
            with contextlib.suppress(Exception):
                self.client.unregister_worker_plugin(self._plugin)
        if self._own:
            with contextlib.suppress(Exception):
                self.client.close()
            if self._cluster is not None:
                with contextlib.suppress(Exception):
                    self._cluster.close()


def _ours(key: Any, nonce: str) -> bool:
    return isinstance(key, str) and key.startswith(f"trajscale-run-{nonce}-")


def _index(key: str) -> int:
    return int(key.rsplit("-", 1)[1])


def _dashboard_address() -> str:
    """Dask's usual dashboard port if it is free here, else any free one."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", 8787))
        except OSError:
            return "127.0.0.1:0"
    return "127.0.0.1:8787"


def _dashboard(client) -> str | None:
    """The dashboard's address, if the cluster serves one."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        if client.cluster is not None:  # ours, in this environment
            import importlib.util

            if importlib.util.find_spec("bokeh") is None:
                return None
        return client.dashboard_link
    except Exception:
        return None
