"""YAML for configs, bounded: no alias blow-up, no deep nesting, no huge numbers.

``yaml.safe_load`` keeps an alias as a reference, so a "billion laughs" file
of a few hundred bytes loads as a small graph; but whatever walks that graph
as a tree (the key-line map, the schema checks, ``str`` of a value) expands
every alias, and an 850-byte file then takes gigabytes and hours. Deep
nesting makes PyYAML's composer recurse past Python's limit (or, in libyaml's
Cython binding, past the C stack), and a YAML integer of 5000 digits stops
``int()``. :func:`load_yaml` therefore checks the event stream first, without
building anything:

* nesting at most :data:`MAX_DEPTH` collections deep;
* at most :data:`MAX_NODES` nodes and :data:`MAX_SCALAR_CHARS` characters of
  scalars, counted with every alias expanded (an alias costs what its anchor
  holds), so anything that walks the loaded data is bounded too;
* no alias inside its own anchor (a structure that contains itself);

and a number longer than :data:`MAX_NUMBER_CHARS` characters is kept as its
text, which the number parser then refuses with the key named. Then it
composes once (libyaml's parser where installed), builds the data from the
nodes, and maps every key to its line.
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ["YamlLoadError", "kind_of", "line_of", "load_yaml", "read_yaml_file"]

#: Deepest nesting of mappings and lists in a config.
MAX_DEPTH = 32
#: Most nodes of a config, aliases expanded.
MAX_NODES = 100_000
#: Most characters of all its scalars, aliases expanded.
MAX_SCALAR_CHARS = 4 * 2**20
#: Longest YAML number kept as a number [characters].
MAX_NUMBER_CHARS = 100


class YamlLoadError(Exception):
    """Text that is not a bounded YAML document.

    Attributes:
        message: What is wrong.
        line: 1-based line where known, else ``None``.
    """

    def __init__(self, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.line = line


def _number_or_text(construct):
    def constructor(loader, node):
        if len(node.value) > MAX_NUMBER_CHARS:
            return node.value  # refused by the number parser, with its key
        return construct(loader, node)

    return constructor


class _SafeLoader(yaml.SafeLoader):
    pass


_LOADERS: list[type] = [_SafeLoader]
if getattr(yaml, "__with_libyaml__", False):  # libyaml: about 4 x faster

    class _CSafeLoader(yaml.CSafeLoader):
        pass

    _LOADERS.insert(0, _CSafeLoader)

for _cls in _LOADERS:
    for _tag in ("int", "float"):
        _full = f"tag:yaml.org,2002:{_tag}"
        _cls.add_constructor(
            _full, _number_or_text(yaml.SafeLoader.yaml_constructors[_full])
        )
_Loader = _LOADERS[0]


def load_yaml(text: str) -> tuple[Any, dict[str, int]]:
    """Load one YAML document within the bounds of the module docstring.

    Returns:
        The data, and the 1-based line of every key as a dotted path
        (``time_law.pieces[1].until``).

    Raises:
        YamlLoadError: Not YAML, several documents, or beyond a bound.
    """
    try:
        _check_events(text)
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            data = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _problem(exc, text) from None
    return data, _key_lines(node)


def _problem(exc: yaml.YAMLError, text: str) -> YamlLoadError:
    mark = getattr(exc, "problem_mark", None)
    line = mark.line + 1 if mark is not None else None
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        char = f"#x{exc.character:04x}" if isinstance(exc.character, int) else ""
        return YamlLoadError(f"{exc.reason} {char}".strip(), line)
    problem = getattr(exc, "problem", None) or (str(exc).splitlines() or ["?"])[0]
    return YamlLoadError(problem, line)


def _check_events(text: str) -> None:
    """Depth, expanded size and recursion, from the events alone."""
    stack: list[tuple[str | None, int, int]] = []  # (anchor, nodes, chars)
    sizes: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, chars) it holds
    nodes = chars = 0
    for event in yaml.parse(text, Loader=_Loader):
        anchor = getattr(event, "anchor", None)
        if isinstance(event, yaml.DocumentStartEvent):
            sizes.clear()
        elif isinstance(event, yaml.CollectionStartEvent):
            stack.append((anchor, nodes, chars))
            nodes += 1
            if len(stack) > MAX_DEPTH:
                raise YamlLoadError(
                    f"nested more than {MAX_DEPTH} mappings or lists deep",
                    event.start_mark.line + 1,
                )
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, nodes0, chars0 = stack.pop()
            if anchor is not None:
                sizes[anchor] = (nodes - nodes0, chars - chars0)
        elif isinstance(event, yaml.ScalarEvent):
            nodes += 1
            chars += len(event.value)
            if anchor is not None:
                sizes[anchor] = (1, len(event.value))
        elif isinstance(event, yaml.AliasEvent):
            if any(a == anchor for a, _, _ in stack):
                raise YamlLoadError(
                    f"the alias *{anchor} is inside its own anchor &{anchor} "
                    "(a structure that contains itself)",
                    event.start_mark.line + 1,
                )
            more_nodes, more_chars = sizes.get(anchor, (1, 0))
            nodes += more_nodes
            chars += more_chars
        else:
            continue
        if nodes > MAX_NODES or chars > MAX_SCALAR_CHARS:
            what = (
                f"more than {MAX_NODES} values"
                if nodes > MAX_NODES
                else f"more than {MAX_SCALAR_CHARS / 2**20:g} MiB of text"
            )
            raise YamlLoadError(
                f"the document holds {what}"
                + (" with its aliases expanded (an alias bomb?)" if sizes else ""),
                event.start_mark.line + 1,
            )


def _key_lines(root) -> dict[str, int]:
    """1-based line of every key, as dotted paths (``pieces[1].until``).

    Each node is visited once: the keys under an alias are not listed (an
    error there points at the line of the enclosing key).
    """
    out: dict[str, int] = {}
    seen: set[int] = set()

    def walk(node, prefix: str) -> None:
        if id(node) in seen:
            return
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else "?"
                key = f"{prefix}.{name}" if prefix else str(name)
                out[key] = k.start_mark.line + 1
                walk(v, key)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                key = f"{prefix}[{i}]"
                out[key] = v.start_mark.line + 1
                walk(v, key)

    if root is not None:
        walk(root, "")
    return out


def line_of(lines: dict[str, int], key: str | None) -> int | None:
    """Line of ``key`` (``"a.b[2].c"``) or of its nearest enclosing key."""
    while key:
        if key in lines:
            return lines[key]
        cut = max(key.rfind("."), key.rfind("["))
        key = key[:cut] if cut > 0 else None
    return None


def read_yaml_file(
    path: str, what: str, max_bytes: int, *, missing_hint=None, size_hint=None
) -> tuple[Any, dict[str, int]]:
    """The data and key lines of a bounded YAML file, ``what`` naming it.

    Raises:
        ConfigError: Missing, unreadable, oversized (beyond ``max_bytes``),
            not UTF-8 or not YAML, with the file and line where known.
    """
    from ._files import InputFileError, read_capped
    from .exceptions import ConfigError

    try:
        raw = read_capped(path, max_bytes)
    except FileNotFoundError:
        raise ConfigError(f"{what} '{path}' not found", hint=missing_hint) from None
    except InputFileError as exc:
        message = f"cannot read {what} '{path}': {exc}"
        raise ConfigError(message, hint=size_hint) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text ({exc.reason} at byte {exc.start})",
            source=path,
            line=raw.count(b"\n", 0, exc.start) + 1,
        ) from None
    try:
        return load_yaml(text)
    except YamlLoadError as exc:
        raise ConfigError(
            f"not valid YAML: {exc.message}", source=path, line=exc.line
        ) from None


def kind_of(value) -> str:
    """What a loaded value is, for a message: ``"a list"``, ``"int (3)"``."""
    if value is None:
        return "nothing"
    return {dict: "a mapping", list: "a list", str: "a string"}.get(
        type(value), type(value).__name__
    ) + ("" if isinstance(value, (dict, list)) else f" ({value!r})")
