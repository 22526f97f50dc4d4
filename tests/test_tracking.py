"""Tracking the time-optimal plan (issue 9, items 2 and 3): reference = "optimal".

Independent facts, and their tolerances:

* the quintic Hermite cell reproduces any quintic exactly (1e-9 relative);
* the table is the plan's own trajectory: at its knots it is the plan's
  state (1e-6 mm, the planner's re-simulation bound), and its derivatives are
  the derivatives of its values (central differences, 1e-5 relative);
* the designed fact: the plan's held inputs, integrated here by scipy
  (independently of the tabulation), are a trajectory the rigid plant can
  follow; the automaton started at rest on it follows it, through q3's
  start, q1, the reversals in q2, until the final stop: 1e-7 mm before the
  first reversal (measured 1.3e-9) and 1e-4 mm over the whole plan (measured
  6e-6 in y: the plan's delta is 0 only at its nodes, O(h^2) between, and q1
  and q2 drive delta to exactly 0);
* a plan reverses one wheel at a time, and at that instant the other nip's
  steering is 0 (delta = 0): the reason q2 cannot hold the steering on a plan;
* the issue's targets (see README, "Tracking the plan").
"""

from __future__ import annotations

import csv
import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sheetsteer import ConfigError, on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.control import plan_reference as tab
from sheetsteer.hybrid import simulate_hybrid
from sheetsteer.model import numeric
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import REF_TABLE, SheetMode
from sheetsteer.planning import PLAN_COLUMNS
from sheetsteer.planning.tracking import reference_table
from sheetsteer.problem import Problem

OPTIMAL = {"reference": "optimal"}


@pytest.fixture(scope="module")
def paper_problem() -> Problem:
    return Problem.from_scenario(paper_scenario(t_end_s=0.3, **OPTIMAL))


def plan_truth(p, mech):
    """The plan's held inputs integrated by scipy: a dense trajectory t -> 9-state."""
    xs, h, sols = p.state_at(0.0), p.h_s, []
    for k in range(p.n_intervals):
        u = p.inputs[:, k].copy()
        sol = solve_ivp(lambda t, x, u=u: numeric.plant_flow(t, x, u, mech),
                        (k * h, (k + 1) * h), xs, method="DOP853", rtol=1e-12, atol=1e-12,
                        dense_output=True)
        sols.append(sol.sol)
        xs = sol.y[:, -1]
    return lambda t: sols[min(int(t / h), p.n_intervals - 1)](t)


# --- the table ------------------------------------------------------------------------
def test_hermite_cell_is_exact_for_quintics():
    rng = np.random.default_rng(3)
    c = rng.normal(size=6)
    f = np.polynomial.Polynomial(c)
    d1, d2 = f.deriv(1), f.deriv(2)
    h = 0.37
    for s in np.linspace(0, 1, 11):
        got = tab._hermite5(s, h, f(0), d1(0), d2(0), f(h), d1(h), d2(h))
        want = (f(s * h), d1(s * h), d2(s * h))
        assert np.allclose(got, want, rtol=1e-9, atol=1e-9)


def test_table_is_the_plans_trajectory(paper_problem):
    p, params = paper_problem.plan, paper_problem.params
    mech = paper_problem.scenario.mechanism
    truth = plan_truth(p, mech)
    for t in np.linspace(0.0, p.T_s, 61)[1:-1]:  # the plan's nodes
        ref = tab.tabulated_reference_at(t, params, REF_TABLE)
        xs = truth(t)
        assert abs(ref[0] - xs[S.X]) < 1e-6 and abs(ref[3] - xs[S.Y]) < 1e-6
        assert abs(ref[6] - xs[S.PHI]) < 1e-9
        w1, _, w2, _ = tab.tabulated_wheels_at(t, params, REF_TABLE)
        assert abs(w1 - xs[S.THETA1_DOT]) < 1e-6 and abs(w2 - xs[S.THETA2_DOT]) < 1e-6
    h = 1e-7
    dt = params[REF_TABLE + 1]
    for t in (np.arange(3, 597, 7) + 0.5) * dt:  # inside cells: the inputs jump at knots
        a, m, b = (np.array(tab.tabulated_reference_at(tt, params, REF_TABLE))
                   for tt in (t - h, t, t + h))
        for i in (0, 3, 6):  # value -> slope -> curvature
            assert (b[i] - a[i]) / (2 * h) == pytest.approx(m[i + 1], rel=1e-5, abs=1e-5)
            assert (b[i + 1] - a[i + 1]) / (2 * h) == pytest.approx(m[i + 2], rel=1e-5,
                                                                      abs=1e-2)
    end = tab.tabulated_reference_at(p.T_s + 1.0, params, REF_TABLE)
    assert end[1] == end[2] == end[4] == end[7] == 0.0  # at rest after the plan


