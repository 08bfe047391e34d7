"""Setting dotted config keys in a config mapping, and the sweep's speed.

A sweep names what it varies by dotted config key
(``simulation.plant.payload.mass``, ``time_law.pieces[1].until``);
:func:`configure` makes a run's config of the base and the values, and
:func:`scaled_time_law` gives the time-law of :data:`SPEED_KEY`.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from typing import Any

from .._numbers import parse_number

__all__ = ["SPEED_KEY", "configure", "scaled_time_law", "split_key"]

#: The sweep's own key: the time-law run this many times faster.
SPEED_KEY = "time_law.speed"

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*")


class _KeyError(Exception):
    """A dotted key that cannot be set in a config mapping.

    Attributes:
        message: Why.
        key: The dotted key (set by :func:`configure`).
        position: Which of the assignments (set by :func:`configure`).
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message
        self.key = ""
        self.position = 0


def configure(base: Mapping[str, Any], assignments) -> dict[str, Any]:
    """A copy of the config ``base`` with the ``(key, value)`` assignments made.

    Each dotted key is set in order, creating missing mappings; the speeds
    (:data:`SPEED_KEY`) are applied last, to the time-law then in place.

    Raises:
        _KeyError: A key that cannot be set, with its position.
    """
    data = copy.deepcopy(dict(base))
    speeds = []
    for position, (key, value) in enumerate(assignments):
        try:
            if key == SPEED_KEY:
                speeds.append((position, value))
            else:
                _assign(data, key, copy.deepcopy(value))
        except _KeyError as exc:
            exc.key, exc.position = key, position
            raise
    for position, speed in speeds:
        try:
            data["time_law"] = scaled_time_law(data.get("time_law"), speed)
        except _KeyError as exc:
            exc.key, exc.position = SPEED_KEY, position
            raise
    return data


def split_key(key: str) -> list[str | int]:
    """``"a.b[2].c"`` as ``["a", "b", 2, "c"]``.

    Raises:
        ValueError: Not a dotted key of names and ``[index]``.
    """
    parts: list[str | int] = []
    for piece in key.split("."):
        if not _KEY.fullmatch(piece):
            raise ValueError(
                f"{key!r} is not a dotted config key (names of letters, digits "
                "and _, joined by '.', each optionally indexed: pieces[1])"
            )
        name, *indices = piece.split("[")
        parts.append(name)
        parts += [int(i.rstrip("]")) for i in indices]
    return parts


def _assign(data: dict, key: str, value: Any) -> None:
    """Set dotted ``key`` in ``data``, creating missing mappings."""
    parts = split_key(key)
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = _join(parts[:depth]) or "the config"
        if isinstance(part, int):
            if not isinstance(node, list):
                raise _KeyError(f"cannot index {where}: it is not a list")
            if part >= len(node):
                raise _KeyError(
                    f"{where} has {len(node)} entries, no [{part}]",
                )
            if last:
                node[part] = value
            else:
                node = node[part]
            continue
        if not isinstance(node, dict):
            hint = " (index it: [0])" if isinstance(node, list) else ""
            raise _KeyError(
                f"cannot set '{part}' in {where}: it is not a mapping{hint}"
            )
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]


def _join(parts: list[str | int]) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text


def scaled_time_law(spec: Any, speed: Any) -> dict[str, Any]:
    """A time-law mapping run ``speed`` times faster: ``r_s(t) = r(s t)``.

    ``piecewise_polynomial``: each ``until`` divided by ``s``, each
    coefficient ``c_i`` times ``s^i``; ``trapezoidal``: ``v_max`` times
    ``s``, ``a_max`` times ``s^2``; ``linear``: ``rate`` times ``s``.

    Raises:
        _KeyError: Not a time-law of those types, or a value that is not
            a number.
    """
    s = _positive_number(speed)
    if not isinstance(spec, Mapping) or not isinstance(spec.get("type"), str):
        raise _KeyError("the config has no time_law with a type to scale")
    out = copy.deepcopy(dict(spec))
    kind = out["type"]
    try:
        if kind == "piecewise_polynomial":
            pieces = out.get("pieces")
            if not isinstance(pieces, list):
                raise _KeyError("time_law.pieces is not a list")
            scaled = []
            for piece in pieces:
                if not isinstance(piece, Mapping) or not isinstance(
                    piece.get("coeffs"), list
                ):
                    raise _KeyError("a time_law piece without its coeffs list")
                new = dict(piece)
                new["until"] = parse_number(piece.get("until")) / s
                new["coeffs"] = [
                    parse_number(c) * s**i for i, c in enumerate(piece["coeffs"])
                ]
                scaled.append(new)
            out["pieces"] = scaled
        elif kind == "trapezoidal":
            out["v_max"] = parse_number(out.get("v_max")) * s
            out["a_max"] = parse_number(out.get("a_max")) * s * s
        elif kind == "linear":
            out["rate"] = parse_number(out.get("rate")) * s
        else:
            raise _KeyError(
                f"scales piecewise_polynomial, trapezoidal and linear time-laws, "
                f"not {kind!r} (vary its own keys instead)"
            )
    except ValueError as exc:
        raise _KeyError(f"time_law: {exc}") from None
    return out


def _positive_number(value: Any) -> float:
    try:
        v = parse_number(value)
    except ValueError as exc:
        raise _KeyError(str(exc)) from None
    if not (math.isfinite(v) and v > 0.0):
        raise _KeyError(f"a speed must be a finite number > 0, got {value!r}")
    return v
