"""Tests with teeth for the model and the control laws (issue 7).

Each test checks the code against a fact obtained independently of it: a hand
calculation, an analytic solution of the designed error dynamics, or a rate
that follows from the gains.  None compares the code with itself.  The comment
of each test names the breakage it was seen to catch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from sheetsteer import paper_scenario
from sheetsteer.control import kanayama
from sheetsteer.control.feedback_linearization import normal_mode_kernel
from sheetsteer.control.kanayama import kanayama_law
from sheetsteer.control.singular_speed import singular_speed_kernel
from sheetsteer.model import _generated as gen
from sheetsteer.model import numeric
from sheetsteer.model import symbolic as sym
from sheetsteer.model.compliance import (
    CompliantContact,
    ContactParams,
    _contact_terms,
    _stiffness,
)
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import N_STATE, S
from sheetsteer.nips.automaton import flow_q1, flow_q2, flow_q3, flow_q4
from sheetsteer.problem import system_of

R, B = 10.0, 50.0
MECH = MechanismParams(r_mm=R, b_mm=B)
RNG = np.random.default_rng(7)


# --- the null-space basis G(p), in the derivation ------------------------------------
def hand_pfaffian(x, y, p1, p2, r=R, b=B):
    """A(p) written out by hand from the contact velocities (eqs. 8-11, corrected).

    The sheet's point under nip k at (0, +-b) moves with
    (x' - phi' (P_y - y), y' + phi' (P_x - x)); its component across the wheel,
    j_k = (-s_k, c_k), vanishes, and along it, i_k = (c_k, s_k), equals r theta_k'.
    Columns: x', y', phi', theta1', theta2', phi1', phi2'.
    """
    c1, s1, c2, s2 = math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2)
    return np.array([
        [-s1, c1, s1 * (b - y) - c1 * x, 0, 0, 0, 0],
        [-s2, c2, s2 * (-b - y) - c2 * x, 0, 0, 0, 0],
        [c1, s1, -c1 * (b - y) - s1 * x, -r, 0, 0, 0],
        [c2, s2, -c2 * (-b - y) - s2 * x, 0, -r, 0, 0],
    ])


@pytest.fixture(scope="module")
def derived_basis():
    """G(p) straight from the SymPy derivation (not the generated module)."""
    return sp.lambdify(sym.ARGS, sym.kinematic_basis(), "numpy")


def random_steered_poses(n):
    """Poses away from phi1 = phi2 = 0 (mod pi), where G loses a column by design (E10)."""
    out = []
    while len(out) < n:
        x, y = RNG.uniform(-40, 40, 2)
        p1, p2 = RNG.uniform(-math.pi, math.pi, 2)
        if abs(math.sin(p1)) + abs(math.sin(p2)) > 0.1:
            out.append((x, y, p1, p2))
    return out


@pytest.mark.parametrize("source", ["derivation", "generated"])
def test_null_space_basis_has_rank_3_and_annihilates_the_hand_written_A(source,
                                                                        derived_basis):
    """Full column rank 3 and A(p) G(p) = 0 with A typed by hand.

    Catches: a zero column in ``symbolic.kinematic_basis`` (rank 2), and a wrong
    twist or wheel-speed row of its first column (A G != 0).  Tolerances: entries are
    O(b) = O(50), so 1e-10 on A G is ~1e4 ulps; the rank is read from the singular
    values, the smallest of which is >= 1e-3 of the largest at these poses.
    """
    for x, y, p1, p2 in random_steered_poses(200):
        if source == "derivation":
            G = np.array(derived_basis(x, y, 0.3, 1.0, 2.0, p1, p2, R, B), dtype=float)
        else:
            xs = np.zeros(N_STATE)
            xs[S.X], xs[S.Y], xs[S.PHI], xs[S.PHI1], xs[S.PHI2] = x, y, 0.3, p1, p2
            G = numeric.kinematic_basis(xs, MECH)
        assert G.shape == (7, 3)
        assert np.abs(hand_pfaffian(x, y, p1, p2) @ G).max() <= 1e-10
        sv = np.linalg.svd(G, compute_uv=False)
        assert sv[-1] >= 1e-3 * sv[0], (x, y, p1, p2, sv)


# --- the creep law's anisotropy --------------------------------------------------------
C_LONG, C_LAT, F_MAX = 1.0, 0.3, 2.0


@pytest.mark.parametrize("steer", [0.0, 0.4, -1.1, 2.5])
def test_creep_force_along_and_across_the_roller_by_hand(steer):
    """A slip along the roller pushes back with c_long * s, across with c_lat * s.

    Small slip (1e-3 mm/s): the saturation factor 1/sqrt(1 + q/a) is 1 - 1.3e-7, so
    rtol 1e-6.  Large slip (1e6 mm/s): the force tends to F_max along and
    F_max sqrt(c_lat/c_long) across (the friction ellipse), within 1e-6.
    Catches: c_long and c_lat swapped in ``_stiffness``.
    """
    C = _stiffness(steer, C_LONG, C_LAT)
    a = F_MAX**2 / C_LONG
    along = np.array([math.cos(steer), math.sin(steer)])
    across = np.array([-math.sin(steer), math.cos(steer)])
    for eps in (1e-3, -1e-3):
        _, grad, _ = _contact_terms(eps * along, C, a)
        assert_allclose(-grad, -C_LONG * eps * along, rtol=1e-6, atol=1e-15)
        _, grad, _ = _contact_terms(eps * across, C, a)
        assert_allclose(-grad, -C_LAT * eps * across, rtol=1e-6, atol=1e-15)
    _, grad, _ = _contact_terms(1e6 * along, C, a)
    assert np.linalg.norm(grad) == pytest.approx(F_MAX, rel=1e-6)
    _, grad, _ = _contact_terms(1e6 * across, C, a)
    assert np.linalg.norm(grad) == pytest.approx(F_MAX * math.sqrt(C_LAT / C_LONG), rel=1e-6)


@pytest.mark.parametrize("alpha_deg", [10.0, 30.0, 60.0])
def test_creep_balance_with_toed_in_nips_by_hand(alpha_deg):
    """Nips steered +alpha and -alpha, both wheels at r theta' = 20 mm/s, no drag.

    By the mirror symmetry about the x axis the sheet moves straight along x at V and
    each nip's x force vanishes on its own:  c_long (s.i) cos(a) - c_lat (s.j) sin(a) = 0
    with s.i = V cos a - r theta', s.j = -V sin a, so (whatever the saturation factor)

        V = r theta' c_long cos a / (c_long cos^2 a + c_lat sin^2 a).

    With c_long and c_lat swapped V changes by a factor up to 3 (alpha = 60 deg).
    Catches: the stiffnesses swapped anywhere on the way from ContactParams to the
    balance (the whole ``CompliantContact`` path).  rtol 1e-8: the Newton solve stops
    at 1e-10 of the force scale.
    """
    a = math.radians(alpha_deg)
    p = ContactParams(plant="compliant", creep_long_n_per_mm_s=C_LONG,
                      creep_lat_n_per_mm_s=C_LAT, friction_limit_n=F_MAX, drag_n=0.0)
    cc = CompliantContact(p, R, B)
    xs = np.zeros(N_STATE)
    xs[S.X] = 7.0
    xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = 2.0
    xs[S.PHI1], xs[S.PHI2] = a, -a
    tw, _ = cc.solve(0.0, xs)
    v_hand = R * 2.0 * C_LONG * math.cos(a) / (C_LONG * math.cos(a)**2 + C_LAT * math.sin(a)**2)
    assert tw[0] == pytest.approx(v_hand, rel=1e-8)
    assert abs(tw[1]) <= 1e-9 and abs(tw[2]) <= 1e-11


# --- Kanayama's law and the unicycle-to-wheels map, by hand --------------------------
def test_kanayama_law_against_the_1990_formula_by_hand():
    """Kanayama et al. (1990): x_e = cos(psi) dX + sin(psi) dY, y_e = -sin(psi) dX +
    cos(psi) dY, psi_e = psi_r - psi;  v = v_r cos(psi_e) + K_x x_e,
    omega = omega_r + v_r (K_y y_e + K_phi sin psi_e).

    Pose (1, 2, 30 deg), reference (4, 6, 45 deg), v_r = 3, omega_r = 0.2,
    K = (2, 0.5, 1.5), by hand: x_e = 3 (0.866025) + 4 (0.5) = 4.598076,
    y_e = -3 (0.5) + 4 (0.866025) = 1.964102, psi_e = 15 deg;
    v = 3 (0.965926) + 2 (4.598076) = 12.093930;
    omega = 0.2 + 3 (0.5 (1.964102) + 1.5 (0.258819)) = 4.310840.
    """
    v, w = kanayama_law((1.0, 2.0, math.radians(30)), (4.0, 6.0, math.radians(45)), 3.0, 0.2,
                        2.0, 0.5, 1.5)
    assert v == pytest.approx(12.093930, abs=2e-6)
    assert w == pytest.approx(4.310840, abs=2e-6)
    # and the gains act on their own terms: swapping K_y and K_phi changes omega
    assert kanayama_law((1.0, 2.0, math.radians(30)), (4.0, 6.0, math.radians(45)), 3.0, 0.2,
                        2.0, 1.5, 0.5)[1] != pytest.approx(w, abs=1e-3)


@pytest.mark.parametrize("impl", ["generated", "derivation"])
def test_unicycle_to_wheels_by_hand(impl):
    """v = -r (theta1' + theta2') / 2 (the nip pair moves on the sheet opposite to the
    sheet), omega = r (theta1' - theta2') / (2 b).  For v = -20 mm/s, omega = 0.1 rad/s,
    r = 10, b = 50: theta1' = (b omega - v)/r = (5 + 20)/10 = 2.5 rad/s and
    theta2' = (-b omega - v)/r = 1.5 rad/s.  Physically: the sheet then moves at
    +20 mm/s and turns at -0.1 rad/s (eq. 19: phi' = r (theta2' - theta1')/(2 b)).
    """
    if impl == "generated":
        th1, th2 = gen.wheels_from_unicycle(-20.0, 0.1, R, B)
    else:
        f = sp.lambdify(sym.UNICYCLE_ARGS, sym.wheels_from_unicycle(), "numpy")
        th1, th2 = np.ravel(f(-20.0, 0.1, R, B))
    assert th1 == pytest.approx(2.5, abs=1e-12) and th2 == pytest.approx(1.5, abs=1e-12)
    xs = np.zeros(N_STATE)
    xs[S.THETA1_DOT], xs[S.THETA2_DOT] = th1, th2
    tw = numeric.sheet_twist(xs, MECH)
    assert tw[0] == pytest.approx(20.0, abs=1e-12) and tw[2] == pytest.approx(-0.1, abs=1e-12)


# --- designed error dynamics of each mode ---------------------------------------------
#: distinct real roots, a different pair per output, so that a gain used on the wrong
#: output or a wrong root shows: x: s^2 + 7 s + 10 = (s+2)(s+5); y: (s+4)(s+5);
#: phi: (s+5)(s+6); delta: s + 13
GAINS = dict(k_x=7.0, q_x=10.0, k_y=9.0, q_y=20.0, k_phi=11.0, q_phi=30.0, q_delta=13.0)
ROOTS = {"x": (-2.0, -5.0), "y": (-4.0, -5.0), "phi": (-5.0, -6.0)}


def second_order(e0, de0, roots, t):
    """Solution of e'' + k e' + q e = 0 with roots r1 != r2, from e(0), e'(0)."""
    r1, r2 = roots
    b_ = (de0 - r1 * e0) / (r2 - r1)
    a_ = e0 - b_
    return a_ * np.exp(r1 * t) + b_ * np.exp(r2 * t)


def delta_by_hand(xs):
    """eq. (23): r sin(phi1) theta1' - r sin(phi2) theta2'."""
    return R * (math.sin(xs[S.PHI1]) * xs[S.THETA1_DOT] - math.sin(xs[S.PHI2]) * xs[S.THETA2_DOT])


def state_on_reference(ref, t):
    """A plant state that moves with the reference at t: each wheel rolls along the
    sheet's velocity at its nip (so delta = 0), speed |v_k| / r, steering atan2."""
    x, dx, _, y, dy, _, ph, dph, _ = ref.at(t)
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.Y], xs[S.PHI] = x, y, ph
    sgn = 1.0 if dx >= 0 else -1.0  # roll backwards rather than steer beyond 90 deg
    for k, py in enumerate((B, -B)):
        vx, vy = dx - dph * (py - y), dy + dph * (0.0 - x)
        xs[S.THETA1_DOT + k] = sgn * math.hypot(vx, vy) / R
        xs[S.PHI1 + k] = math.atan2(sgn * vy, sgn * vx)
    return xs


