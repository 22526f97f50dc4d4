"""Tests of the generic hybrid automaton and event-locating simulator."""

from __future__ import annotations

import enum
import math

import numpy as np
import pytest
import scipy.integrate

from sheetsteer.hybrid import (
    Edge,
    HybridAutomaton,
    HybridSolution,
    Mode,
    Priority,
    TerminationCause,
    mode_name,
    simulate_hybrid,
    verify_hybrid_domain,
)

G = 9.81


# ----------------------------------------------------------------------------- fixtures
def ball_flow(t, x, params):
    return np.array([x[1], -params.get("g", G)])


def ball_guard(t, x, params):
    """Enabled when h <= 0 and v <= 0; continuous."""
    return min(-x[0], -x[1])


def ball_reset(t, x, params):
    return np.array([x[0], -params["e"] * x[1]])


def bouncing_ball() -> HybridAutomaton:
    return HybridAutomaton(
        modes=(Mode("ball", ball_flow, description="free fall"),),
        edges=(Edge("ball", "ball", ball_guard, ball_reset),),
        state_labels=("h", "v"),
        name="bouncing ball",
    )


def zero_flow(t, x, params):
    return np.zeros_like(x)


def unit_flow(t, x, params):
    return np.ones_like(x)


def const(value):
    def guard(t, x, params):
        return value

    return guard


class Heater(enum.Enum):
    ON = "on"
    OFF = "off"


def thermostat(priority: Priority = Priority.JUMP_FIRST) -> HybridAutomaton:
    def flow_on(t, x, p):
        return np.array([-p["a"] * (x[0] - p["T_amb"]) + p["P"]])

    def flow_off(t, x, p):
        return np.array([-p["a"] * (x[0] - p["T_amb"])])

    def too_hot(t, x, p):
        return x[0] - p["T_high"]

    def too_cold(t, x, p):
        return p["T_low"] - x[0]

    return HybridAutomaton(
        modes=(Mode(Heater.ON, flow_on), Mode(Heater.OFF, flow_off)),
        edges=(Edge(Heater.ON, Heater.OFF, too_hot), Edge(Heater.OFF, Heater.ON, too_cold)),
        state_labels=("T",),
        name="thermostat",
        priority=priority,
    )


THERMO = {"a": 0.1, "T_amb": 10.0, "P": 3.0, "T_low": 18.0, "T_high": 22.0}


def assert_rows_ok(sol: HybridSolution) -> None:
    verify_hybrid_domain(sol)
    for jp in sol.jumps:  # each jump has its x_minus and x_plus rows
        k = np.flatnonzero((sol.t == jp.t) & (sol.j == jp.j))
        assert k.size >= 1
        assert np.all(sol.x[k[0]] == jp.x_plus)
        assert sol.j[k[0] - 1] == jp.j - 1 and sol.t[k[0] - 1] == jp.t
        assert np.all(sol.x[k[0] - 1] == jp.x_minus)


# ----------------------------------------------------------------------------- ball
def analytic_impacts(h0: float, e: float, n: int) -> np.ndarray:
    v_imp = math.sqrt(2 * G * h0)
    t = [math.sqrt(2 * h0 / G)]
    for k in range(1, n):
        t.append(t[-1] + 2 * e**k * v_imp / G)
    return np.array(t)


def test_bouncing_ball_impact_times():
    h0, e = 1.0, 0.8
    sol = simulate_hybrid(bouncing_ball(), [h0, 0.0], "ball", (0.0, 3.7), {"e": e})
    assert sol.success, sol.message
    t_imp = np.array([jp.t for jp in sol.jumps[:10]])
    np.testing.assert_allclose(t_imp, analytic_impacts(h0, e, 10), rtol=0, atol=1e-9)
    assert sol.state("h").min() >= -1e-9
    assert all(jp.edge == "ball->ball" for jp in sol.jumps)
    assert [jp.j for jp in sol.jumps] == list(range(1, len(sol.jumps) + 1))
    assert_rows_ok(sol)
    # the reset does not re-fire at h = 0: the first flight after a bounce is a full arc
    assert sol.jumps[1].t - sol.jumps[0].t > 0.5


def test_bouncing_ball_goes_zeno():
    sol = simulate_hybrid(bouncing_ball(), [1.0, 0.0], "ball", (0.0, 20.0), {"e": 0.5})
    assert sol.termination is TerminationCause.ZENO
    assert not sol.success
    assert "ball->ball" in sol.message and "ball_guard" in sol.message
    t_inf = math.sqrt(2 / G) * (1 + 2 * 0.5 / (1 - 0.5))
    assert sol.t[-1] == pytest.approx(t_inf, abs=1e-5)
    assert_rows_ok(sol)


