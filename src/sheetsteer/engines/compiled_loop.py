"""The compiled sampled-data loop (engine ``"sampled-fast"``, the default at a control rate).

The loop of :mod:`sheetsteer.engines.python_loop` (the oracle) tick for tick, compiled by
numba in :mod:`sheetsteer.engines._compiled_loop_kernel` from the same kernels, with the
same seeded noise draws (:func:`~sheetsteer.sensing.measurement.noise_draws`, drawn sample
by sample inside the kernel).  It records the same rows and samples (see the oracle's
module doc); without rows (``record=False``, a sweep's run) it still gives every figure a
sweep row keeps, from the kernel's running metrics.

Nothing compiles at import: the first call compiles (or loads numba's cache) and
:func:`warmup` does it on purpose.
"""

from __future__ import annotations

import time

import numpy as np

from sheetsteer.engines.contract import EngineRun
from sheetsteer.engines.kernel_io import (
    LoopControl,
    LoopHardware,
    edges_of,
    jump_buffers,
    plan_summary,
    row_buffers,
    run_spec,
    sheet_params,
)
from sheetsteer.engines.python_loop import N_SAMPLE, balance_message, loop_extras, n_samples
from sheetsteer.hybrid import TerminationCause
from sheetsteer.hybrid.sampled_controller import MAX_CHAIN
from sheetsteer.model.actuators import pack_actuators
from sheetsteer.model.compliance import pack_contact
from sheetsteer.nips.spec import schedule_error
from sheetsteer.problem import Problem
from sheetsteer.sensing.measurement import noise_draws, noise_generator, pack_sensors

#: the engine's name, as the summary and every sweep row give it
NAME = "sampled-fast"

_KERNEL = None


def kernel():
    """The compiled loop, loaded on first use (compiles, or loads numba's cache)."""
    global _KERNEL
    if _KERNEL is None:
        try:
            from sheetsteer.engines import _compiled_loop_kernel
        except ImportError as exc:  # pragma: no cover
            from sheetsteer.engines.fast import FastEngineUnavailable

            raise FastEngineUnavailable("the compiled sampled loop needs numba: "
                                        "pip install numba") from exc
        _KERNEL = _compiled_loop_kernel.run
    return _KERNEL


def run(pb: Problem, *, record: bool = True, progress=None) -> EngineRun:
    """Run one sampled-data maneuver on the compiled loop (the engine contract,
    :mod:`sheetsteer.engines.contract`).

    ``figures`` holds the kernel's :class:`~sheetsteer.engines.kernel_io.LoopFigures` and,
    on the fly, ``correction_distance_mm`` and ``timing_error_mm`` (as the summary gives
    them, from the running metrics); ``extras`` the loop's summary figures, as the Python
    loop gives them; with ``record``, ``samples`` one row per control period.
    """
    sc = pb.scenario
    kern = kernel()
    first_call = not getattr(kern, "signatures", True)  # plain Python under NUMBA_DISABLE_JIT
    rate = sc.sampled.control_rate_hz
    n_ticks = n_samples(sc)
    so = sc.solver
    rows = row_buffers(n_ticks + so.max_jumps + MAX_CHAIN + 4, record)
    jumps = jump_buffers(so.max_jumps + MAX_CHAIN + 2, resets=False)
    o_s = np.full((n_ticks + 1 if record else 1, N_SAMPLE), np.nan)
    rng = noise_generator(sc.sensors)  # the kernel draws noise_draws' numbers itself
    from sheetsteer.engines._compiled_loop_kernel import work_size

    work = np.zeros(work_size(sc.sensors.delay_samples))  # held here: the kernel borrows it
    from sheetsteer.engines.sensing import EdgeObserver, idle_kernel_arrays

    observer = None
    if sc.sensing.sensing == "edges":
        # the kernel draws the state noise itself (``rng``); the observer object keeps
        # the same draws for its Python-side step
        observer = EdgeObserver(pb, 1.0 / rate, n_ticks + 1,
                                noise_draws(sc.sensors, n_ticks + 1))
    ob = observer.kernel_arrays() if observer is not None else idle_kernel_arrays()
    loop = LoopControl(1.0 / rate, n_ticks, sc.sampled.plant_substeps, MAX_CHAIN, so.max_jumps)
    hw = LoopHardware(pack_actuators(sc.actuators), pack_sensors(sc.sensors),
                      pack_contact(sc.contact), sc.contact.plant == "compliant",
                      observer is not None)
    p, plan = sheet_params(pb)
    t0 = time.perf_counter()
    out = kern(run_spec(pb, p), edges_of(pb.edges), loop, hw, rng, rows, jumps, work, o_s, ob,
               plan)
    wall = time.perf_counter() - t0
    own = out.own
    samples = None
    if record:
        written = ~np.isnan(o_s[:, 0])
        n_s = int(np.count_nonzero(written))  # the rows are written in order: a view
        samples = o_s[:n_s] if written[:n_s].all() else o_s[written]
    figures = own._asdict()
    v = sc.reference.process_speed_mm_s
    if v > 0:  # on the fly: the figures the summary gives, from the kernel's running metrics
        figures["correction_distance_mm"] = (v * own.t_registered if own.t_registered >= 0
                                             else None)
        figures["timing_error_mm"] = float(schedule_error(out.t_end, out.x_end, pb.spec))
    extras = loop_extras(pb, (own.sat_steer1, own.sat_steer2, own.sat_wheel1, own.sat_wheel2),
                         own.singular_samples, (own.slip_nip1, own.slip_nip2),
                         own.max_slip_speed)
    extras.update(plan_summary(pb, plan, observer is not None))
    estimates = None
    if observer is not None:
        observer.ran()
        extras.update(observer.report(1.0 / rate))
        estimates = extras.pop("estimates")

    def message(status, out, jumps) -> str:
        return _message(status, out, pb.edges.names, so.max_jumps)

    res = EngineRun.of_kernel(NAME, out, rows, jumps, pb.edges, message, wall,
                              includes_compile=first_call, figures=figures, extras=extras,
                              samples=samples, estimates=estimates)
    if progress is not None:
        progress(res.t_end)
    return res


def _message(status, out, names, max_jumps) -> str:
    """The Python loop's message for each way a run ends."""
    if status is TerminationCause.END_OF_TIME:
        return "reached the end of t_span"
    if status is TerminationCause.MAX_JUMPS:
        return f"more than {max_jumps} jumps"
    if status is TerminationCause.ZENO:
        return (f"Zeno behaviour at t = {out.t_end:.6g} s: more than {MAX_CHAIN} edges in "
                f"one sample, last {names[out.own.zeno_edge]!r}")
    if status is TerminationCause.SOLVER_FAILURE:
        return balance_message(out.own.balance_ratio, out.own.t_fail)
    return f"non-finite state at t = {out.own.t_fail:.6g} s"


def warmup() -> float:
    """Compile (or load from cache) the compiled loop; returns the seconds it took."""
    from sheetsteer.scenario import paper_scenario

    t0 = time.perf_counter()
    run(Problem.from_scenario(paper_scenario(t_end_s=0.002, control_rate_hz=2000.0,
                                             plant="compliant")), record=True)
    return time.perf_counter() - t0


__all__ = ["NAME", "kernel", "run", "warmup"]