def test_table_of_a_trivial_plan_holds_the_start():
    from sheetsteer.problem import plan_of

    p = plan_of(paper_scenario(x0_mm=0.0, y0_mm=0.0, phi0_deg=0.0))
    table = reference_table(p)
    assert tab.tabulated_reference_at(0.5, table, 0)[:4] == (0.0, 0.0, 0.0, 0.0)


# --- the designed fact: on an exactly feasible plan, zero feedback ----------------------
def test_run_from_rest_follows_the_plan(paper_problem):
    pb = paper_problem
    p = pb.plan
    truth = plan_truth(p, pb.scenario.mechanism)
    sol = simulate_hybrid(pb.automaton, pb.x0, SheetMode.Q3, (0.0, p.T_s), pb.params,
                          rtol=1e-11, atol=1e-12, max_step=1e-3, sample_dt=1e-4)
    assert sol.success
    edges = [j.edge.split()[0] for j in sol.jumps]
    assert edges[0] == "q3->q1" and edges[-1] == "q1->q3" and "q1->q2" in edges
    t_rev = next(j.t for j in sol.jumps if j.edge.startswith("q1->q2"))
    err = np.array([np.abs(x[:3] - truth(t)[:3]) for t, x in zip(sol.t, sol.x, strict=True)])
    assert err[sol.t < t_rev].max() < 1e-7
    assert err.max() < 1e-4


def test_a_plan_reverses_one_wheel_with_the_other_nip_straight(paper_problem):
    """delta = 0 ties sin(phi1) theta1_dot to sin(phi2) theta2_dot: held steering in q2
    would pin the reversing wheel to a fixed fraction of the other (see law_q2)."""
    p = paper_problem.plan
    tbl = p.table()
    for rev, other in (("theta1_dot_rad_s", "phi2_deg"), ("theta2_dot_rad_s", "phi1_deg")):
        w = tbl[rev][:-1]
        k = np.flatnonzero(np.sign(w[1:]) * np.sign(w[:-1]) < 0)
        assert len(k) == 1  # each wheel reverses once
        k = k[0]
        t0 = np.interp(0.0, [w[k + 1], w[k]] if w[k] > 0 else [w[k], w[k + 1]],
                       [tbl["t_s"][k + 1], tbl["t_s"][k]] if w[k] > 0
                       else [tbl["t_s"][k], tbl["t_s"][k + 1]])
        assert abs(np.interp(t0, tbl["t_s"], tbl[other])) < 0.05  # deg; vs 2-3 deg elsewhere


