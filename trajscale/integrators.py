"""The plant's integrators: ``qddot = ABA(q, qdot, tau - F qdot - f(qdot))``.

One control period at a time.

:class:`~trajscale.plant.Plant` holds the torque over each period
(zero-order hold) and calls one of these; the friction and the velocity
saturation they integrate are described in :mod:`trajscale.plant`.

Two integrators (:data:`INTEGRATORS`):

* ``"rk4"``: the classical fourth-order Runge-Kutta method at a fixed step
  of at most ``max_step`` [s] (ten steps, 40 ABA calls, per 1 ms period at
  the default 1e-4 s).
* ``"adaptive"`` (the default): the same solution at a fraction of the
  calls. For a robot of prismatic joints only (constant inertia, no
  Coriolis terms, constant gravity: the paper's XY robot) each period is
  the exact solution of the linear dynamics, by a matrix exponential; for
  any other, equal steps of the embedded Runge-Kutta pair of Dormand and
  Prince, 5(4) (six ABA calls a step, one more a period), as few as keep
  every step's error estimate below 1e-11 (rad or m, and per second). The
  count is searched from the one the last period's estimate predicts, so
  a period rarely pays a rejected attempt.
  Where the velocity saturation could act within the period the period is
  integrated by the fixed-step RK4 at ``max_step`` instead, so the
  saturation's semantics are the RK4's exactly: where a joint can come
  near its limit (a bound from the velocities and accelerations at a
  step's ends), the Dormand-Prince dense output at the RK4's own grid
  points decides, the RK4 running only where a joint would be within 1e-9
  of its limit (at least 1e-10 m/s or rad/s) at one of them (there the
  RK4 may hold or clip).
  Elsewhere the result stays within 1e-9 of the RK4's
  (``tests/test_plant.py`` checks it on every config).

The periods (the exact step with its saturated branch, the Dormand-Prince
steps with their step-count search, the fixed-step RK4) run in the compiled
kernel ``trajscale._plant`` (``trajscale/_plant_c/``, optional, as the
filter's) where the install built it, one call a period, around the same
``pinocchio.aba`` calls and the same matrix exponentials, and in the Python
below otherwise (:data:`IMPLEMENTATION` tells which;
``tests/test_plant_parity.py`` checks the two agree to 1e-12).
"""

from __future__ import annotations

import math
from operator import mul as _mul

import numpy as np
import pinocchio as pin

from ._compiled import kernel

#: Integrators of :class:`~trajscale.plant.Plant` (``simulation.integrator``),
#: and what they do.
INTEGRATORS = {
    "adaptive": "error-controlled per period (exact for constant inertia, "
    "Dormand-Prince 5(4) otherwise), RK4 at max_step where the velocity "
    "saturation can act",
    "rk4": "classical Runge-Kutta at a fixed step of at most max_step",
}

#: Error estimate [m or rad, m/s or rad/s] an adaptive step must be below.
_TOLERANCE = 1e-11

_plant = kernel("_plant")

#: Which code runs the periods of a :class:`~trajscale.plant.Plant`: ``"C"``
#: (the compiled kernel ``trajscale._plant``, the same arithmetic around the
#: same ``pinocchio.aba`` calls) or ``"Python"`` (the reference below, used
#: where the extension is not built or ``TRAJSCALE_PURE_PYTHON`` is set, as
#: for the filter).
IMPLEMENTATION = "Python" if _plant is None else "C"


def _rk4(
    model,
    data,
    q,
    v,
    tau,
    damping,
    vmax,
    h,
    steps,
    friction=None,
    friction_velocity=None,
):
    """Classical RK4 on lists of floats, feeding Pinocchio through buffers.

    For the few joints of an arm, element-wise Python arithmetic written
    straight into preallocated NumPy buffers costs about half of the
    equivalent NumPy expressions (measured in ``benchmarks/bench_sim.py``).
    A joint at its velocity limit at the start of a step keeps its
    acceleration from pushing it further out during that step; velocities
    are clipped to the limits after every step. ``friction``: the Coulomb
    friction per joint [N or N m] (regularised at ``friction_velocity``, one
    scale per joint: :func:`friction_velocities`), or ``None``. Returns the
    final ``(q, v)``.
    """
    tanh, vs = math.tanh, friction_velocity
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
            if friction is None:
                tb[i] = tau[i] - damping[i] * vi
            else:
                tb[i] = tau[i] - damping[i] * vi - friction[i] * tanh(vi / vs[i])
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


