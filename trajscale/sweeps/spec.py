"""Sweep files: a base config and what varies, by dotted config key.

A sweep file names a base config (a YAML file or a bundled config's name)
and what varies from run to run, each by its dotted config key
(``simulation.plant.payload.mass``, ``controller.kp``, ``time_law.pieces[1].until``):

.. code-block:: yaml

    name: panda_payload
    base: panda_line               # a bundled config, or a file beside this one
    noise: true                    # run with the config's measurement noise
    set:                           # the same in every run
      simulation.duration: 1.0
    grid:                          # every combination of these lists
      filter.guard: [false, true]
    zip:                           # lists of one length, taken together
      controller.kp:
        - [300, 300, 300, 300, 40, 40, 15]
        - [200, 200, 200, 200, 30, 30, 10]
      controller.kv: [[20, 20, 20, 20, 3, 3, 1], [15, 15, 15, 15, 2, 2, 1]]
    random:                        # count draws, the same for every grid point
      count: 100
      seed: 1
      values:
        simulation.plant.payload.mass: {uniform: [0.1, 3.0]}
        simulation.plant.mass_scale: {normal: [1.0, 0.05], within: [0.8, 1.2]}
        simulation.noise.seed: {integers: [0, 999999]}
    pass:                          # beyond the limits: metric -> largest allowed
      e_max: 2.0e-3

The runs are every grid combination (the first key varying slowest), times
every zip entry, times every random draw, in that order. Grid and zip
values are a list, or ``{range: [start, stop, step]}`` (integers, ``stop``
excluded), ``{linspace: [a, b, n]}``, ``{geomspace: [a, b, n]}``, or files:
``{files: [a.yaml, paths/*.yaml]}`` or ``{folder: paths/}`` (every ``.yaml``
of it, sorted), each file holding the value (a ``path:`` section's
content, say) or, for a top-level key, a partial config holding that key
whose sections (the ``path`` and its ``time_law``) replace the base's.
Random values are ``{uniform: [low, high]}``, ``{log_uniform: [low,
high]}``, ``{normal: [mean, std]}`` (``within: [low, high]`` redraws
outside), ``{integers: [low, high]}`` (both included), each optionally with
``size: n`` for a list of ``n`` draws; each key has its own stream of the
seed, so adding a key leaves the others' draws as they were.

``time_law.speed`` is the sweep's own key: it runs any time-law of the
bundled types ``s`` times faster, ``r_s(t) = r(s t)`` (the paper's
piecewise polynomial keeps its shape). Values are set in the order
written: ``set``, then ``grid``, ``zip`` and ``random``; a key that does not
exist yet is created (``simulation.plant`` on a config without one).

:func:`load_sweep` checks the file like a config is checked, naming the
key, the file and the line; :meth:`Sweep.config` builds the config of one
run, and :func:`trajscale.sweeps.run.validate` checks every run before any
is scheduled.
"""

from __future__ import annotations

import copy
import difflib
import glob
import hashlib
import json
import math
import os
import re
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._numbers import parse_number
from .._yaml import kind_of as _kind
from .._yaml import line_of, read_yaml_file
from ..exceptions import ConfigError, TrajscaleError
from .cases import parse_config
from .keys import (
    SPEED_KEY,
    _assign,
    _KeyError,
    _positive_number,
    configure,
    scaled_time_law,  # noqa: F401 (re-exported: trajscale.sweeps.spec.scaled_time_law)
    split_key,
)

__all__ = [
    "DEFAULT_CRITERIA",
    "SPEED_KEY",
    "Axis",
    "Origin",
    "Sweep",
    "load_sweep",
]

#: Largest sweep file (and path file) [bytes].
MAX_SWEEP_BYTES = 256 * 2**10
#: Most runs a sweep may hold (grid x zip x random count).
MAX_CASES = 10**7
#: Most values one ``range``, ``linspace``, ``geomspace`` or file list gives.
MAX_VALUES = 10**6

