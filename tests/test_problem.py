"""One problem per run, one spec rule, one row builder, and the engine that ran said."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.engines import fast, reference
from sheetsteer.hybrid import TerminationCause
from sheetsteer.model.state import N_STATE, S
from sheetsteer.nips import spec as spec_rule
from sheetsteer.nips.automaton import SheetMode
from sheetsteer.problem import Problem, spec_of
from sheetsteer.result import METRIC_COLUMNS, RunMetrics
from sheetsteer.simulate import run_metrics
from sheetsteer.studies.sweep import run_case


def test_problem_builds_the_automaton_once(monkeypatch):
    """simulate() builds H once, whatever engine runs (it used to be three times)."""
    import sheetsteer.problem as problem

    calls = []
    real = problem.build_automaton
    monkeypatch.setattr(problem, "build_automaton",
                        lambda sw, **kw: calls.append(1) or real(sw, **kw))
    for engine in ("fast", "reference"):
        calls.clear()
        simulate(paper_scenario(t_end_s=0.05), engine=engine)
        assert len(calls) == 1, engine
    calls.clear()
    simulate(paper_scenario(t_end_s=0.01, control_rate_hz=2000.0))
    assert len(calls) == 1


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_the_engine_that_ran_is_reported(engine):
    res = simulate(paper_scenario(t_end_s=0.05), engine=engine)
    assert res.engine == engine and res.summary()["engine"] == engine
    sampled = simulate(paper_scenario(t_end_s=0.01, control_rate_hz=2000.0), engine=engine)
    name = f"sampled-{engine}"
    assert sampled.engine == name and sampled.summary()["engine"] == name


def _q2_with_zero_steering(t_end=0.05):
    """q2 entered with zero steering: E2 is singular, so q2's law fails at once."""
    pb = Problem.from_scenario(paper_scenario(t_end_s=t_end))
    x0 = pb.x0.copy()
    x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = 0.7  # inside the hysteresis band: no edge fires
    return dataclasses.replace(pb, x0=x0, mode0=SheetMode.Q2)


def test_a_failing_law_ends_a_compiled_run_with_a_named_cause():
    """No exception, no silent rerun elsewhere: FLOW_ERROR, as the reference engine says."""
    pb = _q2_with_zero_steering()
    run = fast.run(pb)
    sol, ref = run.solution, reference.run(pb).solution
    assert sol.termination is TerminationCause.FLOW_ERROR
    assert ref.termination is TerminationCause.FLOW_ERROR
    assert "control law failed" in sol.message and "'q2'" in sol.message
    assert sol.t[-1] == ref.t[-1] == 0.0
    row = RunMetrics.of(run.engine, run.rows, run.x_end, run.message, run.extras).row()
    assert row["engine"] == "fast" and row["status"] == "flow-error" and not row["converged"]


def test_on_the_fly_convergence_is_judged_alike_by_every_engine_and_the_sweep():
    """The compiled spec check had no on-the-fly branch: every such sweep row said False."""
    sc = on_the_fly_scenario(500.0, timing_error_mm=0.5, y0_mm=5.0, phi0_deg=2.0)
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    m = run_metrics(sc)
    row = run_case({k: v for k, v in sc.flat().items()
                    if k in ("x0_mm", "x_target_mm", "t_end_s", "process_speed_mm_s")},
                   {"y0_mm": 5.0, "phi0_deg": 2.0}, 0)
    assert fast.summary()["converged"] and ref.summary()["converged"]
    assert m.converged and row["converged"] and row["engine"] == "fast"
    assert m.t_converged_s == pytest.approx(fast.summary()["t_converged_s"], abs=1e-3)
    assert m.t_converged_s == pytest.approx(ref.summary()["t_converged_s"], abs=1e-3)


def test_the_spec_rule_by_hand():
    """The rule itself, on states built to sit just inside or outside each limit."""
    sc = paper_scenario(x_target_mm=1.0, y_target_mm=-2.0, phi_target_deg=0.5)
    sv = spec_of(sc)
    x = np.zeros(N_STATE)
    x[S.X], x[S.Y], x[S.PHI] = 1.0, -2.0, math.radians(0.5)
    assert spec_rule.within_spec(3.0, x, sv)
    for ix, bad in ((S.X, 1.011), (S.Y, -2.011), (S.PHI, math.radians(0.511)),
                    (S.THETA1_DOT, 0.011), (S.THETA2_DOT, -0.011),
                    (S.PHI1, math.radians(0.011)), (S.PHI2, -math.radians(0.011))):
        y = x.copy()
        y[ix] = bad
        assert not spec_rule.within_spec(3.0, y, sv), S(ix).name
    # on the fly: x is judged against the schedule x_T + v t; the wheels may turn
    fly = on_the_fly_scenario(500.0)
    sv = spec_of(fly)
    x = np.zeros(N_STATE)
    x[S.X] = fly.x_target_mm + 500.0 * 0.2 + 0.009
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = 50.0
    assert spec_rule.within_spec(0.2, x, sv)
    assert spec_rule.schedule_error(0.2, x, sv) == pytest.approx(0.009)
    assert not spec_rule.within_spec(0.2 + 0.011 / 500.0 + 0.009 / 500.0, x, sv)


