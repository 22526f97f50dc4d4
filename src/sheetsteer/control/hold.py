"""Mode q5: the registered sheet held at rest (the hold after q4's approach).

Why a mode of its own
---------------------
q4 (:mod:`sheetsteer.control.kanayama`) is an approach: a common-mode speed servo of
16/s and a turn servo of 100/s, fed by the controller's wheel-speed reading.  Under
edge sensing that reading is the filter's estimate, and with ordinary encoders it is
poor at rest: one count is 2 pi r / counts of travel (15 um at 4,096 counts and
r = 10 mm), so the filter's wheel speed is off by 0.019-0.033 rad/s RMS at 4,096-1,024
counts, decorrelating within a few milliseconds.  q4 passes that error to the wheels:
its 100/s turn servo moves the true wheels by about sqrt(k T / 2) of it (k T = 0.05
at 2 kHz), 0.003-0.006 rad/s RMS, with peaks of 0.013-0.04 rad/s, above the
0.01 rad/s at-rest limit, for as long as q4 runs.

The actuators take wheel *accelerations*: a zero command holds whatever speed the
wheel has, for ever, and the sheet creeps at r times it.  So the hold cannot just
stop commanding: the controller's estimate of the speed it would stop from is the
very thing that is wrong by 0.02-0.03 rad/s, and any speed left moves the sheet
(0.005 rad/s is 50 um/s: out of a 0.05 mm spec in one second).  What the controller
does measure well is the pose (the edge sensors, about 1 um and 0.001 deg RMS).

The law
-------
q5 stops the wheels with a slow speed servo and anchors the stop to the target pose,
in the nip pair's common (v, speed on the sheet) and differential (omega, turn rate)
modes, as q4 does (:func:`~sheetsteer.control.kanayama.approach_errors`), but with one
bandwidth ``a`` (``hold_servo``) and one pose gain ``K`` (``hold_pose_gain``) for both:

    v'     = a (K x_e - v),
    omega' = a (-K sin(th~) - omega),

each wheel's acceleration then clamped to +- ``hold_accel_rad_s2``, the steering
driven to zero (``steer_servo``).  With exact readings the error obeys
e'' + a e' + a K e = 0; a = 4 K is a double pole at -2 K (-2/s by default):

    e(t) = (e0 + (e0' + 2 K e0) t) exp(-2 K t),

so from rest the stop neither overshoots nor rings, and the wheel speeds fall with
it, below the at-rest limit for good.  Sampled at T (zero-order hold), the speed
loop alone (K = 0) is w[n+1] = (1 - a T) w[n] exactly: a geometric stop, the
controller's reading brought to zero at rate a, with no travel target.

What the slow servo buys: the estimate's error e enters as w' = -a (w + e), so for
an error that decorrelates within a period the true wheel keeps about sqrt(a T / 2) of
it (3 % at a = 4/s and 2 kHz, against 16 % under q4's 100/s turn servo); the yield
and the wheels' peaks are measured by ``benchmarks/bench_hold.py``.  The pose term keeps
what the estimate's error would integrate into travel (tens of um and mdeg over seconds
at 1,024 counts, on recorded q4 runs) anchored to the target the edge sensors see; a
weaker anchor (a = 2/s, K = 0.5/s) let the pose wander far enough to leave the hold.
It cannot move y at rest (nor can q4): the lateral error is what q4 left.
"""

from __future__ import annotations

import math

from sheetsteer.control.kanayama import approach_errors, unicycle_speeds
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.state import S


@jitable(refcount=False)
def hold_kernel(t, xs, target, servo, pose_gain, accel_max, steer_servo, r, b):
    """Wheel accelerations [rad/s^2] and steering rates [rad/s] of q5 (module doc).

    Parameters
    ----------
    t : float
        Time [s] (the law does not depend on it).
    xs : array
        The controller's view of the plant state (:class:`~sheetsteer.model.state.S`).
    target : (x, y, phi)
        The target pose [mm, mm, rad].
    servo, pose_gain : float
        The hold's speed bandwidth a and pose gain K [1/s]; K = 0 is the plain stop.
    accel_max : float
        Largest wheel acceleration the hold commands [rad/s^2] (> 0).
    steer_servo : float
        Bandwidth [1/s] driving the steering to zero.
    r, b : float
        Wheel radius and half nip spacing [mm].

    Returns
    -------
    (th1_dd, th2_dd, phi1_dot, phi2_dot)
    """
    x_e, y_t, th_t = approach_errors(xs, target, r, b)
    v, omega = unicycle_speeds(xs, r, b)
    v_dot = servo * (pose_gain * x_e - v)
    omega_dot = servo * (-pose_gain * math.sin(th_t) - omega)
    a1, a2 = gen.wheels_from_unicycle(v_dot, omega_dot, r, b)
    return (min(max(a1, -accel_max), accel_max), min(max(a2, -accel_max), accel_max),
            -steer_servo * xs[S.PHI1], -steer_servo * xs[S.PHI2])