def run_flow(flow, p, xs0, t0, t1):
    sol = solve_ivp(lambda t, x: flow(t, x, p), (t0, t1), xs0, method="DOP853", rtol=1e-11,
                    atol=1e-12, dense_output=True, max_step=1e-3)
    assert sol.success
    return sol


def test_q1_errors_obey_the_designed_second_order_dynamics():
    """In q1 each output error follows e'' + k e' + q e = 0 (and delta' = -q_delta delta)
    exactly: the linearization is exact on the rigid plant.  From a state 0.2 mm,
    0.15 mm and 1 mrad off the reference, with delta != 0, the measured errors match
    the analytic solutions with the roots of s^2 + k s + q.

    Catches: q1's lateral feed-forward dropped (y_ref'' or y_ref' missing from v_2:
    the y error is then forced by the lateral reference, ~1 mm), a gain on the wrong
    output, the printed sign of E16.  Tolerance 1e-7 mm (rad): the ODE is integrated
    at rtol 1e-11, the errors are O(0.2)."""
    sc = paper_scenario(**GAINS)
    sysm = system_of(sc)
    p, ref = sysm.packed, sysm.reference
    t0, t1 = 0.15, 0.45  # inside the first stroke: lateral reference moving, wheels fast
    xs0 = state_on_reference(ref, t0)
    xs0[S.X] += 0.2
    xs0[S.Y] -= 0.15
    xs0[S.PHI] += 1e-3
    xs0[S.THETA1_DOT] += 0.3  # velocity errors and delta != 0
    sol = run_flow(flow_q1, p, xs0, t0, t1)
    ts = np.linspace(t0, t1, 61)
    xs = sol.sol(ts).T
    refs = np.array([ref.at(t) for t in ts])
    tw0 = flow_q1(t0, xs0, p)[:3]
    r0 = ref.at(t0)
    for name, i_state, i_ref in (("x", S.X, 0), ("y", S.Y, 3), ("phi", S.PHI, 6)):
        e = refs[:, i_ref] - xs[:, i_state]
        de0 = r0[i_ref + 1] - tw0[i_state]
        expect = second_order(r0[i_ref] - xs0[i_state], de0, ROOTS[name], ts - t0)
        assert np.abs(e - expect).max() <= 1e-7, name
    delta = np.array([delta_by_hand(x) for x in xs])
    assert delta[0] != 0.0
    assert np.abs(delta - delta[0] * np.exp(-GAINS["q_delta"] * (ts - t0))).max() <= 1e-7


