"""Which measured joint positions and velocities the online object may use.

:class:`MeasurementScreen` runs once per control period. A reading that is
not finite, of the wrong size, or implausible (a velocity beyond ten times
its limit, a position far beyond its limits) is bad; a position reading
that jumps away from the last state propagated in time is a jump. Either is
replaced by the best estimate left: positions integrated from the measured
velocities, velocities differenced from the measured positions, or both
propagated. A jump after which the readings stay at the new level for
``confirm`` periods is a sensor step (an encoder offset): it is measured
and subtracted from every later reading, so the feedback stays on a
consistent state. After a jump, readings are used again once ``confirm`` of
them in a row agree with the propagated state (a sensor sending garbage
agrees by chance now and then). The jump tolerance adapts to the
measurement noise (:class:`NoiseScale`), estimated from the consistency of
successive readings with their own velocities, a quantity no offset and no
motion changes.

:class:`PyMeasurementScreen` is the readable reference;
:class:`MeasurementScreen` the same compiled where ``trajscale._period`` is
built, bit for bit. Units: joint positions [m or rad], velocities [m/s or
rad/s], times [s].
"""

from __future__ import annotations

import numpy as np

from ._compiled import period as _period
from .robot import Robot

__all__ = ["MeasurementScreen", "NoiseReading", "NoiseScale", "PyMeasurementScreen"]


class NoiseScale:
    """Robust running mean of ``|d|`` per joint, for a noise-like ``d``.

    The mean of the first ``window`` samples, then an exponential mean over
    ``window`` samples; each sample counts at most ``clip`` times the
    current scale (or ``clip`` times ``floor``), so a rare outlier (a jump,
    one acceleration) moves it little.

    Args:
        floor: Smallest scale the clipping starts from, per joint.
        window: Memory of the mean [samples].
        clip: Largest sample counted, in units of the current scale.

    Attributes:
        mean: The scale per joint (a list of floats), 0 before any sample.
        count: Samples seen.
    """

    def __init__(self, floor, window: int = 200, clip: float = 6.0) -> None:
        self.floor = [float(f) for f in floor]
        self.window = int(window)
        self.clip = float(clip)
        self.mean = [0.0] * len(self.floor)
        self.count = 0

    def update(self, d) -> None:
        """Add one sample ``d`` (any sign; its magnitude counts)."""
        self.count += 1
        w = 1.0 / min(self.count, self.window)
        c = self.clip
        self.mean = [
            m + w * (min(abs(x), c * (m if m > f else f)) - m)
            for m, x, f in zip(self.mean, d, self.floor, strict=True)
        ]


