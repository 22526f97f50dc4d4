"""The steerable-nips hybrid automaton (paper §4), corrected.

This is the only module where the paper's §4 lives: it assembles the model
(:mod:`sheetsteer.model`), the control laws (:mod:`sheetsteer.control`) and the
generic machinery (:mod:`sheetsteer.hybrid`) into H = (Q, X, Init, f, D, E, G, R).

Q : q1 (feedback linearization), q2 (singular wheel speed, steering held),
    q3 (start / zero-steering low speed, Kanayama), q4 (final approach, Kanayama),
    and for the sampled controller q5 (the registered sheet held at rest).

X : the 9-state plant vector of :mod:`sheetsteer.model.state`.

Init : q3 with the sheet at rest, steering zero.

E, G, R (priority: lower number wins when two fire at once):

=========  ==========================================================  =========  =====
edge       guard (enabled where >= 0; all continuous)                  reset      prio
=========  ==========================================================  =========  =====
q3 -> q4   aligned: |y-y_T|, |phi-phi_T|, |phi_i| within tolerance,    identity   0
           the lateral reference complete, and the sheet moving
           towards the target no faster than lambda |x - x_T|
q3 -> q1   min_i |theta_i_dot| >= theta_dot_high                       identity   1
q1 -> q4   aligned (as above)                                          steer = 0  0
q1 -> q2   min_i |theta_i_dot| <= theta_dot_low and E2 well            identity   1
           conditioned
q1 -> q3   min_i |theta_i_dot| <= theta_dot_low and E2 ill             steer = 0  2
           conditioned (steering near zero at a reversal)
q2 -> q1   min_i |theta_i_dot| >= theta_dot_high                       identity   0
q2 -> q3   on a plan only (q2 moves the steering there): E2 ill        identity   1
           conditioned, |cond| <= q2_min_conditioning / 2
q4 -> q5   the controller's view registered: |x-x_T|, |y-y_T|,         identity   0
           |phi-phi_T| and |phi_i| within hold_enter_fraction of the
           final limits (rest to rest only; sampled controller only)
q5 -> q4   the view's |x-x_T|, |y-y_T| or |phi-phi_T| beyond           identity   0
           hold_exit_fraction of the final limits
=========  ==========================================================  =========  =====

Wheel-speed guards use magnitudes and hysteresis (low < high) plus a minimum
dwell, so the mode cannot chatter.  Without the hold (the continuous core
engine, or ``hold = false``) q4 is final.  On a plan (rest to rest),
from ``PLAN_FALLBACK_S`` after its end "aligned" no longer asks for the
lateral and skew tolerances: the fallback for a missed end (alignment_error).

The hand-over to q4 (issue 7)
-----------------------------
q4's longitudinal loop is critically damped, e'' + 2 lambda e' + lambda^2 e = 0
with lambda = 2 K_x = 8/s (:mod:`sheetsteer.control.kanayama`).  From
(e0, e0') its error (e0 + (e0' + lambda e0) t) exp(-lambda t) neither crosses
the target nor grows, and the wheel acceleration starts at no more than
lambda^2 |e0| / r, exactly when the sheet moves towards the target no faster
than lambda |e0|.  The aligned guard therefore also asks for that sector (with
``handover_speed_tol_mm_s`` of slack).  Before, q4 could start with the sheet
leaving the target at 45 mm/s; its 96/s speed servo then reversed the wheels
within ~10 ms (5 rad/s) and x ran 0.3 mm further out.  On the paper's
sinusoid the sector is open from each outer reversal over about 0.28 s of the
inward stroke, so the hand-over now usually happens at a reversal (from q3 or
q1, the steering already near zero), and q1 keeps reducing the lateral errors
while it waits.  q4 also keeps Kanayama's lateral and skew terms, so it
removes what is left of y and phi on the way in.  The steering-jump bound is
unchanged: the q1 -> q4 reset still needs |phi_i| <= aligned_steer_deg.

The hold (issue 19)
-------------------
A sampled controller on edge sensing reads the wheel speeds through the filter, and with
ordinary encoders (1,024-4,096 counts: one count is 15-61 um of travel at r = 10 mm) that
estimate is off by 0.02-0.03 rad/s RMS at rest, against an at-rest limit of 0.01 rad/s.
q4's 100/s turn servo passes that error on to the true wheels, which dithered to
0.013-0.04 rad/s on 0.4-1.2 % of the samples for as long as q4 ran: a run converged in
its last samples, so its verdict depended on where it ended (11.96 s with t_end = 12 s,
19.8 s with 20 s).  No reading can tell the controller that the wheels are at rest (the
5 ms window's speed quantum is 0.31 rad/s at 4,096 counts), so the rule that ends the
maneuver rests on what is measured well: the edge sensors' pose.  Once the controller's
view is registered (x, y, phi and the steering within ``hold_enter_fraction`` of the
final limits: the spec packed as ``spec_tol``) q4 hands over to q5, whose law
(:mod:`sheetsteer.control.hold`) stops the wheels with a slow servo (4/s) anchored to the
target pose, the steering at zero; a sheet moved beyond ``hold_exit_fraction`` of the
limits goes back to q4.  Both edges wait the automaton's ``min_dwell_s`` (the C export's
one dwell).  The entry zone is a fraction of the spec, so the travel of the stop from
q4's approach speed there (about 8/s times the zone, stopped at 4/s) scales with the
spec too; the exit limit, three times the zone, leaves the pose estimate's noise (about
1 um) no way to make the edges chatter.

The continuous core engine does not get the hold: with the exact state, q4's loop is
linear and critically damped about the target, so the wheel speeds decay monotonically
and a run within spec stays within spec (its t_converged does not depend on t_end), and
its figures stay what they were.  :class:`~sheetsteer.problem.Problem` builds the hold
into the automaton of sampled scenarios only (:func:`build_automaton`'s ``hold``), by
default of those whose controller reads the observer's estimates (``SwitchingParams.hold``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum
from functools import cached_property

import numpy as np

from sheetsteer.control.feedback_linearization import normal_mode_delta_kernel, normal_mode_kernel
from sheetsteer.control.gains import GainParams
from sheetsteer.control.hold import hold_kernel
from sheetsteer.control.kanayama import approach_kernel, handover_excess, zero_steer_kernel
from sheetsteer.control.plan_reference import (
    T_STOP,
    plan_servo_law,
    tabulated_delta_held,
    tabulated_reference_at,
    tabulated_reference_held,
    tabulated_steering_held,
    tabulated_wheels_at,
)
from sheetsteer.control.precision import creep_reference
from sheetsteer.control.references import Reference, ReferenceParams, reference_at
from sheetsteer.control.singular_speed import (
    q2_conditioning_kernel,
    singular_speed_kernel,
    singular_speed_steered_kernel,
)
from sheetsteer.hybrid import Edge, HybridAutomaton, Mode
from sheetsteer.jit import jitable
from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.params import MechanismParams, check_finite
from sheetsteer.model.ranges import check_fields, check_value
from sheetsteer.model.state import STATE_LABELS, S


class SheetMode(Enum):
    """The discrete control modes: the paper's four (§3) and the hold."""

    Q1 = "q1"  #: normal: feedback linearization on (x, y, phi, delta)
    Q2 = "q2"  #: singular wheel speed: (x, delta) with the steering held
    Q3 = "q3"  #: start from rest / low speed with zero steering (Kanayama)
    Q4 = "q4"  #: final approach with zero steering (Kanayama)
    Q5 = "q5"  #: the registered sheet held at rest (sampled loops; control.hold)


