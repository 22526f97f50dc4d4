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
    from sheetsteer.model.state import N_STATE, S
    from sheetsteer.sensing.measurement import SensorParams, Sensors

    sensors = Sensors(SensorParams(encoder_counts_per_rev=8), 5e-4, 4)
    x = np.zeros(N_STATE)
    x[S.THETA1], x[S.THETA2] = 1.0, 0.3
    y = sensors.measure(0.0, x)
    assert y[S.THETA1] == pytest.approx(np.pi / 4, abs=1e-15)  # 1.0 rad -> one count
    assert y[S.THETA2] == 0.0  # 0.3 rad is under half a count


def test_steering_below_its_stop_is_not_saturated():
    from sheetsteer.model.actuators import ActuatorParams, Actuators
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
    from sheetsteer.model.actuators import ActuatorParams, Actuators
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
    from sheetsteer.model.actuators import ActuatorParams, Actuators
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


def test_actuated_plant_on_compliant_nips_follows_the_creep_balance():
    """Actuators.flow on the compliant contact: the sheet moves at the balanced speed.

    Straight steering, wheel speeds 2 and 1 rad/s, r = 10 mm, nips 2b = 100 mm apart.
    Without drag nothing needs to creep: the sheet moves as a differential drive,
    x' = r (w1 + w2) / 2 = 15 mm/s, the rigid plant's turn rate (eqs. 17-19).  With
    drag F = 0.2 N v / sqrt(v^2 + 1) (ContactParams), shared by two nips of creep
    stiffness c = 1 N/(mm/s) along the roll and friction limit 2 N, each nip carries
    F / 2 = c s / sqrt(1 + c s^2 / 4) (the saturated creep law, module doc of
    model/compliance.py) at its slip s, and the sheet moves at v = 15 - s (a hand
    calculation; the balance is solved to 1e-10 of its 23 N force scale).
    """
    from scipy.optimize import brentq

    from sheetsteer.model.actuators import ActuatorParams, Actuators
    from sheetsteer.model.compliance import CompliantContact, ContactParams
    from sheetsteer.model.state import N_STATE, S

    x = np.zeros(N_STATE)
    x[S.THETA1_DOT], x[S.THETA2_DOT] = 2.0, 1.0
    z = np.concatenate([x, np.zeros(4)])
    rigid = Actuators(ActuatorParams(), 10.0, 50.0).flow(0.0, z, np.zeros(4))
    assert rigid[S.X] == pytest.approx(15.0, rel=1e-12)
    free = CompliantContact(ContactParams(plant="compliant", drag_n=0.0, drag_rot_nmm_s=0.0),
                            10.0, 50.0)
    dz = Actuators(ActuatorParams(), 10.0, 50.0, contact=free).flow(0.0, z, np.zeros(4))
    np.testing.assert_allclose(dz[:3], [15.0, 0.0, rigid[S.PHI]], rtol=1e-12, atol=1e-12)
    assert np.abs(free.slip).max() < 1e-12  # the flow asked the contact for this state
    dragged = CompliantContact(ContactParams(plant="compliant", drag_rot_nmm_s=0.0), 10.0,
                               50.0)
    dz = Actuators(ActuatorParams(), 10.0, 50.0, contact=dragged).flow(0.0, z, np.zeros(4))

    def net(s):
        v = 15.0 - s
        return s / np.sqrt(1.0 + s * s / 4.0) - 0.1 * v / np.sqrt(v * v + 1.0)

    s = brentq(net, 0.0, 1.0, xtol=1e-15)
    assert 0.0998 < s < 0.1  # nearly F / 2 = 0.1 mm/s: the sheet is fast, the creep linear
    assert dz[S.X] == pytest.approx(15.0 - s, rel=1e-9)
    assert dz[S.Y] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(dz[[S.THETA1, S.THETA2]], [2.0, 1.0])
