"""Kinematic bounds estimator (KBE): joint limits to path-parameter bounds.

The paper's eqs. (9)-(15). With the computed-torque law (8) evaluated along
the path, the joint torques are affine in the path acceleration,
``tau = b1(x) xddot + b2(x, xdot, q, qdot)`` (9), with

* ``b1 = H(Gamma) Gamma'`` (10), from one CRBA call;
* ``b2 = H Gamma'' xdot^2 + c(Gamma, Gamma' xdot) + F Gamma' xdot + g(Gamma)
  + Kp e + Kv edot`` (11) (plus the Coulomb friction, below), the first
  three dynamic terms from one RNEA call at
  ``(Gamma, Gamma' xdot, Gamma'' xdot^2)``, ``e = Gamma - q`` and
  ``edot = Gamma' xdot - qdot`` from the measured state. With inertia-weighted
  gains (:func:`trajscale.control.bandwidth_gains`) the feedback is
  ``H(Gamma) (Kp e + Kv edot)`` instead, the computed-torque form: the error
  then obeys ``eddot + Kv edot + Kp e = 0`` for every joint whatever its
  inertia (the joint's viscous friction adding ``H^-1 F`` of damping).

The torque limits then bound ``xddot`` to ``[U-, U+]`` (12)-(13), and the
joint velocity limits bound ``xdot`` to ``[0, xdot+]`` (14)-(15). Joint
acceleration limits, where the robot has them, narrow ``[U-, U+]`` the same
way: ``qddot = Gamma' xddot + Gamma'' xdot^2`` is affine in ``xddot``. A joint with
``b1_i = 0`` gives no acceleration bound, one with ``Gamma'_i = 0`` no
velocity bound ("= 0" meaning below ``1e-12`` of the largest component).

The same ``b1``, ``b2`` give the controller's torque (:mod:`trajscale.control`),
so estimator and controller share one RNEA/CRBA evaluation per period.

Armature (rotor inertia, ``robot.armature``) is in ``H`` and in the RNEA
(Pinocchio adds ``model.armature`` to the mass matrix's diagonal). Coulomb
friction (``robot.friction``, :mod:`trajscale.dynamics`) enters ``b2`` as a
torque ``f_i sign(.)`` opposing the motion, with two directions:

* the torque command's ``b2`` (:attr:`BoundsEstimator.b2`) takes the
  friction of the desired joint velocity, ``f_i sign(Gamma'_i xdot)``: zero
  at rest (a joint at rest needs no torque against friction, whose static
  part then holds it), ``f_i sign(Gamma'_i)`` once the path moves; the
  period that starts from rest (``xdot = 0``, ``xddot > 0``) adds it to the
  command already (:meth:`BoundsEstimator.start_friction`), so the torque
  steps by the friction as the motion starts, as the bounds and the third
  order's plan (which count it from rest) assume, not a period later on top
  of the plan's torque rate;
* the bounds take ``f_i sign(Gamma'_i)`` always, as if every joint moves
  along the path (``xdot >= 0``): at rest that reserves the torque the
  friction will take as soon as the filter starts, so the ``xddot`` chosen
  at ``xdot = 0`` stays within the limits the next period. With ``xdot > 0``
  the two are the same.

A component ``Gamma'_i`` (or ``Gamma'_i xdot``) below ``1e-12`` of the
largest counts as zero: no friction torque, as the bounds' "= 0".
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ._compiled import period as _period
from .dynamics import coulomb
from .filter import Bounds, _new_bounds
from .guard import VelocityGuard
from .path import Path
from .robot import Robot

__all__ = ["BoundsEstimator"]

_ZERO = 1e-12  # relative size below which b1_i or Gamma'_i counts as zero

# With trajscale._period built, the period's arithmetic is compiled: the
# estimator's terms (the arrays below) live in the kernel's slots.
_Base = object if _period is None else _period.EstimatorCore


class BoundsEstimator(_Base):
    """Per-period path bounds from the robot's dynamics (paper eqs. 9-15).

    Args:
        robot: The robot, with its torque and velocity limits.
        path: The joint-space path ``Gamma``.
        kp: Proportional gains ``Kp`` per joint [N/m or N m/rad].
        kv: Derivative gains ``Kv`` per joint [N s/m or N m s/rad].
        guard: Optional look-ahead :class:`~trajscale.guard.VelocityGuard`;
            ``xdot+`` is then also capped by its ``xdot_c`` evaluated one
            period ahead, at ``x + period * xdot``.
        period: Control period [s], needed with ``guard``.
        inertia_weighted: Weight the feedback by the inertia, ``H (Kp e +
            Kv edot)`` (``Kp`` [1/s^2], ``Kv`` [1/s]): ``True`` for every
            joint, or one flag per joint (joined robots; ``H`` is then
            block-diagonal per robot). ``False``: the paper's ``Kp e +
            Kv edot`` [N or N m].

    After :meth:`update`, these attributes hold the terms of the period
    (arrays of shape ``(n,)``, new ones at the next call):

    Attributes:
        q_path: ``Gamma(x)`` [joint units].
        dq_path: ``Gamma'(x)`` [joint units per path unit].
        ddq_path: ``Gamma''(x)`` [joint units per path unit^2].
        b1: ``H(Gamma) Gamma'`` [N or N m per path unit/s^2].
        b2: ``b2`` of (11) with the feedback terms [N or N m].
        b2_ff: ``b2`` without the feedback terms: the feed-forward part [N or N m].
        v_path: ``Gamma'(x) xdot``, the desired joint velocity [joint units/s].
        torque_joint: Index of the joint that sets ``U+`` (-1 if none).
        velocity_joint: Index of the joint that sets ``xdot+`` (-1 if none,
            or if the guard set it).
    """

    def __init__(
        self,
        robot: Robot,
        path: Path,
        kp,
        kv,
        *,
        guard: VelocityGuard | None = None,
        period: float = 0.0,
        inertia_weighted=False,
    ) -> None:
        if guard is not None and not period > 0.0:
            raise ValueError("a guard needs the control period (period > 0 s)")
        self.robot = robot
        self.path = path
        self.period = period
        n = robot.n
        self._model = robot.model
        self._data = robot.new_data()
        self.kp = _gains(kp, n)
        self.kv = _gains(kv, n)
        weighted = np.broadcast_to(np.asarray(inertia_weighted, dtype=bool), (n,))
        #: Per joint, whether its feedback is weighted by the inertia (``None``:
        #: none is, the paper's law; ``True``: every joint).
        self.weighted = (
            None if not weighted.any() else True if weighted.all() else weighted.copy()
        )
        self._tau_max = robot.torque_limit.astype(float)
        self._tau_min = -self._tau_max
        self._vel_max = robot.velocity_limit.astype(float)
        self._tau_max_l = self._tau_max.tolist()
        self._vel_max_l = self._vel_max.tolist()
        self._damping = robot.damping.astype(float)
        self._friction = np.asarray(robot.friction, dtype=float).copy()
        #: Whether any joint has Coulomb friction (none: the paper's terms).
        self._coulomb = bool(np.any(self._friction > 0.0))
        acc = robot.acceleration_limit
        #: Joints with an acceleration limit, and the limits [joint units/s^2].
        self._acc = [(i, float(acc[i])) for i in range(n) if np.isfinite(acc[i])]
        self.q_path = np.zeros(n)
        self.dq_path = np.zeros(n)
        self.ddq_path = np.zeros(n)
        self.b1 = np.zeros(n)
        self.b2 = np.zeros(n)
        self.b2_ff = np.zeros(n)
        self.v_path = np.zeros(n)
        self._at_rest = True  # of the terms: command()'s start from rest
        self.torque_joint = -1
        self.velocity_joint = -1
        self._actuator = self._tau_max  # command()'s saturation (saturate_at)
        self._compiled = _period is not None
        if self._compiled:
            mask = weighted if self.weighted is not None else ()
            self._setup(
                model=self._model, data=self._data, crba=pin.crba, rnea=pin.rnea,
                evaluate=path.evaluate, new_bounds=_new_bounds, kp=self.kp,
                kv=self.kv, damping=self._damping, friction=self._friction,
                tau_max=self._tau_max, vel_max=self._vel_max,
                acc_idx=[i for i, _ in self._acc],
                acc_lim=np.array([a for _, a in self._acc], dtype=float),
                weighting=(
                    0 if self.weighted is None else 1 if self.weighted is True else 2
                ),
                mask=mask, actuator=self._actuator,
            )  # fmt: skip
            # The compiled period, called as the reference's methods are.
            self.update = self._update_c
            self.terms = self._terms_c
            self.command = self._command_c
        self.guard = guard

    def _use_py(self) -> None:
        """Run the pure-Python arithmetic from here on (parity tests)."""
        if self._compiled:
            del self.update, self.terms, self.command
            self._compiled = False

    @property
    def guard(self) -> VelocityGuard | None:
        """The look-ahead guard capping ``xdot+``, or ``None``."""
        return self._guard

    @guard.setter
    def guard(self, guard: VelocityGuard | None) -> None:
        if guard is not None and not self.period > 0.0:
            raise ValueError("a guard needs the control period (period > 0 s)")
        self._guard = guard
        if self._compiled:
            if guard is None:
                self._set_guard(None)
            else:
                self._set_guard(
                    np.asarray(guard._s, dtype=float), guard._inv_dx,
                    guard.x_final, self.period,
                )  # fmt: skip

    def saturate_at(self, torque_limit) -> None:
        """Saturate :meth:`command` at the actuator's ``torque_limit`` [N or N m].

        By default :meth:`command` saturates at the torque limit the bounds
        use (the plan's, which a margin may lower).
        """
        self._actuator = np.asarray(torque_limit, dtype=float)
        if self._compiled:
            self._set_actuator(self._actuator)

    def update(
        self, x: float, x_dot: float, q: np.ndarray, q_dot: np.ndarray
    ) -> Bounds:
        """Evaluate (9)-(15) at the filter state and the measured robot state.

        Args:
            x: Path parameter of the current sample [path units].
            x_dot: Path velocity [path units/s].
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].

        Returns:
            The :class:`~trajscale.Bounds` of the period:
            ``[U-, U+]`` [path units/s^2] and ``[0, xdot+]`` [path units/s].
        """
        self.terms(x, x_dot, q, q_dot)
        acc_min, acc_max = self.path_acceleration_bounds(x_dot)
        vel_max = self.velocity_bound(self.dq_path)
        if self.guard is not None:
            v_c = self.guard(x + self.period * x_dot)
            if v_c < vel_max:
                vel_max = v_c
                self.velocity_joint = -1  # set by the guard, not by a joint
        return _new_bounds(acc_min, acc_max, 0.0, vel_max)

    def bounds_b2(self, x_dot: float) -> np.ndarray:
        """The ``b2`` the torque bounds use, of this period's terms [N or N m].

        :attr:`b2`, but with Coulomb friction at rest (``x_dot`` [path
        units/s] not positive) the friction of the path's direction
        ``f_i sign(Gamma'_i)`` in place of the desired velocity's (none):
        the bounds are those of the motion the period may start.
        """
        b2 = self.b2
        if self._coulomb and not x_dot > 0.0:
            f = self._friction
            b2 = b2 - coulomb(f, self.v_path) + coulomb(f, self.dq_path)
        return b2

    def path_acceleration_bounds(
        self, x_dot: float, extra: np.ndarray | None = None
    ) -> tuple[float, float]:
        """``(U-, U+)`` [path units/s^2] of this period's terms.

        The torque limits on :meth:`bounds_b2` (plus an ``extra`` torque
        [N or N m] the period will apply, such as a disturbance estimate),
        intersected with the joint acceleration limits.
        """
        b2 = self.bounds_b2(x_dot)
        if extra is not None:
            b2 = b2 + extra
        acc_min, acc_max = self.acceleration_bounds(self.b1, b2)
        if self._acc:
            lo, hi = self.joint_acceleration_bounds(self.dq_path, self.ddq_path, x_dot)
            acc_min, acc_max = max(acc_min, lo), min(acc_max, hi)
        return acc_min, acc_max

    def terms(self, x: float, x_dot: float, q: np.ndarray, q_dot: np.ndarray) -> None:
        """The computed-torque terms (9)-(11) of the period, no bounds.

        Sets :attr:`q_path`, :attr:`dq_path`, :attr:`ddq_path`, :attr:`b1`,
        :attr:`b2_ff` and :attr:`b2` (arguments as :meth:`update`): what the
        torque needs when another scaler (the third order) makes the bounds.
        """
        g, dg, ddg = self.path.evaluate(x)
        self.q_path, self.dq_path, self.ddq_path = g, dg, ddg
        self.v_path = v_path = dg * x_dot
        self._at_rest = not x_dot > 0.0  # command()'s start from rest
        model, data = self._model, self._data
        h = pin.crba(model, data, g)
        b1 = h @ dg
        b2_ff = pin.rnea(model, data, g, v_path, ddg * (x_dot * x_dot))
        b2_ff = b2_ff + self._damping * v_path
        if self._coulomb:
            b2_ff = b2_ff + coulomb(self._friction, v_path)
        if self.weighted is None:  # the paper's (11), bit for bit
            b2 = b2_ff + self.kp * (g - q) + self.kv * (v_path - q_dot)
        else:
            b2 = b2_ff + self.feedback(h, g - q, v_path - q_dot)
        self.b1, self.b2_ff, self.b2 = b1, b2_ff, b2
        self._h = h

    @property
    def h(self) -> np.ndarray:
        """``H(Gamma(x))`` of the period's terms, the joint-space inertia."""
        return self._h_c if self._compiled else self._h

    def command(self, x_ddot: float):
        """The period's torque from its terms, as the online object applies it.

        Args:
            x_ddot: Path acceleration over the period [path units/s^2].

        Returns:
            ``(tau_cmd, tau, saturated, correction, model_torque)``: the
            computed torque ``b1 xddot + b2`` [N or N m], it saturated at the
            actuator's limit (:meth:`saturate_at`), whether any joint was
            beyond that limit, the feedback ``b2 - b2_ff`` and ``tau_cmd``
            less it.

        With Coulomb friction, a period that starts from rest (the terms'
        ``x_dot`` not positive) with ``x_ddot > 0`` adds the friction of the
        path's direction ``f_i sign(Gamma'_i)`` (:meth:`bounds_b2`'s, which
        the bounds and the third order's plan already count from rest): the
        feed-forward steps by it as the motion starts, not a period later
        inside the plan's torque-rate budget (:meth:`start_friction`).

        Raises:
            FloatingPointError: A torque is not finite.
        """
        tau_cmd = self.b1 * x_ddot + self.b2
        start = self.start_friction(x_ddot)
        if start is not None:
            tau_cmd = tau_cmd + start
        torques = tau_cmd.tolist()  # Python floats: cheaper than NumPy here
        if not all(map(math.isfinite, torques)):
            raise FloatingPointError("non-finite torque")
        limit = self._actuator
        tau = np.minimum(np.maximum(tau_cmd, -limit), limit)
        saturated = any(
            abs(a) > m for a, m in zip(torques, limit.tolist(), strict=True)
        )
        correction = self.b2 - self.b2_ff
        return tau_cmd, tau, saturated, correction, tau_cmd - correction

    def start_friction(self, x_ddot: float) -> np.ndarray | None:
        """The friction :meth:`command` adds as the motion starts [N or N m].

        ``f_i sign(Gamma'_i)`` when the robot has Coulomb friction, the
        period's terms are at rest (their ``x_dot`` not positive) and
        ``x_ddot`` [path units/s^2] is positive; else ``None``. Part of the
        period's feed-forward (:attr:`trajscale.Command.tau_ff`).
        """
        if self._coulomb and self._at_rest and x_ddot > 0.0:
            return coulomb(self._friction, self.dq_path)
        return None

    def feedback(self, h: np.ndarray, e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
        """The feedback torque [N or N m]: ``Kp e + Kv edot``, or weighted.

        Weighted (computed-torque form): ``H (Kp e + Kv edot)``.

        Args:
            h: Joint-space inertia ``H`` at the desired posture.
            e: Position error ``q_d - q`` [m or rad].
            e_dot: Velocity error ``qdot_d - qdot`` [m/s or rad/s].
        """
        fb = self.kp * e + self.kv * e_dot
        if self.weighted is None:
            return fb
        if self.weighted is True:
            return h @ fb
        return np.where(self.weighted, h @ fb, fb)

    def acceleration_bounds(
        self, b1: np.ndarray, b2: np.ndarray
    ) -> tuple[float, float]:
        """``(U-, U+)`` of (12)-(13) [path units/s^2] from ``b1``, ``b2``.

        Written over Python floats: for the few joints of an arm this is
        several times cheaper than the equivalent NumPy expressions.
        """
        b1l = b1.tolist()
        b2l = b2.tolist()
        tiny = _ZERO * max(map(abs, b1l))
        acc_min, acc_max = -math.inf, math.inf
        joint = -1
        for i, (a, b) in enumerate(zip(b1l, b2l, strict=True)):
            if -tiny <= a <= tiny:
                continue  # no bound from this joint
            hi = (self._tau_max_l[i] - b) / a
            lo = (-self._tau_max_l[i] - b) / a
            if a < 0.0:
                hi, lo = lo, hi
            if hi < acc_max:
                acc_max, joint = hi, i
            if lo > acc_min:
                acc_min = lo
        self.torque_joint = joint
        return acc_min, acc_max

    def joint_acceleration_bounds(
        self, dq_path: np.ndarray, ddq_path: np.ndarray, x_dot: float
    ) -> tuple[float, float]:
        """``[U-, U+]`` [path units/s^2] from the joint acceleration limits.

        ``|Gamma'_i xddot + Gamma''_i xdot^2| <= qddot_max_i`` for the
        joints that have a limit; a joint with ``Gamma'_i = 0`` bounds
        nothing (or empties the interval if ``Gamma''_i xdot^2`` alone is
        beyond its limit).
        """
        d1, d2 = dq_path.tolist(), ddq_path.tolist()
        s = x_dot * x_dot
        tiny = _ZERO * max(map(abs, d1))
        lo, hi = -math.inf, math.inf
        for i, limit in self._acc:
            a, drift = d1[i], d2[i] * s
            if -tiny <= a <= tiny:
                if abs(drift) > limit:
                    return math.inf, -math.inf
                continue
            u1, u2 = (-limit - drift) / a, (limit - drift) / a
            if a < 0.0:
                u1, u2 = u2, u1
            lo, hi = max(lo, u1), min(hi, u2)
        return lo, hi

    def velocity_bound(self, dq_path: np.ndarray) -> float:
        """``xdot+`` of (14)-(15) [path units/s] from ``Gamma'``."""
        dl = dq_path.tolist()
        tiny = _ZERO * max(map(abs, dl))
        vel_max = math.inf
        joint = -1
        for i, d in enumerate(dl):
            if -tiny <= d <= tiny:
                continue
            rho = self._vel_max_l[i] / (d if d > 0.0 else -d)
            if rho < vel_max:
                vel_max, joint = rho, i
        self.velocity_joint = joint
        return vel_max


def _gains(value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"expected {n} gains, got {value!r}")
    return arr
