"""Sampled-data simulation: the controller at a fixed rate, the plant continuous.

Each control period T = 1/control_rate_hz:

1. the sensors sample the plant (noise, quantization, delay, optional freeze);
2. the problem's :class:`sheetsteer.hybrid.Controller` updates its mode from the
   guards on that sample and returns a command (wheel accelerations, steering
   rates);
3. the actuators hold it (zero-order hold) through their limits and optional
   first-order lags while the rigid or compliant plant is integrated over the
   period (RK4, ``plant_substeps`` steps).

Saturation is applied inside the plant integration (rate and acceleration
clamps, and hard stops at the steering and wheel-speed limits) and reported as
the time each actuator spent saturated.  The control laws are static, so there
is no integrator to wind up; a saturated actuator only slows the tracking.

Two implementations of that loop, on the same kernels (the hardware of
:mod:`sheetsteer.model.actuators` and :mod:`sheetsteer.sensing.measurement`, the plants,
the force balance of
:mod:`sheetsteer.model.compliance`, the guards and laws of the automaton):

* :func:`simulate_sampled` -- the Python loop, the oracle (engine
  ``"sampled-reference"``);
* :func:`run_sampled_fast` -- the compiled loop of
  :mod:`sheetsteer.engines._sampled_kernel` (engine ``"sampled-fast"``, the
  default), with the same seeded noise draws (:func:`~sheetsteer.sensing.measurement.noise_draws`,
  drawn sample by sample inside the kernel).

Both loops also record what the controller saw and did, one row per control
period (``samples``: t, the mode's index in :data:`~sheetsteer.nips.compiled.MODES`,
the seven measured values of :data:`MEASURED` in the internal units, and the
four commands): the recorded run a deployed controller can be checked against
(``samples.csv``, :mod:`sheetsteer.export`).

A run ends early, with a named cause, on Zeno behaviour (more than MAX_CHAIN
edges in one sample), too many jumps, a non-finite state, or a force balance
that does not converge (``SOLVER_FAILURE``); a law that meets a singular
matrix holds the last command and is counted in ``singular_samples``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sheetsteer.engines.kernel_io import (
    LoopControl,
    LoopFigures,
    LoopHardware,
    RowMetrics,
    edges_of,
    jump_buffers,
    row_buffers,
    run_spec,
)
from sheetsteer.hybrid import HybridSolution, Jump, TerminationCause, ZenoError
from sheetsteer.hybrid.sampled import MAX_CHAIN
from sheetsteer.model.actuators import ACTUATORS, Actuators, pack_actuators
from sheetsteer.model.compliance import BALANCE_FAIL_RATIO, CompliantContact, pack_contact
from sheetsteer.model.state import MEASURED, N_STATE, STATE_LABELS
from sheetsteer.nips.compiled import MODES, mode_index
from sheetsteer.nips.spec import schedule_error
from sheetsteer.problem import Problem
from sheetsteer.sensing.measurement import Sensors, noise_draws, noise_generator, pack_sensors

#: columns of a samples row: t, mode index, the measured values, the four commands
N_SAMPLE = 2 + len(MEASURED) + 4

#: engine names, as the summary and every sweep row give them
REFERENCE_NAME = "sampled-reference"
FAST_NAME = "sampled-fast"


def _rk4(act: Actuators, t: float, z: np.ndarray, u: np.ndarray, h: float,
         n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """z after n RK4 steps of h, and the slip at the period's start (compliant plant)."""
    slip = None
    for i in range(n):
        ti = t + i * h
        k1 = act.flow(ti, z, u)
        if i == 0 and act.contact is not None:
            slip = act.contact.slip  # the force balance at the sample itself
        k2 = act.flow(ti + 0.5 * h, z + 0.5 * h * k1, u)
        k3 = act.flow(ti + 0.5 * h, z + 0.5 * h * k2, u)
        k4 = act.flow(ti + h, z + h * k3, u)
        z = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        act.stops(z)
    return z, slip


