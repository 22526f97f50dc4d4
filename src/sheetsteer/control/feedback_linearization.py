"""Mode q1: feedback linearization on (x, y, phi, delta) (paper §3.1, eqs. 34-37).

:func:`normal_mode_kernel` is plain float math on arrays (``@jitable``): the
reference engine calls it as Python, the fast engine compiles the same source.
"""

from __future__ import annotations

import numpy as np

from sheetsteer.control.errors import ControlSingularityError
from sheetsteer.control.gains import GainParams
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S

#: |theta1_dot * theta2_dot| [rad^2/s^2] below which E1 is treated as singular
SINGULAR_SPEED_PRODUCT = 1e-12


@jitable(refcount=False)
def normal_mode_kernel(t, xs, ref, k_x, q_x, k_y, q_y, k_phi, q_phi, q_delta, r, b):
    """u1 = E1^-1 (v1 - C1) (eq. 36) with the outer loop of eq. (37).

    v_i = y_di'' + k_i (y_di' - y_i') + q_i (y_di - y_i) for x, y, phi;
    v_4 = -q_delta delta (delta_ref = 0).

    Parameters
    ----------
    t : float
        Time [s].
    xs : ndarray (9,)
        Plant state (:class:`sheetsteer.model.state.S` order).
    ref : tuple of 9 floats
        (x, x', x'', y, y', y'', phi, phi', phi'') of the reference.
    k_x, q_x, k_y, q_y, k_phi, q_phi, q_delta : float
        Gains [1/s], [1/s^2], ..., [1/s].
    r, b : float
        Wheel radius and half nip spacing [mm].

    Returns
    -------
    tuple of 4 floats
        (theta1_ddot, theta2_ddot, phi1_dot, phi2_dot); a tuple, so that the
        compiled law allocates nothing.

    Raises
    ------
    ControlSingularityError
        If a wheel speed is zero: det E1 = r^4 theta1_dot theta2_dot / (2 b).
    """
    return normal_mode_delta_kernel(t, xs, ref, 0.0, 0.0, k_x, q_x, k_y, q_y, k_phi, q_phi,
                                    q_delta, r, b)


@jitable(refcount=False)
def normal_mode_delta_kernel(t, xs, ref, d_ref, d_ref_dot, k_x, q_x, k_y, q_y, k_phi, q_phi,
                             q_delta, r, b):
    """:func:`normal_mode_kernel` with the constraint output tracking a reference delta.

    v_4 = d_ref_dot + q_delta (d_ref - delta) [mm/s^2] instead of -q_delta delta: a plan
    that keeps a compatibility error delta_plan(t) (the on-board planner's blends keep up
    to ``COMPATIBLE_BAND_MM_S``) is then followed with its own delta, so that on the plan
    u is exactly the plan's input; forcing delta to 0 there instead moves the steering off
    the plan's, without bound where a wheel reverses (delta = 0 with theta2_dot -> 0 asks
    theta1_dot sin phi1 / theta2_dot of sin phi2).  d_ref = d_ref_dot = 0 is eq. (36).
    """
    x, y, phi = xs[S.X], xs[S.Y], xs[S.PHI]
    th1d, th2d, p1, p2 = xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2]
    if abs(th1d * th2d) < SINGULAR_SPEED_PRODUCT:
        raise ControlSingularityError("q1 decoupling matrix E1 is singular: a wheel speed is 0")
    xd, yd, pd = gen.sheet_twist(x, y, phi, th1d, th2d, p1, p2, r, b)
    delta = gen.constraint_error(x, y, phi, th1d, th2d, p1, p2, r, b)[0]
    c1 = gen.drift_q1(x, y, phi, th1d, th2d, p1, p2, r, b)
    w0 = ref[2] + k_x * (ref[1] - xd) + q_x * (ref[0] - x) - c1[0]
    w1 = ref[5] + k_y * (ref[4] - yd) + q_y * (ref[3] - y) - c1[1]
    w2 = ref[8] + k_phi * (ref[7] - pd) + q_phi * (ref[6] - phi) - c1[2]
    w3 = d_ref_dot + q_delta * (d_ref - delta) - c1[3]
    # E1^-1 in closed form (generated from the derivation): no linear solve, no allocation
    e = gen.inverse_decoupling_q1(x, y, phi, th1d, th2d, p1, p2, r, b)
    return (e[0] * w0 + e[1] * w1 + e[2] * w2 + e[3] * w3,
            e[4] * w0 + e[5] * w1 + e[6] * w2 + e[7] * w3,
            e[8] * w0 + e[9] * w1 + e[10] * w2 + e[11] * w3,
            e[12] * w0 + e[13] * w1 + e[14] * w2 + e[15] * w3)


def normal_mode_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                    mech: MechanismParams) -> np.ndarray:
    """:func:`normal_mode_kernel` with the gains and geometry as parameter objects."""
    g = gains
    return np.array(normal_mode_kernel(t, np.asarray(xs, dtype=float), ref, g.k_x, g.q_x, g.k_y,
                                       g.q_y, g.k_phi, g.q_phi, g.q_delta, mech.r_mm, mech.b_mm))
