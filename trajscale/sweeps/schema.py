"""The sweep file's schema: pydantic models, in the style of the config's.

The models check what a sweep file can get wrong by itself, before any
file is read or any value drawn: unknown keys (with the closest valid
name), missing ones, types, the dotted config keys, the forms of grid and
zip values (``range``, ``linspace``, ``geomspace``, ``files``, ``folder``),
the distributions of random values and the pass checks. Every validator
fails in our words (:func:`trajscale._schema._fail`), and
:func:`sweep_error` turns pydantic's first error into a
:class:`~trajscale.ConfigError` naming the key, the file and the line.
What needs the files, the base config or the draws is checked when the
sweep is built (:mod:`trajscale.sweeps.spec`).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from typing import Annotated, Any

import numpy as np
from pydantic import (
    AfterValidator,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    model_validator,
)

from .._numbers import parse_number
from .._schema import Flag, Name, _fail, _field, _Section
from .._yaml import kind_of as _kind
from .._yaml import line_of
from ..exceptions import ConfigError
from .keys import split_key

__all__ = ["MAX_CASES", "MAX_VALUES", "SweepFile", "sweep_error"]

#: Most runs a sweep may hold (grid x zip x random count).
MAX_CASES = 10**7
#: Most values one ``range``, ``linspace``, ``geomspace`` or file list gives.
MAX_VALUES = 10**6

GRID_FORMS = ("files", "folder", "geomspace", "linspace", "range")
DISTRIBUTIONS = ("integers", "log_uniform", "normal", "uniform")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_ANY = {}  # the JSON schema of a value of any type

# --------------------------------------------------------------------------
# Values


def _int(value, low: int, high: int, sub: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(f"expected an integer, got {_kind(value)}", sub=sub)
    if not low <= value <= high:
        raise _fail(f"expected an integer from {low} to {high}, got {value}", sub=sub)
    return value


def _finite(value, sub: str = "") -> float:
    try:
        v = parse_number(value)
    except ValueError as exc:
        raise _fail(str(exc), sub=sub) from None
    if not math.isfinite(v):
        raise _fail(f"must be finite, got {value!r}", sub=sub)
    return v


def _integer(low: int, high: int):
    schema = {"type": "integer", "minimum": low, "maximum": high}
    return _field(lambda v: _int(v, low, high), schema)


def _config_key(value) -> str:
    if not isinstance(value, str):
        raise _fail(f"expected a dotted config key, got {_kind(value)}")
    try:
        split_key(value)
    except ValueError as exc:
        raise _fail(str(exc)) from None
    return value


def _metric(value) -> str:
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise _fail("expected a metric's name")
    return value


ConfigKey = _field(_config_key, {"type": "string"})
Metric = _field(_metric, {"type": "string"})


def _unknown(key, allowed) -> Exception:
    """The error of an unknown key ``key`` in a mapping of ``allowed`` ones."""
    close = difflib.get_close_matches(str(key), sorted(allowed), n=1)
    hint = f"did you mean '{close[0]}'?" if close else None
    return _fail(
        "unknown key", hint or "valid keys: " + ", ".join(sorted(allowed)), f".{key}"
    )


def _criterion(value) -> tuple[str, float] | None:
    """A pass check: ``None`` (dropped), a largest value, ``{max|min: v}``."""
    if value is None:
        return None
    bound, sub = "max", ""
    if isinstance(value, Mapping):
        for k in value:
            if k not in ("max", "min"):
                raise _unknown(k, ("max", "min"))
        if len(value) != 1:
            raise _fail("give max or min")
        ((bound, value),) = value.items()
        sub = f".{bound}"
    try:
        v = parse_number(value)
    except ValueError as exc:
        raise _fail(str(exc), sub=sub) from None
    if v != v:
        raise _fail("NaN is no bound", sub=sub)
    return bound, v


Criterion = _field(_criterion, _ANY)

# --------------------------------------------------------------------------
# Grid and zip values


def _range(args) -> list[int]:
    if not 1 <= len(args) <= 3:
        raise _fail("expected [stop], [start, stop] or [start, stop, step]")
    ints = [_int(a, -(2**62), 2**62, f"[{i}]") for i, a in enumerate(args)]
    if len(ints) == 3 and ints[2] == 0:
        raise _fail("a step of 0")
    r = range(*ints)
    if not 0 < len(r) <= MAX_VALUES:
        raise _fail(f"{len(r)} values (give 1 to {MAX_VALUES:.0e})")
    return list(r)


def _space(form: str):
    def values(args) -> list[float]:
        if len(args) != 3:
            raise _fail(f"expected [first, last, count], got {len(args)} values")
        a, b = _finite(args[0], "[0]"), _finite(args[1], "[1]")
        n = _int(args[2], 1, MAX_VALUES, "[2]")
        if form == "geomspace" and not (a > 0 and b > 0):
            raise _fail("geomspace needs first and last > 0")
        return (np.linspace if form == "linspace" else np.geomspace)(a, b, n).tolist()

    return values


def _numbers(make):
    def check(value):
        if not isinstance(value, list):
            raise _fail(f"expected a list of numbers, got {_kind(value)}")
        return make(value)

    return _field(check, {"type": "array"})


def _files(items) -> list[str]:
    items = [items] if isinstance(items, str) else items
    if not isinstance(items, list) or not items:
        raise _fail(f"expected a list of files or patterns, got {_kind(items)}")
    for i, item in enumerate(items):
        if not isinstance(item, str) or not item:
            raise _fail(f"expected a file, got {_kind(item)}", sub=f"[{i}]")
    return items


def _text(what: str, show=_kind):
    def check(value) -> str:
        if not isinstance(value, str) or not value:
            raise _fail(f"expected {what}, got {show(value)}")
        return value

    return _field(check, {"type": "string"})


class GridForm(_Section):
    """Grid or zip values given by a form rather than listed."""

    range: _numbers(_range) = Field(None, description="[stop] or [start, stop, step]")
    linspace: _numbers(_space("linspace")) = Field(None, description="[a, b, n]")
    geomspace: _numbers(_space("geomspace")) = Field(None, description="[a, b, n]")
    files: _field(_files, _ANY) = Field(None, description="files")
    folder: _text("a folder") = Field(None, description="every file of a folder")
    pattern: _text("a file pattern", repr) = Field(None, description="*.yaml")

    @model_validator(mode="after")
    def _one_form(self):
        given = [f for f in GRID_FORMS if f in self.model_fields_set]
        if len(given) != 1:
            raise _fail("give exactly one of " + ", ".join(GRID_FORMS))
        if "pattern" in self.model_fields_set and given[0] not in ("files", "folder"):
            raise _unknown("pattern", given)
        return self

    @property
    def form(self) -> str:
        """The form given: one of :data:`GRID_FORMS`."""
        return next(f for f in GRID_FORMS if f in self.model_fields_set)


def _listed(value) -> list:
    if not value:
        raise _fail("an empty list: nothing to run")
    return value


def _not_listed(value):
    raise _fail(
        f"expected a list of values or one of {{{', '.join(GRID_FORMS)}}}, got "
        + _kind(value),
        "a single value goes under 'set'",
    )


def _grid_kind(value) -> str:
    if isinstance(value, list):
        return "#list"
    return "#form" if isinstance(value, Mapping) else "#other"


Values = Annotated[
    Annotated[_field(_listed, {"type": "array"}), Tag("#list")]
    | Annotated[GridForm, Tag("#form")]
    | Annotated[_field(_not_listed, _ANY), Tag("#other")],
    Discriminator(_grid_kind),
]

# --------------------------------------------------------------------------
# Random values


def _pair(value, what: str) -> list:
    if not isinstance(value, list) or len(value) != 2:
        raise _fail(f"expected {what}, got {_kind(value)}")
    return value


def _args(what: str):
    return _field(lambda v: _pair(v, what), {"type": "array"})


class Distribution(_Section):
    """One random value's distribution, optionally a list of ``size`` draws."""

    uniform: _args("[low, high]") = None
    log_uniform: _args("[low, high]") = None
    normal: _args("[mean, std]") = None
    integers: _args("[low, high]") = None
    size: _integer(1, 1000) = None
    within: _args("[low, high]") = Field(None, description="normal only: redrawn")

    @model_validator(mode="after")
    def _one_kind(self):
        kinds = [k for k in DISTRIBUTIONS if k in self.model_fields_set]
        if len(kinds) != 1:
            raise _fail("give exactly one of " + ", ".join(DISTRIBUTIONS))
        kind, args, sub = kinds[0], getattr(self, kinds[0]), f".{kinds[0]}"
        within = "within" in self.model_fields_set
        if within and kind != "normal":
            raise _fail("only for normal (the others are bounded)", sub=".within")
        if kind == "integers":
            lo = _int(args[0], -(2**62), 2**62, f"{sub}[0]")
            hi = _int(args[1], -(2**62), 2**62, f"{sub}[1]")
            if hi < lo:
                raise _fail(f"high {hi} below low {lo}", sub=sub)
            return self
        a, b = _finite(args[0], f"{sub}[0]"), _finite(args[1], f"{sub}[1]")
        if kind == "uniform" and not b > a:
            raise _fail(f"high {b:g} must be above low {a:g}", sub=sub)
        if kind == "log_uniform" and not 0 < a < b:
            raise _fail(f"expected 0 < low < high, got [{a:g}, {b:g}]", sub=sub)
        if kind == "normal" and not b >= 0:
            raise _fail(f"a standard deviation >= 0, got {b:g}", sub=f"{sub}[1]")
        if within:
            lo = _finite(self.within[0], ".within[0]")
            hi = _finite(self.within[1], ".within[1]")
            if not hi > lo:
                raise _fail(f"high {hi:g} must be above low {lo:g}", sub=".within")
        return self

    @property
    def kind(self) -> str:
        """The distribution: one of :data:`DISTRIBUTIONS`."""
        return next(k for k in DISTRIBUTIONS if k in self.model_fields_set)

    @property
    def args(self) -> tuple:
        """Its two parameters, numbers (``integers``: integers)."""
        pair = getattr(self, self.kind)
        if self.kind == "integers":
            return tuple(pair)
        return tuple(parse_number(v) for v in pair)


