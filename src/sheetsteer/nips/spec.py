"""The one "within spec" rule, for rest-to-rest and on-the-fly maneuvers.

A maneuver is within spec at an instant when every final limit of
:class:`sheetsteer.scenario.SpecParams` holds:

* rest to rest: |x - x_T|, |y - y_T| <= pos_tol, |phi - phi_T| <= phi_tol,
  both wheel speeds <= speed_tol, both steering angles <= steer_tol;
* on the fly (process speed v > 0): the sheet keeps moving, so the limits are
  on y, phi and the steering, and on the timing error x - (x_T + v t)
  instead of x; the wheel speeds are free.

The rule is written once, as plain-float kernels on a packed vector (see
:func:`pack_spec`), so the compiled engine, the reference engine's result and
the sampled loop all judge a run by the same code.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model.state import S

#: indices into the packed spec vector
X_T, Y_T, PHI_T, POS_TOL, PHI_TOL_DEG, SPEED_TOL, STEER_TOL_DEG, SPEED = range(8)
N_SPEC = 8


def pack_spec(x_target_mm: float, y_target_mm: float, phi_target_rad: float,
              pos_tol_mm: float, phi_tol_deg: float, speed_tol_rad_s: float,
              steer_tol_deg: float, process_speed_mm_s: float = 0.0) -> np.ndarray:
    """The spec vector the kernels read (targets, the four tolerances, process speed)."""
    return np.array([x_target_mm, y_target_mm, phi_target_rad, pos_tol_mm, phi_tol_deg,
                     speed_tol_rad_s, steer_tol_deg, process_speed_mm_s], dtype=float)


@jitable(refcount=False)
def registered(x, spec):
    """Lateral and skew errors within the position and skew limits."""
    return (abs(x[S.Y] - spec[Y_T]) <= spec[POS_TOL]
            and math.degrees(abs(x[S.PHI] - spec[PHI_T])) <= spec[PHI_TOL_DEG])


@jitable(refcount=False)
def schedule_error(t, x, spec):
    """x - (x_T + v t) [mm]: the timing error on the fly, the x error at rest (v = 0)."""
    return x[S.X] - (spec[X_T] + spec[SPEED] * t)


@jitable(refcount=False)
def within_spec(t, x, spec):
    """Every final limit holds at (t, x) (see the module doc)."""
    if not registered(x, spec):
        return False
    if abs(schedule_error(t, x, spec)) > spec[POS_TOL]:
        return False
    if math.degrees(max(abs(x[S.PHI1]), abs(x[S.PHI2]))) > spec[STEER_TOL_DEG]:
        return False
    if spec[SPEED] > 0.0:
        return True
    return max(abs(x[S.THETA1_DOT]), abs(x[S.THETA2_DOT])) <= spec[SPEED_TOL]


@jitable(refcount=False)
def spec_margin(t, x, spec):
    """min over the final limits of (limit - |error|), in the state's own units.

    Positions [mm], angles [rad], wheel speeds [rad/s]; each error moves by at
    most as much as the state components it is made of (1 for positions, wheel
    speeds and steering; the skew limit is in degrees, converted here).  So if
    every state component moves by at most B from (t, x), :func:`within_spec`
    keeps its value wherever |spec_margin| > B (at rest: the timing error on
    the fly also moves with t).
    """
    m = min(spec[POS_TOL] - abs(x[S.Y] - spec[Y_T]),
            math.radians(spec[PHI_TOL_DEG]) - abs(x[S.PHI] - spec[PHI_T]),
            spec[POS_TOL] - abs(schedule_error(t, x, spec)),
            math.radians(spec[STEER_TOL_DEG]) - max(abs(x[S.PHI1]), abs(x[S.PHI2])))
    if spec[SPEED] > 0.0:
        return m
    return min(m, spec[SPEED_TOL] - max(abs(x[S.THETA1_DOT]), abs(x[S.THETA2_DOT])))


@jitable(refcount=False)
def within_spec_box(t, lo, hi, spec, best, worst):
    """+1 if every state in the box [lo, hi] is within spec at t, -1 if none is, 0 if unknown.

    Each final limit bounds the distance of its own state components from
    their targets (y, phi, x or the timing error, the steering angles, the
    wheel speeds: targets y_T, phi_T, x_T and 0), and holds less as that
    distance grows.  So the box is wholly within spec exactly when its worst
    corner is (each component at its end farther from the target), and wholly
    outside when even its best point (each component nearest its target)
    fails one limit.  ``best`` and ``worst`` are work arrays of the state's
    length.  On the fly the timing target moves with t: 0.
    """
    if spec[SPEED] > 0.0:
        return 0
    for i in range(lo.shape[0]):
        c = 0.0
        if i == S.X:
            c = spec[X_T]
        elif i == S.Y:
            c = spec[Y_T]
        elif i == S.PHI:
            c = spec[PHI_T]
        worst[i] = lo[i] if c - lo[i] > hi[i] - c else hi[i]
        best[i] = min(max(c, lo[i]), hi[i])
    if within_spec(t, worst, spec):
        return 1
    if not within_spec(t, best, spec):
        return -1
    return 0
