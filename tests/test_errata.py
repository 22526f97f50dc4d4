"""Each erratum of docs/errata.md: the printed form against the derivation.

A test here transcribes a printed equation only to show where it departs from
the derived one (and that the corrected form agrees).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from numpy.testing import assert_allclose

from sheetsteer.model import symbolic as s
from sheetsteer.nips.automaton import SheetMode, SwitchingParams, build_automaton

x, y, phi, r, b = s.x, s.y, s.phi, s.r, s.b
c1, c2, s1, s2 = sp.cos(s.phi1), sp.cos(s.phi2), sp.sin(s.phi1), sp.sin(s.phi2)
xd, yd, pd, t1, t2 = s.x_dot, s.y_dot, s.phi_dot, s.theta1_dot, s.theta2_dot
SUBS = {x: 3.1, y: -4.2, phi: 0.05, r: 10.0, b: 50.0, s.phi1: 0.31, s.phi2: -0.22,
        xd: 12.0, yd: -3.0, pd: 0.07, t1: 2.5, t2: -1.7, s.phi1_dot: 0.4, s.phi2_dot: -0.9}


def num(expr):
    return float(sp.N(expr.subs(SUBS)))


def test_E01_eq10_uses_phi_dot_and_minus_b_minus_y_bracket():
    derived = s.constraints()[2]  # rolling at nip 1: v_A . i_1 - r theta1_dot
    printed = xd * c1 + yd * s1 + s.phi1_dot * (-b - y) * c1 - x * s1 - r * t1
    corrected = xd * c1 + yd * s1 + pd * (-(b - y) * c1 - x * s1) - r * t1
    assert sp.simplify(derived - corrected) == 0
    assert abs(num(derived - printed)) > 1e-3


def test_E02_eq11_uses_phi_dot_not_phi2_dot():
    derived = s.constraints()[3]
    printed = xd * c2 + yd * s2 + s.phi2_dot * ((b + y) * c2 - x * s2) - r * t2
    corrected = xd * c2 + yd * s2 + pd * ((b + y) * c2 - x * s2) - r * t2
    assert sp.simplify(derived - corrected) == 0
    assert abs(num(derived - printed)) > 1e-3


def test_E03_eq12_row4_has_cos_phi2_and_four_rows():
    A = s.pfaffian_matrix()
    assert A.shape == (4, 7)  # the printed right-hand side has 7 zeros for 4 rows
    assert sp.simplify(A[3, 0] - c2) == 0
    printed_row4 = sp.Matrix([[c1, s2, (b + y) * c2 - x * s2, 0, -r, 0, 0]])
    G = s.kinematic_basis()
    assert abs(num((printed_row4 * G)[0, 0])) > 1e-3  # printed row is not annihilated
    assert sp.simplify((A[3, :] * G)[0, 0]) == 0


def test_E04_eq26_and_B1_row6_E1_row3_need_r_over_2b():
    _, E1 = s.output_derivatives_q1()
    want = r / (2 * b) * sp.Matrix([[-c1, c2, s1 * t1, -s2 * t2]])
    assert sp.simplify(E1[2, :] - want) == sp.zeros(1, 4)
    printed_26 = sp.Matrix([[-c1, c2, s1 * t1, -s2 * t2]]) / (2 * b)  # lacks r
    printed_col4 = -r / 2 * s2 * t2  # B1 row 6 / E1 row 3, column 4
    assert abs(num(E1[2, 0] - printed_26[0])) > 1e-3
    assert abs(num(E1[2, 3] - printed_col4)) > 1e-3


def _paper_E1_wheel1():
    """E1 as the paper means it: y'' from wheel 1's lateral velocity, eq. (25), corrected."""
    return sp.Matrix([
        [r / 2 * c1 * (1 + y / b), r / 2 * c2 * (1 - y / b), -r / 2 * t1 * s1 * (1 + y / b),
         -r / 2 * t2 * s2 * (1 - y / b)],
        [r * s1 - x * r / (2 * b) * c1, x * r / (2 * b) * c2,
         r * t1 * c1 + x * r / (2 * b) * t1 * s1, -x * r / (2 * b) * t2 * s2],
        [-r / (2 * b) * c1, r / (2 * b) * c2, r / (2 * b) * s1 * t1, -r / (2 * b) * s2 * t2],
        [r * s1, -r * s2, r * c1 * t1, -r * c2 * t2]])