#: The checks every run must pass (``pass:`` may change or drop them, with
#: ``null``): the commanded torque within its limits (to rounding), the
#: commanded joint velocities within 1e-3 [m/s or rad/s] of theirs (a
#: bound that falls is followed one period late: a few 1e-6 over it is
#: usual), no step with infeasible bounds, at the path end within the
#: simulated time.
DEFAULT_CRITERIA: dict[str, tuple[str, float]] = {
    "torque_excess": ("max", 0.0),
    "velocity_excess": ("max", 1e-3),
    "infeasible_steps": ("max", 0.0),
    "t_arrival": ("max", math.inf),
}

_TOP_KEYS = {"name", "description", "base", "noise", "set", "grid", "zip", "random"}
_TOP_KEYS |= {"pass"}
_GRID_FORMS = {"range", "linspace", "geomspace", "files", "folder"}
_DISTRIBUTIONS = {"uniform", "log_uniform", "normal", "integers"}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Origin:
    """Where a value of the runs came from, for error messages.

    Attributes:
        key: The sweep entry (``grid.time_law.speed[2]``).
        source: The sweep file (or a path file), if any.
        line: The line in ``source``.
        file_lines: The key lines of a path file the value was read from.
        prefix: The config key a path file's own keys sit under (``path``),
            ``""`` for a partial config.
    """

    key: str
    source: str | None = None
    line: int | None = None
    file_lines: Mapping[str, int] | None = None
    prefix: str = ""


@dataclass(frozen=True)
class Axis:
    """One varied key and its values.

    Attributes:
        key: The dotted config key (or :data:`SPEED_KEY`).
        block: ``"grid"``, ``"zip"`` or ``"random"``.
        assignments: Per value, the ``(key, value)`` pairs it sets: one, or
            a partial config's sections.
        labels: Per value, what the results table shows: a number, a
            string, a file name, JSON for a list.
        origins: Per value, where it came from.
    """

    key: str
    block: str
    assignments: tuple[tuple[tuple[str, Any], ...], ...]
    labels: tuple[Any, ...]
    origins: tuple[Origin, ...]

    def __len__(self) -> int:
        return len(self.labels)


@dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep file (see the module docstring).

    Attributes:
        name: The sweep's name (the file's stem by default).
        description: What it is for.
        source: The sweep file, or ``None`` for a mapping.
        base_source: The base config's file (for its relative paths and
            its lines in errors).
        base: The base config as a mapping, with ``set`` applied.
        base_lines: Lines of the base's keys in ``base_source``.
        noise: Whether the runs add the config's measurement noise.
        axes: The varied keys: grid, zip, then random.
        count: Random draws per grid and zip combination (1 without
            ``random``).
        criteria: The pass checks, metric -> ``("max" | "min", value)``.
        lines: Lines of the sweep file's keys.
    """

    name: str
    description: str
    source: str | None
    base_source: str | None
    base: Mapping[str, Any]
    base_lines: Mapping[str, int]
    noise: bool
    axes: tuple[Axis, ...]
    count: int
    criteria: Mapping[str, tuple[str, float]]
    fixed: tuple[tuple[str, Any, Origin], ...] = ()
    lines: Mapping[str, int] = field(default_factory=dict, repr=False)

    # ---- the runs

    def __len__(self) -> int:
        return math.prod(self._sizes())

    def _sizes(self) -> list[int]:
        grid = [len(a) for a in self.axes if a.block == "grid"]
        zips = [len(a) for a in self.axes if a.block == "zip"]
        return [*grid, zips[0] if zips else 1, self.count]

    @property
    def columns(self) -> list[str]:
        """The varied keys, the columns of the results that say what a run is."""
        return [a.key for a in self.axes]

    def elements(self, index: int) -> list[int]:
        """Which value of each axis run ``index`` takes."""
        if not 0 <= index < len(self):
            raise IndexError(f"run {index} of a sweep of {len(self)}")
        sizes = self._sizes()
        picks = []
        for size in reversed(sizes):
            picks.append(index % size)
            index //= size
        picks.reverse()  # grid axes, then the zip entry, then the draw
        n_grid = len(sizes) - 2
        out = []
        for i, axis in enumerate(self.axes):
            if axis.block == "grid":
                out.append(picks[i])
            elif axis.block == "zip":
                out.append(picks[n_grid])
            else:
                out.append(picks[n_grid + 1])
        return out

    def values(self, index: int) -> dict[str, Any]:
        """The varied values of run ``index``, as the results table shows them."""
        return {
            a.key: a.labels[e]
            for a, e in zip(self.axes, self.elements(index), strict=True)
        }

    def describe(self, index: int, width: int = 200) -> str:
        """``run 3 of 20: key = value, ...`` for messages."""
        parts = [f"{k} = {_short(v)}" for k, v in self.values(index).items()]
        text = f"run {index} of {len(self)}" + (
            ": " + ", ".join(parts) if parts else ""
        )
        return text if len(text) <= width else text[: width - 3] + "..."

    def assignments(self, index: int) -> list[tuple[str, Any]]:
        """What run ``index`` sets on the base, in order: ``(key, value)``.

        :func:`configure` of the base and these is the run's config (the
        ``set`` values other than a speed are in the base already).
        """
        out = [(k, v) for k, v, _ in self.fixed if k == SPEED_KEY]
        for axis, e in zip(self.axes, self.elements(index), strict=True):
            out += axis.assignments[e]
        return out

    def config(self, index: int) -> dict[str, Any]:
        """The config mapping of run ``index`` (for ``Config.from_dict``).

        Raises:
            ConfigError: A key that cannot be set (an index beyond a list, a
                key under a number), naming the sweep entry.
        """
        try:
            return configure(self.base, self.assignments(index))
        except _KeyError as exc:
            origins = [o for k, _, o in self.fixed if k == SPEED_KEY]
            for axis, e in zip(self.axes, self.elements(index), strict=True):
                origins += [axis.origins[e]] * len(axis.assignments[e])
            origin = origins[exc.position]
            raise self._error(origin, exc.key, exc.message, index) from None

    def key(self, index: int) -> str:
        """The stable key of run ``index``: a hash of its whole config.

        The same run (same config, same noise option) has the same key in
        every sweep, process and machine; a change to the base, ``set`` or
        the values gives another.
        """
        return case_key(self.config(index), self.noise)

    def origins(self, index: int) -> list[tuple[str, Origin]]:
        """``(config key, origin)`` of every value run ``index`` sets."""
        out = [(k, o) for k, _, o in self.fixed]
        for axis, e in zip(self.axes, self.elements(index), strict=True):
            out += [(k, axis.origins[e]) for k, _ in axis.assignments[e]]
        return out

    def locate(self, exc: TrajscaleError, index: int) -> TrajscaleError:
        """``exc`` (from run ``index``'s config) located in the sweep.

        An error about a key the sweep sets (or under one) names the sweep
        entry's file and line, or the path file's; any other keeps the base
        config's. The message says which run.
        """
        k = exc.key or ""
        found = None
        for key, origin in self.origins(index):
            if _under(k, key) and (found is None or len(key) >= len(found[0])):
                found = (key, origin)
        if found is None:
            found = next(
                ((key, o) for key, o in self.origins(index) if _under(key, k) and k),
                None,
            )
        source, line = exc.source, exc.line
        if found is not None:
            key, origin = found
            source, line = origin.source, origin.line
            if origin.file_lines is not None:
                rel = k[len(origin.prefix) :].lstrip(".") if origin.prefix else k
                line = line_of(origin.file_lines, rel) or 1
        message = f"{exc.message} ({self.describe(index)})"
        return type(exc)(message, key=exc.key, source=source, line=line, hint=exc.hint)

    def _error(self, origin: Origin, key: str, message: str, index: int) -> ConfigError:
        return ConfigError(
            f"{message} ({self.describe(index)})",
            key=key,
            source=origin.source,
            line=origin.line,
        )

    def cases(self, limit: int | None = None) -> Iterator[int]:
        """The run indices, the first ``limit`` only if given."""
        n = len(self) if limit is None else min(limit, len(self))
        return iter(range(n))


def case_key(config: Mapping[str, Any], noise: bool) -> str:
    """A 16-hex-digit hash of a run's config and noise option."""
    text = json.dumps(
        {"config": config, "noise": bool(noise)},
        sort_keys=True,
        separators=(",", ":"),
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _under(key: str, parent: str) -> bool:
    """Whether dotted ``key`` is ``parent`` or inside it."""
    return key == parent or key.startswith((parent + ".", parent + "["))


def _short(value: Any, width: int = 40) -> str:
    text = f"{value:.6g}" if isinstance(value, float) else str(value)
    return text if len(text) <= width else text[: width - 3] + "..."


# --------------------------------------------------------------------------
# Loading


def load_sweep(spec: Any) -> Sweep:
    """Read and validate a sweep: a file, a bundled sweep's name, or a mapping.

    A name without a file of that name is looked up in the bundled
    ``configs/sweeps/``. Relative paths in a file (its base config, path
    files) are relative to the file; in a mapping, to the working directory.

    Raises:
        ConfigError: Naming the key, and the file and line, of any problem.
    """
    if isinstance(spec, Sweep):
        return spec
    if isinstance(spec, Mapping):
        return _Loader(None, {}).sweep(spec)
    if not isinstance(spec, (str, os.PathLike)):
        raise ConfigError(
            f"expected a sweep file, a bundled sweep's name or a mapping, got "
            f"{type(spec).__name__}"
        )
    path = sweep_path(os.fspath(spec))
    data, lines = read_yaml(path, "sweep file")
    return _Loader(os.path.abspath(path), lines).sweep(data)


def sweep_path(name: str) -> str:
    """A sweep file: ``name`` itself, else the bundled sweep of that name."""
    from .._resources import bundled, configs_dir

    if os.path.exists(name):
        return name
    found = bundled(name, configs_dir() / "sweeps")
    if found is not None:
        return found
    known = sorted(p.stem for p in (configs_dir() / "sweeps").glob("*.yaml"))
    raise ConfigError(
        f"sweep file '{name}' not found",
        hint="give a sweep YAML file or the name of a bundled one"
        + (f" ({', '.join(known)})" if known else ""),
    )


def read_yaml(path: str, what: str) -> tuple[Any, dict[str, int]]:
    """The data and key lines of a bounded YAML file.

    Raises:
        ConfigError: Missing, unreadable, oversized, not UTF-8 or not YAML.
    """
    return read_yaml_file(
        path,
        what,
        MAX_SWEEP_BYTES,
        size_hint=f"give a YAML file of at most {MAX_SWEEP_BYTES // 2**10} KiB",
    )


class _Loader:
    def __init__(self, source: str | None, lines: Mapping[str, int]):
        self.source = source
        self.lines = lines
        self.folder = os.path.dirname(source) if source else os.getcwd()

    def error(self, key: str, message: str, hint: str | None = None) -> ConfigError:
        return ConfigError(
            message,
            key=key,
            source=self.source,
            line=line_of(self.lines, key),
            hint=hint,
        )

    def origin(self, key: str) -> Origin:
        return Origin(key=key, source=self.source, line=line_of(self.lines, key))

    def mapping(self, value, key: str, allowed=None, required=()) -> Mapping:
        if not isinstance(value, Mapping):
            raise self.error(key or "sweep", f"expected a mapping, got {_kind(value)}")
        if allowed is not None:
            for k in value:
                if not isinstance(k, str) or k not in allowed:
                    close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
                    raise self.error(
                        f"{key}.{k}" if key else str(k),
                        "unknown key",
                        hint=f"did you mean '{close[0]}'?"
                        if close
                        else "valid keys: " + ", ".join(sorted(allowed)),
                    )
        for k in required:
            if k not in value:
                raise self.error(
                    f"{key}.{k}" if key else k,
                    "missing",
                    hint=f"add '{k}' to the {key or 'sweep'}",
                )
        return value

    def number(self, value, key: str) -> float:
        try:
            v = parse_number(value)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        if not math.isfinite(v):
            raise self.error(key, f"must be finite, got {value!r}")
        return v

    def integer(self, value, key: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {_kind(value)}")
        if not low <= value <= high:
            raise self.error(
                key, f"expected an integer from {low} to {high}, got {value}"
            )
        return value

    def config_key(self, key: Any, where: str) -> str:
        try:
            if not isinstance(key, str):
                raise ValueError(f"expected a dotted config key, got {_kind(key)}")
            split_key(key)
        except ValueError as exc:
            raise self.error(f"{where}.{key}", str(exc)) from None
        return key

    # ---- the file

    def sweep(self, data) -> Sweep:
        data = self.mapping(data, "", _TOP_KEYS, ("base",))
        if not any(k in data for k in ("grid", "zip", "random")):
            raise self.error(
                "grid",
                "nothing varies",
                hint="give a grid, a zip or random values (trajscale run runs "
                "one config)",
            )
        base_source, base, base_lines = self.base(data["base"])
        noise = data.get("noise", False)
        if not isinstance(noise, bool):
            raise self.error("noise", f"expected true or false, got {noise!r}")
        fixed = []
        base = copy.deepcopy(base)
        if "set" in data:
            for k, v in self.mapping(data["set"], "set").items():
                key = self.config_key(k, "set")
                origin = self.origin(f"set.{key}")
                if key != SPEED_KEY:
                    try:
                        _assign(base, key, copy.deepcopy(v))
                    except _KeyError as exc:
                        raise self.error(f"set.{key}", str(exc)) from None
                else:
                    self.speed(v, f"set.{key}")
                fixed.append((key, v, origin))
        axes: list[Axis] = []
        if "grid" in data:
            for k, v in self.mapping(data["grid"], "grid").items():
                axes.append(self.listed(self.config_key(k, "grid"), v, "grid"))
        if "zip" in data:
            zipped = []
            for k, v in self.mapping(data["zip"], "zip").items():
                zipped.append(self.listed(self.config_key(k, "zip"), v, "zip"))
            lengths = {len(a) for a in zipped}
            if len(lengths) > 1:
                sizes = ", ".join(f"{a.key}: {len(a)}" for a in zipped)
                raise self.error(
                    "zip",
                    f"lists of different lengths ({sizes})",
                    hint="zip "
                    "takes its lists together, entry by entry: give them one length",
                )
            axes += zipped
        count = 1
        if "random" in data:
            count, drawn = self.random(data["random"])
            axes += drawn
        keys = [a.key for a in axes]
        for i, k in enumerate(keys):
            block = axes[i].block
            where = f"random.values.{k}" if block == "random" else f"{block}.{k}"
            if k in keys[:i]:
                raise self.error(where, "varied twice")
            if not noise and _under(k, "simulation.noise"):
                raise self.error(
                    where,
                    "varies the measurement noise, but the runs have none",
                    hint="add 'noise: true' to the sweep",
                )
        zips = [len(a) for a in axes if a.block == "zip"][:1]
        total = math.prod([len(a) for a in axes if a.block == "grid"] + zips + [count])
        if total > MAX_CASES:
            raise self.error(
                "grid",
                f"{total:.3g} runs, more than the {MAX_CASES:.0e} a sweep may hold",
            )
        name = data.get("name")
        if name is None:
            name = (
                os.path.splitext(os.path.basename(self.source))[0]
                if self.source
                else "sweep"
            )
        elif not isinstance(name, str) or not name.strip():
            raise self.error("name", f"expected a non-empty string, got {name!r}")
        return Sweep(
            name=name,
            description=str(data.get("description", "")),
            source=self.source,
            base_source=base_source,
            base=base,
            base_lines=base_lines,
            noise=noise,
            axes=tuple(axes),
            count=count,
            criteria=self.criteria(data.get("pass", {})),
            fixed=tuple(fixed),
            lines=dict(self.lines),
        )

    def base(self, value) -> tuple[str | None, dict, dict[str, int]]:
        """The base config: ``(file, mapping, key lines)``, checked alone."""
        from ..config import load_config

        if isinstance(value, Mapping):  # a config written in the sweep itself
            lines = {
                k[len("base.") :]: v
                for k, v in self.lines.items()
                if k.startswith("base.")
            }
            parse_config(copy.deepcopy(dict(value)), self.source, lines)
            return self.source, copy.deepcopy(dict(value)), lines
        if not isinstance(value, str) or not value.strip():
            raise self.error(
                "base",
                "expected a config file or a bundled config's name, got "
                + _kind(value),
            )
        path = self.base_path(value)
        load_config(path)  # the base alone, with its own file and lines
        data, lines = read_yaml(path, "config file")
        return os.path.abspath(path), data, lines

    def base_path(self, name: str) -> str:
        from .._resources import bundled, configs_dir

        candidate = os.path.join(self.folder, os.path.expanduser(name))
        if os.path.exists(candidate):
            return candidate
        found = bundled(name, configs_dir())
        if found is not None:
            return found
        raise self.error(
            "base",
            f"config '{name}' not found (looked for {candidate} and a bundled config)",
            hint="give a config file (relative to the sweep file) or the name of "
            "a bundled config: trajscale configs lists them",
        )

    def speed(self, value, key: str) -> float:
        try:
            return _positive_number(value)
        except _KeyError as exc:
            raise self.error(key, str(exc)) from None

    # ---- grid and zip values

    def listed(self, key: str, value, block: str) -> Axis:
        where = f"{block}.{key}"
        if isinstance(value, list):
            if not value:
                raise self.error(where, "an empty list: nothing to run")
            values = value
            origins = [self.origin(f"{where}[{i}]") for i in range(len(values))]
            return self.axis(key, block, values, origins, where)
        if not isinstance(value, Mapping):
            raise self.error(
                where,
                "expected a list of values or one of "
                f"{{{', '.join(sorted(_GRID_FORMS))}}}, got {_kind(value)}",
                hint="a single value goes under 'set'",
            )
        forms = [k for k in value if k in _GRID_FORMS]
        if len(forms) != 1:
            allowed = _GRID_FORMS | {"pattern"}
            self.mapping(value, where, allowed)
            raise self.error(
                where,
                "give exactly one of " + ", ".join(sorted(_GRID_FORMS)),
            )
        form = forms[0]
        if form in ("files", "folder"):
            self.mapping(
                value,
                where,
                {"files", "folder", "pattern"}
                - {{"files": "folder", "folder": "files"}[form]},
            )
            return self.files(key, block, value, form, where)
        self.mapping(value, where, {form})
        args = value[form]
        fkey = f"{where}.{form}"
        if not isinstance(args, list):
            raise self.error(fkey, f"expected a list of numbers, got {_kind(args)}")
        if form == "range":
            if not 1 <= len(args) <= 3:
                raise self.error(
                    fkey, "expected [stop], [start, stop] or [start, stop, step]"
                )
            ints = [
                self.integer(a, f"{fkey}[{i}]", -(2**62), 2**62)
                for i, a in enumerate(args)
            ]
            if len(ints) == 3 and ints[2] == 0:
                raise self.error(fkey, "a step of 0")
            r = range(*ints)
            if not 0 < len(r) <= MAX_VALUES:
                raise self.error(fkey, f"{len(r)} values (give 1 to {MAX_VALUES:.0e})")
            values = list(r)
        else:
            if len(args) != 3:
                raise self.error(
                    fkey, f"expected [first, last, count], got {len(args)} values"
                )
            a = self.number(args[0], f"{fkey}[0]")
            b = self.number(args[1], f"{fkey}[1]")
            n = self.integer(args[2], f"{fkey}[2]", 1, MAX_VALUES)
            if form == "geomspace" and not (a > 0 and b > 0):
                raise self.error(fkey, "geomspace needs first and last > 0")
            space = np.linspace if form == "linspace" else np.geomspace
            values = space(a, b, n).tolist()
        origin = self.origin(where)
        return self.axis(key, block, values, [origin] * len(values), where)

    def axis(self, key, block, values, origins, where) -> Axis:
        if key == SPEED_KEY:
            for i, v in enumerate(values):
                self.speed(v, origins[i].key)
        labels = _labels(values)
        return Axis(
            key=key,
            block=block,
            assignments=tuple(((key, v),) for v in values),
            labels=tuple(labels),
            origins=tuple(origins),
        )

    def files(
        self, key: str, block: str, value: Mapping, form: str, where: str
    ) -> Axis:
        fkey = f"{where}.{form}"
        pattern = value.get("pattern", "*.yaml")
        if not isinstance(pattern, str) or not pattern:
            raise self.error(
                f"{where}.pattern", f"expected a file pattern, got {pattern!r}"
            )
        if form == "folder":
            folder = value["folder"]
            if not isinstance(folder, str) or not folder:
                raise self.error(fkey, f"expected a folder, got {_kind(folder)}")
            full = os.path.join(self.folder, os.path.expanduser(folder))
            if not os.path.isdir(full):
                raise self.error(fkey, f"no folder {full}")
            found = sorted(glob.glob(os.path.join(glob.escape(full), pattern)))
            if not found:
                raise self.error(fkey, f"no file matches {pattern} in {full}")
        else:
            items = value["files"]
            if isinstance(items, str):
                items = [items]
            if not isinstance(items, list) or not items:
                raise self.error(
                    fkey, f"expected a list of files or patterns, got {_kind(items)}"
                )
            found = []
            for i, item in enumerate(items):
                if not isinstance(item, str) or not item:
                    raise self.error(
                        f"{fkey}[{i}]", f"expected a file, got {_kind(item)}"
                    )
                full = os.path.join(self.folder, os.path.expanduser(item))
                if glob.has_magic(item):
                    matched = sorted(glob.glob(full))
                    if not matched:
                        raise self.error(f"{fkey}[{i}]", f"no file matches {full}")
                    found += matched
                elif not os.path.isfile(full):
                    raise self.error(f"{fkey}[{i}]", f"no file {full}")
                else:
                    found.append(full)
        if len(found) > MAX_VALUES:
            raise self.error(fkey, f"{len(found)} files, more than {MAX_VALUES:.0e}")
        top = "." not in key and "[" not in key
        assignments, labels, origins = [], [], []
        for path in found:
            data, lines = read_yaml(path, "file")
            shown = os.path.relpath(path, self.folder)
            if top and isinstance(data, Mapping) and key in data:  # a partial config
                for k in data:
                    if not isinstance(k, str) or not _NAME.fullmatch(k):
                        raise ConfigError(
                            f"expected config sections, got the key {k!r}",
                            source=path,
                            line=lines.get(str(k)),
                        )
                assignments.append(tuple((k, v) for k, v in data.items()))
                origins.append(Origin(key=where, source=path, file_lines=lines))
            else:
                assignments.append(((key, data),))
                origins.append(
                    Origin(key=where, source=path, file_lines=lines, prefix=key)
                )
            labels.append(shown)
        return Axis(
            key=key,
            block=block,
            assignments=tuple(assignments),
            labels=tuple(labels),
            origins=tuple(origins),
        )

    # ---- random values

    def random(self, value) -> tuple[int, list[Axis]]:
        value = self.mapping(
            value, "random", {"count", "seed", "values"}, ("count", "values")
        )
        count = self.integer(value["count"], "random.count", 1, MAX_CASES)
        seed = self.integer(value.get("seed", 0), "random.seed", 0, 2**63 - 1)
        values = self.mapping(value["values"], "random.values")
        if not values:
            raise self.error("random.values", "no values to draw")
        axes = []
        for k, dist in values.items():
            key = self.config_key(k, "random.values")
            where = f"random.values.{key}"
            draws = self.draw(dist, where, count, seed, key)
            if key == SPEED_KEY:
                for v in draws:
                    if not v > 0:
                        raise self.error(
                            where, f"draws a speed of {v:g}: speeds must be > 0"
                        )
            origin = self.origin(where)
            axes.append(
                Axis(
                    key=key,
                    block="random",
                    assignments=tuple(((key, v),) for v in draws),
                    labels=tuple(_labels(draws)),
                    origins=(origin,) * count,
                )
            )
        return count, axes

    def draw(self, dist, where: str, count: int, seed: int, key: str) -> list:
        dist = self.mapping(dist, where, _DISTRIBUTIONS | {"size", "within"})
        kinds = [k for k in dist if k in _DISTRIBUTIONS]
        if len(kinds) != 1:
            raise self.error(
                where, "give exactly one of " + ", ".join(sorted(_DISTRIBUTIONS))
            )
        kind = kinds[0]
        dkey = f"{where}.{kind}"
        args = dist[kind]
        if not isinstance(args, list) or len(args) != 2:
            what = "[mean, std]" if kind == "normal" else "[low, high]"
            raise self.error(dkey, f"expected {what}, got {_kind(args)}")
        size = None
        if "size" in dist:
            size = self.integer(dist["size"], f"{where}.size", 1, 1000)
        shape = (count,) if size is None else (count, size)
        total = count * (size or 1)
        if total > MAX_CASES:
            raise self.error(
                where, f"{total:.3g} numbers to draw, more than {MAX_CASES:.0e}"
            )
        if "within" in dist and kind != "normal":
            raise self.error(
                f"{where}.within", "only for normal (the others are bounded)"
            )
        # Each key its own stream: adding a key leaves the others' draws.
        rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
        if kind == "integers":
            lo = self.integer(args[0], f"{dkey}[0]", -(2**62), 2**62)
            hi = self.integer(args[1], f"{dkey}[1]", -(2**62), 2**62)
            if hi < lo:
                raise self.error(dkey, f"high {hi} below low {lo}")
            drawn = rng.integers(lo, hi, size=shape, endpoint=True)
        else:
            a = self.number(args[0], f"{dkey}[0]")
            b = self.number(args[1], f"{dkey}[1]")
            if kind == "uniform":
                if not b > a:
                    raise self.error(dkey, f"high {b:g} must be above low {a:g}")
                drawn = rng.uniform(a, b, size=shape)
            elif kind == "log_uniform":
                if not (0 < a < b):
                    raise self.error(
                        dkey, f"expected 0 < low < high, got [{a:g}, {b:g}]"
                    )
                drawn = np.exp(rng.uniform(math.log(a), math.log(b), size=shape))
            else:
                if not b >= 0:
                    raise self.error(
                        f"{dkey}[1]", f"a standard deviation >= 0, got {b:g}"
                    )
                drawn = rng.normal(a, b, size=shape)
                if "within" in dist:
                    drawn = self.truncated(rng, drawn, a, b, dist["within"], where)
        return drawn.tolist()

    def truncated(self, rng, drawn, mean, std, within, where) -> np.ndarray:
        wkey = f"{where}.within"
        if not isinstance(within, list) or len(within) != 2:
            raise self.error(wkey, f"expected [low, high], got {_kind(within)}")
        lo = self.number(within[0], f"{wkey}[0]")
        hi = self.number(within[1], f"{wkey}[1]")
        if not hi > lo:
            raise self.error(wkey, f"high {hi:g} must be above low {lo:g}")
        out = drawn.copy()
        for _ in range(1000):
            bad = (out < lo) | (out > hi)
            if not bad.any():
                return out
            out[bad] = rng.normal(mean, std, size=int(bad.sum()))
        raise self.error(
            wkey,
            f"[{lo:g}, {hi:g}] holds almost none of normal({mean:g}, {std:g})",
            hint="widen it, or draw uniform values",
        )

    # ---- pass checks

    def criteria(self, value) -> dict[str, tuple[str, float]]:
        out = dict(DEFAULT_CRITERIA)
        for k, v in self.mapping(value, "pass").items():
            key = f"pass.{k}"
            if not isinstance(k, str) or not _NAME.fullmatch(k):
                raise self.error(key, "expected a metric's name")
            if v is None:
                out.pop(k, None)
            elif isinstance(v, Mapping):
                v = self.mapping(v, key, {"max", "min"})
                if len(v) != 1:
                    raise self.error(key, "give max or min")
                ((bound, limit),) = v.items()
                out[k] = (bound, self.bound(limit, f"{key}.{bound}"))
            else:
                out[k] = ("max", self.bound(v, key))
        return out

    def bound(self, value, key: str) -> float:
        try:
            v = parse_number(value)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        if v != v:
            raise self.error(key, "NaN is no bound")
        return v


def _labels(values: list) -> list:
    """What the results table shows for each value: one type per column."""
    if all(isinstance(v, bool) for v in values):
        return list(values)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return list(values)
    numbers = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            break
        try:
            numbers.append(parse_number(v))
        except ValueError:
            break
    else:
        return numbers
    return [
        v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)
        for v in values
    ]