#: when a sampled controller has the hold (SwitchingParams.hold)
HOLD_CHOICES = ("edges", "always", "never")


@dataclass(frozen=True)
class SwitchingParams:
    """Thresholds of the guards.

    Parameters
    ----------
    wheel_speed_low_rad_s : float
        q1 -> q2 when the slower wheel falls to this [rad/s] (theta_dot_min of
        the paper, as a magnitude).  0.5 rad/s = 5 mm/s of surface speed at
        r = 10 mm: E1 is still well conditioned (det E1 ~ theta1_dot theta2_dot).
    wheel_speed_high_rad_s : float
        q2 -> q1 and q3 -> q1 when both wheels exceed this [rad/s]; twice the
        low threshold, so the hysteresis band spans the whole reversal.
    min_dwell_s : float
        Least time [s] in a mode before a wheel-speed edge may fire; 1 ms.
    aligned_y_mm, aligned_phi_deg : float
        Lateral [mm] and skew [deg] errors under which q1 hands over to q4.
        A fifth of the final spec (0.01 mm, 0.01 deg).  q4 corrects y and
        phi only through travel (its lateral terms), so most of the
        correction must be done by q1; q4 removes most of what is left.
    aligned_steer_deg : float
        Largest steering angle [deg] at the q1 -> q4 switch; the reset sets
        the steering to zero, so this bounds the jump (spec: 0.05 deg).
    q2_min_conditioning : float
        Least |sin(phi1+phi2) - (y/b) sin(phi1-phi2)| for q2; below it the
        reversal is done in q3 with zero steering instead.  0.005 ~ steering
        of 0.15 deg.
    handover_speed_tol_mm_s : float
        Slack [mm/s] of the hand-over's speed condition: q4 starts only while
        the sheet moves towards the target no faster than lambda |x - x_T|
        (q4's approach rate, 8/s), so that it starts without overshoot or a
        wheel-speed jump (:mod:`sheetsteer.control.kanayama`); this much
        speed outside that sector is tolerated.  0.5 mm/s: above the speed
        reading's quantization (0.19 mm/s at 2 kHz), so a sheet at rest on
        the target is handed over; an overshoot it allows is at most
        tol / (e lambda) = 0.023 mm, and only for a hand-over near the target.
    hold : {"edges", "always", "never"}
        When a sampled controller has the hold, q5 (module doc, "The hold"):
        ``"edges"`` (default) when it reads the observer's estimates
        (``sensing = "edges"``), ``"always"`` also on the noisy state
        (``"ideal"``), ``"never"`` for the four modes of before.  The
        continuous core engine never has it.  Under ``"ideal"`` the wheel-speed
        reading is off by the 0.005 rad/s sensor noise only (below the at-rest
        limit) and q4 keeps the wheels within 0.003 rad/s; there the hold's slow
        servo, which sees nothing of the reading's 0.019 rad/s quantum, lets the
        pose wander 4-5 times further (measured: 4.2 against 0.8 um on the
        paper scenario), so it is off by default.
    hold_enter_fraction : float
        q4 -> q5 once the controller's view has x, y, phi within this fraction
        of the final position and skew limits and the steering within it of
        the steering limit (the spec: ``final_pos_tol_mm`` and the others).
        0.25: far above the pose estimate's noise (about 1 um, 1 mdeg RMS) at
        the realistic limits (0.05 mm, 0.05 deg: a 12.5 um zone), above it at
        the core limits (0.01: 2.5 um; q4 hands over at y <= 2 um), and small
        enough that q4's approach speed there, about 8/s times the zone, is
        already inside the at-rest limit (12.5 um -> 0.01 rad/s at r = 10 mm).
    hold_exit_fraction : float
        q5 -> q4 when the view's x, y or phi error exceeds this fraction of its
        limit (a sheet pushed off its place): q4 approaches again.  0.75:
        three times the entry zone, so the pose estimate's noise cannot make
        the two edges chatter, and below the limit itself, so the hold gives
        the sheet back before it is out of spec.
    """

    wheel_speed_low_rad_s: float = 0.5
    wheel_speed_high_rad_s: float = 1.0
    min_dwell_s: float = 1e-3
    aligned_y_mm: float = 0.002
    aligned_phi_deg: float = 0.002
    aligned_steer_deg: float = 0.02
    q2_min_conditioning: float = 0.005
    handover_speed_tol_mm_s: float = 0.5
    hold: str = "edges"
    hold_enter_fraction: float = 0.25
    hold_exit_fraction: float = 0.75

    def __post_init__(self) -> None:
        if self.hold not in HOLD_CHOICES:
            raise ValueError(f"hold must be one of {', '.join(HOLD_CHOICES)}, got {self.hold!r}")
        check_fields(self)  # the ranges, the two hystereses (sheetsteer.model.ranges)


