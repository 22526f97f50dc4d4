"""The realistic loop's hardware: sampling, actuators and sensors, their parameters and models.

The parameter groups are part of every :class:`~sheetsteer.scenario.Scenario`;
:class:`Sensors` and :class:`Actuators` are the models the sampled engine
(:mod:`sheetsteer.engines.sampled`) runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.params import check_nonnegative as _check_nonneg
from sheetsteer.model.params import check_positive
from sheetsteer.model.state import N_STATE, S

#: slowest control rate accepted [Hz]: below it a sample period exceeds a tenth of the
#: fastest closed-loop time constant the default gains ask for (q1's 10 rad/s pair is fine,
#: but the 50/s constraint loop and the wheel servo are not)
MIN_RATE_HZ = 200.0


@dataclass(frozen=True)
class SampledParams:
    """Sampled-data control.

    Parameters
    ----------
    control_rate_hz : float
        Rate of the controller [Hz]; 0 runs the paper's continuous control.
        The CLI's ``--rate`` defaults to 2000 Hz: a 0.5 ms period is 1/20 of
        the 10 ms constraint-loop time constant and keeps the q3 wheel servo
        (2000/s, so k T = 1) a stable, deadbeat discrete loop; 2 kHz is also
        a common servo-board rate.  Must be >= 200 Hz and > wheel_servo/2.
    plant_substeps : int
        RK4 steps of the continuous plant per control period; 1 (at 2 kHz the
        fastest plant rate under a held command is ~100/s, h w ~ 0.05).
    """

    control_rate_hz: float = 0.0
    plant_substeps: int = 1

    def __post_init__(self) -> None:
        _check_nonneg("control_rate_hz", self.control_rate_hz)
        if 0 < self.control_rate_hz < MIN_RATE_HZ:
            raise ValueError(f"control_rate_hz = {self.control_rate_hz:g} cannot resolve the "
                             f"closed-loop dynamics: use >= {MIN_RATE_HZ:g} Hz (or 0 for "
                             "continuous control)")
        if not isinstance(self.plant_substeps, int) or self.plant_substeps < 1:
            raise ValueError(f"plant_substeps must be an integer >= 1, got "
                             f"{self.plant_substeps!r}")


@dataclass(frozen=True)
class ActuatorParams:
    """Limits and dynamics of the wheel motors and steering servos (sampled loop only).

    Parameters
    ----------
    steer_limit_deg : float
        Mechanical steering range +- [deg]; 30 deg, the core issue's budget.
    steer_rate_limit_deg_s : float
        Steering-servo slew rate [deg/s]; 600 deg/s, a fast RC-class servo.
        The ideal run peaks near 1200 deg/s when q1 re-steers after a
        reversal, so the default does saturate there, briefly.
    wheel_speed_limit_rad_s : float
        Wheel speed [rad/s]; 100 rad/s = 1 m/s of surface speed at r = 10 mm.
    wheel_accel_limit_rad_s2 : float
        Wheel acceleration [rad/s^2]; 4000 rad/s^2 (40 m/s^2 at the surface):
        the start-from-rest spin-up asks for about 3500.
    wheel_lag_s, steer_lag_s : float
        First-order lag [s] between commanded and actual wheel acceleration
        and steering rate; 0 = none (the optional motor/servo model).
    """

    steer_limit_deg: float = 30.0
    steer_rate_limit_deg_s: float = 600.0
    wheel_speed_limit_rad_s: float = 100.0
    wheel_accel_limit_rad_s2: float = 4000.0
    wheel_lag_s: float = 0.0
    steer_lag_s: float = 0.0

    def __post_init__(self) -> None:
        check_positive("steer_limit_deg", self.steer_limit_deg)
        if self.steer_limit_deg >= 90.0:
            raise ValueError(f"steer_limit_deg must be < 90, got {self.steer_limit_deg!r}")
        check_positive("steer_rate_limit_deg_s", self.steer_rate_limit_deg_s)
        check_positive("wheel_speed_limit_rad_s", self.wheel_speed_limit_rad_s)
        check_positive("wheel_accel_limit_rad_s2", self.wheel_accel_limit_rad_s2)
        _check_nonneg("wheel_lag_s", self.wheel_lag_s)
        _check_nonneg("steer_lag_s", self.steer_lag_s)

    @property
    def steer_limit_rad(self) -> float:
        return math.radians(self.steer_limit_deg)


@dataclass(frozen=True)
class SensorParams:
    """Measurement model (sampled loop only); all of it seeded by ``sensor_seed``.

    Parameters
    ----------
    sensor_noise : bool
        Add the Gaussian noise below; off by default (``--noise`` turns it on).
    sigma_pos_um : float
        Noise on x and y [um]; 1 um, an edge or CIS sensor.
    sigma_phi_udeg : float
        Noise on the skew [micro-degree]; 500 (0.0005 deg).
    sigma_wheel_rad_s : float
        Noise on each wheel-speed estimate [rad/s]; 0.005.
    sigma_steer_mdeg : float
        Noise on each steering angle [milli-degree]; 5.
    pos_resolution_um : float
        Quantization of x, y [um]; 0.5.
    encoder_counts_per_rev : int
        Wheel encoder resolution; 65536 (16 bit).  Wheel speed is the
        difference of quantized angles over ``speed_window_s``.
    speed_window_s : float
        Window of the wheel-speed estimate [s]; 5 ms (0.019 rad/s steps).
    steer_resolution_mdeg : float
        Quantization of the steering angles [milli-degree]; 1.
    delay_samples : int
        Measurement delay [control periods]; 0.
    sensor_seed : int
        Seed of the noise.
    freeze_at_s, freeze_for_s : float
        Fault injection: every measurement holds its value from freeze_at_s for
        freeze_for_s [s]; freeze_for_s = 0 (default) disables it.
    """

    sensor_noise: bool = False
    sigma_pos_um: float = 1.0
    sigma_phi_udeg: float = 500.0
    sigma_wheel_rad_s: float = 0.005
    sigma_steer_mdeg: float = 5.0
    pos_resolution_um: float = 0.5
    encoder_counts_per_rev: int = 65536
    speed_window_s: float = 0.005
    steer_resolution_mdeg: float = 1.0
    delay_samples: int = 0
    sensor_seed: int = 0
    freeze_at_s: float = 0.0
    freeze_for_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.sensor_noise, bool):
            raise ValueError(f"sensor_noise must be true or false, got {self.sensor_noise!r}")
        for name in ("sigma_pos_um", "sigma_phi_udeg", "sigma_wheel_rad_s", "sigma_steer_mdeg",
                     "pos_resolution_um", "steer_resolution_mdeg", "freeze_at_s",
                     "freeze_for_s"):
            _check_nonneg(name, getattr(self, name))
        check_positive("speed_window_s", self.speed_window_s)
        for name in ("encoder_counts_per_rev", "delay_samples", "sensor_seed"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        if self.encoder_counts_per_rev < 1:
            raise ValueError("encoder_counts_per_rev must be >= 1")


ACTUATORS = ("steer1", "steer2", "wheel1", "wheel2")


class Sensors:
    """The measurement model of :class:`SensorParams`."""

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
    """Limits and lags of :class:`ActuatorParams`, inside the plant flow."""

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
