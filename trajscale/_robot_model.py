"""The Pinocchio model of a URDF file, built for :func:`trajscale.robot.load_robot`.

The file is checked first (:func:`trajscale._urdf.read_urdf`, then
yourdfpy's validation); what urdfdom prints on stderr goes into the
error's message; continuous joints become revolute ones (one angle, not
``cos``/``sin``); locked joints are held at their positions
(``pin.buildReducedModel``).
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import RobotModelError


def _build_urdf(urdf_path: Path) -> pin.Model:
    """The Pinocchio model of a checked URDF file."""
    text = _validate_urdf(urdf_path)
    if text is not None:
        text = _continuous_as_revolute(text)
    printed: list[str] = []
    try:
        with _c_stderr(printed):  # urdfdom prints its complaints there
            return (
                pin.buildModelFromXML(text)
                if text is not None
                else pin.buildModelFromUrdf(str(urdf_path))
            )
    except (ValueError, RuntimeError) as exc:
        said = [ln.strip() for ln in "".join(printed).splitlines() if ln.strip()]
        raise RobotModelError(
            f"Pinocchio cannot build a model from {urdf_path}: {exc}"
            + (f" (urdfdom: {said[0]})" if said else ""),
            key="robot.urdf",
        ) from exc


def _validate_urdf(path: Path) -> str | None:
    """Check a URDF before Pinocchio sees it; its text if it is UTF-8.

    The file and its numbers first (:func:`trajscale._urdf.read_urdf`: a
    regular file of bounded size, XML without a DTD, finite numbers, masses
    and inertias a body can have), then yourdfpy's URDF validation (missing
    limits, dangling links, ...).
    """
    import io
    import logging

    import yourdfpy

    from ._urdf import read_urdf

    data, _ = read_urdf(path)
    log = logging.getLogger("yourdfpy")
    level = log.level
    log.setLevel(logging.CRITICAL)  # its parse messages are ours to report
    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
        valid = urdf.validate()
    except Exception as exc:  # yourdfpy raises many kinds
        raise RobotModelError(
            f"{path} is not a readable URDF: {exc}",
            key="robot.urdf",
            hint="check it against the URDF specification",
        ) from exc
    finally:
        log.setLevel(level)
    if not valid:
        problems = "; ".join(str(e) for e in urdf._errors) or "unknown problem"
        raise RobotModelError(
            f"{path} is not a valid URDF: {problems}", key="robot.urdf"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None  # another declared encoding: Pinocchio reads the file


@contextlib.contextmanager
def _c_stderr(out: list[str]):
    """Collect what C++ code writes on file descriptor 2 into ``out``."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read(1 << 16).decode("utf-8", "replace"))


def _lock(
    model: pin.Model, locks: Mapping[str, float], name: str
) -> tuple[pin.Model, list[int], np.ndarray]:
    """Hold the joints of ``locks`` fixed.

    Returns the reduced model, the locked joint ids and the reference
    configuration they were locked at.
    """
    q_ref = pin.neutral(model)
    if not locks:
        return model, [], q_ref
    ids = []
    for joint, value in locks.items():
        if not model.existJointName(joint):
            raise RobotModelError(
                f"robot '{name}' has no joint '{joint}' to lock",
                key="robot.locked_joints",
                hint="joints: " + ", ".join(model.names[1:]),
            )
        jid = model.getJointId(joint)
        ids.append(jid)
        if model.joints[jid].nq == 1:
            q_ref[model.joints[jid].idx_q] = float(value)
    try:
        return pin.buildReducedModel(model, ids, q_ref), ids, q_ref
    except (ValueError, RuntimeError) as exc:  # a joint and a body of one name
        raise RobotModelError(
            f"Pinocchio cannot lock the joints {', '.join(locks)} of robot "
            f"'{name}': {exc}",
            key="robot.locked_joints",
            hint="a joint sharing its name with a body (MJCF allows it) cannot "
            "be locked: rename one in the model file",
        ) from exc


def _continuous_as_revolute(text: str) -> str:
    """The URDF with its ``continuous`` joints made ``revolute``.

    Pinocchio models a continuous joint by ``(cos q, sin q)`` (two
    configuration variables for one velocity); as a revolute joint it is
    one angle [rad], which a path in joint space can take (Kinova's and
    Reach's arms turn so). Without a ``<limit>`` it gets an empty one
    (effort and velocity 0: the robot's ``limits`` must give them).
    """

    def revolute(match: re.Match) -> str:
        joint = _CONTINUOUS.sub(r"\1revolute\2", match.group(0), count=1)
        if "<limit" not in joint:
            joint = joint.replace("</joint>", _EMPTY_LIMIT + "</joint>")
        return joint

    return _CONTINUOUS_JOINT.sub(revolute, text)


_EMPTY_LIMIT = '<limit effort="0" velocity="0"/>'
_CONTINUOUS = re.compile(r"""(\btype\s*=\s*["'])continuous(["'])""")
_CONTINUOUS_JOINT = re.compile(
    r"""<joint\b[^>]*?\btype\s*=\s*["']continuous["'][^>]*>.*?</joint>""", re.S
)
