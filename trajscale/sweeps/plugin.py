"""The Dask worker plugin that gives each worker a sweep's base config once.

A run's task then ships only what the run changes (its varied values); the
base config and the options go once to each worker, to those that join
later (a worker replaced after it died) too, and are dropped at the end.
This module imports Dask: only the Dask runner imports it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from distributed import WorkerPlugin

from . import cases

__all__ = ["SweepPlugin"]


class SweepPlugin(WorkerPlugin):
    """Installs a sweep's base config and options on each worker.

    Args:
        sweep_id: The sweep's id for this run of it.
        base: The base config mapping.
        options: The :class:`~trajscale.sweeps.cases.RunOptions`.
    """

    def __init__(
        self, sweep_id: str, base: Mapping[str, Any], options: cases.RunOptions
    ) -> None:
        self.sweep_id = sweep_id
        self.base = dict(base)
        self.options = options

    def setup(self, worker=None) -> None:
        # The runs' imports now, on every worker at once, not in a first run.
        import trajscale.scaling  # noqa: F401

        cases.install(self.sweep_id, self.base, self.options)

    def teardown(self, worker=None) -> None:
        cases.uninstall(self.sweep_id)
