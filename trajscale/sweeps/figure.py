"""The summary figure of a sweep: e_max and arrival, against what varied."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..exceptions import TrajscaleError

__all__ = ["write_summary_figure"]

_PASS, _FAIL = "C2", "C3"


def write_summary_figure(result, path: str | os.PathLike, *, dpi: int = 110) -> Path:
    """A PNG of the sweep: distributions and scatter plots, pass and fail.

    Top: histograms of ``e_max`` and of the arrival time ``t_arrival`` over
    the runs that ran, passed and failed stacked. Bottom: both against the
    first numeric varied key (the run index if none), each run a dot,
    green if it passed, red if not.

    Args:
        result: A :class:`~trajscale.sweeps.run.SweepResult`.
        path: The PNG to write.
        dpi: Resolution [dots per inch].

    Returns:
        The file written.

    Raises:
        TrajscaleError: matplotlib missing, or the file cannot be written.
    """
    from ..viz.plots import import_matplotlib

    figure_class, canvas_class = import_matplotlib()
    t = result.table
    ok = t[t["status"] == "ok"]
    passed = ok["passed"].to_numpy(dtype=bool)
    fig = figure_class(figsize=(10, 7), layout="constrained")
    canvas_class(fig)
    axes = fig.subplots(2, 2)
    x_name, x = _x_axis(ok, result.sweep.columns)
    for col, (metric, label) in enumerate(
        (("e_max", "e_max [joint units]"), ("t_arrival", "t_arrival [s]"))
    ):
        values = ok[metric].to_numpy(dtype=float) if metric in ok else np.array([])
        finite = np.isfinite(values)
        hist, scatter = axes[0, col], axes[1, col]
        log = metric == "e_max" and _spans_decades(values[finite])
        if finite.any():
            data = np.log10(values[finite]) if log else values[finite]
            bins = np.histogram_bin_edges(data, bins=min(40, max(5, finite.sum() // 4)))
            if log:
                bins = 10.0**bins
            hist.hist(
                [values[finite & passed], values[finite & ~passed]],
                bins=bins,
                stacked=True,
                color=[_PASS, _FAIL],
                label=["passed", "failed"],
            )
            if log:
                hist.set_xscale("log")
            hist.legend(loc="upper right", fontsize="small")
        never = int((~finite).sum())
        note = f" ({never} never arrived)" if metric == "t_arrival" and never else ""
        hist.set_title(
            f"{metric} over {int(finite.sum())} runs{note}", fontsize="medium"
        )
        hist.set_xlabel(label)
        hist.set_ylabel("runs")
        for mask, color, name in (
            (passed, _PASS, "passed"),
            (~passed, _FAIL, "failed"),
        ):
            m = mask & finite
            scatter.scatter(x[m], values[m], s=12, color=color, label=name, alpha=0.8)
        if log:
            scatter.set_yscale("log")
        scatter.set_xlabel(x_name)
        scatter.set_ylabel(label)
        scatter.grid(alpha=0.3)
    errors = int((t["status"] != "ok").sum())
    fig.suptitle(
        f"sweep {result.sweep.name}: {len(t)} runs, {int(t['passed'].sum())} passed"
        + (f", {errors} did not run" if errors else "")
    )
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    except OSError as exc:
        raise TrajscaleError(f"cannot write '{out}': {exc.strerror}") from None
    return out


def _x_axis(ok, columns: list[str]) -> tuple[str, np.ndarray]:
    """The first varied column of numbers (not booleans), else the run index."""
    for name in columns:
        if name in ok and ok[name].dtype.kind in "if":
            return name, ok[name].to_numpy(dtype=float)
    return "run", ok["index"].to_numpy(dtype=float)


def _spans_decades(values: np.ndarray) -> bool:
    positive = values[values > 0]
    return (
        positive.size > 1
        and positive.max() > 10.0 * positive.min()
        and (positive.size == values.size)
    )
