"""Each event feature of the automaton, in every engine, by a case where it changes the outcome.

The features are those of ``nips/automaton.py::build_automaton``: the minimum
dwell of the wheel-speed edges, the edge priorities, the hysteresis band of the
wheel-speed guards (low < high) and the choice between q2 and q3 when the wheels
slow down at a reversal (q2 when E2 is well conditioned, q3 when the steering is
near zero).  The engines are the reference simulator (the generic
``simulate_hybrid``), the compiled fast engine, and the sampled-data loop (the
generic ``Controller`` evaluating the guards on 2 kHz samples).

Every case is run twice, with the feature on and changed, and the test asserts
that the outcome differs in the way the feature's definition says it must.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sheetsteer import paper_scenario
from sheetsteer.engines import fast, python_loop, reference
from sheetsteer.hybrid import TerminationCause
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import SheetMode, SwitchingParams
from sheetsteer.problem import Problem

ENGINES = ("reference", "fast", "sampled")
CONTINUOUS = ("reference", "fast")
RATE_HZ = 2000.0  # sampled loop: one sample every 0.5 ms
DEFAULT = SwitchingParams()
LOW, HIGH, DWELL = (DEFAULT.wheel_speed_low_rad_s, DEFAULT.wheel_speed_high_rad_s,
                    DEFAULT.min_dwell_s)
Q1, Q2, Q3, Q4 = SheetMode.Q1, SheetMode.Q2, SheetMode.Q3, SheetMode.Q4


def problem(engine: str, *, mode0: SheetMode | None = None, wheels: float | None = None,
            steer_deg: float | None = None, automaton=None, **params) -> Problem:
    """The problem of ``paper_scenario(**params)``, optionally started elsewhere.

    ``wheels`` sets both wheel speeds [rad/s] and ``steer_deg`` both steering
    angles of the initial state (equal on both nips, so that the constraint
    error delta is zero); ``mode0`` the initial mode.
    """
    if engine == "sampled":
        params = {"control_rate_hz": RATE_HZ, **params}
    pb = Problem.from_scenario(paper_scenario(**params))
    x0 = pb.x0.copy()
    if wheels is not None:
        x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = wheels
    if steer_deg is not None:
        x0[S.PHI1] = x0[S.PHI2] = math.radians(steer_deg)
    changes = {"x0": x0}
    if mode0 is not None:
        changes["mode0"] = mode0
    if automaton is not None:
        changes["automaton"] = automaton(pb.automaton)
    return dataclasses.replace(pb, **changes)


def run(pb: Problem, engine: str):
    """(jumps, termination) of one run on ``engine``."""
    if engine == "reference":
        run = reference.run(pb)
        return run.jumps, run.termination
    if engine == "fast":
        run = fast.run(pb, record=False)
        return run.jumps, run.termination
    assert pb.scenario.sampled.control_rate_hz == RATE_HZ
    run = python_loop.run(pb)
    return run.jumps, run.termination


def edges(jumps) -> list[str]:
    return [f"{j.source.value}>{j.target.value}" for j in jumps]


def slowest(x) -> float:
    return min(abs(x[S.THETA1_DOT]), abs(x[S.THETA2_DOT]))


def dwell_end(dwell: float, engine: str) -> float:
    """When an edge enabled since t = 0 may first fire [s]: at the dwell in continuous
    time, at the first sample at or after it in the sampled loop."""
    if engine in CONTINUOUS:
        return dwell
    return math.ceil(dwell * RATE_HZ - 1e-9) / RATE_HZ


# ------------------------------------------------------------------------------ dwell
# q1 started at 0.3 rad/s (below LOW = 0.5, inside D(q1) >= 0.25) with 5 deg of steering
# (E2 well conditioned): the q1 -> q2 guard is enabled from t = 0, and the q1 law
# accelerates the wheels, so the guard turns off again a few ms later.
DWELL_CASE = dict(mode0=Q1, wheels=0.3, steer_deg=5.0, t_end_s=0.05)


def guard_off_time() -> float:
    """When the q1 flow of DWELL_CASE lifts the slower wheel above LOW (no jump taken)."""
    pb = problem("reference", **DWELL_CASE, min_dwell_s=0.04)
    sol = reference.run(pb).solution
    assert not sol.jumps
    speed = np.minimum(np.abs(sol.state("theta1_dot")), np.abs(sol.state("theta2_dot")))
    above = np.flatnonzero(speed > LOW)
    assert above.size and above[0] > 0
    return float(sol.t[above[0]])


@pytest.fixture(scope="module")
def t_guard_off():
    t = guard_off_time()
    assert 2.5e-3 < t < 5e-3, t  # the case is built so that dwells on both sides exist
    return t


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("dwell", [0.0, 1e-3, 2.5e-3])
def test_dwell_holds_an_enabled_guard_until_it_has_passed(engine, dwell, t_guard_off):
    jumps, term = run(problem(engine, **DWELL_CASE, min_dwell_s=dwell), engine)
    assert term is TerminationCause.END_OF_TIME
    assert edges(jumps)[:1] == ["q1>q2"]
    # the guard is on from t = 0: the edge fires exactly when the dwell has passed
    assert jumps[0].t == pytest.approx(dwell_end(dwell, engine), abs=1e-12)
    assert slowest(jumps[0].x_minus) <= LOW


@pytest.mark.parametrize("engine", ENGINES)
def test_a_dwell_longer_than_the_guard_stays_on_suppresses_the_edge(engine, t_guard_off):
    jumps, term = run(problem(engine, **DWELL_CASE, min_dwell_s=5e-3), engine)
    assert term is TerminationCause.END_OF_TIME
    assert jumps == []  # with dwell 0 the same start jumps at t = 0 (test above)


# ------------------------------------------------------------------------------ hysteresis
# From (-20, 2, 5) the first reversal (t ~ 0.65 s) has the steering near zero, so q1 hands
# over to q3; the q3 law first brings the wheels back up.  The band (0.5, 1.0) keeps q3
# until they reach HIGH; a band collapsed to (0.5, 0.500001) lets q3 -> q1 fire at once,
# q1 slows them again, and the modes chatter: without dwell the continuous engines stop
# with ZENO at that instant.  The runs end at 1 s, before the hand-over to q4.
REVERSAL = dict(x0_mm=-20.0, y0_mm=2.0, phi0_deg=5.0, t_end_s=1.0)
COLLAPSED = dict(wheel_speed_low_rad_s=0.5, wheel_speed_high_rad_s=0.500001)


@pytest.mark.parametrize("engine", ENGINES)
def test_hysteresis_band_keeps_one_visit_per_reversal(engine):
    jumps, term = run(problem(engine, **REVERSAL), engine)
    assert term is TerminationCause.END_OF_TIME
    assert edges(jumps) == ["q3>q1", "q1>q3", "q3>q1"]
    visit = jumps[2].t - jumps[1].t
    assert visit > 0.03, visit  # the wheels go from LOW through the bounce up to HIGH
    if engine in CONTINUOUS:  # located exactly on the band's edges
        assert slowest(jumps[1].x_minus) == pytest.approx(LOW, abs=1e-6)
        assert slowest(jumps[2].x_minus) == pytest.approx(HIGH, abs=1e-6)


@pytest.mark.parametrize("engine", ENGINES)
def test_collapsed_hysteresis_band_chatters(engine):
    jumps, term = run(problem(engine, **REVERSAL, **COLLAPSED), engine)
    assert term is TerminationCause.END_OF_TIME
    # the reversal now takes two q3 visits: an immediate q3 -> q1 and a second q1 -> q3
    assert edges(jumps) == ["q3>q1", "q1>q3", "q3>q1", "q1>q3", "q3>q1"]
    first_visit = jumps[2].t - jumps[1].t
    assert first_visit <= 1e-3 + 1e-12, first_visit  # no longer the 30+ ms of the band
    # the second q1 -> q3 is held back by the dwell (continuous) or the sampling
    assert jumps[3].t - jumps[2].t >= DWELL - 1e-12


@pytest.mark.parametrize("engine", CONTINUOUS)
def test_collapsed_band_without_dwell_is_zeno(engine):
    """The dwell is what stops the chatter of a collapsed band in continuous time."""
    jumps, term = run(problem(engine, **REVERSAL, **COLLAPSED, min_dwell_s=0.0), engine)
    assert term is TerminationCause.ZENO
    t_rev = jumps[1].t
    assert 0.6 < t_rev < 0.7
    chatter = edges(jumps[1:])
    assert len(chatter) > 20 and set(chatter) == {"q1>q3", "q3>q1"}
    assert jumps[-1].t - t_rev <= 1e-6  # all of them at the one instant (zeno_window_s)


# ------------------------------------------------------------------------------ priority
# Rest to rest with no lateral or skew error: the lateral reference is complete at t = 0
# (travel 0), and the hand-over may start LATERAL_DONE_EARLY_S before it, so guard_aligned
# is positive from t = 0 as long as the sheet moves towards the target inside q4's approach
# sector (at 15 mm/s from x = -10 mm: within lambda |x - x_T| = 80 mm/s).  With both
# wheels at 1.5 rad/s, above HIGH, guard_wheels_fast is positive too: both q3 edges are
# enabled at the start, in every engine, and only the priority tells which fires.
PRIORITY_WHEELS = 1.5


def swap_q3_priorities(aut):
    out = []
    for e in aut.edges:
        if e.source is Q3:
            e = dataclasses.replace(e, priority={0: 1, 1: 0}[e.priority])
        out.append(e)
    return dataclasses.replace(aut, edges=tuple(out))


def priority_case(engine: str, automaton=None) -> Problem:
    return problem(engine, mode0=Q3, wheels=PRIORITY_WHEELS, steer_deg=0.0, y0_mm=0.0,
                   phi0_deg=0.0, t_end_s=0.05, automaton=automaton)


def test_priority_case_has_both_guards_enabled_together():
    from sheetsteer.nips.automaton import guard_aligned, guard_wheels_fast

    pb = priority_case("reference")
    tol = pb.events.guard_tol
    assert pb.system.reference.t_lateral_done == 0.0
    assert guard_aligned(0.0, pb.x0, pb.params) > tol
    assert guard_wheels_fast(0.0, pb.x0, pb.params) == pytest.approx(PRIORITY_WHEELS - HIGH)
    assert [e.priority for e in pb.automaton.edges_from(Q3)] == [0, 1]
    swapped = swap_q3_priorities(pb.automaton)
    assert [(e.target, e.priority) for e in swapped.edges_from(Q3)] == [(Q4, 1), (Q1, 0)]


@pytest.mark.parametrize("engine", ENGINES)
def test_priority_decides_between_simultaneous_guards(engine):
    by_default, term = run(priority_case(engine), engine)
    assert term is TerminationCause.END_OF_TIME
    swapped, term = run(priority_case(engine, swap_q3_priorities), engine)
    assert term is TerminationCause.END_OF_TIME
    # q3 -> q4 has priority 0 in the automaton: it wins; swapped, q3 -> q1 wins
    assert edges(by_default) == ["q3>q4"]
    assert edges(swapped)[0] == "q3>q1"
    assert by_default[0].t == pytest.approx(0.0, abs=1e-9)
    assert swapped[0].t == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------------------------ q2 or q3
# The wheels slowing below LOW is a reversal; which mode takes it depends on E2's
# conditioning |sin(phi1 + phi2) - (y/b) sin(phi1 - phi2)| against q2_min_conditioning
# (0.005): 5 deg of steering gives sin(10 deg) = 0.17 -> q2, which holds the steering;
# 0.05 deg gives 0.0017 -> q3, whose entry resets the steering to zero.
@pytest.mark.parametrize("engine", ENGINES)
def test_slow_wheels_with_steering_go_to_q2_and_hold_it(engine):
    jumps, _ = run(problem(engine, mode0=Q1, wheels=0.3, steer_deg=5.0, t_end_s=0.05), engine)
    assert edges(jumps) == ["q1>q2", "q2>q1"]
    into, out = jumps
    np.testing.assert_array_equal(into.x_plus[[S.PHI1, S.PHI2]], into.x_minus[[S.PHI1, S.PHI2]])
    # q2's law commands no steering rate: the angles are the same when q2 is left
    np.testing.assert_allclose(out.x_minus[[S.PHI1, S.PHI2]], into.x_plus[[S.PHI1, S.PHI2]],
                               rtol=0, atol=1e-12)
    assert abs(into.x_plus[S.PHI1]) > math.radians(1.0)
    if engine in CONTINUOUS:
        assert slowest(out.x_minus) == pytest.approx(HIGH, abs=1e-6)


@pytest.mark.parametrize("engine", ENGINES)
def test_slow_wheels_without_steering_go_to_q3(engine):
    jumps, _ = run(problem(engine, mode0=Q1, wheels=0.3, steer_deg=0.05, t_end_s=0.05), engine)
    assert edges(jumps)[:2] == ["q1>q3", "q3>q1"]
    into = jumps[0]
    assert into.edge == "q1->q3 wheel speed low, E2 ill conditioned"
    if engine in CONTINUOUS:  # the reset R(q1, q3) zeroes the steering
        np.testing.assert_array_equal(into.x_plus[[S.PHI1, S.PHI2]], 0.0)
        assert 0.0 < abs(into.x_minus[S.PHI1]) < math.radians(0.15)
    else:  # a sampled controller cannot reset the plant; the steering is kept
        np.testing.assert_array_equal(into.x_plus, into.x_minus)


@pytest.mark.parametrize("engine", ENGINES)
def test_q2_min_conditioning_sends_the_same_reversal_to_q3(engine):
    """The paper run's third reversal has |cond| ~ 0.02: q2 at 0.005, q3 at 0.03."""
    default, _ = run(problem(engine, t_end_s=2.4), engine)
    strict, _ = run(problem(engine, t_end_s=2.4, q2_min_conditioning=0.03), engine)
    assert edges(default) == ["q3>q1", "q1>q2", "q2>q1", "q1>q2", "q2>q1", "q1>q2", "q2>q1"]
    assert edges(strict) == ["q3>q1", "q1>q2", "q2>q1", "q1>q2", "q2>q1", "q1>q3", "q3>q1"]
    # the same instant (it is where the wheels reach LOW), a different edge
    assert strict[5].t == pytest.approx(default[5].t, abs=1e-3)
    x = default[5].x_minus
    b = MechanismParams().b_mm
    cond = abs(math.sin(x[S.PHI1] + x[S.PHI2]) - x[S.Y] / b * math.sin(x[S.PHI1] - x[S.PHI2]))
    assert 0.005 < cond < 0.03, cond