def _constant_inertia(model) -> bool:
    """Whether every joint is prismatic.

    Then ``H`` is constant, there are no Coriolis terms and gravity is
    constant: a translation never turns an axis.
    """
    names = [j.shortname() for j in model.joints][1:]
    return (
        bool(names)
        and model.nq == model.nv
        and all(
            name in ("JointModelPX", "JointModelPY", "JointModelPZ")
            or name.startswith("JointModelPrismatic")
            for name in names
        )
    )


def _clear_of_limits(v0, v1, a0, a1, h: float, vlim) -> bool:
    """Whether no joint can reach its velocity limit within a step of ``h`` [s].

    From the velocities ``v0``, ``v1`` and accelerations ``a0``, ``a1`` at
    its ends (lists of floats): the velocity lies within ``h |a1 - a0| / 8``
    of the chord between its ends while the acceleration changes little
    within a step; four times that, and 1e-9 of the limit (``vlim`` is the
    limit less that), are kept free. Where this fails on a Dormand-Prince
    step :meth:`_DormandPrince._grid_clear` decides; on the exact step of
    constant inertia, its saturated branch runs.
    """
    half = 0.5 * h
    for x0, x1, b0, b1, lim in zip(v0, v1, a0, a1, vlim, strict=True):
        x0, x1 = abs(x0), abs(x1)
        if (x0 if x0 > x1 else x1) + half * abs(b1 - b0) >= lim:
            return False
    return True


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential: Taylor series after scaling, then squaring."""
    norm = float(np.abs(m).sum(axis=0).max())
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    a = m / 2.0**squarings
    out = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for k in range(1, 30):
        term = term @ a / k
        out = out + term
        if float(np.abs(term).max()) <= 1e-18 * float(np.abs(out).max()):
            break
    for _ in range(squarings):
        out = out @ out
    return out


class _ExactStep:
    """The exact period of ``H qddot + F qdot + g = tau``, ``H``, ``g`` constant.

    With ``A = H^-1 F`` and ``c = H^-1 (tau - g)`` the velocity is
    ``v(t) = Phi v0 + Psi1 c`` and the position ``q0 + Psi1 v0 + Psi2 c``,
    where ``Phi = exp(-A t)``, ``Psi1``, ``Psi2`` its first and second
    integrals: the top row of the exponential of
    ``[[-A, I, 0], [0, 0, I], [0, 0, 0]] t`` (Van Loan), computed once per
    period length.

    ``vmax``: the velocity limits [m/s or rad/s] (``None``: no
    saturation). ``compiled``: run the periods, the saturated branch
    included, in the kernel (``trajscale._plant.Linear``, the same
    arithmetic; the maps stay this class's :meth:`_matrices`).
    """

    def __init__(
        self, model, data, damping: np.ndarray, vmax=None, *, compiled=False
    ) -> None:
        n = model.nv
        q, zero = pin.neutral(model), np.zeros(n)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        self._hinv = np.linalg.inv(mass)
        self._g = np.array(pin.rnea(model, data, q, zero, zero))
        self._a = self._hinv * np.asarray(damping, dtype=float)[None, :]
        self._gl, self._hinv_l, self._a_l = (
            self._g.tolist(),
            self._hinv.tolist(),
            self._a.tolist(),
        )
        self._n = n
        vmax = None if vmax is None else np.array(vmax, dtype=float)
        self._vmax = None if vmax is None else vmax.tolist()
        # The limit less 1e-9 of it, for _clear_of_limits.
        self._vlim = None if vmax is None else (vmax * (1.0 - 1e-9)).tolist()
        self._maps: dict[tuple, tuple[list, list, list]] = {}
        #: The compiled period (it asks _matrices for the maps it needs and
        #: keeps them), or None (Python only).
        self._core = (
            _plant.Linear(self._hinv, self._a, self._g, vmax, self._matrices)
            if compiled
            else None
        )

    def _matrices(self, T: float, held: tuple[int, ...] = ()):
        """``M`` of ``[q1; v1] = M [q0; v0; tau - g]`` and ``Phi``, arrays.

        ``held``: joints whose acceleration is zeroed (the velocity
        saturation's), ``v' = P (c - A v)`` with ``P`` the identity less them.
        """
        n, eye = self._n, np.eye(self._n)
        a, hinv = self._a, self._hinv
        if held:
            free = np.ones(n)
            free[list(held)] = 0.0
            a, hinv = a * free[:, None], hinv * free[:, None]
        big = np.zeros((3 * n, 3 * n))
        big[:n, :n] = -a * T
        big[:n, n : 2 * n] = eye * T
        big[n : 2 * n, 2 * n :] = eye * T
        e = _expm(big)
        phi, psi1, psi2 = e[:n, :n], e[:n, n : 2 * n], e[:n, 2 * n :]
        m = np.zeros((2 * n, 3 * n))
        m[:n, :n] = eye
        m[:n, n : 2 * n] = psi1
        m[:n, 2 * n :] = psi2 @ hinv
        m[n:, n : 2 * n] = phi
        m[n:, 2 * n :] = psi1 @ hinv
        return m, np.ascontiguousarray(phi)

    def _map(self, T: float, held: tuple[int, ...] = ()):
        """Rows of ``M`` (those of ``q1``, those of ``v1``) and of ``Phi``, lists."""
        maps = self._maps.get((T, held))
        if maps is None:
            m, phi = self._matrices(T, held)
            n = self._n
            maps = (m[:n].tolist(), m[n:].tolist(), phi.tolist())
            self._maps[(T, held)] = maps
        return maps

    def _accel(self, f, v):
        """``H^-1 (tau - g) - H^-1 F v`` [joint units/s^2], lists."""
        return [
            sum(map(_mul, h, f)) - sum(map(_mul, a, v))
            for h, a in zip(self._hinv_l, self._a_l, strict=True)
        ]

    def __call__(self, q, v, tau, T, steps):
        """``(q1, v1)`` at the end of a period of ``T`` [s], or ``None``.

        ``steps``: the fixed-step RK4's count, whose grid the saturated
        branch follows; ``None`` where that branch leaves the period to
        the RK4 itself.
        """
        if self._core is not None:
            q1, v1 = np.empty(self._n), np.empty(self._n)
            try:
                done = self._core.period(q, v, tau, T, steps, q1, v1)
            except (TypeError, ValueError, BufferError):  # not float64 arrays
                done = self._core.period(*_floats(q, v, tau), T, steps, q1, v1)
            return (q1, v1) if done else None
        # Python floats: for the few joints of such robots a tenth of the
        # cost of the NumPy products.
        rows_q, rows_v, phi = self._map(T)
        vl = np.asarray(v, dtype=float).tolist()
        tau = np.asarray(tau, dtype=float).tolist()
        f = [a - b for a, b in zip(tau, self._gl, strict=True)]
        s = np.asarray(q, dtype=float).tolist() + vl + f
        q1 = [sum(map(_mul, row, s)) for row in rows_q]
        v1 = [sum(map(_mul, row, s)) for row in rows_v]
        if self._vlim is not None:
            a0 = self._accel(f, vl)
            a1 = [sum(map(_mul, row, a0)) for row in phi]
            if not _clear_of_limits(vl, v1, a0, a1, T, self._vlim):
                return self._saturated(s[: self._n], vl, f, T, steps, self._vmax)
        return np.array(q1), np.array(v1)

    def _held_period(self, q, v, f, T, vmax):
        """The whole period in one exact step, where the RK4's steps all agree.

        That is: the joints at their limit pushing outward at the start
        still push outward at the end (the RK4 holds them at every step:
        their velocity stays exactly at the limit), and every other joint
        stays clear of its limit all along (:func:`_clear_of_limits`), so
        no clip and no new hold happens within the period. ``None`` if not.
        """
        pinned = [
            (i, 1.0 if x > 0.0 else -1.0)
            for i, (x, m) in enumerate(zip(v, vmax, strict=True))
            if abs(x) >= m
        ]
        if not pinned:
            return None
        a0 = self._accel(f, v)
        held = tuple(i for i, sign in pinned if a0[i] * sign > 0.0)
        if len(held) != len(pinned):
            return None
        rows_q, rows_v, _ = self._map(T, held)
        s = q + v + f
        q1 = [sum(map(_mul, row, s)) for row in rows_q]
        v1 = [sum(map(_mul, row, s)) for row in rows_v]
        a1 = self._accel(f, v1)
        for i, sign in pinned:
            if a1[i] * sign <= 0.0:
                return None
        free = [i for i in range(self._n) if i not in held]
        if not _clear_of_limits(
            [v[i] for i in free],
            [v1[i] for i in free],
            [a0[i] for i in free],
            [a1[i] for i in free],
            T,
            [vmax[i] * (1.0 - 1e-9) for i in free],
        ):
            return None
        return np.array(q1), np.array(v1)

    def _saturated(self, q, v, f, T, steps, vmax):
        """The fixed-step RK4's saturation on its own grid, each step exact.

        On each of the ``steps`` steps of the RK4 (at most ``max_step``) a
        joint at its velocity limit whose acceleration pushes it outward is
        held (its acceleration zeroed), the others move exactly, and the
        velocities are clipped at the end, as :func:`_rk4` does. The RK4
        decides the hold at each of its stages: where a held or pinned
        joint's acceleration changes sign within a step ``None`` is
        returned, and the RK4 itself runs.
        """
        n = self._n
        whole = self._held_period(q, v, f, T, vmax)
        if whole is not None:
            return whole
        h = T / steps
        for _ in range(steps):
            pinned = [
                (i, 1.0 if v[i] > 0.0 else -1.0)
                for i in range(n)
                if abs(v[i]) >= vmax[i]
            ]
            held = ()
            if pinned:
                a = self._accel(f, v)
                held = tuple(i for i, sign in pinned if a[i] * sign > 0.0)
            rows_q, rows_v, _ = self._map(h, held)
            s = q + v + f
            q = [sum(map(_mul, row, s)) for row in rows_q]
            v1 = [sum(map(_mul, row, s)) for row in rows_v]
            if pinned:
                a = self._accel(f, v1)
                for i, sign in pinned:
                    if (a[i] * sign > 0.0) != (i in held):
                        return None
            v = [min(max(x, -m), m) for x, m in zip(v1, vmax, strict=True)]
        return np.array(q), np.array(v)


# Dormand-Prince 5(4): the stage matrix (its last row the fifth-order
# weights, first same as last) and the difference of the two solutions.
_DP_A = np.array(
    [
        [0, 0, 0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0, 0],
        [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0],
    ]
)
_DP_E = _DP_A[6] - np.array(
    [5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]
)


class _DormandPrince:
    """One period by the embedded Runge-Kutta pair 5(4) of Dormand and Prince.

    The period is ``sub`` equal steps, the fewest for which every step's
    error estimate (the difference of the fifth- and fourth-order
    solutions, on positions and velocities) is below :data:`_TOLERANCE`;
    the fifth-order solution is kept. ``None`` (the caller's RK4 then runs)
    where that would take as many steps as the RK4, or the RK4's velocity
    saturation could act (:meth:`_grid_clear`).

    The search for ``sub`` starts from the count the estimate predicts
    from the last period (the local error of a step of ``h`` goes as
    ``h^5``), so that a period rarely pays a rejected attempt; a rejected
    attempt predicts the next count the same way. The accepted result is
    whatever count passes, so the error bound holds either way.
    """

    def __init__(
        self,
        model,
        data,
        damping: np.ndarray,
        vmax=None,
        kernel=None,
        friction=None,
        friction_velocity=None,
    ):
        self._model, self._data = model, data
        self._damping = np.asarray(damping, dtype=float)
        #: Coulomb friction [N or N m] (regularised), or None.
        self._friction = None if friction is None else np.asarray(friction, float)
        self._friction_velocity = (
            None if friction is None else np.asarray(friction_velocity, float)
        )
        self._n = n = model.nv
        self._k = np.empty((7, 2 * n))
        self._a0 = np.empty(n)  # the acceleration at the period's start
        self._rows: dict[float, list[np.ndarray]] = {}
        self._kernel = kernel  # trajscale._plant.Dynamics, or None
        # The velocity limits less 1e-9 of them (None: no saturation), as
        # the kernel reads them and as the Python does.
        self._vlim = None if vmax is None else np.asarray(vmax) * (1.0 - 1e-9)
        self._vlim_l = None if vmax is None else self._vlim.tolist()
        # And less at least 1e-10 [m/s or rad/s], for _grid_clear.
        self._vgrid = (
            None if vmax is None else np.minimum(self._vlim, np.asarray(vmax) - 1e-10)
        )
        self._vgrid_l = None if vmax is None else self._vgrid.tolist()
        #: The step count to try first on the next period.
        self.sub = 1

    def __call__(self, q, v, tau, T, steps):
        """``(q1, v1)`` at the end of a period of ``T`` [s], or ``None``.

        ``steps``: the RK4's count, the most steps worth trying.
        """
        n = self._n
        q1, v1 = np.empty(n), np.empty(n)
        if self._kernel is not None:
            args = (T, steps, self.sub, self._vlim, self._vgrid, q1, v1)
            try:
                sub = self._kernel.period(q, v, tau, *args)
            except (TypeError, ValueError, BufferError):  # not float64 arrays
                sub = self._kernel.period(*_floats(q, v, tau), *args)
            self.sub = abs(sub)
            return (q1, v1) if sub > 0 else None
        q, v, tau = _floats(q, v, tau)
        sub, fresh = max(1, min(self.sub, steps - 1)), True
        while sub < steps:
            code, err = self._run(q, v, tau, T / sub, sub, steps, fresh, q1, v1)
            fresh = False
            if code == _OK:
                self.sub = min(sub, _steps_for(sub, err))
                return q1, v1
            self.sub = sub
            if code == _LIMIT:
                return None
            sub = max(sub + 1, _steps_for(sub, err))
        return None

    def _run(self, q, v, tau, h, sub, steps, fresh, q_out, v_out):
        """``sub`` steps of ``h`` [s]: ``(code, error estimate)``.

        ``_OK`` (the result in ``q_out``, ``v_out``; the largest estimate),
        ``_SPLIT`` (the first estimate above :data:`_TOLERANCE`) or
        ``_LIMIT`` (a step where the velocity saturation of the RK4 of
        ``steps`` steps per period could act: :meth:`_grid_clear`).
        ``fresh`` false: the acceleration at ``(q, v)`` is the last call's.
        """
        n, k = self._n, self._k
        aba, model, data = pin.aba, self._model, self._data
        a_rows = self._rows.get(h)
        if a_rows is None:
            a_rows = self._rows[h] = [(_DP_A[i, :i] * h) for i in range(7)]
        y = np.concatenate((q, v))
        if fresh:
            self._a0[:] = aba(model, data, q, v, self._force(tau, v))
        k[0, :n] = v
        k[0, n:] = self._a0
        worst = 0.0
        for s in range(sub):
            for i in range(1, 7):
                yi = y + a_rows[i] @ k[:i]
                vi = yi[n:]
                k[i, :n] = vi
                k[i, n:] = aba(model, data, yi[:n], vi, self._force(tau, vi))
            err = float(np.abs(h * (_DP_E @ k)).max())
            if err > _TOLERANCE:
                return _SPLIT, err
            if err > worst or err != err:  # NaN propagates, as the kernel's
                worst = err
            if self._vlim_l is not None and not (
                _clear_of_limits(
                    y[n:].tolist(), yi[n:].tolist(), k[0, n:].tolist(),
                    k[6, n:].tolist(), h, self._vlim_l,
                )
                or self._grid_clear(y[n:], yi[n:], h, s, sub, steps)
            ):  # fmt: skip
                return _LIMIT, worst
            y = yi
            k[0] = k[6]  # first same as last
        q_out[:] = y[:n]
        v_out[:] = y[n:]
        return _OK, worst

    def _force(self, tau, v):
        """The torque the dynamics sees: ``tau - F v - f tanh(v / v_s)``."""
        net = tau - self._damping * v
        if self._friction is not None:
            net = net - self._friction * np.tanh(v / self._friction_velocity)
        return net

    def _grid_clear(self, v0, v1, h, s, sub, steps) -> bool:
        """Whether the RK4 would neither hold nor clip a joint in step ``s``.

        Step ``s`` of ``sub`` (of ``h`` [s], from the velocities ``v0`` to
        ``v1``, its stages in ``self._k``) holds the RK4's grid points
        ``j T / steps`` with ``s steps <= j sub <= (s + 1) steps``. The RK4
        holds a joint only where it starts a step at its velocity limit, and
        clips only where it ends one beyond: if the step's dense output
        (:func:`_dense_velocity`) is strictly inside the limit less 1e-9 of
        it (and less at least 1e-10) at every such point, for every joint,
        the RK4 runs unsaturated there, and the Dormand-Prince result
        stands. The margin covers the two integrators' difference at those
        points: the step's error estimate is below :data:`_TOLERANCE`, the
        interpolant's error a few times that, the RK4's far less.
        """
        dense = _dense_velocity(v0, v1, self._k, h, self._n)
        first = -(-s * steps // sub)  # ceil(s steps / sub)
        for j in range(first, ((s + 1) * steps) // sub + 1):
            theta = (j * sub - s * steps) / steps
            for x, lim in zip(dense(theta), self._vgrid_l, strict=True):
                if not abs(x) < lim:
                    return False
        return True


# The dense output of Dormand-Prince 5(4) (Hairer, Norsett and Wanner,
# "Solving Ordinary Differential Equations I", dopri5's contd5): the
# weights of the fourth-order interpolant's last term, per stage.
_DP_D = (
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
)


def _dense_velocity(v0, v1, k, h: float, n: int):
    """The velocity within a Dormand-Prince step, as a function of ``theta``.

    ``v0``, ``v1``: the velocities at the step's ends (arrays of ``n``),
    ``k``: its seven stages (rows of ``[velocity; acceleration]``, the
    last the acceleration at its end), ``h``: its length [s]. The
    interpolant (Shampine's, :data:`_DP_D`) is ``v0`` at ``theta = 0`` and
    meets ``v1`` at ``theta = 1`` to rounding; returns a list of ``n``
    floats for ``0 <= theta <= 1``.
    """
    a = k[:, n:]
    r2 = v1 - v0
    r3 = h * a[0] - r2
    r4 = r2 - h * a[6] - r3
    d = _DP_D
    r5 = h * (
        d[0] * a[0] + d[2] * a[2] + d[3] * a[3] + d[4] * a[4] + d[5] * a[5]
        + d[6] * a[6]
    )  # fmt: skip
    r1, r2, r3, r4, r5 = (x.tolist() for x in (v0, r2, r3, r4, r5))

    def at(theta: float) -> list[float]:
        t1 = 1.0 - theta
        return [
            b + theta * (c + t1 * (e + theta * (f + t1 * g)))
            for b, c, e, f, g in zip(r1, r2, r3, r4, r5, strict=True)
        ]

    return at


def _floats(*arrays) -> list[np.ndarray]:
    """Each of ``arrays`` as a C-contiguous float64 array (the kernels' input)."""
    return [np.ascontiguousarray(a, dtype=float) for a in arrays]


def _steps_for(sub: int, err: float) -> int:
    """Steps per period that bring the estimate to half the tolerance.

    From the estimate ``err`` of a step of ``sub`` per period: the local
    error goes as the step's fifth power. At least one.
    """
    if not err > 0.0:
        return 1
    ratio = err / (0.5 * _TOLERANCE)
    if not ratio < 1e30:  # inf or NaN: as many as allowed
        return 1 << 30
    return max(1, math.ceil(sub * ratio**0.2))


# The codes of _DormandPrince._run (those of the kernel).
_OK, _SPLIT, _LIMIT = 0, 1, 2