class PyMeasurementScreen:
    """Per-period screening of the measured joint state (see the module doc).

    The readable reference; :class:`MeasurementScreen` is the same screen
    compiled where the install built ``trajscale._period``, bit for bit.

    Args:
        robot: The robot: its joint velocity and position limits.
        period: Control period ``T`` [s].
        jump_tolerance: Smallest jump tolerance per joint [m or rad]; the
            tolerance is this or ``kappa`` times the noise scale, whichever
            is larger, plus ``qdot_max (dt - T)`` after a gap ``dt``.
        confirm: Periods a jump must stay at its new level to be a sensor
            step.
        kappa: Tolerance in units of the noise scale (the mean of ``|d|``;
            uniform noise peaks at 3 times it).
        warmup: Noise samples before the jump test starts.

    Attributes:
        q: Joint positions of the last period, as used (``None`` before the
            first usable reading).
        q_dot: Joint velocities of the last period, as used.
        offset: Sensor offset per joint, subtracted from every position
            reading [m or rad].
        offset_set: Whether any is not zero.
        position_run: Consecutive periods without a usable position reading.
        run_jumped: Whether readings of that run jumped (else they were bad).
        velocity_run: Consecutive periods without a usable velocity reading.
        noise_q: :class:`NoiseScale` of the positions' consistency ``d``.
        noise_v: :class:`NoiseScale` of the velocity's change per period.
    """

    def __init__(
        self,
        robot: Robot,
        period: float,
        jump_tolerance,
        *,
        confirm: int = 5,
        kappa: float = 6.0,
        warmup: int = 10,
    ) -> None:
        n = robot.n
        self.n = n
        self.period = float(period)
        self.base = np.broadcast_to(np.asarray(jump_tolerance, float), (n,)).tolist()
        vmax = robot.velocity_limit
        self.vmax = vmax.tolist()
        self.v_plausible = (10.0 * vmax).tolist()
        lo, hi = robot.position_lower, robot.position_upper
        span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
        slack = np.maximum(self.base, 0.1 * span)
        self.q_low = (lo - slack).tolist()
        self.q_high = (hi + slack).tolist()
        self.confirm = int(confirm)
        self.kappa = float(kappa)
        self.warmup = int(warmup)
        self.noise_q = NoiseScale([b / kappa for b in self.base])
        self.noise_v = NoiseScale((1e-6 * vmax).tolist())
        self.offset = [0.0] * n
        self.q: np.ndarray | None = None
        self.q_dot: np.ndarray | None = None
        self.position_run = 0
        self.velocity_run = 0
        self.run_jumped = False  # the position readings of the run jumped
        self._k = 0  # period of self.q
        self._raw: tuple[list, list, int] | None = None  # last valid readings
        self._cand: list[float] | None = None  # sum of a candidate step
        self._cand_n = 0
        self._rebase = False
        self._wait = 0  # readings to see within tolerance before using one
        self.offset_set = False
        self._ql: list | None = None  # self.q, self.q_dot as lists
        self._vl: list | None = None
        self._tol: list[float] = []
        self._tol_count = -1

    def reset_offset(self) -> None:
        """Forget the sensor offset: take the readings as they are again.

        The next position reading is the new baseline (no jump test).
        """
        self.offset = [0.0] * self.n
        self.offset_set = False
        self.rebase()

    def clear_runs(self) -> None:
        """Restart the counts of periods without usable readings."""
        self.position_run = self.velocity_run = 0

    def rebase(self) -> None:
        """Take the next position reading as it is (no jump test).

        For after a time the state could not be followed (a torque off,
        the brakes on): the propagated state is then stale, not a
        reference, and is no longer moved by the last velocity.
        """
        self._rebase = True
        self._cand = None
        if self._vl is not None:
            self._vl = [0.0] * self.n
            self.q_dot = np.zeros(self.n)

    def tolerance(self, dt: float) -> list[float]:
        """Jump tolerance per joint [m or rad] after ``dt`` [s]."""
        return list(self._tolerance(dt))

    def _tolerance(self, dt: float) -> list[float]:
        gap = dt - self.period
        if gap <= 0.0 and self._tol_count == self.noise_q.count:
            return self._tol  # the noise scale has not moved since
        kappa = self.kappa
        tol = [
            max(b, kappa * s) + (v * gap if gap > 0.0 else 0.0)
            for b, s, v in zip(self.base, self.noise_q.mean, self.vmax, strict=True)
        ]
        if gap <= 0.0:
            self._tol, self._tol_count = tol, self.noise_q.count
        return tol

    def screen(self, q, q_dot, k: int) -> tuple[bool, bool, bool]:
        """Screen the readings of period ``k``; update :attr:`q`, :attr:`q_dot`.

        Args:
            q: Measured joint positions [m or rad].
            q_dot: Measured joint velocities [m/s or rad/s].
            k: Period of the readings.

        Returns:
            ``(bad, jump, step)``: a reading was bad; the position reading
            jumped and was not used; a sensor step was confirmed this
            period (and :attr:`offset` changed).
        """
        ql, vl = self._parse(q, q_dot)
        bad = ql is None or vl is None
        T = self.period
        last_q, last_v = self._ql, self._vl
        dt = (k - self._k) * T
        if last_q is None:
            pred = None
        elif vl is not None:
            h = 0.5 * dt
            pred = [a + h * (b + c) for a, b, c in zip(last_q, last_v, vl, strict=True)]
        else:
            pred = [a + dt * b for a, b in zip(last_q, last_v, strict=True)]
        jump = step = False
        q_use = None
        if ql is not None:
            qc = (
                [a - o for a, o in zip(ql, self.offset, strict=True)]
                if self.offset_set
                else ql
            )
            if pred is None or self._rebase or self.noise_q.count < self.warmup:
                q_use, self._rebase, self._wait = qc, False, 0
            else:
                tol = self._tolerance(dt)
                if all(-t <= a - b <= t for a, b, t in zip(qc, pred, tol, strict=True)):
                    self._cand = None
                    if self._wait:  # back after a jump: used once it holds
                        self._wait -= 1
                    else:
                        q_use = qc
                else:
                    jump = True
                    self._wait = self.confirm
                    nu = [a - b for a, b in zip(qc, pred, strict=True)]
                    found = self._candidate(nu, tol)
                    if found is not None:
                        self.offset = [
                            o + s for o, s in zip(self.offset, found, strict=True)
                        ]
                        self.offset_set = True
                        q_use = [a - s for a, s in zip(qc, found, strict=True)]
                        step = True
        if jump:
            self.run_jumped = True
        if q_use is not None:
            self.position_run = 0
            self.run_jumped = False
            if vl is not None:
                self._noise(ql, vl, k)
        else:
            self.position_run += 1
            q_use = pred
        if vl is not None:
            self.velocity_run = 0
            v_use = vl
        else:
            self.velocity_run += 1
            if last_v is None:
                v_use = [0.0] * self.n
            elif ql is not None and not jump and dt > 0.0 and q_use is not None:
                # A filtered difference of the positions.
                v_use = [
                    b + 0.2 * ((a - c) / dt - b)
                    for a, b, c in zip(q_use, last_v, last_q, strict=True)
                ]
                v_use = [
                    min(max(v, -m), m) for v, m in zip(v_use, self.vmax, strict=True)
                ]
            else:
                v_use = last_v
        if q_use is not None:
            self._ql, self._vl, self._k = q_use, v_use, k
            self.q = np.array(q_use)
            self.q_dot = np.array(v_use)
        return bad, jump, step

    def _noise(self, ql: list, vl: list, k: int) -> None:
        """Update the noise scales from two successive readings both used.

        ``d = q_k - q_{k-1} - T (qdot_k + qdot_{k-1}) / 2`` is what the
        readings disagree with their own velocities: noise, and nothing of
        an offset or of the motion (to ``T^3`` times the jerk). Only readings
        the screen used count, so readings it rejects (garbage, a sensor
        gone mad) cannot raise the tolerance that rejects them.
        """
        raw = self._raw
        if raw is not None and raw[2] == k - 1:
            rq, rv = raw[0], raw[1]
            h = 0.5 * self.period
            self.noise_q.update(
                [a - b - h * (c + e) for a, b, c, e in zip(ql, rq, vl, rv, strict=True)]
            )
            if not k & 7:  # for FINISHED only: every 8th period is plenty
                self.noise_v.update([a - b for a, b in zip(vl, rv, strict=True)])
        self._raw = (ql, vl, k)

    def _parse(self, q, q_dot) -> tuple[list | None, list | None]:
        """The readings as lists of floats, or ``None`` where not usable."""
        n = self.n
        ql = vl = None
        try:
            a = np.asarray(q, dtype=float)
            if a.shape == (n,):
                ql = a.tolist()
                if not all(
                    lo <= x <= hi
                    for x, lo, hi in zip(ql, self.q_low, self.q_high, strict=True)
                ):
                    ql = None  # NaN, infinite or far beyond the limits
        except (TypeError, ValueError):
            pass
        try:
            a = np.asarray(q_dot, dtype=float)
            if a.shape == (n,):
                vl = a.tolist()
                if not all(
                    -m <= v <= m for v, m in zip(vl, self.v_plausible, strict=True)
                ):
                    vl = None
        except (TypeError, ValueError):
            pass
        return ql, vl

    def _candidate(self, nu: list, tol: list) -> list | None:
        """Track a jump's new level; the step once it has held ``confirm`` times."""
        cand, n = self._cand, self._cand_n
        if cand is not None and all(
            abs(x - c / n) <= t for x, c, t in zip(nu, cand, tol, strict=True)
        ):
            cand, n = [c + x for c, x in zip(cand, nu, strict=True)], n + 1
        else:
            cand, n = list(nu), 1
        self._cand, self._cand_n = cand, n
        if n < self.confirm:
            return None
        self._cand = None
        step = [
            c / n if abs(c / n) > t else 0.0 for c, t in zip(cand, tol, strict=True)
        ]
        return step if any(step) else None