def test_E05_B1_row2_col4_and_row4_col4_sign():
    Ew = _paper_E1_wheel1()
    # B1 row 2 col 4 prints "-(xr/2b) x11 sin(x13) u4": the correct entry has no x, no u4
    assert sp.simplify(Ew[0, 3] + r / 2 * t2 * s2 * (1 - y / b)) == 0
    printed_r4c4 = x * r / (2 * b) * t2 * s2  # B1 row 4 column 4, printed with a + sign
    assert sp.simplify(Ew[1, 3] + printed_r4c4) == 0  # correct = -printed


def test_E06_E1_row2_col2_repeats_col3():
    Ew = _paper_E1_wheel1()
    printed_r2c2 = r * t1 * c1 + r * x / (2 * b) * t1 * s1  # = the printed column 3
    assert sp.simplify(printed_r2c2 - Ew[1, 2]) == 0
    assert abs(num(Ew[1, 1] - printed_r2c2)) > 1e-3


def test_E07_lateral_velocity_eq18_vs_eq25_differ_by_half_delta():
    # the plant uses eq. (18), the mean of the wheels' lateral velocities; the paper's
    # eq. (25) differentiates wheel 1's; they differ by delta/2, so E1 row 2 differs by
    # half of row 4 (d delta/dt)
    _, E1 = s.output_derivatives_q1()
    Ew = _paper_E1_wheel1()
    assert sp.simplify(Ew[1, :] - (E1[1, :] + E1[3, :] / 2)) == sp.zeros(1, 4)
    lat_w1 = r * t1 * s1 + pd * x  # wheel 1: y_dot - phi_dot x = r theta1_dot sin phi1
    mean = s.sheet_twist()[1]
    diff = sp.simplify((lat_w1 - mean).subs(pd, s.sheet_twist()[2]))
    assert sp.simplify(diff - s.constraint_error() / 2) == 0


def test_E08_printed_E1_inverse_entries():
    """Every entry of the printed E1^-1 (with theta -> theta_dot) against a numeric inverse.

    Only ie44 is wrong beyond the theta/theta_dot slip: its sign.
    """
    vals = {x: 3.1, y: -4.2, r: 10.0, b: 50.0, s.phi1: 0.31, s.phi2: -0.22, t1: 2.5, t2: -1.7}
    Ew = np.array(_paper_E1_wheel1().subs(vals).evalf(), dtype=float)
    inv = np.linalg.inv(Ew)
    X, Y, R, B = 3.1, -4.2, 10.0, 50.0
    C1, C2, S1, S2, T1, T2 = (math.cos(0.31), math.cos(-0.22), math.sin(0.31), math.sin(-0.22),
                              2.5, -1.7)
    D = R * C1 * C2
    printed = np.array([
        [C2 * (1 - S1**2) / D, C1 * C2 * S1 / D,
         ((-B + Y) * C2 + S1 * (-X * C1 * C2 + B * C2 * S1 - Y * C2 * S1)) / D, 0.0],
        [C2 / R, S2 / R, (B * C2 + Y * C2 - X * S2) / R, -S2 / R],
        [-C2 * S1 / (R * T1 * C2), C1 * C2 / (R * T1 * C2),
         (-X * C1 * C2 + B * C2 * S1 - Y * C2 * S1) / (R * T1 * C2), 0.0],
        [-S2 / (R * T2), C2 / (R * T2), (-X * C2 - B * S2 - Y * S2) / (R * T2), C2 / (R * T2)]])
    ok = np.isclose(printed, inv, rtol=1e-10, atol=1e-14)
    expected_ok = np.ones((4, 4), bool)
    expected_ok[3, 3] = False
    assert (ok == expected_ok).all()
    assert_allclose(-printed[3, 3], inv[3, 3], rtol=1e-12)


