"""The simulated robot: forward dynamics, friction, velocity saturation, brakes.

The plant integrates ``qddot = ABA(q, qdot, tau - F qdot - f(qdot))``
(Pinocchio's articulated-body algorithm, gravity and the armature
``model.armature`` included), the torque held over each control period
(zero-order hold). ``F`` is the viscous friction (``robot.damping``),
``f`` the Coulomb friction of ``robot.friction``, regularised:

    ``f_i(qdot_i) = friction_i tanh(qdot_i / v_s)``, ``v_s`` =
    :data:`COULOMB_VELOCITY` = 3e-4 m/s or rad/s (larger for a joint whose
    friction is large against its inertia: :func:`friction_velocities`),

a smooth sign that both integrators can step through: above ``3 v_s`` (1e-3
rad/s) it is within 0.5 % of ``friction_i sign(qdot_i)`` (a sliding joint
decelerates at ``friction_i / inertia``). Its slope at rest,
``friction_i / v_s``, is stiff: the fixed-step RK4 is stable at rest while
``friction_i (H^-1)_ii max_step < 2.78 v_s`` (at the default 1e-4 s and
``friction_i = 0.5`` N m: ``(H^-1)_ii < 17`` per kg m^2, which an armature
of 0.1 kg m^2 ensures); beyond, a joint near rest chatters about zero
velocity, bounded (the friction is) by about ``2 friction_i (H^-1)_ii
max_step``, as a sampled stick-slip does (measured: 5e-3 rad/s on the
Panda without armature, 0.5 N m of friction). The adaptive integrator takes
the steps the stiffness needs, up to the RK4's count: near rest that is
the RK4 (measured: nearly every period of a Panda held at rest). The scale is a
trade: a wider one (1e-2) gave a UR5 joint that the path moves at below
2e-2 rad/s about no friction at all where the controller's model (a true
sign) has all of it, 8 times the nominal path error on
``configs/ur5_line.yaml``; 3e-4 gives 1.3 times. The price is creep: a
joint at rest under a net torque ``r friction_i``, ``|r| < 1``, that static
friction would hold, slides at ``v_s atanh(r)`` (1.6e-4 rad/s at ``r =
0.5``). With no Coulomb friction (every ``friction_i = 0``, as in most
URDFs; TALOS's and the xArm 7's have 1 N m) the term is not evaluated:
the nominal runs are unchanged, bit for bit.

As in the paper's Section IV, a joint at
its velocity limit cannot accelerate further in that direction: its
acceleration is zeroed while it pushes outward, and its velocity is clipped
to the limit after every step.

The integrators (:data:`INTEGRATORS`: ``"adaptive"``, the default, and the
fixed-step ``"rk4"``), their compiled kernel ``trajscale._plant`` and its
Python reference are in :mod:`trajscale.integrators`.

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

from .integrators import (
    _TOLERANCE,
    IMPLEMENTATION,
    INTEGRATORS,
    _constant_inertia,
    _DormandPrince,
    _ExactStep,
    _floats,
    _plant,
    _rk4,
)
from .robot import Robot

__all__ = [
    "ENGINES",
    "IMPLEMENTATION",
    "COULOMB_VELOCITY",
    "INTEGRATORS",
    "NOISE_DISTRIBUTIONS",
    "MeasurementNoise",
    "Payload",
    "Plant",
    "PlantMismatch",
]

#: Physics engines of the simulated robot (``simulation.engine``), and what
#: they run.
ENGINES = {
    "builtin": "trajscale's own plant (Pinocchio's ABA, this module's integrators)",
    "mujoco": "MuJoCo, the robot's file compiled there (trajscale.mujoco_plant; "
    'pip install "trajscale[mujoco]")',
}

#: Velocity scale ``v_s`` [m/s or rad/s] of the plant's regularised Coulomb
#: friction, ``friction_i tanh(qdot_i / v_s)``.
COULOMB_VELOCITY = 3e-4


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
        armature: The true arm's rotor inertia per joint [kg or kg m^2]
            (one number or one per joint), replacing the model's; ``None``:
            the model's.
        damping: The true arm's viscous friction [N s/m or N m s/rad],
            replacing the model's before ``friction_scale``; ``None``: the
            model's.
        friction: The true arm's Coulomb friction [N or N m], replacing the
            model's; ``None``: the model's.
    """

    payload: Payload | None = None
    mass_scale: float | Sequence[float] = 1.0
    friction_scale: float | Sequence[float] = 1.0
    armature: float | Sequence[float] | None = None
    damping: float | Sequence[float] | None = None
    friction: float | Sequence[float] | None = None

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
        true = {
            name: robot_value
            if value is None
            else _per_joint(value, n, name, positive=False)
            for name, value, robot_value in (
                ("armature", self.armature, robot.armature),
                ("damping", self.damping, robot.damping),
                ("friction", self.friction, robot.friction),
            )
        }
        damping = true["damping"] * _per_joint(self.friction_scale, n, "friction_scale")
        model.damping = damping
        model.armature = true["armature"].copy()
        model.friction = true["friction"].copy()
        return dataclasses.replace(
            robot,
            model=model,
            damping=damping,
            armature=true["armature"],
            friction=true["friction"],
        )


