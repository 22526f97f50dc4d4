"""The realistic loop's hardware: sampling, actuators and sensors, their parameters and models.

The parameter groups are part of every :class:`~sheetsteer.scenario.Scenario`;
:class:`Sensors` and :class:`Actuators` are the models the sampled engine
(:mod:`sheetsteer.engines.sampled`) runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.numeric import plant_rates_into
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

# --- the hardware as plain-float kernels ------------------------------------------------
# Both sampled loops call these: the Python one (engines/sampled.py, the oracle) runs them
# as Python, the compiled one (engines/_sampled_kernel.py) compiles the same source.  The
# parameters travel as packed vectors (pack_actuators, pack_sensors); per-run state (the
# delay line, the frozen sample) lives in arrays the caller owns.

#: indices into the packed actuator vector
A_ACCEL, A_STEER_RATE, A_STEER_MAX, A_SPEED, A_WHEEL_LAG, A_STEER_LAG = range(6)
N_ACT = 6
#: indices into the packed sensor vector
(P_NOISE, P_S_POS, P_S_PHI, P_S_WHEEL, P_S_STEER, P_Q_POS, P_Q_ANGLE, P_Q_SPEED, P_Q_STEER,
 P_DELAY, P_FREEZE_AT, P_FREEZE_FOR) = range(12)
N_SENS = 12
#: noise draws per sample: x, y, phi, wheel speed 1, 2, steering 1, 2
N_NOISE = 7


def pack_actuators(params: ActuatorParams) -> tuple[float, ...]:
    """The actuator tuple the kernels read (limits in rad, rad/s, rad/s^2; lags in s).

    A tuple, not an array: compiled code passes it by value, with no reference count.
    """
    out = [0.0] * N_ACT
    out[A_ACCEL] = params.wheel_accel_limit_rad_s2
    out[A_STEER_RATE] = math.radians(params.steer_rate_limit_deg_s)
    out[A_STEER_MAX] = math.radians(params.steer_limit_deg)
    out[A_SPEED] = params.wheel_speed_limit_rad_s
    out[A_WHEEL_LAG] = params.wheel_lag_s
    out[A_STEER_LAG] = params.steer_lag_s
    return tuple(float(v) for v in out)


def pack_sensors(params: SensorParams) -> tuple[float, ...]:
    """The sensor tuple the kernels read (noise scales and quanta in mm, rad, rad/s)."""
    p = params
    out = [0.0] * N_SENS
    out[P_NOISE] = 1.0 if p.sensor_noise else 0.0
    out[P_S_POS] = 1e-3 * p.sigma_pos_um
    out[P_S_PHI] = math.radians(1e-6 * p.sigma_phi_udeg)
    out[P_S_WHEEL] = p.sigma_wheel_rad_s
    out[P_S_STEER] = math.radians(1e-3 * p.sigma_steer_mdeg)
    out[P_Q_POS] = 1e-3 * p.pos_resolution_um
    out[P_Q_ANGLE] = 2.0 * math.pi / p.encoder_counts_per_rev
    out[P_Q_SPEED] = 2.0 * math.pi / (p.encoder_counts_per_rev * p.speed_window_s)
    out[P_Q_STEER] = math.radians(1e-3 * p.steer_resolution_mdeg)
    out[P_DELAY] = p.delay_samples
    out[P_FREEZE_AT] = p.freeze_at_s
    out[P_FREEZE_FOR] = p.freeze_for_s
    return tuple(float(v) for v in out)


def noise_generator(params: SensorParams) -> np.random.Generator:
    """The generator of a run's noise: ``default_rng(SeedSequence(sensor_seed))``."""
    return np.random.default_rng(np.random.SeedSequence(params.sensor_seed))


def noise_draws(params: SensorParams, n_samples: int) -> np.ndarray:
    """The standard-normal draws of a run, (n_samples, 7), from :func:`noise_generator`.

    Sample k reads row k (x, y, phi, the two wheel speeds, the two steering angles),
    the order the measurement model has always drawn them in; drawing them all at once
    gives the same numbers as drawing seven per sample, which is what the compiled
    loop does (numba's ``Generator.standard_normal`` is NumPy's algorithm; a test
    holds the two bit for bit).  Without noise: zeros, unread.
    """
    if not params.sensor_noise:
        return np.zeros((n_samples, N_NOISE))
    return noise_generator(params).standard_normal((n_samples, N_NOISE))


@jitable
def quantize(v, q):
    """v rounded to the nearest multiple of q (half to even); q = 0 or v not finite: v."""
    if q > 0 and math.isfinite(v):
        return q * round(v / q)
    return v


