"""Reference trajectories (paper §4), with the lateral correction scheduled
from the longitudinal reference.

Longitudinal: x oscillates about the target, x_ref(t) = x_T + A sin(w t + psi0),
so that the sheet keeps moving while y and phi are corrected (the paper's
sinusoid).  A and psi0 are chosen so that x_ref(0) = x0 and the sheet starts
moving towards the target with at least half the peak speed.

Lateral and skew: the paper sets their references to zero, so that a PD loop
asks for lateral velocity whatever the longitudinal speed; near a reversal
that demands a wheel velocity vector with a lateral component and a vanishing
longitudinal one, and the linearizing law then swings the steering towards
90 degrees and beyond (the 180-degree branch).  Here y_ref and phi_ref are
functions of the *distance travelled* by the longitudinal reference,
S(t) = int_0^t |x_ref_dot| dt:

    y_ref = y_T + (y0 - y_T) sigma(S / S_f),   phi_ref likewise,

with sigma a quintic smooth step from 1 to 0.  The reference lateral velocity
is then proportional to |x_ref_dot|, so the reference steering angle is
bounded by design, tan(steer_ref) <= (15/8)|y0 - y_T|/S_f, and the reference
wheel speeds pass through zero together with the longitudinal ones.  S_f is
chosen so that this bound is ``max_ref_steer_deg`` (and the differential wheel
speed for the skew a set fraction of the mean).  After S_f both references
hold the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sheetsteer.jit import jitable
from sheetsteer.model.params import check_finite
from sheetsteer.model.ranges import check_fields

_SIGMA_SLOPE = 15.0 / 8.0  # max |d sigma / ds| of the quintic smooth step
#: the reference kinds (``ReferenceParams.reference``)
REFERENCES = ("paper", "optimal", "onboard")


@dataclass(frozen=True)
class ReferenceParams:
    """Shape of the reference trajectory.

    Parameters
    ----------
    amplitude_mm : float
        Least amplitude A of the longitudinal sinusoid [mm]; raised when the
        initial error needs more (A >= |x0 - x_T| / sin(max_start_phase)).
        10 mm: the paper's Fig. 6 oscillation is of this order, and it leaves
        the sheet within a printer's registration zone.
    period_s : float
        Period of the sinusoid [s].  1.6 s: peak speed 39 mm/s at 10 mm,
        slow enough for 10 mm/s wheel-speed thresholds to span short q2 visits.
    max_start_phase_deg : float
        Largest |psi0| [deg]; 60 deg keeps the starting reference speed at
        least half the peak, so q3 hands over to q1 within a millisecond.
    max_ref_steer_deg : float
        Steering angle [deg] the lateral reference may ask for at its steepest.
        15 deg, half of the 30 deg mechanical budget, leaving the other half
        to the feedback.
    max_skew_speed_ratio : float
        Largest ratio of the differential wheel speed that the skew reference
        asks for to the mean wheel speed [-]; 0.3 keeps both wheels turning
        the same way.
    min_travel_mm : float
        Least longitudinal travel S_f [mm] over which any correction is
        spread, so that a tiny error is not corrected at full steering; 10 mm.
    process_speed_mm_s : float
        0 (default): the paper's maneuver from rest to rest.  > 0: on-the-fly
        registration: the sheet arrives at this speed [mm/s] and keeps it,
        x_ref = x_T + v t (its timing schedule) while the lateral, skew and
        timing errors are removed over the travel S_f; no reversal, no stop.
    max_timing_speed_ratio : float
        On the fly: largest change of the sheet's speed, as a fraction of the
        process speed, that the timing correction may ask for; 0.2.
    reference : {"paper", "optimal", "onboard"}
        What the automaton tracks.  "paper" (default): the sinusoid and the
        scheduled lateral correction above.  "optimal": the time-optimal (on
        the fly, minimum-travel) plan of :func:`sheetsteer.plan` under the
        scenario's actuator limits, planned once per run and tracked by every
        mode (see :mod:`sheetsteer.planning.tracking`); the parameters above
        then do not act, except ``process_speed_mm_s``.  "onboard": the plan the
        controller board makes itself from the start pose, interpolated from a
        plan library solved offline (:mod:`sheetsteer.planning.onboard`); the
        paper's reference where it has none (outside the library's box), which
        the summary's ``onboard_status`` says.
    plan_skew_limit_deg : float
        "optimal": bound on the sheet's skew |phi| along the plan [deg]; 4 deg
        (the issue's), raised to |phi0| or |phi_T| when the start or target
        lies beyond it.
    plan_limit_fraction : float
        "optimal": the tracked plan is planned under this fraction of every
        actuator limit (wheel speed and acceleration, steering angle and
        rate), so that the feedback on top of it has the rest: a plan at the
        limits leaves none, and in the sampled loop every correction then
        saturates and the sheet falls behind for good (the paper case on the
        2 kHz loop at 1: never converges).  0.85: the paper case's plan is
        12 % longer than the optimum (which ``optimality`` is measured
        against, planned under the full limits).  1 tracks the optimum itself
        (fine on the continuous engines, which apply no limits).
    """

    amplitude_mm: float = 10.0
    period_s: float = 1.6
    max_start_phase_deg: float = 60.0
    max_ref_steer_deg: float = 15.0
    max_skew_speed_ratio: float = 0.3
    min_travel_mm: float = 10.0
    process_speed_mm_s: float = 0.0
    max_timing_speed_ratio: float = 0.2
    reference: str = "paper"
    plan_skew_limit_deg: float = 4.0
    plan_limit_fraction: float = 0.85

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {' or '.join(map(repr, REFERENCES))}, "
                             f"got {self.reference!r}")
        check_fields(self)

    def packed(self) -> tuple[float, ...]:
        """What :func:`reference_fields` reads, in ``RP_*`` order (angles in rad)."""
        out = [0.0] * N_REFERENCE_PARAMS
        out[RP_AMPLITUDE] = self.amplitude_mm
        out[RP_PERIOD] = self.period_s
        out[RP_MAX_START_PHASE] = math.radians(self.max_start_phase_deg)
        out[RP_MAX_REF_STEER] = math.radians(self.max_ref_steer_deg)
        out[RP_MAX_SKEW_RATIO] = self.max_skew_speed_ratio
        out[RP_MIN_TRAVEL] = self.min_travel_mm
        out[RP_SPEED] = self.process_speed_mm_s
        out[RP_MAX_TIMING_RATIO] = self.max_timing_speed_ratio
        return tuple(float(v) for v in out)


@jitable
def _abs_cos_integral(u: float) -> float:
    """Antiderivative of |cos u| that is 0 at u = 0 (continuous, increasing)."""
    k = math.floor((u + math.pi / 2.0) / math.pi)
    sign = 1.0 - 2.0 * (k % 2.0)  # (-1)^k, exactly, without a power
    return 2.0 * k + sign * math.sin(u)


@jitable
def _smooth_step_down(s: float) -> tuple[float, float, float]:
    """sigma(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5) on [0, 1]; its 1st and 2nd derivatives."""
    if s <= 0.0:
        return 1.0, 0.0, 0.0
    if s >= 1.0:
        return 0.0, 0.0, 0.0
    s2 = s * s
    val = 1.0 - s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    d1 = -30.0 * s2 * (1.0 - s) * (1.0 - s)
    d2 = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return val, d1, d2


@jitable
def travel_at(t: float, amplitude: float, omega: float, phase: float) -> float:
    """S(t) = int_0^t |x_ref_dot| [mm] for x_ref = x_T + A sin(w t + psi0)."""
    return amplitude * (_abs_cos_integral(omega * t + phase) - _abs_cos_integral(phase))


@jitable
def reference_at(t: float, x_target: float, y_target: float, phi_target: float, dy: float,
                 dphi: float, amplitude: float, omega: float, phase: float, travel: float,
                 speed: float, dx: float):
    """(x, x', x'', y, y', y'', phi, phi', phi'') of the reference at time t (plain floats).

    ``speed`` > 0 selects on-the-fly registration: x_ref = x_T + v t + dx sigma,
    the travel S = v t, and ``dx`` is the timing error removed over S_f.
    """
    if speed > 0.0:
        if travel <= 0.0:
            return (x_target + speed * t, speed, 0.0, y_target, 0.0, 0.0, phi_target, 0.0,
                    0.0)
        sg, sg1, sg2 = _smooth_step_down(speed * t / travel)
        k1 = speed / travel
        return (x_target + speed * t + dx * sg, speed + dx * sg1 * k1, dx * sg2 * k1 * k1,
                y_target + dy * sg, dy * sg1 * k1, dy * sg2 * k1 * k1,
                phi_target + dphi * sg, dphi * sg1 * k1, dphi * sg2 * k1 * k1)
    u = omega * t + phase
    c, s = math.cos(u), math.sin(u)
    xr = x_target + amplitude * s
    xr_d = amplitude * omega * c
    xr_dd = -amplitude * omega * omega * s
    if travel <= 0.0:
        return xr, xr_d, xr_dd, y_target, 0.0, 0.0, phi_target, 0.0, 0.0
    sd = abs(xr_d)  # S'
    sdd = math.copysign(1.0, c) * xr_dd  # S''
    sig, sig1, sig2 = _smooth_step_down(travel_at(t, amplitude, omega, phase) / travel)
    p1 = sig1 * sd / travel
    p2 = sig2 * (sd / travel) ** 2 + sig1 * sdd / travel
    return (xr, xr_d, xr_dd,
            y_target + dy * sig, dy * p1, dy * p2,
            phi_target + dphi * sig, dphi * p1, dphi * p2)


@jitable
def _abs_cos_integral_inverse(f: float) -> float:
    """The u with :func:`_abs_cos_integral` (u) = f (its inverse; both increasing).

    On the k-th half period, u = k pi + v with |v| <= pi/2, the antiderivative is
    2k + sin v, so k = ceil((f - 1) / 2) and v = asin(f - 2k).
    """
    k = math.ceil(0.5 * (f - 1.0))
    return k * math.pi + math.asin(max(-1.0, min(1.0, f - 2.0 * k)))


@jitable
def rest_time_at_travel(amplitude: float, omega: float, phase: float, s_target: float) -> float:
    """The first t >= 0 with S(t) >= s_target [s] on the rest-to-rest reference (0 for s <= 0).

    Closed form, by :func:`_abs_cos_integral_inverse`; the few steps after it only take
    the last rounding of the inverse back to the side where S(t) >= s_target holds.
    """
    if s_target <= 0.0:
        return 0.0
    f = _abs_cos_integral(phase) + s_target / amplitude
    t = (_abs_cos_integral_inverse(f) - phase) / omega
    for _ in range(8):  # no break: the C translation's subset has none
        if travel_at(t, amplitude, omega, phase) < s_target:
            t = t + 4.0e-16 * max(t, 1.0)
    return t


#: the fields of a :class:`ReferenceParams` the reference is built from, packed in this
#: order by :meth:`ReferenceParams.packed` (angles in rad)
(RP_AMPLITUDE, RP_PERIOD, RP_MAX_START_PHASE, RP_MAX_REF_STEER, RP_MAX_SKEW_RATIO,
 RP_MIN_TRAVEL, RP_SPEED, RP_MAX_TIMING_RATIO) = range(8)
N_REFERENCE_PARAMS = 8


@jitable
def reference_fields(x0: float, y0: float, phi0: float, x_target: float, y_target: float,
                     phi_target: float, rp, b: float):
    """The reference of a maneuver from its start (x0, y0, phi0) [mm, mm, rad]: the one rule.

    ``rp`` is :meth:`ReferenceParams.packed`, ``b`` the nips' half spacing [mm].  Returns
    (dy, dphi, amplitude, omega, phase, travel, t_lateral_done, speed, dx): the fields of
    :class:`Reference` after the target.  Plain floats, so the C controller builds each
    sheet's reference by this very code (translated), from that sheet's own start.
    """
    dx, dy, dphi = x0 - x_target, y0 - y_target, phi0 - phi_target
    tan_ref = math.tan(rp[RP_MAX_REF_STEER])
    lateral = max(_SIGMA_SLOPE * abs(dy) / tan_ref,
                  _SIGMA_SLOPE * 2.0 * b * abs(dphi) / rp[RP_MAX_SKEW_RATIO])
    v = rp[RP_SPEED]
    if v > 0.0:  # on the fly: the schedule is x_T + v t
        # the nips sit |x| away from the reference point, so turning the sheet moves it
        # across them by |x| dphi as well: both must fit the steering budget
        lever = max(abs(x0), abs(x_target))
        lateral = max(lateral, _SIGMA_SLOPE * (abs(dy) + lever * abs(dphi)) / tan_ref)
        travel = max(lateral, _SIGMA_SLOPE * abs(dx) / rp[RP_MAX_TIMING_RATIO])
        if travel > 0.0:
            travel = max(travel, rp[RP_MIN_TRAVEL])
        return dy, dphi, 0.0, 1.0, 0.0, travel, math.inf, v, dx
    amp = max(rp[RP_AMPLITUDE], abs(dx) / math.sin(rp[RP_MAX_START_PHASE]))
    psi0 = math.asin(max(-1.0, min(1.0, dx / amp)))
    if dx > 0.0:  # start moving towards the target
        psi0 = math.pi - psi0
    omega = 2.0 * math.pi / rp[RP_PERIOD]
    travel = lateral
    if travel > 0.0:
        travel = max(travel, rp[RP_MIN_TRAVEL])
    t_done = rest_time_at_travel(amp, omega, psi0, travel)
    return dy, dphi, amp, omega, psi0, travel, t_done, 0.0, 0.0


@dataclass(frozen=True)
class Reference:
    """The reference trajectory of one maneuver; evaluate with :meth:`at`.

    Build it with :meth:`build`.  All lengths mm, angles rad, time s.
    """

    x_target: float
    y_target: float
    phi_target: float
    dy: float  # y0 - y_T [mm]
    dphi: float  # phi0 - phi_T [rad]
    amplitude: float  # A [mm]
    omega: float  # w [rad/s]
    phase: float  # psi0 [rad]
    travel: float  # S_f [mm]; 0 when there is nothing to correct
    t_lateral_done: float  # first t with S(t) >= S_f [s]; inf on the fly (never stops)
    speed: float = 0.0  # process speed [mm/s]; 0 = rest to rest
    dx: float = 0.0  # timing error removed on the fly [mm]

    @classmethod
    def build(cls, x0: float, y0: float, phi0: float, target: tuple[float, float, float],
              params: ReferenceParams, b_mm: float) -> Reference:
        """Reference for a maneuver from (x0, y0, phi0) [mm, mm, rad] to ``target``.

        The computation is :func:`reference_fields`, the kernel the sampled loops and the
        C controller run from each sheet's own start.
        """
        for name, v in (("x0", x0), ("y0", y0), ("phi0", phi0)):
            check_finite(name, v)
        xt, yt, pt = target
        dy, dphi, amp, omega, psi0, travel, t_done, v, dx = reference_fields(
            x0, y0, phi0, xt, yt, pt, params.packed(), b_mm)
        return cls(xt, yt, pt, dy, dphi, amp, omega, psi0, travel, t_done, v, dx)

    # -- progress along the longitudinal reference ---------------------------------
    def travel_at(self, t: float) -> float:
        """S(t) = int_0^t |x_ref_dot| [mm] (v t on the fly)."""
        if self.speed > 0.0:
            return self.speed * t
        return travel_at(t, self.amplitude, self.omega, self.phase)

    # -- what the reference asks of the actuators ------------------------------------
    def peak_demand(self) -> tuple[float, float]:
        """Largest |x_ref'| [mm/s] and |x_ref''| [mm/s^2] of the longitudinal reference.

        The values come from :meth:`at` (that is, :func:`reference_at`), evaluated at
        the instants where this shape has its extremes: rest to rest, where
        w t + psi0 is a multiple of pi (speed A w) and an odd multiple of pi/2
        (acceleration A w^2), the first of each from t = 0 on; on the fly, the
        start (speed v), the middle of the correction travel (the extreme of the
        timing correction's speed change) and the two extremes of its
        acceleration, at S / S_f = 1/2 -+ sqrt(3)/6.  Any wheel must at least
        carry the sheet at these rates, so speed / r and acceleration / r are
        lower bounds of the wheel speed and acceleration the maneuver needs.
        """
        if self.speed > 0.0:
            fractions = (0.0,) if self.travel <= 0.0 else (
                0.0, 0.5, 0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)
            times = [f * self.travel / self.speed for f in fractions]
        else:
            u_speed = math.pi * math.ceil(self.phase / math.pi)
            u_accel = math.pi * math.ceil((self.phase - math.pi / 2.0) / math.pi) + math.pi / 2.0
            times = [(u - self.phase) / self.omega for u in (u_speed, u_accel)]
        values = [self.at(t) for t in times]
        return max(abs(v[1]) for v in values), max(abs(v[2]) for v in values)

    # -- evaluation ----------------------------------------------------------------
    def packed(self) -> tuple[float, ...]:
        """The arguments of :func:`reference_at` after t."""
        return (self.x_target, self.y_target, self.phi_target, self.dy, self.dphi,
                self.amplitude, self.omega, self.phase, self.travel, self.speed, self.dx)

    def at(self, t: float) -> tuple[float, float, float, float, float, float, float, float, float]:
        """(x, x', x'', y, y', y'', phi, phi', phi'') of the reference at time t."""
        return reference_at(t, *self.packed())
