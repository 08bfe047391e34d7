"""PNG figures of scaling runs, in the manner of the paper's Figs. 5-7 and 9.

:func:`write_figures` writes, for each run, one PNG per entry of
:data:`FIGURES`, each of which reads on its own (axis labels with units, the
limits drawn, a legend, a title that names the config or robot and says
whether the filter was on):

- ``path``: the desired path against the actual motion; the joint plane
  ``q1``-``q2`` for a two-joint robot (Fig. 5a), else the position of each
  tool frame of :attr:`Robot.tool_frames` seen from above and from the side;
- ``torque``: per joint, the computed torque before saturation and the
  applied torque, with the torque limits (Figs. 5b, 6c);
- ``velocity``: per joint, the actual and desired velocities, with the
  velocity limits (Figs. 5c, 6d);
- ``acceleration``, ``jerk``, ``torque_rate``: where the robot has those
  limits, per joint, the commands by differences at the period (what the
  arm's own controller checks) against the motion planned on the path, with
  the limits;
- ``x_dot``: ``xdot`` with its bound ``xdot+`` (Figs. 6a, 9a);
- ``x_ddot``: ``xddot`` with the bounds ``U+`` and ``U-`` (Figs. 6b, 9b);
- ``x_vs_r``: ``x(t)`` against ``r(t)``, and the delay ``r - x`` (Fig. 7).

A figure is one entry of :data:`_FIGURES`: a :class:`JointFigure` (one panel
per joint, in a grid: a series against its reference and its limits) or a
function that draws on a matplotlib ``Figure``. Every curve is drawn by
:func:`_curve` in one of the :data:`_STYLES`: a reference (desired,
commanded) is a wide light band under the thin line of what happened, so
that both stay visible where they coincide.

matplotlib is imported when :func:`write_figures` runs, and only its
object-oriented API with the Agg canvas is used: no pyplot state, no
backend switched for the caller.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import TrajscaleError
from ._common import frame_positions, joint_units, path_unit, tool_frames

if TYPE_CHECKING:
    from ..scaling import ScalingResult

__all__ = ["FIGURES", "JointFigure", "import_matplotlib", "write_figures"]

#: Points of the desired path drawn.
PATH_POINTS = 2000
#: Torque axes show at most this multiple of the limit (else clipped, noted).
TORQUE_RANGE = 4.0
#: Quantiles of the acceleration bounds kept in view (they can be huge).
BOUND_QUANTILES = (0.02, 0.98)
#: Colours: desired / reference, actual, limits.
_DESIRED, _ACTUAL, _LIMIT, _COMMANDED = "0.15", "C0", "C3", "C1"

#: How curves are drawn, by role. A reference is a wide translucent band
#: under the thin line of the measured or applied series, so that both stay
#: visible where they coincide; limits and bounds are dashed or dotted.
_STYLES = {
    "reference": {"lw": 4.5, "alpha": 0.35, "solid_capstyle": "butt", "zorder": 2},
    "actual": {"lw": 1.1, "zorder": 3},
    "limit": {"ls": "--", "lw": 1.0, "zorder": 1},
    "bound": {"ls": ":", "lw": 1.4, "zorder": 2.5},
}


def _curve(ax, x, y, role: str, color, label: str | None = None, **extra):
    """Draw one curve in the style of its ``role`` (a key of :data:`_STYLES`)."""
    return ax.plot(x, y, color=color, label=label, **{**_STYLES[role], **extra})


def write_figures(
    results: ScalingResult | Sequence[ScalingResult],
    folder: str | os.PathLike,
    *,
    title: str | None = None,
    dpi: int = 110,
) -> list[Path]:
    """Write the figures of one or several runs as PNG files.

    Files are named ``<run>_<figure>.png``, with ``<run>`` ``filter`` or
    ``no_filter`` (numbered if several runs share one) and ``<figure>`` one
    of :data:`FIGURES`.

    Args:
        results: One :class:`~trajscale.ScalingResult` or several.
        folder: Folder to write to; created if needed.
        title: What the figure titles name first (a config and its robot,
            say), before "with/without the filter"; default: the robot's name.
        dpi: Resolution [dots per inch].

    Returns:
        The files written, in order.

    Raises:
        TrajscaleError: No result given, matplotlib missing, or the folder
            cannot be written.
    """
    runs = [results] if hasattr(results, "robot") else list(results)
    if not runs:
        raise TrajscaleError("nothing to plot: no result given")
    figure_class, canvas_class = import_matplotlib()
    out_dir = Path(folder)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrajscaleError(f"cannot create '{out_dir}': {exc.strerror}") from None
    written = []
    for run, tag in zip(runs, _tags(runs), strict=True):
        mode = "with the filter" if run.use_filter else "without the filter"
        heading = f"{title or run.robot.name}, {mode}"
        for kind in figure_kinds(run.robot):
            draw = _FIGURES[kind]
            fig = figure_class(layout="constrained")
            canvas_class(fig)
            draw(fig, run, heading)
            out = out_dir / f"{tag}_{kind}.png"
            try:
                fig.savefig(out, dpi=dpi)
            except OSError as exc:
                raise TrajscaleError(f"cannot write '{out}': {exc.strerror}") from None
            written.append(out)
    return written


def import_matplotlib():
    """Import matplotlib's ``Figure`` and Agg canvas (no pyplot, no backend switch).

    Raises:
        TrajscaleError: matplotlib is missing, with the extra that installs it.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise TrajscaleError(
            "figures need matplotlib, which is not installed",
            hint='pip install "trajscale[plots]", or pip install -e ".[plots]" '
            "in a clone of the repository",
        ) from None
    return Figure, FigureCanvasAgg