def simulate_sampled(pb: Problem, progress=None, samples: list | None = None
                     ) -> tuple[HybridSolution, dict, float]:
    """Simulate a problem with sampled-data control (``control_rate_hz`` > 0).

    Returns ``(solution, extras, wall_time_s)``; ``extras`` holds the loop's
    own summary figures (rate, time saturated per actuator, slip).  A
    ``samples`` list receives one row per control period (see the module doc).
    """
    sc = pb.scenario
    rate = sc.sampled.control_rate_hz
    T = 1.0 / rate
    ctl = pb.controller()
    n_ticks = n_samples(sc)
    sensors = Sensors(sc.sensors, T, n_ticks + 1)
    contact = None
    if sc.contact.plant == "compliant":
        contact = CompliantContact(sc.contact, sc.mechanism.r_mm, sc.mechanism.b_mm)
    act = Actuators(sc.actuators, sc.mechanism.r_mm, sc.mechanism.b_mm, contact)
    observer = None  # sensing = "edges": the controller reads the filter's estimate
    if sc.sensing.sensing == "edges":
        from sheetsteer.engines.sensing import EdgeObserver

        observer = EdgeObserver(pb, T, n_ticks + 1, sensors.noise)
    u = np.zeros(4)
    slip_mm = np.zeros(2)
    max_slip_speed = 0.0
    z = np.concatenate([pb.x0, np.zeros(4)])
    ts, js, modes, xs, jumps = [], [], [], [], []
    sat = np.zeros(4)
    cause, message = TerminationCause.END_OF_TIME, "reached the end of t_span"
    t0 = time.perf_counter()
    j = 0
    for k in range(n_ticks + 1):
        t = min(k * T, sc.t_end_s)
        x = z[:N_STATE]
        n_before = len(ctl.jumps)
        mode_before = ctl.mode
        try:
            y = sensors.measure(t, x) if observer is None else observer.step(t, x, u)
            u = ctl.step(t, y)
        except ZenoError as exc:
            cause, message = TerminationCause.ZENO, str(exc)
            ts.append(t), js.append(j), modes.append(mode_before), xs.append(x.copy())
            break
        if samples is not None:
            samples.append(np.concatenate(([t, mode_index(ctl.mode)], y[list(MEASURED)], u)))
        for cj in ctl.jumps[n_before:]:
            ts.append(t), js.append(j), modes.append(cj.source), xs.append(x.copy())
            j += 1
            jumps.append(Jump(t, j, cj.edge, cj.source, cj.target, x.copy(), x.copy()))
        ts.append(t), js.append(j), modes.append(ctl.mode), xs.append(x.copy())
        if len(jumps) > sc.solver.max_jumps:
            cause, message = TerminationCause.MAX_JUMPS, f"more than {sc.solver.max_jumps} jumps"
            break
        if k == n_ticks:
            break
        h = min(T, sc.t_end_s - t)
        act.saturated(u, x, h, sat)
        z, slip = _rk4(act, t, z, u, h / sc.sampled.plant_substeps, sc.sampled.plant_substeps)
        if contact is not None:  # slip at the contacts, sampled each period
            speeds = np.array([math.hypot(slip[0], slip[1]), math.hypot(slip[2], slip[3])])
            slip_mm += speeds * h
            max_slip_speed = max(max_slip_speed, float(speeds.max()))
        if contact is not None and contact.failed:
            cause, message = TerminationCause.SOLVER_FAILURE, _balance_message(
                contact.worst_ratio, t)
            break
        if not np.all(np.isfinite(z)):
            cause, message = TerminationCause.NAN_STATE, f"non-finite state at t = {t + h:.6g} s"
            break
        if progress is not None and k % 200 == 0:
            progress(t)
    if progress is not None:
        progress(ts[-1])
    mode_arr = np.empty(len(modes), dtype=object)
    mode_arr[:] = modes
    sol = HybridSolution(t=np.array(ts), j=np.array(js, dtype=int), mode=mode_arr,
                         x=np.array(xs), state_labels=STATE_LABELS, jumps=jumps,
                         termination=cause, message=message)
    extras = loop_extras(pb, sat, ctl.singular_samples, slip_mm, max_slip_speed)
    if observer is not None:
        extras.update(observer.report(T))
    return sol, extras, time.perf_counter() - t0


def n_samples(sc) -> int:
    """Control periods of a run (its samples are 0 .. n, the last at t_end)."""
    return int(math.ceil(sc.t_end_s * sc.sampled.control_rate_hz - 1e-9))


def _balance_message(ratio: float, t: float) -> str:
    return (f"the force balance at the nips did not converge in the period from t = {t:.6g} s "
            f"(net force {ratio:.3g} of its scale, limit {BALANCE_FAIL_RATIO:g})")


def loop_extras(pb: Problem, sat, singular_samples: int, slip_mm, max_slip_speed: float
                ) -> dict:
    """The loop's own summary figures (rate, time saturated per actuator, slip)."""
    sc = pb.scenario
    extras = {
        "loop": "sampled",
        "control_rate_hz": sc.sampled.control_rate_hz,
        "saturated_s": {name: float(v) for name, v in zip(ACTUATORS, sat, strict=True)},
        "singular_samples": int(singular_samples),
        "sensor_noise": sc.sensors.sensor_noise,
        "plant": sc.contact.plant,
    }
    if sc.contact.plant == "compliant":
        extras["max_slip_mm"] = float(max(slip_mm[0], slip_mm[1]))  # the worse nip
        extras["slip_mm"] = {"nip1": float(slip_mm[0]), "nip2": float(slip_mm[1])}
        extras["max_slip_speed_mm_s"] = float(max_slip_speed)
    return extras


# --- the compiled loop -----------------------------------------------------------------
#: the names of the figures a compiled run's metrics hold (the kernel's, by name)
METRIC_NAMES = RowMetrics._fields + LoopFigures._fields + ("t_last",)

_KERNEL = None


def kernel():
    """The compiled loop, loaded on first use (compiles, or loads numba's cache)."""
    global _KERNEL
    if _KERNEL is None:
        try:
            from sheetsteer.engines import _sampled_kernel
        except ImportError as exc:  # pragma: no cover
            from sheetsteer.engines.fast import FastEngineUnavailable

            raise FastEngineUnavailable("the compiled sampled loop needs numba: "
                                        "pip install numba") from exc
        _KERNEL = _sampled_kernel.run
    return _KERNEL


