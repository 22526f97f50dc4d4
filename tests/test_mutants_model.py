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


# ----------------------------------------------------------------------------- hardware
def test_encoder_quantizes_wheel_angles_to_one_count():
    """A 8-count encoder reads wheel angles in steps of 2 pi / 8."""
    from sheetsteer.model.hardware import SensorParams, Sensors
    from sheetsteer.model.state import N_STATE, S

    sensors = Sensors(SensorParams(encoder_counts_per_rev=8), 5e-4, 4)
    x = np.zeros(N_STATE)
    x[S.THETA1], x[S.THETA2] = 1.0, 0.3
    y = sensors.measure(0.0, x)
    assert y[S.THETA1] == pytest.approx(np.pi / 4, abs=1e-15)  # 1.0 rad -> one count
    assert y[S.THETA2] == 0.0  # 0.3 rad is under half a count


def test_steering_below_its_stop_is_not_saturated():
    from sheetsteer.model.hardware import ActuatorParams, Actuators
    from sheetsteer.model.state import N_STATE, S

    act = Actuators(ActuatorParams(steer_limit_deg=30.0), 10.0, 50.0)
    x = np.zeros(N_STATE)
    x[S.PHI1], x[S.PHI2] = np.radians(10.0), np.radians(-29.0)
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = 2.0
    u = np.array([0.0, 0.0, np.radians(100.0), np.radians(-100.0)])  # outward, within rate
    sat = np.zeros(4)
    act.saturated(u, x, 1.0, sat)
    np.testing.assert_array_equal(sat, [0.0, 0.0, 0.0, 0.0])
    x[S.PHI2] = np.radians(-30.0)  # at the stop, pushed further out
    act.saturated(u, x, 1.0, sat)
    np.testing.assert_array_equal(sat, [0.0, 1.0, 0.0, 0.0])


def test_a_wheel_at_its_speed_limit_is_not_accelerated_further():
    from sheetsteer.model.hardware import ActuatorParams, Actuators
    from sheetsteer.model.state import N_STATE, S

    act = Actuators(ActuatorParams(wheel_speed_limit_rad_s=100.0), 10.0, 50.0)
    x = np.zeros(N_STATE)
    x[S.THETA1_DOT], x[S.THETA2_DOT] = 100.0, 50.0
    dz = act.flow(0.0, np.concatenate([x, np.zeros(4)]), np.array([10.0, 10.0, 0.0, 0.0]))
    assert dz[S.THETA1_DOT] == 0.0  # at the limit and pushed outward: held
    assert dz[S.THETA2_DOT] == 10.0  # below it: the command acts
    dz = act.flow(0.0, np.concatenate([x, np.zeros(4)]), np.array([-10.0, 10.0, 0.0, 0.0]))
    assert dz[S.THETA1_DOT] == -10.0  # braking from the limit is allowed


def test_steering_at_its_stop_is_not_turned_further():
    from sheetsteer.model.hardware import ActuatorParams, Actuators
    from sheetsteer.model.state import N_STATE, S

    act = Actuators(ActuatorParams(steer_limit_deg=30.0), 10.0, 50.0)
    x = np.zeros(N_STATE)
    x[S.PHI1], x[S.PHI2] = np.radians(30.0), np.radians(-30.0)
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = 2.0
    out = np.radians([100.0, -100.0])  # both pushed further out
    dz = act.flow(0.0, np.concatenate([x, np.zeros(4)]), np.array([0.0, 0.0, *out]))
    np.testing.assert_array_equal(dz[[S.PHI1, S.PHI2]], [0.0, 0.0])
    dz = act.flow(0.0, np.concatenate([x, np.zeros(4)]), np.array([0.0, 0.0, *-out]))
    np.testing.assert_allclose(dz[[S.PHI1, S.PHI2]], -out)  # back inwards: allowed
