"""Modes q3 and q4: Kanayama's tracking law with the steering at zero (paper §3.3).

With both nips steered straight the sheet obeys eqs. (17)-(19) at
phi1 = phi2 = 0; seen from the sheet, the nip pair then drives on it exactly
as a differential-drive robot drives on the floor (a unicycle, derived in
:func:`sheetsteer.model.symbolic.nip_pair_unicycle`).  Kanayama's law
(eq. 46) is applied to that unicycle, where its stability proof holds, and its
velocity commands are turned into wheel accelerations by a speed servo.

q4, the final approach (:func:`approach_kernel`)
------------------------------------------------
*Longitudinal.*  Kanayama's v = K_x x_e (the target is at rest: v_r = 0),
turned into wheel accelerations by a speed servo of bandwidth a on the nip
pair's common mode, v' = a (v_cmd - v).  With e = x_e (x_e' = -v) that is

    e'' + a e' + a K_x e = 0,    poles  -lambda_s, -lambda_f,
    lambda_s,f = a/2 -+ sqrt(a^2/4 - a K_x)     (:func:`approach_rates`).

The former choice a = 100/s (poles -4.2 and -96 /s) made q4 a fast speed
servo: any mismatch between the sheet's speed at the hand-over and
K_x x_e was removed within ~10 ms, the wheel-speed jump of issue 7.  Here
a = 4 K_x, a double pole at lambda = 2 K_x = 8/s: from (e0, e0') the error is
e(t) = (e0 + (e0' + lambda e0) t) exp(-lambda t), with
e''(0+) = -2 lambda e0' - lambda^2 e0.  It does not cross zero, and |e| does
not grow, exactly when the sheet moves towards the target no faster than
lambda |e0| (0 <= -e0' sgn e0 <= lambda |e0|; for distinct real poles the
condition uses lambda_s).  The hand-over guard asks for that sector
(:func:`handover_excess`), so q4 starts with a continuous wheel speed, an
acceleration of at most lambda^2 |e0|, and no overshoot.

*The tail.*  Within ``APPROACH_TAIL_MM`` (10 um) of the target both rates rise
together, servo and K_x times m = :func:`approach_tail_scale` (1 out there, 3 at the
target, quadratic between): for frozen m still a double pole, at m lambda.  The reason is the
wheel-speed reading of a sampled controller.  It is quantized (q = 2 pi / (counts *
window): 0.0192 rad/s at 65,536 counts and 5 ms), so below q/2 it reads 0 and the speed
servo's damping a v is gone: there the loop is x'' = -a K_x x, an undamped oscillator of
omega = sqrt(a K_x) = lambda, whose amplitude settles where its peak speed is q/2,
A = q r / (2 omega).  At lambda = 8/s that is 12 um, above the 0.01 mm spec: after a plan
(which ends some 40 um off) q4 drifted in and out of spec for as long as it ran, and a
run's t_converged depended on its t_end.  With the tail omega is about 2.9 lambda at that
amplitude, A about 4 um, and the oscillation's peak speed stays q/2 < 0.01 rad/s.  No
memoryless law can do better: with the reading at 0 the sheet's speed is unobservable,
and a law of the pose alone conserves the oscillation's energy.

*Lateral and skew.*  Kanayama's lateral terms are omega = v_r (K_y y_e +
K_phi sin psi_e); with v_r = 0 they vanish and a plain hold leaves y and phi
where q1 left them (the old 0.002 mm leftover).  q4 keeps them, with v_r
replaced by the nip pair's actual speed v, the errors measured in the target's
frame, the gains scheduled on the distance to go, and a skew term that also
acts in time.  With (X~, Y~, th~) the nip pair's pose relative to the target
pose, the unicycle obeys dX~/dt = v cos th~, dY~/dt = v sin th~,
dth~/dt = omega, and q4 commands

    omega_cmd = -K_y v Y~ - (K_phi |v| + k_turn) sin th~,
    K_y = 6 / d^2,  K_phi = 4 / d,  d = max(|x_e|, d_min),

followed by a turn servo (differential mode) of bandwidth ``turn_servo``.

* Stability: V = K_y Y~^2 / 2 + 1 - cos th~ has, for frozen gains,
  dV/dt = -(K_phi |v| + k_turn) sin^2 th~ <= 0 for any speed profile v(t).
* Why 6/d^2 and 4/d: in the distance s still to go (ds = -|v| dt) the
  linearized loop is s^2 Y~'' - 4 s Y~' + 6 Y~ = 0 (without k_turn), an Euler
  equation with solutions s^2 and s^3: the cubic that reaches Y~ = 0 *and*
  th~ = 0 exactly when the travel runs out.  Constant gains cannot promise
  that: a 4 mm approach with K_y = 0.5/mm^2 left 0.01 deg of heading.
* d_min caps the gains near the target, where the position noise (1 um)
  would otherwise be turned into heading by 6/d^2.
* k_turn: the skew term also works in time, so th~ -> 0 even after the sheet
  has stopped (the nip pair turns on the spot, which leaves X~ and Y~ alone).

At the end X~ = Y~ = th~ = 0 is the target pose itself, so x, y and phi all
converge; what is left of Y~ is what the capped tail could not remove.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.control.gains import GainParams
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S


@jitable
def kanayama_law(pose: tuple[float, float, float], pose_ref: tuple[float, float, float],
                 v_ref: float, omega_ref: float, k_x: float, k_y: float,
                 k_phi: float) -> tuple[float, float]:
    """Kanayama's tracking law for a unicycle (eqs. 45-46).

    Parameters
    ----------
    pose, pose_ref : (X, Y, psi)
        Current and reference posture [mm, mm, rad].
    v_ref, omega_ref : float
        Reference speed [mm/s] and turn rate [rad/s].
    k_x, k_y, k_phi : float
        Gains [1/s], [1/mm^2], [1/mm].

    Returns
    -------
    (v, omega)
        Commanded speed [mm/s] and turn rate [rad/s].

    Examples
    --------
    >>> kanayama_law((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0, 0.0, 2.0, 0.0, 0.0)
    (2.0, 0.0)
    """
    X, Y, psi = pose
    c, s = math.cos(psi), math.sin(psi)
    dx, dy = pose_ref[0] - X, pose_ref[1] - Y
    x_e = c * dx + s * dy
    y_e = -s * dx + c * dy
    psi_e = pose_ref[2] - psi
    v = v_ref * math.cos(psi_e) + k_x * x_e
    omega = omega_ref + v_ref * (k_y * y_e + k_phi * math.sin(psi_e))
    return v, omega


@jitable
def approach_rates(k_x, servo):
    """(lambda_s, lambda_f) [1/s]: the roots of s^2 + a s + a K_x negated (a = servo).

    Real when a >= 4 K_x (GainParams enforces it); equal, 2 K_x, at a = 4 K_x.
    """
    disc = math.sqrt(max(0.25 * servo * servo - servo * k_x, 0.0))
    return 0.5 * servo - disc, 0.5 * servo + disc


@jitable(refcount=False)
def unicycle_speeds(xs, r, b):
    """(v, omega) of the nip pair on the sheet from the wheel speeds (zero steering)."""
    return gen.nip_pair_unicycle(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT],
                                 xs[S.THETA2_DOT], 0.0, 0.0, r, b)


@jitable(refcount=False)
def approach_errors(xs, target, r, b):
    """(x_e, Y~, th~): Kanayama's along-heading error and the target-frame lateral and
    heading offsets of the nip pair (module doc) [mm, mm, rad]."""
    X, Y, psi = gen.nip_pair_pose(xs[S.X], xs[S.Y], xs[S.PHI], 0.0, 0.0, 0.0, 0.0, r, b)
    Xt, Yt, psit = gen.nip_pair_pose(target[0], target[1], target[2], 0.0, 0.0, 0.0, 0.0,
                                     r, b)
    dX, dY = Xt - X, Yt - Y
    x_e = math.cos(psi) * dX + math.sin(psi) * dY
    y_t = math.sin(psit) * dX - math.cos(psit) * dY
    return x_e, y_t, psi - psit


@jitable(refcount=False)
def handover_excess(xs, target, k_x, servo, r, b):
    """How far [mm/s] the sheet is outside q4's monotone-approach sector (module doc).

    max(-sgn(x_e) v, |v| - lambda_s |x_e|): <= 0 when the nip pair moves towards
    the target (x_e v >= 0) no faster than lambda_s |x_e|.  Continuous: near
    x_e = 0 both terms tend to |v|.
    """
    x_e = approach_errors(xs, target, r, b)[0]
    v = unicycle_speeds(xs, r, b)[0]
    lam = approach_rates(k_x, servo)[0]
    toward = v if x_e >= 0.0 else -v
    return max(-toward, abs(v) - lam * abs(x_e))


@jitable
def approach_gains(x_e, min_horizon):
    """(K_y [1/mm^2], K_phi [1/mm]) = (6/d^2, 4/d), d = max(|x_e|, min_horizon) [mm]."""
    d = max(abs(x_e), min_horizon)
    return 6.0 / (d * d), 4.0 / d


#: the tail of q4's approach (module doc, "The tail"): within this distance [mm] of the
#: target the longitudinal loop's gains rise, to TAIL_GAIN times at the target
APPROACH_TAIL_MM = 0.01
#: the factor of q4's longitudinal rate (servo and K_x alike) at the target itself
APPROACH_TAIL_GAIN = 3.0


@jitable
def approach_tail_scale(x_e):
    """m = 1 + (G - 1) max(0, 1 - (x_e / h)^2) [-]: q4's longitudinal rate factor (module doc).

    1 from h = ``APPROACH_TAIL_MM`` out, G = ``APPROACH_TAIL_GAIN`` at the target,
    continuous, and flat at the target (so q4 linearized there has its poles at G times
    the design's).
    """
    s = x_e / APPROACH_TAIL_MM
    return 1.0 + (APPROACH_TAIL_GAIN - 1.0) * max(0.0, 1.0 - s * s)


@jitable(refcount=False)
def approach_kernel(t, xs, target, k_x, min_horizon, k_turn, servo, turn_servo, steer_servo, r,
                    b):
    """Wheel accelerations and steering rates of q4 (module doc); target = (x, y, phi).

    v' = m servo (m K_x x_e - v) (m: :func:`approach_tail_scale`),
    omega' = turn_servo (omega_cmd - omega), mapped to the
    wheels by the (linear) unicycle-to-wheels map; the steering is driven to zero.
    """
    x_e, y_t, th_t = approach_errors(xs, target, r, b)
    v, omega = unicycle_speeds(xs, r, b)
    k_y, k_phi = approach_gains(x_e, min_horizon)
    omega_cmd = -k_y * v * y_t - (k_phi * abs(v) + k_turn) * math.sin(th_t)
    m = approach_tail_scale(x_e)
    v_dot = m * servo * (m * k_x * x_e - v)
    omega_dot = turn_servo * (omega_cmd - omega)
    th1_dd, th2_dd = gen.wheels_from_unicycle(v_dot, omega_dot, r, b)
    return (th1_dd, th2_dd, -steer_servo * xs[S.PHI1], -steer_servo * xs[S.PHI2])


def nip_pair_pose(sheet_pose: tuple[float, float, float], mech: MechanismParams
                  ) -> tuple[float, float, float]:
    """Pose of the nip pair on the sheet for a sheet pose (x, y, phi)."""
    x, y, phi = sheet_pose
    return gen.nip_pair_pose(x, y, phi, 0.0, 0.0, 0.0, 0.0, mech.r_mm, mech.b_mm)


@jitable(refcount=False)
def zero_steer_kernel(t, xs, ref, kanayama_kx, wheel_servo, steer_servo, r, b):
    """Wheel accelerations and steering rates for q3 (start).

    The reference posture of the nip pair is that of the sheet reference
    (x_r, y_r, phi_r); its speed v_r follows x_r'.  Lateral and skew terms of
    Kanayama's law are off (K_y = K_phi = 0): the start must track speed only
    (a skew correction there can spin one wheel backwards before q1 takes
    over).  q3 follows the paper's ramp: at the start x_r(0) = x0, so the law
    commands the reference speed.
    """
    pose = gen.nip_pair_pose(xs[S.X], xs[S.Y], xs[S.PHI], 0.0, 0.0, 0.0, 0.0, r, b)
    pose_ref = gen.nip_pair_pose(ref[0], ref[3], ref[6], 0.0, 0.0, 0.0, 0.0, r, b)
    # the nip pair moves on the sheet opposite to the sheet's own motion
    v, omega = kanayama_law(pose, pose_ref, -ref[1], 0.0, kanayama_kx, 0.0, 0.0)
    th1_cmd, th2_cmd = gen.wheels_from_unicycle(v, omega, r, b)
    return (wheel_servo * (th1_cmd - xs[S.THETA1_DOT]), wheel_servo * (th2_cmd - xs[S.THETA2_DOT]),
            -steer_servo * xs[S.PHI1], -steer_servo * xs[S.PHI2])


def zero_steer_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                   mech: MechanismParams) -> np.ndarray:
    """:func:`zero_steer_kernel` with the gains and geometry as parameter objects."""
    return np.array(zero_steer_kernel(t, np.asarray(xs, dtype=float), ref, gains.kanayama_kx,
                                      gains.wheel_servo, gains.steer_servo, mech.r_mm, mech.b_mm))