class P(IntEnum):
    """Named indices into the packed parameter vector the flows and guards read.

    One float64 array (``SheetSystem.packed``) carries every number the flows,
    guards and resets need, so that the same kernels run in Python and compiled.
    """

    R = 0
    B = 1
    K_X = 2
    Q_X = 3
    K_Y = 4
    Q_Y = 5
    K_PHI = 6
    Q_PHI = 7
    Q_DELTA = 8
    KANAYAMA_KX = 9
    WHEEL_SERVO = 10
    STEER_SERVO = 11
    SPEED_LOW = 12
    SPEED_HIGH = 13
    ALIGNED_Y = 14
    ALIGNED_PHI_DEG = 15
    ALIGNED_STEER_DEG = 16
    Q2_MIN_COND = 17
    T_LATERAL_DONE = 18
    APPROACH_SERVO = 19
    APPROACH_HORIZON = 20
    APPROACH_TURN = 21
    TURN_SERVO = 22
    HANDOVER_SPEED_TOL = 23
    HOLD_POS_IN = 24  #: the hold's entry zone in x and y [mm] (0: no hold)
    HOLD_PHI_IN_DEG = 25  #: ... in skew [deg]
    HOLD_STEER_IN_DEG = 26  #: ... in steering [deg]
    HOLD_POS_OUT = 27  #: the hold's exit limit in x and y [mm]
    HOLD_PHI_OUT_DEG = 28  #: ... in skew [deg]
    HOLD_SERVO = 29
    HOLD_POSE_GAIN = 30
    HOLD_ACCEL = 31
    FLY_CREEP = 32  #: the creep feedforward of q1/q2 [mm/s] (control.precision; 0: none)
    REF = 33  #: the 11 arguments of reference_at after t, P.REF .. P.REF + 10


N_PACKED = int(P.REF) + 11
#: after the fixed block: the reference kind (0: the paper's sinusoid, reference_at;
#: 1: a tabulated plan), the q2 steering gain of a plan, then the plan's table
#: (:mod:`sheetsteer.control.plan_reference`; absent for the paper's reference)
REF_KIND = N_PACKED
PLAN_STEER_GAIN = N_PACKED + 1
PLAN_DWELL = N_PACKED + 2  #: min_dwell_s, for the plan's look-ahead in guard_wheels_fast
#: the control period [s] (0: a continuous loop), over which a plan's feedforward is
#: averaged (:func:`plan_reference_of`)
CONTROL_PERIOD = N_PACKED + 3
REF_TABLE = N_PACKED + 4
#: the reference kinds, by name, as packed at REF_KIND
REFERENCE_KINDS = {"paper": 0.0, "optimal": 1.0}


@jitable(refcount=False)
def plan_lateral_done(t_end, wheel_servo):
    """On a plan at rest: when the hand-over to q4 may come [s], the plan's end ``t_end``
    plus five time constants of q3's wheel servo (see :attr:`SheetSystem.t_lateral_done`)."""
    return t_end + 5.0 / wheel_servo


