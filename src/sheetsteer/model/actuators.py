"""The realistic loop's actuators and sampling: their parameters and plain-float kernels.

The parameter groups are part of every :class:`~sheetsteer.scenario.Scenario`;
:class:`Actuators` is the model the sampled engine (:mod:`sheetsteer.engines.python_loop`)
runs.  The measurement model (sensors, noise, quantization) is
:mod:`sheetsteer.sensing.measurement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.numeric import plant_rates_into
from sheetsteer.model.ranges import check_fields
from sheetsteer.model.state import N_STATE, S

#: the control rate of a sampled run where none is given [Hz]: ``simulate --rate`` without
#: a value, an export that is sampled, the C observer of a scenario without one (the reasons
#: are SampledParams's: 1/20 of the constraint loop's time constant, a deadbeat q3 servo)
DEFAULT_RATE_HZ = 2000.0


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
        a common servo-board rate.  Must be >= 200 Hz (``MIN_RATE_HZ`` of
        :mod:`sheetsteer.model.ranges`) and > wheel_servo/2.
    plant_substeps : int
        RK4 steps of the continuous plant per control period; 1 (at 2 kHz the
        fastest plant rate under a held command is ~100/s, h w ~ 0.05).
    """

    control_rate_hz: float = 0.0
    plant_substeps: int = 1

    def __post_init__(self) -> None:
        check_fields(self)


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
        check_fields(self)

    @property
    def steer_limit_rad(self) -> float:
        return math.radians(self.steer_limit_deg)


ACTUATORS = ("steer1", "steer2", "wheel1", "wheel2")

# --- the hardware as plain-float kernels ------------------------------------------------
# Both sampled loops call these: the Python one (engines/python_loop.py, the oracle) runs them
# as Python, the compiled one (engines/_compiled_loop_kernel.py) compiles the same source.  The
# parameters travel as packed vectors (pack_actuators, pack_sensors); per-run state (the
# delay line, the frozen sample) lives in arrays the caller owns.

#: indices into the packed actuator vector
A_ACCEL, A_STEER_RATE, A_STEER_MAX, A_SPEED, A_WHEEL_LAG, A_STEER_LAG = range(6)
N_ACT = 6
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
