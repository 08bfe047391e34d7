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
import glob
import json
import math
import os
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import ValidationError

from .._numbers import parse_number
from .._yaml import kind_of as _kind
from .._yaml import line_of, read_yaml_file
from ..exceptions import ConfigError
from .cases import parse_config
from .design import Axis, Origin, Sweep, _under, case_key  # noqa: F401 (re-exported)
from .keys import (
    SPEED_KEY,
    _assign,
    _KeyError,
    _positive_number,
    scaled_time_law,  # noqa: F401 (re-exported: trajscale.sweeps.spec.scaled_time_law)
)
from .schema import _NAME, MAX_CASES, MAX_VALUES, Distribution, GridForm, SweepFile
from .schema import sweep_error as _sweep_error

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
    """The sweep of a file checked by :class:`~trajscale.sweeps.schema.SweepFile`.

    What the schema cannot see is checked here, naming the key and line:
    the base config, the keys ``set`` assigns, the speeds, the files of
    ``files`` and ``folder``, the draws, the lengths of ``zip`` and the
    number of runs.
    """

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

    def sweep(self, data) -> Sweep:
        try:
            file = SweepFile.model_validate(data)
        except ValidationError as exc:
            raise _sweep_error(exc, self.source, self.lines) from None
        base_source, base, base_lines = self.base(file.base)
        fixed = []
        base = copy.deepcopy(base)
        for key, v in (file.set or {}).items():
            origin = self.origin(f"set.{key}")
            if key != SPEED_KEY:
                try:
                    _assign(base, key, copy.deepcopy(v))
                except _KeyError as exc:
                    raise self.error(f"set.{key}", str(exc)) from None
            else:
                self.speed(v, f"set.{key}")
            fixed.append((key, v, origin))
        axes = [self.listed(k, v, "grid") for k, v in (file.grid or {}).items()]
        zipped = [self.listed(k, v, "zip") for k, v in (file.zip or {}).items()]
        if len({len(a) for a in zipped}) > 1:
            sizes = ", ".join(f"{a.key}: {len(a)}" for a in zipped)
            raise self.error(
                "zip",
                f"lists of different lengths ({sizes})",
                hint="zip "
                "takes its lists together, entry by entry: give them one length",
            )
        axes += zipped
        count = 1
        if file.random is not None:
            count = file.random.count
            axes += self.random(file.random.values, count, file.random.seed)
        keys = [a.key for a in axes]
        for i, k in enumerate(keys):
            block = axes[i].block
            where = f"random.values.{k}" if block == "random" else f"{block}.{k}"
            if k in keys[:i]:
                raise self.error(where, "varied twice")
            if not file.noise and _under(k, "simulation.noise"):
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
        name = file.name
        if name is None:
            stem = os.path.basename(self.source) if self.source else "sweep"
            name = os.path.splitext(stem)[0]
        criteria = dict(DEFAULT_CRITERIA)
        for metric, check in (file.pass_ or {}).items():
            if check is None:
                criteria.pop(metric, None)
            else:
                criteria[metric] = check
        return Sweep(
            name=name,
            description=str(file.description),
            source=self.source,
            base_source=base_source,
            base=base,
            base_lines=base_lines,
            noise=file.noise,
            axes=tuple(axes),
            count=count,
            criteria=criteria,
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

    def listed(self, key: str, value: list | GridForm, block: str) -> Axis:
        where = f"{block}.{key}"
        if isinstance(value, list):
            origins = [self.origin(f"{where}[{i}]") for i in range(len(value))]
            return self.axis(key, block, value, origins)
        if value.form in ("files", "folder"):
            return self.files(key, block, value, where)
        values = getattr(value, value.form)  # the schema gave the numbers
        return self.axis(key, block, values, [self.origin(where)] * len(values))

    def axis(self, key, block, values, origins) -> Axis:
        if key == SPEED_KEY:
            for i, v in enumerate(values):
                self.speed(v, origins[i].key)
        return Axis(
            key=key,
            block=block,
            assignments=tuple(((key, v),) for v in values),
            labels=tuple(_labels(values)),
            origins=tuple(origins),
        )

    def files(self, key: str, block: str, value: GridForm, where: str) -> Axis:
        fkey = f"{where}.{value.form}"
        pattern = value.pattern or "*.yaml"
        if value.form == "folder":
            full = os.path.join(self.folder, os.path.expanduser(value.folder))
            if not os.path.isdir(full):
                raise self.error(fkey, f"no folder {full}")
            found = sorted(glob.glob(os.path.join(glob.escape(full), pattern)))
            if not found:
                raise self.error(fkey, f"no file matches {pattern} in {full}")
        else:
            found = []
            for i, item in enumerate(value.files):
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
            labels.append(os.path.relpath(path, self.folder))
        return Axis(
            key=key,
            block=block,
            assignments=tuple(assignments),
            labels=tuple(labels),
            origins=tuple(origins),
        )

    # ---- random values

    def random(self, values: Mapping[str, Distribution], count: int, seed: int):
        axes = []
        for key, dist in values.items():
            where = f"random.values.{key}"
            draws = self.draw(dist, where, count, seed, key)
            if key == SPEED_KEY:
                for v in draws:
                    if not v > 0:
                        raise self.error(
                            where, f"draws a speed of {v:g}: speeds must be > 0"
                        )
            axes.append(
                Axis(
                    key=key,
                    block="random",
                    assignments=tuple(((key, v),) for v in draws),
                    labels=tuple(_labels(draws)),
                    origins=(self.origin(where),) * count,
                )
            )
        return axes

    def draw(self, dist: Distribution, where: str, count: int, seed: int, key: str):
        shape = (count,) if dist.size is None else (count, dist.size)
        total = count * (dist.size or 1)
        if total > MAX_CASES:
            raise self.error(
                where, f"{total:.3g} numbers to draw, more than {MAX_CASES:.0e}"
            )
        # Each key its own stream: adding a key leaves the others' draws.
        rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
        a, b = dist.args
        if dist.kind == "integers":
            drawn = rng.integers(a, b, size=shape, endpoint=True)
        elif dist.kind == "uniform":
            drawn = rng.uniform(a, b, size=shape)
        elif dist.kind == "log_uniform":
            drawn = np.exp(rng.uniform(math.log(a), math.log(b), size=shape))
        else:
            drawn = rng.normal(a, b, size=shape)
            if dist.within is not None:
                drawn = self.truncated(rng, drawn, a, b, dist.within, where)
        return drawn.tolist()

    def truncated(self, rng, drawn, mean, std, within, where) -> np.ndarray:
        lo, hi = (parse_number(v) for v in within)  # checked by the schema
        out = drawn.copy()
        for _ in range(1000):
            bad = (out < lo) | (out > hi)
            if not bad.any():
                return out
            out[bad] = rng.normal(mean, std, size=int(bad.sum()))
        raise self.error(
            f"{where}.within",
            f"[{lo:g}, {hi:g}] holds almost none of normal({mean:g}, {std:g})",
            hint="widen it, or draw uniform values",
        )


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
