"""A literal, unoptimised transcription of the paper's eqs. (17)-(31).

Independent of ``trajscale.filter``: written from the printed equations and
the READING-NOTES, with the general (alpha, beta, sgn) form instead of the
split half-planes, so that a transcription slip in either shows up as a
disagreement. Valid only inside the paper's domain (U- < 0 < U+, finite).
"""

from __future__ import annotations

import math


def sat(v: float) -> float:
    return max(-1.0, min(1.0, v))


def sgn(v: float) -> float:
    return float(v > 0) - float(v < 0)


def control(T, x, xd, r, rd, Um, Up, vmin, vmax):
    """Return u_k from (18)-(31)."""
    rd = min(max(rd, vmin), vmax)  # (31)
    y = x - r
    yd = xd - rd
    zd_plus = -(vmax - rd) / (T * Um)  # (20)
    cp = math.ceil(zd_plus)
    z_plus = -cp * (zd_plus - (cp - 1) / 2)  # (21)
    zd_minus = (vmin - rd) / (T * Up)  # (22)
    cm = math.ceil(-zd_minus)
    z_minus = cm * (-zd_minus - (cm - 1) / 2)  # (23)
    side = y / T + yd / 2
    alpha, beta = (Up, Um) if side > 0 else (Um, Up)  # (24)
    z = abs(side) / (T * alpha)  # (25)
    gamma = min(max(z, z_plus), z_minus)  # (26)
    m = math.floor((1 + math.sqrt(1 + 8 * abs(gamma))) / 2)  # (27)
    zt = -gamma / m - (m - 1) / 2 * sgn(gamma)  # (28)
    w = yd / (T * abs(alpha))
    first = (w <= zt) if side > 0 else (w >= zt)
    if first:  # (29)
        zdot = w
    else:  # (30)
        zdot = yd / (T * abs(beta)) + ((m - 1) / 2 + abs(gamma) / m) * (
            alpha + beta
        ) / abs(beta)
    sigma = zdot - zt  # (19)
    return Um * sat(sigma) if sigma >= 0 else -Up * sat(sigma)  # (18)


def advance(T, x, xd, u):
    """State update (17)."""
    return x + T * xd + T * T / 2 * u, xd + T * u
