"""One mode's closed loop as a python-control system (issue 10, item 5).

Plumbing: the system's right-hand side is the automaton's own flow, and each
mode's response equals the fast engine's over one of that mode's segments.  Independent
facts: the trajectory.csv header names its states; the plant's inputs are
integrators (the B matrix); and q4's poles about the target at rest are the
roots of the characteristic polynomials its gains were designed for, solved
here by hand with the quadratic formula (control/gains.py, control/kanayama.py).
"""

from __future__ import annotations

import csv
import io
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

import sheetsteer.export
from sheetsteer import ConfigError, paper_scenario
from sheetsteer.control.kanayama import APPROACH_TAIL_GAIN
from sheetsteer.export.pycontrol import (
    INPUTS,
    STATES,
    closed_loop_rhs,
    control_system,
    from_plant_state,
    target_state,
    to_plant_state,
)
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import SheetMode, build_automaton
from sheetsteer.problem import Problem

control = pytest.importorskip("control")  # in the test extras: CI runs these


def test_the_package_accessor_is_the_function_and_loads_nothing_early():
    assert sheetsteer.export.control_system is control_system
    code = ("import sys, sheetsteer.export; "
            "assert 'control' not in sys.modules, 'control'; "
            "assert 'sheetsteer.export.pycontrol' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_states_are_named_and_scaled_as_in_trajectory_csv(paper_result_fast):
    header = next(csv.reader(io.StringIO(paper_result_fast.to_csv())))
    assert STATES == tuple(header[2:9])  # t_s, mode, then the plant state
    sys_ = control_system(paper_scenario(), "q1")
    assert tuple(sys_.state_labels) == STATES == tuple(sys_.output_labels)
    assert tuple(sys_.input_labels) == INPUTS and len(INPUTS) == 4
    # the file's units: degrees for the three angles, the rest as the library's
    xs = np.arange(1.0, 10.0)
    z = from_plant_state(xs)
    assert_allclose(z, [1, 2, math.degrees(3), 6, 7, math.degrees(8), math.degrees(9)],
                    rtol=1e-15)
    back = to_plant_state(z)
    assert_allclose(back[[S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2]],
                    xs[[S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2]],
                    rtol=1e-15)
    assert back[S.THETA1] == back[S.THETA2] == 0.0


@pytest.mark.parametrize("mode", list(SheetMode))
def test_rhs_is_the_automatons_flow_of_that_mode(mode):
    """Plumbing: the system composes LAWS with the plant exactly as flow_qN does."""
    sc = paper_scenario()
    pb = Problem.from_scenario(sc)
    flow = build_automaton(sc.switching).mode(mode).flow  # with q5, the sampled hold
    rhs = closed_loop_rhs(sc, mode.value)
    rng = np.random.default_rng(3)
    for _ in range(5):
        z = np.array([rng.uniform(-10, 10), rng.uniform(-5, 5), rng.uniform(-3, 3),
                      rng.uniform(2, 5), rng.uniform(2, 5), rng.uniform(-10, 10),
                      rng.uniform(-10, 10)])
        t = rng.uniform(0, 2)
        xs = to_plant_state(z)
        want = from_plant_state(flow(t, xs, pb.params))
        assert_allclose(rhs(t, z, np.zeros(4)), want, rtol=1e-14, atol=1e-14)
        # the wheel angles, left out of the system's state, are read by no flow
        xs[S.THETA1], xs[S.THETA2] = 1.7, -0.4
        assert_allclose(from_plant_state(flow(t, xs, pb.params)), want, rtol=0, atol=0)


@pytest.mark.parametrize("mode", ["q1", "q2", "q3", "q4"])
def test_response_matches_the_fast_engine_over_the_modes_segment(paper_result_fast, mode):
    """From the state at which the paper run enters the mode, over that whole segment.

    The mode's first segment of at least 10 samples: q1 0.64 s from 0.3 ms on,
    q2 the first reversal (0.09 s), q3 the stop before q4 (0.026 s), q4 the
    final 6.9 s.  The fast engine integrates at rtol 1e-9, atol 1e-10
    (Dormand-Prince), here solve_ivp at rtol 1e-10; the closed loops are
    stable, so the two stay within 1e-6 of each other in every state's unit
    (mm, deg, rad/s).  Measured: q1 1.3e-7 deg of steering (4e-10 mm,
    6e-10 rad/s), q2 3.5e-10, q3 3e-10, q4 2.4e-8.
    """
    tab = paper_result_fast.table()
    rows = next(r for j in np.unique(tab["j"][tab["mode"] == mode])
                if len(r := np.flatnonzero(tab["j"] == j)) >= 10)
    T = tab["t_s"][rows]
    if mode == "q1":
        assert T[-1] - T[0] > 0.6 and len(rows) > 600  # the first stroke, every 1 ms
    Z = np.array([tab[c][rows] for c in STATES])
    resp = control.input_output_response(
        control_system(paper_result_fast.scenario, mode), T, 0.0, Z[:, 0],
        solve_ivp_method="RK45", solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    assert_allclose(resp.time, T)
    assert_allclose(resp.states, Z, rtol=0, atol=1e-6)
    assert_allclose(resp.outputs, resp.states, rtol=0, atol=0)


def test_disturbance_inputs_enter_as_the_plants_integrators():
    """B of any mode: each command drives its own wheel speed or steering angle, 1:1."""
    sc = paper_scenario()
    lin = control.linearize(control_system(sc, "q4"), target_state(sc))
    want = np.zeros((7, 4))
    want[3:, :] = np.eye(4)  # theta1_dot, theta2_dot, phi1, phi2
    assert_allclose(lin.B, want, rtol=0, atol=1e-6)


def quadratic_roots(b: float, c: float) -> list[float]:
    """The two real roots of s^2 + b s + c, by hand."""
    disc = math.sqrt(b * b / 4.0 - c)
    return [-b / 2.0 - disc, -b / 2.0 + disc]


@pytest.mark.parametrize("approach_servo", [None, 100.0])
def test_q4_poles_at_the_target_are_the_designed_ones(approach_servo):
    """q4 at rest on the target: each loop's poles from its gains (control/gains.py).

    * longitudinal: e'' + a e' + a K_x e = 0 (a = approach_servo): the default
      a = 4 K_x = 16/s is a double pole at -2 K_x = -8/s; the former a = 100/s
      gives the README's -4.2/s and -96/s;
    * turn: th'' + T th' + T k_turn th = 0 (T = turn_servo, k_turn =
      approach_turn_rate): -11 and -89 /s;
    * steering: phi_i' = -steer_servo phi_i, twice -50/s;
    * lateral: 0, y is not steerable at rest (y' = v sin th, v = 0).
    python-control linearizes by forward differences (eps = 1e-6), an error in
    A of order eps; a simple pole moves by as much, the double pole by its
    square root (measured 3e-7 at the origin, 2.3e-4 off it): 1e-3/s.  The
    characteristic polynomial has no such sensitivity: its coefficients to 1e-7.
    """
    sc = paper_scenario() if approach_servo is None else paper_scenario(
        approach_servo=approach_servo)
    g = sc.gains
    m = APPROACH_TAIL_GAIN  # q4's tail factor at the target (servo and K_x alike)
    want = (quadratic_roots(m * g.approach_servo, m * g.approach_servo * m * g.kanayama_kx)
            + quadratic_roots(g.turn_servo, g.turn_servo * g.approach_turn_rate)
            + [-g.steer_servo, -g.steer_servo, 0.0])
    lin = control.linearize(control_system(sc, "q4"), target_state(sc))
    got = np.sort_complex(lin.poles())
    assert_allclose(got.imag, 0.0, atol=1e-3)
    # a double pole (the default's approach, -8 m) splits by the square root of A's
    # error, so it is held by its pair's mean (the trace: linear in A's error)
    # here and by the characteristic polynomial below; every simple pole to 1e-3/s
    want_s = np.sort(want)
    double = np.isclose(want_s, np.roll(want_s, 1)) | np.isclose(want_s, np.roll(want_s, -1))
    double &= np.isclose(want_s, quadratic_roots(m * g.approach_servo, m * g.approach_servo
                                                 * m * g.kanayama_kx)[0])
    assert_allclose(got.real[~double], want_s[~double], rtol=0, atol=1e-3)
    if double.any():  # the default's; the former servo's poles are distinct
        assert_allclose(got.real[double].mean(), want_s[double].mean(), rtol=0, atol=1e-3)
    # the characteristic polynomial, free of the double root's sensitivity
    assert_allclose(np.poly(lin.A), np.poly(want), rtol=1e-7, atol=1e-6)
    fast, slow = quadratic_roots(g.approach_servo, g.approach_servo * g.kanayama_kx)
    if approach_servo is None:  # the design, away from the target (times m at it)
        assert fast == slow == -8.0
    else:  # the README's figures for the former servo, to its digits
        assert (round(fast), round(slow, 1)) == (-96, -4.2)


def test_q4_poles_at_a_target_off_the_origin():
    """The poles do not depend on where the target is (a rigid motion of the problem).

    Compared through the characteristic polynomials (the double pole's
    sensitivity: see the test above).
    """
    sc = paper_scenario(x_target_mm=5.0, y_target_mm=-3.0, phi_target_deg=2.0)
    z = target_state(sc)
    assert_allclose(z[:3], [5.0, -3.0, 2.0])
    base = paper_scenario()
    a0 = control.linearize(control_system(base, "q4"), target_state(base)).A
    a1 = control.linearize(control_system(sc, "q4"), z).A
    c0, c1 = np.poly(a0), np.poly(a1)
    # q4 has a zero pole (y at rest), so the constant coefficient is 0 and an absolute
    # tolerance there pins the computed zero pole, c[-1] / c[-2], to atol / c[-2]: with
    # c[-2] = 1.44e9 (the tail's poles) atol 1e-6 asked for 7e-16 /s, below the rounding
    # of A's eigenvalues (measured 1.8e-5 / 1.44e9 = 1.3e-14 /s).  So the floor is
    # relative to the polynomial's scale, 1e-12 of its largest coefficient (here c[-2]:
    # the zero pole within 1e-12 /s), and every other coefficient is held to 1e-7 of itself.
    assert_allclose(c1, c0, rtol=1e-7, atol=1e-12 * np.max(np.abs(c0)))


@pytest.mark.parametrize("kwargs,needle", [
    ({"mode": "q6"}, "mode must be one of q1, q2, q3, q4, q5, got 'q6'"),
    ({"control_rate_hz": 2000.0}, "control_rate_hz must be 0, got 2000"),
    # the compliant plant runs only in the sampled loop, so this is the same refusal
    ({"plant": "compliant", "control_rate_hz": 2000.0}, "control_rate_hz must be 0"),
])
def test_bad_requests_name_the_parameter(kwargs, needle):
    mode = kwargs.pop("mode", "q1")
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(")):
        control_system(paper_scenario(**kwargs), mode)


def test_modes_by_name_or_enum_agree():
    sc = paper_scenario()
    z = np.array([1.0, 2.0, 1.0, 3.0, 4.0, 0.5, -0.5])
    a = closed_loop_rhs(sc, "Q2")(0.1, z, np.zeros(4))
    b = closed_loop_rhs(sc, SheetMode.Q2)(0.1, z, np.zeros(4))
    assert_allclose(a, b, rtol=0, atol=0)


def test_without_python_control_the_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ImportError, match=r"pip install 'sheetsteer\[control\]'"):
        control_system(paper_scenario(), "q1")