@dataclass(frozen=True)
class SheetSystem:
    """The parameter objects of one maneuver, and their packed vector."""

    mech: MechanismParams
    gains: GainParams
    switching: SwitchingParams
    reference: Reference
    #: the plan's table (:func:`sheetsteer.planning.tracking.reference_table`) for the
    #: ``"optimal"`` reference; None for the paper's sinusoid
    table: np.ndarray | None = None
    #: q2's steering servo onto the plan's steering [1/s] (``"optimal"`` only)
    plan_steer_gain: float = 0.0
    #: the final limits the hold's zones are fractions of: (position [mm], skew [deg],
    #: steering [deg]), the scenario's spec; None packs no zone (the hold never starts)
    spec_tol: tuple[float, float, float] | None = None
    #: the creep feedforward [mm/s] of q1 and q2 (``fly_law = "precision"`` on the fly,
    #: :mod:`sheetsteer.control.precision`): the wheels' surface leads the sheet by it
    fly_creep_mm_s: float = 0.0
    #: the sampled controller's period [s] (0: a continuous loop): a plan's feedforward is
    #: its input averaged over the coming period (:func:`plan_reference_of`)
    control_period_s: float = 0.0

    @property
    def kind(self) -> str:
        """The reference kind: "paper" (the sinusoid) or "optimal" (a tabulated plan)."""
        return "paper" if self.table is None else "optimal"

    @property
    def t_lateral_done(self) -> float:
        """When the reference has reached the target pose [s]; the hand-over to q4 waits for it.

        On a plan: its end T plus five time constants of q3's wheel servo.  The
        plan stops both wheels at T at the acceleration limit; the slow wheels
        hand q1 over to q3 (zero steering) about 0.1 ms before T, and q3's
        servo (``wheel_servo``, 2000/s) brings the wheels from the q1 threshold
        to rest (0.5 rad/s -> 0.003 rad/s in 2.5 ms, 2.5 um of travel); q4's
        slower approach servo would otherwise carry them tens of um past.
        """
        if self.table is None or self.reference.speed > 0.0:
            return self.reference.t_lateral_done
        return plan_lateral_done(float(self.table[2]), self.gains.wheel_servo)

    @cached_property
    def packed(self) -> np.ndarray:
        """The ``params`` of the automaton: every number, in :class:`P` order."""
        m, g, sw, ref = self.mech, self.gains, self.switching, self.reference
        out = np.empty(N_PACKED)
        pos, phi, steer = (0.0, 0.0, 0.0) if self.spec_tol is None else self.spec_tol
        f_in, f_out = sw.hold_enter_fraction, sw.hold_exit_fraction
        out[:P.REF] = (m.r_mm, m.b_mm, g.k_x, g.q_x, g.k_y, g.q_y, g.k_phi, g.q_phi, g.q_delta,
                       g.kanayama_kx, g.wheel_servo, g.steer_servo, sw.wheel_speed_low_rad_s,
                       sw.wheel_speed_high_rad_s, sw.aligned_y_mm, sw.aligned_phi_deg,
                       sw.aligned_steer_deg, sw.q2_min_conditioning, self.t_lateral_done,
                       g.approach_servo, g.approach_min_horizon_mm, g.approach_turn_rate,
                       g.turn_servo,
                       sw.handover_speed_tol_mm_s, f_in * pos, f_in * phi, f_in * steer,
                       f_out * pos, f_out * phi, g.hold_servo, g.hold_pose_gain,
                       g.hold_accel_rad_s2, self.fly_creep_mm_s)
        out[P.REF:] = ref.packed()
        kind = np.array([REFERENCE_KINDS[self.kind], self.plan_steer_gain,
                         self.switching.min_dwell_s, self.control_period_s])
        return np.concatenate([out, kind, np.zeros(0) if self.table is None else self.table])


def build_system(x0_mm: float, y0_mm: float, phi0_rad: float, target: tuple[float, float, float],
                 mech: MechanismParams, gains: GainParams, switching: SwitchingParams,
                 reference: ReferenceParams, table: np.ndarray | None = None,
                 plan_steer_gain: float = 0.0,
                 spec_tol: tuple[float, float, float] | None = None,
                 fly_creep_mm_s: float = 0.0, control_period_s: float = 0.0) -> SheetSystem:
    """Assemble the parameters and the maneuver's reference.

    ``table`` (a plan's, :mod:`sheetsteer.control.plan_reference`) makes the
    plan the reference of every mode; without it the paper's sinusoid is.
    ``spec_tol`` (position [mm], skew [deg], steering [deg]: the final limits)
    sizes the hold's zones; without it q5 is never entered.  ``fly_creep_mm_s``:
    q1's and q2's creep feedforward (:mod:`sheetsteer.control.precision`; 0: none).
    ``control_period_s``: the sampled controller's period [s], over which the laws
    average a plan's feedforward (0: a continuous loop, the plan's values at t).
    """
    check_finite("fly_creep_mm_s", fly_creep_mm_s)
    if not (math.isfinite(control_period_s) and control_period_s >= 0.0):
        raise ValueError(f"control_period_s must be finite and >= 0, got {control_period_s!r}")
    for name, v in (("x0_mm", x0_mm), ("y0_mm", y0_mm), ("phi0", phi0_rad)):
        check_finite(name, v)
    if spec_tol is not None:
        for name, v in zip(("final_pos_tol_mm", "final_phi_tol_deg", "final_steer_tol_deg"),
                           spec_tol, strict=True):
            check_value(name, v)
    ref = Reference.build(x0_mm, y0_mm, phi0_rad, target, reference, mech.b_mm)
    return SheetSystem(mech, gains, switching, ref, table, plan_steer_gain,
                       None if spec_tol is None else tuple(float(v) for v in spec_tol),
                       float(fly_creep_mm_s), float(control_period_s))


