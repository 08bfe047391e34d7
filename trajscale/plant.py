"""The simulated robot: forward dynamics, friction, velocity saturation, brakes.

The plant integrates ``qddot = ABA(q, qdot, tau - F qdot)`` (Pinocchio's
articulated-body algorithm, gravity included) with the classical fourth-order
Runge-Kutta method at a fixed step of at most ``max_step`` [s], the torque
held over each control period (zero-order hold). As in the paper's Section
IV, a joint at its velocity limit cannot accelerate further in that
direction: its acceleration is zeroed while it pushes outward, and its
velocity is clipped to the limit after every step.

:meth:`Plant.measure` returns the state with optional white measurement
noise (uniform or Gaussian) from a seeded generator.

The plant can differ from the model the scaler uses (:class:`PlantMismatch`:
a payload at the tool, a mass scale per link, a friction scale per joint),
to test a controller against the model errors of a real arm; and it has
holding brakes (:meth:`Plant.advance` with ``brake=True``), which the
simulation engages when the scaler asks for torque off.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Robot

__all__ = [
    "NOISE_DISTRIBUTIONS",
    "MeasurementNoise",
    "Payload",
    "Plant",
    "PlantMismatch",
]

#: Distributions of :class:`MeasurementNoise`, and what its amplitudes mean.
NOISE_DISTRIBUTIONS = {
    "uniform": "half-width (peak to peak is twice it)",
    "gaussian": "standard deviation",
}


@dataclass(frozen=True)
class MeasurementNoise:
    """White noise added to the measured state, independent per joint and sample.

    Attributes:
        q: Amplitude on positions [m or rad]: the half-width for ``uniform``
            (peak to peak is twice this: the paper's 2e-2 m is ``q = 0.01``),
            the standard deviation for ``gaussian``.
        q_dot: Amplitude on velocities [m/s or rad/s], read as ``q`` is.
        seed: Seed of the generator, for repeatable runs.
        distribution: ``"uniform"`` or ``"gaussian"``
            (:data:`NOISE_DISTRIBUTIONS`).

    Raises:
        ValueError: For an unknown distribution or a negative or non-finite
            amplitude.
    """

    q: float = 0.0
    q_dot: float = 0.0
    seed: int = 0
    distribution: str = "uniform"

    def __post_init__(self) -> None:
        if self.distribution not in NOISE_DISTRIBUTIONS:
            raise ValueError(
                f"noise distribution {self.distribution!r}: expected one of "
                + ", ".join(NOISE_DISTRIBUTIONS)
            )
        for name in ("q", "q_dot"):
            a = getattr(self, name)
            if not (math.isfinite(a) and a >= 0.0):
                raise ValueError(f"noise amplitude {name} = {a!r} must be finite, >= 0")


@dataclass(frozen=True)
class Payload:
    """A rigid payload held by the tool.

    Attributes:
        mass: Mass [kg], > 0.
        com: Centre of mass in the tool frame [m].
        inertia: Rotational inertia about the centre of mass, in the tool
            frame, ``(ixx, iyy, izz, ixy, ixz, iyz)`` [kg m^2]; zeros for a
            point mass.
        frame: Frame the payload is fixed to; ``None``: every tool frame of
            the robot (``Robot.tool_frames``; each arm of joined robots).
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0,) * 6
    frame: str | None = None

    def spatial_inertia(self) -> pin.Inertia:
        """The payload as a Pinocchio inertia, in the frame it is fixed to."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        rot = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return pin.Inertia(float(self.mass), np.asarray(self.com, dtype=float), rot)


def inertia_problem(inertia) -> tuple[str, str] | None:
    """Why ``(ixx, iyy, izz, ixy, ixz, iyz)`` [kg m^2] is not a body's inertia.

    ``(message, hint)``, or ``None`` for a physical one: positive
    semi-definite, its principal moments within the triangle inequality.
    """
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    a, b, c = moments = np.linalg.eigvalsh(matrix)
    scale = max(1e-300, float(np.abs(moments).max()))
    if a >= -1e-12 * scale and a + b >= c - 1e-9 * scale:
        return None
    return (
        "not a physical inertia: principal moments "
        f"{', '.join(f'{m:.4g}' for m in moments)} kg m^2",
        "the moments must be >= 0 and each at most the sum of the other two",
    )


@dataclass(frozen=True)
class PlantMismatch:
    """How the simulated plant differs from the scaler's model.

    Attributes:
        payload: A payload at the tool the model does not know, or ``None``.
        mass_scale: Factor on the mass and inertia of every link (one
            number), or one factor per joint for the link it moves; 1.3 is
            a plant 30 % heavier than the model.
        friction_scale: Factor on the viscous friction, one number or one
            per joint.
    """

    payload: Payload | None = None
    mass_scale: float | Sequence[float] = 1.0
    friction_scale: float | Sequence[float] = 1.0

    def apply(self, robot: Robot) -> Robot:
        """A copy of ``robot`` whose dynamics are the plant's.

        The limits stay those of ``robot``; only masses, inertias and
        friction change.

        Raises:
            ValueError: A scale of the wrong length or not positive, or a
                payload frame the robot does not have.
        """
        n = robot.n
        model = robot.model.copy()
        scale = _per_joint(self.mass_scale, n, "mass_scale")
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            model.inertias[j] = pin.Inertia(
                inertia.mass * scale[j - 1],
                inertia.lever.copy(),
                inertia.inertia * scale[j - 1],
            )
        if self.payload is not None:
            frames = (
                [self.payload.frame] if self.payload.frame else list(robot.tool_frames)
            )
            if not frames:
                raise ValueError("the robot has no tool frame to hold the payload")
            for name in frames:
                if not model.existFrame(name):
                    raise ValueError(f"payload frame '{name}' is not in the robot")
                frame = model.frames[model.getFrameId(name)]
                placed = frame.placement.act(self.payload.spatial_inertia())
                model.inertias[frame.parentJoint] = (
                    model.inertias[frame.parentJoint] + placed
                )
        damping = robot.damping * _per_joint(self.friction_scale, n, "friction_scale")
        model.damping = damping
        return dataclasses.replace(robot, model=model, damping=damping)


def _per_joint(value, n: int, name: str) -> np.ndarray:
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (n,))
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected one number or {n}, got {len(arr)}")
    if not np.all(np.isfinite(arr) & (arr > 0.0)):
        raise ValueError(f"{name}: expected numbers > 0, got {list(arr)}")
    return arr.copy()


class Plant:
    """A robot integrated in time, one control period at a time.

    Args:
        robot: The robot model, damping and velocity limits.
        q: Initial joint positions [m or rad].
        q_dot: Initial joint velocities [m/s or rad/s] (default zero).
        max_step: Largest Runge-Kutta step [s].
        noise: Measurement noise, or ``None``.
        velocity_saturation: Apply the joint velocity saturation.
        mismatch: How the plant's dynamics differ from ``robot``'s, or
            ``None`` for the same.

    Attributes:
        q: True joint positions [m or rad].
        q_dot: True joint velocities [m/s or rad/s].
        t: Simulated time [s].
    """

    def __init__(
        self,
        robot: Robot,
        q: np.ndarray,
        q_dot: np.ndarray | None = None,
        *,
        max_step: float = 1e-4,
        noise: MeasurementNoise | None = None,
        velocity_saturation: bool = True,
        mismatch: PlantMismatch | None = None,
    ) -> None:
        if not (max_step > 0.0 and math.isfinite(max_step)):
            raise ValueError(f"max_step = {max_step!r} s must be > 0")
        if mismatch is not None:
            robot = mismatch.apply(robot)
        self.robot = robot
        self._model = robot.model
        self._data = robot.new_data()
        n = robot.n
        self.q = np.array(q, dtype=float).reshape(n)
        self.q_dot = np.zeros(n) if q_dot is None else np.array(q_dot, dtype=float)
        self.t = 0.0
        self.max_step = float(max_step)
        self.noise = noise
        self._rng = np.random.default_rng(noise.seed if noise else 0)
        self._vmax = robot.velocity_limit.tolist() if velocity_saturation else None
        self._damping = robot.damping.tolist()

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(q, q_dot)``: the true state plus noise, if any."""
        if self.noise is None:
            return self.q.copy(), self.q_dot.copy()
        n = self.q.size
        nz = self.noise
        if nz.distribution == "gaussian":
            return (
                self.q + self._rng.normal(0.0, nz.q, n),
                self.q_dot + self._rng.normal(0.0, nz.q_dot, n),
            )
        return (
            self.q + self._rng.uniform(-nz.q, nz.q, n),
            self.q_dot + self._rng.uniform(-nz.q_dot, nz.q_dot, n),
        )

    def advance(self, tau: np.ndarray, duration: float, brake: bool = False) -> None:
        """Integrate over ``duration`` [s] with the torque ``tau`` held.

        Args:
            tau: Applied joint torques [N or N m], after saturation.
            duration: Length of the interval [s], usually one control period.
            brake: Engage the holding brakes instead (``tau`` is ignored):
                each joint decelerates at ``tau_max_i / H_ii(q)``, the
                deceleration its own torque limit gives, down to rest, and is
                then held there whatever gravity does, as a real arm's
                brakes do after a safe torque off.
        """
        if brake:
            self._brake(duration)
            return
        steps = max(1, math.ceil(duration / self.max_step - 1e-9))
        h = duration / steps
        q, v = _rk4(
            self._model,
            self._data,
            self.q.tolist(),
            self.q_dot.tolist(),
            np.asarray(tau, dtype=float).tolist(),
            self._damping,
            self._vmax,
            h,
            steps,
        )
        self.q = np.array(q)
        self.q_dot = np.array(v)
        self.t += duration

    def _brake(self, duration: float) -> None:
        """Constant deceleration of each moving joint to rest, exactly."""
        h = np.diag(pin.crba(self._model, self._data, self.q))
        decel = self.robot.torque_limit / h
        speed = np.abs(self.q_dot)
        t_stop = np.minimum(speed / decel, duration)
        # Distance of a constant deceleration over t_stop, signed.
        self.q = self.q + np.sign(self.q_dot) * (speed - 0.5 * decel * t_stop) * t_stop
        self.q_dot = np.sign(self.q_dot) * np.maximum(speed - decel * duration, 0.0)
        self.t += duration


