"""Where the shipped data lives: ``robots/`` and ``configs/``.

In a source checkout (and an editable install) they are the top-level folders
of the repository; a wheel carries copies under ``trajscale/_data/``.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    packaged = _PACKAGE / "_data" / name
    if packaged.is_dir():
        return packaged
    return _PACKAGE.parent / name


def robots_dir() -> Path:
    """The folder of built-in URDFs and the example-robot-data registry."""
    return _data_dir("robots")


def configs_dir() -> Path:
    """The folder of ready-made YAML configs."""
    return _data_dir("configs")