# ----------------------------------------------------------------------------- thermostat
def thermo_switch_times(T0: float, n: int, p=THERMO) -> list[float]:
    a, T_on, T_off = p["a"], p["T_amb"] + p["P"] / p["a"], p["T_amb"]
    t, T, on, out = 0.0, T0, True, []
    for _ in range(n):
        if on:
            t += math.log((T - T_on) / (p["T_high"] - T_on)) / a
            T = p["T_high"]
        else:
            t += math.log((T - T_off) / (p["T_low"] - T_off)) / a
            T = p["T_low"]
        on = not on
        out.append(t)
    return out


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_thermostat_switch_times(method):
    rtol = 1e-12 if method == "DOP853" else 1e-11
    sol = simulate_hybrid(
        thermostat(), [20.0], Heater.ON, (0.0, 100.0), THERMO, method=method, rtol=rtol
    )
    assert sol.success, sol.message
    n = len(sol.jumps)
    assert n >= 6
    np.testing.assert_allclose(
        [jp.t for jp in sol.jumps], thermo_switch_times(20.0, n), rtol=0, atol=1e-9
    )
    assert [mode_name(jp.source) for jp in sol.jumps[:2]] == ["on", "off"]
    assert sol.jumps[0].edge == "on->off"
    T = sol.state("T")
    assert T.min() >= THERMO["T_low"] - 1e-9 and T.max() <= THERMO["T_high"] + 1e-9
    modes = [q for q, _, _ in sol.mode_intervals()]
    assert modes[:3] == [Heater.ON, Heater.OFF, Heater.ON]
    assert_rows_ok(sol)


def test_thermostat_sampling_and_progress():
    seen = []
    sol = simulate_hybrid(
        thermostat(), [20.0], Heater.ON, (0.0, 30.0), THERMO, sample_dt=0.5, progress=seen.append
    )
    assert sol.success
    assert seen and seen[-1] == 30.0 and np.all(np.diff(seen) >= 0)
    assert_rows_ok(sol)
    switch_t = {jp.t for jp in sol.jumps}
    for k in range(len(sol.t)):
        on_grid = abs(sol.t[k] / 0.5 - round(sol.t[k] / 0.5)) < 1e-9
        assert on_grid or sol.t[k] in switch_t or sol.t[k] in (0.0, 30.0)
    for jv in np.unique(sol.j):  # strictly increasing t within each interval
        assert np.all(np.diff(sol.t[sol.j == jv]) > 0)
    assert np.any(np.isclose(sol.t, 12.5))


# ----------------------------------------------------------------------------- short window
def window_automaton() -> HybridAutomaton:
    def flow(t, x, p):
        return np.array([1.0 - t])  # x = t - t^2/2, peak 0.5 at t = 1

    def near_peak(t, x, p):
        return x[0] - 0.48  # positive only for t in (0.8, 1.2)

    return HybridAutomaton(
        modes=(Mode("rise", flow), Mode("caught", zero_flow)),
        edges=(Edge("rise", "caught", near_peak),),
        state_labels=("x",),
    )


def test_guard_crossing_and_returning_within_one_step():
    kw = dict(first_step=2.0, max_step=2.0, rtol=1e-3, atol=1e-6)
    # plain solve_ivp with events misses it: both step ends have g < 0
    ref = scipy.integrate.solve_ivp(
        lambda t, x: [1.0 - t], (0.0, 4.0), [0.0], events=lambda t, x: x[0] - 0.48, **kw
    )
    assert ref.t_events[0].size == 0 and ref.t.size <= 4
    sol = simulate_hybrid(window_automaton(), [0.0], "rise", (0.0, 4.0), **kw)
    assert sol.success
    assert len(sol.jumps) == 1
    assert sol.jumps[0].t == pytest.approx(0.8, abs=1e-12)
    assert sol.jumps[0].x_minus[0] >= 0.48 - 1e-12
    assert_rows_ok(sol)


# ----------------------------------------------------------------------------- priority
def two_edges(prio_b: int, prio_c: int) -> HybridAutomaton:
    def g_b(t, x, p):
        return x[0] - 1.0

    def g_c(t, x, p):
        return 2.0 * (x[0] - 1.0)

    return HybridAutomaton(
        modes=(Mode("A", unit_flow), Mode("B", zero_flow), Mode("C", zero_flow)),
        edges=(
            Edge("A", "B", g_b, priority=prio_b),
            Edge("A", "C", g_c, priority=prio_c),
        ),
        state_labels=("x",),
    )


