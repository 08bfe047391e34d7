"""The seam between the online loop and a robot: read, send, finish.

A :class:`RobotClient` is what :func:`trajscale.clients.loop.run_on_robot`
needs of a robot's real-time interface, and nothing more: wait for the next
period's joint state (with the robot's own clock), send a joint torque for
it, and end the motion at rest. :class:`~trajscale.clients.franka.FrankaClient`
(libfranka) is the first implementation; one for a UR (ur_rtde) or a ROS 2
hardware interface implements the same six methods.

Every failure of the robot or of its link is raised as a
:class:`RobotClientError`, whose message is one line: the reflex the robot
named, a refused or a lost connection.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from ..exceptions import TrajscaleError

__all__ = ["JointState", "RobotClient", "RobotClientError"]


@dataclass(frozen=True)
class JointState:
    """One period's measurement, as the robot reports it.

    Attributes:
        q: Measured joint positions [m or rad].
        q_dot: Measured joint velocities [m/s or rad/s].
        t: Time of the measurement on the robot's clock [s].
    """

    q: np.ndarray
    q_dot: np.ndarray
    t: float


class RobotClientError(TrajscaleError):
    """The robot stopped the motion, or the link to it failed.

    Attributes:
        kind: ``"reflex"`` (the robot's controller aborted the motion),
            ``"refused"`` (no connection could be made) or ``"lost"`` (the
            connection broke during the motion).
        reflex: The robot's names for what it detected (libfranka's error
            names: ``controller_torque_discontinuity``, ...), for a reflex.
    """

    def __init__(
        self,
        message: str,
        *,
        kind: str,
        reflex: tuple[str, ...] = (),
        hint: str | None = None,
    ) -> None:
        self.kind = kind
        self.reflex = tuple(reflex)
        super().__init__(message, hint=hint)

    def __reduce__(self):  # pragma: no cover - pickled by a sweep only
        return (_rebuild, (self.message, self.kind, self.reflex, self.hint))


def _rebuild(message, kind, reflex, hint):  # pragma: no cover
    return RobotClientError(message, kind=kind, reflex=reflex, hint=hint)


class RobotClient(abc.ABC):
    """A robot's torque interface, one period at a time.

    The loop calls :meth:`connect` and :meth:`start` once, then :meth:`read`
    and :meth:`send` once per period (:meth:`send` within the robot's budget after
    :meth:`read` returns), :meth:`finish` for the last command, and
    :meth:`close` in every case. After a :class:`RobotClientError` it sends
    nothing more.

    Attributes:
        name: What the loop reports the robot as (``"franka 127.0.0.1"``).
        period: The robot's control period [s].
        gravity_compensated: Whether the robot adds the gravity torque
            ``g(q)`` to what it is sent (libfranka does): the loop then
            sends its command less ``g(q)`` of the model.
    """

    name: str = "robot"
    period: float = 1e-3
    gravity_compensated: bool = False

    @abc.abstractmethod
    def connect(self) -> JointState:
        """Connect, and read the arm's state before any motion.

        Raises:
            RobotClientError: Refused, or the robot is not ready.
        """

    @abc.abstractmethod
    def start(self) -> None:
        """Start torque control: the first :meth:`read` follows.

        Raises:
            RobotClientError: Refused (the robot is in a reflex, ...).
        """

    @abc.abstractmethod
    def read(self) -> JointState:
        """Wait for the next period and return its joint state.

        Raises:
            RobotClientError: A reflex or a lost connection.
        """

    @abc.abstractmethod
    def send(self, tau: np.ndarray) -> None:
        """Send the joint torque of this period [N or N m].

        Raises:
            RobotClientError: A reflex or a lost connection.
        """

    @abc.abstractmethod
    def finish(self, tau: np.ndarray) -> None:
        """Send this period's torque [N or N m] as the last of the motion.

        Raises:
            RobotClientError: A reflex or a lost connection.
        """

    @abc.abstractmethod
    def close(self) -> None:
        """Release the connection (never raises)."""

    def lost_cycles(self) -> int:
        """Periods the robot counted as lost so far (0 if it does not say)."""
        return 0
