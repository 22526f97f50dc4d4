"""Sampled-data simulation: the controller at a fixed rate, the plant continuous.

Each control period T = 1/control_rate_hz:

1. the sensors sample the plant (noise, quantization, delay, optional freeze);
2. the problem's :class:`sheetsteer.hybrid.Controller` updates its mode from the
   guards on that sample and returns a command (wheel accelerations, steering
   rates);
3. the actuators hold it (zero-order hold) through their limits and optional
   first-order lags while the rigid plant is integrated over the period (RK4,
   ``plant_substeps`` steps).

Saturation is applied inside the plant integration (rate and acceleration
clamps, and hard stops at the steering and wheel-speed limits) and reported as
the time each actuator spent saturated.  The control laws are static, so there
is no integrator to wind up; a saturated actuator only slows the tracking.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sheetsteer.hybrid import HybridSolution, Jump, TerminationCause, ZenoError
from sheetsteer.model.compliance import CompliantContact
from sheetsteer.model.hardware import ACTUATORS, Actuators, Sensors
from sheetsteer.model.state import N_STATE, STATE_LABELS
from sheetsteer.problem import Problem


def _rk4(act: Actuators, t: float, z: np.ndarray, u: np.ndarray, h: float,
         n: int) -> np.ndarray:
    for i in range(n):
        ti = t + i * h
        k1 = act.flow(ti, z, u)
        k2 = act.flow(ti + 0.5 * h, z + 0.5 * h * k1, u)
        k3 = act.flow(ti + 0.5 * h, z + 0.5 * h * k2, u)
        k4 = act.flow(ti + h, z + h * k3, u)
        z = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        act.stops(z)
    return z


def simulate_sampled(pb: Problem, progress=None) -> tuple[HybridSolution, dict, float]:
    """Simulate a problem with sampled-data control (``control_rate_hz`` > 0).

    Returns ``(solution, extras, wall_time_s)``; ``extras`` holds the loop's
    own summary figures (rate, time saturated per actuator, slip).
    """
    sc = pb.scenario
    rate = sc.sampled.control_rate_hz
    T = 1.0 / rate
    ctl = pb.controller()
    sensors = Sensors(sc.sensors, T)
    contact = None
    if sc.contact.plant == "compliant":
        contact = CompliantContact(sc.contact, sc.mechanism.r_mm, sc.mechanism.b_mm)
    act = Actuators(sc.actuators, sc.mechanism.r_mm, sc.mechanism.b_mm, contact)
    slip_mm = np.zeros(2)
    max_slip_speed = 0.0
    z = np.concatenate([pb.x0, np.zeros(4)])
    n_ticks = int(math.ceil(sc.t_end_s * rate - 1e-9))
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
            u = ctl.step(t, sensors.measure(t, x))
        except ZenoError as exc:
            cause, message = TerminationCause.ZENO, str(exc)
            ts.append(t), js.append(j), modes.append(mode_before), xs.append(x.copy())
            break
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
        sat += act.saturated(u, x) * h
        if contact is not None:  # slip at the contacts, sampled each period
            _, slip = contact.solve(t, x)
            speeds = np.array([np.hypot(slip[0], slip[1]), np.hypot(slip[2], slip[3])])
            slip_mm += speeds * h
            max_slip_speed = max(max_slip_speed, float(speeds.max()))
        z = _rk4(act, t, z, u, h / sc.sampled.plant_substeps, sc.sampled.plant_substeps)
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
    extras = {
        "control_rate_hz": rate,
        "saturated_s": {name: float(v) for name, v in zip(ACTUATORS, sat, strict=True)},
        "singular_samples": ctl.singular_samples,
        "sensor_noise": sc.sensors.sensor_noise,
        "plant": sc.contact.plant,
    }
    if contact is not None:
        extras["max_slip_mm"] = float(slip_mm.max())  # slip distance of the worse nip
        extras["slip_mm"] = {"nip1": float(slip_mm[0]), "nip2": float(slip_mm[1])}
        extras["max_slip_speed_mm_s"] = max_slip_speed
    return sol, extras, time.perf_counter() - t0