@pytest.mark.parametrize(("pb", "pc", "winner"), [(0, 1, "B"), (1, 0, "C"), (0, 0, "B")])
def test_simultaneous_guards_priority(pb, pc, winner):
    sol = simulate_hybrid(two_edges(pb, pc), [0.0], "A", (0.0, 2.0))
    assert sol.success
    assert len(sol.jumps) == 1
    assert sol.jumps[0].target == winner
    assert sol.jumps[0].t == pytest.approx(1.0, abs=1e-12)
    assert sol.mode[-1] == winner
    assert_rows_ok(sol)


def test_simultaneous_at_start_priority():
    sol = simulate_hybrid(two_edges(1, 0), [5.0], "A", (0.0, 1.0))
    assert sol.jumps[0].target == "C" and sol.jumps[0].t == 0.0


# ----------------------------------------------------------------------------- start on guard
def start_automaton(direction: float) -> HybridAutomaton:
    def flow(t, x, p):
        return np.array([direction])

    def g(t, x, p):
        return x[0] - 1.0

    return HybridAutomaton(
        modes=(Mode("A", flow), Mode("B", zero_flow)),
        edges=(Edge("A", "B", g, reset=lambda t, x, p: x + 10.0),),
        state_labels=("x",),
    )


def test_start_inside_jump_set_fires_at_t0():
    sol = simulate_hybrid(start_automaton(-1.0), [2.0], "A", (0.0, 1.0))
    assert sol.success
    assert len(sol.jumps) == 1 and sol.jumps[0].t == 0.0 and sol.jumps[0].j == 1
    assert list(sol.t[:2]) == [0.0, 0.0] and list(sol.j[:2]) == [0, 1]
    assert list(sol.mode[:2]) == ["A", "B"]
    assert sol.x[1, 0] == 12.0
    assert_rows_ok(sol)


def test_start_on_zero_guard_moving_away_does_not_fire():
    sol = simulate_hybrid(start_automaton(-1.0), [1.0], "A", (0.0, 1.0))
    assert sol.success and not sol.jumps
    assert sol.state("x")[-1] == pytest.approx(0.0)
    # within guard_tol counts as zero, too
    sol = simulate_hybrid(start_automaton(-1.0), [1.0 + 1e-13], "A", (0.0, 1.0))
    assert not sol.jumps


def test_start_on_zero_guard_moving_in_fires_just_after_start():
    sol = simulate_hybrid(start_automaton(+1.0), [1.0], "A", (0.0, 1.0))
    assert len(sol.jumps) == 1
    assert 0.0 < sol.jumps[0].t <= 1e-11
    assert_rows_ok(sol)
    # inside the tolerance band at the start: fires where g reaches guard_tol
    sol = simulate_hybrid(start_automaton(+1.0), [1.0 + 1e-13], "A", (0.0, 1.0))
    assert len(sol.jumps) == 1
    assert sol.jumps[0].t == pytest.approx(1e-12 - 1e-13, abs=1e-13)
    assert sol.jumps[0].x_minus[0] - 1.0 >= 1e-12


# ----------------------------------------------------------------------------- dwell, limits
def dwell_automaton(d_ab=0.5, d_ba=0.25) -> HybridAutomaton:
    return HybridAutomaton(
        modes=(Mode("A", unit_flow), Mode("B", unit_flow)),
        edges=(
            Edge("A", "B", const(10.0), min_dwell_s=d_ab),
            Edge("B", "A", const(10.0), min_dwell_s=d_ba, name="back"),
        ),
        state_labels=("x",),
    )


def test_min_dwell_delays_firing_exactly():
    sol = simulate_hybrid(dwell_automaton(), [0.0], "A", (0.0, 2.1))
    assert sol.success
    expected = [0.5, 0.75, 1.25, 1.5, 2.0]
    np.testing.assert_allclose([jp.t for jp in sol.jumps], expected, rtol=0, atol=1e-12)
    assert [jp.edge for jp in sol.jumps[:2]] == ["A->B", "back"]
    assert_rows_ok(sol)


def test_max_jumps():
    sol = simulate_hybrid(dwell_automaton(), [0.0], "A", (0.0, 10.0), max_jumps=3)
    assert sol.termination is TerminationCause.MAX_JUMPS
    assert len(sol.jumps) == 3 and "3" in sol.message
    assert_rows_ok(sol)


