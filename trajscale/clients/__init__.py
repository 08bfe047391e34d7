"""Robot clients: the online loop on a real robot's torque interface.

:mod:`~trajscale.clients.base` is the seam (:class:`RobotClient`: connect,
read, send, finish, close), :mod:`~trajscale.clients.loop` the loop written
once against it (:func:`run_on_robot`), :mod:`~trajscale.clients.franka`
the first client (libfranka's ``pylibfranka``, imported when it connects).
"""

from .base import JointState, RobotClient, RobotClientError
from .franka import FrankaClient
from .loop import RobotRun, run_on_robot

__all__ = [
    "FrankaClient",
    "JointState",
    "RobotClient",
    "RobotClientError",
    "RobotRun",
    "run_on_robot",
]
