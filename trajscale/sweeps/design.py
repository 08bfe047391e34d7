"""A validated sweep, its design: its runs, each one's config, key and line.

:func:`trajscale.sweeps.spec.load_sweep` makes a :class:`Sweep` of a sweep
file (the format is in :mod:`trajscale.sweeps.spec`); run ``i``'s config is
:meth:`Sweep.config`, and :meth:`Sweep.locate` names the sweep entry (file
and line) behind an error of that config.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from .._yaml import line_of
from ..exceptions import ConfigError, TrajscaleError
from .keys import SPEED_KEY, _KeyError, configure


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