def _tags(runs) -> list[str]:
    tags = ["filter" if run.use_filter else "no_filter" for run in runs]
    out = []
    for i, tag in enumerate(tags):
        if tags.count(tag) > 1:
            tag = f"{tag}_{tags[: i + 1].count(tag)}"
        out.append(tag)
    return out


# --------------------------------------------------------------------------
# Units and labels


def _joint_label(robot, j: int) -> str:
    return f"joint {j + 1} ({robot.joint_names[j]})"


# --------------------------------------------------------------------------
# The figures


def _draw_path(fig, run, heading) -> None:
    robot = run.robot
    xs = np.linspace(0.0, run.path.x_final, PATH_POINTS)
    gamma = run.path.positions(xs)
    e_max = run.metrics.get("e_max")
    err = ""
    if e_max is not None:
        err = f"max joint-space error ||Gamma(x) - q|| = {e_max:.3g} {robot.units()[0]}"
        e_meas = run.metrics.get("e_max_measured", e_max)
        if e_meas != e_max:  # a noisy run
            err += f" (measured q: {e_meas:.3g} {robot.units()[0]})"
    if robot.n == 2:
        units = joint_units(robot)
        fig.set_size_inches(6.4, 6.6)
        ax = fig.add_subplot()
        _curve(ax, gamma[:, 0], gamma[:, 1], "reference", _DESIRED, "desired path")
        _curve(ax, run.q[:, 0], run.q[:, 1], "actual", _ACTUAL, "actual path")
        ax.plot(*run.q[0], "o", color=_ACTUAL, ms=5, label="start")
        ax.set_xlabel(f"q1, {_joint_label(robot, 0)} [{units[0][0]}]")
        ax.set_ylabel(f"q2, {_joint_label(robot, 1)} [{units[1][0]}]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        ax.set_title(err, fontsize="small")
        fig.suptitle(f"{heading}\nPath in joint space, desired against actual")
        return
    frames = tool_frames(robot)
    desired = frame_positions(robot, gamma, frames)
    step = max(1, run.q.shape[0] // PATH_POINTS)
    actual = frame_positions(robot, run.q[::step], frames)
    fig.set_size_inches(11.0, 5.6)
    axes = fig.subplots(1, 2)
    # The side view looks across the horizontal direction the motion spans most.
    points = np.vstack([*desired.values(), *actual.values()])
    side = 0 if np.ptp(points[:, 0]) >= np.ptp(points[:, 1]) else 1
    for ax, (a, b), view in zip(
        axes, ((0, 1), (side, 2)), ("top", "side"), strict=True
    ):
        for i, name in enumerate(frames):
            color = _ACTUAL if len(frames) == 1 else f"C{i}"
            ref = _DESIRED if len(frames) == 1 else color
            of = f" of {name}" if len(frames) > 1 else ""
            path_a, path_d = actual[name], desired[name]
            _curve(
                ax, path_d[:, a], path_d[:, b], "reference", ref, "desired path" + of
            )
            _curve(ax, path_a[:, a], path_a[:, b], "actual", color, "actual path" + of)
            ax.plot(path_a[0, a], path_a[0, b], "o", ms=5, color=color)
        ax.plot([], [], "o", ms=5, color="0.3", label="start")
        ax.set_xlabel(f"{'xyz'[a]} (world) [m]")
        ax.set_ylabel(f"{'xyz'[b]} (world) [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title(f"Seen from the {view} ({'xyz'[a]}-{'xyz'[b]} plane)")
    names = ", ".join(frames)
    what = "tool frames" if len(frames) > 1 else "tool frame"
    fig.suptitle(f"{heading}\nPath of the {what} ({names}); {err}")
    _legend_below(fig, axes[0])


def _legend_below(fig, *axes) -> None:
    """One legend for the figure, below its axes."""
    handles, labels = [], []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    fig.legend(
        handles,
        labels,
        loc="outside lower center",
        ncols=min(len(labels), 4),
        fontsize="small",
        frameon=False,
    )


def _joint_grid(n: int) -> tuple[int, int]:
    """Rows and columns of the per-joint panels (1 column to 3 joints, 2 to 8, 3)."""
    cols = 1 if n <= 3 else 2 if n <= 8 else 3
    return -(-n // cols), cols


def _joint_axes(fig, n: int):
    """One axes per joint, in joint order along the rows of a grid."""
    rows, cols = _joint_grid(n)
    fig.set_size_inches(1.0 + 5.6 * cols if cols > 1 else 8.0, 1.3 + 2.0 * rows)
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).reshape(-1)
    for ax in axes[n:]:
        ax.set_visible(False)
    for j, ax in enumerate(axes[:n]):
        if j + cols >= n:  # nothing below it: the time axis is labelled here
            ax.set_xlabel("t [s]")
            ax.xaxis.set_tick_params(labelbottom=True)
    return axes[:n]


def _limits(ax, limit: float, unit: str, label: str, title: str) -> None:
    """Dashed lines at ``±limit``; the value goes in the axes' title."""
    ax.axhline(limit, ls="--", color=_LIMIT, lw=1.0, label=f"{label} (dashed)")
    ax.axhline(-limit, ls="--", color=_LIMIT, lw=1.0)
    ax.set_title(f"{title}, limit ±{limit:g} {unit}", fontsize="medium", loc="left")


def _clip_to(ax, data: np.ndarray, limit: float, factor: float) -> None:
    """Show ``data`` and the limits, clipped at ``factor`` times the limit."""
    data = data[np.isfinite(data)]  # a rate by differences has no first value
    top = max(float(np.max(np.abs(data), initial=0.0)), limit) * 1.08
    cap = factor * limit
    if top > cap:
        ax.set_ylim(-cap, cap)
        ax.text(
            0.99,
            0.03,
            f"clipped at ±{cap:g} (peak {np.max(np.abs(data), initial=0.0):.3g})",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize="x-small",
            color="0.3",
        )
    else:
        ax.set_ylim(-top, top)


@dataclass(frozen=True)
class JointFigure:
    """A figure of one panel per joint: a series against its reference and limit.

    Attributes:
        title: The figure's subject ("Joint torques and their limits").
        symbol: Symbol of the series on the y axes (``tau``, ``qdot``).
        units: Its units for a prismatic and for a revolute joint.
        reference: Label and ``(steps, n)`` series drawn as a band
            (``run -> array``): what was asked for.
        actual: Label and series drawn as a line on top: what happened.
        limit: Label and the robot's symmetric limits per joint
            (``robot -> array``), or ``None``.
        reference_color: Colour of the reference band.
        active: Whether the figure is drawn for a robot (``robot -> bool``);
            default always.
    """

    title: str
    symbol: str
    units: tuple[str, str]
    reference: tuple[str, Callable]
    actual: tuple[str, Callable]
    limit: tuple[str, Callable] | None = None
    reference_color: str = _DESIRED
    active: Callable | None = None


def _draw_joint_figure(spec: JointFigure, fig, run, heading) -> None:
    robot = run.robot
    axes = _joint_axes(fig, robot.n)
    ref_label, ref_of = spec.reference
    act_label, act_of = spec.actual
    reference, actual = ref_of(run), act_of(run)
    limits = spec.limit[1](robot) if spec.limit else None
    for j, ax in enumerate(axes):
        unit = spec.units[0] if robot.prismatic[j] else spec.units[1]
        _curve(ax, run.t, reference[:, j], "reference", spec.reference_color, ref_label)
        _curve(ax, run.t, actual[:, j], "actual", _ACTUAL, act_label)
        ax.grid(alpha=0.3)
        ax.set_ylabel(f"{spec.symbol}{j + 1} [{unit}]")
        if limits is None or not np.isfinite(limits[j]):  # this joint has none
            ax.set_title(_joint_label(robot, j), fontsize="medium", loc="left")
            continue
        limit = float(limits[j])
        _limits(ax, limit, unit, spec.limit[0], _joint_label(robot, j))
        _clip_to(ax, np.r_[reference[:, j], actual[:, j]], limit, TORQUE_RANGE)
    fig.suptitle(f"{heading}\n{spec.title}")
    _legend_below(fig, axes[0])


#: The per-joint figures, by file-name suffix.
JOINT_FIGURES = {
    "torque": JointFigure(
        title="Joint torques and their limits",
        symbol="tau",
        units=("N", "N m"),
        reference=("commanded, before saturation", lambda run: run.tau_cmd),
        actual=("applied", lambda run: run.tau),
        limit=("torque limit", lambda robot: robot.torque_limit),
        reference_color=_COMMANDED,
    ),
    "velocity": JointFigure(
        title="Joint velocities and their limits",
        symbol="qdot",
        units=("m/s", "rad/s"),
        reference=("desired", lambda run: run.q_dot_d),
        actual=("actual", lambda run: run.q_dot),
        limit=("velocity limit", lambda robot: robot.velocity_limit),
    ),
    "acceleration": JointFigure(
        title="Joint accelerations and their limits",
        symbol="qddot",
        units=("m/s²", "rad/s²"),
        reference=("planned on the path", lambda run: _planned(run)[0]),
        actual=(
            "commanded, by differences at the period",
            lambda run: run.commanded_rates()["acceleration"],
        ),
        limit=("acceleration limit", lambda robot: robot.acceleration_limit),
        active=lambda robot: bool(np.isfinite(robot.acceleration_limit).any()),
    ),
    "jerk": JointFigure(
        title="Joint jerks and their limits",
        symbol="qdddot",
        units=("m/s³", "rad/s³"),
        reference=("planned on the path", lambda run: _planned(run)[1]),
        actual=(
            "commanded, by second differences at the period",
            lambda run: run.commanded_rates()["jerk"],
        ),
        limit=("jerk limit", lambda robot: robot.jerk_limit),
        active=lambda robot: bool(np.isfinite(robot.jerk_limit).any()),
    ),
    "torque_rate": JointFigure(
        title="Torque rates and their limits",
        symbol="taudot",
        units=("N/s", "N m/s"),
        reference=("applied, by differences", lambda run: _applied_rate(run)),
        actual=(
            "commanded, by differences at the period",
            lambda run: run.commanded_rates()["torque_rate"],
        ),
        limit=("torque-rate limit", lambda robot: robot.torque_rate_limit),
        reference_color=_COMMANDED,
        active=lambda robot: bool(np.isfinite(robot.torque_rate_limit).any()),
    ),
}


def _applied_rate(run) -> np.ndarray:
    """``diff(tau) / T`` of the applied torque, a NaN row first."""
    T = float(run.t[1] - run.t[0]) if run.t.size > 1 else 1.0
    return np.vstack([np.full(run.robot.n, np.nan), np.diff(run.tau, axis=0) / T])


def _planned(run) -> tuple[np.ndarray, np.ndarray]:
    """Joint acceleration and jerk of the path state at each sample.

    ``Gamma' xddot + Gamma'' xdot^2`` and ``Gamma' xdddot + 3 Gamma'' xdot
    xddot + Gamma''' xdot^3`` (``xddot`` the period's mean acceleration).
    """
    path = run.path
    _, d1, d2 = path.sample(run.x)
    d3 = path.third(run.x)
    v, a, j = run.x_dot[:, None], run.x_ddot[:, None], run.x_dddot[:, None]
    return d1 * a + d2 * v * v, d1 * j + 3.0 * d2 * v * a + d3 * v**3


def _draw_x_dot(fig, run, heading) -> None:
    unit = path_unit(run.path)
    fig.set_size_inches(8.0, 4.2)
    ax = fig.add_subplot()
    r_dot = np.zeros_like(run.r)
    r_dot[:-1] = np.diff(run.r) / np.diff(run.t)  # forward difference, as the scaler
    _curve(ax, run.t, r_dot, "reference", _DESIRED, "reference rdot")
    label = "xdot (scaled)" if run.use_filter else "xdot = rdot (unscaled)"
    _curve(ax, run.t, run.x_dot, "actual", _ACTUAL, label)
    _curve(ax, run.t, run.vel_max, "bound", _LIMIT, "bound xdot+")
    ax.axhline(0.0, ls=":", color="0.5", lw=1.0, label="bound xdot- = 0")
    finite = np.r_[run.x_dot, r_dot, run.vel_max[np.isfinite(run.vel_max)]]
    hi = float(np.max(finite)) if finite.size else 1.0
    ax.set_ylim(-0.05 * hi, 1.12 * hi if hi > 0 else 1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"xdot [{unit}/s]")
    ax.grid(alpha=0.3)
    fig.suptitle(f"{heading}\nPath velocity and its bound (cf. Figs. 6a, 9a)")
    _legend_below(fig, ax)


def _draw_x_ddot(fig, run, heading) -> None:
    unit = path_unit(run.path)
    fig.set_size_inches(8.0, 4.2)
    ax = fig.add_subplot()
    _curve(ax, run.t, run.acc_max, "bound", _LIMIT, "bound U+")
    _curve(ax, run.t, run.acc_min, "bound", "C2", "bound U-")
    _curve(ax, run.t, run.x_ddot, "actual", _ACTUAL, "xddot", drawstyle="steps-post")
    lo, hi = _bound_range(run)
    ax.set_ylim(lo, hi)
    outside = np.count_nonzero(
        ~np.isfinite(run.acc_min)
        | ~np.isfinite(run.acc_max)
        | (run.acc_min < lo)
        | (run.acc_max > hi)
    )
    if outside:
        ax.text(
            0.99,
            0.03,
            f"y-range clipped: bounds off-scale at {100 * outside / run.t.size:.1f} %"
            " of the steps",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize="x-small",
            color="0.3",
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"xddot [{unit}/s²]")
    ax.grid(alpha=0.3)
    fig.suptitle(f"{heading}\nPath acceleration and its bounds (cf. Figs. 6b, 9b)")
    _legend_below(fig, ax)


def _bound_range(run) -> tuple[float, float]:
    """A y-range showing ``xddot`` and the bulk of ``U-``, ``U+``."""
    acc_min = run.acc_min[np.isfinite(run.acc_min)]
    acc_max = run.acc_max[np.isfinite(run.acc_max)]
    q_lo, q_hi = BOUND_QUANTILES
    lo = min(
        float(np.min(run.x_ddot)),
        float(np.quantile(acc_min, q_lo)) if acc_min.size else 0.0,
        0.0,
    )
    hi = max(
        float(np.max(run.x_ddot)),
        float(np.quantile(acc_max, q_hi)) if acc_max.size else 0.0,
        0.0,
    )
    pad = 0.08 * (hi - lo) if hi > lo else 1.0
    return lo - pad, hi + pad


def _draw_x_vs_r(fig, run, heading) -> None:
    unit = path_unit(run.path)
    fig.set_size_inches(8.0, 5.6)
    top, bottom = fig.subplots(
        2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1.0]}
    )
    _curve(top, run.t, run.r, "reference", _DESIRED, "reference r(t)")
    label = "scaled x(t)" if run.use_filter else "x(t) = r(t) (unscaled)"
    _curve(top, run.t, run.x, "actual", _ACTUAL, label)
    top.axhline(
        run.path.x_final, ls=":", color="0.5", lw=1.0, label="end of path x_final"
    )
    top.set_ylabel(f"x, r [{unit}]")
    top.grid(alpha=0.3)
    m = run.metrics
    lost, regained = (
        m.get("tracking_lost_at") or [],
        m.get("tracking_regained_at") or [],
    )
    for k, t_lost in enumerate(lost):
        bottom.axvline(
            t_lost, color="C3", lw=0.8, label="tracking lost" if k == 0 else None
        )
    for k, t_back in enumerate(regained):
        bottom.axvline(
            t_back, color="C2", lw=0.8, label="tracking regained" if k == 0 else None
        )
    _curve(bottom, run.t, run.r - run.x, "actual", "C4", "delay r - x")
    bottom.set_ylabel(f"r - x [{unit}]")
    bottom.set_xlabel("t [s]")
    bottom.grid(alpha=0.3)
    fig.suptitle(f"{heading}\nTime-law x(t) against the reference r(t) (cf. Fig. 7)")
    _legend_below(fig, top, bottom)


#: Every figure of a run, in order, by file-name suffix: a new figure (a new
#: JointFigure, or a function drawing on a matplotlib Figure) is one entry.
_FIGURES: dict[str, Callable] = {
    "path": _draw_path,
    **{
        name: functools.partial(_draw_joint_figure, spec)
        for name, spec in JOINT_FIGURES.items()
    },
    "x_dot": _draw_x_dot,
    "x_ddot": _draw_x_ddot,
    "x_vs_r": _draw_x_vs_r,
}

#: The figures a run may have, by file-name suffix.
FIGURES = tuple(_FIGURES)


def figure_kinds(robot) -> tuple[str, ...]:
    """The figures written for a run of ``robot``, in order.

    Those of :data:`FIGURES` but for the joint figures of limits it has not
    (acceleration, jerk, torque rate).
    """
    return tuple(
        kind
        for kind in FIGURES
        if (spec := JOINT_FIGURES.get(kind)) is None
        or spec.active is None
        or spec.active(robot)
    )
