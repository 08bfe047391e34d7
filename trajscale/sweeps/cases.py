"""One run of a sweep, where it runs: on a Dask worker or in this process.

:func:`run_case` turns a run's config mapping into a row of results: the
status, the error line if it failed, and every metric. The objects a config
builds (the robot, the path, the time-law and the gains) are built once per
process and reused by every run that shares them (:func:`scenario`): runs
that differ in the simulation (payload, mismatch, noise and its seed,
duration) or the filter's options reuse it; another robot, path, time-law
or gains builds again. Nothing here imports Dask, pandas or pyarrow.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..exceptions import TrajscaleError, one_line

__all__ = [
    "RunOptions",
    "build_signature",
    "check_case",
    "check_here",
    "prepare_installed",
    "run_case",
    "scenario",
]

#: Scenarios kept per process (least recently used dropped): a Panda on a
#: Cartesian path is a few MB.
CACHE_SIZE = 8

#: The statuses of a row: the run ran; it raised a :class:`TrajscaleError`
#: (its message is the row's error); anything else went wrong (an internal
#: error, or the run killed the workers that tried it).
STATUSES = ("ok", "error", "failed")

_SCENARIOS: OrderedDict[str, Any] = OrderedDict()
_BUILDS = 0
#: The sweeps this process runs cases of: id -> (base config, options),
#: installed on each Dask worker by :class:`~trajscale.sweeps.plugin.SweepPlugin`.
_SWEEPS: dict[str, tuple[Mapping[str, Any], RunOptions]] = {}


@dataclass(frozen=True)
class RunOptions:
    """What every run of a sweep shares.

    Attributes:
        source: The base config's file (relative paths in it, error lines).
        lines: Lines of the base config's keys.
        noise: Add the config's measurement noise.
    """

    source: str | None
    lines: Mapping[str, int] = field(default_factory=dict)
    noise: bool = False


def install(sweep_id: str, base: Mapping[str, Any], options: RunOptions) -> None:
    """Make a sweep's base config and options known to this process."""
    _SWEEPS[sweep_id] = (base, options)


def uninstall(sweep_id: str) -> None:
    """Forget a sweep (its scenarios stay cached)."""
    _SWEEPS.pop(sweep_id, None)


def _installed(sweep_id: str, assignments) -> tuple[dict[str, Any], RunOptions]:
    from .spec import configure

    if sweep_id not in _SWEEPS:
        raise RuntimeError(
            f"sweep {sweep_id} is not installed in this worker (its plugin did not run)"
        )
    base, options = _SWEEPS[sweep_id]
    return configure(base, assignments), options


def run_installed(sweep_id: str, assignments) -> dict[str, Any]:
    """:func:`run_case` of the installed sweep's base with ``assignments`` made.

    A task ships only what its run changes; the base goes once per worker.
    """
    try:
        data, options = _installed(sweep_id, assignments)
    except Exception as exc:
        return _failed(exc)
    return run_case(data, options)


def check_installed(sweep_id: str, assignments) -> dict[str, Any]:
    """:func:`check_case` of the installed sweep's base with ``assignments`` made."""
    return check_case(*_installed(sweep_id, assignments))


def prepare_installed(sweep_id: str, runs) -> int:
    """Build the scenarios of the installed sweep's ``runs`` (their assignments).

    A worker given this before its first run runs as a serial sweep does,
    the scenario already built: how many it built now. A config that does
    not build is left to its run (the checks report it).
    """
    built = 0
    for assignments in runs:
        try:
            data, options = _installed(sweep_id, assignments)
            built += scenario(_config(data, options), data, options)[1]
        except TrajscaleError:
            continue
    return built


def builds() -> int:
    """How many scenarios this process has built for sweeps."""
    return _BUILDS


def parse_config(data: Mapping[str, Any], source: str | None, lines: Mapping):
    """``Config.from_dict(data, source=..., lines=...)``.

    Relative paths in the config are relative to ``source``'s folder; errors
    name its file, and the line of their key where ``lines`` has it.
    """
    from ..config import Config

    return Config.from_dict(data, source=source, lines=lines)


def _config(data: Mapping[str, Any], options: RunOptions):
    return parse_config(data, options.source, options.lines)


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def scenario_key(data: Mapping[str, Any], options: RunOptions) -> str:
    """What a config's built objects depend on: robots, path, time-law, gains."""
    parts = {
        k: data.get(k) for k in ("robot", "robots", "path", "time_law", "controller")
    }
    return _canonical({"source": options.source, **parts})


def scenario(
    cfg, data: Mapping[str, Any], options: RunOptions, *, check: bool = False
) -> tuple[Any, bool]:
    """``cfg.build()``, once per process for each robot, path, time-law and gains.

    Args:
        cfg: The run's config.
        data: The mapping it was parsed from.
        options: The sweep's options.
        check: Build anyway (the build checks this config), and keep it.

    Returns:
        The scenario, and whether it was built now.
    """
    global _BUILDS
    key = scenario_key(data, options)
    found = _SCENARIOS.get(key)
    if found is not None and not check:
        _SCENARIOS.move_to_end(key)
        return found, False
    built = cfg.build()
    _BUILDS += 1
    _SCENARIOS[key] = built
    while len(_SCENARIOS) > CACHE_SIZE:
        _SCENARIOS.popitem(last=False)
    return built, True


