"""Modes q3 and q4: Kanayama's tracking law with the steering at zero (paper §3.3).

With both nips steered straight the sheet obeys eqs. (17)-(19) at
phi1 = phi2 = 0; seen from the sheet, the nip pair then drives on it exactly
as a differential-drive robot drives on the floor (a unicycle, derived in
:func:`sheetsteer.model.symbolic.nip_pair_unicycle`).  Kanayama's law
(eq. 46) is applied to that unicycle, where its stability proof holds, and its
velocity commands are turned into wheel accelerations by a speed servo.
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


def nip_pair_pose(sheet_pose: tuple[float, float, float], mech: MechanismParams
                  ) -> tuple[float, float, float]:
    """Pose of the nip pair on the sheet for a sheet pose (x, y, phi)."""
    x, y, phi = sheet_pose
    return gen.nip_pair_pose(x, y, phi, 0.0, 0.0, 0.0, 0.0, mech.r_mm, mech.b_mm)


@jitable
def zero_steer_kernel(t, xs, ref, kanayama_kx, wheel_servo, steer_servo, r, b):
    """Wheel accelerations and steering rates for q3 (start) and q4 (final approach).

    The reference posture of the nip pair is that of the sheet reference
    (x_r, y_r, phi_r); its speed v_r follows x_r'.  Lateral and skew terms of
    Kanayama's law are off (K_y = K_phi = 0): in q3 because the start must
    track speed only (a skew correction there can spin one wheel backwards
    before q1 takes over), and in q4 because the reference is at rest
    (v_r = 0 makes them vanish anyway).  q3 follows the paper's ramp: at the
    start x_r(0) = x0, so the law commands the reference speed.
    """
    pose = gen.nip_pair_pose(xs[S.X], xs[S.Y], xs[S.PHI], 0.0, 0.0, 0.0, 0.0, r, b)
    pose_ref = gen.nip_pair_pose(ref[0], ref[3], ref[6], 0.0, 0.0, 0.0, 0.0, r, b)
    # the nip pair moves on the sheet opposite to the sheet's own motion
    v, omega = kanayama_law(pose, pose_ref, -ref[1], 0.0, kanayama_kx, 0.0, 0.0)
    th1_cmd, th2_cmd = gen.wheels_from_unicycle(v, omega, r, b)
    u = np.empty(4)
    u[0] = wheel_servo * (th1_cmd - xs[S.THETA1_DOT])
    u[1] = wheel_servo * (th2_cmd - xs[S.THETA2_DOT])
    u[2] = -steer_servo * xs[S.PHI1]
    u[3] = -steer_servo * xs[S.PHI2]
    return u


def zero_steer_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                   mech: MechanismParams) -> np.ndarray:
    """:func:`zero_steer_kernel` with the gains and geometry as parameter objects."""
    return zero_steer_kernel(t, np.asarray(xs, dtype=float), ref, gains.kanayama_kx,
                             gains.wheel_servo, gains.steer_servo, mech.r_mm, mech.b_mm)