# --- flows: one closed loop per mode, no branching on the mode ----------------------
# Every function below is plain float math on (t, xs, p) with p = SheetSystem.packed:
# the reference engine calls them as Python, the fast engine compiles the same source.
@jitable(refcount=False)
def reference_of(t, p):
    """The reference trajectory at t, from the packed parameters: the plan or the sinusoid."""
    if p[REF_KIND] > 0.5:
        return tabulated_reference_at(t, p, REF_TABLE)
    k = P.REF
    return reference_at(t, p[k], p[k + 1], p[k + 2], p[k + 3], p[k + 4], p[k + 5], p[k + 6],
                        p[k + 7], p[k + 8], p[k + 9], p[k + 10])


@jitable(refcount=False)
def plan_reference_of(t, p):
    """The reference q1 and q2 track: on a plan, its feedforward averaged over the period.

    A sampled controller holds its command over the period [t, t + h] (h =
    ``p[CONTROL_PERIOD]``).  On a plan the second derivatives it feeds forward are the
    plan's averaged over that period
    (:func:`~sheetsteer.control.plan_reference.tabulated_reference_held`), so that
    where the plan's held input switches between two samples (a wheel's acceleration
    reversing, its final brake) the loop's rates land on the plan's at the next
    sample instead of lagging it by one period's difference.  The paper's sinusoid, and
    a continuous loop (h = 0), are tracked at t (:func:`reference_of`).
    """
    if p[REF_KIND] > 0.5:
        return tabulated_reference_held(t, p[CONTROL_PERIOD], p, REF_TABLE)
    return reference_of(t, p)


@jitable(refcount=False)
def target_of(p):
    """The target pose (x_T, y_T, phi_T) [mm, mm, rad]."""
    k = P.REF
    return (p[k], p[k + 1], p[k + 2])


@jitable(refcount=False)
def law_q1(t, xs, p):
    """Control law of q1: u = E1^-1 (v1 - C1), eq. (36), on the reference as the wheels
    must give it (the creep feedforward, :func:`~sheetsteer.control.precision.creep_reference`;
    none unless ``fly_law = "precision"`` on the fly).  On a plan delta tracks the plan's
    own (:func:`~sheetsteer.control.plan_reference.tabulated_delta_held`, averaged over the
    period as the rest of the feedforward), so that on the plan u is the plan's input."""
    ref = creep_reference(plan_reference_of(t, p), p[P.FLY_CREEP])
    if p[REF_KIND] > 0.5:
        d, dd = tabulated_delta_held(t, p[CONTROL_PERIOD], p, REF_TABLE, p[P.R])
        return normal_mode_delta_kernel(t, xs, ref, d, dd, p[P.K_X], p[P.Q_X], p[P.K_Y],
                                        p[P.Q_Y], p[P.K_PHI], p[P.Q_PHI], p[P.Q_DELTA],
                                        p[P.R], p[P.B])
    return normal_mode_kernel(t, xs, ref, p[P.K_X], p[P.Q_X], p[P.K_Y], p[P.Q_Y], p[P.K_PHI],
                              p[P.Q_PHI], p[P.Q_DELTA], p[P.R], p[P.B])


@jitable(refcount=False)
def law_q2(t, xs, p):
    """Control law of q2: eq. (41), steering held; on a plan, steering onto the plan's.

    A plan reverses one wheel at a time, and at that instant the *other*
    nip's steering passes through zero (delta = 0 ties sin(phi1) theta1_dot
    to sin(phi2) theta2_dot).  Held steering would then pin the reversing
    wheel's speed to a fixed fraction of the other's, and q2 could not end;
    so on a plan q2 drives the steering along the plan's (its rate plus a
    servo on the angle) and solves (x, delta) for the wheel accelerations, delta onto the
    plan's own as in :func:`law_q1`.  The reference carries q1's creep feedforward.
    """
    ref = creep_reference(plan_reference_of(t, p), p[P.FLY_CREEP])
    if p[REF_KIND] > 0.5:
        s1, s1d, s2, s2d = tabulated_steering_held(t, p[CONTROL_PERIOD], p, REF_TABLE)
        g = p[PLAN_STEER_GAIN]
        d, dd = tabulated_delta_held(t, p[CONTROL_PERIOD], p, REF_TABLE, p[P.R])
        return singular_speed_steered_kernel(
            t, xs, ref, s1d + g * (s1 - xs[S.PHI1]), s2d + g * (s2 - xs[S.PHI2]), d, dd,
            p[P.K_X], p[P.Q_X], p[P.Q_DELTA], p[P.R], p[P.B])
    return singular_speed_kernel(t, xs, ref, p[P.K_X], p[P.Q_X], p[P.Q_DELTA], p[P.R], p[P.B])


