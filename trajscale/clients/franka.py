"""Franka arms (FR3, Panda) through libfranka's Python client, ``pylibfranka``.

:class:`FrankaClient` is the :class:`~trajscale.clients.base.RobotClient` of
libfranka's torque interface: ``Robot(host)``, ``start_torque_control()``,
then each period ``readOnce()`` and ``writeOnce(Torques(...))``, the last
with ``motion_finished``. The robot compensates gravity itself
(:attr:`~FrankaClient.gravity_compensated`); it keeps its own 1 kHz clock
(``RobotState.time``), and aborts the motion with a reflex when a command
breaks one of its limits: libfranka's ``ControlException`` names it, and it
becomes a :class:`~trajscale.clients.base.RobotClientError`. ``pylibfranka``
is imported when a client connects (``pip install "trajscale[franka]"``).
"""

from __future__ import annotations

import re

import numpy as np

from .base import JointState, RobotClient, RobotClientError

__all__ = ["FrankaClient"]

#: libfranka's control period [s].
FRANKA_PERIOD = 1e-3

_NAMES = re.compile(r"\"([A-Za-z_]+)\"")


def _pylibfranka():
    try:
        import pylibfranka
    except ImportError as exc:
        raise RobotClientError(
            f"the Franka client needs pylibfranka, which cannot be imported ({exc})",
            kind="refused",
            hint='pip install "trajscale[franka]" (pylibfranka has CPython 3.11 '
            "wheels for Linux x86_64)",
        ) from None
    return pylibfranka


class FrankaClient(RobotClient):
    """A Franka arm's torque control through ``pylibfranka``.

    Args:
        host: The robot's (or franka-sim's) address; libfranka speaks to its
            port 1337.
        recover: Run libfranka's automatic error recovery before starting
            (after a reflex, the robot refuses motions until recovered).
        realtime: Ask for a real-time kernel (libfranka's ``kEnforce``);
            default ``kIgnore``.
    """

    period = FRANKA_PERIOD
    gravity_compensated = True

    def __init__(self, host: str, *, recover: bool = False, realtime: bool = False):
        host = str(host).strip()
        if not host or any(c.isspace() for c in host) or ":" in host:
            raise RobotClientError(
                f"not a Franka's address: {host!r}",
                kind="refused",
                hint="give the host name or IPv4 address alone: libfranka speaks "
                "to its port 1337",
            )
        self.host = host
        self.name = f"franka {self.host}"
        self.recover = bool(recover)
        self.realtime = bool(realtime)
        self._lib = None
        self._robot = None
        self._ctrl = None
        self._lost = 0

    def connect(self) -> JointState:
        lib = self._lib = _pylibfranka()
        config = (
            lib.RealtimeConfig.kEnforce if self.realtime else lib.RealtimeConfig.kIgnore
        )
        try:
            self._robot = lib.Robot(self.host, config)
        except Exception as exc:  # NetworkException, a bad address, ...
            raise RobotClientError(
                f"cannot connect to the Franka at {self.host}: {_said(exc)}",
                kind="refused",
                hint="is the robot (or franka-sim) running and its FCI on?",
            ) from None
        try:
            if self.recover:
                self._robot.automatic_error_recovery()
            state = self._robot.read_once()
        except Exception as exc:
            raise self._error(exc, starting=True) from None
        return _joint_state(state)

    def start(self) -> None:
        try:
            self._ctrl = self._robot.start_torque_control()
        except Exception as exc:
            raise self._error(exc, starting=True) from None

    def read(self) -> JointState:
        try:
            state, duration = self._ctrl.readOnce()
            steps = round(duration.to_sec() / FRANKA_PERIOD)
            if steps > 1:
                self._lost += steps - 1
            return _joint_state(state)
        except Exception as exc:
            raise self._error(exc) from None

    def send(self, tau: np.ndarray) -> None:
        self._write(tau, False)

    def finish(self, tau: np.ndarray) -> None:
        self._write(tau, True)

    def _write(self, tau, finished: bool) -> None:
        try:
            torques = self._lib.Torques([float(v) for v in tau])
            if finished:
                torques.motion_finished = True
            self._ctrl.writeOnce(torques)
        except Exception as exc:
            raise self._error(exc) from None

    def lost_cycles(self) -> int:
        return self._lost

    def close(self) -> None:
        self._ctrl = None
        robot, self._robot = self._robot, None
        del robot  # libfranka closes the connection with the Robot

    def _error(self, exc: Exception, starting: bool = False) -> RobotClientError:
        """The :class:`RobotClientError` of a libfranka exception."""
        lib = self._lib
        said = _said(exc)
        if isinstance(exc, lib.ControlException):
            names = tuple(_NAMES.findall(said))
            what = ", ".join(names) if names else said
            return RobotClientError(
                f"the Franka at {self.host} stopped the motion with a reflex: {what}",
                kind="reflex",
                reflex=names,
                hint="trajscale franka --recover clears it before the next motion",
            )
        if isinstance(exc, lib.CommandException) and starting:
            return RobotClientError(
                f"the Franka at {self.host} refused torque control: {said}",
                kind="refused",
                hint="after a reflex, rerun with --recover",
            )
        return RobotClientError(
            f"the connection to the Franka at {self.host} was lost: {said}",
            kind="lost",
        )


def _joint_state(state) -> JointState:
    return JointState(
        q=np.array(state.q, dtype=float),
        q_dot=np.array(state.dq, dtype=float),
        t=float(state.time.to_sec()),
    )


def _said(exc: Exception) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.removeprefix("libfranka: ")