def test_q2_x_error_and_delta_obey_the_designed_dynamics_with_steering_held():
    """q2 near the first reversal: x'' error dynamics with the roots of s^2 + k_x s + q_x,
    delta' = -q_delta delta (first order: E16's printed q2 equation carries a y2''),
    and the steering does not move.  Catches: q_delta replaced by another gain, the x
    feed-forward dropped, a steering rate in q2.  Tolerances as for q1."""
    sc = paper_scenario(**GAINS)
    sysm = system_of(sc)
    p, ref = sysm.packed, sysm.reference
    t0, t1 = 0.55, 0.75  # the reference reverses at ~0.68 s
    xs0 = state_on_reference(ref, t0)
    xs0[S.X] -= 0.1
    xs0[S.THETA2_DOT] += 0.2
    sol = run_flow(flow_q2, p, xs0, t0, t1)
    ts = np.linspace(t0, t1, 41)
    xs = sol.sol(ts).T
    refs = np.array([ref.at(t) for t in ts])
    r0 = ref.at(t0)
    de0 = r0[1] - flow_q2(t0, xs0, p)[S.X]
    expect = second_order(r0[0] - xs0[S.X], de0, ROOTS["x"], ts - t0)
    assert np.abs(refs[:, 0] - xs[:, S.X] - expect).max() <= 1e-7
    delta = np.array([delta_by_hand(x) for x in xs])
    assert np.abs(delta - delta[0] * np.exp(-GAINS["q_delta"] * (ts - t0))).max() <= 1e-7
    assert np.abs(xs[:, [S.PHI1, S.PHI2]] - xs0[[S.PHI1, S.PHI2]]).max() <= 1e-12
    assert np.sign(xs[0, S.THETA1_DOT]) != np.sign(xs[-1, S.THETA1_DOT])  # it did reverse


