"""Minimum number of periods to hook a constant-velocity reference, by LP.

An independent check of the filter's minimum-time claim. The discrete-time
double integrator (17), with the command held over each period, the command
in ``[Um, Up]`` and the velocity at every sample in ``[vmin, vmax]``, must
bring the tracking error ``(y, yd)`` to ``(0, 0)`` in ``N`` periods. With
``w_k = sum_{j<k} u_j`` (so ``yd_k = yd_0 + T w_k``), feasibility for a given
``N`` is the linear program

    y_0 + N T yd_0 + T^2 (w_1 + ... + w_{N-1} + w_N / 2) = 0,
    w_N = -yd_0 / T,
    Um <= w_k - w_{k-1} <= Up,         w_0 = 0,
    vmin <= rd + yd_0 + T w_k <= vmax,  k = 1..N.

The smallest feasible ``N`` is found by bisection: feasibility is monotone
in ``N``, since ``u = 0`` keeps the origin once reached.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.optimize import linprog


def feasible(N, T, y0, yd0, rd, Um, Up, vmin, vmax):
    if N == 0:
        return abs(y0) < 1e-12 and abs(yd0) < 1e-12
    # Differences w_k - w_{k-1}, k = 1..N, as a banded matrix (w_0 = 0).
    diff = sparse.diags([np.ones(N), -np.ones(N - 1)], [0, -1], format="csr")
    a_ub = sparse.vstack([diff, -diff], format="csr")
    b_ub = np.concatenate([np.full(N, Up), np.full(N, -Um)])
    pos = np.ones(N)
    pos[-1] = 0.5
    a_eq = np.zeros((2, N))
    a_eq[0] = pos
    a_eq[1, -1] = 1.0
    b_eq = [-(y0 + N * T * yd0) / T**2, -yd0 / T]
    w_lo = (vmin - rd - yd0) / T
    w_hi = (vmax - rd - yd0) / T
    res = linprog(
        np.zeros(N),
        A_ub=a_ub,
        b_ub=b_ub,
        A_eq=a_eq,
        b_eq=b_eq,
        bounds=[(w_lo, w_hi)] * N,
        method="highs",
    )
    return res.status == 0


def min_steps(T, y0, yd0, rd, Um, Up, vmin, vmax, n_max=1024):
    """Smallest N for which the hook is feasible; None beyond ``n_max``."""
    args = (T, y0, yd0, rd, Um, Up, vmin, vmax)
    if feasible(0, *args):
        return 0
    if not feasible(n_max, *args):
        return None
    lo, hi = 0, n_max  # infeasible at lo, feasible at hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(mid, *args):
            hi = mid
        else:
            lo = mid
    return hi
