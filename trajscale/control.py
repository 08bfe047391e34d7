"""The computed-torque controller of the paper, eq. (8).

``tau = H(q_d) qddot_d + c(q_d, qdot_d) + F qdot_d + g(q_d) + Kp e + Kv edot``
with ``e = q_d - q``, ``edot = qdot_d - qdot``; the output is then saturated
to the joint torque limits (:meth:`trajscale.OnlineScaler.update` does it,
once per period).

Along a path the same torque is ``b1 xddot + b2`` (9), with ``b1``, ``b2``
from :class:`~trajscale.bounds.BoundsEstimator`; :func:`path_torque` uses that
form so that the estimator and the controller share one dynamics
evaluation. :class:`ComputedTorque` evaluates (8) directly, for any desired
trajectory, and is the independent check of the shared form.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .robot import Robot

__all__ = ["ComputedTorque", "path_torque"]


def path_torque(b1: np.ndarray, b2: np.ndarray, x_ddot: float) -> np.ndarray:
    """Unsaturated computed torque along the path, eq. (9) [N or N m].

    Args:
        b1: ``H(Gamma) Gamma'`` from the estimator.
        b2: ``b2`` of (11), feedback terms included.
        x_ddot: Path acceleration applied over the period [path units/s^2].
    """
    return b1 * x_ddot + b2


class ComputedTorque:
    """Eq. (8) for an arbitrary desired trajectory.

    Args:
        robot: The robot (model, damping, torque limits).
        kp: Proportional gains per joint [N/m or N m/rad].
        kv: Derivative gains per joint [N s/m or N m s/rad].
    """

    def __init__(self, robot: Robot, kp, kv) -> None:
        self.robot = robot
        self._data = robot.new_data()
        n = robot.n
        self.kp = np.broadcast_to(np.asarray(kp, dtype=float), (n,)).copy()
        self.kv = np.broadcast_to(np.asarray(kv, dtype=float), (n,)).copy()

    def torque(
        self,
        q_d: np.ndarray,
        q_dot_d: np.ndarray,
        q_ddot_d: np.ndarray,
        q: np.ndarray,
        q_dot: np.ndarray,
    ) -> np.ndarray:
        """Unsaturated torque of (8) [N or N m].

        Args:
            q_d: Desired joint positions [m or rad].
            q_dot_d: Desired joint velocities [m/s or rad/s].
            q_ddot_d: Desired joint accelerations [m/s^2 or rad/s^2].
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].
        """
        robot = self.robot
        tau = pin.rnea(robot.model, self._data, q_d, q_dot_d, q_ddot_d)
        return (
            tau
            + robot.damping * q_dot_d
            + self.kp * (q_d - q)
            + self.kv * (q_dot_d - q_dot)
        )
