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


def bundled(name: str, folder: Path) -> str | None:
    """The YAML file ``folder/name.yaml`` for a bare name (``.yaml`` optional).

    ``None`` for a name with a folder in it, or none shipped by that name.
    """
    stem = name[: -len(".yaml")] if name.endswith(".yaml") else name
    path = folder / f"{stem}.yaml"
    try:
        if Path(stem).name == stem and path.is_file():
            return str(path)
    except OSError:  # a name too long for a file name, say
        pass
    return None