def test_the_spec_rule_over_a_box():
    """within_spec_box: +1 / -1 only where every point of the box is in / out of spec.

    By hand: a box around the target inside the limits (+1), one wholly past the
    x limit (-1), one straddling it (0); then against the pointwise rule on the
    corners and random points of random boxes (a decided box never meets a point
    of the other verdict).  On the fly it decides nothing.
    """
    sc = paper_scenario(x_target_mm=1.0, y_target_mm=-2.0, phi_target_deg=0.5)
    sv = spec_of(sc)
    c = np.zeros(N_STATE)
    c[S.X], c[S.Y], c[S.PHI] = 1.0, -2.0, math.radians(0.5)
    w = np.empty(N_STATE), np.empty(N_STATE)

    def box(lo, hi):
        return spec_rule.within_spec_box(3.0, lo, hi, sv, *w)

    assert box(c - 0.004 * np.pi / 180, c + 0.004 * np.pi / 180) == 1  # 0.004 deg, um
    lo, hi = c.copy(), c.copy()
    lo[S.X], hi[S.X] = 1.02, 1.5  # x error 0.02 .. 0.5 mm > 0.01 mm
    assert box(lo, hi) == -1
    lo[S.X] = 0.995  # now the box holds in-spec points too
    assert box(lo, hi) == 0
    rng = np.random.default_rng(5)
    scale = np.ones(N_STATE)  # each component over about its limit (0.01 mm, deg, rad/s)
    scale[[S.X, S.Y, S.THETA1_DOT, S.THETA2_DOT]] = 0.01
    scale[[S.PHI, S.PHI1, S.PHI2]] = math.radians(0.01)
    verdicts = set()
    for _ in range(400):
        a = c + scale * rng.uniform(-1.3, 1.0, N_STATE)
        b = a + scale * rng.uniform(0.0, 0.3, N_STATE)
        v = box(a, b)
        verdicts.add(v)
        pts = [a + (b - a) * rng.uniform(0, 1, N_STATE) for _ in range(30)]
        pts += [np.where(rng.uniform(0, 1, N_STATE) < 0.5, a, b) for _ in range(30)]
        inside = {spec_rule.within_spec(3.0, q, sv) for q in pts}
        if v == 1:
            assert inside == {True}
        elif v == -1:
            assert inside == {False}
    assert verdicts == {-1, 0, 1}
    fly = spec_of(on_the_fly_scenario(500.0))
    assert spec_rule.within_spec_box(0.2, c, c, fly, *w) == 0


def test_one_record_for_every_row():
    """A sampled run's row and a compiled run's row come from the same RunMetrics."""
    assert METRIC_COLUMNS[0] == "engine" and len(set(METRIC_COLUMNS)) == len(METRIC_COLUMNS)
    sc = paper_scenario(t_end_s=0.3)
    full = simulate(sc).metrics()
    fast = run_metrics(sc)
    assert full.engine == fast.engine == "fast"
    for k in ("final_x_mm", "final_y_mm", "final_phi_deg", "max_abs_steering_deg"):
        assert getattr(full, k) == pytest.approx(getattr(fast, k), rel=1e-9, abs=1e-12), k
    assert full.switch_count == fast.switch_count
    bad = run_case({}, {"x0_mm": 1e4}, 0)
    assert bad["status"] == "invalid" and bad["engine"] == "none" and "x0_mm" in bad["message"]
    assert list(bad) == list(METRIC_COLUMNS)


def test_the_compiled_sampled_loop_tracks_a_plan_as_the_python_loop_does():
    """reference = optimal on the 2 kHz noisy loop: the compiled loop has the plan's guards."""
    sc = paper_scenario(reference="optimal", control_rate_hz=2000.0, sensor_noise=True,
                        t_end_s=0.4)
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    assert (fast.engine, ref.engine) == ("sampled-fast", "sampled-reference")
    assert [j.edge for j in fast.hybrid.jumps] == [j.edge for j in ref.hybrid.jumps]
    assert abs(fast.x[-1] - ref.x[-1]).max() <= 1e-6
    s = fast.summary()
    assert s["converged"] and s["t_converged_s"] <= 2.0 * s["t_optimal_s"]  # issue 9 target