@jitable(refcount=False)
def law_q3(t, xs, p):
    """Control law of q3: Kanayama on the reference, speed tracking, zero steering.

    On a plan: the plan's own inputs with servos onto its wheel speeds and
    steering (:func:`~sheetsteer.control.plan_reference.plan_servo_law`); a
    plan starts steering at once and may start by turning the sheet.
    """
    if p[REF_KIND] > 0.5:
        return plan_servo_law(t, xs, p, REF_TABLE, p[P.WHEEL_SERVO], p[PLAN_STEER_GAIN],
                              p[CONTROL_PERIOD])
    return zero_steer_kernel(t, xs, reference_of(t, p), p[P.KANAYAMA_KX], p[P.WHEEL_SERVO],
                             p[P.STEER_SERVO], p[P.R], p[P.B])


@jitable(refcount=False)
def law_q4(t, xs, p):
    """Control law of q4: the approach to the target at rest, zero steering (module doc)."""
    return approach_kernel(t, xs, target_of(p), p[P.KANAYAMA_KX], p[P.APPROACH_HORIZON],
                           p[P.APPROACH_TURN], p[P.APPROACH_SERVO], p[P.TURN_SERVO],
                           p[P.STEER_SERVO], p[P.R], p[P.B])


@jitable(refcount=False)
def law_q5(t, xs, p):
    """Control law of q5: the hold, a slow stop anchored to the target (control.hold)."""
    return hold_kernel(t, xs, target_of(p), p[P.HOLD_SERVO], p[P.HOLD_POSE_GAIN],
                       p[P.HOLD_ACCEL], p[P.STEER_SERVO], p[P.R], p[P.B])


@jitable
def flow_q1(t, xs, p):
    """Closed loop of q1 on the rigid plant."""
    return plant_flow_kernel(xs, law_q1(t, xs, p), p[P.R], p[P.B])


@jitable
def flow_q2(t, xs, p):
    """Closed loop of q2 on the rigid plant."""
    return plant_flow_kernel(xs, law_q2(t, xs, p), p[P.R], p[P.B])


@jitable
def flow_q3(t, xs, p):
    """Closed loop of q3 on the rigid plant."""
    return plant_flow_kernel(xs, law_q3(t, xs, p), p[P.R], p[P.B])


@jitable
def flow_q4(t, xs, p):
    """Closed loop of q4 on the rigid plant."""
    return plant_flow_kernel(xs, law_q4(t, xs, p), p[P.R], p[P.B])


@jitable
def flow_q5(t, xs, p):
    """Closed loop of q5 on the rigid plant."""
    return plant_flow_kernel(xs, law_q5(t, xs, p), p[P.R], p[P.B])


# --- guards (continuous, enabled where >= 0) and resets -----------------------------
@jitable(refcount=False)
def slowest_wheel(xs):
    """min_i |theta_i_dot| [rad/s]."""
    return min(abs(xs[S.THETA1_DOT]), abs(xs[S.THETA2_DOT]))


@jitable(refcount=False)
def guard_wheels_slow(t, xs, p):
    """theta_dot_low - min_i |theta_i_dot| [rad/s]."""
    return p[P.SPEED_LOW] - slowest_wheel(xs)


@jitable(refcount=False)
def guard_wheels_fast(t, xs, p):
    """min_i |theta_i_dot| - theta_dot_high [rad/s]; on a plan, also the plan's look-ahead.

    A plan may reverse its two wheels a fraction of a millisecond apart, and
    q1, once entered, cannot leave before its dwell.  So on a plan q1 is
    entered only if the plan's wheels, one dwell ahead, still turn the way
    the wheels turn now, above the threshold:
    min_i sign(theta_i_dot) theta_i_dot_plan(t + dwell) - theta_dot_high
    (continuous: where a plan wheel changes sign the term is -theta_dot_high).
    """
    g = slowest_wheel(xs) - p[P.SPEED_HIGH]
    if p[REF_KIND] > 0.5:
        w1, a1, w2, a2 = tabulated_wheels_at(t + p[PLAN_DWELL], p, REF_TABLE)
        ahead = min(math.copysign(1.0, xs[S.THETA1_DOT]) * w1,
                    math.copysign(1.0, xs[S.THETA2_DOT]) * w2) - p[P.SPEED_HIGH]
        g = min(g, ahead)
    return g


@jitable(refcount=False)
def plan_stop_time(p):
    """From when a slow wheel is the plan's final stop, not a reversal [s]; inf otherwise."""
    if p[REF_KIND] > 0.5:
        return p[REF_TABLE + T_STOP]
    return math.inf


@jitable(refcount=False)
def guard_slow_q2_ok(t, xs, p):
    """Wheels slow and E2 invertible: min(slow, |cond| - eps) (cond scaled to rad/s).

    On a plan, also before its final stop (1 ms of time counts as 1 rad/s).
    """
    cond = abs(q2_conditioning_kernel(xs[S.Y], xs[S.PHI1], xs[S.PHI2], p[P.B]))
    return min(guard_wheels_slow(t, xs, p), (cond - p[P.Q2_MIN_COND]) * 100.0,
               (plan_stop_time(p) - t) * 1000.0)


@jitable(refcount=False)
def guard_slow_q2_singular(t, xs, p):
    """Wheels slow and E2 ill conditioned (steering near zero), or a plan's final stop."""
    cond = abs(q2_conditioning_kernel(xs[S.Y], xs[S.PHI1], xs[S.PHI2], p[P.B]))
    return min(guard_wheels_slow(t, xs, p),
               max((p[P.Q2_MIN_COND] - cond) * 100.0, (t - plan_stop_time(p)) * 1000.0))