# --- the targets --------------------------------------------------------------
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_paper_case_continuous_within_1p5_t_star(engine):
    res = simulate(paper_scenario(t_end_s=0.5, **OPTIMAL), engine=engine)
    s = res.summary()
    assert res.success, res.message
    assert s["reference"] == "optimal"
    assert s["t_optimal_s"] == pytest.approx(0.1007, abs=5e-4)
    assert s["converged"] and s["t_converged_s"] <= 1.5 * s["t_optimal_s"]
    assert s["optimality"] == pytest.approx(s["t_converged_s"] / s["t_optimal_s"])
    # measured 1.212 since the smooth q4 hand-over of issue 7 (critically damped at 8/s);
    # 1.142 with the former 100/s approach servo
    assert s["optimality"] < 1.25
    assert [m["mode"] for m in s["modes"]] == ["q3", "q1", "q2", "q1", "q2", "q1", "q3", "q4"]
    f = s["final"]
    assert abs(f["x_mm"]) < 1e-3 and abs(f["y_mm"]) < 1e-3 and abs(f["phi_deg"]) < 1e-3
    assert s["plan"]["limit_fraction"] == 0.85 and s["plan"]["T_s"] > s["t_optimal_s"]


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_case_sampled_noisy_within_2_t_star(seed):
    sc = paper_scenario(t_end_s=0.5, control_rate_hz=2000, sensor_noise=True, sensor_seed=seed,
                        **OPTIMAL)
    res = simulate(sc)
    s = res.summary()
    assert res.engine == "sampled-fast" and res.success
    assert s["converged"] and s["t_converged_s"] <= 2.0 * s["t_optimal_s"], s["t_converged_s"]
    assert s["singular_samples"] == 0
    assert s["max_abs_steering_deg"] <= 30.0


def test_fallback_hands_a_missed_end_to_q4_after_the_plan(paper_problem):
    """The guard of the fallback (automaton.alignment_error): a sheet at rest on x, y with
    a skew of 0.03 deg (3 x the spec, 15 x the hand-over tolerance) is not aligned until
    PLAN_FALLBACK_S after the plan's end, and aligned from then on; the guard is
    continuous in t.  The paper's reference never hands it over."""
    from sheetsteer.nips.automaton import PLAN_FALLBACK_S, P, guard_aligned

    p = paper_problem.params
    t_fb = p[P.T_LATERAL_DONE] + PLAN_FALLBACK_S
    xs = np.zeros(9)
    xs[S.PHI] = math.radians(0.03)
    assert guard_aligned(t_fb - 1e-4, xs, p) < 0 < guard_aligned(t_fb + 1e-4, xs, p)
    assert guard_aligned(t_fb, xs, p) == pytest.approx(0.0, abs=1e-12)
    assert guard_aligned(t_fb - 1e-7, xs, p) == pytest.approx(-1e-7, rel=1e-6)  # slope 1/s
    xs[S.PHI1] = math.radians(0.05)  # the steering must still be straight (q4 holds it)
    assert guard_aligned(t_fb + 0.1, xs, p) < 0
    paper = Problem.from_scenario(paper_scenario(t_end_s=0.3)).params
    xs[S.PHI1] = 0.0
    assert all(guard_aligned(t, xs, paper) < 0 for t in (0.1, 1.0, 10.0))


def test_fallback_recovers_a_missed_end_on_the_noisy_loop():
    """(10, -10, 2 deg) on the 2 kHz noisy loop ends its plan in q3 at rest with a skew of
    0.0104 deg (above the 0.01 deg spec, 5 x the hand-over tolerance); the fallback hands
    it to q4, which turns it on the spot.  (Before the plan's feedforward was averaged over
    the period, (20, -10, 5 deg) was such a pose, 0.015 deg off; it now ends aligned.)"""
    from sheetsteer.nips.automaton import PLAN_FALLBACK_S

    sc = paper_scenario(x0_mm=10.0, y0_mm=-10.0, phi0_deg=2.0, t_end_s=0.4,
                        control_rate_hz=2000, sensor_noise=True, **OPTIMAL)
    res = simulate(sc)
    s = res.summary()
    assert res.engine == "sampled-fast" and s["converged"], s["final"]
    q4 = [a for m, a, _ in res.mode_intervals() if m == "q4"]
    t_fb = s["plan"]["T_s"] + 5.0 / sc.gains.wheel_servo + PLAN_FALLBACK_S
    assert len(q4) == 1 and q4[0] >= t_fb - 1e-9  # the fallback, not the aligned hand-over
    before = res.x[np.searchsorted(res.t, q4[0]) - 1]  # the sample before q4: not aligned
    assert math.degrees(abs(before[S.PHI])) > 2 * sc.switching.aligned_phi_deg
    assert abs(s["final"]["phi_deg"]) < 0.01 and s["optimality"] < 2.0


