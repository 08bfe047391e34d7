"""Unit tests of the reference time-laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trajscale import PathError
from trajscale.timelaw import TIME_LAW_TYPES, Linear, PiecewisePolynomial, Trapezoidal

PI = math.pi


def paper_law():
    return PiecewisePolynomial(
        [2, 6, 8], [[0, 0, PI / 12], [-PI / 3, PI / 3], [2 * PI / 3, PI / 6]]
    )


LAWS = {
    "piecewise_polynomial": paper_law(),
    "trapezoidal": Trapezoidal(2 * PI, v_max=1.0, a_max=0.5),
    "linear": Linear(3.0, 2 * PI),
}


def test_every_registered_type_is_covered():
    assert set(LAWS) == set(TIME_LAW_TYPES)


def test_paper_time_law_32():
    law = paper_law()
    for t, r, rd in [
        (1.0, PI / 12, PI / 6),
        (2.0, PI / 3, PI / 3),
        (4.0, PI, PI / 3),
        (7.0, 11 * PI / 6, PI / 6),
        (8.0, 2 * PI, 0.0),
        (9.5, 2 * PI, 0.0),
    ]:
        got = law.evaluate(t)
        assert got[0] == pytest.approx(r) and got[1] == pytest.approx(rd)
    assert law.x_final == pytest.approx(2 * PI) and law.duration == 8.0


@pytest.mark.parametrize("name", LAWS)
def test_derivatives_match_finite_differences(name):
    law = LAWS[name]
    h = 1e-6
    for t in np.linspace(0.05, law.duration + 1, 41):
        r, rd, rdd = law.evaluate(t)
        if any(abs(t - b) < 1e-3 for b in _kinks(law)):
            continue
        assert rd == pytest.approx((law.r(t + h) - law.r(t - h)) / (2 * h), abs=1e-6)
        rdp, rdm = law.evaluate(t + h)[1], law.evaluate(t - h)[1]
        assert rdd == pytest.approx((rdp - rdm) / (2 * h), abs=1e-4)
    assert law.r(0.0) == 0.0
    assert law.r(law.duration + 5) == pytest.approx(law.x_final)


def _kinks(law):
    if isinstance(law, PiecewisePolynomial):
        return law.breaks
    if isinstance(law, Trapezoidal):
        return [law.t_acc, law.t_acc + law.t_cruise, law.duration]
    return [law.duration]


def test_trapezoid_becomes_a_triangle_when_vmax_is_not_reached():
    law = Trapezoidal(1.0, v_max=10.0, a_max=1.0)
    assert law.t_cruise == 0.0 and law.duration == pytest.approx(2.0)
    assert law.evaluate(1.0)[1] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: PiecewisePolynomial([2, 1], [[0, 1], [0, 1]]), "not after"),
        (lambda: PiecewisePolynomial([1], [[0.5, 1]]), "start at 0"),
        (lambda: PiecewisePolynomial([1, 2], [[0, 1], [5, 1]]), "jumps"),
        (lambda: PiecewisePolynomial([1], []), "one 'until'"),
        (lambda: PiecewisePolynomial.from_config([{"until": 1}]), "exactly the keys"),
        (lambda: Trapezoidal(1.0, v_max=-1.0, a_max=1.0), "v_max"),
        (lambda: Linear(0.0, 1.0), "rate"),
    ],
)
def test_malformed_time_laws_are_rejected(build, match):
    with pytest.raises(PathError, match=match):
        build()
