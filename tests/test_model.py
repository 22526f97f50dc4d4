"""The derived model: identities, singularities, and numeric == symbolic."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sheetsteer.model import _generated as gen
from sheetsteer.model import codegen, numeric
from sheetsteer.model import symbolic as s
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import N_STATE, S

MECH = MechanismParams(r_mm=10.0, b_mm=50.0)
RNG = np.random.default_rng(20261212)


def random_states(n: int, rng=RNG) -> np.ndarray:
    """Random plant states over a generous range (+-30 mm, +-pi steering, +-20 rad/s)."""
    xs = np.zeros((n, N_STATE))
    xs[:, S.X] = rng.uniform(-30, 30, n)
    xs[:, S.Y] = rng.uniform(-30, 30, n)
    xs[:, S.PHI] = rng.uniform(-0.5, 0.5, n)
    xs[:, S.THETA1_DOT] = rng.uniform(-20, 20, n)
    xs[:, S.THETA2_DOT] = rng.uniform(-20, 20, n)
    xs[:, S.PHI1] = rng.uniform(-math.pi, math.pi, n)
    xs[:, S.PHI2] = rng.uniform(-math.pi, math.pi, n)
    return xs


def args_of(xs, mech=MECH):
    return (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], mech.r_mm, mech.b_mm)


def test_null_space_basis_annihilates_constraints_at_1000_states():
    # tolerance: entries of A and G are O(b) = O(50); 1e-12 absolute on their product
    # is ~1e2 ulps of the largest terms
    for xs in random_states(1000):
        A = numeric.pfaffian_matrix(xs, MECH)
        G = numeric.kinematic_basis(xs, MECH)
        assert np.abs(A @ G).max() <= 1e-12


@settings(max_examples=200, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.2, 3.2), st.floats(-3.2, 3.2),
       st.floats(1.0, 30.0), st.floats(5.0, 200.0))
def test_null_space_property(x, y, p1, p2, r, b):
    mech = MechanismParams(r_mm=r, b_mm=b)
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.Y], xs[S.PHI1], xs[S.PHI2] = x, y, p1, p2
    A = numeric.pfaffian_matrix(xs, mech)
    G = numeric.kinematic_basis(xs, mech)
    scale = max(1.0, np.abs(A).max()) * max(1.0, np.abs(G).max())
    assert np.abs(A @ G).max() <= 1e-13 * scale


def test_null_space_rank_drops_only_at_zero_steering():
    # G's first column vanishes iff the two lateral constraints coincide
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.Y] = 3.0, -2.0
    G0 = numeric.kinematic_basis(xs, MECH)
    assert np.abs(G0[:, 0]).max() == 0.0
    A0 = numeric.pfaffian_matrix(xs, MECH)
    assert np.linalg.matrix_rank(A0) == 3
    xs[S.PHI1] = 0.1
    assert np.linalg.matrix_rank(numeric.pfaffian_matrix(xs, MECH)) == 4


def test_kinematics_satisfy_all_four_constraints_when_delta_is_zero():
    for xs in random_states(500):
        if abs(math.sin(xs[S.PHI2])) < 0.05:
            continue
        xs = xs.copy()
        # eq. (20): choose theta2_dot so that delta = 0
        xs[S.THETA2_DOT] = xs[S.THETA1_DOT] * math.sin(xs[S.PHI1]) / math.sin(xs[S.PHI2])
        assert abs(numeric.constraint_error(xs, MECH)) <= 1e-9
        tw = numeric.sheet_twist(xs, MECH)
        p_dot = np.array([*tw, xs[S.THETA1_DOT], xs[S.THETA2_DOT], 0.3, -0.7])
        res = numeric.pfaffian_matrix(xs, MECH) @ p_dot
        assert np.abs(res).max() <= 1e-9 * max(1.0, np.abs(p_dot).max())


def test_constraint_residual_is_half_delta_lateral_slip():
    # derived: A(p) p_dot = (delta/2) (-cos phi1, cos phi2, -sin phi1, sin phi2)
    for xs in random_states(300):
        tw = numeric.sheet_twist(xs, MECH)
        p_dot = np.array([*tw, xs[S.THETA1_DOT], xs[S.THETA2_DOT], 0.0, 0.0])
        res = numeric.pfaffian_matrix(xs, MECH) @ p_dot
        d = numeric.constraint_error(xs, MECH)
        p1, p2 = xs[S.PHI1], xs[S.PHI2]
        expect = 0.5 * d * np.array([-math.cos(p1), math.cos(p2), -math.sin(p1), math.sin(p2)])
        assert_allclose(res, expect, atol=1e-10)


def test_twist_is_least_squares_and_equals_eqs_17_to_19():
    tw = s.sheet_twist()
    r, b, x, y = s.r, s.b, s.x, s.y
    c1, c2, s1, s2 = sp.cos(s.phi1), sp.cos(s.phi2), sp.sin(s.phi1), sp.sin(s.phi2)
    t1, t2 = s.theta1_dot, s.theta2_dot
    eq17 = r / 2 * (c1 * (1 + y / b) * t1 + c2 * (1 - y / b) * t2)
    eq18 = r / 2 * ((s1 - x / b * c1) * t1 + (s2 + x / b * c2) * t2)
    eq19 = r / (2 * b) * (-c1 * t1 + c2 * t2)
    for got, want in zip(tw, (eq17, eq18, eq19), strict=True):
        assert sp.simplify(got - want) == 0


def test_q1_decoupling_singular_exactly_at_zero_wheel_speed():
    det1, _ = s.decoupling_determinants()
    assert sp.simplify(det1 - s.r**4 * s.theta1_dot * s.theta2_dot / (2 * s.b)) == 0
    xs = random_states(1)[0]
    for k in (S.THETA1_DOT, S.THETA2_DOT):
        z = xs.copy()
        z[k] = 0.0
        _, E1 = numeric.decoupling_q1(z, MECH)
        assert abs(np.linalg.det(E1)) <= 1e-9
    for xs in random_states(200):
        _, E1 = numeric.decoupling_q1(xs, MECH)
        want = MECH.r_mm**4 * xs[S.THETA1_DOT] * xs[S.THETA2_DOT] / (2 * MECH.b_mm)
        assert_allclose(np.linalg.det(E1), want, rtol=1e-9, atol=1e-6)


def test_q2_decoupling_singular_exactly_on_the_printed_condition():
    _, det2 = s.decoupling_determinants()
    cond = sp.sin(s.phi1 + s.phi2) - (s.y / s.b) * sp.sin(s.phi1 - s.phi2)
    assert sp.simplify(det2 + s.r**2 / 2 * cond) == 0
    # numerically, at points placed exactly on cond = 0 (phi2 solved from phi1, y)
    for xs in random_states(50):
        _, E2 = numeric.decoupling_q2(xs, MECH)
        assert_allclose(np.linalg.det(E2), -MECH.r_mm**2 / 2 * numeric.q2_conditioning(xs, MECH),
                        rtol=1e-9, atol=1e-9)
    xs = np.zeros(N_STATE)
    xs[S.Y], xs[S.PHI1] = 7.0, 0.3
    # sin(p1+p2) = (y/b) sin(p1-p2)  <=>  tan p2 = -tan p1 (1 - y/b)/(1 + y/b)
    yb = xs[S.Y] / MECH.b_mm
    xs[S.PHI2] = math.atan(-math.tan(xs[S.PHI1]) * (1 - yb) / (1 + yb))
    assert abs(numeric.q2_conditioning(xs, MECH)) <= 1e-15
    _, E2 = numeric.decoupling_q2(xs, MECH)
    assert abs(np.linalg.det(E2)) <= 1e-12


def test_decoupling_q1_matches_finite_differences_of_the_plant():
    # (x'', y'', phi'', delta') along the plant flow, by central differences in time
    h = 1e-6
    for xs in random_states(20):
        u = RNG.uniform(-5, 5, 4)
        C1, E1 = numeric.decoupling_q1(xs, MECH)
        pred = C1 + E1 @ u

        def first(z):
            tw = numeric.sheet_twist(z, MECH)
            return np.array([*tw, numeric.constraint_error(z, MECH)])

        f = numeric.plant_flow(0.0, xs, u, MECH)
        fd = (first(xs + h * f) - first(xs - h * f)) / (2 * h)
        assert_allclose(pred, fd, rtol=1e-6, atol=1e-5)


NAMES = list(s.generated_expressions())


@pytest.mark.parametrize("name", NAMES)
def test_generated_functions_agree_with_symbolic(name):
    expr = s.generated_expressions()[name]
    args = s.SPECIAL_ARGS.get(name, s.ARGS)
    f_sym = sp.lambdify(args, list(expr), modules="math")
    f_gen = getattr(gen, name)
    for xs in random_states(50):
        if args is s.ARGS:
            vals = args_of(xs)
        elif args is s.EDGE_ARGS:  # a sensor line somewhere within +-100 mm, A4's half width
            vals = (xs[S.X], xs[S.Y], xs[S.PHI], 300.0 * xs[S.PHI1], 105.0)
        elif args is s.UNICYCLE_ARGS:
            vals = (xs[S.X], xs[S.PHI1], MECH.r_mm, MECH.b_mm)
        else:  # the force balance's: the state's own, and forces or stiffnesses of +-3
            known = dict(zip(s.ARGS, args_of(xs), strict=True))
            vals = tuple(known[a] if a in known else RNG.uniform(-3.0, 3.0) for a in args)
        want = np.array(f_sym(*vals), dtype=float).reshape(-1)
        got = np.array(f_gen(*vals), dtype=float)
        assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_generated_module_is_up_to_date():
    """The committed numeric module is exactly what the derivation prints today."""
    assert codegen.TARGET.read_text() == codegen.render(), (
        "run `python -m sheetsteer.model.codegen` and commit the result")


def test_plant_flow_matches_symbolic_f_plus_B_u():
    f, B = s.drift_and_input_matrix()
    u = sp.Matrix(s.INPUT)
    sym = sp.lambdify([*s.STATE, *s.INPUT, s.r, s.b], list(f + B * u), modules="math")
    for xs in random_states(30):
        uu = RNG.uniform(-3, 3, 4)
        got = numeric.plant_flow(0.0, xs, uu, MECH)
        want = np.array(sym(*xs, *uu, MECH.r_mm, MECH.b_mm), dtype=float).reshape(-1)
        assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_nip_pair_is_a_unicycle_on_the_sheet():
    assert s.nip_pair_lateral_speed() == 0
    vw = s.nip_pair_unicycle()
    assert sp.simplify(vw[0] + s.r * (s.theta1_dot + s.theta2_dot) / 2) == 0
    assert sp.simplify(vw[1] - s.r * (s.theta1_dot - s.theta2_dot) / (2 * s.b)) == 0
    inv = s.wheels_from_unicycle()
    back = vw.subs({s.theta1_dot: inv[0], s.theta2_dot: inv[1]})
    assert sp.simplify(back[0] - s.v_uni) == 0 and sp.simplify(back[1] - s.w_uni) == 0


@pytest.mark.parametrize("kw", [dict(r_mm=0.0), dict(r_mm=-1.0), dict(b_mm=0.0),
                                dict(b_mm=float("nan")), dict(r_mm=float("inf"))])
def test_mechanism_rejects_bad_geometry(kw):
    name = next(iter(kw))
    with pytest.raises(ValueError, match=name):
        MechanismParams(**kw)


@pytest.mark.parametrize("q", [1, 2])
def test_generated_decoupling_inverses_invert(q):
    """E^-1 E = I at random states (the laws use the closed-form inverse, no solve)."""
    dec, inv, n = {1: (gen.decoupling_q1, gen.inverse_decoupling_q1, 4),
                   2: (gen.decoupling_q2, gen.inverse_decoupling_q2, 2)}[q]
    for xs in random_states(50):
        E = np.array(dec(*args_of(xs))).reshape(n, n)
        Einv = np.array(inv(*args_of(xs))).reshape(n, n)
        assert_allclose(Einv @ E, np.eye(n), atol=1e-9 * np.linalg.cond(E))


@pytest.mark.parametrize("solver", ["spd_solve3", "spd_solve3_adjugate"])
def test_spd_solve3_is_numpys_solve_and_refuses_an_indefinite_matrix(solver):
    """numeric.spd_solve3 (the force balance's Newton steps and the acquisition's
    Gauss-Newton steps) against numpy.linalg.solve on random SPD matrices, condition
    numbers up to ~1e6; NaNs for a matrix that is not positive definite.  The same for
    spd_solve3_adjugate (the Newton steps' shorter chain)."""
    from sheetsteer.model import numeric

    spd_solve3 = getattr(numeric, solver)

    rng = np.random.default_rng(11)
    for _ in range(200):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        a = q @ np.diag(10.0 ** rng.uniform(-3, 3, 3)) @ q.T
        b = rng.normal(size=3)
        x = spd_solve3(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2], *b)
        np.testing.assert_allclose(a @ np.array(x), b, rtol=0, atol=1e-8 * np.abs(b).max()
                                   * np.linalg.cond(a))
    assert all(math.isnan(v) for v in spd_solve3(1.0, 2.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0))
    assert all(math.isnan(v) for v in spd_solve3(1.0, 0.0, 0.0, 1.0, 0.0, -1.0, 1.0, 1.0, 1.0))
    assert all(math.isnan(v) for v in spd_solve3(-1.0, 0.0, 0.0, -1.0, 0.0, 1.0, 1.0, 1.0, 1.0))
