"""The exception family of trajscale: one root, a few kinds.

Every error that a user can cause (a broken file, a robot without limits, a
path outside the joint limits, bounds that cannot be met) is raised as a
:class:`TrajscaleError` whose message names the offending key or value, says
where it came from and how to fix it. Errors from Pinocchio, YAML or the file
system are wrapped, never shown raw.

The per-period path (:meth:`trajscale.OnlineScaler.update`) never raises: it
reports a status instead.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "InfeasibleError",
    "PathError",
    "RobotModelError",
    "TrajscaleError",
]


class TrajscaleError(Exception):
    """Root of every error trajscale raises on purpose.

    Args:
        message: What is wrong, naming the offending value.
        key: Dotted config key (``"controller.kp"``) the error is about.
        source: File the value came from.
        line: 1-based line in ``source``, where the file format gives one.
        hint: How to fix it.
    """

    def __init__(
        self,
        message: str,
        *,
        key: str | None = None,
        source: str | None = None,
        line: int | None = None,
        hint: str | None = None,
    ) -> None:
        self.message = message
        self.key = key
        self.source = source
        self.line = line
        self.hint = hint
        super().__init__(self._format())

    def _format(self) -> str:
        where = ""
        if self.source:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        what = f"{self.key}: " if self.key else ""
        text = f"{where}{what}{self.message}"
        if self.hint:
            text += f" ({self.hint})"
        return text

    def __reduce__(self):
        return (
            _rebuild,
            (type(self), self.message, self.key, self.source, self.line, self.hint),
        )


def _rebuild(cls, message, key, source, line, hint):
    return cls(message, key=key, source=source, line=line, hint=hint)


class ConfigError(TrajscaleError, ValueError):
    """A configuration is malformed.

    An unknown or missing key, a wrong type, an out-of-range value.
    """


class RobotModelError(TrajscaleError):
    """A robot cannot be loaded or lacks what the run needs (limits, joints)."""


class PathError(TrajscaleError):
    """A path or time-law is malformed or leaves the joint position limits."""


class InfeasibleError(TrajscaleError):
    """A motion cannot be made within the limits, where an answer is owed."""