def _per_joint(value, n: int, name: str, positive: bool = True) -> np.ndarray:
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (n,))
        if np.ndim(value) == 0
        else np.asarray(value, dtype=float)
    )
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected one number or {n}, got {len(arr)}")
    if positive and not np.all(np.isfinite(arr) & (arr > 0.0)):
        raise ValueError(f"{name}: expected numbers > 0, got {list(arr)}")
    if not positive and not np.all(np.isfinite(arr) & (arr >= 0.0)):
        raise ValueError(f"{name}: expected numbers >= 0, got {list(arr)}")
    return arr.copy()


class Plant:
    """A robot integrated in time, one control period at a time.

    Args:
        robot: The robot model, damping and velocity limits.
        q: Initial joint positions [m or rad].
        q_dot: Initial joint velocities [m/s or rad/s] (default zero).
        max_step: Largest step of the fixed-step RK4 [s] (with
            ``integrator="adaptive"``: where the velocity saturation can act).
        noise: Measurement noise, or ``None``.
        velocity_saturation: Apply the joint velocity saturation.
        mismatch: How the plant's dynamics differ from ``robot``'s, or
            ``None`` for the same.
        integrator: ``"adaptive"`` or ``"rk4"`` (:data:`INTEGRATORS`).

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
        integrator: str = "adaptive",
    ) -> None:
        if not (max_step > 0.0 and math.isfinite(max_step)):
            raise ValueError(f"max_step = {max_step!r} s must be > 0")
        if integrator not in INTEGRATORS:
            raise ValueError(
                f"integrator {integrator!r}: expected one of " + ", ".join(INTEGRATORS)
            )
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
        friction = np.asarray(robot.friction, dtype=float)
        #: The Coulomb friction [N or N m], or None where there is none.
        self._friction = friction.tolist() if np.any(friction != 0.0) else None
        #: Each joint's regularisation scale [m/s or rad/s] (None: no friction).
        self._friction_velocity = (
            None
            if self._friction is None
            else friction_velocities(self._model, self.q, friction, self.max_step)
        )
        # The compiled integrators (None: the Python ones), the limits as
        # the arrays they read.
        self._kernel = _kernel(
            self._model,
            self._data,
            robot.damping,
            self._friction,
            self._friction_velocity,
        )
        self._vmax_a = None if self._vmax is None else np.array(self._vmax)
        self.integrator = integrator
        #: Periods the adaptive integrator left to the fixed-step RK4.
        self.rk4_periods = 0
        self._step = None  # the adaptive one-period step, (q, v, tau, T, steps)
        if integrator == "adaptive":
            vmax = robot.velocity_limit if velocity_saturation else None
            # Coulomb friction is not linear: the general integrator.
            if _constant_inertia(self._model) and self._friction is None:
                self._step = _ExactStep(
                    self._model,
                    self._data,
                    robot.damping,
                    vmax,
                    compiled=self._kernel is not None,
                )
            else:
                self._step = _DormandPrince(
                    self._model,
                    self._data,
                    robot.damping,
                    vmax,
                    self._kernel,
                    friction=self._friction,
                    friction_velocity=self._friction_velocity,
                )

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured ``(q, q_dot)``: the true state plus noise, if any."""
        return measured(self.q, self.q_dot, self.noise, self._rng)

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
        if self._step is not None:
            out = self._step(self.q, self.q_dot, tau, duration, steps)
            if out is not None:
                self.q, self.q_dot = out
                self.t += duration
                return
            self.rk4_periods += 1
        h = duration / steps
        if self._kernel is not None:
            n = self.robot.n
            q1, v1 = np.empty(n), np.empty(n)
            self._kernel.rk4(
                *_floats(self.q, self.q_dot, tau), h, steps, self._vmax_a, q1, v1
            )
            self.q, self.q_dot = q1, v1
            self.t += duration
            return
        q, v = _rk4(
            self._model,
            self._data,
            np.asarray(self.q, dtype=float).tolist(),
            np.asarray(self.q_dot, dtype=float).tolist(),
            np.asarray(tau, dtype=float).tolist(),
            self._damping,
            self._vmax,
            h,
            steps,
            self._friction,
            self._friction_velocity,
        )
        self.q = np.array(q)
        self.q_dot = np.array(v)
        self.t += duration

    def _brake(self, duration: float) -> None:
        """Constant deceleration of each moving joint to rest, exactly."""
        h = np.diag(pin.crba(self._model, self._data, self.q))
        self.q, self.q_dot = braked(
            self.q, self.q_dot, self.robot.torque_limit / h, duration
        )
        self.t += duration