@pytest.mark.parametrize("x0_mm", [-10.0, 10.0])
def test_q3_spins_the_wheels_up_towards_the_references_initial_motion(x0_mm):
    """From rest, q3 commands theta_i' = x_ref'(0)/r (zero steering: x' = r theta'), and
    the wheel servo gets there as 1 - exp(-a_w t) (a_w = wheel_servo = 2000/s).

    By hand at t = 0.2 ms: theta_i' = (x_ref'(0)/r)(1 - e^-0.4) = 0.3297 x_ref'(0)/r;
    within 1 % (the reference speed changes by < 0.1 % and K_x x_e is < 0.1 % of it).
    The sheet must move towards the target, the way x_ref starts.
    Catches: the spin-up backwards (the nip pair's speed sign in zero_steer_kernel),
    a wrong servo rate.  Also: a steering of 0.01 rad decays as exp(-steer_servo t)."""
    sc = paper_scenario(x0_mm=x0_mm)
    sysm = system_of(sc)
    p, ref = sysm.packed, sysm.reference
    v_ref0 = ref.at(0.0)[1]
    assert np.sign(v_ref0) == np.sign(sc.x_target_mm - x0_mm)  # towards the target
    xs0 = np.zeros(N_STATE)
    xs0[S.X], xs0[S.Y], xs0[S.PHI] = x0_mm, sc.y0_mm, math.radians(sc.phi0_deg)
    tau = 2e-4
    sol = run_flow(flow_q3, p, xs0, 0.0, tau)
    th = sol.y[[S.THETA1_DOT, S.THETA2_DOT], -1]
    expect = v_ref0 / R * (1.0 - math.exp(-sc.gains.wheel_servo * tau))
    assert_allclose(th, [expect, expect], rtol=1e-2)
    assert np.sign(sol.y[S.X, -1] - x0_mm) == np.sign(v_ref0)
    # the steering servo of q3
    xs0[S.PHI1] = xs0[S.PHI2] = 0.01
    sol = run_flow(flow_q3, p, xs0, 0.0, 0.05)
    assert_allclose(sol.y[S.PHI1, -1], 0.01 * math.exp(-sc.gains.steer_servo * 0.05), rtol=1e-8)


