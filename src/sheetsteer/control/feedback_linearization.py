"""Mode q1: feedback linearization on (x, y, phi, delta) (paper §3.1, eqs. 34-37)."""

from __future__ import annotations

import numpy as np

from sheetsteer.control.errors import ControlSingularityError
from sheetsteer.control.gains import GainParams
from sheetsteer.model import numeric
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S

#: |theta1_dot * theta2_dot| [rad^2/s^2] below which E1 is treated as singular
SINGULAR_SPEED_PRODUCT = 1e-12


def outer_loop_q1(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                  mech: MechanismParams) -> np.ndarray:
    """Desired (x'', y'', phi'', delta') v1 of eq. (37).

    v_i = y_di'' + k_i (y_di' - y_i') + q_i (y_di - y_i) for x, y, phi and
    v_4 = -q_delta delta (delta_ref = 0).
    """
    xr, xr_d, xr_dd, yr, yr_d, yr_dd, pr, pr_d, pr_dd = ref
    xd, yd, pd = numeric.sheet_twist(xs, mech)
    delta = numeric.constraint_error(xs, mech)
    return np.array([
        xr_dd + gains.k_x * (xr_d - xd) + gains.q_x * (xr - xs[S.X]),
        yr_dd + gains.k_y * (yr_d - yd) + gains.q_y * (yr - xs[S.Y]),
        pr_dd + gains.k_phi * (pr_d - pd) + gains.q_phi * (pr - xs[S.PHI]),
        -gains.q_delta * delta,
    ])


def normal_mode_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                    mech: MechanismParams) -> np.ndarray:
    """u1 = E1^-1 (v1 - C1) (eq. 36).

    Parameters
    ----------
    t : float
        Time [s].
    xs : ndarray (9,)
        Plant state.
    ref : tuple
        ``Reference.at(t)``.
    gains, mech
        Gains and mechanism.

    Returns
    -------
    ndarray (4,)
        (theta1_ddot, theta2_ddot, phi1_dot, phi2_dot).

    Raises
    ------
    ControlSingularityError
        If a wheel speed is zero: det E1 = r^4 theta1_dot theta2_dot / (2 b).
    """
    if abs(xs[S.THETA1_DOT] * xs[S.THETA2_DOT]) < SINGULAR_SPEED_PRODUCT:
        raise ControlSingularityError(
            f"q1 decoupling matrix E1 is singular at t={t:.6g} s: "
            f"theta1_dot={xs[S.THETA1_DOT]:.3g}, theta2_dot={xs[S.THETA2_DOT]:.3g} rad/s")
    C1, E1 = numeric.decoupling_q1(xs, mech)
    v = outer_loop_q1(t, xs, ref, gains, mech)
    return np.linalg.solve(E1, v - C1)
