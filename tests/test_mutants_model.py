"""Tests of the model that mutation testing showed missing.

Each checks a defining property of the derived model against a fact stated
independently of the code (the paper's printed equation, the definition of a
null-space basis), not against the code's own output.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from sheetsteer.model import symbolic as s


def _at(expr: sp.Matrix, point: dict) -> np.ndarray:
    return np.array(expr.subs(point).evalf(), dtype=float)


@pytest.mark.parametrize("point", [
    {"x": 3.1, "y": -4.2, "phi1": 0.31, "phi2": -0.22},
    {"x": -12.0, "y": 7.5, "phi1": -0.05, "phi2": 0.4},
])
def test_paper_basis_eq22_is_a_null_space_basis_as_printed(point):
    """Eq. (22): G_p = [g1, e(phi1_dot), e(phi2_dot)] with A(p) G_p = 0 and rank 3."""
    sym = {getattr(s, k): v for k, v in point.items()}
    sym.update({s.r: 10.0, s.b: 50.0})
    Gp = s.kinematic_basis_paper()
    assert Gp.shape == (7, 3)
    # the steering-rate columns are unit vectors on phi1_dot and phi2_dot (p_dot order
    # x_dot, y_dot, phi_dot, theta1_dot, theta2_dot, phi1_dot, phi2_dot)
    assert list(s.P_DOT[5:]) == [s.phi1_dot, s.phi2_dot]
    assert Gp[:, 1] == sp.Matrix([0, 0, 0, 0, 0, 1, 0])
    assert Gp[:, 2] == sp.Matrix([0, 0, 0, 0, 0, 0, 1])
    # g1 moves theta1_dot at unit rate and theta2_dot by eq. (20), the steering not at all
    g1 = _at(Gp[:, 0], sym).ravel()
    assert g1[3] == 1.0 and g1[5] == 0.0 and g1[6] == 0.0
    assert g1[4] == pytest.approx(np.sin(point["phi1"]) / np.sin(point["phi2"]), rel=1e-12)
    A = _at(s.pfaffian_matrix(), sym)
    G = _at(Gp, sym)
    np.testing.assert_allclose(A @ G, 0.0, atol=1e-12)
    assert np.linalg.matrix_rank(G) == 3