def _nonempty(value):
    if not value:
        raise _fail("no values to draw")
    return value


class RandomValues(_Section):
    """``count`` draws, the same for every grid and zip combination."""

    count: _integer(1, MAX_CASES)
    seed: _integer(0, 2**63 - 1) = 0
    values: Annotated[dict[ConfigKey, Distribution], AfterValidator(_nonempty)]


# --------------------------------------------------------------------------
# The file


class SweepFile(_Section):
    """A sweep file (see :mod:`trajscale.sweeps.spec`)."""

    base: Any = Field(description="a config file or a bundled config's name")
    noise: Flag = False
    set: dict[ConfigKey, Any] = Field(None, description="the same in every run")
    grid: dict[ConfigKey, Values] = Field(None, description="every combination")
    zip: dict[ConfigKey, Values] = Field(None, description="lists taken together")
    random: RandomValues = None
    name: Name = None
    description: Any = ""
    pass_: dict[Metric, Criterion] = Field(None, alias="pass")

    @model_validator(mode="after")
    def _something_varies(self):
        if not self.model_fields_set & {"grid", "zip", "random"}:
            raise _fail(
                "nothing varies",
                "give a grid, a zip or random values (trajscale run runs one config)",
                key="grid",
            )
        return self


def sweep_error(exc: ValidationError, source, lines) -> ConfigError:
    """The first error pydantic found, in our words, with key, file, line."""
    err = exc.errors(include_url=False)[0]
    key, loc = "", err["loc"]
    for i, p in enumerate(loc):
        if isinstance(p, int) and loc[i + 1 : i + 2] != ("[key]",):
            key += f"[{p}]"  # a list's entry, not a mapping's key
        elif p != "[key]" and not str(p).startswith("#"):  # not the union's tags
            key += f".{p}"
    key, kind, ctx, hint = key.lstrip("."), err["type"], err.get("ctx") or {}, None
    if kind == "trajscale":
        key = ctx["key"] or (key + ctx["sub"]).lstrip(".")
        message, hint = ctx["message"], ctx["hint"]
    elif kind == "missing":
        parent, _, name = key.rpartition(".")
        message, hint = "missing", f"add '{name}' to the {parent or 'sweep'}"
    elif kind.endswith("_type"):
        message = f"expected a mapping, got {_kind(err['input'])}"
    else:  # not one of ours: pydantic's own words
        message = err["msg"]
    key = key or "sweep"
    return ConfigError(
        message, key=key, source=source, line=line_of(lines, key), hint=hint
    )