def test_E09_eq43_omega_sign_and_sheet_frame_unicycle():
    # eq. (19) at zero steering: phi_dot = r/(2b)(theta2_dot - theta1_dot)
    phid0 = s.sheet_twist()[2].subs({s.phi1: 0, s.phi2: 0})
    printed_omega = r / (2 * b) * (t1 - t2)
    assert sp.simplify(phid0 + printed_omega) == 0  # opposite sign
    # ... but it is exactly the turn rate of the nip pair seen from the sheet
    assert sp.simplify(s.nip_pair_unicycle()[1] - printed_omega) == 0
    # the sheet itself is not a world-frame unicycle: eq. (44) fails for it
    tw = s.sheet_twist().subs({s.phi1: 0, s.phi2: 0})
    eq44 = tw[0] * sp.sin(phi) - tw[1] * sp.cos(phi)
    assert abs(num(eq44)) > 1e-3
    assert s.nip_pair_lateral_speed() == 0  # the nip pair's own constraint holds


def test_E10_eq22_singular_at_sin_phi2_zero_but_spans_same_space():
    Gp = s.kinematic_basis_paper()
    G = s.kinematic_basis()
    pts = {x: 3.1, y: -4.2, r: 10.0, b: 50.0, s.phi1: 0.31, s.phi2: -0.22}
    gp = np.array(Gp[:, 0].subs(pts).evalf(), dtype=float).ravel()
    g = np.array(G[:, 0].subs(pts).evalf(), dtype=float).ravel()
    k = gp[3] / g[3]
    assert_allclose(gp, k * g, rtol=1e-12)  # same direction
    assert sp.limit(Gp[4, 0].subs(s.phi1, 0.3), s.phi2, 0, "+") == sp.oo


def test_E11_guards_use_wheel_speed_magnitudes_and_corrected_edges():
    from sheetsteer.nips.automaton import guard_wheels_fast, guard_wheels_slow

    aut = build_automaton(SwitchingParams())
    pairs = {(e.source, e.target) for e in aut.edges}
    q1, q2, q3, q4 = SheetMode.Q1, SheetMode.Q2, SheetMode.Q3, SheetMode.Q4
    # the text's and guards' edges (q3->q1, q1->q4), not the printed E's (q2->q4, q3->q2)
    assert {(q3, q1), (q1, q2), (q2, q1), (q1, q4)} <= pairs
    assert (q2, q4) not in pairs and (q3, q2) not in pairs
    xs = np.zeros(9)
    xs[5], xs[6] = -3.0, -3.0  # fast, backwards: a signed test would call this "slow"
    assert guard_wheels_slow(0.0, xs, _system()) < 0
    assert guard_wheels_fast(0.0, xs, _system()) > 0


def test_E12_q1_to_q4_guard_uses_abs_y_and_skew():
    from sheetsteer.nips.automaton import guard_aligned
    from sheetsteer.problem import system_of
    from sheetsteer.scenario import paper_scenario

    sysm = _system()
    xs = np.zeros(9)
    t = system_of(paper_scenario()).reference.t_lateral_done + 2.0
    xs[1] = -5.0  # y far below zero: the printed "y <= y_min" would fire here
    assert guard_aligned(t, xs, sysm) < 0
    xs[1] = 0.0
    xs[2] = math.radians(1.0)  # aligned laterally but skewed
    assert guard_aligned(t, xs, sysm) < 0
    xs[2] = 0.0
    assert guard_aligned(t, xs, sysm) > 0


def _system():
    from sheetsteer.problem import system_of
    from sheetsteer.scenario import paper_scenario

    return system_of(paper_scenario()).packed


@pytest.mark.parametrize("name", ["x_dot", "y_dot", "phi_dot", "delta"])
def test_E13_state_vector_redundancy(name):
    """The 13/14-entry state vectors carry x_dot, y_dot, phi_dot, delta, which are functions
    of the wheel speeds and steering; the minimal state has 9 entries and they are outputs."""
    from sheetsteer.model.state import STATE_LABELS

    assert name not in STATE_LABELS
    assert len(STATE_LABELS) == 9
