"""The Python sampled-data loop (engine ``"sampled-reference"``, the oracle).

Sampled-data simulation: the controller at a fixed rate, the plant continuous.

Each control period T = 1/control_rate_hz:

0. the sheet begins from the controller's own view of its start: what it reads (the
   measurement, with its noise and quantization, or under ``sensing = "edges"`` the
   observer's estimate) builds the sheet's reference
   (:func:`sheetsteer.nips.begin.begin_sheet`, the kernel the C library's begin runs),
   not the scenario's true start, and with ``reference = "onboard"`` its plan
   (:func:`sheetsteer.nips.begin.plan_at_begin`); at the first sample, or under
   ``"edges"`` on the fly once the acquisition has handed over (the board's wait before:
   :mod:`sheetsteer.nips.begin`);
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

Two implementations of that loop run on the same kernels (the hardware of
:mod:`sheetsteer.model.actuators` and :mod:`sheetsteer.sensing.measurement`, the plants,
the force balance of :mod:`sheetsteer.model.compliance`, the guards and laws of the
automaton): this one, in Python, which runs the
:class:`~sheetsteer.hybrid.Controller` object itself, and the compiled loop of
:mod:`sheetsteer.engines.compiled_loop`.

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

from sheetsteer.control.references import RP_SPEED
from sheetsteer.engines.contract import EngineRun
from sheetsteer.engines.kernel_io import plan_summary, sheet_params
from sheetsteer.hybrid import HybridSolution, Jump, TerminationCause, ZenoError
from sheetsteer.model.actuators import ACTUATORS, Actuators
from sheetsteer.model.compliance import BALANCE_FAIL_RATIO, CompliantContact
from sheetsteer.model.state import MEASURED, N_STATE, STATE_LABELS, S
from sheetsteer.nips.automaton import P
from sheetsteer.nips.begin import awaits_hand_over, begin_sheet
from sheetsteer.nips.board import (
    BP_SHEET_LENGTH,
    BP_SHEET_WIDTH,
    N_POSE,
    board_defaults,
    pose_plausible,
    safe_wheel_speed,
    wait_command,
)
from sheetsteer.nips.compiled import mode_index
from sheetsteer.problem import Problem
from sheetsteer.sensing.measurement import Sensors

#: columns of a samples row: t, mode index, the measured values, the four commands
N_SAMPLE = 2 + len(MEASURED) + 4

#: the engine's name, as the summary and every sweep row give it
NAME = "sampled-reference"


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


def run(pb: Problem, *, record: bool = True, progress=None) -> EngineRun:
    """Simulate a problem with sampled-data control (``control_rate_hz`` > 0): the engine
    contract (:mod:`sheetsteer.engines.contract`).

    The run always records its rows (``record`` is accepted for the contract); ``extras``
    holds the loop's own summary figures (rate, time saturated per actuator, slip),
    ``samples`` one row per control period (see the module doc).
    """
    samples: list = []
    sc = pb.scenario
    rate = sc.sampled.control_rate_hz
    T = 1.0 / rate
    ctl = pb.controller()
    n_ticks = n_samples(sc)
    # the run's own: the sheet's reference is written at its begin (its on-board plan made
    # there from the controller's view, by the compiled loop's own planning call)
    ctl.p, plan = sheet_params(pb)
    begin_plan = None
    if pb.onboard is not None:
        from sheetsteer.engines._compiled_loop_kernel import begin_plan
    rp = np.array(sc.reference.packed())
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
    # before the sheet begins (under edge sensing: until the acquisition hands over) the
    # controller waits as the C library's step does: the safe command on the screened view
    bp = board_defaults(sc)
    held, t_good = np.zeros(len(MEASURED)), np.zeros(len(MEASURED))
    held[N_POSE] = held[N_POSE + 1] = safe_wheel_speed(rp[RP_SPEED], sc.mechanism.r_mm)
    begun, t_begin, t_last = False, 0.0, 0.0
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
            # the sheet begins from the controller's view of its start, on its own time
            # (under edge sensing once the acquisition has fixed the pose: nips.begin)
            if (not begun and (observer is None
                               or not awaits_hand_over(observer.run.arrays.acq, rp[RP_SPEED]))
                    and pose_plausible(y[S.X], y[S.Y], y[S.PHI], ctl.p[P.B],
                                       bp[BP_SHEET_LENGTH], bp[BP_SHEET_WIDTH]) > 0.5):
                if begin_plan is not None:  # reference "onboard": the sheet's plan
                    begin_plan(ctl.p, rp, y[S.X], y[S.Y], y[S.PHI], t, plan)
                begin_sheet(ctl.p, rp, y[S.X], y[S.Y], y[S.PHI], t)
                begun, t_begin = True, t
            if begun:
                u = ctl.step(t - t_begin, y)
            else:
                u = np.array(wait_command(t, t - t_last, y[list(MEASURED)], u, ctl.p, bp, held,
                                          t_good)[:4])
            t_last = t
        except ZenoError as exc:
            cause, message = TerminationCause.ZENO, str(exc)
            ts.append(t), js.append(j), modes.append(mode_before), xs.append(x.copy())
            break
        if record:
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
            cause, message = TerminationCause.SOLVER_FAILURE, balance_message(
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
    wall = time.perf_counter() - t0
    extras = loop_extras(pb, sat, ctl.singular_samples, slip_mm, max_slip_speed)
    extras.update(plan_summary(pb, plan, observer is not None))
    estimates = None
    if observer is not None:
        extras.update(observer.report(T))
        estimates = extras.pop("estimates")
    return EngineRun.of_solution(NAME, sol, wall, extras=extras, estimates=estimates,
                                 samples=np.array(samples).reshape(-1, N_SAMPLE) if record
                                 else None)


def n_samples(sc) -> int:
    """Control periods of a run (its samples are 0 .. n, the last at t_end)."""
    return int(math.ceil(sc.t_end_s * sc.sampled.control_rate_hz - 1e-9))


def balance_message(ratio: float, t: float) -> str:
    """Why a compliant run stopped: its force balance did not converge (both loops)."""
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


__all__ = ["NAME", "N_SAMPLE", "balance_message", "loop_extras", "n_samples", "run"]
