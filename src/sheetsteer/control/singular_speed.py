"""Mode q2: linearization on (x, delta) with the steering held (paper §3.2, eqs. 38-42)."""

from __future__ import annotations

import numpy as np

from sheetsteer.control.errors import ControlSingularityError
from sheetsteer.control.gains import GainParams
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S

#: |sin(phi1+phi2) - (y/b) sin(phi1-phi2)| below which E2 is treated as singular
SINGULAR_CONDITIONING = 1e-9


@jitable(refcount=False)
def q2_conditioning_kernel(y, p1, p2, b):
    """sin(phi1+phi2) - (y/b) sin(phi1-phi2); det E2 = -(r^2/2) times this."""
    return np.sin(p1 + p2) - (y / b) * np.sin(p1 - p2)


@jitable(refcount=False)
def singular_speed_kernel(t, xs, ref, k_x, q_x, q_delta, r, b):
    """u2 = E2^-1 (v2 - C2) (eq. 41), steering rates zero.

    v2 = (x_r'' + k_x (x_r' - x') + q_x (x_r - x), -q_delta delta).

    Raises
    ------
    ControlSingularityError
        If det E2 = -(r^2/2)(sin(phi1+phi2) - (y/b) sin(phi1-phi2)) is zero.
    """
    x, y, phi = xs[S.X], xs[S.Y], xs[S.PHI]
    th1d, th2d, p1, p2 = xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2]
    if abs(q2_conditioning_kernel(y, p1, p2, b)) < SINGULAR_CONDITIONING:
        raise ControlSingularityError("q2 decoupling matrix E2 is singular: steering near zero")
    xd = gen.sheet_twist(x, y, phi, th1d, th2d, p1, p2, r, b)[0]
    delta = gen.constraint_error(x, y, phi, th1d, th2d, p1, p2, r, b)[0]
    c2 = gen.drift_q2(x, y, phi, th1d, th2d, p1, p2, r, b)
    w0 = ref[2] + k_x * (ref[1] - xd) + q_x * (ref[0] - x) - c2[0]
    w1 = -q_delta * delta - c2[1]
    e = gen.inverse_decoupling_q2(x, y, phi, th1d, th2d, p1, p2, r, b)  # E2^-1, generated
    acc = (e[0] * w0 + e[1] * w1, e[2] * w0 + e[3] * w1)
    return (acc[0], acc[1], 0.0, 0.0)


@jitable(refcount=False)
def singular_speed_steered_kernel(t, xs, ref, w1, w2, d_ref, d_ref_dot, k_x, q_x, q_delta, r,
                                  b):
    """q2 with the steering moving at given rates (w1, w2) [rad/s] instead of held.

    The outputs (x, delta) of eq. (38) under u = (a1, a2, w1, w2): their
    derivatives are C1 + E1 u (eq. 35) in rows x and delta, and the block of
    E1 on the wheel accelerations is E2, so
    (a1, a2) = E2^-1 (v2 - C2 - E1[(x, delta), steering] (w1, w2)).
    delta tracks ``d_ref`` [mm/s] (its rate ``d_ref_dot``): v2's second entry is
    d_ref_dot + q_delta (d_ref - delta), a plan's own compatibility error as
    :func:`~sheetsteer.control.feedback_linearization.normal_mode_delta_kernel` tracks it.
    With w1 = w2 = d_ref = d_ref_dot = 0 this is :func:`singular_speed_kernel`.

    Raises
    ------
    ControlSingularityError
        If det E2 is zero (as :func:`singular_speed_kernel`).
    """
    x, y, phi = xs[S.X], xs[S.Y], xs[S.PHI]
    th1d, th2d, p1, p2 = xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2]
    if abs(q2_conditioning_kernel(y, p1, p2, b)) < SINGULAR_CONDITIONING:
        raise ControlSingularityError("q2 decoupling matrix E2 is singular: steering near zero")
    xd = gen.sheet_twist(x, y, phi, th1d, th2d, p1, p2, r, b)[0]
    delta = gen.constraint_error(x, y, phi, th1d, th2d, p1, p2, r, b)[0]
    c1 = gen.drift_q1(x, y, phi, th1d, th2d, p1, p2, r, b)
    e1 = gen.decoupling_q1(x, y, phi, th1d, th2d, p1, p2, r, b)  # row-major 4 x 4
    v0 = (ref[2] + k_x * (ref[1] - xd) + q_x * (ref[0] - x) - c1[0]
          - e1[2] * w1 - e1[3] * w2)
    v1 = d_ref_dot + q_delta * (d_ref - delta) - c1[3] - e1[14] * w1 - e1[15] * w2
    # E2 is E1's block on the wheel accelerations; its inverse is generated
    e = gen.inverse_decoupling_q2(x, y, phi, th1d, th2d, p1, p2, r, b)
    acc = (e[0] * v0 + e[1] * v1, e[2] * v0 + e[3] * v1)
    return (acc[0], acc[1], float(w1), float(w2))


def singular_speed_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                       mech: MechanismParams) -> np.ndarray:
    """:func:`singular_speed_kernel` with the gains and geometry as parameter objects."""
    return np.array(singular_speed_kernel(t, np.asarray(xs, dtype=float), ref, gains.k_x,
                                          gains.q_x, gains.q_delta, mech.r_mm, mech.b_mm))
