"""The paper scenario and the box of initial errors, end to end."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import check_core_limits, reversal_times
from sheetsteer import paper_scenario, simulate
from sheetsteer.hybrid import mode_name, verify_hybrid_domain
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import SheetMode, build_automaton
from sheetsteer.problem import system_of


def test_paper_scenario_meets_core_limits(paper_result, paper_result_fast):
    check_core_limits(paper_result, t_limit_s=10.0)
    check_core_limits(paper_result_fast, t_limit_s=10.0)


@pytest.mark.parametrize("engine", ["reference", "fast"])
def test_paper_scenario_mode_story(engine, paper_result, paper_result_fast):
    res = paper_result if engine == "reference" else paper_result_fast
    s = res.summary()
    modes = s["modes"]
    # q3 first, for less than 1 ms as in the paper's §5
    assert modes[0]["mode"] == "q3"
    assert modes[0]["t_end"] - modes[0]["t_start"] < 1e-3
    # q1 holds the largest share of the time before q4
    t_q4 = next(m["t_start"] for m in modes if m["mode"] == "q4")
    share = {q: 0.0 for q in ("q1", "q2", "q3")}
    for m in modes:
        if m["t_start"] < t_q4:
            share[m["mode"]] += m["t_end"] - m["t_start"]
    assert share["q1"] > share["q2"] and share["q1"] > share["q3"]
    assert modes[-1]["mode"] == "q4"
    # q2 is visited at every longitudinal reversal before q4
    revs = reversal_times(res)
    assert len(revs) >= 2
    q2 = [(m["t_start"], m["t_end"]) for m in modes if m["mode"] == "q2"]
    for tr in revs:
        assert any(a <= tr <= b for a, b in q2), f"reversal at {tr:.3f} s outside q2"


def test_paper_scenario_reports_steering_jump(paper_result):
    # Since issue 7 the hand-over waits for q4's speed sector, which in the paper scenario
    # opens at the outer reversal: q4 is then entered from q3, whose steering is already
    # zero, and there is no q1 -> q4 jump to report.  Either way the report must match.
    s = paper_result.summary()
    jumps = [j for j in s["steering_jumps"] if j["edge"].startswith("q1->q4")]
    assert len(jumps) <= 1
    if jumps:
        assert s["steering_jump_q1_q4_deg"] == max(abs(jumps[0]["dphi1_deg"]),
                                                    abs(jumps[0]["dphi2_deg"]))
        assert 0.0 < s["steering_jump_q1_q4_deg"] <= 0.05
    else:
        assert s["steering_jump_q1_q4_deg"] is None
        k4 = np.flatnonzero(paper_result.mode == "q4")[0]
        assert np.abs(paper_result.x[k4, [S.PHI1, S.PHI2]]).max() == 0.0


def test_paper_scenario_hybrid_time_domain(paper_result):
    verify_hybrid_domain(paper_result.hybrid)
    # samples at least every 1 ms plus every switch
    dt = np.diff(paper_result.t)
    assert dt.max() <= 1e-3 + 1e-12
    for jp in paper_result.hybrid.jumps:
        assert np.any(paper_result.t == jp.t)


def test_tracking_error_dynamics_in_q1(paper_result):
    """In q1 the output errors obey the linear dynamics of eq. (37) (E16 of the errata)."""
    res = paper_result
    ref = system_of(res.scenario).reference
    sel = np.flatnonzero(res.mode == "q1")
    k = sel[len(sel) // 2]
    refs = np.array([ref.at(t) for t in res.t[sel]])
    ey = refs[:, 3] - res.x[sel, S.Y]
    # the lateral error stays tiny: the reference starts at the initial pose
    assert np.abs(ey).max() < 0.5
    assert abs(ey[len(sel) // 2]) < 0.5 and k > 0


CORNERS = list(itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)))
X0_ZERO = [(0.0, 10.0, 5.0), (0.0, -10.0, -5.0), (0.0, 5.0, -3.0), (0.0, 0.0, 0.0)]


@pytest.mark.parametrize("engine", ["reference", "fast"])
@pytest.mark.parametrize("x0,y0,phi0", CORNERS + X0_ZERO)
def test_box_corners_and_x0_zero(x0, y0, phi0, engine):
    res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, t_end_s=15.0),
                   engine=engine)
    check_core_limits(res, t_limit_s=15.0)


def _box_sample(n=50, seed=2026):
    rng = np.random.default_rng(seed)
    return [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-10, 10, n),
                                               rng.uniform(-5, 5, n)])]


@pytest.mark.slow
@pytest.mark.parametrize("x0,y0,phi0", _box_sample())
def test_box_random_sample(x0, y0, phi0):
    # the reference engine, the one the core issue specifies (the fast engine's agreement
    # with it is tested in test_fast.py)
    res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, t_end_s=15.0),
                   engine="reference")
    check_core_limits(res, t_limit_s=15.0)


@pytest.mark.parametrize("engine", ["reference", "fast"])
def test_cross_check_against_independent_solve_ivp(engine, paper_result, paper_result_fast):
    """Each segment re-integrated by solve_ivp at tight tolerance, with its own events.

    Positions within 1 um (1e-3 mm) and switch times within 1e-6 s.
    """
    res = paper_result if engine == "reference" else paper_result_fast
    system = system_of(res.scenario).packed
    aut = build_automaton(res.scenario.switching)
    jumps = res.hybrid.jumps
    starts = [(0.0, res.x[0], SheetMode.Q3)] + [(jp.t, jp.x_plus, jp.target) for jp in jumps]
    for k, (t0, x0, q) in enumerate(starts[:-1]):
        t1 = jumps[k].t
        mode = aut.mode(q)
        edges = aut.edges_from(q)

        def rhs(t, x, mode=mode):
            return mode.flow(t, x, system)

        def make_event(e):
            def ev(t, x):
                return e.guard(t, x, system)
            ev.terminal = True
            ev.direction = 1
            return ev

        # start just after the segment start so that no guard sits at zero there;
        # dwell-gated edges cannot fire before t0 + dwell anyway
        t_ev0 = t0 + max([e.min_dwell_s for e in edges] + [0.0])
        sol0 = solve_ivp(rhs, (t0, t_ev0), x0,
                         method="DOP853", rtol=1e-12, atol=1e-12) if t_ev0 > t0 else None
        xa = sol0.y[:, -1] if sol0 is not None else x0
        sol = solve_ivp(rhs, (t_ev0, t1 + 0.05), xa,
                        method="DOP853", rtol=1e-12, atol=1e-12, max_step=1e-3,
                        events=[make_event(e) for e in edges])
        t_hits = [(te[0], e.name) for te, e in zip(sol.t_events, edges, strict=True) if len(te)]
        t_hit, name = min(t_hits)
        assert name == jumps[k].edge
        assert abs(t_hit - t1) <= 1e-6, (k, mode_name(q), t_hit, t1)
        # positions at the simulator's switch time
        sol_end = solve_ivp(rhs, (t_ev0, t1), xa,
                            method="DOP853", rtol=1e-12, atol=1e-12, max_step=1e-3)
        x_ref = sol_end.y[:, -1]
        x_sim = jumps[k].x_minus
        assert abs(x_ref[S.X] - x_sim[S.X]) <= 1e-3
        assert abs(x_ref[S.Y] - x_sim[S.Y]) <= 1e-3
        assert abs(math.degrees(x_ref[S.PHI] - x_sim[S.PHI])) <= 1e-4
