"""What the controller does on a board around the control laws: the start, bad values, waiting.

``@jitable`` kernels that :mod:`sheetsteer.export.c` translates into
``sheetsteer_controller.c`` (issue 18, items 1 and 4), so that the C runs this
very code; the sampled loops
run :func:`pose_plausible` and :func:`wait_command` too, before a sheet begins:

* :func:`~sheetsteer.nips.begin.sheet_reference` (imported here; it lives in
  :mod:`sheetsteer.nips.begin`, which the sampled loops run too): the per-sheet entries
  of the packed parameters for a sheet that starts at a pose;
* :func:`screen_measurement`: each slot of ``meas[]`` checked (finite, in its
  range; the pose as one by :func:`pose_plausible`, the start rule of the
  scenario), a bad slot held (the pose) or coasted on the held command (the
  wheel speeds and steering angles), and the age of the oldest good value;
* :func:`safe_command`: what a controller that cannot go on commands: the
  wheels servoed to the process speed (to rest for a rest-to-rest maneuver),
  the steering to zero, within stated acceleration and rate bounds;
* :func:`wait_command`: the two above at a sample before the sheet has begun (the
  sampled loops run it too, while the acquisition has not handed over).

The board parameters are packed in ``BP_*`` order (:func:`board_defaults`).
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model.ranges import RANGES, nip_margin_mm
from sheetsteer.nips.automaton import P
from sheetsteer.nips.begin import sheet_reference

#: slots of ``meas[]``: x, y, phi, then the actuator states theta1', theta2', phi1, phi2,
#: of which slot N_POSE + j is driven by command j (theta1'', theta2'', phi1', phi2')
N_MEAS = 7
N_POSE = 3
#: the pose's skew bounds of a plausible pose [deg]: the start skew's (open) range
PHI_LO_DEG = RANGES["phi0_deg"].lo
PHI_HI_DEG = RANGES["phi0_deg"].hi

#: the board parameters, packed in this order (``sheetsteer_controller.bp``)
(BP_WHEEL_MAX, BP_STEER_MAX, BP_TIMEOUT, BP_SAFE_ACCEL, BP_SAFE_STEER_RATE, BP_SHEET_LENGTH,
 BP_SHEET_WIDTH) = range(7)
N_BOARD = 7
#: a measured wheel speed or steering angle is in range up to this factor of the plant's
#: limit (the plant cannot exceed it; the margin covers noise and quantization)
MEAS_MARGIN = 1.25
#: default of meas_timeout_s [s]: ten samples at 2 kHz
MEAS_TIMEOUT_S = 5e-3


def board_defaults(sc) -> np.ndarray:
    """The board parameters of scenario ``sc``, in ``BP_*`` order (mm, rad, s).

    The measurement bounds are :data:`MEAS_MARGIN` times the plant's wheel-speed and
    steering limits; the safe command's bounds are the plant's wheel-acceleration and
    steering-rate limits, so that it can be followed; the sheet's size is the scenario's.
    """
    act = sc.actuators
    out = np.empty(N_BOARD)
    out[BP_WHEEL_MAX] = MEAS_MARGIN * act.wheel_speed_limit_rad_s
    out[BP_STEER_MAX] = MEAS_MARGIN * math.radians(act.steer_limit_deg)
    out[BP_TIMEOUT] = MEAS_TIMEOUT_S
    out[BP_SAFE_ACCEL] = act.wheel_accel_limit_rad_s2
    out[BP_SAFE_STEER_RATE] = math.radians(act.steer_rate_limit_deg_s)
    out[BP_SHEET_LENGTH] = sc.sheet_length_mm
    out[BP_SHEET_WIDTH] = sc.sheet_width_mm
    return out


@jitable
def pose_plausible(x, y, phi, b, sheet_length, sheet_width):
    """1.0 if (x, y [mm], phi [rad]) is a pose the scenario accepts as a start, else 0.0.

    That is: finite, the skew inside the start skew's open range of
    :data:`sheetsteer.model.ranges.RANGES` (+-45 deg), and both nips (0, +-b) under the
    sheet at least NIP_MARGIN_MM inside its edges (the rule
    :func:`sheetsteer.model.ranges.nip_margin_mm` >= 0 of the scenario's start).
    """
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(phi)):
        return 0.0
    phi_deg = math.degrees(phi)
    if not PHI_LO_DEG < phi_deg < PHI_HI_DEG:
        return 0.0
    if nip_margin_mm(x, y, phi_deg, b, sheet_length, sheet_width) < 0.0:
        return 0.0
    if nip_margin_mm(x, y, phi_deg, -b, sheet_length, sheet_width) < 0.0:
        return 0.0
    return 1.0


@jitable
def screen_measurement(t, dt, meas, u, p, bp, held, t_good):
    """Screen one sample's measurements into ``held``, the values the laws then read.

    ``meas``: the 7 slots (x, y [mm], phi [rad], theta1', theta2' [rad/s], phi1, phi2
    [rad]); ``u``: the command held since the last sample, ``dt`` [s] ago; ``p`` the
    packed parameters (b), ``bp`` the board parameters.  A slot is bad when it is not
    finite or out of range: the pose (x, y, phi) as one, by :func:`pose_plausible`; a
    wheel speed beyond ``bp[BP_WHEEL_MAX]``; a steering angle beyond
    ``bp[BP_STEER_MAX]``.  A good slot is copied into ``held`` and its time ``t`` into
    ``t_good``; a bad one keeps its held value, the actuator slots advanced by their
    command over ``dt`` (coasting: speed += acceleration dt, angle += rate dt).

    Returns (the bad slots as a bit mask, bit k for slot k; the largest age
    t - t_good [s] over the slots).
    """
    mask = 0.0
    if pose_plausible(meas[0], meas[1], meas[2], p[P.B], bp[BP_SHEET_LENGTH],
                      bp[BP_SHEET_WIDTH]) > 0.5:
        for k in range(N_POSE):
            held[k] = meas[k]
            t_good[k] = t
    else:
        mask = 7.0
    bit = 8.0
    for j in range(N_MEAS - N_POSE):
        k = N_POSE + j
        lim = bp[BP_WHEEL_MAX] if j < 2 else bp[BP_STEER_MAX]
        v = meas[k]
        if math.isfinite(v) and abs(v) <= lim:
            held[k] = v
            t_good[k] = t
        else:
            held[k] = held[k] + dt * u[j]
            mask += bit
        bit = 2.0 * bit
    age = 0.0
    for k in range(N_MEAS):
        age = max(age, t - t_good[k])
    return mask, age


@jitable
def safe_wheel_speed(speed, r):
    """The wheel speed [rad/s] that carries the sheet at the process speed ``speed``
    [mm/s] (0 at rest) on wheels of radius ``r`` [mm]: the safe command's, and the wheels'
    state before a sheet's first wheel-speed reading."""
    return speed / r


@jitable
def safe_command(held, speed, r, wheel_servo, steer_servo, bp):
    """The safe command (theta1'', theta2'' [rad/s^2], phi1', phi2' [rad/s]).

    Each wheel servoed to the safe speed ``speed / r`` (``speed`` the process speed
    [mm/s], 0 at rest: the wheels stop) at ``wheel_servo``, its acceleration within
    +-``bp[BP_SAFE_ACCEL]``; each steering angle servoed to zero at ``steer_servo``, its
    rate within +-``bp[BP_SAFE_STEER_RATE]``.  ``held``: what the laws read
    (:func:`screen_measurement`).
    """
    w = safe_wheel_speed(speed, r)
    a_max = bp[BP_SAFE_ACCEL]
    s_max = bp[BP_SAFE_STEER_RATE]
    a1 = max(-a_max, min(a_max, -wheel_servo * (held[N_POSE] - w)))
    a2 = max(-a_max, min(a_max, -wheel_servo * (held[N_POSE + 1] - w)))
    r1 = max(-s_max, min(s_max, -steer_servo * held[N_POSE + 2]))
    r2 = max(-s_max, min(s_max, -steer_servo * held[N_POSE + 3]))
    return a1, a2, r1, r2


@jitable
def wait_command(t, dt, meas, u, p, bp, held, t_good):
    """What the controller commands at a sample before its sheet has begun (no pose to
    begin from yet: under edge sensing the acquisition has not handed over, or the pose
    is bad): ``meas`` screened into ``held`` (:func:`screen_measurement`, with ``t``, ``dt``,
    ``u``, ``t_good`` as there), then the :func:`safe_command` of the situation on it: on
    the fly the wheels servoed to the process speed ``p[P.REF + 9]`` / r, at rest to
    zero, the steering to zero.  The C library's step and both sampled loops run this.

    Returns (theta1'', theta2'' [rad/s^2], phi1', phi2' [rad/s], the bad slots' mask).
    """
    mask, _age = screen_measurement(t, dt, meas, u, p, bp, held, t_good)
    a1, a2, r1, r2 = safe_command(held, p[P.REF + 9], p[P.R], p[P.WHEEL_SERVO],
                                  p[P.STEER_SERVO], bp)
    return a1, a2, r1, r2, mask


__all__ = ["BP_SAFE_ACCEL", "BP_SAFE_STEER_RATE", "BP_SHEET_LENGTH", "BP_SHEET_WIDTH",
           "BP_STEER_MAX", "BP_TIMEOUT", "BP_WHEEL_MAX", "MEAS_MARGIN", "MEAS_TIMEOUT_S",
           "N_BOARD", "N_MEAS", "N_POSE", "board_defaults", "pose_plausible", "safe_command",
           "safe_wheel_speed", "screen_measurement", "sheet_reference", "wait_command"]