def jacobian(f, x, h=1e-6):
    n = len(x)
    J = np.empty((n, n))
    for k in range(n):
        d = np.zeros(n)
        d[k] = h
        J[:, k] = (f(x + d) - f(x - d)) / (2 * h)
    return J


def test_q4_linearized_at_the_target_has_the_designed_poles():
    """At the target at rest the q4 loop splits into
    * the approach, e'' + a e' + a K_x e = 0: a = 25, K_x = 4 -> s = -5, -20, each times
      the tail factor G at the target (kanayama.APPROACH_TAIL_GAIN; servo and K_x alike);
    * the turn, th'' + a_t th' + a_t k_turn th = 0: a_t = 50, k_turn = 8 -> -10, -40;
    * the steering servo, -30 twice;
    and three zero eigenvalues (y, which only travel can change, and the two wheel
    angles).  Catches: a servo or gain on the wrong mode, a wrong sign of the skew term
    (an unstable pole).  Tolerance 1e-4: central differences on a loop that is linear
    at rest."""
    sc = paper_scenario(approach_servo=25.0, kanayama_kx=4.0, turn_servo=50.0,
                        approach_turn_rate=8.0, steer_servo=30.0, x_target_mm=-3.0,
                        y_target_mm=2.0)
    p = system_of(sc).packed
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.Y] = -3.0, 2.0
    ev = np.linalg.eigvals(jacobian(lambda x: flow_q4(0.0, x, p), xs))
    assert np.abs(ev.imag).max() <= 1e-6
    ev = np.sort(ev.real)
    g = kanayama.APPROACH_TAIL_GAIN
    assert_allclose(ev, np.sort([-40, -30, -30, -20 * g, -10, -5 * g, 0, 0, 0]), atol=1e-4)