@jitable(refcount=False)
def measure_kernel(k, t, x, noise_k, sp, hist, frozen, fstate, out):
    """The measurement of sample k (time t) of the true state x, written into ``out``.

    Noise (``noise_k``: that sample's 7 draws), quantization (positions, encoder
    angles and speeds, steering), a delay of ``delay_samples`` (``hist``: a
    (delay + 1, 9) delay line) and the freeze fault (``frozen``: the held sample,
    ``fstate[0]``: 1 while it is held).
    """
    d = int(sp[P_DELAY])
    # slot: this sample's row of the delay line, src: the sample of d periods ago (the
    # first, early on); without a delay both are row 0 (no integer division: ~40 cycles)
    slot = k % (d + 1) if d > 0 else 0
    src = max(0, k - d) % (d + 1) if d > 0 else 0
    # hist indexed in place (no row views: each costs the compiled loop reference counts)
    for i in range(x.shape[0]):
        hist[slot, i] = x[i]
    if sp[P_NOISE] > 0.0:
        hist[slot, S.X] += sp[P_S_POS] * noise_k[0]
        hist[slot, S.Y] += sp[P_S_POS] * noise_k[1]
        hist[slot, S.PHI] += sp[P_S_PHI] * noise_k[2]
        hist[slot, S.THETA1_DOT] += sp[P_S_WHEEL] * noise_k[3]
        hist[slot, S.THETA2_DOT] += sp[P_S_WHEEL] * noise_k[4]
        hist[slot, S.PHI1] += sp[P_S_STEER] * noise_k[5]
        hist[slot, S.PHI2] += sp[P_S_STEER] * noise_k[6]
    hist[slot, S.X] = quantize(hist[slot, S.X], sp[P_Q_POS])
    hist[slot, S.Y] = quantize(hist[slot, S.Y], sp[P_Q_POS])
    hist[slot, S.THETA1] = quantize(hist[slot, S.THETA1], sp[P_Q_ANGLE])
    hist[slot, S.THETA2] = quantize(hist[slot, S.THETA2], sp[P_Q_ANGLE])
    hist[slot, S.THETA1_DOT] = quantize(hist[slot, S.THETA1_DOT], sp[P_Q_SPEED])
    hist[slot, S.THETA2_DOT] = quantize(hist[slot, S.THETA2_DOT], sp[P_Q_SPEED])
    hist[slot, S.PHI1] = quantize(hist[slot, S.PHI1], sp[P_Q_STEER])
    hist[slot, S.PHI2] = quantize(hist[slot, S.PHI2], sp[P_Q_STEER])
    fa, ff = sp[P_FREEZE_AT], sp[P_FREEZE_FOR]
    if ff > 0.0 and fa <= t < fa + ff:
        if fstate[0] == 0.0:
            for i in range(frozen.shape[0]):
                frozen[i] = hist[src, i]
            fstate[0] = 1.0
        for i in range(frozen.shape[0]):
            out[i] = frozen[i]
    else:
        fstate[0] = 0.0
        for i in range(hist.shape[1]):
            out[i] = hist[src, i]


@jitable(refcount=False)
def clamp_command(u, ap, out):
    """Acceleration and slew-rate limits on a command, written into ``out``."""
    a, sr = ap[A_ACCEL], ap[A_STEER_RATE]
    out[0] = min(max(u[0], -a), a)
    out[1] = min(max(u[1], -a), a)
    out[2] = min(max(u[2], -sr), sr)
    out[3] = min(max(u[3], -sr), sr)


@jitable(refcount=False)
def add_saturated(u_cmd, x, ap, h, sat):
    """sat[k] += h for each actuator (steer1, steer2, wheel1, wheel2) a limit holds back."""
    smax, srate = ap[A_STEER_MAX], ap[A_STEER_RATE]
    for k in range(2):
        iu, ix = 2 + k, S.PHI1 + k
        at_stop = abs(x[ix]) >= smax * (1 - 1e-9) and u_cmd[iu] * x[ix] > 0
        if abs(u_cmd[iu]) > srate or at_stop:
            sat[k] += h
    vmax, amax = ap[A_SPEED], ap[A_ACCEL]
    for k in range(2):
        iu, ix = k, S.THETA1_DOT + k
        at_max = abs(x[ix]) >= vmax * (1 - 1e-9) and u_cmd[iu] * x[ix] > 0
        if abs(u_cmd[iu]) > amax or at_max:
            sat[2 + k] += h


@jitable(refcount=False, inline=True)
def actuator_rates(z, u_cmd, ap, u, dua):
    """What the actuators deliver under a held command.

    ``z`` = (plant state, actual input); writes the input the plant receives
    (``u``: limited, lagged, zero against a stop) and the lag states' rates (``dua``).
    """
    clamp_command(u_cmd, ap, u)  # the wanted input
    lags = (ap[A_WHEEL_LAG], ap[A_WHEEL_LAG], ap[A_STEER_LAG], ap[A_STEER_LAG])
    for k in range(4):
        if lags[k] > 0:
            dua[k] = (u[k] - z[N_STATE + k]) / lags[k]
            u[k] = z[N_STATE + k]
        else:
            dua[k] = 0.0
    for k in range(2):
        ix = S.THETA1_DOT + k
        if abs(z[ix]) >= ap[A_SPEED] and u[k] * z[ix] > 0:
            u[k] = 0.0
    for k in range(2):
        ix = S.PHI1 + k
        if abs(z[ix]) >= ap[A_STEER_MAX] and u[2 + k] * z[ix] > 0:
            u[2 + k] = 0.0


