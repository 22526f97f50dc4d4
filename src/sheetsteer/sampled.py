"""Sampled-data simulation: the controller at a fixed rate, the plant continuous.

Each control period T = 1/control_rate_hz:

1. the sensors sample the plant (noise, quantization, delay, optional freeze);
2. :class:`sheetsteer.control.controller.Controller` updates its mode from the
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

from sheetsteer.control.controller import Controller, ZenoError
from sheetsteer.hybrid import HybridSolution, Jump, TerminationCause
from sheetsteer.model.compliance import CompliantContact
from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.state import N_STATE, STATE_LABELS, S
from sheetsteer.result import SheetResult

ACTUATORS = ("steer1", "steer2", "wheel1", "wheel2")


class Sensors:
    """The measurement model of :class:`sheetsteer.hardware.SensorParams`."""

    def __init__(self, params, period_s: float) -> None:
        self.p = params
        self.rng = np.random.default_rng(np.random.SeedSequence(params.sensor_seed))
        self.queue: list[np.ndarray] = []
        self.frozen: np.ndarray | None = None
        self.speed_q = 2.0 * math.pi / (params.encoder_counts_per_rev * params.speed_window_s)
        self.angle_q = 2.0 * math.pi / params.encoder_counts_per_rev

    @staticmethod
    def _quantize(v: float, q: float) -> float:
        return q * round(v / q) if q > 0 else v

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        """The measurement at sample time t of the true state x."""
        p = self.p
        y = np.array(x, dtype=float)
        if p.sensor_noise:
            n = self.rng.standard_normal(7)
            y[S.X] += 1e-3 * p.sigma_pos_um * n[0]
            y[S.Y] += 1e-3 * p.sigma_pos_um * n[1]
            y[S.PHI] += math.radians(1e-6 * p.sigma_phi_udeg) * n[2]
            y[S.THETA1_DOT] += p.sigma_wheel_rad_s * n[3]
            y[S.THETA2_DOT] += p.sigma_wheel_rad_s * n[4]
            y[S.PHI1] += math.radians(1e-3 * p.sigma_steer_mdeg) * n[5]
            y[S.PHI2] += math.radians(1e-3 * p.sigma_steer_mdeg) * n[6]
        qpos, qst = 1e-3 * p.pos_resolution_um, math.radians(1e-3 * p.steer_resolution_mdeg)
        for k in (S.X, S.Y):
            y[k] = self._quantize(y[k], qpos)
        for k in (S.THETA1, S.THETA2):
            y[k] = self._quantize(y[k], self.angle_q)
        for k in (S.THETA1_DOT, S.THETA2_DOT):
            y[k] = self._quantize(y[k], self.speed_q)
        for k in (S.PHI1, S.PHI2):
            y[k] = self._quantize(y[k], qst)
        self.queue.append(y)
        out = self.queue[max(0, len(self.queue) - 1 - p.delay_samples)]
        if len(self.queue) > p.delay_samples + 1:
            self.queue.pop(0)
        if p.freeze_for_s > 0 and p.freeze_at_s <= t < p.freeze_at_s + p.freeze_for_s:
            if self.frozen is None:
                self.frozen = out.copy()
            return self.frozen.copy()
        self.frozen = None
        return out


class Actuators:
    """Limits and lags of :class:`sheetsteer.hardware.ActuatorParams`, inside the plant flow."""

    def __init__(self, params, r: float, b: float, contact=None) -> None:
        self.p, self.r, self.b = params, r, b
        self.contact = contact  # CompliantContact, or None for the rigid plant
        self.steer_max = math.radians(params.steer_limit_deg)
        self.steer_rate = math.radians(params.steer_rate_limit_deg_s)

    def clamp_command(self, u: np.ndarray) -> np.ndarray:
        """Acceleration and slew-rate limits on a command."""
        a, sr = self.p.wheel_accel_limit_rad_s2, self.steer_rate
        return np.array([min(max(u[0], -a), a), min(max(u[1], -a), a),
                         min(max(u[2], -sr), sr), min(max(u[3], -sr), sr)])

    def saturated(self, u_cmd: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Per actuator (steer1, steer2, wheel1, wheel2): is a limit active for this command?"""
        p, out = self.p, np.zeros(4, bool)
        for k, (iu, ix) in enumerate(((2, S.PHI1), (3, S.PHI2))):
            at_stop = abs(x[ix]) >= self.steer_max * (1 - 1e-9) and u_cmd[iu] * x[ix] > 0
            out[k] = abs(u_cmd[iu]) > self.steer_rate or at_stop
        for k, (iu, ix) in enumerate(((0, S.THETA1_DOT), (1, S.THETA2_DOT))):
            at_max = (abs(x[ix]) >= p.wheel_speed_limit_rad_s * (1 - 1e-9)
                      and u_cmd[iu] * x[ix] > 0)
            out[2 + k] = abs(u_cmd[iu]) > p.wheel_accel_limit_rad_s2 or at_max
        return out

    def flow(self, t: float, z: np.ndarray, u_cmd: np.ndarray) -> np.ndarray:
        """d/dt of (plant state, actual input) under the held command."""
        x, ua = z[:N_STATE], z[N_STATE:]
        want = self.clamp_command(u_cmd)
        lags = (self.p.wheel_lag_s, self.p.wheel_lag_s, self.p.steer_lag_s, self.p.steer_lag_s)
        dua = np.zeros(4)
        u = np.empty(4)
        for k in range(4):
            if lags[k] > 0:
                dua[k] = (want[k] - ua[k]) / lags[k]
                u[k] = ua[k]
            else:
                u[k] = want[k]
        for k, ix in ((0, S.THETA1_DOT), (1, S.THETA2_DOT)):
            if abs(x[ix]) >= self.p.wheel_speed_limit_rad_s and u[k] * x[ix] > 0:
                u[k] = 0.0
        for k, ix in ((2, S.PHI1), (3, S.PHI2)):
            if abs(x[ix]) >= self.steer_max and u[k] * x[ix] > 0:
                u[k] = 0.0
        if self.contact is not None:
            return np.concatenate([self.contact.flow(t, x, u), dua])
        return np.concatenate([plant_flow_kernel(x, u, self.r, self.b), dua])

    def stops(self, z: np.ndarray) -> None:
        """Hard stops: steering within its range, wheel speed within its limit."""
        for ix in (S.PHI1, S.PHI2):
            z[ix] = min(max(z[ix], -self.steer_max), self.steer_max)
        v = self.p.wheel_speed_limit_rad_s
        for ix in (S.THETA1_DOT, S.THETA2_DOT):
            z[ix] = min(max(z[ix], -v), v)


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


def simulate_sampled(sc, progress=None) -> SheetResult:
    """Simulate a scenario with sampled-data control (``sc.sampled.control_rate_hz`` > 0)."""
    from sheetsteer.simulate import initial_state

    rate = sc.sampled.control_rate_hz
    T = 1.0 / rate
    ctl = Controller.for_scenario(sc)
    sensors = Sensors(sc.sensors, T)
    contact = None
    if sc.contact.plant == "compliant":
        contact = CompliantContact(sc.contact, sc.mechanism.r_mm, sc.mechanism.b_mm)
    act = Actuators(sc.actuators, sc.mechanism.r_mm, sc.mechanism.b_mm, contact)
    slip_mm = np.zeros(2)
    max_slip_speed = 0.0
    z = np.concatenate([initial_state(sc), np.zeros(4)])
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
    return SheetResult(scenario=sc, hybrid=sol, wall_time_s=time.perf_counter() - t0,
                       engine="sampled", extras=extras)