def test_q4_approach_from_rest_follows_the_critically_damped_solution():
    """Default gains: a = 4 K_x, so e(t) = e0 (1 + lambda t) exp(-lambda t) with
    lambda = 2 K_x = 8/s from rest, the design of the hand-over (no overshoot).
    Catches: the approach servo back at a fast pole, K_x on the wrong term.
    Tolerance 1e-6 mm: zero steering, aligned in y and phi, so the loop is linear."""
    sc = paper_scenario()
    p = system_of(sc).packed
    lam = 2 * sc.gains.kanayama_kx
    assert sc.gains.approach_servo == pytest.approx(4 * sc.gains.kanayama_kx)
    xs0 = np.zeros(N_STATE)
    xs0[S.X] = -10.0
    sol = run_flow(flow_q4, p, xs0, 0.0, 1.5)
    ts = np.linspace(0, 1.5, 31)
    e = sol.sol(ts)[S.X]
    far = np.abs(e) > kanayama.APPROACH_TAIL_MM  # the tail's faster rates start within it
    assert far.sum() >= 20
    assert np.abs(e - (-10.0) * (1 + lam * ts) * np.exp(-lam * ts))[far].max() <= 1e-6


# --- E16: the error equations are in the errors ---------------------------------------
def output_accelerations(flow, xs, p, h=1e-6):
    """(x'', y'', phi'', delta') along the closed loop, by fourth-order central differences
    of the plant's twist and of delta (eq. 23 by hand) along x' = flow.

    Fourth order, not second: at a state where the flow is ~1000 (wheel accelerations in
    rad/s^2), a second-order difference's truncation error h^2 |f|^3 reached 1.5e-5 of
    the scale at h = 1e-6 (one draw in 2,400; it grew as h^2, 1.5e-3 at 1e-5)."""
    f = flow(0.0, xs, p)

    def d(g):
        return (8.0 * (g(xs + h * f) - g(xs - h * f))
                - (g(xs + 2.0 * h * f) - g(xs - 2.0 * h * f))) / (12.0 * h)

    return d(lambda x: numeric.sheet_twist(x, MECH)), d(delta_by_hand)


