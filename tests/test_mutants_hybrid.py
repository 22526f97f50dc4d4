"""Tests of the generic hybrid machinery that mutation testing showed missing.

Each pins a documented behaviour of :mod:`sheetsteer.hybrid` that no other test
checked: the listing of :meth:`HybridAutomaton.describe`, the sub-solutions of
:class:`HybridSolution`, and the validation of :class:`EventOptions`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.hybrid import (
    Edge,
    EventOptions,
    HybridAutomaton,
    HybridSolution,
    Jump,
    Mode,
    TerminationCause,
)
from sheetsteer.hybrid.automaton import callable_summary


def fall(t, x, p):
    """Free fall.

    The second line is not part of the summary.
    """
    return np.array([x[1], -9.81])


def above(t, x, p):
    """Height above the floor [m]."""
    return x[0]


def impact(t, x, p):
    return min(-x[0], -x[1])


def bounce(t, x, p):
    """Reverse the velocity."""
    return np.array([x[0], -0.5 * x[1]])


def ball() -> HybridAutomaton:
    return HybridAutomaton(
        modes=(Mode("fly", fall, domain=above, description="in the air"), Mode("rest", fall)),
        edges=(Edge("fly", "fly", impact, bounce, priority=2, min_dwell_s=0.25),
               Edge("fly", "rest", impact, name="stop")),
        state_labels=("h", "v"), name="ball")


# ----------------------------------------------------------------------------- describe
def test_describe_lists_every_part_of_the_automaton():
    assert ball().describe(init="h = 1, v = 0") == "\n".join([
        "Hybrid automaton 'ball'",
        "  priority: jump-first",
        "  X = (h, v)",
        "  Init: h = 1, v = 0",
        "  Q (2 modes):",
        "    fly: flow fall, domain above: Height above the floor [m] -- in the air",
        "    rest: flow fall, domain whole space",
        "  E (2 edges):",
        "    fly->fly: fly -> fly, priority 2, min dwell 0.25 s",
        "        guard  impact  (fires at >= 0)",
        "        reset  bounce: Reverse the velocity",
        "    stop: fly -> rest, priority 0, min dwell 0 s",
        "        guard  impact  (fires at >= 0)",
        "        reset  identity",
    ])


def test_describe_without_name_or_init():
    aut = HybridAutomaton(modes=(Mode("a", fall),), edges=(), state_labels=("x",))
    assert aut.describe() == "\n".join([
        "Hybrid automaton", "  priority: jump-first", "  X = (x)", "  Q (1 modes):",
        "    a: flow fall, domain whole space", "  E (0 edges):"])


def test_callable_summary_is_name_and_first_doc_line():
    assert callable_summary(fall) == "fall: Free fall"  # first line, final period dropped
    assert callable_summary(impact) == "impact"  # no docstring
    assert callable_summary(None) == "identity"

    def dotted():
        """.A line that starts with a period."""

    assert callable_summary(dotted).endswith(": .A line that starts with a period")

    def ends_in_x():
        """Project onto X."""

    assert callable_summary(ends_in_x).endswith(": Project onto X")  # only '.' is dropped


def test_mode_name_is_the_key_display_name():
    assert Mode("fly", fall).name == "fly"
    assert Mode(3, fall).name == "3"


# ----------------------------------------------------------------------------- sub-solutions
def two_jump_solution() -> HybridSolution:
    """Rows (t, j): (0,0) (1,0) | (1,1) (2,1) | (2,2) (3,2); jumps at t = 1 and 2."""
    t = np.array([0.0, 1.0, 1.0, 2.0, 2.0, 3.0])
    j = np.array([0, 0, 1, 1, 2, 2])
    mode = np.empty(6, dtype=object)
    mode[:] = ["A", "A", "B", "B", "A", "A"]
    x = np.arange(12.0).reshape(6, 2)
    jumps = [Jump(1.0, 1, "A->B", "A", "B", x[1], x[2]),
             Jump(2.0, 2, "B->A", "B", "A", x[3], x[4])]
    return HybridSolution(t, j, mode, x, ("h", "v"), jumps, TerminationCause.ZENO, "why")


def test_select_jump_keeps_the_interval_and_its_two_jumps():
    sol = two_jump_solution()
    one = sol.select_jump(1)
    np.testing.assert_array_equal(one.t, [1.0, 2.0])
    np.testing.assert_array_equal(one.x, [[4.0, 5.0], [6.0, 7.0]])
    assert list(one.mode) == ["B", "B"]
    assert [jp.edge for jp in one.jumps] == ["A->B", "B->A"]  # entering and leaving
    assert one.state_labels == ("h", "v")
    assert one.termination is TerminationCause.ZENO and one.message == "why"
    first = sol.select_jump(0)
    assert [jp.edge for jp in first.jumps] == ["A->B"]  # only the jump leaving it
    last = sol.select_jump(2)
    assert [jp.edge for jp in last.jumps] == ["B->A"]
    np.testing.assert_array_equal(last.state("v"), [9.0, 11.0])


def test_select_time_is_a_closed_window():
    sol = two_jump_solution()
    win = sol.select_time(1.0, 2.0)
    np.testing.assert_array_equal(win.t, [1.0, 1.0, 2.0, 2.0])
    np.testing.assert_array_equal(win.j, [0, 1, 1, 2])
    assert [jp.t for jp in win.jumps] == [1.0, 2.0]
    assert win.termination is TerminationCause.ZENO and win.message == "why"
    assert [jp.t for jp in sol.select_time(1.5, 2.5).jumps] == [2.0]


# ----------------------------------------------------------------------------- EventOptions
@pytest.mark.parametrize("kw", [dict(guard_subsamples=0), dict(zeno_max_jumps=1),
                                dict(event_xtol_s=0.0), dict(guard_tol=0.0),
                                dict(zeno_window_s=0.0)])
def test_event_options_accept_their_boundaries(kw):
    opts = EventOptions(**kw)
    (name, value), = kw.items()
    assert getattr(opts, name) == value


@pytest.mark.parametrize(("kw", "name"), [
    (dict(guard_subsamples=-1), "guard_subsamples"),
    (dict(guard_subsamples=2.0), "guard_subsamples"),
    (dict(zeno_max_jumps=0), "zeno_max_jumps"),
    (dict(zeno_max_jumps=3.0), "zeno_max_jumps"),
    (dict(event_xtol_s=-1e-15), "event_xtol_s"),
    (dict(guard_tol=math.inf), "guard_tol"),
    (dict(zeno_window_s=math.nan), "zeno_window_s"),
])
def test_event_options_reject_bad_values_by_name(kw, name):
    with pytest.raises(ValueError, match=name):
        EventOptions(**kw)


# ----------------------------------------------------------------------------- Controller
def chain_automaton(n_modes: int, dwell: float = 0.0, guard_value: float = 1.0):
    """Modes M0 -> M1 -> ... with always-enabled (or never-enabled) guards."""
    keys = [f"M{k}" for k in range(n_modes)]

    def g(t, y, p):
        return guard_value

    modes = tuple(Mode(k, fall) for k in keys)
    edges = tuple(Edge(a, b, g, min_dwell_s=dwell) for a, b in zip(keys, keys[1:], strict=False))
    return HybridAutomaton(modes=modes, edges=edges, state_labels=("y",))


def const_law(value):
    def law(t, y, p):
        return np.array([value, 2.0 * value])

    return law


def test_controller_takes_a_chain_of_edges_within_one_sample():
    from sheetsteer.hybrid import Controller

    aut = chain_automaton(4)  # 3 edges <= MAX_CHAIN
    laws = {f"M{k}": const_law(float(k)) for k in range(4)}
    ctl = Controller(aut, laws, None, "M0", n_inputs=2)
    u = ctl.step(0.25, np.zeros(1))
    assert ctl.mode == "M3" and ctl.t_entry == 0.25
    np.testing.assert_array_equal(u, [3.0, 6.0])  # the law of the mode reached
    assert [(j.t, j.edge, j.source, j.target) for j in ctl.jumps] == [
        (0.25, "M0->M1", "M0", "M1"), (0.25, "M1->M2", "M1", "M2"), (0.25, "M2->M3", "M2", "M3")]
    assert repr(ctl) == "Controller(mode=M3, t_entry=0.25, 3 jumps)"


def test_controller_reports_zeno_beyond_max_chain():
    from sheetsteer.hybrid import Controller, ZenoError
    from sheetsteer.hybrid.sampled_controller import MAX_CHAIN

    n = MAX_CHAIN + 1  # MAX_CHAIN edges are fine, one more is not
    aut = chain_automaton(n + 1)
    laws = {f"M{k}": const_law(1.0) for k in range(n + 1)}
    ok = Controller(chain_automaton(MAX_CHAIN + 1), laws, None, "M0", n_inputs=2)
    ok.step(0.0, np.zeros(1))
    assert ok.mode == f"M{MAX_CHAIN}"
    ctl = Controller(aut, laws, None, "M0", n_inputs=2)
    with pytest.raises(ZenoError, match=rf"more than {MAX_CHAIN} edges.*'M{MAX_CHAIN}->M{n}'"):
        ctl.step(0.5, np.zeros(1))


def test_controller_dwell_and_disabled_guards():
    from sheetsteer.hybrid import Controller

    laws = {f"M{k}": const_law(1.0) for k in range(2)}
    ctl = Controller(chain_automaton(2, dwell=0.1), laws, None, "M0", n_inputs=2)
    for t in (0.0, 0.05, 0.0999):
        ctl.step(t, np.zeros(1))
        assert ctl.mode == "M0"
    ctl.step(0.1, np.zeros(1))  # t - t_entry == min_dwell_s: allowed
    assert ctl.mode == "M1" and ctl.jumps[0].t == 0.1
    off = Controller(chain_automaton(2, guard_value=-1e-12), laws, None, "M0", n_inputs=2)
    off.step(1.0, np.zeros(1))
    assert off.mode == "M0" and off.jumps == []
    on = Controller(chain_automaton(2, guard_value=0.0), laws, None, "M0", n_inputs=2)
    on.step(1.0, np.zeros(1))  # a guard is enabled where it is >= 0
    assert on.mode == "M1"


def test_controller_priority_then_declaration_order():
    from sheetsteer.hybrid import Controller

    def on(t, y, p):
        return 1.0

    modes = tuple(Mode(k, fall) for k in ("A", "B", "C", "D"))
    laws = {k: const_law(0.0) for k in "ABCD"}

    def first_target(prios):
        edges = tuple(Edge("A", tgt, on, priority=pr) for tgt, pr in zip("BCD", prios,
                                                                       strict=True))
        ctl = Controller(HybridAutomaton(modes, edges, ("y",)), laws, None, "A", n_inputs=2)
        ctl.step(0.0, np.zeros(1))
        return ctl.jumps[0].target

    assert first_target((2, 1, 3)) == "C"
    assert first_target((0, 0, 0)) == "B"
    assert first_target((5, 1, 1)) == "C"


def test_controller_holds_the_last_command_when_a_law_fails():
    from sheetsteer.hybrid import Controller

    state = {"mode": "ok"}

    def law(t, y, p):
        if state["mode"] == "raise":
            raise ZeroDivisionError("singular")
        if state["mode"] == "nan":
            return np.array([np.nan, 1.0])
        return np.array([t, -t])

    aut = HybridAutomaton(modes=(Mode("A", fall),), edges=(), state_labels=("y",))
    ctl = Controller(aut, {"A": law}, None, "A", n_inputs=2)
    state["mode"] = "raise"
    np.testing.assert_array_equal(ctl.step(0.0, np.zeros(1)), [0.0, 0.0])  # initial hold
    state["mode"] = "ok"
    np.testing.assert_array_equal(ctl.step(1.0, np.zeros(1)), [1.0, -1.0])
    for bad in ("raise", "nan"):
        state["mode"] = bad
        np.testing.assert_array_equal(ctl.step(2.0, np.zeros(1)), [1.0, -1.0])
    assert ctl.singular_samples == 3


# ----------------------------------------------------------------------------- simulator edges
def test_start_on_the_domain_boundary_is_inside():
    """D(q) is d >= 0: a start with d = 0 flows (d < -guard_tol would leave at once)."""
    from sheetsteer.hybrid import simulate_hybrid

    aut = HybridAutomaton(modes=(Mode("A", lambda t, x, p: -np.ones(1),
                                      domain=lambda t, x, p: 1.0 - x[0]),),
                          edges=(), state_labels=("x",))
    sol = simulate_hybrid(aut, [1.0], "A", (0.0, 0.5))
    assert sol.success, sol.message
    assert sol.state("x")[-1] == pytest.approx(0.5)


def test_leaving_the_domain_takes_an_edge_enabled_at_that_time():
    """Flow-first: at the domain exit (t = 1) the edge whose guard holds then fires."""
    from sheetsteer.hybrid import Priority, simulate_hybrid

    def late(t, x, p):
        return t - 0.5  # enabled from t = 0.5, a guard on time

    def never(t, x, p):
        return t - 5.0

    aut = HybridAutomaton(
        modes=(Mode("A", lambda t, x, p: np.ones(1), domain=lambda t, x, p: 1.0 - x[0]),
               Mode("B", lambda t, x, p: np.zeros(1)), Mode("C", lambda t, x, p: np.zeros(1))),
        edges=(Edge("A", "C", never), Edge("A", "B", late, min_dwell_s=0.25)),
        state_labels=("x",), priority=Priority.FLOW_FIRST)
    sol = simulate_hybrid(aut, [0.0], "A", (0.0, 2.0))
    assert sol.success, sol.message
    assert [(jp.t, jp.target) for jp in sol.jumps] == [(pytest.approx(1.0, abs=1e-12), "B")]


def test_solver_failure_names_the_mode():
    from sheetsteer.hybrid import simulate_hybrid

    aut = HybridAutomaton((Mode("blowup", lambda t, x, p: x**2),), (), ("x",))
    sol = simulate_hybrid(aut, [1.0], "blowup", (0.0, 2.0))  # x = 1 / (1 - t)
    assert sol.termination is TerminationCause.SOLVER_FAILURE
    assert sol.message.startswith("solver failed in mode 'blowup' at t = 1.0")


@pytest.mark.parametrize(("kw", "what"), [
    (dict(t_span=(1.0, 0.0)), "t_span must be finite with tf >= t0"),
    (dict(t_span=(0.0, math.inf)), "t_span must be finite"),
    (dict(sample_dt=0.0), "sample_dt must be > 0"),
    (dict(max_jumps=-1), "max_jumps must be >= 0"),
    (dict(method="Euler"), "unknown method 'Euler'"),
])
def test_simulate_hybrid_rejects_bad_arguments_by_name(kw, what):
    from sheetsteer.hybrid import simulate_hybrid

    aut = HybridAutomaton((Mode("A", lambda t, x, p: np.zeros(1)),), (), ("x",))
    args = dict(t_span=(0.0, 1.0))
    args.update(kw)
    t_span = args.pop("t_span")
    with pytest.raises(ValueError, match=what):
        simulate_hybrid(aut, [0.0], "A", t_span, **args)


def test_verify_hybrid_domain_reports_inconsistent_lengths():
    from sheetsteer.hybrid import verify_hybrid_domain

    sol = two_jump_solution()
    bad = HybridSolution(sol.t, sol.j[:-1], sol.mode, sol.x, sol.state_labels)
    with pytest.raises(AssertionError, match="inconsistent lengths: t 6, j 5, mode 6, x 6"):
        verify_hybrid_domain(bad)


class _FixedStep:
    """An OdeSolver that takes steps of exactly h (t = n h, no accumulated rounding)."""

    @staticmethod
    def of(h):
        from scipy.integrate import DenseOutput, OdeSolver

        class Hold(DenseOutput):
            def __init__(self, t_old, t, y):
                super().__init__(t_old, t)
                self.y = y

            def _call_impl(self, t):
                t = np.asarray(t)
                return np.repeat(self.y[:, None], t.size, axis=1) if t.ndim else self.y.copy()

        class Fixed(OdeSolver):
            def __init__(self, fun, t0, y0, t_bound, **_):
                super().__init__(fun, t0, y0, t_bound, vectorized=False)
                self.k = 0  # (self.n is the system size)

            def _step_impl(self):
                self.k += 1
                self.t = min(self.k * h, self.t_bound)
                return True, None

            def _dense_output_impl(self):
                return Hold(self.t_old, self.t, self.y)

        return Fixed


@pytest.mark.parametrize("h, stalls", [(1e-10, False), (0.999e-10, True)])
def test_stall_is_a_mean_step_below_1e_10_over_5000_steps(h, stalls):
    """The documented stall rule (simulator._STALL_*): a run whose 5000 steps advance
    t (|t| < 1) by less than 5000 x 1e-10 s stops as stalled; exactly that much is not
    a stall.  The flow is x' = 0 and t_end is the 5000th step's time."""
    from sheetsteer.hybrid import simulate_hybrid

    aut = HybridAutomaton((Mode("A", lambda t, x, p: np.zeros(1)),), (), ("x",))
    sol = simulate_hybrid(aut, [1.0], "A", (0.0, 5000 * h), method=_FixedStep.of(h))
    if stalls:
        assert sol.termination is TerminationCause.SOLVER_FAILURE
        assert "stalled in mode 'A'" in sol.message and "5000 steps" in sol.message
    else:
        assert sol.termination is TerminationCause.END_OF_TIME, sol.message
        assert sol.t[-1] == 5000 * h
