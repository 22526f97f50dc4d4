"""The reference engine: the generic event-locating simulator on the sheet's automaton."""

from __future__ import annotations

import time
from collections.abc import Callable

from sheetsteer.hybrid import HybridSolution, simulate_hybrid
from sheetsteer.problem import Problem


def run_reference(pb: Problem, progress: Callable[[float], None] | None = None
                  ) -> tuple[HybridSolution, float]:
    """Simulate ``pb`` with :func:`sheetsteer.hybrid.simulate_hybrid`.

    Returns ``(solution, wall_time_s)``.
    """
    so = pb.scenario.solver
    t0 = time.perf_counter()
    sol = simulate_hybrid(
        pb.automaton, pb.x0, pb.mode0, (0.0, pb.scenario.t_end_s), pb.params,
        max_jumps=so.max_jumps, events=pb.events, rtol=so.rtol, atol=so.atol,
        max_step=so.max_step_s, sample_dt=so.sample_dt_s, progress=progress)
    return sol, time.perf_counter() - t0