def build_signature(data: Mapping[str, Any]) -> str:
    """The part of a config that ``Config.build`` checks, as text.

    Runs with one signature pass or fail the build's checks together, so
    the sweep builds one of them to check them all: what the build does
    not look at is left out (the measurement noise, the payload's mass,
    centre of mass and inertia, the values of the mass and friction scales
    but not their length, the filter's margins, the plant's velocity
    saturation); every run's own values are still checked by
    ``Config.from_dict``.
    """
    d = copy.deepcopy(dict(data))
    d.pop("name", None)
    d.pop("description", None)
    sim = d.get("simulation")
    if isinstance(sim, dict):
        sim.pop("noise", None)
        sim.pop("velocity_saturation", None)
        plant = sim.get("plant")
        if isinstance(plant, dict):
            payload = plant.get("payload")
            if isinstance(payload, dict):
                plant["payload"] = {"frame": payload.get("frame")}
            for name in ("mass_scale", "friction_scale"):
                if name in plant:
                    v = plant[name]
                    plant[name] = ["length", len(v)] if isinstance(v, list) else "one"
    flt = d.get("filter")
    if isinstance(flt, dict):
        flt.pop("margin", None)
    return _canonical(d)


def check_case(data: Mapping[str, Any], options: RunOptions) -> dict[str, Any]:
    """Check a run's config as a run would: parse, build, one period.

    Returns:
        ``error`` (the :class:`TrajscaleError`, or ``None``), ``metrics``
        (the metric names a run gives), ``built`` (whether it built its
        scenario) and ``pid``.
    """
    from ..scaling import run_config

    error, names, built = None, [], False
    try:
        cfg = _config(data, options)
        sc, built = scenario(cfg, data, options, check=True)
        result = run_config(
            cfg, sc, noise=options.noise, duration=cfg.controller.period
        )
        names = list(result.metrics)
    except TrajscaleError as exc:
        error = exc
    return {"error": error, "metrics": names, "built": built, "pid": os.getpid()}


def check_here(sw, groups: Mapping[str, int], options: RunOptions):
    """:func:`check_case` of one run per build signature, in this process.

    Args:
        sw: The :class:`~trajscale.sweeps.spec.Sweep`.
        groups: A run index per build signature.
        options: The sweep's options.

    Returns:
        The metric names a run gives, and how many scenarios were built
        (each kept for the runs).

    Raises:
        TrajscaleError: The first run whose check failed, located in the sweep.
    """
    names: list[str] = []
    built = 0
    for index in groups.values():
        checked = check_case(sw.config(index), options)
        built += checked["built"]
        if checked["error"] is not None:
            raise sw.locate(checked["error"], index)
        names = names or checked["metrics"]
    return names, built


def run_case(data: Mapping[str, Any], options: RunOptions) -> dict[str, Any]:
    """Run one config; never raises for the run's own problems.

    Returns:
        ``status`` (:data:`STATUSES`), ``error`` (the message, or ``None``),
        ``metrics`` (list values as JSON text), ``run_time`` [s] (this run,
        building included), ``cpu_time`` [s] (the CPU time of this thread
        during the run: its ``run_time`` less the waits for a core),
        ``built`` (whether it built its scenario) and ``pid`` (the process
        that ran it).
    """
    start = time.perf_counter()
    cpu_start = time.thread_time()
    status, error, metrics, built = "ok", None, {}, False
    try:
        cfg = _config(data, options)
        sc, built = scenario(cfg, data, options)
        metrics = _simulate(cfg, sc, options)
    except TrajscaleError as exc:
        status, error = "error", str(exc)
    except Exception as exc:  # a bug of ours: one row, not a lost sweep
        return _failed(exc, time.perf_counter() - start)
    return {
        "status": status,
        "error": error,
        "metrics": metrics,
        "run_time": time.perf_counter() - start,
        "cpu_time": time.thread_time() - cpu_start,
        "built": built,
        "pid": os.getpid(),
    }


def _failed(exc: Exception, run_time: float | None = None) -> dict[str, Any]:
    return {
        "status": "failed",
        "error": one_line(f"internal error: {type(exc).__name__}: {exc}")[:2000],
        "metrics": {},
        "run_time": run_time,
        "built": False,
        "pid": os.getpid(),
    }


def _simulate(cfg, built, options: RunOptions) -> dict[str, Any]:
    """The run's metrics, list values as JSON (one column type a metric)."""
    from ..scaling import run_config

    result = run_config(cfg, built, noise=options.noise)
    return {k: _cell(v) for k, v in result.metrics.items()}


def _cell(value: Any) -> Any:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def worker_info() -> dict[str, Any]:
    """The trajscale version and process of a worker (a probe)."""
    from .. import __version__

    return {"version": __version__, "pid": os.getpid()}
