"""Tests written against the survivors of the hybrid package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: a run designed by hand
whose rows, modes and stall are known without the simulator."""

from __future__ import annotations

import numpy as np

from sheetsteer.hybrid import Edge, HybridAutomaton, Mode, TerminationCause, simulate_hybrid


def unit_flow(t, x, p):
    return np.array([1.0])


def two_modes() -> HybridAutomaton:
    """x' = 1 from x = 0 in A; A -> B when x >= 1 (at t = 1 exactly); B: x' = 1."""
    return HybridAutomaton(
        modes=(Mode("A", unit_flow), Mode("B", unit_flow)),
        edges=(Edge("A", "B", lambda t, x, p: x[0] - 1.0),),
        state_labels=("x",),
    )


def test_a_solution_names_the_modes_it_visited_in_its_repr():
    sol = simulate_hybrid(two_modes(), [0.0], "A", (0.0, 2.0))
    text = repr(sol)
    # by hand: the guard x - 1 crosses zero at t = 1, so the run visits A then B
    assert "modes ['A', 'B']" in text and "1 jumps" in text
    assert "t in [0, 2]" in text and "termination='end-of-time'" in text


def test_a_zero_length_span_records_the_initial_state_only():
    # t_span = (t0, t0): nothing to integrate; the one row is the initial state
    sol = simulate_hybrid(two_modes(), [0.25], "A", (3.0, 3.0), first_step=1e-3)
    assert sol.termination is TerminationCause.END_OF_TIME, sol.message
    assert sol.t.tolist() == [3.0] and sol.x.tolist() == [[0.25]]
    assert len(sol.jumps) == 0


def test_the_stall_rule_is_relative_to_the_time():
    # x' = -sign(x) from x = 1 at t = 1000 reaches x = 0 at t = 1001 and then chatters:
    # the solver's steps shrink far below the stall threshold _STALL_REL_STEP * |t|
    # (1e-10 * 1001 s per step), which is 1,001 times the threshold at |t| <= 1
    # (a run that does not stall would take ~1e12 steps: stop it at 10 x _STALL_STEPS)
    steps = []

    def progress(t):
        steps.append(t)
        if len(steps) > 50_000:
            raise RuntimeError(f"no stall detected after {len(steps)} steps, t = {t!r}")

    aut = HybridAutomaton((Mode("A", lambda t, x, p: -np.sign(x)),), (), ("x",))
    sol = simulate_hybrid(aut, [1.0], "A", (1000.0, 1003.0), method="DOP853",
                          progress=progress)
    assert sol.termination is TerminationCause.SOLVER_FAILURE and "stalled" in sol.message
    t_stall = float(sol.message.split("at t = ")[1].split(":")[0])
    assert 1001.0 <= t_stall < 1001.01
