"""Integration tests: every snippet and command of the docs runs.

The README and every page of ``docs/`` are read for fenced code blocks:
each ```python block is executed (in a fresh namespace, ``__name__`` set
to ``"__main__"``, from a temporary directory that sees the repository's
``configs/``), and each ``trajscale ...`` or ``python -c ...`` line of a
```bash or ```console block is parsed by the command line's own parser
(every option must exist) and run (once, if several pages give it), a
sweep shortened to its first two runs in this process (``--limit 2
--workers 1``). A block opts out only with a
visible ``<!-- no-run: reason -->`` line just above it; those are counted
(:data:`NO_RUN`), so a new one is a decision seen in review.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: The blocks that opt out, by page: a robot or a cluster they need.
NO_RUN = {"online.md": 2, "sweeps.md": 2}

#: Commands and snippets that take more than a few seconds (the fast subset,
#: ``-m "not slow"``, leaves them out): a simulated robot other than the
#: paper's, a replay, figures, a sweep.
SLOW_WORDS = ("panda", "ur5", "--html", "--plots", "sweep")

_FENCE = re.compile(r"^(\s*)```(\w*)\s*$")
_NO_RUN = re.compile(r"^\s*<!--\s*no-run:\s*(\S.*?)\s*-->\s*$")


@dataclass
class Block:
    page: str
    line: int  # of the opening fence, 1-based
    lang: str
    text: str
    no_run: str | None  # the reason, where the block opts out


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file, dedented to their fence."""
    out, lines = [], path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = m.group(1), m.group(2), i
        body = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            line = lines[i]
            body.append(line[len(indent) :] if line.startswith(indent) else line)
            i += 1
        above = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        reason = _NO_RUN.match(above)
        out.append(
            Block(
                path.name,
                start + 1,
                lang,
                "\n".join(body) + "\n",
                reason.group(1) if reason else None,
            )
        )
        i += 1
    return out


ALL = [b for page in PAGES for b in blocks(page)]
PYTHON = [b for b in ALL if b.lang == "python"]


def commands() -> list[tuple[Block, str]]:
    """``trajscale`` and ``python -c`` commands of the shell blocks."""
    out, seen = [], set()
    for b in ALL:
        if b.lang not in ("bash", "console", "sh") or b.no_run:
            continue
        for line in b.text.splitlines():
            for part in line.removeprefix("$ ").split("&&"):
                part = part.strip()
                key = shlex.split(part, comments=True) if part else None
                if part.startswith(("trajscale ", "python -c ")) and (
                    str(key) not in seen  # a command of several pages: once
                ):
                    seen.add(str(key))
                    out.append((b, part))
    return out


COMMANDS = commands()


def _slow(text: str):
    return pytest.mark.slow if any(w in text for w in SLOW_WORDS) else ()


def _id(b: Block) -> str:
    return f"{b.page}:{b.line}"


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A scratch directory where ``configs/`` is the repository's."""
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return tmp_path


def test_the_pages_have_their_blocks_and_few_opt_outs():
    assert len(PAGES) >= 14
    readme = [b for b in ALL if b.page == "README.md"]
    assert sum(b.lang == "python" for b in readme) == 2
    assert any("trajscale run" in c for _, c in COMMANDS)
    seen: dict[str, int] = {}
    for b in ALL:
        if b.no_run:
            seen[b.page] = seen.get(b.page, 0) + 1
    assert seen == NO_RUN
    # A marker must sit right above a block, or it opts nothing out.
    for page in PAGES:
        lines = page.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            if _NO_RUN.match(line):
                below = next(ln for ln in lines[i + 1 :] if ln.strip())
                assert _FENCE.match(below), f"{page.name}:{i + 1}: marker over no block"


def test_the_readme_test_command_is_the_ci_one():
    """``.ci/run`` runs the block after ``<!-- ci:test -->`` verbatim."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("<!-- ci:test -->", 1)[1].split("```")[1]
    assert block == 'bash\npip install -e ".[test,franka]" && python -m pytest\n'
    assert "<!-- ci:test -->" in (ROOT / ".ci" / "run").read_text()
    assert len(text.splitlines()) <= 300


@pytest.mark.parametrize(
    "block",
    [pytest.param(b, id=_id(b), marks=_slow(b.text)) for b in PYTHON if not b.no_run],
)
def test_python_snippet_runs(block, workdir):
    code = compile(block.text, f"{block.page}:{block.line}", "exec")
    with contextlib.redirect_stdout(io.StringIO()):
        exec(code, {"__name__": "__main__"})


@pytest.mark.parametrize(
    "block", [pytest.param(b, id=_id(b)) for b in PYTHON if b.no_run]
)
def test_python_snippet_opted_out_still_compiles(block):
    compile(block.text, f"{block.page}:{block.line}", "exec")


def _argv(command: str) -> list[str]:
    argv = shlex.split(command, comments=True)[1:]
    if argv and argv[0] == "sweep":  # the first two runs, in this process
        for option, value in (("--limit", "2"), ("--workers", "1")):
            if option in argv:
                argv[argv.index(option) + 1] = value
            else:
                argv += [option, value]
    return argv


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(c, id=f"{_id(b)}:{c.split('#')[0].strip()}")
        for b, c in COMMANDS
        if c.startswith("trajscale ")
    ],
)
def test_trajscale_command_parses(command):
    """Every option a page writes is one the command line knows."""
    from trajscale.cli import _parser

    argv = _argv(command)
    if argv == ["--version"]:
        return
    args = _parser().parse_args(argv)
    assert args.command == argv[0]


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(c, id=f"{_id(b)}:{c.split('#')[0].strip()}", marks=_slow(c))
        for b, c in COMMANDS
    ],
)
def test_command_runs(command, workdir):
    if command.startswith("python -c "):
        argv = [sys.executable, *shlex.split(command, comments=True)[1:]]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        out = subprocess.run(argv, capture_output=True, text=True, env=env)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip()
        return
    from trajscale.cli import main

    argv = _argv(command)
    stdout = io.StringIO()
    try:
        with contextlib.redirect_stdout(stdout):
            status = main(argv)
    except SystemExit as exc:  # --version
        status = exc.code
    assert status == 0, (command, stdout.getvalue()[-2000:])
    assert stdout.getvalue().strip() or argv[0] == "schema"


def test_the_config_reference_has_every_key_of_the_models():
    """The page the mkdocs hook generates lists every key of every section."""
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        from config_reference import config_reference
    finally:
        sys.path.remove(str(ROOT / "tools"))
    from trajscale.config import json_schema

    page = config_reference()
    schema = json_schema()
    models = [schema, *schema["$defs"].values()]
    keys = {key for model in models for key in model.get("properties", {})}
    assert {"kp", "bandwidth", "period", "guard", "noise", "jerk"} <= keys
    for key in keys:
        assert f"| `{key}` |" in page, key
    assert "Attributes:" not in page
