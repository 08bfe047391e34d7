"""The bounded YAML loader (unit and property tests).

Within its bounds it must load exactly what ``yaml.safe_load`` loads, with
the line of every key; beyond them (aliases expanded past
:data:`MAX_NODES`, nesting past :data:`MAX_DEPTH`, an alias inside its own
anchor) it must refuse, naming a line, whatever the shape.
"""

from __future__ import annotations

import re
import time

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import ConfigError, load_config
from trajscale._yaml import (
    MAX_DEPTH,
    MAX_NODES,
    MAX_NUMBER_CHARS,
    YamlLoadError,
    load_yaml,
)

keys = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=8)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=False),
    st.text(max_size=20),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5), st.dictionaries(keys, inner, max_size=5)
    ),
    max_leaves=30,
)


def _key_paths(data, prefix=""):
    if isinstance(data, dict):
        for k, v in data.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            yield key
            yield from _key_paths(v, key)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            key = f"{prefix}[{i}]"
            yield key
            yield from _key_paths(v, key)


@pytest.mark.slow
@settings(max_examples=300)
@given(data=documents, flow=st.booleans())
def test_within_bounds_it_loads_what_safe_load_loads(data, flow):
    text = yaml.safe_dump(data, default_flow_style=flow, allow_unicode=True)
    loaded, lines = load_yaml(text)
    assert loaded == yaml.safe_load(text)
    n_lines = len(re.split("\r\n|[\n\r\x85\u2028\u2029]", text))  # YAML's breaks
    for key in _key_paths(loaded):
        assert 1 <= lines[key] <= n_lines, key


def _bomb(levels: int, width: int) -> tuple[str, int]:
    """A billion-laughs document and its node count with aliases expanded."""
    lines = [f"a0: &a0 [{', '.join(['x'] * width)}]"]
    size = 1 + width  # the list and its scalars
    total = 1 + 1 + size  # the top mapping, the key a0, its value
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
        size = 1 + width * size
        total += 1 + size
    return "\n".join(lines) + "\n", total


@settings(max_examples=120)
@given(levels=st.integers(1, 12), width=st.integers(1, 12))
def test_aliases_are_counted_expanded_and_bounded(levels, width):
    text, nodes = _bomb(levels, width)
    start = time.perf_counter()
    if nodes > MAX_NODES:
        with pytest.raises(YamlLoadError, match="aliases expanded") as info:
            load_yaml(text)
        assert 1 <= info.value.line <= levels
    else:
        data, _ = load_yaml(text)
        assert data == yaml.safe_load(text)
    assert time.perf_counter() - start < 1.0


@settings(max_examples=60)
@given(depth=st.integers(1, 3 * MAX_DEPTH), flow=st.booleans(), mapping=st.booleans())
def test_nesting_is_bounded(depth, flow, mapping):
    data: object = 1
    for _ in range(depth):
        data = {"k": data} if mapping else [data]
    text = yaml.safe_dump(data, default_flow_style=flow)
    if depth > MAX_DEPTH:
        with pytest.raises(YamlLoadError, match="nested more than"):
            load_yaml(text)
    else:
        assert load_yaml(text)[0] == data


@pytest.mark.parametrize(
    "text",
    ["a: &a [1, *a]\n", "a: &a {b: *a}\n", "a: &a [[[*a]]]\n"],
)
def test_an_alias_inside_its_anchor_is_refused(text):
    with pytest.raises(YamlLoadError, match="inside its own anchor"):
        load_yaml(text)


def test_long_numbers_are_kept_as_text():
    digits = "7" * (MAX_NUMBER_CHARS + 1)
    data, _ = load_yaml(f"a: {digits}\nb: {digits[:50]}\nc: 1:{':'.join(['1'] * 60)}\n")
    assert data["a"] == digits and data["b"] == int(digits[:50])
    assert isinstance(data["c"], str)


@pytest.mark.parametrize(
    "text, match",
    [
        ("a: [1\n", "expected ',' or ']'"),
        ("a: 1\n---\nb: 2\n", "single document|another document"),
        ("a: *nope\n", "undefined alias"),
        ("a: \x1b[31m\n", "special characters|control characters"),
    ],
)
def test_yaml_errors_have_a_line(text, match):
    with pytest.raises(YamlLoadError, match=match) as info:
        load_yaml(text)
    assert info.value.line is not None


@pytest.mark.slow
@settings(max_examples=300)
@given(
    cut=st.integers(0, 10**6),
    insert=st.text(max_size=6),
    drop=st.integers(0, 8),
)
def test_edited_config_text_loads_or_fails_clearly(tmp_path_factory, cut, insert, drop):
    from trajscale._resources import configs_dir

    text = (configs_dir() / "paper_xy.yaml").read_text()
    at = cut % (len(text) + 1)
    edited = text[:at] + insert + text[at + drop :]
    f = tmp_path_factory.mktemp("edit") / "c.yaml"
    f.write_text(edited, encoding="utf-8")
    try:
        load_config(f)
    except ConfigError as exc:
        line = str(exc)
        assert line.isprintable() and "\n" not in line, line
        assert exc.source is not None or "config file" in line