class NoiseReading(tuple):
    """A :class:`NoiseScale`'s ``mean`` (a list, per joint) and ``count``."""

    __slots__ = ()

    def __new__(cls, mean: list, count: int) -> NoiseReading:
        return tuple.__new__(cls, (mean, count))

    mean = property(lambda self: self[0], doc="The scale per joint.")
    count = property(lambda self: self[1], doc="Samples seen.")


if _period is not None:

    class MeasurementScreen(_period.ScreenCore):  # noqa: D101 (the reference's)
        __doc__ = PyMeasurementScreen.__doc__

        def __init__(
            self,
            robot: Robot,
            period: float,
            jump_tolerance,
            *,
            confirm: int = 5,
            kappa: float = 6.0,
            warmup: int = 10,
        ) -> None:
            ref = PyMeasurementScreen(
                robot, period, jump_tolerance, confirm=confirm, kappa=kappa,
                warmup=warmup,
            )  # fmt: skip
            self._setup(  # the reference's constants, by name
                period=ref.period, base=ref.base, vmax=ref.vmax,
                v_plausible=ref.v_plausible, q_low=ref.q_low, q_high=ref.q_high,
                floor_q=ref.noise_q.floor, floor_v=ref.noise_v.floor,
                confirm=ref.confirm, kappa=ref.kappa, warmup=ref.warmup,
                window=ref.noise_q.window, clip=ref.noise_q.clip,
            )  # fmt: skip

        @property
        def noise_q(self) -> NoiseReading:
            """The noise scale of the positions' consistency (a reading)."""
            return NoiseReading(*self._noise_q)

        @property
        def noise_v(self) -> NoiseReading:
            """The noise scale of the velocity's change per period (a reading)."""
            return NoiseReading(*self._noise_v)

else:
    MeasurementScreen = PyMeasurementScreen  # type: ignore[misc]
