"""The reference engine: the generic event-locating simulator on the sheet's automaton."""

from __future__ import annotations

import time
from collections.abc import Callable

from sheetsteer.engines.contract import EngineRun
from sheetsteer.hybrid import simulate_hybrid
from sheetsteer.problem import Problem

#: the engine's name, as the summary and every sweep row give it
NAME = "reference"


def run(pb: Problem, *, record: bool = True,
        progress: Callable[[float], None] | None = None) -> EngineRun:
    """Simulate ``pb`` with :func:`sheetsteer.hybrid.simulate_hybrid` (the engine contract,
    :mod:`sheetsteer.engines.contract`); the run always records its rows (``record`` is
    accepted for the contract)."""
    so = pb.scenario.solver
    t0 = time.perf_counter()
    sol = simulate_hybrid(
        pb.automaton, pb.x0, pb.mode0, (0.0, pb.scenario.t_end_s), pb.params,
        max_jumps=so.max_jumps, events=pb.events, rtol=so.rtol, atol=so.atol,
        max_step=so.max_step_s, sample_dt=so.sample_dt_s, progress=progress)
    return EngineRun.of_solution(NAME, sol, time.perf_counter() - t0)


__all__ = ["NAME", "run"]
