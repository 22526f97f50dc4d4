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
