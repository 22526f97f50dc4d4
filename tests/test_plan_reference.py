"""The plan's feedforward averaged over the sample period (control.plan_reference).

Hand facts: for a plan whose output is a known polynomial, the averaged second
derivative is the analytic integral over the period / h; for a bang-bang plan (its
input held on a grid the samples do not share), a sampled double integrator fed the
averaged input lands on the plan's rate at every sample exactly and keeps a position
offset of (u_b - u_a) tau (h - tau) / 2 per switch (tau into the period), while the
point-sampled one lags the rate by (u_a - u_b) (h - tau) from the switch on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sheetsteer import paper_scenario
from sheetsteer.control import plan_reference as tab
from sheetsteer.nips.automaton import CONTROL_PERIOD, REF_TABLE, plan_reference_of, reference_of
from sheetsteer.problem import system_of

#: the sample period [s] and the plan's knot spacing [s]: incommensurate, so the plan's
#: switches fall at many phases of the sample grid
H = 0.5e-3
DT = 0.7e-3


def table_of(f, n, dt, wheel=None, speed=0.0):
    """A reference table (plan_reference layout) whose x is f(t) = (value, slope,
    curvature), with f''(t_k-) = f''(t_k+) = curvature (a smooth f), or per-cell held
    curvatures; ``wheel``: (speeds at the knots, held rate of each cell) for wheel 1."""
    t_end = (n - 1) * dt
    out = np.zeros(tab.HEADER + n * tab.N_COLS)
    out[:tab.HEADER] = (n, dt, t_end, speed, math.inf)
    for k in range(n):
        row = tab.HEADER + k * tab.N_COLS
        v, d, am, ap = f(k)
        out[row + tab.COL_X:row + tab.COL_X + 4] = (v, d, am, ap)
        if wheel is not None:
            out[row + tab.COL_WHEEL] = wheel[0][k]
            out[row + tab.COL_WHEEL + 1] = wheel[1][k] if k < n - 1 else 0.0
    return out


def test_averaged_curvature_of_a_quintic_is_its_integral_over_the_period():
    """x(t) = sum c_i t^i (degree 5, which the quintic Hermite cells reproduce exactly):
    the held x'' at t is (x'(t + h) - x'(t)) / h, computed here from the coefficients,
    at points where [t, t + h] lies in one cell and where it straddles a knot."""
    c = np.array([0.3, -2.0, 150.0, -4.0e4, 2.0e6, -3.0e7])
    d1, d2 = np.polyder(c[::-1]), np.polyder(c[::-1], 2)
    n = 12
    table = table_of(lambda k: (np.polyval(c[::-1], k * DT), np.polyval(d1, k * DT),
                                np.polyval(d2, k * DT), np.polyval(d2, k * DT)), n, DT)
    rng = np.random.default_rng(7)
    for t in list(rng.uniform(0.0, (n - 2) * DT, 40)) + [DT - 0.2 * H, 3 * DT - H / 2]:
        for h in (H, 0.13e-3):
            got = tab.tabulated_reference_held(t, h, table, 0)
            want = (np.polyval(d1, t + h) - np.polyval(d1, t)) / h
            # a difference quotient of two slopes, each the Hermite cell's sum of terms
            # of size |x| / DT and |x'| rounded: about eps (|x| / DT + |x'|) / h of noise
            noise = 64 * np.finfo(float).eps * (abs(np.polyval(c[::-1], t)) / DT
                                                 + abs(np.polyval(d1, t))) / h
            assert_allclose(got[2], want, rtol=1e-12, atol=noise)
            assert_allclose(got[:2], (np.polyval(c[::-1], t), np.polyval(d1, t)), rtol=1e-12)
    # h = 0 (a continuous loop): the point values, unchanged
    assert tab.tabulated_reference_held(2.1 * DT, 0.0, table, 0) == \
        tab.tabulated_reference_at(2.1 * DT, table, 0)


def bang_bang(n_half, a):
    """Rest to rest in x: x'' = +a over n_half cells, then -a over n_half; the table and
    the switch times [s] (the middle knot and the end) and their input jumps."""
    n = 2 * n_half + 1
    T = (n - 1) * DT

    def f(k):
        t = k * DT
        if k <= n_half:
            v, d = 0.5 * a * t * t, a * t
        else:
            s = T - t
            v, d = a * (n_half * DT) ** 2 - 0.5 * a * s * s, a * s
        am = 0.0 if k == 0 else (a if k <= n_half else -a)
        ap = 0.0 if k == n - 1 else (a if k < n_half else -a)
        return v, d, am, ap

    return table_of(f, n, DT), ((n_half * DT, -2.0 * a), (T, a)), T


def plan_state(t, a, T):
    """The bang-bang plan's (x, x') at t (at rest at its end after T)."""
    t = min(t, T)
    if t <= T / 2:
        return 0.5 * a * t * t, a * t
    s = T - t
    return a * (T / 2) ** 2 - 0.5 * a * s * s, a * s


@pytest.mark.parametrize("n_half", [6, 7, 11])  # switches 0.1-0.4 ms into a period
def test_sampled_double_integrator_lands_on_the_plan_with_the_averaged_input(n_half):
    a = 3400.0 * 10.0  # the wheels' acceleration limit at r = 10 mm [mm/s^2]
    table, switches, T = bang_bang(n_half, a)
    k_end = int(T / H) + 4
    z = np.zeros(2)  # the averaged feedforward's double integrator
    w = np.zeros(2)  # the point-sampled one
    worst_lag = 0.0
    for k in range(k_end):
        t = k * H
        v = tab.tabulated_reference_held(t, H, table, 0)[2]
        u = tab.tabulated_reference_at(t, table, 0)[2]
        z = np.array([z[0] + z[1] * H + 0.5 * v * H * H, z[1] + v * H])
        w = np.array([w[0] + w[1] * H + 0.5 * u * H * H, w[1] + u * H])
        t1 = t + H
        x, xd = plan_state(t1, a, T)
        # the hand offsets: each switch at t_s inside a period [t_j, t_j + H] that ended
        off, lag = 0.0, 0.0
        for ts, du in switches:
            j = math.floor(ts / H)
            tau = ts - j * H
            if j * H + H <= t1 + 1e-15 and tau > 1e-15:
                off += du * tau * (H - tau) / 2.0
                lag += -du * (H - tau)  # the point sample held u_a over the whole period
        assert_allclose(z[1], xd, atol=1e-12 * a * T)  # the rate: exact at every sample
        assert_allclose(z[0] - x, off, atol=1e-12 * a * T * T)
        assert_allclose(w[1] - xd, lag, atol=1e-12 * a * T)
        worst_lag = max(worst_lag, abs(w[1] - xd))
    # the point sample's lag after the middle switch: 2 a (H - tau), 0.2-0.8 a H here
    assert worst_lag >= 0.2 * a * H
    assert abs(z[1]) < 1e-12 * a * T  # and the averaged one ends at rest


def test_wheel_rate_averaged_over_a_switch_is_the_weighted_mean():
    """A wheel speed piecewise linear on the knots (rates +A then -A): its held rate over
    a period that straddles the switch at t_s is (A (t_s - t) - A (t + h - t_s)) / h."""
    A = 3400.0
    n = 9
    rates = [A if k < 4 else -A for k in range(n)]
    speeds = [0.0]
    for k in range(n - 1):
        speeds.append(speeds[-1] + rates[k] * DT)
    table = table_of(lambda k: (0.0, 0.0, 0.0, 0.0), n, DT, wheel=(speeds, rates))
    ts = 4 * DT
    for t in (ts - 0.1e-3, ts - 0.37e-3, ts - H + 1e-6):
        w1, a1, _, _ = tab.tabulated_wheels_held(t, H, table, 0)
        assert_allclose(a1, (A * (ts - t) - A * (t + H - ts)) / H, rtol=1e-12)
        assert_allclose(w1, A * t, rtol=1e-12)
    # the final stop: the period that holds the end brakes only until t_end, then rests
    t_end = (n - 1) * DT
    t = t_end - 0.2e-3
    _, a1, _, _ = tab.tabulated_wheels_held(t, H, table, 0)
    assert_allclose(a1, -A * 0.2e-3 / H, rtol=1e-12)
    assert tab.tabulated_wheels_held(t, 0.0, table, 0)[1] == -A


def test_the_sampled_loop_packs_its_period_and_q1_reads_it():
    """system_of packs 1 / control_rate_hz for a sampled scenario and 0 for a continuous
    one; plan_reference_of then averages a plan over it (the paper's sinusoid: never)."""
    table, _, _ = bang_bang(5, 3.4e4)
    sampled = system_of(paper_scenario(control_rate_hz=2000.0), table=table).packed
    continuous = system_of(paper_scenario(), table=table).packed
    assert sampled[CONTROL_PERIOD] == 0.5e-3 and continuous[CONTROL_PERIOD] == 0.0
    t = 5 * DT - 0.2e-3  # a period over the switch
    assert_allclose(plan_reference_of(t, sampled)[2],
                    tab.tabulated_reference_held(t, H, sampled, REF_TABLE)[2], rtol=0)
    assert_allclose(plan_reference_of(t, continuous)[2], 3.4e4, rtol=1e-9)
    paper = system_of(paper_scenario(control_rate_hz=2000.0)).packed
    assert plan_reference_of(0.3, paper) == reference_of(0.3, paper)


def test_q1_and_q2_on_an_incompatible_plan_give_the_plans_own_input():
    """A plan that keeps a compatibility error (delta = r (w1 sin s1 - w2 sin s2) = 0.8
    mm/s here, within the on-board planner's 1 mm/s band) and a sheet on it: q1's law
    returns the plan's input exactly (its x, y, phi curvatures are C1 + E1 u and delta's
    rate is that of the plan's actuators), as it does for a compatible plan; with delta
    forced to 0 (eq. 36 as the paper's reference runs it) it does not.  q2 likewise
    returns the plan's wheel accelerations for the plan's steering rates."""
    from sheetsteer.control.feedback_linearization import normal_mode_kernel
    from sheetsteer.model import _generated as gen
    from sheetsteer.model.state import S
    from sheetsteer.nips.automaton import P, law_q1, law_q2
    from sheetsteer.planning.onboard_kernel import _q1_accel

    sc = paper_scenario()
    r, b = sc.mechanism.r_mm, sc.mechanism.b_mm
    xs = np.zeros(9)
    xs[S.X], xs[S.Y], xs[S.PHI] = 3.0, -1.5, math.radians(1.2)
    xs[S.THETA1_DOT], xs[S.THETA2_DOT] = 12.0, 9.0
    xs[S.PHI1] = math.radians(2.0)
    # phi2 chosen so that delta = 0.8 mm/s
    xs[S.PHI2] = math.asin((12.0 * math.sin(xs[S.PHI1]) - 0.08) / 9.0)
    u = (900.0, -1500.0, 0.4, -0.7)  # the plan's held input over its first cell
    row = np.zeros(tab.N_COLS)
    twist = gen.sheet_twist(*xs[[S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1,
                                 S.PHI2]], r, b)
    acc = _q1_accel(*xs[[S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2]],
                    *u, r, b)
    for j, col in enumerate((tab.COL_X, tab.COL_Y, tab.COL_PHI)):
        row[col:col + 4] = (xs[[S.X, S.Y, S.PHI][j]], twist[j], acc[j], acc[j])
    row[tab.COL_STEER:tab.COL_STEER + 4] = (xs[S.PHI1], u[2], xs[S.PHI2], u[3])
    row[tab.COL_WHEEL:tab.COL_WHEEL + 4] = (xs[S.THETA1_DOT], u[0], xs[S.THETA2_DOT], u[1])
    table = np.concatenate([[2.0, 0.01, 0.01, 0.0, math.inf], row, row])
    p = system_of(sc, table=table).packed  # continuous: the plan's values at t
    assert gen.constraint_error(*xs[[S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1,
                                     S.PHI2]], r, b)[0] == pytest.approx(0.8, rel=1e-12)
    assert_allclose(law_q1(0.0, xs, p), u, rtol=1e-9, atol=1e-9)
    forced = normal_mode_kernel(0.0, xs, plan_reference_of(0.0, p), p[P.K_X], p[P.Q_X],
                                p[P.K_Y], p[P.Q_Y], p[P.K_PHI], p[P.Q_PHI], p[P.Q_DELTA], r, b)
    # forcing delta to 0 asks the steering for 7-10 rad/s more than the plan's 0.4-0.7
    assert np.min(np.abs(np.subtract(forced, u)[2:])) > 5.0
    # q2 on the plan: its steering servo is zero on the plan, the wheels the plan's
    assert_allclose(law_q2(0.0, xs, p), u, rtol=1e-9, atol=1e-9)
