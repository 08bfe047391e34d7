"""The results of a sweep on disk: Parquet, written as they come, resumable.

Rows are written in small Parquet files beside the result file
(``FILE.parquet.parts/part-000001.parquet``, each written whole then
renamed), every :data:`FLUSH_ROWS` rows or :data:`FLUSH_SECONDS`; closing
the store (at the end, on Ctrl-C, on an error) merges them with the result
file into a new ``FILE.parquet``, one row per run sorted by run index,
renamed over the old one, and only then removes the parts. Interrupted at
any point, even killed, the file and the parts left hold every row
written, whole; reopened, they give the runs already done, which are not
run again. A run's row is its key (a hash of its config: a change of the
sweep is a new key), its index, the varied values, ``status``, ``error``,
``passed`` and ``failed_checks`` (against the sweep's criteria, recomputed
at every close), every metric, and ``run_time`` [s].
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..exceptions import ConfigError, TrajscaleError

__all__ = ["TIMING_COLUMNS", "ResultStore", "import_table_libraries", "read_table"]

#: Rows buffered before a part file is written.
FLUSH_ROWS = 64
#: Longest a finished row waits in memory before a part file is written [s].
FLUSH_SECONDS = 5.0
#: Columns that are measured times, which differ from run to run; every
#: other column is the same for the same sweep wherever it runs.
TIMING_COLUMNS = ("run_time", "us_per_period")

_FIRST = ("key", "index")
_STATUS = ("status", "error", "passed", "failed_checks")


def import_table_libraries():
    """``(pyarrow, pyarrow.parquet)``, or a one-line error naming the extra."""
    try:
        import pandas  # noqa: F401  (the results are read back as a DataFrame)
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise TrajscaleError(
            "sweeps write their results with pandas and pyarrow, which are not "
            "installed",
            hint='pip install "trajscale[sweep]", or pip install -e ".[sweep]" in '
            "a clone of the repository",
        ) from None
    return pa, pq


class ResultStore:
    """The result file of a sweep, with its parts, open for writing.

    Args:
        path: The result file (``.parquet``).
        keys: The key of every run of the sweep, by index.
        columns: The varied columns, in order.
        criteria: The pass checks, metric -> ``("max" | "min", value)``.

    Raises:
        ConfigError: The file holds runs of another sweep, or another sweep
            is writing it.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        keys: list[str],
        columns: list[str],
        criteria: Mapping[str, tuple[str, float]],
    ) -> None:
        self.pa, self.pq = import_table_libraries()
        self.path = Path(path)
        self.parts = Path(f"{self.path}.parts")
        self.columns = list(columns)
        self.criteria = dict(criteria)
        self._buffer: list[dict[str, Any]] = []
        self._since = time.monotonic()
        self._lock = None
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TrajscaleError(
                f"cannot write beside '{self.path}': {exc.strerror}"
            ) from None
        self._take_lock()
        self._next = 1 + max((_number(p) for p in self._part_files()), default=0)
        self.done = self._read_done(set(keys))

    # ---- opening

    def _take_lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return
        fh = open(self.parts / "lock", "w")  # noqa: SIM115 (held while open)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ConfigError(
                f"another sweep is writing '{self.path}'",
                hint="wait for it, or give another --out",
            ) from None
        self._lock = fh

    def _part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"), key=_number)

    def _sources(self) -> list[Path]:
        return ([self.path] if self.path.exists() else []) + self._part_files()

    def _read_done(self, keys: set[str]) -> dict[str, str]:
        """Key -> status of the runs already in the file and its parts."""
        status: dict[str, str] = {}
        for source in self._sources():
            try:
                t = self.pq.read_table(source, columns=["key", "status"])
            except Exception as exc:  # not ours, or not Parquet
                raise ConfigError(
                    f"'{source}' is not a sweep's result file: {exc}",
                    hint="give another --out, or delete it",
                ) from None
            status.update(
                zip(t["key"].to_pylist(), t["status"].to_pylist(), strict=True)
            )
        foreign = [k for k in status if k not in keys]
        if foreign:
            raise ConfigError(
                f"'{self.path}' holds {len(foreign)} runs that are not in this sweep "
                "(its base config, set or values changed?)",
                hint="give another --out, or delete the file to start again",
            )
        # A failed run (an internal error, killed workers) is run again.
        return {k: s for k, s in status.items() if s != "failed"}

    # ---- writing

    def add(self, row: dict[str, Any]) -> None:
        """Buffer one row; written with the next part."""
        self._buffer.append(row)
        if (
            len(self._buffer) >= FLUSH_ROWS
            or time.monotonic() - self._since >= FLUSH_SECONDS
        ):
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one part file (whole, then renamed)."""
        self._since = time.monotonic()
        if not self._buffer:
            return
        rows, self._buffer = self._buffer, []
        names: dict[str, None] = {}
        for row in rows:
            names.update(dict.fromkeys(row))
        table = self.pa.table(
            {n: self.pa.array([r.get(n) for r in rows]) for n in names}
        )
        final = self.parts / f"part-{self._next:06d}.parquet"
        tmp = self.parts / f".part-{self._next:06d}.tmp"
        self.pq.write_table(table, tmp)
        os.replace(tmp, final)
        self._next += 1

    def close(self) -> int:
        """Flush, merge the parts into the result file; the rows it holds."""
        try:
            self.flush()
            return self._compact()
        finally:
            if self._lock is not None:
                self._lock.close()
                self._lock = None

    def _compact(self) -> int:
        pa = self.pa
        sources = self._sources()
        if not sources:
            table = pa.table({"key": pa.array([], pa.string())})
        else:
            tables = [self.pq.read_table(s) for s in sources]
            table = pa.concat_tables(tables, promote_options="permissive")
        table = _typed(table)
        keys = table["key"].to_pylist()
        last = {k: i for i, k in enumerate(keys)}  # a run again: its last row
        if len(last) < len(keys):
            table = table.take(sorted(last.values()))
        if table.num_rows:
            table = table.sort_by("index")
        table = self._with_checks(table)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        self.pq.write_table(table, tmp)
        os.replace(tmp, self.path)
        for part in self._part_files():
            part.unlink()
        with contextlib.suppress(OSError):
            (self.parts / "lock").unlink()
            self.parts.rmdir()
        return table.num_rows

    def _with_checks(self, table):
        """``passed`` and ``failed_checks`` (again), and the columns in order."""
        pa = self.pa
        for name in ("passed", "failed_checks"):
            if name in table.column_names:
                table = table.drop_columns([name])
        n = table.num_rows
        status = table["status"].to_pylist() if "status" in table.column_names else []
        columns = {
            m: table[m].to_pylist() if m in table.column_names else [None] * n
            for m in self.criteria
        }
        passed, failed = [], []
        for i in range(n):
            if status[i] != "ok":
                passed.append(False)
                failed.append(status[i])
                continue
            bad = [
                m
                for m, (bound, limit) in self.criteria.items()
                if not _meets(columns[m][i], bound, limit)
            ]
            passed.append(not bad)
            failed.append(", ".join(bad))
        table = table.append_column("passed", pa.array(passed, pa.bool_()))
        table = table.append_column("failed_checks", pa.array(failed, pa.string()))
        names = table.column_names
        first = [c for c in (*_FIRST, *self.columns, *_STATUS) if c in names]
        last = [c for c in names if c == "run_time"]
        middle = [c for c in names if c not in first and c not in last]
        return table.select(first + middle + last)


def _typed(table):
    """The columns every row has, of one type whatever rows a part held."""
    import pyarrow as pa

    types = {"key": pa.string(), "index": pa.int64(), "status": pa.string()}
    types |= {"error": pa.string(), "run_time": pa.float64()}
    for name, kind in types.items():
        if name in table.column_names and table[name].type != kind:
            i = table.column_names.index(name)
            table = table.set_column(i, name, table[name].cast(kind))
    return table


def _meets(value: Any, bound: str, limit: float) -> bool:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return False
    return value <= limit if bound == "max" else value >= limit


def _number(path: Path) -> int:
    return int(path.stem.split("-")[1])


def read_table(path: str | os.PathLike, columns: Iterable[str] | None = None):
    """A sweep's result file as a pandas DataFrame."""
    import_table_libraries()
    import pandas as pd

    return pd.read_parquet(path, columns=None if columns is None else list(columns))
