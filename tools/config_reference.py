"""mkdocs hook: the config reference page, generated from the config's models.

``mkdocs.yml`` lists this file under ``hooks:``. At every build it adds the
page ``config-reference.md`` (never written to ``docs/``) from the JSON
Schema of :func:`trajscale.config.json_schema`, which pydantic derives from
the models of ``trajscale/config.py``: one table per section, each key with
its type, default and description, the sections' docstrings as their text.
A key or description changed in the models changes the page.
"""

from __future__ import annotations

import json
import re
from typing import Any

PAGE = "config-reference.md"

_ROLE = re.compile(r":(?:class|func|data|mod|attr|meth):`~?([^`]+)`")


def _text(doc: str | None) -> str:
    """A docstring's reST roles and double backticks as Markdown."""
    if not doc:
        return ""
    doc = _ROLE.sub(lambda m: f"`{m.group(1)}`", doc).replace("``", "`")
    # Brackets outside code are units ([kg m^2]), not Markdown links.
    parts = doc.split("`")
    parts[::2] = [p.replace("[", "\\[").replace("]", "\\]") for p in parts[::2]]
    return "`".join(parts)


def _one_line(doc: str | None) -> str:
    """A description for a table cell: one line, pipes escaped."""
    return " ".join(_text(doc).split()).replace("|", "\\|")


def _name(ref: str) -> str:
    return ref.rsplit("/", 1)[-1]


def _type(prop: dict[str, Any]) -> str:
    """A short type of a schema property: number, list, one of a set, ..."""
    if "$ref" in prop:
        return "section"
    if len(_refs(prop)) > 1 and "discriminator" in prop:
        return "section, by its `type`"
    if "const" in prop:
        return f"`{prop['const']}`"
    if "enum" in prop:
        return " or ".join(f"`{v}`" for v in prop["enum"])
    kinds: list[str] = []

    def walk(p: dict[str, Any]) -> None:
        for key in ("anyOf", "oneOf"):
            for sub in p.get(key, ()):
                walk(sub)
        if "$ref" in p:
            kinds.append("section")
        kind = p.get("type")
        if kind == "string" and "arithmetic" in p.get("description", ""):
            kind = "expression"
        if kind and kind not in kinds:
            kinds.append(kind)

    walk(prop)
    if "number" in kinds and "array" in kinds:
        return "number or list"
    words = {"number": "number", "expression": "", "array": "list", "null": ""}
    names = [words.get(k, k) for k in kinds]
    return " or ".join(n for n in names if n) or "any"


def _default(prop: dict[str, Any], required: bool) -> str:
    if required:
        return "required"
    if "default" not in prop:
        return "its section's defaults" if "$ref" in prop else "-"
    value = prop["default"]
    return "-" if value is None else f"`{json.dumps(value)}`"


def _refs(prop: dict[str, Any]) -> list[str]:
    """The sections a property leads to (tagged unions: every member)."""
    out = []
    if "$ref" in prop:
        out.append(_name(prop["$ref"]))
    for key in ("anyOf", "oneOf"):
        for sub in prop.get(key, ()):
            out.extend(_refs(sub))
    if prop.get("type") == "array" and isinstance(prop.get("items"), dict):
        out.extend(_refs(prop["items"]))
    return out


def _raw_doc(schema: dict[str, Any]) -> str:
    """A section's model docstring, without its Attributes, not yet Markdown."""
    doc = schema.get("description") or ""
    return re.split(r"^(?:Attributes|Args):$", doc, flags=re.M)[0].strip()


def _doc(schema: dict[str, Any]) -> str:
    """A section's text, as Markdown."""
    return _text(_raw_doc(schema))


def _section(
    lines: list[str],
    key: str,
    schema: dict[str, Any],
    defs: dict,
    depth: int,
    seen: dict[str, str],
) -> None:
    """Append the table of one section, then the sections below it.

    A section met again (the limits of ``robot`` and of each ``robots``
    entry) is named, not repeated: ``seen`` maps each model to its first key.
    """
    title = "#" * min(depth, 4)
    lines += [f"{title} `{key}`" if key else f"{title} The file", ""]
    name = schema.get("title", "")
    if name in seen:
        lines += [f"The keys of `{seen[name]}`, above.", ""]
        return
    seen[name] = key
    doc = _doc(schema) if key else ""
    if doc:
        lines += [doc, ""]
    required = set(schema.get("required", ()))
    props = schema.get("properties", {})
    lines += ["| key | type | default | description |", "|---|---|---|---|"]
    for name, prop in props.items():
        doc = prop.get("description")
        refs = _refs(prop)
        if not doc and len(refs) == 1:  # a section: its model's first line
            doc = _raw_doc(defs[refs[0]]).split("\n\n")[0]
        lines.append(
            f"| `{name}` | {_type(prop)} | {_default(prop, name in required)} "
            f"| {_one_line(doc)} |"
        )
    lines.append("")
    for name, prop in props.items():
        below = f"{key}.{name}" if key else name
        if prop.get("type") == "array":
            below += "[]"  # a list of sections: each item's keys
        refs = _refs(prop)
        tagged = len(refs) > 1
        for ref in dict.fromkeys(refs):
            sub = defs[ref]
            tag = sub.get("properties", {}).get("type", {}).get("const")
            label = f"{below} (type: {tag})" if tagged and tag else below
            _section(lines, label, sub, defs, depth + 1, seen)


def config_reference() -> str:
    """The Markdown of the config reference page."""
    from trajscale.config import json_schema

    schema = json_schema()
    defs = schema.get("$defs", {})
    lines = [
        "# Config reference",
        "",
        "Generated at every build of this site from the pydantic models of",
        "`trajscale/config.py` (the JSON Schema `trajscale schema` writes):",
        "every key of a config file, its type, default and description. A",
        "number may be written as arithmetic on `pi` and `e` (`2*pi/3`); a",
        "`list` of one number per joint may be one number for every joint.",
        "What needs the robot (vector lengths, joint limits, the gains' check)",
        "is checked when the config is built (`trajscale run`). See",
        "[Configs](configs.md) for a guide.",
        "",
    ]
    _section(lines, "", schema, defs, 2, {})
    return "\n".join(lines) + "\n"


def on_files(files, config):
    """The mkdocs event `on_files`: add the generated page to the site's files."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=config_reference()))
    return files