def test_zeno_on_always_enabled_loop():
    aut = HybridAutomaton(
        modes=(Mode("on", zero_flow), Mode("off", zero_flow)),
        edges=(Edge("on", "off", const(1.0)), Edge("off", "on", const(1.0))),
        state_labels=("x",),
    )
    sol = simulate_hybrid(aut, [0.0], "on", (0.0, 1.0))
    assert sol.termination is TerminationCause.ZENO
    assert "21 jumps" in sol.message and "on->off" in sol.message
    assert_rows_ok(sol)


# ----------------------------------------------------------------------------- failures
def test_nan_flow():
    def bad_flow(t, x, p):
        return np.array([np.nan if t > 0.5 else 1.0])

    aut = HybridAutomaton((Mode("broken", bad_flow),), (), ("x",))
    sol = simulate_hybrid(aut, [0.0], "broken", (0.0, 2.0))
    assert sol.termination is TerminationCause.NAN_STATE
    assert "broken" in sol.message and "t =" in sol.message
    assert sol.t[-1] <= 0.5 + 1e-9 and np.all(np.isfinite(sol.x))


def test_nan_reset():
    aut = HybridAutomaton(
        (Mode("A", unit_flow),),
        (Edge("A", "A", lambda t, x, p: x[0] - 0.3, reset=lambda t, x, p: x * np.nan),),
        ("x",),
    )
    sol = simulate_hybrid(aut, [0.0], "A", (0.0, 1.0))
    assert sol.termination is TerminationCause.NAN_STATE and "A->A" in sol.message


def test_solver_failure():
    def blow_up(t, x, p):
        return x**2  # x = 1 / (1 - t)

    aut = HybridAutomaton((Mode("A", blow_up),), (), ("x",))
    sol = simulate_hybrid(aut, [1.0], "A", (0.0, 2.0))
    assert sol.termination in (TerminationCause.SOLVER_FAILURE, TerminationCause.NAN_STATE)
    assert sol.message and sol.t[-1] < 1.0 + 1e-6


def test_chattering_flow_stalls_not_hangs():
    aut = HybridAutomaton((Mode("A", lambda t, x, p: -np.sign(x)),), (), ("x",))
    sol = simulate_hybrid(aut, [1.0], "A", (0.0, 3.0), method="DOP853")
    assert sol.termination is TerminationCause.SOLVER_FAILURE and "stalled" in sol.message


def domain_automaton(priority: Priority, with_edge: bool) -> HybridAutomaton:
    def below_one(t, x, p):
        return 1.0 - x[0]

    def past_half(t, x, p):
        return x[0] - 0.5

    edges = (Edge("A", "B", past_half),) if with_edge else ()
    return HybridAutomaton(
        modes=(Mode("A", unit_flow, domain=below_one), Mode("B", zero_flow)),
        edges=edges,
        state_labels=("x",),
        priority=priority,
    )


@pytest.mark.parametrize("priority", list(Priority))
def test_left_domain(priority):
    sol = simulate_hybrid(domain_automaton(priority, False), [0.0], "A", (0.0, 3.0))
    assert sol.termination is TerminationCause.LEFT_DOMAIN
    assert sol.t[-1] == pytest.approx(1.0, abs=1e-12) and "'A'" in sol.message
    assert_rows_ok(sol)


def test_flow_first_versus_jump_first():
    jf = simulate_hybrid(domain_automaton(Priority.JUMP_FIRST, True), [0.0], "A", (0.0, 3.0))
    ff = simulate_hybrid(domain_automaton(Priority.FLOW_FIRST, True), [0.0], "A", (0.0, 3.0))
    assert jf.success and ff.success
    assert jf.jumps[0].t == pytest.approx(0.5, abs=1e-12)
    assert ff.jumps[0].t == pytest.approx(1.0, abs=1e-12)
    assert_rows_ok(jf)
    assert_rows_ok(ff)


def test_flow_first_start_outside_domain():
    sol = simulate_hybrid(domain_automaton(Priority.FLOW_FIRST, True), [2.0], "A", (0.0, 1.0))
    assert sol.jumps[0].t == 0.0 and sol.success
    sol = simulate_hybrid(domain_automaton(Priority.FLOW_FIRST, False), [2.0], "A", (0.0, 1.0))
    assert sol.termination is TerminationCause.LEFT_DOMAIN