@jitable(refcount=False)
def guard_q2_ill_conditioned(t, xs, p):
    """E2 has become ill conditioned in q2: |cond| fell to half q1 -> q2's threshold.

    Held steering (the paper's q2) keeps the conditioning it entered with, so
    the edge is disabled there (-1) and the paper's automaton is unchanged.
    On a plan q2 moves the steering along the plan's, which may pass E2's
    singular configuration mid-reversal; q3 (on a plan, the plan's inputs
    with servos) takes over.
    """
    if p[REF_KIND] < 0.5:
        return -1.0
    cond = abs(q2_conditioning_kernel(xs[S.Y], xs[S.PHI1], xs[S.PHI2], p[P.B]))
    return (0.5 * p[P.Q2_MIN_COND] - cond) * 100.0


#: how long [s] before the lateral reference completes the hand-over may start
LATERAL_DONE_EARLY_S = 1e-3
#: on a plan: how long [s] after the plan's end (t_lateral_done) a sheet that is not
#: aligned is handed to q4 anyway, the fallback for a missed end (see alignment_error)
PLAN_FALLBACK_S = 5e-3


@jitable(refcount=False)
def lateral_wait(t, p):
    """alignment_error's time term, 1 - LATERAL_DONE_EARLY_S + (t_lateral_done - t).

    1 - lateral_wait(t, p) bounds guard_aligned from above for every state.
    """
    return 1.0 - LATERAL_DONE_EARLY_S + (p[P.T_LATERAL_DONE] - t)


@jitable(refcount=False)
def alignment_error(t, xs, p):
    """Largest of the normalized lateral, skew and steering errors [-]; <= 1 is aligned.

    Includes 1 + (t_lateral_done - t)/1 s so that the hand-over waits for the
    lateral reference to finish (less 1 ms, so that a sheet at rest on the target
    is handed over at t = 0 by the jump-first rule rather than in the few
    microseconds before q3's spin-up leaves the speed sector; the reference's
    quintic is flat there: it moves 1e-8 mm in its last millisecond), and the
    sheet's speed outside q4's monotone-approach sector over its slack, so that
    q4 starts smoothly.

    The fallback for a missed end (on a plan, rest to rest).  A plan ends at rest, and
    after it q3 holds the plan's end with zero steering: it can turn the sheet
    no more, so a sheet that reaches the end with a lateral or skew error
    above the hand-over tolerance would stay in q3 for good (on the 2 kHz
    noisy loop, skews of 0.01-0.05 deg after the plan's final pivot).  From
    ``PLAN_FALLBACK_S`` after the plan's end the lateral and skew terms are
    capped at 1 - (t - t_lateral_done - PLAN_FALLBACK_S) / 1 s (continuous in
    t, below 1 from then on), so that q4 takes over as soon as the sheet is
    in its speed sector with the steering straight: q4 turns the nip pair on
    the spot (``approach_turn_rate``) and servos x.  It cannot move y at rest;
    a lateral error left at the plan's end stays.  Re-planning from the
    measured state is not possible inside the compiled loops, which see the
    plan only as a table.
    """
    k = P.REF
    excess = handover_excess(xs, target_of(p), p[P.KANAYAMA_KX], p[P.APPROACH_SERVO],
                             p[P.R], p[P.B])
    lateral = max(abs(xs[S.Y] - p[k + 1]) / p[P.ALIGNED_Y],
                  math.degrees(abs(xs[S.PHI] - p[k + 2])) / p[P.ALIGNED_PHI_DEG])
    if plan_stop_time(p) < math.inf:  # a plan, rest to rest
        lateral = min(lateral, 1.0 + (p[P.T_LATERAL_DONE] + PLAN_FALLBACK_S - t))
    return max(excess / p[P.HANDOVER_SPEED_TOL], lateral,
               math.degrees(abs(xs[S.PHI1])) / p[P.ALIGNED_STEER_DEG],
               math.degrees(abs(xs[S.PHI2])) / p[P.ALIGNED_STEER_DEG],
               lateral_wait(t, p))


@jitable(refcount=False)
def guard_aligned(t, xs, p):
    """1 - alignment_error: the sheet is aligned laterally and in skew."""
    return 1.0 - alignment_error(t, xs, p)


@jitable(refcount=False)
def hold_error(xs, p):
    """Largest of the view's x and y errors over the entry zone and its skew over the
    skew's [-]: <= 1 inside the hold's entry zone (the steering is guard_hold's)."""
    k = P.REF
    return max(abs(xs[S.X] - p[k]) / p[P.HOLD_POS_IN], abs(xs[S.Y] - p[k + 1]) / p[P.HOLD_POS_IN],
               math.degrees(abs(xs[S.PHI] - p[k + 2])) / p[P.HOLD_PHI_IN_DEG])


@jitable(refcount=False)
def guard_hold(t, xs, p):
    """q4 -> q5: the controller's view is registered, 1 - (largest normalized error).

    x, y, phi within the entry zone (``hold_enter_fraction`` of the final
    position and skew limits) and both steering angles within that fraction of
    the steering limit.  Disabled (-1) on the fly, where the sheet does not come
    to rest, and where no zone was packed.
    """
    if p[P.REF + 9] > 0.0 or not p[P.HOLD_POS_IN] > 0.0:
        return -1.0
    steer = math.degrees(max(abs(xs[S.PHI1]), abs(xs[S.PHI2]))) / p[P.HOLD_STEER_IN_DEG]
    return 1.0 - max(hold_error(xs, p), steer)


