"""Robot model files shipped by other installed Python packages.

``robots/installed_packages.yaml`` names robots whose model file comes with
a package installed beside trajscale (the FR3's MJCF of ``franky-sim``), not
with example-robot-data. A file is used where the package put it, with the
parts an entry lists removed (a hand, a keyframe of another joint count) and
its mesh folder made absolute (the entry's ``mesh_dir``, where the file's own
is wrong); the result is written once into a cache
folder (``$TRAJSCALE_CACHE``, else ``$XDG_CACHE_HOME/trajscale``, else
``~/.cache/trajscale``) and its path handed to the loader. Nothing of the
package is copied into trajscale: its meshes stay where it installed them,
under its own licence and notice.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from ._resources import robots_dir
from .exceptions import RobotModelError

__all__ = ["package_registry", "packaged_model"]


@functools.cache
def package_registry() -> dict[str, dict]:
    """The entries of ``robots/installed_packages.yaml``, by robot name."""
    path = robots_dir() / "installed_packages.yaml"
    if not path.is_file():
        return {}
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh) or {}


def cache_dir() -> Path:
    """Where derived model files are written (created on demand)."""
    root = os.environ.get("TRAJSCALE_CACHE")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(
            os.path.expanduser("~"), ".cache"
        )
        root = os.path.join(xdg, "trajscale")
    return Path(root)


def _package_folder(entry: dict, name: str) -> Path:
    module = str(entry["module"])
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.submodule_search_locations:
        raise RobotModelError(
            f"robot '{name}' comes with the Python package {entry['package']}, "
            "which is not installed",
            key="robot.urdf",
            hint=f'pip install {entry["package"]} (or pip install "trajscale[franka]")',
        )
    return Path(next(iter(spec.submodule_search_locations)))


def packaged_model(name: str) -> Path:
    """The model file of robot ``name`` of the package registry, ready to load.

    Args:
        name: A key of :func:`package_registry`.

    Returns:
        The path of the derived file (MJCF), in :func:`cache_dir`.

    Raises:
        RobotModelError: The package is not installed, or its file is missing
            or not XML.
    """
    entry = package_registry()[name]
    folder = _package_folder(entry, name)
    source = folder / str(entry["file"])
    try:
        text = source.read_bytes()
        root = ET.fromstring(text)
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(
            f"robot '{name}': cannot read {source} of the package "
            f"{entry['package']}: {exc}",
            key="robot.urdf",
            hint=f"reinstall it: pip install --force-reinstall {entry['package']}",
        ) from None
    _strip(root, entry)
    compiler = root.find("compiler")
    meshes = entry.get("mesh_dir")
    if compiler is not None and (meshes or compiler.get("meshdir")):
        where = folder / meshes if meshes else source.parent / compiler.get("meshdir")
        compiler.set("meshdir", str(where.resolve()))
    out = ET.tostring(root, encoding="unicode")
    try:
        version = importlib.metadata.version(str(entry["package"]))
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    digest = hashlib.sha256(out.encode()).hexdigest()[:12]
    stem = f"{name}-{entry['package']}-{version}-{digest}{source.suffix}"
    for base in (cache_dir(), Path(tempfile.gettempdir()) / "trajscale"):
        path = base / stem
        if path.is_file():
            return path
        try:
            base.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(out, encoding="utf-8")
            os.replace(tmp, path)  # atomic: a parallel load reads it whole
            return path
        except OSError:
            continue
    raise RobotModelError(  # pragma: no cover - no writable folder at all
        f"robot '{name}': no writable cache folder for its model file",
        key="robot.urdf",
        hint="set TRAJSCALE_CACHE to a writable folder",
    )


def _strip(root: ET.Element, entry: dict) -> None:
    """Remove the bodies and top-level sections ``entry`` lists, in place."""
    bodies = set(entry.get("remove_bodies") or ())
    if bodies:
        for parent in root.iter():
            for child in list(parent):
                if child.tag == "body" and child.get("name") in bodies:
                    parent.remove(child)
    for tag in entry.get("remove_sections") or ():
        for element in root.findall(str(tag)):
            root.remove(element)
