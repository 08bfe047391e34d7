"""Named profiles of ``robots/``: limits and dynamics, read and checked one way.

A profile file maps a name to an entry ``{description, robot, joints,
<section>: {...}}`` (``robots/limit_profiles.yaml`` with ``limits``,
``robots/dynamics_profiles.yaml`` with ``dynamics``).
"""

from __future__ import annotations

import difflib
import functools

import yaml

from ._resources import robots_dir
from .exceptions import RobotModelError


@functools.cache
def read(filename: str) -> dict[str, dict]:
    """The entries of ``robots/<filename>`` by name (read once)."""
    with open(robots_dir() / filename) as fh:
        return yaml.safe_load(fh) or {}


def descriptions(filename: str) -> dict[str, str]:
    """``{name: description}`` of the file's profiles."""
    return {name: e.get("description", name) for name, e in read(filename).items()}


def values(filename: str, section: str, name: str, robot_name: str, n: int) -> dict:
    """The ``section`` values of profile ``name``, checked against the robot.

    Args:
        filename: The profile file in ``robots/``.
        section: ``"limits"`` or ``"dynamics"`` (also the config key:
            ``robot.<section>.profile``).
        name: The profile's name.
        robot_name: The robot's name, for the message.
        n: The robot's number of joints.

    Raises:
        RobotModelError: An unknown profile (with the closest name), or one
            for another number of joints.
    """
    profiles = read(filename)
    entry = profiles.get(name)
    key = f"robot.{section}.profile"
    if entry is None:
        close = difflib.get_close_matches(name, list(profiles), n=1)
        raise RobotModelError(
            f"unknown {section} profile '{name}'",
            key=key,
            hint=f"did you mean '{close[0]}'?"
            if close
            else "profiles: " + ", ".join(profiles),
        )
    joints = entry.get("joints")
    if joints is not None and joints != n:
        raise RobotModelError(
            f"{section} profile '{name}' is for a robot of {joints} joints, "
            f"robot '{robot_name}' has {n}",
            key=key,
            hint=f"the profile is meant for {entry.get('robot', 'another robot')}",
        )
    return dict(entry.get(section) or {})
