"""The fast engine: the steerable-nips automaton compiled with numba.

It runs the same kernels as the reference engine (the flows, guards and resets
of :mod:`sheetsteer.nips.automaton`, built on the generated model), compiled
from the same source, inside a compiled hybrid loop with the reference
simulator's event semantics:

* Dormand-Prince 5(4) steps (scipy's RK45 tableau, read from scipy), with its
  error control and 4th-order dense output;
* every outgoing guard checked at the segment start (fires if > guard_tol) and
  at ``guard_subsamples`` interior points of each step; a crossing (<= 0 to
  > 0) is located by bisection on the dense output to ``event_xtol_s``;
* minimum dwell as min(g, t - t_entry - dwell); simultaneous crossings
  (within 10 xtol) resolved by the edge priority, then edge order;
* D(q1) monitored (LEFT_DOMAIN), Zeno window, total-jump limit, NaN check;
* a control law that fails (a singular decoupling matrix) ends the run with
  ``FLOW_ERROR`` and keeps the trajectory up to it, as the reference does.

Two things the reference engine does not do, neither of which moves a guard:

* a mode with no edge out and no domain (q4, the final hold) has no guard
  scan, and once its motion is small enough the rest of the run is the exact
  solution of the mode's linearization (the *exact tail*): with
  M = [[J, f0], [0, 0]] (J by central differences at (t, x)),
  x(t + tau) = x + (exp(M tau) e_n)[:n].  It is accepted only where the true
  right-hand side at the model's states (tau = T/2^k, T the time left) differs
  from the model's by r with T |r_i| G <= atol + rtol |x_i| (G the largest
  |exp(J tau)|): the whole tail commits less error than one step may.  Rows
  on the sample grid come from exp(M dt) applied sample by sample; without
  rows (a sweep's run) the samples stop being looked at once no later sample
  can change a metric (every state component moves by at most
  2 (t_end - t) G |x'| from there: :func:`sheetsteer.nips.spec.spec_margin`);
* a guard is replaced by a cheap upper bound where that bound is below
  -guard_tol (the engine only compares guards with 0 and +-guard_tol).

The event constants come from the problem's :class:`~sheetsteer.hybrid.EventOptions`
and the edge table from :mod:`sheetsteer.nips.compiled`, so the two engines
share one definition of H and of its event rules.

Nothing compiles at import: the first call compiles (or loads numba's cache;
``NUMBA_CACHE_DIR`` is honoured) and :func:`warmup` does it on purpose.
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from sheetsteer.engines.contract import EngineRun
from sheetsteer.engines.kernel_io import (
    EventConstants,
    StepControl,
    edges_of,
    jump_buffers,
    row_buffers,
    run_spec,
)
from sheetsteer.hybrid import TerminationCause
from sheetsteer.nips.compiled import MODES
from sheetsteer.problem import Problem

#: the engine's name, as the summary and every sweep row give it
NAME = "fast"


class FastEngineUnavailable(RuntimeError):
    """numba is not installed, so ``engine="fast"`` cannot run."""


_KERNEL = None  # the compiled run function, built on first use


@cache
def _tableau():
    from scipy.integrate._ivp.rk import RK45

    A = np.zeros((6, 6))
    A[:, :5] = RK45.A
    return (A, np.ascontiguousarray(RK45.B, float), np.ascontiguousarray(RK45.C, float),
            np.ascontiguousarray(RK45.E, float), np.ascontiguousarray(RK45.P, float))


#: whether the compiled kernel uses numba's on-disk cache (known once it is loaded)
CACHE_ENABLED: bool | None = None


def kernel():
    """The compiled kernel, loaded on first use; caches on disk where it can.

    ``NUMBA_CACHE_DIR`` is honoured.  When no cache folder can be written (a
    read-only install, an unwritable ``NUMBA_CACHE_DIR``), the kernel compiles
    in memory instead, each process paying the compile time once.
    """
    global _KERNEL, CACHE_ENABLED
    if _KERNEL is None:
        try:
            from sheetsteer.engines import _fast_kernel
        except ImportError as exc:  # pragma: no cover
            raise FastEngineUnavailable("the fast engine needs numba: pip install numba") from exc
        _KERNEL, CACHE_ENABLED = _fast_kernel.run, _fast_kernel.CACHE_ENABLED
    return _KERNEL


def run(pb: Problem, *, record: bool = True, progress=None, exact_tail: bool = True
        ) -> EngineRun:
    """Run one maneuver on the compiled kernel (the engine contract,
    :mod:`sheetsteer.engines.contract`).

    With ``record=False`` (a sweep's run) no rows are kept, only the figures;
    ``figures`` holds the kernel's :class:`~sheetsteer.engines.kernel_io.FastCounts`.
    ``exact_tail=False`` integrates a final mode step by step to the end (module doc).
    """
    kern = kernel()
    # this call compiles the kernel or loads numba's cache (a plain function under
    # NUMBA_DISABLE_JIT has no signatures: never)
    first_call = not getattr(kern, "signatures", True)
    sc, so, ev = pb.scenario, pb.scenario.solver, pb.events
    rows = row_buffers(int(sc.t_end_s / so.sample_dt_s) + 4 * so.max_jumps + 16, record)
    jumps = jump_buffers(so.max_jumps + 1, resets=True)
    step = StepControl(so.rtol, so.atol, pb.max_steps, so.sample_dt_s, exact_tail, *_tableau())
    events = EventConstants(so.max_jumps, ev.zeno_max_jumps, ev.zeno_window_s,
                            ev.guard_subsamples, ev.event_xtol_s, ev.guard_tol)
    t0 = time.perf_counter()
    out = kern(run_spec(pb), edges_of(pb.edges), step, events, rows, jumps)
    wall = time.perf_counter() - t0
    res = EngineRun.of_kernel(NAME, out, rows, jumps, pb.edges, _message, wall,
                              includes_compile=first_call, figures=out.own._asdict())
    if progress is not None:
        progress(res.t_end)
    return res


def _message(status, out, jumps) -> str:
    """Why a run ended, as the reference engine words it."""
    t, mode = out.t_end, MODES[out.mode_end]
    if status is TerminationCause.END_OF_TIME:
        return "reached the end of t_span"
    if status is TerminationCause.FLOW_ERROR:
        return (f"a control law failed (singular decoupling matrix) in mode {mode.value!r} "
                f"at t = {t!r}")
    last = jumps[-1].edge if jumps else "none"
    return f"{status.value} in mode {mode.value!r} at t = {t!r} (last edge {last!r})"


def warmup() -> float:
    """Compile (or load from cache) the fast engine; returns the seconds it took."""
    from sheetsteer.scenario import paper_scenario

    t0 = time.perf_counter()
    run(Problem.from_scenario(paper_scenario(t_end_s=0.01)), record=True)
    return time.perf_counter() - t0


__all__ = ["NAME", "FastEngineUnavailable", "kernel", "run", "warmup"]
