"""The replay's HTML page: the meshcat scene recorded in-process, and its files.

The page is package data (``trajscale/viz/replay_page/``: ``page.html``, a
template with ``{{name}}`` placeholders, ``replay.css`` and the player
``replay.js``), read with :mod:`importlib.resources` and filled here, so a
non-editable install writes the same page.
"""

from __future__ import annotations

import base64
import functools
import html
import importlib.resources
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path


class _StaticScene:
    """A meshcat window that keeps the scene and writes it as one HTML page.

    It stands in for meshcat's ZeroMQ window: :meth:`send` takes the same
    commands and keeps the latest object, transform and properties of each
    path (as meshcat's server does); :meth:`get_scene` returns the page that
    :meth:`meshcat.Visualizer.static_html` hands back.

    Attributes:
        title: The page title.
        legend: HTML of the side panel's legend.
        setup: What the page's script needs (camera, duration, strip
            charts), as JSON-able data.
        clip_duration: Duration given to every animation clip [s], which
            then loops; ``None`` keeps meshcat's (the last key frame) and
            plays once.
    """

    def __init__(self) -> None:
        self.title = "trajscale replay"
        self.legend = ""
        self.setup: dict = {}
        self.clip_duration: float | None = None
        self._objects: dict[str, bytes] = {}
        self._properties: dict[tuple[str, str], bytes] = {}
        self._transforms: dict[str, bytes] = {}
        self._animation: bytes | None = None

    def send(self, command) -> None:
        import umsgpack

        data = command.lower()
        kind, path = data["type"], data.get("path", "")
        if kind == "set_animation" and self.clip_duration is not None:
            for item in data["animations"]:
                item["clip"]["duration"] = self.clip_duration
            # THREE.LoopRepeat, for ever.
            data["options"].update(loopMode=2201, repetitions=math.inf)
        packed = umsgpack.packb(data, force_float_precision="single")
        if kind == "set_object":
            self._objects[path] = packed
        elif kind == "set_transform":
            self._transforms[path] = packed
        elif kind == "set_property":
            self._properties[(path, data["property"])] = packed
        elif kind == "set_animation":
            self._animation = packed
        elif kind == "delete":
            for table in (self._objects, self._transforms):
                for key in [k for k in table if _under(k, path)]:
                    del table[key]
            for key in [k for k in self._properties if _under(k[0], path)]:
                del self._properties[key]

    def get_scene(self) -> str:
        import meshcat

        js = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        commands = [
            *self._objects.values(),
            *self._properties.values(),
            *self._transforms.values(),
        ]
        if self._animation is not None:
            commands.append(self._animation)
        encoded = ",\n".join(
            f'"{base64.b64encode(c).decode("ascii")}"' for c in commands
        )
        setup = json.dumps(self.setup, separators=(",", ":"), allow_nan=False)
        css = _fill(_page_file("replay.css"), {"side_width": str(_SIDE_WIDTH)})
        return _fill(
            _page_file("page.html"),
            {
                "title": html.escape(self.title),
                "css": css,
                "legend": self.legend,
                "meshcat_js": js.read_text(encoding="utf-8"),
                "commands": encoded,
                "setup": setup.replace("</", "<\\/"),
                "player_js": _page_file("replay.js"),
            },
        )


def _under(path: str, root: str) -> bool:
    root = root.rstrip("/")
    return not root or path == root or path.startswith(root + "/")


#: Width of the side panel [CSS px]; the 3D view takes the rest of the window.
_SIDE_WIDTH = 340

#: The page's files, package data (a template, its style and its player).
PAGE_FILES = ("page.html", "replay.css", "replay.js")
_PLACEHOLDER = re.compile(r"\{\{(\w+)\}\}")


def _fill(template: str, values: Mapping[str, str]) -> str:
    """``template`` with each ``{{name}}`` replaced by ``values[name]``, once.

    The values are not scanned again (meshcat's script may hold any text).
    """
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], template)


@functools.cache
def _page_file(name: str) -> str:
    """A file of ``trajscale/viz/replay_page/``, read from the installed package."""
    files = importlib.resources.files("trajscale.viz") / "replay_page"
    return (files / name).read_text(encoding="utf-8")
