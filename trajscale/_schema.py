"""The schema's building blocks: values and sections that fail in our words.

Each value type here is ``Annotated`` with a validator that raises a
``PydanticCustomError`` of type ``"trajscale"`` carrying the message, the
hint and how the key extends the field's (``sub``: ``[2]``, ``.mass``);
:class:`_Section` refuses an unknown key naming the closest valid one. The
config (:mod:`trajscale.config`) and the sweep file
(:mod:`trajscale.sweeps.spec`) are models of them, and turn pydantic's
first error into a :class:`~trajscale.ConfigError` with key, file and line.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
import operator
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    Tag,
    WithJsonSchema,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ._numbers import parse_number
from ._yaml import kind_of as _kind

#: Largest magnitude of a finite number in a config (beyond, arithmetic on
#: the values can overflow: a torque of kp * error * inertia, say).
MAX_MAGNITUDE = 1e15


#: Deepest nesting of lists in a path or time-law parameter (a YAML file is
#: bounded by its loader; this bounds a dict built in Python).
_MAX_NESTING = 16
#: Parameters of path and time-law classes that are names, not numbers.
_TEXT_PARAMS = {"frame", "orientation", "ends", "waypoints_file"}


# --------------------------------------------------------------------------
# Values: each validator raises our message; the key is its field's.


def _fail(message: str, hint: str | None = None, sub: str = "", key=None):
    """A validation error in our words; ``sub`` extends the field's key."""
    ctx = {"message": message, "hint": hint, "sub": sub, "key": key}
    return PydanticCustomError("trajscale", "{message}", ctx)


def _show(value, width: int = 60) -> str:
    """``repr(value)``, cut to ``width`` characters (a 400-digit integer)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _number(value, sub="", *, positive=False, nonnegative=False, finite=True, below=0):
    try:
        v = parse_number(value)
    except ValueError as exc:
        raise _fail(str(exc), sub=sub) from None
    if finite and not math.isfinite(v):
        raise _fail(f"must be finite, got {_show(value)}", sub=sub)
    if v != v:
        raise _fail(f"expected a number, got {_show(value)}", sub=sub)
    if finite and abs(v) > MAX_MAGNITUDE:
        hint = "numbers of a config are physical values in SI units, within +-"
        raise _fail(f"{v:g} is too large", f"{hint}{MAX_MAGNITUDE:g}", sub)
    if positive and not v > 0.0:
        raise _fail(f"must be > 0, got {value!r}", sub=sub)
    if nonnegative and not v >= 0.0:
        raise _fail(f"must be >= 0, got {value!r}", sub=sub)
    if below and not v < below:
        raise _fail(f"must be below 1, got {value!r}", "a fraction, 0.3 for 30 %", sub)
    return v


def _numbers(value, *, keep_scalar=False, **checks):
    if not isinstance(value, (list, tuple)):
        v = _number(value, **checks)
        return v if keep_scalar else (v,)
    if not value:
        raise _fail("expected at least one number, got []")
    out = [_number(v, f"[{i}]", **checks) for i, v in enumerate(value)]
    return out if keep_scalar else tuple(out)


def _number_schema(positive=False, nonnegative=False, below=0, **_) -> dict:
    number: dict = {"type": "number"}
    if positive or nonnegative:
        number["exclusiveMinimum" if positive else "minimum"] = 0
    if below:
        number["exclusiveMaximum"] = below
    text = {"type": "string", "description": "arithmetic on pi and e: 2*pi/3"}
    return {"anyOf": [number, text]}


def _field(validate, schema: dict, optional: bool = False):
    """A value ``validate`` checks (``None`` too, if ``optional``)."""
    if optional:
        schema = {"anyOf": [schema, {"type": "null"}]}

    def check(value):
        return None if value is None and optional else validate(value)

    return Annotated[Any, PlainValidator(check), WithJsonSchema(schema)]


def _num(optional=False, **checks):
    """A number (arithmetic allowed), with the checks of :func:`_number`."""
    return _field(lambda v: _number(v, **checks), _number_schema(**checks), optional)


def _nums(keep_scalar=True, **checks):
    """One number or a list of them (one per joint)."""
    one = _number_schema(**checks)
    check = functools.partial(_numbers, keep_scalar=keep_scalar, **checks)
    return _field(check, {"anyOf": [one, {"type": "array", "items": one}]})


def _check(test, message: str, schema: dict, optional: bool = False):
    """A value ``test`` accepts; ``message`` (a format of it) says why not."""

    def validate(value):
        if not test(value):
            raise _fail(message.format(value))
        return value

    return _field(validate, schema, optional)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _integer(low: int, high: int, shown: str | None = None):
    return _check(
        lambda v: _is_int(v) and low <= v <= high,
        f"expected an integer from {low} to {shown or high}, got {{!r}}",
        {"type": "integer", "minimum": low, "maximum": high},
    )


Num, Pos, NonNeg = _num(), _num(positive=True), _num(nonnegative=True)
Fraction = _num(nonnegative=True, below=1)
Text = _check(
    lambda v: isinstance(v, str) and v.strip(),
    "expected a non-empty string, got {!r}",
    {"type": "string", "minLength": 1},
)
Name = _check(
    lambda v: isinstance(v, str) and v.strip(),
    "expected a non-empty string, got {!r}",
    {"type": "string"},
    optional=True,
)
Flag = _check(
    lambda v: isinstance(v, bool),
    "expected true or false, got {!r}",
    {"type": "boolean"},
)


def _vector3(value) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(f"expected a list of 3 numbers, got {value!r}")
    return tuple(_number(v, f"[{i}]") for i, v in enumerate(value))


_LIST3 = {"type": "array", "items": _number_schema(), "minItems": 3, "maxItems": 3}
Vector3 = _field(_vector3, _LIST3)


def _deep(value, sub: str = "", depth: int = 0):
    """Numbers (or lists of them, nested) with expressions parsed."""
    if isinstance(value, (list, tuple, Mapping)) and depth >= _MAX_NESTING:
        raise _fail(f"lists nested more than {_MAX_NESTING} deep", sub=sub)
    if isinstance(value, (list, tuple)):
        return [_deep(v, f"{sub}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {k: _deep(v, f"{sub}.{k}", depth + 1) for k, v in value.items()}
    if _is_int(value) and abs(value) <= 2**53:
        return value  # counts stay integers (samples, turns)
    return _number(value, sub)


_DEEP = {
    "anyOf": [*_number_schema()["anyOf"], {"type": "array"}, {"type": "object"}],
    "description": "a number, or a list of numbers (nested for points)",
}
Deep = _field(_deep, _DEEP)


def _either(first, first_tag: str, test, second, second_tag: str):
    """``first`` where ``test(value)``, else ``second``: a tagged union."""
    return Annotated[
        Annotated[first, Tag(first_tag)] | Annotated[second, Tag(second_tag)],
        Discriminator(lambda v: first_tag if test(v) else second_tag),
    ]


def _as_dict(model) -> dict:
    """A validated section as the plain dict of the keys it was given."""
    return {
        name: _as_dict(v) if isinstance(v := getattr(model, name), BaseModel) else v
        for name in type(model).model_fields
        if name in model.model_fields_set
    }


# --------------------------------------------------------------------------
# Sections


class _Section(BaseModel):
    """A mapping of known keys: an unknown one is named, with the closest."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, value):
        if not isinstance(value, Mapping):
            raise _fail(f"expected a mapping of keys, got {_kind(value)}")
        allowed = sorted(f.alias or name for name, f in cls.model_fields.items())
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                close = difflib.get_close_matches(str(k), allowed, n=1)
                hint = f"did you mean '{close[0]}'?" if close else None
                raise _fail(
                    "unknown key", hint or "valid keys: " + ", ".join(allowed), f".{k}"
                )
        return value