def _rk4(model, data, q, v, tau, damping, vmax, h, steps):
    """Classical RK4 on lists of floats, feeding Pinocchio through buffers.

    For the few joints of an arm, element-wise Python arithmetic written
    straight into preallocated NumPy buffers costs about half of the
    equivalent NumPy expressions (measured in ``benchmarks/bench_sim.py``).
    A joint at its velocity limit at the start of a step keeps its
    acceleration from pushing it further out during that step; velocities
    are clipped to the limits after every step. Returns the final ``(q, v)``.
    """
    aba = pin.aba
    n = len(q)
    rn = range(n)
    qb, vb, tb = np.empty(n), np.empty(n), np.empty(n)
    q_s, v_s = [0.0] * n, [0.0] * n  # the stage state, as lists
    pinned: list[tuple[int, float]] = []  # (joint, sign of the limit it is at)

    def accel(q0, v0, c, dq, dv):
        """Acceleration at (q0 + c dq, v0 + c dv); leaves that state in q_s, v_s."""
        for i in rn:
            qi = q0[i] + c * dq[i]
            vi = v0[i] + c * dv[i]
            q_s[i] = qb[i] = qi
            v_s[i] = vb[i] = vi
            tb[i] = tau[i] - damping[i] * vi
        a = aba(model, data, qb, vb, tb).tolist()
        for i, sign in pinned:
            if a[i] * sign > 0.0:
                a[i] = 0.0
        return a

    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(steps):
        if vmax is not None:
            pinned = [
                (i, 1.0 if v[i] > 0.0 else -1.0) for i in rn if abs(v[i]) >= vmax[i]
            ]
        a1 = accel(q, v, 0.0, v, v)
        a2 = accel(q, v, half, v, a1)
        v2 = v_s.copy()
        a3 = accel(q, v, half, v2, a2)
        v3 = v_s.copy()
        a4 = accel(q, v, h, v3, a3)
        v4 = v_s
        q = [q[i] + sixth * (v[i] + 2.0 * (v2[i] + v3[i]) + v4[i]) for i in rn]
        v = [v[i] + sixth * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]) for i in rn]
        if vmax is not None:
            v = [min(max(v[i], -vmax[i]), vmax[i]) for i in rn]
    return q, v