def random_ref():
    return tuple(RNG.uniform(-5, 5, 9))


def test_E16_closed_loop_obeys_the_error_equations_not_the_printed_ones():
    """E16: the paper prints v_1i = y_di'' + k_i y_i' + q_i y~_i (§4) and, in §3.2,
    y_1'' + k_1 y_1' + q_1 y~_1 = 0 and y_2'' + q_4 y~_2 = 0.  Corrected:
    y~_i'' + k_i y~_i' + q_i y~_i = 0 (i = x, y, phi), y~_4' + q_4 y~_4 = 0 for delta in
    q1, and y~_1'' + k_1 y~_1' + q_1 y~_1 = 0, y~_2' + q_2 y~_2 = 0 in q2.

    At random states and references the closed-loop output accelerations, taken by
    finite differences of the plant (not from C1, E1), satisfy the corrected
    equations to 1e-5 (FD error ~1e-8 on O(100) terms), and the printed ones miss by
    far more.  Catches: k (y_d' - y') written as the printed k y' in either law."""
    k = dict(x=(GAINS["k_x"], GAINS["q_x"]), y=(GAINS["k_y"], GAINS["q_y"]),
             phi=(GAINS["k_phi"], GAINS["q_phi"]))
    qd = GAINS["q_delta"]
    printed_miss = []
    n = 0
    while n < 40:
        xs = np.zeros(N_STATE)
        xs[S.X], xs[S.Y], xs[S.PHI] = RNG.uniform(-20, 20), RNG.uniform(-10, 10), RNG.uniform(
            -0.1, 0.1)
        xs[S.THETA1_DOT], xs[S.THETA2_DOT] = RNG.uniform(1, 5, 2) * RNG.choice([-1, 1])
        xs[S.PHI1], xs[S.PHI2] = RNG.uniform(-0.5, 0.5, 2)
        if abs(math.sin(xs[S.PHI1] + xs[S.PHI2])) < 0.1:
            continue
        n += 1
        ref = random_ref()
        tw = numeric.sheet_twist(xs, MECH)
        delta = delta_by_hand(xs)

        def q1(t, x, p, ref=ref):
            u = normal_mode_kernel(t, x, ref, *[v for pair in k.values() for v in pair], qd,
                                   R, B)
            return numeric.plant_flow_kernel(x, u, R, B)

        def q2(t, x, p, ref=ref):
            u = singular_speed_kernel(t, x, ref, k["x"][0], k["x"][1], qd, R, B)
            return numeric.plant_flow_kernel(x, u, R, B)

        acc, ddelta = output_accelerations(q1, xs, None)
        for i, (name, (kv, qv)) in enumerate(k.items()):
            e, de, dde = ref[3 * i] - xs[i], ref[3 * i + 1] - tw[i], ref[3 * i + 2] - acc[i]
            scale = 1.0 + abs(kv * de) + abs(qv * e)
            assert abs(dde + kv * de + qv * e) <= 1e-5 * scale, name
            # the printed form: y'' + k y' + q y~ = 0
            printed_miss.append(abs(acc[i] + kv * tw[i] + qv * e) / scale)
        assert abs(ddelta + qd * delta) <= 1e-5 * (1.0 + abs(qd * delta))
        acc, ddelta = output_accelerations(q2, xs, None)
        e, de, dde = ref[0] - xs[S.X], ref[1] - tw[0], ref[2] - acc[0]
        assert abs(dde + k["x"][0] * de + k["x"][1] * e) <= 1e-5 * (
            1.0 + abs(k["x"][0] * de) + abs(k["x"][1] * e))
        assert abs(ddelta + qd * delta) <= 1e-5 * (1.0 + abs(qd * delta))
    assert np.median(printed_miss) > 1e-2
