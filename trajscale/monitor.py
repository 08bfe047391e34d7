"""What the online object may trust: measurements, position limits, the model.

:class:`~trajscale.online.OnlineScaler` runs these once per control period:

* :class:`MeasurementScreen` (:mod:`trajscale.screen`, re-exported here)
  decides which of the measured joint positions and velocities can be used.
* :class:`PeriodClock` places the caller's time ``t`` among the periods: the
  first ``t`` (or a given ``t0``) is the origin, so an absolute clock works;
  a ``t`` behind the count (a clock that slipped, two calls in a period)
  moves the origin to it.
* :class:`LimitMonitor` tells when a joint comes near its position limit,
  farther out than the path goes.
* :class:`TorqueResidual` is the torque the model misses, low-passed: the
  feedback torque the loop keeps needing (plus what an observer feeds
  forward). A persistent one above its tolerance is a model mismatch.
* :class:`MomentumObserver` is the generalised-momentum observer (De Luca
  and Mattone), an estimate of the joint torque acting on the arm beyond
  the commanded one, within its bandwidth; the online object can feed it
  forward to compensate a payload or a mass error.

Units: joint positions [m or rad], velocities [m/s or rad/s], torques
[N or N m], times [s].
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ._compiled import period as _period
from .dynamics import coulomb
from .path import Path
from .robot import Robot
from .screen import (  # re-exported: the screen is the first thing monitored
    MeasurementScreen,
    NoiseReading,
    NoiseScale,
    PyMeasurementScreen,
)

__all__ = [
    "LimitMonitor",
    "MeasurementScreen",
    "MomentumObserver",
    "NoiseReading",
    "NoiseScale",
    "PeriodClock",
    "PyMeasurementScreen",
    "PyTorqueResidual",
    "TorqueResidual",
    "all_within",
]

_isfinite = math.isfinite


def all_within(a, b, tol) -> bool:
    """Whether ``|a_i - b_i| <= tol_i`` for every joint (``|a_i|``, ``b`` None).

    NaN is not within. Compiled where ``trajscale._period`` is built.
    """
    if _period is not None:
        return _period.all_within(a, b, tol)
    d = np.abs(np.asarray(a, dtype=float) - (0.0 if b is None else b))
    return bool(np.all(d <= tol))


class PeriodClock:
    """The caller's clock against the period count.

    Args:
        period: Control period [s].
        t0: Time of period 0 on the caller's clock [s]; ``None``: the first
            time given is the period it is given for.
    """

    def __init__(self, period: float, t0: float | None = None) -> None:
        self.period = float(period)
        self.t0 = None if t0 is None else float(t0)

    def period_of(self, t, k: int) -> int | None:
        """The period ``t`` [s] falls in, given that ``k`` is due.

        ``None`` if ``t`` is not a finite number. A ``t`` before period ``k``
        moves the origin so that it is ``k`` (and returns ``None``): the
        period count is the scaler's, the caller's clock follows it.
        """
        try:
            t = float(t)
        except (TypeError, ValueError):
            return None
        if not _isfinite(t):
            return None
        T = self.period
        if self.t0 is None:
            self.t0 = t - k * T
        k_t = round((t - self.t0) / T)
        if k_t < k:
            self.t0 = t - k * T
            return None
        return k_t


class LimitMonitor:
    """Position-limit proximity: a joint beyond its trip level, moving out.

    The trip level of a joint lies ``margin`` inside its limit, or halfway
    between the limit and the path's own extreme where the path comes
    closer than ``2 margin``: a robot that follows its path never trips.

    Args:
        robot: The robot and its position limits.
        path: The path, sampled to find its range per joint.
        margin: Distance from the limit [m or rad].
    """

    def __init__(self, robot: Robot, path: Path, margin: float = 0.05) -> None:
        q = path.positions(np.linspace(0.0, path.x_final, 501))
        lo, hi = robot.position_lower, robot.position_upper
        with np.errstate(invalid="ignore"):  # infinite limits stay infinite
            self.low = np.minimum(lo + margin, 0.5 * (lo + q.min(axis=0)))
            self.high = np.maximum(hi - margin, 0.5 * (hi + q.max(axis=0)))
        self._low, self._high = self.low.tolist(), self.high.tolist()

    def tripped(self, q: np.ndarray, q_dot: np.ndarray) -> int:
        """The first joint beyond its trip level and not moving back, or -1.

        Args:
            q: Joint positions [m or rad], as measured: with heavy noise it
                trips early, which is what such noise calls for (a loop that
                saturates on noise drifts; see the README).
            q_dot: Joint velocities [m/s or rad/s].
        """
        if _period is not None:  # compiled, the same test
            return _period.limit_tripped(q, q_dot, self.low, self.high)
        return self._py_tripped(q, q_dot)

    def _py_tripped(self, q: np.ndarray, q_dot: np.ndarray) -> int:
        for i, (x, v, lo, hi) in enumerate(
            zip(q.tolist(), q_dot.tolist(), self._low, self._high, strict=True)
        ):
            if (x < lo and v <= 0.0) or (x > hi and v >= 0.0):
                return i
        return -1


class PyTorqueResidual:
    """The torque the model misses, low-passed, and whether it persists.

    The readable reference; :class:`TorqueResidual` is the same compiled
    where ``trajscale._period`` is built, bit for bit.

    Fed each period with the correction the loop applied on top of the
    model's feed-forward (the feedback ``Kp e + Kv edot`` plus any
    compensation fed forward) and with that feed-forward. Both low-passed
    over ``time_constant``, the correction is a model mismatch when, for
    three ``time_constant`` in a row, it exceeds ``tolerance`` of the model's
    own torque plus ``floor`` of the torque limit, and five times its own
    noise (the low-passed measurement noise, estimated from the input's
    second differences, which a smooth change hardly has). A transient (a
    start off the path, a push) is not.

    Args:
        torque_limit: Torque limits per joint [N or N m].
        period: Control period [s].
        time_constant: Low-pass time constant [s].
        tolerance: Fraction of the model's torque (a plant 30 % heavier
            needs 0.3 of it).
        floor: Fraction of the torque limit, below which nothing counts.

    Attributes:
        value: The low-passed correction per joint [N or N m].
        level: ``max_i |value_i| / torque_limit_i`` of the last period.
    """

    def __init__(
        self,
        torque_limit,
        period: float,
        time_constant: float = 0.1,
        tolerance: float = 0.1,
        floor: float = 0.01,
    ) -> None:
        self._limit = np.asarray(torque_limit, dtype=float).tolist()
        self._alpha, self._persist, self._noise_gain = _residual_constants(
            period, time_constant
        )
        self._above = 0  # periods in a row above the tolerance
        self.tolerance = float(tolerance)
        self._floor_limit = [(floor * m, m) for m in self._limit]
        n = len(self._limit)
        self.value = [0.0] * n
        self._model = [0.0] * n  # low-passed |feed-forward|
        self._last: list | None = None
        self._before: list | None = None
        self._noise = NoiseScale([1e-3 * m for m in self._limit])
        self.level = 0.0

    def reset(self) -> None:
        """Forget the residual (after a stop, a gap, a torque off)."""
        n = len(self._limit)
        self.value = [0.0] * n
        self._model = [0.0] * n
        self._last = self._before = None
        self._above = 0

    def update(self, correction, model_torque) -> bool:
        """Add one period; whether the residual is a mismatch.

        Args:
            correction: What the loop added to the model [N or N m].
            model_torque: The model's feed-forward torque [N or N m].
        """
        c = correction.tolist()
        last, before = self._last, self._before
        self._last, self._before = c, last
        if before is not None:  # second differences: noise, no trend
            self._noise.update(
                [x - 2.0 * y + z for x, y, z in zip(c, last, before, strict=True)]
            )
        a, g, tol = self._alpha, self._noise_gain, self.tolerance
        value, model = [], []
        level = 0.0
        above = False
        for v, x, ff, f, s, m in zip(
            self.value, c, self._model, model_torque.tolist(), self._noise.mean,
            self._floor_limit, strict=True,
        ):  # fmt: skip
            v += a * (x - v)
            ff += a * (abs(f) - ff)
            value.append(v)
            model.append(ff)
            r = abs(v)
            if r > level * m[1]:
                level = r / m[1]
            if r > tol * ff + m[0] and r > g * s:
                above = True
        self.value, self._model, self.level = value, model, level
        self._above = self._above + 1 if above else 0
        return self._above >= self._persist

    @property
    def persists(self) -> bool:
        """Whether the residual has been above its tolerance long enough."""
        return self._above >= self._persist


def _residual_constants(period: float, time_constant: float):
    """The low-pass gain, the periods that make "persistent", the noise gain."""
    alpha = min(1.0, period / time_constant)
    persist = max(1, round(3.0 * time_constant / period))
    # 5 sigma of the low-passed noise; sigma ~ mean|second diff| / 1.96.
    return alpha, persist, 5.0 / 1.96 * math.sqrt(alpha / 2.0)


if _period is not None:

    class TorqueResidual(_period.ResidualCore):  # noqa: D101 (the reference's)
        __doc__ = PyTorqueResidual.__doc__

        def __init__(
            self,
            torque_limit,
            period: float,
            time_constant: float = 0.1,
            tolerance: float = 0.1,
            floor: float = 0.01,
        ) -> None:
            alpha, persist, gain = _residual_constants(period, time_constant)
            self._setup(
                limit=np.asarray(torque_limit, dtype=float), alpha=alpha,
                persist=persist, noise_gain=gain, tolerance=float(tolerance),
                floor=float(floor),
            )  # fmt: skip

else:
    TorqueResidual = PyTorqueResidual  # type: ignore[misc]


class MomentumObserver:
    """Generalised-momentum observer: the joint torque the model misses.

    With ``p = H(q) qdot`` and the model's ``dp/dt = tau + C(q, qdot)^T qdot
    - g(q) - F qdot - f sign(qdot)`` (``f`` the Coulomb friction, of the
    measured velocity's sign, :func:`trajscale.dynamics.coulomb`), the
    residual ``r = K (p - p0 - int(tau + C^T qdot - g - F qdot - f sign(qdot)
    + r) dt)`` follows the unmodelled joint torque (a payload, a
    mass error, friction) as a first-order lag of bandwidth ``K``, without
    the joint accelerations. Discretised with the period, rectangle rule on
    the previous period's state and applied torque.

    Args:
        robot: The model the scaler uses.
        period: Control period [s].
        bandwidth: ``K`` [1/s]; below ``1 / period``. Its output carries the
            velocity noise times ``K H``: high bandwidths need clean
            velocity readings.

    Attributes:
        estimate: The residual ``r`` per joint [N or N m]: the torque acting
            on the arm beyond the commanded one (negative of what the model
            is short of).
    """

    def __init__(self, robot: Robot, period: float, bandwidth: float) -> None:
        if not 0.0 < bandwidth * period < 1.0:
            raise ValueError(
                f"observer bandwidth {bandwidth!r} 1/s: expected > 0 and "
                f"below 1 / period = {1.0 / period:g} 1/s"
            )
        self._model = robot.model
        self._data = robot.new_data()
        self._damping = robot.damping.astype(float)
        friction = np.asarray(robot.friction, dtype=float)
        self._friction = friction.copy() if np.any(friction > 0.0) else None
        self.period = float(period)
        self.bandwidth = float(bandwidth)
        self.estimate = np.zeros(robot.n)
        self._p0: np.ndarray | None = None
        self._integral = np.zeros(robot.n)
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Start again from the next reading (after a gap, a torque off)."""
        self._p0 = None
        self._prev = None
        self.estimate = np.zeros_like(self.estimate)

    def update(self, q: np.ndarray, q_dot: np.ndarray, tau_applied) -> np.ndarray:
        """The residual at ``(q, q_dot)``, given the torque of the last period.

        Args:
            q: Joint positions of this period [m or rad].
            q_dot: Joint velocities [m/s or rad/s].
            tau_applied: Torque applied over the previous period [N or N m].
        """
        model, data = self._model, self._data
        p = pin.crba(model, data, q) @ q_dot
        prev = self._prev
        if self._p0 is None or prev is None:
            self._p0 = p
            self._integral = np.zeros_like(p)
        else:
            qp, vp = prev
            c = pin.computeCoriolisMatrix(model, data, qp, vp)
            g = pin.computeGeneralizedGravity(model, data, qp)
            beta = c.T @ vp - g - self._damping * vp
            if self._friction is not None:
                beta = beta - coulomb(self._friction, vp)
            self._integral = self._integral + self.period * (
                np.asarray(tau_applied, dtype=float) + beta + self.estimate
            )
            self.estimate = self.bandwidth * (p - self._p0 - self._integral)
        self._prev = (q.copy(), q_dot.copy())
        return self.estimate