@jitable(refcount=False)
def guard_unhold(t, xs, p):
    """q5 -> q4: the view's x, y or phi error beyond the exit limit (the sheet was moved).

    max(|x - x_T|, |y - y_T|) / pos_out and |phi - phi_T| / phi_out, less 1
    (``hold_exit_fraction`` of the limits).  The steering is not asked: the hold
    drives it to zero, and its reading's noise must not end the hold.
    """
    k = P.REF
    return max(abs(xs[S.X] - p[k]) / p[P.HOLD_POS_OUT], abs(xs[S.Y] - p[k + 1]) / p[P.HOLD_POS_OUT],
               math.degrees(abs(xs[S.PHI] - p[k + 2])) / p[P.HOLD_PHI_OUT_DEG]) - 1.0


@jitable
def reset_zero_steering(t, xs, p):
    """R: steering angles set to zero (the paper's R((q1, q4), x)); the rest kept."""
    out = xs.copy()
    out[S.PHI1] = 0.0
    out[S.PHI2] = 0.0
    return out


@jitable(refcount=False)
def domain_q1(t, xs, p):
    """D(q1) with a margin below the q1 -> q2 guard, as a safety net."""
    return slowest_wheel(xs) - 0.5 * p[P.SPEED_LOW]


#: the core engine's flows (q1..q4: it has no hold), which it dispatches on these indices
FLOWS = (flow_q1, flow_q2, flow_q3, flow_q4)
#: the hold's flow, for the automaton object of a sampled controller
HOLD_FLOW = flow_q5
#: the control law of each mode, for the sampled-data controller
LAWS = {SheetMode.Q1: law_q1, SheetMode.Q2: law_q2, SheetMode.Q3: law_q3, SheetMode.Q4: law_q4,
        SheetMode.Q5: law_q5}
GUARDS = (guard_aligned, guard_wheels_fast, guard_slow_q2_ok, guard_slow_q2_singular,
          guard_q2_ill_conditioned, guard_hold, guard_unhold)
RESETS = (None, reset_zero_steering)


def build_automaton(switching: SwitchingParams, hold: bool = True) -> HybridAutomaton:
    """The steerable-nips hybrid automaton H (paper §4, corrected; see module doc).

    ``hold`` adds q5 and its two edges, the sampled controller's hold (module
    doc, "The hold"; :meth:`sheetsteer.problem.Problem.from_scenario` decides it
    from ``switching.hold``); without it q4 is final, as the continuous core
    engine runs it.
    """
    dwell = switching.min_dwell_s
    q1, q2, q3, q4, q5 = SheetMode.Q1, SheetMode.Q2, SheetMode.Q3, SheetMode.Q4, SheetMode.Q5
    modes = (
        Mode(q1, flow_q1, domain=domain_q1,
             description="feedback linearization on (x, y, phi, delta), eq. (36)"),
        Mode(q2, flow_q2, description="(x, delta) with the steering held, eq. (41)"),
        Mode(q3, flow_q3, description="Kanayama with zero steering, speed tracking, eq. (46)"),
        # final without the hold: no edge, no domain, nothing to watch
        Mode(q4, flow_q4, max_step=None if hold else math.inf,
             description="Kanayama with zero steering approaching the target, eq. (46)"),
    )
    if hold:
        modes += (Mode(q5, flow_q5, description="sampled controller: the registered sheet "
                       "held, a slow stop anchored to the target, zero steering"),)
    edges = (
        Edge(q3, q4, guard_aligned, priority=0, name="q3->q4 aligned"),
        Edge(q3, q1, guard_wheels_fast, priority=1, name="q3->q1 wheels up to speed"),
        Edge(q1, q4, guard_aligned, reset=reset_zero_steering, priority=0,
             name="q1->q4 aligned"),
        Edge(q1, q2, guard_slow_q2_ok, priority=1, min_dwell_s=dwell,
             name="q1->q2 wheel speed low"),
        Edge(q1, q3, guard_slow_q2_singular, reset=reset_zero_steering, priority=2,
             min_dwell_s=dwell, name="q1->q3 wheel speed low, E2 ill conditioned"),
        Edge(q2, q1, guard_wheels_fast, priority=0, min_dwell_s=dwell,
             name="q2->q1 wheel speed high"),
        Edge(q2, q3, guard_q2_ill_conditioned, priority=1,
             name="q2->q3 E2 ill conditioned (steering moved on a plan)"),
    )
    if hold:
        edges += (
            Edge(q4, q5, guard_hold, priority=0, min_dwell_s=dwell,
                 name="q4->q5 registered: the view within the hold zone"),
            Edge(q5, q4, guard_unhold, priority=0, min_dwell_s=dwell,
                 name="q5->q4 the view left the hold's exit limits"),
        )
    return HybridAutomaton(modes=modes, edges=edges, state_labels=STATE_LABELS,
                           name="steerable nips (paper §4, corrected)")
