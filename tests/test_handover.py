"""The hand-over to q4 (issue 7, bug 7): no overshoot, no wheel-speed jump, no y leftover.

Every bound here is derived from the gains and tolerances of the scenario (see the
comments), not from a recorded run.  The design is in the docstring of
:mod:`sheetsteer.control.kanayama` (q4's critically damped approach) and of
:mod:`sheetsteer.nips.automaton` (the hand-over sector).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.model.state import N_STATE, S

SAMPLED = dict(control_rate_hz=2000, sensor_noise=True)


def approach_rates(sc) -> tuple[float, float]:
    """The q4 poles, by hand: roots of s^2 + a s + a K_x (a = approach_servo)."""
    a, k = sc.gains.approach_servo, sc.gains.kanayama_kx
    disc = math.sqrt(max(a * a / 4.0 - a * k, 0.0))
    return a / 2.0 - disc, a / 2.0 + disc


def handover(res):
    """(index of the first q4 sample, x error there) of a run that ends in q4."""
    k4 = int(np.flatnonzero(res.mode == "q4")[0])
    return k4, res.x[k4, S.X] - res.scenario.x_target_mm


def slack_mm_s(sc) -> float:
    return getattr(sc.switching, "handover_speed_tol_mm_s", 0.5)


@pytest.fixture(scope="module", params=["reference", "fast"])
def paper(request):
    res = simulate(paper_scenario(), engine=request.param)
    return res


@pytest.fixture(scope="module")
def sampled():
    return simulate(paper_scenario(**SAMPLED))


def test_no_overshoot_and_no_excursion_after_q4_entry(paper):
    """After the hand-over |x - x_T| never grows and x never passes the target.

    From (e0, e0') in the sector 0 <= -e0' sgn(e0) <= lambda |e0| the critically damped
    error (e0 + (e0' + lambda e0) t) exp(-lambda t) is monotone with no zero crossing.
    The guard's slack lets the sheet leave at up to tol mm/s; the worst case, e0 = 0 and
    e0' = tol, peaks at tol t exp(-lambda t) <= tol / (e lambda) (0.023 mm).  Before the
    fix x ran 0.31 mm further out after the hand-over in the paper scenario.
    """
    res = paper
    lam = approach_rates(res.scenario)[0]
    eps = slack_mm_s(res.scenario) / (math.e * lam) + 1e-6  # + integration error
    k4, e0 = handover(res)
    e = res.x[k4:, S.X] - res.scenario.x_target_mm
    assert np.abs(e).max() <= abs(e0) + eps
    assert (-np.sign(e0) * e).max() <= eps  # never beyond the target


def max_wheel_change(res, k4, window_s=0.010, around_s=0.020):
    """Largest change of either wheel speed between two samples <= window_s apart,
    within around_s of the hand-over."""
    t, th = res.t, res.x[:, [S.THETA1_DOT, S.THETA2_DOT]]
    t4 = t[k4]
    idx = np.flatnonzero(np.abs(t - t4) <= around_s)
    best = 0.0
    for a in idx:
        sel = idx[(t[idx] >= t[a]) & (t[idx] <= t[a] + window_s + 1e-12)]
        best = max(best, float(np.abs(th[sel] - th[a]).max()))
    return best


def wheel_change_bound(res, e0, window_s=0.010):
    """What the approach allows in window_s [rad/s], from the gains and tolerances.

    * q4's common mode: |e''| <= a K_x |e0| (= lambda^2 |e0| when critically damped)
      over the whole approach for an entry in the sector;
    * before the switch q1 tracks the sinusoid: |x_ref''| <= A w^2;
    * q4's differential mode at the hand-over: omega_cmd <= K_y v |Y~| + (K_phi v +
      k_turn) |th~| with K_y = 6/d^2, K_phi = 4/d, d = max(|e0|, d_min), v <= lambda |e0|
      (the sector), |Y~| <= aligned_y + |e0| aligned_phi, |th~| <= aligned_phi; twice
      that for the drift over the 20 ms; a wheel sees b omega / r of it.
    """
    sc = res.scenario
    g, sw, m = sc.gains, sc.switching, sc.mechanism
    ref = sc.reference
    amp = max(ref.amplitude_mm, abs(sc.x0_mm - sc.x_target_mm) / math.sin(
        math.radians(ref.max_start_phase_deg)))
    w = 2 * math.pi / ref.period_s
    lam = approach_rates(sc)[0]
    acc = g.approach_servo * g.kanayama_kx * abs(e0) + amp * w * w  # [mm/s^2]
    phi_tol = math.radians(sw.aligned_phi_deg)
    y_tol = sw.aligned_y_mm + abs(e0) * phi_tol
    omega = 0.0
    if hasattr(g, "approach_min_horizon_mm"):  # absent before the fix: no lateral terms
        d = max(abs(e0), g.approach_min_horizon_mm)
        v = lam * abs(e0)
        omega = 2.0 * (6.0 / d**2 * v * y_tol + (4.0 / d * v + g.approach_turn_rate) * phi_tol)
    return acc * window_s / m.r_mm + m.b_mm * omega / m.r_mm


def test_wheel_speeds_change_no_faster_than_the_approach_allows(paper):
    """Before the fix the wheels went from -4.5 to +0.7 rad/s within ~10 ms (3.2 rad/s
    between samples 10 ms apart); the bound here is about 1.0 rad/s, the run does 0.7."""
    res = paper
    k4, e0 = handover(res)
    assert max_wheel_change(res, k4) <= wheel_change_bound(res, e0)


def test_final_lateral_and_skew_errors_well_under_the_handover_tolerance(paper):
    """q4 removes what q1 left: a tenth of aligned_y_mm / aligned_phi_deg at the end
    (before the fix the final y sat at aligned_y_mm, 2.0e-3 mm)."""
    res = paper
    sc = res.scenario
    assert abs(res.x[-1, S.Y] - sc.y_target_mm) <= 0.1 * sc.switching.aligned_y_mm
    assert abs(math.degrees(res.x[-1, S.PHI]) - sc.phi_target_deg) <= (
        0.1 * sc.switching.aligned_phi_deg)


def test_steering_jump_still_bounded_by_aligned_steer(paper):
    res = paper
    s = res.summary()
    assert s["converged"]
    bound = res.scenario.switching.aligned_steer_deg
    for sj in res.steering_jumps:
        if sj.edge.endswith("q4") or "->q4" in sj.edge:
            assert sj.max_abs_deg <= bound + 1e-9
    assert s["steering_jump_q1_q4_deg"] is None or s["steering_jump_q1_q4_deg"] <= bound + 1e-9


def test_sampled_noisy_loop_hands_over_smoothly_and_converges(sampled):
    """The 2 kHz loop with sensor noise: converged, the same wheel-speed bound, and the
    final y well under aligned_y_mm (half of it: the position noise is 1 um, so a
    tenth would be below what the sensor resolves)."""
    res = sampled
    s = res.summary()
    assert s["converged"], s["final"]
    k4, e0 = handover(res)
    assert max_wheel_change(res, k4) <= wheel_change_bound(res, e0)
    assert abs(s["final"]["y_mm"]) <= 0.5 * res.scenario.switching.aligned_y_mm


@pytest.mark.parametrize("engine", ["reference", "fast"])
def test_box_corner_hands_over_without_overshoot(engine):
    res = simulate(paper_scenario(x0_mm=-20, y0_mm=-10, phi0_deg=-5, t_end_s=15.0),
                   engine=engine)
    assert res.summary()["converged"]
    lam = approach_rates(res.scenario)[0]
    k4, e0 = handover(res)
    e = res.x[k4:, S.X] - res.scenario.x_target_mm
    eps = slack_mm_s(res.scenario) / (math.e * lam) + 1e-6
    assert np.abs(e).max() <= abs(e0) + eps
    assert max_wheel_change(res, k4) <= wheel_change_bound(res, e0)
    assert abs(res.x[-1, S.Y] - res.scenario.y_target_mm) <= (
        0.1 * res.scenario.switching.aligned_y_mm)


def _aligned_state(x_mm, xdot_mm_s, r=10.0):
    xs = np.zeros(N_STATE)
    xs[S.X] = x_mm
    xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = xdot_mm_s / r  # zero steering: x_dot = r theta_dot
    return xs


def test_handover_guard_wants_the_monotone_approach_sector():
    """Aligned in y, phi and steering, lateral reference done: the guard then fires only
    while the sheet moves towards the target no faster than lambda |x - x_T| (+ slack)."""
    from sheetsteer.nips.automaton import guard_aligned
    from sheetsteer.problem import system_of

    sc = paper_scenario(x0_mm=-5.0, y0_mm=0.0, phi0_deg=0.0)
    p = system_of(sc).packed
    lam = approach_rates(sc)[0]
    tol = slack_mm_s(sc)
    t = 100.0  # long after the lateral reference is done
    e = -6.0
    assert guard_aligned(t, _aligned_state(e, -45.0), p) < 0  # leaving the target
    assert guard_aligned(t, _aligned_state(e, 0.0), p) > 0  # at rest
    assert guard_aligned(t, _aligned_state(e, 0.5 * lam * abs(e)), p) > 0  # towards, slowly
    assert guard_aligned(t, _aligned_state(e, lam * abs(e) + 2 * tol), p) < 0  # too fast
    assert guard_aligned(t, _aligned_state(0.0, 0.0), p) > 0  # at rest on the target
