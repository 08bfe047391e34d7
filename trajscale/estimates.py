"""What the feedback uses instead of the raw readings, and the torque the model misses.

:class:`~trajscale.online.OnlineScaler` runs these once per tracking period,
between the screen (:mod:`trajscale.screen`) and the bounds:

* :class:`StateEstimate` filters the joint positions and velocities the
  feedback sees. It predicts each period from the acceleration the torque
  sent should have caused (the model's, with the disturbance estimate) and
  corrects with the readings, with steady-state Kalman gains set from the
  noise levels the screen measures: noiseless readings pass as they are,
  noisy ones are smoothed, and the prediction carries the motion so the
  smoothing adds no lag to it.
* :class:`DisturbanceEstimate` is the torque the model misses (armature,
  friction, a payload, a mass error), observed on the tracking error's
  momentum ``H(q_d) edot`` with the torque correction the loop sent: a
  first-order lag of bandwidth ``K`` [1/s] of the true torque, with no
  acceleration reading and no dynamics at the measured state. Fed forward,
  the closed loop of each joint becomes the feedback's own times ``(s +
  K)``: any inertia above the model's keeps it stable.

Units: joint positions [m or rad], velocities [m/s or rad/s], torques
[N or N m], times [s].
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import period as _period
from .screen import NoiseScale

__all__ = ["LoopEstimates", "PyLoopEstimates", "kalman_gain"]

#: A velocity reading's standard deviation per unit of the mean ``|d2|`` of
#: its second differences (``sqrt(6)`` sigma, mean ``|.|`` 0.80 of that).
SIGMA_PER_D2 = 0.51

#: Unpredicted joint acceleration [m/s^2 or rad/s^2] the state estimate
#: assumes by default: it follows an arm whose inertia is many times the
#: model's (panda_line's wrist with a 0.1 kg m^2 armature, 16 times).
ACCELERATION_NOISE = 5.0
#: The same with a torque-rate limit: the feedback's noise must stay within
#: the rate the command stage lets through, so the estimate trusts its
#: prediction more (panda_franka's noise: the stage acted in 514 of 1500
#: periods, at rest at the end, against 1493 and a jitter of 2.7 % of the
#: velocity limits at the default).
ACCELERATION_NOISE_RATE_LIMITED = 0.5

#: The standard deviation of a reading per unit of the screen's noise scale
#: (``NoiseScale.mean`` of a difference of two readings: 1.128 sigma for
#: Gaussian noise, 1.155 sigma for uniform).
SIGMA_PER_SCALE = 0.88


def _check_bandwidth(bandwidth: float, period: float) -> None:
    """The disturbance bandwidth [1/s] in ``[0, 1 / period)``, or ValueError."""
    if not 0.0 <= bandwidth * period < 1.0:
        raise ValueError(
            f"disturbance bandwidth {bandwidth!r} 1/s: expected >= 0 and "
            f"below 1 / period = {1.0 / period:g} 1/s"
        )


def kalman_gain(process: float, noise: float) -> float:
    """Steady-state gain of a scalar random walk read with noise.

    Args:
        process: Standard deviation of the state's unpredicted change over
            one period.
        noise: Standard deviation of one reading.

    Returns:
        The correction gain in ``(0, 1]`` (1 without noise).
    """
    if not noise > 0.0:
        return 1.0
    r = process / noise
    lam = r * r
    return min(1.0, 0.5 * (math.sqrt(lam * lam + 4.0 * lam) - lam))


class PyLoopEstimates:
    """The feedback's state estimate and the disturbance estimate, one period.

    The readable reference; :class:`LoopEstimates` is the same compiled
    where ``trajscale._period`` is built, bit for bit. Written over Python
    floats in the order the kernel computes.

    **State estimate** (``state``): per joint, the velocity predicted from
    the last estimate and the acceleration the last torque sent should have
    caused, corrected by ``alpha`` times the reading's difference; the
    position predicted from the last estimate and the mean of the two
    velocities, corrected by ``beta``. The gains are :func:`kalman_gain` of
    an unpredicted acceleration ``acceleration_noise`` against the velocity
    noise (measured here, on the readings' second differences: the
    motion's share is ``T^2`` times the jerk), and of the velocity
    estimate's error against the screen's position noise; set each of the
    first ``refresh`` periods, then every ``refresh`` periods. Without noise
    the gains are 1 and the readings pass as they are.

    **Disturbance estimate** (``bandwidth`` ``K`` > 0): with ``e = q_d - q``
    and the model exact but for an unknown torque ``w`` acting on the arm,
    the computed torque ``tau = tau_ff(q_d) + c`` gives ``H(q_d) e_ddot =
    -(c + w)`` (the desired and the measured state's Coriolis, gravity and
    inertia taken equal, to first order in ``e``). The observer ``w_hat =
    K (-(H edot - p_0) - int (c + w_hat) dt)`` then follows ``w`` as
    ``dw_hat/dt = K (w - w_hat)``, and ``-w_hat`` is fed forward: each
    joint's closed loop is the feedback's times ``(s + K)``, stable with any
    inertia above the model's. Rectangle rule on the previous period's
    correction (:class:`~trajscale.monitor.MomentumObserver`'s scheme). A
    joint at ``v_hold`` (plus three times its velocity estimate's noise
    beyond ``1e-3 v_hold``) pushed outwards holds its estimate: a plant
    that clips the velocity does not accelerate as its torque asks, which
    is no torque the model misses.

    Args:
        n: Joints.
        period: Control period [s].
        bandwidth: ``K`` [1/s] in ``[0, 1 / period)`` (0: no disturbance
            estimate).
        state: Run the state estimate (else the readings pass as they are).
        v_hold: Velocity per joint [m/s or rad/s] at which a joint pushed
            outwards holds its disturbance estimate.
        acceleration_noise: Unpredicted joint acceleration [m/s^2 or
            rad/s^2] (the prediction's error: model error the disturbance
            estimate has not caught up with).
        refresh: Periods between two settings of the gains.

    Attributes:
        estimate: ``w_hat`` per joint [N or N m], the torque acting beyond
            the commanded one (the compensation fed forward is its negative).
        alpha: Velocity gains per joint.
        beta: Position gains per joint.
    """

    def __init__(
        self,
        n: int,
        period: float,
        bandwidth: float,
        state: bool,
        v_hold,
        acceleration_noise: float = ACCELERATION_NOISE,
        refresh: int = 50,
    ) -> None:
        _check_bandwidth(bandwidth, period)
        self.n = int(n)
        self.period = float(period)
        self.bandwidth = float(bandwidth)
        self.state = bool(state)
        self._v_hold = np.asarray(v_hold, dtype=float).tolist()
        self.acceleration_noise = float(acceleration_noise)
        self.refresh = int(refresh)
        self.alpha = [1.0] * self.n
        self.beta = [1.0] * self.n
        self._hold = list(self._v_hold)
        self.noise_v = NoiseScale([1e-9] * self.n)
        self._count = 0
        self.reset()

    def reset(self) -> None:
        """Start again from the next reading (a stop, a gap, a resume)."""
        n = self.n
        self._q = self._v = None  # the state estimate
        self._v1 = self._v2 = None  # the last two velocity readings
        self._acc = None  # the acceleration predicted for this period
        self._p0 = None
        self._integral = [0.0] * n
        self._w = [0.0] * n
        self._corr = None  # the last torque sent less its feed-forward
        self._vd_pred = None  # this period's desired velocity, as predicted

    @property
    def estimate(self) -> np.ndarray:
        """``w_hat`` [N or N m]."""
        return np.array(self._w)

    def _tune(self, noise_q) -> None:
        T = self.period
        p_v = self.acceleration_noise * T
        alpha, beta, hold = [], [], []
        for sq, sv, vh in zip(noise_q, self.noise_v.mean, self._v_hold, strict=True):
            a = kalman_gain(p_v, SIGMA_PER_D2 * sv)
            alpha.append(a)
            # The velocity estimate's error, integrated over a period.
            s_v = SIGMA_PER_D2 * sv * math.sqrt(a / (2.0 - a))
            beta.append(kalman_gain(max(s_v, 0.5 * p_v) * T, SIGMA_PER_SCALE * sq))
            # beyond the estimate's own noise (1e-3 of the limit counts none)
            hold.append(vh + max(0.0, 3.0 * s_v - 1e-3 * vh))
        self.alpha, self.beta, self._hold = alpha, beta, hold

    def feedback(self, q, q_dot, screen) -> tuple[np.ndarray, np.ndarray]:
        """The positions and velocities the feedback uses this period.

        Args:
            q: Positions as screened [m or rad].
            q_dot: Velocities as screened [m/s or rad/s].
            screen: The :class:`~trajscale.screen.MeasurementScreen` (its
                position noise scale).
        """
        if not self.state:
            return q, q_dot
        vm = q_dot.tolist()
        v1, v2 = self._v1, self._v2
        if v2 is not None:
            self.noise_v.update(
                [a - 2.0 * b + c for a, b, c in zip(vm, v1, v2, strict=True)]
            )
        self._v1, self._v2 = vm, v1
        if self._count < self.refresh or self._count % self.refresh == 0:
            self._tune(screen.noise_q.mean)
        self._count += 1
        if self._q is None:
            self._q, self._v = q.tolist(), vm
            return np.array(self._q), np.array(self._v)
        T = self.period
        acc = [0.0] * self.n if self._acc is None else self._acc
        q_new, v_new = [], []
        for x, v, a, qm, vr, ga, gb in zip(
            self._q, self._v, acc, q.tolist(), vm, self.alpha, self.beta,
            strict=True,
        ):  # fmt: skip
            if ga >= 1.0:
                v1 = vr
            else:
                vp = v + T * a
                v1 = vp + ga * (vr - vp)
            if gb >= 1.0:
                x1 = qm
            else:
                xp = x + 0.5 * T * (v + v1)
                x1 = xp + gb * (qm - xp)
            q_new.append(x1)
            v_new.append(v1)
        self._q, self._v = q_new, v_new
        return np.array(q_new), np.array(v_new)

    def disturbance(self, h, v_path, v_fb) -> np.ndarray | None:
        """The compensation ``-w_hat`` to feed forward this period, or ``None``.

        Args:
            h: Inertia ``H(q_d)`` of this period's desired posture.
            v_path: Desired joint velocities [m/s or rad/s].
            v_fb: Velocities the feedback uses [m/s or rad/s].
        """
        K = self.bandwidth
        if K == 0.0:
            return None
        n = self.n
        hl = h.tolist()
        ed = [a - b for a, b in zip(v_path.tolist(), v_fb.tolist(), strict=True)]
        p = []
        for row in hl:
            acc = 0.0
            for hij, ej in zip(row, ed, strict=True):
                acc += hij * ej
            p.append(acc)
        corr = self._corr
        if self._p0 is None or corr is None:
            self._p0 = p
            self._integral = [0.0] * n
            self._w = [0.0] * n
            return np.zeros(n)
        T = self.period
        if self._vd_pred is not None:
            # The desired velocity's change the feed-forward did not make
            # (an exact stop, a resync): no torque of the arm's, so the
            # momentum's origin follows it.
            shift = [a - b for a, b in zip(v_path.tolist(), self._vd_pred, strict=True)]
            p0 = []
            for row, b in zip(hl, self._p0, strict=True):
                acc = 0.0
                for hij, sj in zip(row, shift, strict=True):
                    acc += hij * sj
                p0.append(b + acc)
            self._p0 = p0
        vf = v_fb.tolist()
        w, integral = [], []
        for pi, p0, s, last, c, v, vh in zip(
            p, self._p0, self._integral, self._w, corr, vf, self._hold,
            strict=True,
        ):  # fmt: skip
            s = s + T * (c + last)
            out = v if c > 0.0 else -v if c < 0.0 else 0.0
            if out >= vh:  # held: the integral that keeps it
                s = -last / K - (pi - p0)
                e = last
            else:
                e = -K * (pi - p0 + s)
            w.append(e)
            integral.append(s)
        self._w, self._integral = w, integral
        return np.array([-e for e in w])

    def predict(self, dq, ddq, x_dot, u, tau, model_torque, comp, h) -> None:
        """What the torque sent should do: the next period's inputs.

        The correction sent (``tau`` less the model's feed-forward), and the
        acceleration it causes, ``qddot_d + H^-1 (tau - tau_ff - comp)``
        (Cholesky; a matrix not positive definite predicts ``qddot_d``).

        Args:
            dq: ``Gamma'(x)`` [joint units per path unit].
            ddq: ``Gamma''(x)`` [joint units per path unit^2].
            x_dot: Path velocity [path units/s].
            u: Path acceleration over the period [path units/s^2].
            tau: The torque sent [N or N m].
            model_torque: Its model feed-forward [N or N m].
            comp: The compensation fed forward [N or N m], or ``None``.
            h: Inertia ``H(q_d)``.
        """
        corr = [a - b for a, b in zip(tau.tolist(), model_torque.tolist(), strict=True)]
        self._corr = corr
        T, s2 = self.period, x_dot * x_dot
        self._vd_pred = [
            a * x_dot + T * (b * s2 + a * u)
            for a, b in zip(dq.tolist(), ddq.tolist(), strict=True)
        ]
        if not self.state:
            return
        if comp is not None:
            corr = [a - b for a, b in zip(corr, comp.tolist(), strict=True)]
        s = x_dot * x_dot
        acc = [b * s + a * u for a, b in zip(dq.tolist(), ddq.tolist(), strict=True)]
        sol = _cholesky_solve(h.tolist(), corr)
        if sol is not None:
            acc = [a + b for a, b in zip(acc, sol, strict=True)]
        self._acc = acc


def _cholesky_solve(h: list, b: list) -> list | None:
    """``H^-1 b`` by Cholesky, over Python floats; ``None``: not positive definite."""
    n = len(b)
    L = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = h[i][j]
            for k in range(j):
                s -= L[i][k] * L[j][k]
            if i == j:
                if not s > 0.0:
                    return None
                L[i][i] = math.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    y = [0.0] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i][k] * y[k]
        y[i] = s / L[i][i]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k][i] * x[k]
        x[i] = s / L[i][i]
    return x


if _period is not None:

    class LoopEstimates(_period.LoopCore):  # noqa: D101 (the reference's)
        __doc__ = PyLoopEstimates.__doc__

        def __init__(
            self,
            n: int,
            period: float,
            bandwidth: float,
            state: bool,
            v_hold,
            acceleration_noise: float = ACCELERATION_NOISE,
            refresh: int = 50,
        ) -> None:
            _check_bandwidth(bandwidth, period)
            self._setup(
                n=int(n), period=float(period), bandwidth=float(bandwidth),
                state=bool(state), v_hold=np.asarray(v_hold, dtype=float),
                acceleration_noise=float(acceleration_noise), refresh=int(refresh),
            )  # fmt: skip

else:
    LoopEstimates = PyLoopEstimates  # type: ignore[misc]