CORNERS = [(x, y, p) for x in (-20.0, 20.0) for y in (-10.0, 10.0) for p in (-5.0, 5.0)]


def test_core_box_sample_continuous():
    """The 8 corners and 8 seeded interior cases: all converge, median <= 1.5, p95 <= 2."""
    rng = np.random.default_rng(2026)
    cases = CORNERS + [tuple(v) for v in np.column_stack(
        [rng.uniform(-20, 20, 8), rng.uniform(-10, 10, 8), rng.uniform(-5, 5, 8)])]
    ratios = []
    for x0, y0, p0 in cases:
        s = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=0.4,
                                    **OPTIMAL)).summary()
        assert s["converged"], (x0, y0, p0, s["final"])
        ratios.append(s["optimality"])
    assert np.median(ratios) <= 1.5 and np.percentile(ratios, 95) <= 2.0, ratios


def test_on_the_fly_registers_within_1p2_minimum_travel():
    sc = on_the_fly_scenario(500.0, y0_mm=5.0, phi0_deg=2.0, final_pos_tol_mm=0.05,
                             final_phi_tol_deg=0.05, **OPTIMAL)
    s = simulate(sc).summary()
    assert s["travel_optimal_mm"] == pytest.approx(36.4, abs=0.5)
    assert "t_optimal_s" not in s
    assert s["correction_distance_mm"] <= 1.2 * s["travel_optimal_mm"]
    assert s["optimality"] == pytest.approx(s["correction_distance_mm"] / s["travel_optimal_mm"])
    assert abs(s["timing_error_mm"]) < 0.05


# --- the paper reference: unchanged, and measured against the optimum -------------------
def test_paper_reference_summary_reports_the_distance_to_optimal(paper_result):
    s = paper_result.summary()
    assert s["reference"] == "paper"
    # the paper reference is untouched by planning: 4.240 s, as without issue 9
    # (3.992 s before issue 7's smooth hand-over to q4)
    assert s["t_converged_s"] == pytest.approx(4.240, abs=0.01)
    assert s["t_optimal_s"] == pytest.approx(0.1007, abs=5e-4)
    assert s["optimality"] == pytest.approx(s["t_converged_s"] / s["t_optimal_s"])
    assert "plan" not in s


def test_bad_reference_names_the_parameter():
    with pytest.raises(ConfigError,
                       match="reference must be one of 'paper' or 'optimal' or 'onboard'"):
        paper_scenario(reference="fastest")
    with pytest.raises(ConfigError, match="plan_limit_fraction"):
        paper_scenario(plan_limit_fraction=1.5)


def test_infeasible_optimal_reference_names_the_constraint():
    with pytest.raises(ConfigError, match="t_end_s"):
        Problem.from_scenario(paper_scenario(t_end_s=0.02, **OPTIMAL))


# --- command line ---------------------------------------------------------------------
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sheetsteer.cli", *args], capture_output=True,
                          text=True)


def test_cli_plan_writes_the_csv(tmp_path):
    out = tmp_path / "p" / "plan.csv"
    proc = _cli("plan", "--x0", "-10", "--y0", "10", "--phi0", "4", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "T = 0.1007 s" in proc.stdout
    rows = list(csv.reader(io.StringIO(out.read_text())))
    assert tuple(rows[0]) == PLAN_COLUMNS and len(rows) == 602
    assert float(rows[-1][0]) == pytest.approx(0.1007, abs=5e-4)
    bad = _cli("plan", "--t-end", "0.02", "--out", str(tmp_path / "x.csv"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "t_end_s" in bad.stderr


def test_cli_simulate_reference_optimal(tmp_path):
    out = tmp_path / "o"
    proc = _cli("simulate", "--reference", "optimal", "--t-end", "0.3", "--no-figures",
                "--quiet", "--engine", "reference", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["reference"] == "optimal" and s["params"]["reference"] == "optimal"
    assert s["converged"] and math.isclose(s["optimality"], s["t_converged_s"] / s["t_optimal_s"])
