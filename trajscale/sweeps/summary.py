"""The summary of a sweep: pass/fail, distributions, worst runs, errors."""

from __future__ import annotations

import math
import numbers
from typing import Any

__all__ = ["distribution", "summarize"]

#: Worst runs listed.
WORST = 5
#: Distinct error messages listed.
ERRORS = 5


def distribution(values) -> dict[str, float] | None:
    """``min``, ``p5``, ``median``, ``p95``, ``max`` of the finite values."""
    import numpy as np

    v = np.asarray([x for x in values if _finite(x)], dtype=float)
    if v.size == 0:
        return None
    p = np.percentile(v, [0, 5, 50, 95, 100])
    return dict(zip(("min", "p5", "median", "p95", "max"), map(float, p), strict=True))


def summarize(result) -> str:
    """The text the CLI prints at the end of a sweep.

    Args:
        result: A :class:`~trajscale.sweeps.run.SweepResult`.
    """
    t = result.table
    sw = result.sweep
    n = len(t)
    where = f", {result.resumed} already in {result.path}" if result.resumed else ""
    lines = [
        f"sweep {sw.name}: {n} runs ({result.ran} now{where}), "
        f"{result.processes} process{'es' if result.processes != 1 else ''}, "
        f"{result.wall_time:.1f} s"
    ]
    if n == 0:
        return lines[0]
    status = t["status"].value_counts().to_dict()
    passed = int(t["passed"].sum())
    lines.append(
        "  "
        + ", ".join(f"{s} {int(status.get(s, 0))}" for s in ("ok", "error", "failed"))
        + f"; passed {passed} of {n} ("
        + ", ".join(_criterion(m, c) for m, c in sw.criteria.items())
        + ")"
    )
    checks: dict[str, int] = {}
    for text in t.loc[t["status"] == "ok", "failed_checks"]:
        for name in filter(None, str(text).split(", ")):
            checks[name] = checks.get(name, 0) + 1
    if checks:
        lines.append(
            "  checks failed: "
            + ", ".join(
                f"{k} in {v}" for k, v in sorted(checks.items(), key=lambda kv: -kv[1])
            )
        )
    ok = t[t["status"] == "ok"]
    for column, unit in (("t_arrival", " [s]"), ("e_max", "")):
        if column not in ok.columns:
            continue
        d = distribution(ok[column])
        never = int(ok[column].isna().sum())
        text = "  ".join(f"{k} {v:.4g}" for k, v in d.items()) if d else "no values"
        tail = f"  (never arrived: {never})" if column == "t_arrival" and never else ""
        lines.append(f"  {column + unit:15s} {text}{tail}")
    if "e_max" in ok.columns and len(ok):
        worst = ok.sort_values("e_max", ascending=False, na_position="first").head(
            WORST
        )
        lines.append("  worst runs by e_max:")
        for _, row in worst.iterrows():
            lines.append("    " + _row_text(row, sw.columns))
    failed = t[t["status"] != "ok"]
    if len(failed):
        lines.append("  errors:")
        counts = failed.groupby("error", sort=False, dropna=False).size()
        for message, count in list(counts.items())[:ERRORS]:
            same = (
                failed["error"] == message
                if isinstance(message, str)
                else failed["error"].isna()
            )
            first = int(failed.loc[same, "index"].min())
            lines.append(f"    {count} x (first: run {first}) {message}")
        if len(counts) > ERRORS:
            lines.append(f"    ... and {len(counts) - ERRORS} other messages")
    lines.append(
        f"  scenarios built: {result.builds} (robot, path, time-law and gains: once "
        "per process for each distinct one)"
    )
    lines += [f"  {line}" for line in result.lost_workers]
    if result.repeated:
        lines.append(f"  {result.repeated} runs repeat another run's config")
    return "\n".join(lines)


def _criterion(metric: str, check: tuple[str, float]) -> str:
    bound, limit = check
    if math.isinf(limit):
        return f"{metric} reached"
    return f"{metric} {'<=' if bound == 'max' else '>='} {limit:g}"


def _row_text(row, columns: list[str]) -> str:
    parts = [f"run {int(row['index'])}:"]
    parts += [f"{c} = {_fmt(row[c])}" for c in columns]
    parts += [
        f"{m} {_fmt(row[m])}"
        for m in ("e_max", "t_arrival", "torque_excess")
        if m in row.index
    ]
    if row.get("failed_checks"):
        parts.append(f"failed: {row['failed_checks']}")
    return "  ".join(parts)


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    text = str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _finite(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
