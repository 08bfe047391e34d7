"""Sweeps of many runs: a sweep file, run on Dask or in this process.

:func:`load_sweep` reads and checks a sweep file (:mod:`.spec`);
:func:`sweep` runs it (:mod:`.run`) and returns a :class:`SweepResult`
whose table (:mod:`.table`) has one row per run. Dask, pandas and pyarrow
(the ``sweep`` extra) are imported only when a sweep runs.
"""

from __future__ import annotations

from .run import SweepInterrupted, SweepProgress, SweepResult, sweep
from .spec import Sweep, load_sweep
from .table import TIMING_COLUMNS, read_table

__all__ = [
    "TIMING_COLUMNS",
    "Sweep",
    "SweepInterrupted",
    "SweepProgress",
    "SweepResult",
    "load_sweep",
    "read_table",
    "sweep",
]