#: length of a :func:`steering_trig` memory
N_TRIG = 6


@jitable(refcount=False)
def steering_trig(xs, memo):
    """(cos phi1, sin phi1, cos phi2, sin phi2) of the state ``xs``, through ``memo``.

    ``memo`` (N_TRIG,; NaN to begin with) keeps per wheel the last angle met with its
    cosine and sine, computed again only for a new angle.  RK4's two midpoint stages
    have the same steering angles, and so, mostly, do the stage that ends a control
    period and the one that starts the next: half the sines and cosines of a period.
    Bit for bit the values of math.cos and math.sin at the angle.
    """
    for k in range(2):
        o = 3 * k
        a = xs[S.PHI1 + k]
        if a != memo[o]:  # a new angle (always while the memory holds NaN)
            memo[o], memo[o + 1], memo[o + 2] = a, math.cos(a), math.sin(a)
    return memo[1], memo[2], memo[4], memo[5]


@jitable(refcount=False)
def rigid_twist(xs, r, b):
    """(x_dot, y_dot, phi_dot) of the rigid plant, eqs. (17)-(19) (the generated model)."""
    p1, p2 = xs[S.PHI1], xs[S.PHI2]
    return gen.sheet_twist_trig(xs[S.X], xs[S.Y], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                                math.cos(p1), math.sin(p1), math.cos(p2), math.sin(p2), r, b)


@jitable(refcount=False)
def rigid_twist_memo(xs, r, b, memo):
    """:func:`rigid_twist` with the sines and cosines through a :func:`steering_trig` memory."""
    c1, s1, c2, s2 = steering_trig(xs, memo)
    return gen.sheet_twist_trig(xs[S.X], xs[S.Y], xs[S.THETA1_DOT], xs[S.THETA2_DOT], c1, s1,
                                c2, s2, r, b)


@jitable(refcount=False)
def apply_stops(z, ap):
    """Hard stops: steering within its range, wheel speed within its limit (in place)."""
    smax, v = ap[A_STEER_MAX], ap[A_SPEED]
    for ix in (S.PHI1, S.PHI2):
        z[ix] = min(max(z[ix], -smax), smax)
    for ix in (S.THETA1_DOT, S.THETA2_DOT):
        z[ix] = min(max(z[ix], -v), v)


class Sensors:
    """The measurement model of :class:`SensorParams` (:func:`measure_kernel` per sample)."""

    def __init__(self, params, period_s: float, n_samples: int) -> None:
        self.p = params
        self.sp = pack_sensors(params)
        self.noise = noise_draws(params, n_samples)
        self.hist = np.zeros((params.delay_samples + 1, N_STATE))
        self.frozen = np.zeros(N_STATE)
        self.fstate = np.zeros(1)
        self.k = 0

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        """The measurement at sample time t of the true state x (the next sample)."""
        out = np.empty(N_STATE)
        measure_kernel(self.k, t, x, self.noise[self.k], self.sp, self.hist, self.frozen,
                       self.fstate, out)
        self.k += 1
        return out


class Actuators:
    """Limits and lags of :class:`ActuatorParams`, inside the plant flow."""

    def __init__(self, params, r: float, b: float, contact=None) -> None:
        self.p, self.r, self.b = params, r, b
        self.ap = pack_actuators(params)
        self.contact = contact  # CompliantContact, or None for the rigid plant

    def saturated(self, u_cmd: np.ndarray, x: np.ndarray, h: float, sat: np.ndarray) -> None:
        """Add h to the time saturated of each actuator a limit holds back under u_cmd."""
        add_saturated(u_cmd, x, self.ap, h, sat)

    def flow(self, t: float, z: np.ndarray, u_cmd: np.ndarray) -> np.ndarray:
        """d/dt of (plant state, actual input) under the held command."""
        u, dua = np.empty(4), np.empty(4)
        actuator_rates(z, u_cmd, self.ap, u, dua)
        x = z[:N_STATE]
        out = np.empty(N_STATE + 4)
        if self.contact is not None:
            tw, _ = self.contact.solve(t, x)
        else:
            tw = rigid_twist(x, self.r, self.b)
        plant_rates_into(x, u, tw, out)
        out[N_STATE:] = dua
        return out

    def stops(self, z: np.ndarray) -> None:
        """Hard stops: steering within its range, wheel speed within its limit."""
        apply_stops(z, self.ap)
