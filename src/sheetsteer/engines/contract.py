"""The engine contract: what every engine returns, and the two pieces they build it from.

An engine is a module of :mod:`sheetsteer.engines` with

* ``NAME``: the engine's name, as summaries and sweep rows give it;
* ``run(pb, *, record=True, progress=None) -> EngineRun``: one maneuver of a
  :class:`~sheetsteer.problem.Problem`.  ``record=False`` (a sweep's run) may keep no rows,
  only the figures; ``progress`` is called with the simulated time [s] as the run goes on
  (a compiled engine calls it once, at the end).

:data:`sheetsteer.simulate.ENGINE_TABLE` says which engine runs a scenario, so a new
engine is one new module and one row there.  The compiled engines unpack their kernels'
buffers (:mod:`sheetsteer.engines.kernel_io`) with :func:`kernel_jumps` and
:func:`kernel_solution`; the Python ones return the solution they built.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sheetsteer.engines.kernel_io import JumpBuffers, KernelOut, RowBuffers, RowMetrics
from sheetsteer.hybrid import HybridSolution, Jump, TerminationCause
from sheetsteer.model.state import STATE_LABELS
from sheetsteer.nips.compiled import MODES


@dataclass(frozen=True)
class EngineRun:
    """One maneuver as an engine ran it: the one result type of every engine.

    Attributes
    ----------
    engine : str
        The engine's ``NAME``.
    solution : HybridSolution or None
        The rows (t, j, mode, x) and jumps; None for a run without rows (``record=False``
        on a compiled engine).
    x_end, mode_end, t_end
        The state, mode and time [s] the run ended with.
    jumps : list of Jump
        Every jump, also without rows.
    termination : TerminationCause
    message : str
        Why the run ended, in words.
    wall_time_s : float
        Wall clock of the run itself [s] (no set-up, no unpacking).
    includes_compile : bool
        The wall clock includes numba's compile or cache load.
    rows : RowMetrics or None
        What a compiled loop folded its rows into (the figures of a sweep row, also
        without rows); None where the figures come from the solution (a Python engine).
    figures : dict
        The engine's own figures by name (a kernel's counters; see each engine).
    extras : dict
        The loop's figures for the summary (the sampled-data loops: rate, time saturated,
        slip; under ``sensing = "edges"`` the observer's).
    samples : ndarray or None
        A sampled-data run's control periods (t, mode index, the measured values, the
        commands), when it records.
    estimates : dict or None
        ``sensing = "edges"``: the observer's records.
    """

    engine: str
    solution: HybridSolution | None
    x_end: np.ndarray
    mode_end: Hashable
    t_end: float
    jumps: list[Jump]
    termination: TerminationCause
    message: str
    wall_time_s: float
    includes_compile: bool = False
    rows: RowMetrics | None = None
    figures: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)
    samples: np.ndarray | None = None
    estimates: dict | None = None

    @property
    def success(self) -> bool:
        """True when the run reached its end time."""
        return self.termination is TerminationCause.END_OF_TIME

    @classmethod
    def of_solution(cls, engine: str, sol: HybridSolution, wall_time_s: float,
                    **more: Any) -> EngineRun:
        """A run that built its solution itself (a Python engine); ``more``: further fields."""
        return cls(engine, sol, sol.x[-1], sol.mode[-1], float(sol.t[-1]), sol.jumps,
                   sol.termination, sol.message, wall_time_s, **more)

    @classmethod
    def of_kernel(cls, engine: str, out: KernelOut, rows: RowBuffers, jumps: JumpBuffers,
                  edges, message: Callable[[TerminationCause, KernelOut, list[Jump]], str],
                  wall_time_s: float, **more: Any) -> EngineRun:
        """A compiled loop's run from what its kernel returned and wrote.

        ``edges`` is the problem's :class:`~sheetsteer.nips.compiled.EdgeTable`;
        ``message(termination, out, jumps)`` words the ending; ``more``: further fields.
        """
        status = out.rows.status.cause
        jl = kernel_jumps(jumps, out.rows.n_jumps, edges)
        text = message(status, out, jl)
        sol = kernel_solution(rows, out.rows.n_rows, jl, status, text) if rows.record else None
        return cls(engine, sol, out.x_end, MODES[out.mode_end], out.t_end, jl, status, text,
                   wall_time_s, rows=out.rows, **more)


def kernel_jumps(jumps: JumpBuffers, n: int, edges) -> list[Jump]:
    """The first ``n`` jumps a compiled loop wrote (``edges``: the problem's EdgeTable)."""
    out = []
    for k in range(n):
        ed = int(jumps.edge[k])
        out.append(Jump(float(jumps.t[k]), k + 1, edges.names[ed], MODES[edges.source[ed]],
                        MODES[edges.target[ed]], jumps.x_minus[k].copy(),
                        jumps.x_plus[k].copy()))
    return out


#: mode index -> mode, as an object array (one gather maps a whole column of indices)
_MODE_TABLE = np.empty(len(MODES), dtype=object)
for _i, _m in enumerate(MODES):  # one by one: a str enum must stay an enum
    _MODE_TABLE[_i] = _m


def kernel_solution(rows: RowBuffers, n_rows: int, jumps: list[Jump],
                    termination: TerminationCause, message: str) -> HybridSolution:
    """The solution of the rows a compiled loop wrote: views of its buffers (no copy)."""
    n = min(n_rows, rows.t.shape[0])
    return HybridSolution(t=rows.t[:n], j=rows.j[:n], mode=_MODE_TABLE[rows.mode[:n]],
                          x=rows.x[:n], state_labels=STATE_LABELS, jumps=jumps,
                          termination=termination, message=message)


__all__ = ["EngineRun", "kernel_jumps", "kernel_solution"]