def measured(
    q: np.ndarray,
    q_dot: np.ndarray,
    noise: MeasurementNoise | None,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """``(q, q_dot)`` as measured: copies, plus ``noise`` drawn from ``rng``.

    The measurement of every plant (:meth:`Plant.measure`, and the MuJoCo
    plant's): positions [m or rad] and velocities [m/s or rad/s], white
    noise independent per joint and sample (:class:`MeasurementNoise`).
    """
    if noise is None:
        return q.copy(), q_dot.copy()
    n = q.size
    if noise.distribution == "gaussian":
        return (
            q + rng.normal(0.0, noise.q, n),
            q_dot + rng.normal(0.0, noise.q_dot, n),
        )
    return (
        q + rng.uniform(-noise.q, noise.q, n),
        q_dot + rng.uniform(-noise.q_dot, noise.q_dot, n),
    )


def braked(
    q: np.ndarray, q_dot: np.ndarray, decel: np.ndarray, duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state after ``duration`` [s] of the holding brakes, exactly.

    Each moving joint decelerates at ``decel`` [m/s^2 or rad/s^2] (the
    plants use ``tau_max_i / H_ii(q)``) down to rest, and stays there.
    """
    speed = np.abs(q_dot)
    t_stop = np.minimum(speed / decel, duration)
    # Distance of a constant deceleration over t_stop, signed.
    q = q + np.sign(q_dot) * (speed - 0.5 * decel * t_stop) * t_stop
    return q, np.sign(q_dot) * np.maximum(speed - decel * duration, 0.0)


def friction_velocities(model, q, friction, max_step: float) -> list[float]:
    """Each joint's Coulomb regularisation scale ``v_s`` [m/s or rad/s].

    :data:`COULOMB_VELOCITY`, or, where a joint's friction is large against
    its inertia ``H_ii(q)`` at the start, ``4 f_i h / H_ii`` (``h`` the RK4's
    step): the regularised sign's slope ``f_i / (v_s H_ii)`` then stays
    within the fixed-step RK4's stability at ``h`` (the xArm 7's wrist, 1 N
    m of friction on 1.4e-4 kg m^2, was a numerical limit cycle at 3e-4).
    """
    h = np.diag(pin.crba(model, model.createData(), np.asarray(q, dtype=float)))
    f = np.asarray(friction, dtype=float)
    return np.maximum(COULOMB_VELOCITY, 4.0 * f * max_step / h).tolist()


def _kernel(model, data, damping: np.ndarray, friction=None, friction_velocity=None):
    """The compiled integrators of a plant, or ``None`` without them."""
    if _plant is None:
        return None
    n = model.nv
    extra = (
        {}
        if friction is None
        else {
            "friction": np.array(friction, dtype=float),
            "friction_velocity": np.array(friction_velocity, dtype=float),
        }
    )
    return _plant.Dynamics(
        pin.aba,
        model,
        data,
        np.array(damping, dtype=float),
        np.empty(n),
        np.empty(n),
        np.empty(n),
        _TOLERANCE,
        **extra,
    )
