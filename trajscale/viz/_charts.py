"""The replay's strip charts: what :data:`PANELS` plots and how it is sampled.

Each :class:`Panel` is a chart of the replay's side panel, with a cursor
at the time shown; :func:`_panels` gives them as the page's script
(``replay_page/replay.js``) draws them, one value per animation frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._common import path_unit

if TYPE_CHECKING:
    from ..scaling import ScalingResult


# --------------------------------------------------------------------------
# Strip charts


@dataclass(frozen=True)
class PanelLine:
    """One line of a strip chart, drawn for each run in that run's colour.

    Attributes:
        label: Legend text.
        values: The series of a run, one value per control period (a NaN or
            an infinite value leaves a gap); ``None`` if the run has none.
        bound: A limit rather than a measured quantity: drawn dashed.
        peak: Thin the series by the largest value of each frame's
            interval instead of sampling it, so that short spikes show.
    """

    label: str
    values: Callable[[ScalingResult], np.ndarray | None]
    bound: bool = False
    peak: bool = False


@dataclass(frozen=True)
class Panel:
    """A strip chart in the replay's side panel, with a cursor at the time shown.

    Attributes:
        title: What is plotted, with its symbol.
        unit: Its unit, from the first run (``""`` for a ratio).
        lines: The lines drawn for each run.
        limit: A constant drawn as a grey dashed line (``None``: none).
        cap: The y-axis stops at ``cap`` times the largest finite bound (or
            the limit) when the data go beyond it; ``None``: no cap.
    """

    title: str
    unit: Callable[[ScalingResult], str]
    lines: tuple[PanelLine, ...]
    limit: float | None = None
    cap: float | None = 3.0


def _torque_usage(run) -> np.ndarray:
    return np.max(np.abs(run.tau_cmd) / run.robot.torque_limit, axis=1)


def _rate_usage(kind: str, limit: str):
    """Largest ``|rate_i| / limit_i`` of a commanded rate (``None``: no limit)."""

    def usage(run):
        lim = getattr(run.robot, limit)
        limited = np.isfinite(lim)
        if not limited.any():
            return None
        rates = run.commanded_rates()[kind][:, limited]
        return np.max(np.abs(rates) / lim[limited], axis=1)

    return usage


#: The strip charts of a replay, top to bottom. A panel is one entry here.
PANELS: dict[str, Panel] = {
    "x_dot": Panel(
        title="path velocity xdot",
        unit=lambda run: f"{path_unit(run.path)}/s",
        lines=(
            PanelLine("xdot", lambda run: run.x_dot),
            PanelLine("bound xdot+", lambda run: run.vel_max, bound=True),
        ),
    ),
    "torque_usage": Panel(
        title="torque usage max |tau_cmd,i| / tau_max,i",
        unit=lambda run: "",
        lines=(PanelLine("usage", _torque_usage, peak=True),),
        limit=1.0,
    ),
    "rate_usage": Panel(
        title="acceleration, jerk, torque-rate usage (commands, by differences)",
        unit=lambda run: "",
        lines=(
            PanelLine(
                "acc", _rate_usage("acceleration", "acceleration_limit"), peak=True
            ),
            PanelLine("jerk", _rate_usage("jerk", "jerk_limit"), peak=True),
            PanelLine(
                "torque rate",
                _rate_usage("torque_rate", "torque_rate_limit"),
                peak=True,
            ),
        ),
        limit=1.0,
    ),
}


def _frame_rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Rows of the series shown at frames ``k / fps`` (real time)."""
    if t.size < 2:
        return np.zeros(1, dtype=int)
    period = float(t[1] - t[0])
    duration = float(t[-1] - t[0])
    n_frames = int(math.floor(duration * fps + 1e-9)) + 1
    rows = np.rint(np.arange(n_frames) / (fps * period)).astype(int)
    return np.minimum(rows, t.size - 1)


def _panels(runs, fps: float) -> tuple[list[dict], list[list[float]]]:
    """The strip charts of :data:`PANELS`, as the page's script draws them.

    Returns:
        The panels, and per run the animation time [s] of each value.
    """
    rows = [_frame_rows(run.t, fps) for run in runs]
    times = [[round(k / fps, 4) for k in range(r.size)] for r in rows]
    out = []
    for panel in PANELS.values():
        lines, finite_bounds, finite = [], [], []
        for i, run in enumerate(runs):
            for line in panel.lines:
                values = line.values(run)
                if values is None:
                    continue
                y = _per_frame(np.asarray(values, dtype=float), rows[i], line.peak)
                ok = y[np.isfinite(y)]
                (finite_bounds if line.bound else finite).append(ok)
                lines.append({"run": i, "bound": line.bound, "y": y})
        if not lines:  # none of the runs has what the panel shows
            continue
        values = np.concatenate([*finite, *finite_bounds, np.zeros(1)])
        hi = float(np.max(values))
        lo = float(min(0.0, np.min(values)))
        scale = [float(np.max(b)) for b in finite_bounds if b.size]
        if panel.limit is not None:
            scale.append(panel.limit)
        clipped = False
        if panel.cap is not None and scale and hi > panel.cap * max(scale):
            hi, clipped = panel.cap * max(scale), True
        if hi <= lo:
            hi = lo + 1.0
        hi += 0.06 * (hi - lo)
        for line in lines:
            line["y"] = [
                float(f"{v:.4g}") if math.isfinite(v) else None for v in line["y"]
            ]
        key = "   ".join(
            ("- - " if line.bound else "— ") + line.label for line in panel.lines
        )
        out.append(
            {
                "title": panel.title,
                "unit": panel.unit(runs[0]),
                "lo": lo,
                "hi": hi,
                "lo_label": f"{lo:.3g}",
                "hi_label": f"{hi:.3g}",
                "limit": panel.limit,
                "key": key + ("   (y-axis clipped)" if clipped else ""),
                "lines": lines,
            }
        )
    return out, times


def _per_frame(values: np.ndarray, rows: np.ndarray, peak: bool) -> np.ndarray:
    """One value per animation frame: sampled, or the peak since the last frame."""
    if not peak or rows.size < 2:
        return values[rows]
    shown = np.nan_to_num(values[: rows[-1] + 1], nan=-np.inf)
    starts = np.minimum(np.r_[0, rows[:-1] + 1], shown.size - 1)
    out = np.maximum.reduceat(shown, starts)
    return np.where(np.isfinite(out), out, np.nan)
