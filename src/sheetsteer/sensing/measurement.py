"""The sampled loop's measurement model: noise, quantization, delay and the freeze fault.

:class:`SensorParams` is part of every :class:`~sheetsteer.scenario.Scenario`;
:class:`Sensors` is the model the Python sampled loop runs, and
:func:`measure_kernel` the kernel both loops call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model.ranges import check_fields
from sheetsteer.model.state import N_STATE, S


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
        check_fields(self)


#: indices into the packed sensor vector
(P_NOISE, P_S_POS, P_S_PHI, P_S_WHEEL, P_S_STEER, P_Q_POS, P_Q_ANGLE, P_Q_SPEED, P_Q_STEER,
 P_DELAY, P_FREEZE_AT, P_FREEZE_FOR) = range(12)
N_SENS = 12
#: noise draws per sample: x, y, phi, wheel speed 1, 2, steering 1, 2
N_NOISE = 7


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