def _docs(cls) -> dict[str, str]:
    """``{parameter: description}`` from the Google-style docstrings."""
    out: dict[str, str] = {}
    for owner in (vars(cls).get("from_config"), *cls.__mro__):
        text = inspect.getdoc(owner) or ""
        block = re.search(r"^Args:\n((?:[ \t]+.*\n?|\n)*)", text, re.MULTILINE)
        args = block.group(1) if block else ""
        for names, desc in re.findall(
            r"^ {4}([\w, ]+):\s*(.*(?:\n {8}.*)*)", args, re.M
        ):
            for name in names.split(", "):
                if not desc.startswith("As for"):
                    out.setdefault(name, " ".join(desc.split()))
    return out


def _typed_model(kind: str, cls, section: str):
    """The model of a ``type: kind`` section: the parameters of its class."""
    fn = cls.from_config if "from_config" in vars(cls) else cls.__init__
    docs, fields = _docs(cls), {}
    for name, p in inspect.signature(fn).parameters.items():
        if name in ("self", "cls", "robot", "base", "base_dir") or p.kind in (
            p.VAR_KEYWORD,
            p.VAR_POSITIONAL,
        ):
            continue
        default = ... if p.default is inspect.Parameter.empty else p.default
        field = Name if name in _TEXT_PARAMS else Deep
        fields[name] = (field, Field(default, description=docs.get(name)))
    summary = (inspect.getdoc(cls) or kind).split("\n")[0]
    return create_model(
        cls.__name__ + section.title().replace("_", ""),
        __base__=_Section,
        __doc__=summary,
        type=(Literal[kind], Field(description=summary)),
        **fields,
    )


def _tagged(registry: Mapping[str, type], section: str):
    """A section whose ``type`` picks the model (a discriminated union)."""
    models = [_typed_model(k, c, section) for k, c in registry.items()]
    union = functools.reduce(operator.or_, models)
    return Annotated[union, Field(discriminator="type"), AfterValidator(_as_dict)]
