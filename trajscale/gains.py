"""Default feedback gains: chosen from the model along the path.

When a config gives no gains (no ``kp``/``kv``, no ``bandwidth``/``damping``),
:func:`default_gains` picks the inertia-weighted form with one bandwidth per
joint, ``H(q_d) (Kp e + Kv edot)`` with ``Kp_i = omega_i^2`` [1/s^2] and
``Kv_i = 2 zeta omega_i`` [1/s]:

1. Every joint starts at the base bandwidth ``omega = BANDWIDTH_PERIODS /
   period`` (150 rad/s at 1 kHz; ``BANDWIDTH_PERIODS_RATE_LIMITED``, 60
   rad/s, for a robot with a torque-rate limit), damping ratio
   :data:`DAMPING` (3, as the former default: the velocity term absorbs
   the torque held over each period and the velocity step of an exact
   stop): ``Kp = 22500`` 1/s^2, 9 times the former default's
   (``bandwidth: 50``), ``Kv = 900`` 1/s.
2. A joint whose static error against 1 % of the torque limits (the
   disturbance of :func:`~trajscale.control.feedback_problem`),
   ``|(H Kp)^-1| d``, would exceed the tolerance over
   :data:`STIFFNESS_MARGIN` anywhere along the path gets a higher
   ``omega_i`` so that it does not (light wrist joints: ``H omega^2`` is
   their stiffness in N m/rad), keeping the base ``Kv`` (at least
   critically damped): ``Kv T`` is what the sampled loop's stability and
   the velocity noise are about.
3. With a torque-rate limit and a measurement noise given (amplitudes
   ``sigma_q`` [rad] and ``sigma_v`` [rad/s]; a config's
   ``simulation.noise``), the bandwidths
   are scaled down together, not below what the check needs, until the
   torque the noise makes through the feedback, at most ``|H| (Kp sigma_q
   + Kv sigma_v)`` anywhere along the path, is at most :data:`NOISE_SHARE`
   of each joint's torque limit. The torque-rate stage clips the noise's
   torque steps, and a loop riding that clip every period is a limit
   cycle (panda_franka's noise at 150 rad/s diverged). Without a rate
   limit the state estimate (:mod:`trajscale.estimates`) filters the
   noise, and stiffness is what holds the path against an inertia the
   model lacks (panda_line's wrist with a 0.1 kg m^2 armature, 16 times
   its model's: 6.6e-3 rad at 150 rad/s in MuJoCo, 5.8e-2 rad at the 58
   rad/s its noise would cap it to).
4. All gains are scaled down together (``Kp`` by ``s^2``, ``Kv`` by ``s``)
   until the loop sampled at the period (the feedback held over each
   period) is stable at every sampled posture for a true inertia from
   :data:`INERTIA_RANGE` ``[0]`` to ``[1]`` times the model's: the whole arm
   lighter or heavier, and each joint alone heavier (a rotor inertia ``(f -
   1) H_ii`` the model does not have). Where that leaves a joint too weak,
   the build-time check refuses the config and names the period.

Why not joint-space torque gains: fixed ``Kp``, ``Kv`` [N m/rad, N m s/rad]
must suit the lightest posture of each joint (the sampled loop's stability
bounds ``Kv T / m`` for every mode), so that at heavier postures its loop is
slower. Measured on a seeded random spline ten times too fast (path error
[rad]), joint-space gains at up to 300 rad/s on each joint's least apparent
inertia ``1 / (H^-1)_ii`` / these defaults / ``bandwidth: 50``: Panda 2.6e-4
/ 1.9e-5 / 1.4e-4, xArm 7 1.0e-3 / 1.1e-3 / 2.1e-3 (refused), Z1 9.2e-4 /
7.4e-4 / 1.2e-3 (refused), UR10 4.9e-5 / 4.5e-5 / 5.4e-5 (refused), double
pendulum 4.5e-3 / 1.4e-3 / 4.2e-3 (refused). The weighting follows the
inertia at each posture; the per-joint bandwidths keep the light wrists
stiff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .control import DEFAULT_TOLERANCE, DISTURBANCE, SAMPLES, _hold
from .exceptions import ConfigError
from .robot import Robot

__all__ = [
    "BANDWIDTH_PERIODS",
    "BANDWIDTH_PERIODS_RATE_LIMITED",
    "DAMPING",
    "INERTIA_RANGE",
    "NOISE_SHARE",
    "STIFFNESS_MARGIN",
    "DefaultGains",
    "default_gains",
]

#: Base closed-loop bandwidth times the control period: 150 rad/s at 1 kHz.
BANDWIDTH_PERIODS = 0.15
#: The same for a robot with a torque-rate limit: 60 rad/s at 1 kHz. The
#: torque sent moves at most the rate a period, and stiffer feedback of the
#: sensor noise rides that clip into a limit cycle (panda_real, its noise
#: and the torque-rate stage: diverged at 150 rad/s, 2.6e-2 rad at 60).
BANDWIDTH_PERIODS_RATE_LIMITED = 0.06
#: Damping ratio of the base bandwidth.
DAMPING = 3.0
#: The static error is at most the tolerance over this.
STIFFNESS_MARGIN = 2.0
#: True inertia, relative to the model's, for which the sampled loop must
#: be stable: half (a gain margin of 2) to ten times.
INERTIA_RANGE = (0.5, 10.0)
#: Largest share of a joint's torque limit the feedback of the measurement
#: noise may take, as bounded in step 3 (``bandwidth: 50`` takes 0.24 on
#: panda_franka's noise, 0.39 on panda_spline's).
NOISE_SHARE = 0.3
#: Largest spectral radius of the sampled loop accepted.
_RHO = 1.0 - 1e-9


@dataclass(frozen=True)
class DefaultGains:
    """Gains :func:`default_gains` chose, and what they give.

    Attributes:
        kp: ``omega_i^2`` per joint [1/s^2], weighted by the inertia.
        kv: ``2 zeta omega_i`` per joint [1/s], weighted by the inertia.
        bandwidth: Each joint's natural frequency ``omega_i`` [rad/s].
        static_error: Each joint's largest static error along the path
            against 1 % of the torque limits, ``|(H Kp)^-1| d`` [m or rad].
        scale: Factor the sampled loop's stability imposed on the bandwidths
            (1: none).
        spectral_radius: Largest spectral radius of the sampled loop over
            the postures and the true inertias checked (below 1: stable).
    """

    kp: tuple[float, ...]
    kv: tuple[float, ...]
    bandwidth: np.ndarray
    static_error: np.ndarray
    scale: float
    spectral_radius: float

    @property
    def gains(self) -> dict:
        """``kp``, ``kv`` and ``inertia_weighted=True``, as keyword arguments.

        As :func:`~trajscale.simulate` and :class:`~trajscale.OnlineScaler`
        take them.
        """
        return {"kp": self.kp, "kv": self.kv, "inertia_weighted": True}


def default_gains(
    robot: Robot,
    path,
    period: float,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    noise=None,
    samples: int = SAMPLES,
) -> DefaultGains:
    """Inertia-weighted gains for ``robot`` along ``path`` at ``period``.

    See the module's description for the rule.

    Args:
        robot: The robot (inertia with its armature, viscous friction,
            torque limits).
        path: The path (postures sampled on ``[0, x_final]``).
        period: Control period [s].
        tolerance: The static path error the gains must hold against 1 % of
            the torque limits, as for
            :func:`~trajscale.control.feedback_problem` [m or rad].
        noise: The measurement noise (a
            :class:`~trajscale.plant.MeasurementNoise`, or anything with
            amplitudes ``q`` [m or rad] and ``q_dot`` [m/s or rad/s]), or
            ``None``: no noise cap.
        samples: Postures sampled along the path.

    Raises:
        ConfigError: The mass matrix is singular at every posture sampled.
    """
    data = robot.new_data()
    disturbance = DISTURBANCE * robot.torque_limit
    inertias, compliance = [], np.zeros(robot.n)  # |H^-1| d, worst along the path
    spread = np.zeros(robot.n)  # |H| row sums / torque limit, worst along it
    for x in np.linspace(0.0, path.x_final, samples):
        h = pin.crba(robot.model, data, path.evaluate(float(x))[0])
        h = np.triu(h) + np.triu(h, 1).T
        try:
            h_inv = np.linalg.inv(h)
        except np.linalg.LinAlgError:  # a singular posture: skipped
            continue
        inertias.append(h)
        compliance = np.maximum(compliance, np.abs(h_inv) @ disturbance)
        spread = np.maximum(spread, np.abs(h).sum(axis=1) / robot.torque_limit)
    if not inertias:
        raise ConfigError(
            "the mass matrix is singular at every posture sampled along the path",
            key="controller",
            hint="give the gains (kp and kv)",
        )
    stiff = np.sqrt(STIFFNESS_MARGIN * compliance / tolerance)
    floor = stiff / math.sqrt(STIFFNESS_MARGIN)  # what the check needs
    rate_limited = bool(np.any(np.isfinite(robot.torque_rate_limit)))
    base = BANDWIDTH_PERIODS_RATE_LIMITED if rate_limited else BANDWIDTH_PERIODS
    base = base / period

    def bandwidths(s: float) -> tuple[float, np.ndarray]:
        # The base bandwidth scaled by s, each joint at least its stiffness.
        return s * base, np.maximum(s * np.maximum(base, stiff), floor)

    s_noise = 1.0
    if rate_limited and noise is not None and (noise.q > 0.0 or noise.q_dot > 0.0):
        # The noise's torque share, largest over the joints (a bound: every
        # joint's noise at its amplitude, of the worst signs).
        def share(s: float) -> float:
            kp, kv = _gains(*bandwidths(s))
            return float(np.max(spread * (kp * noise.q + kv * noise.q_dot)))

        if share(1.0) > NOISE_SHARE:
            s_noise = _largest(lambda s: share(s) <= NOISE_SHARE)
    base, omega = bandwidths(s_noise)
    holds = [(h, _holds(h, robot.damping, period)) for h in inertias]

    def radius(s: float) -> float:
        kp, kv = _gains(s * base, s * omega)
        return max(
            float(np.max(np.abs(np.linalg.eigvals(phi - gamma @ gains))))
            for h, variants in holds
            for gains in (np.hstack([h * kp, h * kv]),)
            for phi, gamma in variants
        )

    scale, rho = 1.0, radius(1.0)
    if rho > _RHO:  # below the stiffness floor too, if need be
        scale = _largest(lambda s: radius(s) <= _RHO, iterations=20)
        rho = radius(scale) if scale > 0.0 else 1.0
    kp, kv = _gains(scale * base, scale * omega)
    return DefaultGains(
        kp=tuple(kp.tolist()),
        kv=tuple(kv.tolist()),
        bandwidth=scale * omega,
        static_error=compliance / kp if scale > 0.0 else np.full(robot.n, np.inf),
        scale=scale,
        spectral_radius=rho,
    )


def _gains(base: float, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Kp = omega^2``, ``Kv = 2 max(zeta base, omega)``.

    A joint raised above the base bandwidth for its stiffness keeps the base
    velocity gain (less damped, at least critically): ``Kv T`` is what the
    sampled loop's stability and the velocity noise are about.
    """
    return omega * omega, 2.0 * np.maximum(DAMPING * base, omega)


def _largest(ok, iterations: int = 30) -> float:
    """The largest ``s`` in ``[0, 1]`` with ``ok(s)`` (``ok`` monotone)."""
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _holds(h: np.ndarray, damping: np.ndarray, period: float):
    """``(phi, gamma)`` of the held loop for each true inertia checked.

    The whole arm at each end of :data:`INERTIA_RANGE`, and each joint
    alone at its top (a rotor inertia on it that the model lacks).
    """
    light, heavy = INERTIA_RANGE
    trues = [h, light * h, heavy * h]
    for j in range(h.shape[0]):
        extra = np.zeros_like(h)
        extra[j, j] = (heavy - 1.0) * h[j, j]
        trues.append(h + extra)
    return [_hold(np.linalg.inv(t), damping, period) for t in trues]
