"""Tests written against the survivors of the control package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: the exactness of
quintic Hermite interpolation on quintics, and the parameter a refusal names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.control.plan_reference import _hermite5
from sheetsteer.control.references import Reference, ReferenceParams

# a quintic with no zero coefficient, so that every basis function's every term matters
QUINTIC = np.polynomial.Polynomial([0.7, -1.3, 2.1, -0.4, 3.3, -1.9])


@pytest.mark.parametrize("h", [1.0, 0.25])
def test_the_quintic_hermite_cell_reproduces_a_quintic_with_its_derivatives(h):
    # the quintic Hermite interpolant through (f, f', f'') at both ends of a cell is
    # unique among quintics, so on a quintic it is the quintic itself: value, slope and
    # curvature everywhere in the cell (in real time, t = s h)
    p, dp, ddp = QUINTIC, QUINTIC.deriv(1), QUINTIC.deriv(2)
    ends = (p(0.0), dp(0.0), ddp(0.0), p(h), dp(h), ddp(h))
    for s in (0.0, 0.2, 0.5, 0.73, 1.0):
        val, der, acc = _hermite5(s, h, *ends)
        t = s * h
        assert val == pytest.approx(p(t), rel=1e-12, abs=1e-12)
        assert der == pytest.approx(dp(t), rel=1e-12, abs=1e-12)
        assert acc == pytest.approx(ddp(t), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("which", ["x0", "y0", "phi0"])
def test_a_reference_from_a_non_finite_start_names_the_coordinate(which):
    start = {"x0": -5.0, "y0": 2.0, "phi0": 0.01, which: math.nan}
    with pytest.raises(ValueError, match=rf"^{which} must be a finite number"):
        Reference.build(start["x0"], start["y0"], start["phi0"], (-10.0, 2.0, 0.01),
                        ReferenceParams(), 50.0)


def _table(speed=0.0):
    """A 3-knot table (dt = 0.1 s, t_end = 0.2 s) of x = t^2, y = 1 - t, phi = t^3 with
    theta1_dot reversing after the first knot (+1, -1, -1 rad/s)."""
    from sheetsteer.control import plan_reference as tab

    n, dt = 3, 0.1
    p = np.zeros(tab.HEADER + n * tab.N_COLS)
    p[:tab.HEADER] = n, dt, (n - 1) * dt, speed, math.inf
    for k in range(n):
        t, row = k * dt, tab.HEADER + k * tab.N_COLS
        for col, f in ((tab.COL_X, (t * t, 2 * t, 2.0)), (tab.COL_Y, (1 - t, -1.0, 0.0)),
                       (tab.COL_PHI, (t ** 3, 3 * t * t, 6 * t))):
            p[row + col:row + col + 4] = f[0], f[1], f[2], f[2]  # f, f', f''-, f''+
        p[row + tab.COL_WHEEL] = 1.0 if k == 0 else -1.0
    return p


def test_the_tabulated_reference_is_exact_on_polynomials_and_held_at_its_end():
    from sheetsteer.control.plan_reference import tabulated_reference_at

    p = _table()
    # inside: the quintic Hermite cells reproduce t^2, 1 - t and t^3 with their derivatives
    for t in (0.05, 0.15):
        want = (t * t, 2 * t, 2.0, 1 - t, -1.0, 0.0, t ** 3, 3 * t * t, 6 * t)
        np.testing.assert_allclose(tabulated_reference_at(t, p, 0), want, rtol=1e-12,
                                   atol=1e-15)
    # from t_end on: the last knot, at rest (module doc), t = t_end included
    for t in (0.2, 0.3):
        np.testing.assert_allclose(tabulated_reference_at(t, p, 0),
                                   (0.04, 0, 0, 0.8, 0, 0, 0.008, 0, 0), atol=1e-15)


def test_the_tables_stop_time_is_halfway_from_the_last_reversal_to_the_end():
    from sheetsteer.control.plan_reference import table_stop_time

    # theta1_dot changes sign between t = 0 and 0.1 s: t_stop = (0.1 + 0.2) / 2
    assert table_stop_time(_table(), 0) == pytest.approx(0.15, rel=1e-15)
    assert table_stop_time(_table(speed=500.0), 0) == math.inf  # on the fly: never


def test_a_rest_to_rest_references_travel_starts_at_zero_and_covers_the_x_error():
    ref = Reference.build(-5.0, 2.0, 0.01, (-10.0, 2.0, 0.01), ReferenceParams(), 50.0)
    assert ref.travel_at(0.0) == 0.0
    assert ref.travel_at(100.0) >= 5.0 - 1e-9  # int |x'| >= |x_T - x0| = 5 mm


def test_the_fly_law_packs_the_scaled_gains_and_the_linear_range_creep():
    from sheetsteer.control.gains import GainParams
    from sheetsteer.control.precision import fly_gains, fly_terms
    from sheetsteer.scenario import on_the_fly_scenario, paper_scenario

    sc = on_the_fly_scenario(500.0, plant="compliant", control_rate_hz=2000.0,
                             fly_law="precision")
    gains, creep = fly_terms(sc, GainParams())
    assert gains == fly_gains(GainParams())
    # in the linear creep range the steady creep is D / (2 c_long): 0.1 mm/s by default
    c = sc.contact
    assert creep == pytest.approx(c.drag_n / (2 * c.creep_long_n_per_mm_s), rel=2e-3)
    assert creep == pytest.approx(0.1, rel=2e-3)
    rest = paper_scenario(fly_law="precision")  # rest to rest: the law does not act
    assert fly_terms(rest, GainParams()) == (GainParams(), 0.0)
