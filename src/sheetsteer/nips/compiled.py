"""The tables the compiled engine reads, derived from :mod:`sheetsteer.nips.automaton`.

The compiled loop dispatches on integers: mode ``k`` integrates ``FLOWS[k]``,
guard ``g`` evaluates ``GUARDS[g]``, reset ``r`` applies ``RESETS[r]``.  These
tables map the automaton object (its modes and edges, built once by
:func:`sheetsteer.nips.automaton.build_automaton`) onto those indices, so the
automaton is defined once and both engines read it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sheetsteer.hybrid import HybridAutomaton
from sheetsteer.jit import jitable
from sheetsteer.nips.automaton import (
    FLOWS,
    GUARDS,
    HOLD_FLOW,
    LAWS,
    RESETS,
    SheetMode,
    guard_aligned,
    guard_hold,
    guard_q2_ill_conditioned,
    guard_slow_q2_ok,
    guard_slow_q2_singular,
    guard_unhold,
    guard_wheels_fast,
    law_q1,
    law_q2,
    law_q3,
    law_q4,
    law_q5,
)

#: mode of each index: FLOWS' (the core engine's q1..q4), then the sampled loops' hold
MODES = (SheetMode.Q1, SheetMode.Q2, SheetMode.Q3, SheetMode.Q4, SheetMode.Q5)


@jitable(refcount=False)
def law_of_index(k, t, xs, p):
    """``LAWS[MODES[k]](t, xs, p)``: the mode's law by its index (both compiled loops).

    Raises what the law raises (a singular decoupling matrix); each loop decides
    what a raising law means for it.
    """
    if k == 0:
        return law_q1(t, xs, p)
    elif k == 1:
        return law_q2(t, xs, p)
    elif k == 2:
        return law_q3(t, xs, p)
    elif k == 3:
        return law_q4(t, xs, p)
    return law_q5(t, xs, p)


if tuple(LAWS[m] for m in MODES) != (law_q1, law_q2, law_q3, law_q4, law_q5):
    raise ImportError("nips.automaton.LAWS changed: update nips.compiled.law_of_index")


@jitable(refcount=False)
def guard_of_index(g, t, xs, p):
    """``GUARDS[g](t, xs, p)``: a guard by its index (both compiled loops)."""
    if g == 0:
        return guard_aligned(t, xs, p)
    elif g == 1:
        return guard_wheels_fast(t, xs, p)
    elif g == 2:
        return guard_slow_q2_ok(t, xs, p)
    elif g == 3:
        return guard_slow_q2_singular(t, xs, p)
    elif g == 4:
        return guard_q2_ill_conditioned(t, xs, p)
    elif g == 5:
        return guard_hold(t, xs, p)
    return guard_unhold(t, xs, p)


if GUARDS != (guard_aligned, guard_wheels_fast, guard_slow_q2_ok, guard_slow_q2_singular,
              guard_q2_ill_conditioned, guard_hold, guard_unhold):
    raise ImportError("nips.automaton.GUARDS changed: update nips.compiled.guard_of_index")


@dataclass(frozen=True)
class EdgeTable:
    """The automaton's edges as parallel arrays, in edge order."""

    source: np.ndarray  # int64, MODES index
    target: np.ndarray  # int64, MODES index
    guard: np.ndarray  # int64, GUARDS index
    reset: np.ndarray  # int64, RESETS index
    priority: np.ndarray  # int64, lower wins
    min_dwell_s: np.ndarray  # float64
    names: tuple[str, ...]

    def arrays(self) -> tuple[np.ndarray, ...]:
        """(source, target, guard, reset, priority, min_dwell_s), the kernel's argument order."""
        return (self.source, self.target, self.guard, self.reset, self.priority,
                self.min_dwell_s)


def edge_table(aut: HybridAutomaton) -> EdgeTable:
    """The edges of ``aut`` as index arrays (a KeyError names a kernel the engine lacks)."""
    rows = [(MODES.index(e.source), MODES.index(e.target), GUARDS.index(e.guard),
             RESETS.index(e.reset), e.priority, e.min_dwell_s) for e in aut.edges]
    cols = list(zip(*rows, strict=True))
    ints = [np.array(c, np.int64) for c in cols[:5]]
    if (FLOWS + (HOLD_FLOW,))[:len(aut.modes)] != tuple(aut.mode(q).flow
                                                         for q in MODES[:len(aut.modes)]):
        raise ValueError("the automaton's flows are not the compiled engine's FLOWS")
    return EdgeTable(*ints, np.array(cols[5], float), tuple(e.name for e in aut.edges))


def max_steps(aut: HybridAutomaton, default_s: float) -> np.ndarray:
    """Largest integrator step per MODES index: the mode's own, else ``default_s`` (also
    for a mode the automaton lacks: the core engine's has no hold)."""
    own = {m.key: m.max_step for m in aut.modes}
    return np.array([default_s if own.get(q) is None else own[q] for q in MODES], float)


def mode_index(mode: SheetMode) -> int:
    """The MODES index of a mode."""
    return MODES.index(mode)


__all__ = ["MODES", "EdgeTable", "edge_table", "max_steps", "mode_index"]