def run_sampled_fast(pb: Problem, record: bool = True):
    """Run one sampled-data maneuver on the compiled loop.

    Returns ``(hybrid_solution_or_None, metrics dict, wall_time_s)``; with
    ``record=False`` only the metrics are kept (a sweep's run).  The metrics
    hold the loop's summary figures (``extras``, as :func:`simulate_sampled`
    gives them) and the row metrics a sweep keeps; with ``record``, also
    ``samples``, one row per control period (see the module doc).
    """
    sc = pb.scenario
    run = kernel()
    first_call = not getattr(run, "signatures", True)  # plain Python under NUMBA_DISABLE_JIT
    rate = sc.sampled.control_rate_hz
    n_ticks = n_samples(sc)
    so = sc.solver
    e = pb.edges
    n_rows = n_ticks + so.max_jumps + MAX_CHAIN + 4 if record else 1
    rows = row_buffers(n_rows, record)
    jb = jump_buffers(so.max_jumps + MAX_CHAIN + 2, resets=False)
    o_s = np.full((n_ticks + 1 if record else 1, N_SAMPLE), np.nan)
    rng = noise_generator(sc.sensors)  # the kernel draws noise_draws' numbers itself
    from sheetsteer.engines._sampled_kernel import work_size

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
    t0 = time.perf_counter()
    out = run(run_spec(pb), edges_of(e), loop, hw, rng, rows, jb, work, o_s, ob)
    wall = time.perf_counter() - t0
    x_end, mode_end = out.x_end, out.mode_end
    met = {**out.rows._asdict(), **out.own._asdict(), "t_last": out.t_end}
    if record:
        written = ~np.isnan(o_s[:, 0])
        n_s = int(np.count_nonzero(written))  # the rows are written in order: a view
        met["samples"] = o_s[:n_s] if written[:n_s].all() else o_s[written]
    status = out.rows.status.cause
    n_j = out.rows.n_jumps
    jt, je, jx = jb.t, jb.edge, jb.x_minus
    jumps = []
    for k in range(n_j):
        ed = int(je[k])
        jumps.append(Jump(float(jt[k]), k + 1, e.names[ed], MODES[e.source[ed]],
                          MODES[e.target[ed]], jx[k].copy(), jx[k].copy()))
    message = _fast_message(status, met, e.names, so.max_jumps)
    sol = None
    if record:
        n = min(int(met["n_rows"]), n_rows)
        table = np.empty(len(MODES), dtype=object)
        for i, mode in enumerate(MODES):  # one by one: a str enum must stay an enum
            table[i] = mode
        modes = table[rows.mode[:n]]  # one gather, not a Python loop over 20,000 rows
        # views of this run's own buffers (no copy: 1.5 MB a 10 s run at 2 kHz)
        sol = HybridSolution(t=rows.t[:n], j=rows.j[:n], mode=modes, x=rows.x[:n],
                             state_labels=STATE_LABELS, jumps=jumps, termination=status,
                             message=message)
    sat = [met["sat_steer1"], met["sat_steer2"], met["sat_wheel1"], met["sat_wheel2"]]
    v = sc.reference.process_speed_mm_s
    if v > 0:  # on the fly: the figures the summary gives, from the kernel's running metrics
        met["correction_distance_mm"] = (v * met["t_registered"] if met["t_registered"] >= 0
                                         else None)
        met["timing_error_mm"] = float(schedule_error(met["t_last"], x_end, pb.spec))
    met.update(engine=FAST_NAME, x_end=x_end, mode_end=MODES[mode_end], jumps=jumps,
               termination=status, message=message, includes_compile=first_call,
               extras=loop_extras(pb, sat, int(met["singular_samples"]),
                                  (met["slip_nip1"], met["slip_nip2"]), met["max_slip_speed"]))
    if observer is not None:
        observer.ran()
        met["extras"].update(observer.report(1.0 / rate))
    return sol, met, wall


def _fast_message(status, met, names, max_jumps) -> str:
    """The reference loop's message for each way a run ends."""
    if status is TerminationCause.END_OF_TIME:
        return "reached the end of t_span"
    if status is TerminationCause.MAX_JUMPS:
        return f"more than {max_jumps} jumps"
    if status is TerminationCause.ZENO:
        return (f"Zeno behaviour at t = {met['t_last']:.6g} s: more than {MAX_CHAIN} edges in "
                f"one sample, last {names[int(met['zeno_edge'])]!r}")
    if status is TerminationCause.SOLVER_FAILURE:
        return _balance_message(met["balance_ratio"], met["t_fail"])
    return f"non-finite state at t = {met['t_fail']:.6g} s"


def warmup() -> float:
    """Compile (or load from cache) the compiled loop; returns the seconds it took."""
    from sheetsteer.scenario import paper_scenario

    t0 = time.perf_counter()
    run_sampled_fast(Problem.from_scenario(paper_scenario(
        t_end_s=0.002, control_rate_hz=2000.0, plant="compliant")), record=True)
    return time.perf_counter() - t0
