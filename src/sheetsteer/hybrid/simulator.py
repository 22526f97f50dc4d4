"""Event-locating simulator for :class:`~sheetsteer.hybrid.HybridAutomaton`.

Each flow segment integrates one mode's flow with a SciPy ``OdeSolver`` object
stepped by hand.  After every accepted step ``[ta, tb]`` the monitored functions
(edges' effective guards, and the negated domain) are evaluated at ``ta``, ``tb``
and ``guard_subsamples`` interior points of the step's dense output; a crossing is
a sub-interval where the function goes from ``<= 0`` to ``> 0`` and is located by
:func:`scipy.optimize.brentq`.  ``solve_ivp(events=...)`` is deliberately not used:
it misses a guard that crosses and returns within one step (SciPy issue 9228) and
mishandles an event sitting exactly at the start of a segment.

Semantics
---------
* Guard sign: an edge is enabled where ``g(t, x, params) >= 0``.
* Dwell: with ``min_dwell_s > 0`` the effective guard is
  ``min(g, t - (t_entry + min_dwell_s))``, still continuous.
* Segment start (run start and after every reset): an edge whose effective guard
  is ``> guard_tol`` fires at once (jump-first).  A guard with
  ``|g| <= guard_tol`` there does not fire; it fires when it later exceeds the
  tolerance band (for ``0 < g <= guard_tol`` at the start, the crossing of
  ``g = guard_tol`` is located instead of ``g = 0``).
* Simultaneous crossings: the earliest located crossing wins; crossings within
  ``10 * event_xtol`` of it count as simultaneous and the lowest ``priority``
  (then the order in ``automaton.edges``) wins.
* Event state: the dense output at the right end of the final bracket, i.e. where
  the located function is ``>= 0`` (so guards are satisfied, up to round-off).
* Domains: the negated domain ``-d`` is monitored the same way.  When the state
  leaves the domain, the best edge enabled within ``guard_tol`` fires; if none is,
  the run stops with ``LEFT_DOMAIN``.  Under ``FLOW_FIRST`` only the domain is
  monitored, so a mode without a domain never jumps.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np

from .automaton import Edge, HybridAutomaton, Priority, TerminationCause, callable_name, mode_name
from .options import DEFAULT_EVENTS, EventOptions
from .solution import HybridSolution, Jump

__all__ = ["simulate_hybrid"]

_STALL_STEPS = 5_000  # stall: a mean step below _STALL_REL_STEP * max(1, |t|) over these
_STALL_REL_STEP = 1e-10
_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")


class _Stop(Exception):
    """Internal: terminate the run with a cause and message."""

    def __init__(self, cause: TerminationCause, message: str) -> None:
        super().__init__(message)
        self.cause = cause
        self.message = message


def _solver_class(method: str | type) -> type:
    import scipy.integrate  # here, not at import: a sampled sweep never loads it (~0.5-1 s)

    if isinstance(method, type) and issubclass(method, scipy.integrate.OdeSolver):
        return method
    if method not in _METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {list(_METHODS)}")
    return getattr(scipy.integrate, method)


def _effective_guard(edge: Edge, t_entry: float, params: Any) -> Callable:
    """``g_eff(t, x)``: the guard, min-ed with the dwell clock when ``min_dwell_s > 0``."""
    guard, t_ready = edge.guard, t_entry + edge.min_dwell_s

    if edge.min_dwell_s > 0.0:
        return lambda t, x: min(float(guard(t, x, params)), t - t_ready)
    return lambda t, x: float(guard(t, x, params))


def _scan_step(monitors, offsets, dense, ta, tb, n_sub, xtol) -> list[tuple[float, int]]:
    """First located crossing (``<= 0`` to ``> 0``) of each monitor in step ``[ta, tb]``.

    Returns a list of ``(t_root, monitor_index)``.
    """
    ts = np.linspace(ta, tb, n_sub + 2)
    xs = [dense(s) for s in ts]
    hits = []
    for i, (_, h) in enumerate(monitors):
        off = offsets[i]
        vals = [h(s, xx) - off for s, xx in zip(ts, xs, strict=True)]
        for k in range(len(ts) - 1):
            if vals[k] <= 0.0 and vals[k + 1] > 0.0:

                def hk(s, h=h, off=off):
                    return h(s, dense(s)) - off

                hits.append((_locate(hk, ts[k], ts[k + 1], xtol), i))
                break
    return hits


def _locate(h: Callable[[float], float], a: float, b: float, xtol: float) -> float:
    """Root of ``h`` in ``(a, b]`` with ``h(a) <= 0 < h(b)``, returned on the ``h >= 0`` side."""
    from scipy.optimize import brentq

    fa = h(a)
    r = a if fa == 0.0 else brentq(h, a, b, xtol=xtol, rtol=4 * np.finfo(float).eps)
    t, k = r, 0
    while t < b:
        ht = h(t)
        if ht > 0.0 or (ht >= 0.0 and t > a):
            return t
        t = min(b, r + xtol * 2.0**k)
        k += 1
    return b


class _Run:
    """Mutable state of one simulation (rows, jumps, current mode)."""

    def __init__(self, automaton: HybridAutomaton, params: Any, opts: dict) -> None:
        self.H, self.params, self.o = automaton, params, opts
        self.t: list[float] = []
        self.j: list[int] = []
        self.mode: list[Hashable] = []
        self.x: list[np.ndarray] = []
        self.jumps: list[Jump] = []

    # -- recording -------------------------------------------------------------
    def row(self, t: float, j: int, q: Hashable, x: np.ndarray) -> None:
        self.t.append(float(t))
        self.j.append(int(j))
        self.mode.append(q)
        self.x.append(np.array(x, dtype=float, copy=True))

    def samples(self, dense, t_lo: float, t_hi: float, j: int, q: Hashable) -> None:
        """Rows at multiples of ``sample_dt`` strictly inside ``(last row t, t_hi)``."""
        dt = self.o["sample_dt"]
        if dt is None:
            return
        last = self.t[-1] if self.t else t_lo
        k = int(np.floor(max(last, t_lo) / dt))
        while True:
            s = k * dt
            k += 1
            if s <= last:
                continue
            if s >= t_hi:
                break
            self.row(s, j, q, dense(s))

    # -- jumps -----------------------------------------------------------------
    def best(self, edges: list[Edge]) -> Edge:
        order = {id(e): i for i, e in enumerate(self.H.edges)}
        return min(edges, key=lambda e: (e.priority, order[id(e)]))

    def jump(self, edge: Edge, t: float, j: int, x_minus: np.ndarray) -> np.ndarray:
        """Apply ``edge`` at ``t``; records the post-jump row; returns ``x_plus``."""
        if len(self.jumps) >= self.o["max_jumps"]:
            raise _Stop(
                TerminationCause.MAX_JUMPS,
                f"maximum number of jumps ({self.o['max_jumps']}) reached at t = {t!r} "
                f"(next edge {edge.label!r})",
            )
        if edge.reset is None:
            x_plus = np.array(x_minus, dtype=float, copy=True)
        else:
            x_plus = np.asarray(edge.reset(t, np.array(x_minus, copy=True), self.params), float)
            x_plus = x_plus.reshape(-1)
        if x_plus.shape != x_minus.shape or not np.all(np.isfinite(x_plus)):
            raise _Stop(
                TerminationCause.NAN_STATE,
                f"reset of edge {edge.label!r} at t = {t!r} returned an invalid state {x_plus}",
            )
        self.jumps.append(
            Jump(
                t,
                j + 1,
                edge.label,
                edge.source,
                edge.target,
                np.array(x_minus, copy=True),
                x_plus.copy(),
            )
        )
        self.row(t, j + 1, edge.target, x_plus)
        self.check_zeno(t)
        return x_plus

    def check_zeno(self, t: float) -> None:
        window, limit = self.o["zeno_window_s"], self.o["zeno_max_jumps"]
        recent = [jp for jp in self.jumps[-(limit + 1) :] if jp.t >= t - window]
        if len(recent) > limit:
            label, _ = Counter(jp.edge for jp in recent).most_common(1)[0]
            edge = next(e for e in self.H.edges if e.label == label)
            others = sorted({jp.edge for jp in recent} - {label})
            also = f"; also {others}" if others else ""
            raise _Stop(
                TerminationCause.ZENO,
                f"Zeno behaviour: {len(recent)} jumps within {window:g} s (up to t = {t!r}), "
                f"mostly on edge {label!r} (guard {callable_name(edge.guard)}){also}",
            )

    # -- one flow segment --------------------------------------------------------
    def start_check(self, q: Hashable, t: float, x: np.ndarray, t_entry: float) -> Edge | None:
        """Edge that fires at the segment start, or None; may raise LEFT_DOMAIN."""
        tol = self.o["guard_tol"]
        edges = self.H.edges_from(q)
        geff = {id(e): _effective_guard(e, t_entry, self.params)(t, x) for e in edges}
        if self.H.priority is Priority.JUMP_FIRST:
            fired = [e for e in edges if geff[id(e)] > tol]
            if fired:
                return self.best(fired)
        dom = self.H.mode(q).domain
        if dom is not None and float(dom(t, x, self.params)) < -tol:
            enabled = [e for e in edges if geff[id(e)] >= -tol]
            if enabled:
                return self.best(enabled)
            raise _Stop(
                TerminationCause.LEFT_DOMAIN,
                f"state outside the domain of mode {mode_name(q)!r} at t = {t!r} "
                f"with no enabled edge",
            )
        return None

    def flow(self, q: Hashable, t0: float, x0: np.ndarray, j: int, t_entry: float):
        """Integrate mode ``q`` from ``(t0, x0)``; returns ``(edge, t_ev, x_minus)`` or None."""
        o, params, tol = self.o, self.params, self.o["guard_tol"]
        mode = self.H.mode(q)
        t_end = o["t_end"]
        bad: list[float] = []

        def fun(t, y):
            try:
                dy = np.asarray(mode.flow(t, y, params), dtype=float).reshape(-1)
            except (ArithmeticError, np.linalg.LinAlgError) as exc:
                raise _Stop(TerminationCause.FLOW_ERROR,
                            f"flow of mode {mode_name(q)!r} failed at t = {float(t)!r}: {exc}"
                            ) from None
            if not np.all(np.isfinite(dy)):
                bad.append(t)
            return dy

        dy0 = fun(t0, x0)
        if bad or dy0.shape != x0.shape:
            raise _Stop(
                TerminationCause.NAN_STATE,
                f"non-finite or ill-shaped flow in mode {mode_name(q)!r} at t = {t0!r}: {dy0}",
            )
        # monitored functions (edge, or None for the negated domain; h(t, x)); a monitor
        # already in (0, guard_tol] at the start is located at h = guard_tol instead of 0
        monitors: list[tuple[Edge | None, Callable]] = []
        edges = self.H.edges_from(q)
        if self.H.priority is Priority.JUMP_FIRST:
            monitors += [(e, _effective_guard(e, t_entry, params)) for e in edges]
        if mode.domain is not None:
            dom = mode.domain
            monitors.append((None, lambda t, x: -float(dom(t, x, params))))
        offsets = [tol if 0.0 < h(t0, x0) <= tol else 0.0 for _, h in monitors]

        step_cap = o["max_step"] if mode.max_step is None else mode.max_step
        kwargs = dict(rtol=o["rtol"], atol=o["atol"], max_step=step_cap)
        if o["first_step"] is not None:
            kwargs["first_step"] = min(o["first_step"], t_end - t0)
        solver = o["solver_cls"](fun, t0, x0, t_end, **kwargs)
        n_sub = o["guard_subsamples"]
        n_steps, t_check = 0, t0
        while True:
            msg = solver.step()
            n_steps += 1
            if n_steps % _STALL_STEPS == 0:  # would need > ~2e9 steps: give up
                if (solver.t - t_check
                        < _STALL_STEPS * _STALL_REL_STEP * max(1.0, abs(solver.t))):
                    raise _Stop(
                        TerminationCause.SOLVER_FAILURE,
                        f"solver stalled in mode {mode_name(q)!r} at t = {float(solver.t)!r}: "
                        f"{_STALL_STEPS} steps advanced only {solver.t - t_check:.3g} s "
                        f"(chattering or stiff flow?)",
                    )
                t_check = solver.t
            if solver.status == "failed":
                if bad:
                    raise _Stop(
                        TerminationCause.NAN_STATE,
                        f"non-finite flow in mode {mode_name(q)!r} at t = {float(bad[-1])!r}",
                    )
                raise _Stop(
                    TerminationCause.SOLVER_FAILURE,
                    f"solver failed in mode {mode_name(q)!r} at t = {float(solver.t)!r}: {msg}",
                )
            bad.clear()  # non-finite trial stages of an accepted step do not count
            ta, tb = solver.t_old, solver.t
            if not np.all(np.isfinite(solver.y)):
                raise _Stop(
                    TerminationCause.NAN_STATE,
                    f"non-finite state in mode {mode_name(q)!r} at t = {float(tb)!r}",
                )
            if not monitors and o["sample_dt"] is None:
                self.row(tb, j, q, solver.y)
                if o["progress"] is not None:
                    o["progress"](tb)
                if solver.status == "finished":
                    return None
                continue
            dense = solver.dense_output()
            hits = _scan_step(monitors, offsets, dense, ta, tb, n_sub, o["event_xtol"])
            if hits:
                t_first = min(th for th, _ in hits)
                window = 10.0 * o["event_xtol"]
                close = [(th, i) for th, i in hits if th <= t_first + window]
                edge_hits = [(th, monitors[i][0]) for th, i in close if monitors[i][0] is not None]
                if edge_hits:
                    e = self.best([e for _, e in edge_hits])
                    t_ev = float(next(th for th, ee in edge_hits if ee is e))
                    x_ev = dense(t_ev)
                else:  # left the domain: best edge enabled within tolerance, if any
                    t_ev = float(t_first)
                    x_ev = dense(t_ev)
                    enabled = [
                        ee
                        for ee in edges
                        if _effective_guard(ee, t_entry, params)(t_ev, x_ev) >= -tol
                    ]
                    e = self.best(enabled) if enabled else None
                self.samples(dense, ta, t_ev, j, q)
                self.row(t_ev, j, q, x_ev)
                if o["progress"] is not None:
                    o["progress"](t_ev)
                if e is None:
                    raise _Stop(
                        TerminationCause.LEFT_DOMAIN,
                        f"state left the domain of mode {mode_name(q)!r} at t = {t_ev!r} "
                        f"with no enabled edge",
                    )
                return e, t_ev, x_ev
            finished = solver.status == "finished"
            if o["sample_dt"] is None or finished:
                self.samples(dense, ta, tb, j, q)
                self.row(tb, j, q, solver.y)
            else:
                self.samples(dense, ta, tb, j, q)
            if o["progress"] is not None:
                o["progress"](tb)
            if finished:
                return None


def simulate_hybrid(
    automaton: HybridAutomaton,
    x0,
    mode0: Hashable,
    t_span: tuple[float, float],
    params: Any = None,
    *,
    max_jumps: int = 1000,
    events: EventOptions = DEFAULT_EVENTS,
    method: str | type = "DOP853",
    rtol: float = 1e-9,
    atol: float = 1e-12,
    max_step: float = np.inf,
    first_step: float | None = None,
    sample_dt: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> HybridSolution:
    """Simulate a hybrid automaton with located events.

    Parameters
    ----------
    automaton : HybridAutomaton
    x0 : array_like, shape (nx,)
        Initial continuous state; ``nx == len(automaton.state_labels)``.
    mode0 : Hashable
        Initial mode key.
    t_span : (float, float)
        Ordinary-time interval ``(t0, tf)`` with ``tf >= t0``.
    params : Any, optional
        Passed unchanged as the third argument of flows, domains, guards and resets
        (``None`` becomes ``{}``).
    max_jumps : int
        Total number of jumps allowed; one more stops the run with ``MAX_JUMPS``.
    events : EventOptions
        How guards are watched and located (subsamples per step, root tolerance,
        the start-of-segment tolerance band, the Zeno window); the compiled
        engine reads the same object.
    method : str or OdeSolver subclass
        ``"DOP853"`` (default), ``"RK45"``, ``"RK23"``, ``"Radau"``, ``"BDF"``, ``"LSODA"``.
    rtol, atol, max_step, first_step : float
        Passed to the solver (``first_step=None``: solver's choice).
    sample_dt : float, optional
        If given, rows are taken at multiples of ``sample_dt`` inside each segment
        (from the dense output) plus each segment's start and end; otherwise at
        every solver step end.
    progress : callable, optional
        ``progress(t)`` is called after each solver step.

    Returns
    -------
    HybridSolution
        Never raises for Zeno, too many jumps, non-finite states, leaving a domain
        or solver failure: the solution so far is returned with ``termination`` and
        ``message`` set.

    Raises
    ------
    ValueError
        On invalid arguments (unknown mode, wrong ``x0`` size, bad ``t_span``...).
    """
    x = np.asarray(x0, dtype=float).reshape(-1).copy()
    if x.size != len(automaton.state_labels):
        raise ValueError(
            f"x0 has {x.size} components but the automaton has "
            f"{len(automaton.state_labels)} state labels {list(automaton.state_labels)}"
        )
    automaton.mode(mode0)  # KeyError for an unknown mode
    t0, tf = (float(v) for v in t_span)
    if not (np.isfinite(t0) and np.isfinite(tf) and tf >= t0):
        raise ValueError(f"t_span must be finite with tf >= t0, got {t_span!r}")
    if sample_dt is not None and not sample_dt > 0:
        raise ValueError(f"sample_dt must be > 0, got {sample_dt!r}")
    if max_jumps < 0:
        raise ValueError(f"max_jumps must be >= 0, got {max_jumps!r}")
    opts = dict(
        max_jumps=max_jumps,
        zeno_max_jumps=events.zeno_max_jumps,
        zeno_window_s=events.zeno_window_s,
        solver_cls=_solver_class(method),
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        first_step=first_step,
        sample_dt=sample_dt,
        guard_subsamples=events.guard_subsamples,
        event_xtol=events.event_xtol_s,
        guard_tol=events.guard_tol,
        progress=progress,
        t_end=tf,
        span=max(tf - t0, np.finfo(float).tiny),
    )
    run = _Run(automaton, {} if params is None else params, opts)
    q, t, j, t_entry = mode0, t0, 0, t0
    run.row(t, j, q, x)
    cause, message = TerminationCause.END_OF_TIME, "reached the end of t_span"
    try:
        if not np.all(np.isfinite(x)):
            raise _Stop(TerminationCause.NAN_STATE, f"non-finite initial state {x}")
        while True:
            edge = run.start_check(q, t, x, t_entry)
            if edge is None:
                if t >= tf:
                    break
                event = run.flow(q, t, x, j, t_entry)
                if event is None:
                    break
                edge, t, x = event
            x = run.jump(edge, t, j, x)
            q, j, t_entry = edge.target, j + 1, t
    except _Stop as stop:
        cause, message = stop.cause, stop.message
    modes = np.empty(len(run.mode), dtype=object)
    for k, key in enumerate(run.mode):
        modes[k] = key
    return HybridSolution(
        t=np.array(run.t, dtype=float),
        j=np.array(run.j, dtype=int),
        mode=modes,
        x=np.array(run.x, dtype=float).reshape(len(run.t), -1),
        state_labels=tuple(automaton.state_labels),
        jumps=run.jumps,
        termination=cause,
        message=message,
    )
