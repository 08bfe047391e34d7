"""The ``trajscale`` command line.

``trajscale run CONFIG`` runs a config (a YAML file, or the name of a
bundled one) in closed loop, prints its metrics and a line per file written
(``--trajectory`` the scaled motion as a joint trajectory);
``trajscale franka CONFIG --host HOST`` runs it on a Franka arm (or
franka-sim) through libfranka (:mod:`trajscale.clients`);
``trajscale configs`` lists the bundled configs, ``trajscale robots`` the
robots known by name, ``trajscale schema`` writes the JSON Schema of a
config for editors. Runs longer than :data:`PROGRESS_AFTER` show a
progress bar on stderr when it is a terminal. User errors print one line on
stderr and exit with status 2 (a missing optional package is one, found
before anything runs); unexpected errors exit with status 1 and show their
traceback only under ``--debug``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from collections.abc import Sequence

from ._files import write_text
from .exceptions import TrajscaleError, one_line

__all__ = ["main"]

#: Runs whose wall time exceeds this [s] show a progress bar (on a terminal).
PROGRESS_AFTER = 1.0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2, as for other errors
        self.exit(2, f"trajscale: error: {one_line(message)} (see trajscale --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="trajscale",
        description="Online trajectory scaling for robot manipulators.",
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--version", action="version", version=f"trajscale {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a config in closed loop")
    run.add_argument(
        "config",
        help="YAML config file, or the name of a bundled config "
        "(paper_xy, panda_line, ...: see trajscale configs)",
    )
    run.add_argument(
        "--no-filter", action="store_true", help="follow r(t) unscaled (comparison)"
    )
    run.add_argument("--noise", action="store_true", help="add the config's noise")
    run.add_argument("--json", metavar="FILE", help="write the metrics as JSON")
    run.add_argument("--out", metavar="DIR", help="write the time series (npz, csv)")
    run.add_argument(
        "--html",
        metavar="FILE",
        help="write a meshcat replay (one offline HTML file); with the filter on, "
        "the unscaled comparison is also run and shown beside it",
    )
    run.add_argument(
        "--plots",
        metavar="DIR",
        help="write PNG figures (path, torques, velocities, xdot, xddot, x vs r) "
        "of the run, and of the comparison run if --html made one; needs "
        'matplotlib: pip install "trajscale[plots]"',
    )
    run.add_argument(
        "--trajectory",
        metavar="FILE",
        help="write the scaled motion as a joint trajectory (ROS "
        "trajectory_msgs/JointTrajectory fields) to FILE.json or FILE.csv",
    )
    run.add_argument(
        "--trajectory-period",
        metavar="SECONDS",
        type=float,
        help="resample the trajectory at this period (default: the control period)",
    )
    run.add_argument("--debug", action="store_true", help="show tracebacks")
    _franka_parser(sub)
    _sweep_parser(sub)
    sub.add_parser("configs", help="list the bundled configs, by name")
    sub.add_parser("robots", help="list the robots known by name")
    schema = sub.add_parser(
        "schema", help="write the JSON Schema of a config (for editors)"
    )
    schema.add_argument(
        "file", nargs="?", help="where to write it (default: standard output)"
    )
    return p


def _version() -> str:
    from . import __version__

    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "franka":
            return _franka(args)
        if args.command == "configs":
            return _configs()
        if args.command == "schema":
            return _schema(args.file)
        return _robots()
    except TrajscaleError as exc:
        print(f"trajscale: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("trajscale: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0
    except Exception as exc:  # a bug of ours: say so, briefly
        if args.debug:
            traceback.print_exc()
        print(
            f"trajscale: internal error: {type(exc).__name__}: {one_line(str(exc))} "
            "(rerun with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1


def _run(args) -> int:
    from .config import load_config
    from .scaling import run_config

    _check_viz(args)  # a missing package fails before anything runs
    if args.trajectory:  # a name or period that cannot be written, too
        from .trajectory import _kind_of, _whole_ns

        _kind_of(args.trajectory)
        if args.trajectory_period is not None:
            _whole_ns(args.trajectory_period)
    cfg = load_config(_config_path(args.config))
    use_filter = cfg.filter.enabled and not args.no_filter
    label = cfg.name or os.path.basename(args.config)
    mode = "with the filter" if use_filter else "without the filter"
    bar = _ProgressBar(sys.stderr, f"{label}, {mode}")
    bar.note("loading the robot, the path and the time-law")
    scenario = cfg.build()
    if args.html:  # a mesh that cannot be loaded fails before the simulations
        scenario.robot.visual_model()
    result = run_config(
        cfg, scenario, use_filter=use_filter, noise=args.noise, progress=bar
    )
    bar.close()
    m = result.metrics
    print(
        f"{label}: {result.robot.name}, {mode}" + (", with noise" if args.noise else "")
    )
    print(_table(m, result.robot.units()), flush=True)
    if args.json:
        write_text(args.json, json.dumps(_jsonable(m), indent=2) + "\n")
        _wrote(args.json, "metrics, JSON")
    if args.out:
        for written in _write_series(args.out, result):
            _wrote(written, "time series")
    if args.trajectory:
        from .trajectory import write_trajectory

        traj = write_trajectory(result, args.trajectory, args.trajectory_period)
        _wrote(args.trajectory, f"joint trajectory, {traj.t.size} points")
    if args.html or args.plots:
        _write_viz(args, cfg, scenario, label, result, use_filter)
    return 0


def _franka_parser(sub) -> None:
    fr = sub.add_parser(
        "franka",
        help="run a config on a Franka arm (or franka-sim) through libfranka",
        description="Connect to a Franka arm with pylibfranka, approach the path's "
        "start from where the arm is, run the online scaler in the robot's 1 kHz "
        "torque loop and print the same metrics as trajscale run, from the "
        "measured state. A reflex, a refused or a lost connection is one line "
        'and exit status 2. Needs the franka extra: pip install "trajscale[franka]".',
    )
    fr.add_argument("config", help="YAML config file, or the name of a bundled config")
    fr.add_argument("--host", required=True, help="the robot's address (FCI)")
    fr.add_argument(
        "--no-filter", action="store_true", help="follow r(t) unscaled (comparison)"
    )
    fr.add_argument(
        "--recover",
        action="store_true",
        help="run libfranka's automatic error recovery first (after a reflex)",
    )
    fr.add_argument("--json", metavar="FILE", help="write the metrics as JSON")
    fr.add_argument("--out", metavar="DIR", help="write the time series (npz, csv)")
    fr.add_argument(
        "--html", metavar="FILE", help="write a meshcat replay of the measured run"
    )
    fr.add_argument("--debug", action="store_true", help="show tracebacks")


def _franka(args) -> int:
    from .clients import FrankaClient, run_on_robot
    from .config import load_config

    if args.html:
        from .viz.replay import import_meshcat

        import_meshcat()
    client = FrankaClient(args.host, recover=args.recover)  # a bad address: first
    cfg = load_config(_config_path(args.config))
    use_filter = cfg.filter.enabled and not args.no_filter
    label = cfg.name or os.path.basename(args.config)
    mode = "with the filter" if use_filter else "without the filter"
    scenario = cfg.build()
    if args.html:
        scenario.robot.visual_model()
    run = run_on_robot(cfg, client, scenario=scenario, use_filter=use_filter)
    m = run.metrics
    if run.error is None:
        print(f"{label}: {scenario.robot.name} on {client.name}, {mode}")
        if run.result is not None:
            table = _table(run.result.metrics, scenario.robot.units())
            print(table.replace("simulated time", "time on the path"))
        print(_robot_table(m), flush=True)
    if args.json:
        write_text(args.json, json.dumps(_jsonable(m), indent=2) + "\n")
        _wrote(args.json, "metrics, JSON")
    if args.out and run.result is not None:
        for written in _write_series(args.out, run.result):
            _wrote(written, "time series, measured")
    if args.html and run.result is not None:
        from .viz import write_replay

        title = f"{label} ({scenario.robot.name} on {client.name})"
        page = write_replay([run.result], args.html, title=title)
        _wrote(page, f"replay of the measured run, {page.stat().st_size / 1e6:.1f} MB")
    if run.error is not None:
        print(f"trajscale: error: {run.error}", file=sys.stderr)
        return 2
    if run.outcome != "FINISHED":
        print(
            f"trajscale: error: the motion did not finish: {run.outcome} (scaler "
            f"status {_status_names(run.scaler_status)})",
            file=sys.stderr,
        )
        return 2
    return 0


def _status_names(status) -> str:
    from .command import ScalerStatus

    return str(ScalerStatus(int(status[-1]))) if len(status) else "none"


_ROBOT_ROWS = [
    ("outcome", "outcome", "{}", ""),
    ("approach_time", "approach onto the path's start", "{:.4g}", "s"),
    ("periods", "periods run", "{}", ""),
    ("lost_cycles", "lost cycles (the robot's clock)", "{}", ""),
    ("work_us_mean", "Python work per period, mean", "{:.1f}", "us"),
    ("work_us_p50", "Python work per period, median", "{:.1f}", "us"),
    ("work_us_p99", "Python work per period, 99 %", "{:.1f}", "us"),
    ("work_us_max", "Python work per period, max", "{:.1f}", "us"),
    ("torque_sent_usage", "max |tau sent| / tau_max", "{:.4g}", ""),
    ("torque_rate_sent_usage", "max torque rate sent / limit", "{:.4g}", ""),
    ("realtime_priority", "loop's real-time priority (SCHED_FIFO)", "{}", ""),
]


def _robot_table(m: dict) -> str:
    lines = []
    for key, what, fmt, unit in _ROBOT_ROWS:
        v = m.get(key)
        text = "-" if v is None else fmt.format(v)
        lines.append(f"  {what:40s} {text:>14s} {unit}".rstrip())
    return "\n".join(lines)


def _sweep_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep",
        help="run many variants of a config (a sweep file) on every core or Dask",
        description="Run every case of a sweep file on worker processes of this "
        "machine (by default one per core) or on a Dask cluster, and write one "
        "row per run to a Parquet file; rerun to resume. Needs the sweep extra.",
    )
    sw.add_argument(
        "sweep",
        help="sweep YAML file, or the name of a bundled sweep (configs/sweeps/)",
    )
    sw.add_argument(
        "--out",
        metavar="FILE",
        help="result file, Parquet (default: NAME.parquet here); runs already in "
        "it are not run again",
    )
    sw.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of a local sweep (default: one per core); 1 runs here",
    )
    sw.add_argument(
        "--backend",
        choices=("processes", "dask"),
        default="processes",
        help="a local sweep's workers: processes started from this one "
        "(default), or a local Dask cluster (its dashboard)",
    )
    sw.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="use the Dask scheduler at ADDRESS (tcp://host:8786) and its workers",
    )
    sw.add_argument("--limit", type=int, metavar="N", help="run the first N cases only")
    sw.add_argument(
        "--figure",
        metavar="FILE",
        help="the summary figure, PNG (default: beside --out); needs matplotlib",
    )
    sw.add_argument("--no-figure", action="store_true", help="no summary figure")
    sw.add_argument("--debug", action="store_true", help="show tracebacks")


def _sweep(args) -> int:
    from pathlib import Path

    from .sweeps import SweepInterrupted, load_sweep, sweep
    from .sweeps.progress import TerminalProgress

    figure = None if args.no_figure else args.figure
    if figure:
        from .viz.plots import import_matplotlib

        import_matplotlib()  # asked for: a missing package fails first
    spec = load_sweep(args.sweep)
    out = Path(args.out or f"{spec.name}.parquet")
    if figure is None and not args.no_figure:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is not None:
            figure = str(out.with_suffix(".png"))
    bar = TerminalProgress(sys.stderr, spec.name, out=sys.stdout)
    try:
        result = sweep(
            spec,
            out=out,
            workers=args.workers,
            scheduler=args.scheduler,
            backend=args.backend,
            limit=args.limit,
            progress=bar,
            log=bar.say,
        )
    except SweepInterrupted as exc:
        bar.clear()
        print(
            f"trajscale: interrupted: {exc.done} of {exc.total} runs in {exc.path}; "
            "the same command goes on from there",
            file=sys.stderr,
        )
        return 130
    bar.clear()
    print(result.summary(), flush=True)
    _wrote(out, f"{len(result.table)} rows, Parquet")
    if figure:
        _wrote(result.write_figure(figure), "summary figure")
    elif not args.no_figure:
        print(
            "(no summary figure: matplotlib is not installed; "
            'pip install "trajscale[plots]")'
        )
    return 0


def _config_path(name: str) -> str:
    """A config file: ``name`` itself, else the bundled config of that name."""
    from ._resources import bundled, configs_dir

    if os.path.exists(name):
        return name
    found = bundled(name, configs_dir())
    if found is not None:
        return found
    from .exceptions import ConfigError

    raise ConfigError(
        f"config file '{name}' not found",
        hint="give a YAML file or the name of a bundled config; "
        "trajscale configs lists them",
    )


def _wrote(path, what: str) -> None:
    print(f"wrote {path} ({what})", flush=True)


def _check_viz(args) -> None:
    if args.html:
        from .viz.replay import import_meshcat

        import_meshcat()
    if args.plots:
        from .viz.plots import import_matplotlib

        import_matplotlib()


def _write_viz(args, cfg, scenario, label: str, result, use_filter: bool) -> None:
    """The replay (with the unscaled comparison run) and the figures."""
    from .scaling import run_config
    from .viz import write_figures, write_replay

    runs = [result]
    if args.html and use_filter:
        bar = _ProgressBar(sys.stderr, f"{label}, without the filter (comparison)")
        runs.append(
            run_config(cfg, scenario, use_filter=False, noise=args.noise, progress=bar)
        )
        bar.close()
    title = f"{label} ({result.robot.name})" + (", with noise" if args.noise else "")
    if args.html:
        page = write_replay(runs, args.html, title=title)
        what = "replay with the unscaled comparison" if len(runs) > 1 else "replay"
        size = page.stat().st_size / 1e6
        _wrote(page, f"{what}, {size:.1f} MB, opens offline in a browser")
    if args.plots:
        for figure in write_figures(runs, args.plots, title=title):
            _wrote(figure, "figure")


def _configs() -> int:
    import yaml

    from ._resources import configs_dir

    folder = configs_dir()
    for path in sorted(folder.glob("*.yaml")):
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
            what = str(data.get("description", "")) if isinstance(data, dict) else ""
        except (OSError, yaml.YAMLError):
            what = ""
        print(f"{path.stem:20s} {what}".rstrip())
    print(f"(in {folder}; run one with: trajscale run NAME)")
    sweeps = sorted(p.stem for p in (folder / "sweeps").glob("*.yaml"))
    if sweeps:
        print(f"sweeps: {', '.join(sweeps)} (run one with: trajscale sweep NAME)")
    return 0


def _schema(file: str | None) -> int:
    from .config import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if file is None:
        sys.stdout.write(text)
    else:
        write_text(file, text)
        _wrote(file, "JSON Schema of a config")
    return 0


def _robots() -> int:
    from .robot import available_robots

    for name, what in available_robots().items():
        print(f"{name:20s} {what}")
    return 0


_ROWS = [
    ("e_max", "max path error ||Gamma(x) - q||", "{:.4g}", "{q}"),
    ("e_max_component", "max path error |Gamma(x) - q|_inf", "{:.4g}", "{q}"),
    ("e_max_measured", "max path error ||Gamma(x) - q_meas||", "{:.4g}", "{q}"),
    (
        "e_max_measured_component",
        "max path error |Gamma(x) - q_meas|_inf",
        "{:.4g}",
        "{q}",
    ),
    ("e_tool_max", "max tool position error", "{:.4g}", "m"),
    ("t_end", "simulated time", "{:.4g}", "s"),
    ("x_final", "final path parameter x", "{:.6g}", ""),
    ("t_arrival", "first arrival at x_final", "{:.4g}", "s"),
    ("torque_usage", "max |tau_cmd| / tau_max", "{:.4g}", ""),
    ("torque_excess", "max torque excess before saturation", "{:.4g}", "{tau}"),
    ("velocity_excess", "max joint velocity excess (commanded)", "{:.4g}", "{v}"),
    ("saturated_steps", "steps with saturated torque", "{}", ""),
    ("infeasible_steps", "steps with infeasible bounds", "{}", ""),
    ("infeasible_intervals", "infeasible bounds during", "{}", "s"),
    ("must_brake_steps", "steps that must brake (bound held)", "{}", ""),
    ("must_accelerate_steps", "steps that must accelerate (bound held)", "{}", ""),
    ("tracking_lost_at", "tracking of r lost at", "{}", "s"),
    ("tracking_regained_at", "tracking of r regained at", "{}", "s"),
    ("residual_max", "max torque residual / tau_max", "{:.3g}", ""),
    ("mismatch_steps", "steps reporting a model mismatch", "{}", ""),
    ("us_per_period", "compute time per period", "{:.1f}", "us"),
]


def _table(m: dict, units: tuple[str, str, str]) -> str:
    u_q, u_v, u_tau = units
    lines = []
    for key, what, fmt, unit in _ROWS:
        if key not in m:
            continue
        v = m[key]
        if v is None or v == []:
            text, unit = ("never" if v is None else "-"), ""
        elif isinstance(v, list):
            items = [
                f"{x[0]:.3f}-{x[1]:.3f}" if isinstance(x, list) else f"{x:.3f}"
                for x in v[:4]
            ]
            text = ", ".join(items) + (" ..." if len(v) > 4 else "")
        else:
            text = fmt.format(v)
        unit = unit.format(q=u_q, v=u_v, tau=u_tau)
        lines.append(f"  {what:40s} {text:>14s} {unit}".rstrip())
    return "\n".join(lines)


def _jsonable(m: dict) -> dict:
    def fix(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, list):
            return [fix(x) for x in v]
        return v

    return {k: fix(v) for k, v in m.items()}


def _write_series(folder: str, result) -> list[str]:
    """``series.npz`` and ``series.csv`` in ``folder``; returns their paths."""
    import numpy as np

    npz, csv = os.path.join(folder, "series.npz"), os.path.join(folder, "series.csv")
    try:
        os.makedirs(folder, exist_ok=True)
        series = result.series()
        np.savez_compressed(npz, **series)
        columns, header = [], []
        for name, arr in series.items():
            if arr.ndim == 1:
                columns.append(arr[:, None])
                header.append(name)
            else:
                columns.append(arr)
                header += [f"{name}_{j}" for j in range(arr.shape[1])]
        np.savetxt(
            csv,
            np.hstack(columns),
            delimiter=",",
            header=",".join(header),
            comments="",
        )
    except OSError as exc:
        raise TrajscaleError(f"cannot write to '{folder}': {exc.strerror}") from None
    return [npz, csv]


class _ProgressBar:
    """A one-line bar on a terminal, shown once a run passes PROGRESS_AFTER."""

    def __init__(self, stream, label: str = ""):
        self.stream = stream
        self.label = label
        self.start = time.perf_counter()
        self.shown = False
        self.first: tuple[float, float] | None = None  # first report: time, fraction
        self.enabled = hasattr(stream, "isatty") and stream.isatty()

    def note(self, text: str) -> None:
        """Say what is being done, until the bar replaces it (terminal only)."""
        if self.enabled:
            self.stream.write(f"\r{self.label[:60]}: {text} ...\x1b[K")
            self.stream.flush()
            self.shown = True

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.first is None:
            self.first = (now, fraction)
        if now - self.start < PROGRESS_AFTER and not self.shown:
            return
        self.shown = True
        width = 30
        done = int(width * fraction)
        t0, f0 = self.first
        rate = (fraction - f0) / (now - t0) if now > t0 else 0.0
        eta = f"{(1.0 - fraction) / rate:5.1f} s left" if rate > 0 else ""
        self.stream.write(
            f"\r{self.label[:60]}  [{'#' * done}{'.' * (width - done)}]"
            f" {100 * fraction:5.1f} %  {eta}\x1b[K"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