def test_thermostat_flow_first_domains():
    base = thermostat()
    dom_on = Mode(Heater.ON, base.mode(Heater.ON).flow, domain=lambda t, x, p: p["T_high"] - x[0])
    dom_off = Mode(Heater.OFF, base.mode(Heater.OFF).flow, domain=lambda t, x, p: x[0] - p["T_low"])
    aut = HybridAutomaton((dom_on, dom_off), base.edges, ("T",), priority=Priority.FLOW_FIRST)
    sol = simulate_hybrid(aut, [20.0], Heater.ON, (0.0, 60.0), THERMO, rtol=1e-12)
    assert sol.success
    n = len(sol.jumps)
    np.testing.assert_allclose(
        [jp.t for jp in sol.jumps], thermo_switch_times(20.0, n), rtol=0, atol=1e-9
    )


# ----------------------------------------------------------------------------- structures
def test_verify_hybrid_domain_rejects_bad():
    def sol(t, j):
        n = len(t)
        mode = np.empty(n, dtype=object)
        mode[:] = "A"
        return HybridSolution(np.array(t, float), np.array(j), mode, np.zeros((n, 1)), ("x",))

    verify_hybrid_domain(sol([0, 1, 1, 2], [0, 0, 1, 1]))
    for t, j, what in [
        ([0, 1, 0.5], [0, 0, 0], "t decreases"),
        ([0, 1, 2], [0, 1, 1], "both"),
        ([0, 1, 1], [0, 0, 0], "neither"),
        ([0, 0, 0], [0, 1, 0], "j decreases"),
        ([0, 0], [0, 2], "more than one"),
    ]:
        with pytest.raises(AssertionError, match=what):
            verify_hybrid_domain(sol(t, j))


def test_automaton_validation():
    with pytest.raises(ValueError, match="unknown target mode 'nowhere'"):
        HybridAutomaton((Mode("A", zero_flow),), (Edge("A", "nowhere", const(1.0)),), ("x",))
    with pytest.raises(ValueError, match="unknown source"):
        HybridAutomaton((Mode("A", zero_flow),), (Edge("Z", "A", const(1.0)),), ("x",))
    with pytest.raises(ValueError, match="duplicate mode keys"):
        HybridAutomaton((Mode("A", zero_flow), Mode("A", unit_flow)), (), ("x",))
    with pytest.raises(ValueError, match="duplicate state labels"):
        HybridAutomaton((Mode("A", zero_flow),), (), ("x", "x"))
    with pytest.raises(ValueError, match="min_dwell_s"):
        Edge("A", "A", const(1.0), min_dwell_s=-1.0)
    aut = thermostat()
    with pytest.raises(KeyError, match="valid modes"):
        aut.mode("nope")
    with pytest.raises(ValueError, match="state labels"):
        simulate_hybrid(aut, [1.0, 2.0], Heater.ON, (0.0, 1.0), THERMO)


def test_describe_and_accessors():
    aut = thermostat()
    text = aut.describe()
    assert "on->off" in text and "too_hot" in text and "priority 0" in text
    assert mode_name(Heater.ON) == "on" and mode_name(3) == "3"
    assert [e.label for e in aut.edges_from(Heater.OFF)] == ["off->on"]
    sol = simulate_hybrid(aut, [20.0], Heater.ON, (0.0, 40.0), THERMO)
    with pytest.raises(KeyError, match="valid labels"):
        sol.state("nope")
    one = sol.select_jump(1)
    assert set(one.j) == {1} and set(one.mode) == {Heater.OFF}
    q, t0, t1 = sol.mode_intervals()[1]
    assert (q, t0, t1) == (Heater.OFF, one.t[0], one.t[-1])
    win = sol.select_time(0.0, sol.jumps[0].t)
    assert win.t[-1] == sol.jumps[0].t and len(win.jumps) == 1


def test_flow_arithmetic_error_stops_with_flow_error():
    from sheetsteer.hybrid import Edge, HybridAutomaton, Mode, TerminationCause, simulate_hybrid

    def flow(t, x, p):
        if t > 0.5:
            raise ZeroDivisionError("singular matrix in the control law")
        return [1.0]

    aut = HybridAutomaton(modes=(Mode("a", flow),),
                          edges=(Edge("a", "a", guard=lambda t, x, p: x[0] - 10.0),),
                          state_labels=("x",))
    sol = simulate_hybrid(aut, [0.0], "a", (0.0, 2.0), max_step=0.1)
    assert sol.termination is TerminationCause.FLOW_ERROR
    assert "singular matrix" in sol.message and "'a'" in sol.message
    assert sol.t[-1] <= 0.5 + 1e-12
