"""Numeric model: array views of the generated functions, and the plant flow.

Every expression comes from :mod:`sheetsteer.model._generated`, printed from
the symbolic derivation in :mod:`sheetsteer.model.symbolic`.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import N_STATE, S


def _args(xs: np.ndarray, mech: MechanismParams) -> tuple[float, ...]:
    return (float(xs[S.X]), float(xs[S.Y]), float(xs[S.PHI]), float(xs[S.THETA1_DOT]),
            float(xs[S.THETA2_DOT]), float(xs[S.PHI1]), float(xs[S.PHI2]), mech.r_mm, mech.b_mm)


def _matrix(name: str, xs: np.ndarray, mech: MechanismParams) -> np.ndarray:
    return np.array(getattr(gen, name)(*_args(xs, mech))).reshape(gen.SHAPES[name])


def sheet_twist(xs: np.ndarray, mech: MechanismParams) -> np.ndarray:
    """(x_dot [mm/s], y_dot [mm/s], phi_dot [rad/s]) of eqs. (17)-(19)."""
    return np.array(gen.sheet_twist(*_args(xs, mech)))


def constraint_error(xs: np.ndarray, mech: MechanismParams) -> float:
    """delta [mm/s] of eq. (23)."""
    return gen.constraint_error(*_args(xs, mech))[0]


def pfaffian_matrix(xs: np.ndarray, mech: MechanismParams) -> np.ndarray:
    """A(p), 4 x 7, of eq. (12) (corrected)."""
    return _matrix("pfaffian_matrix", xs, mech)


def kinematic_basis(xs: np.ndarray, mech: MechanismParams) -> np.ndarray:
    """G(p), 7 x 3, a basis of the null space of A(p)."""
    return _matrix("kinematic_basis", xs, mech)


def decoupling_q1(xs: np.ndarray, mech: MechanismParams) -> tuple[np.ndarray, np.ndarray]:
    """(C1, E1) of eq. (35): (x'', y'', phi'', delta') = C1 + E1 u."""
    return _matrix("drift_q1", xs, mech)[:, 0], _matrix("decoupling_q1", xs, mech)


def decoupling_q2(xs: np.ndarray, mech: MechanismParams) -> tuple[np.ndarray, np.ndarray]:
    """(C2, E2) of eq. (40): (x'', delta') = C2 + E2 (theta1_ddot, theta2_ddot)."""
    return _matrix("drift_q2", xs, mech)[:, 0], _matrix("decoupling_q2", xs, mech)


def q2_conditioning(xs: np.ndarray, mech: MechanismParams) -> float:
    """sin(phi1+phi2) - (y/b) sin(phi1-phi2): det E2 = -(r^2/2) times this."""
    y, p1, p2 = xs[S.Y], xs[S.PHI1], xs[S.PHI2]
    return float(np.sin(p1 + p2) - (y / mech.b_mm) * np.sin(p1 - p2))


@jitable(refcount=False)
def plant_rates_into(xs, u, tw, dx):
    """x_dot of the plant for the sheet twist ``tw`` under inputs u, written into dx.

    The twist is the plant's: eqs. (17)-(19) on the rigid plant
    (:func:`rigid_twist`), the force balance on the compliant one; the rest is
    the integrator chain of the wheels and the steering (as
    :func:`plant_flow_kernel`).
    """
    dx[S.X] = tw[0]
    dx[S.Y] = tw[1]
    dx[S.PHI] = tw[2]
    dx[S.THETA1] = xs[S.THETA1_DOT]
    dx[S.THETA2] = xs[S.THETA2_DOT]
    dx[S.THETA1_DOT] = u[0]
    dx[S.THETA2_DOT] = u[1]
    dx[S.PHI1] = u[2]
    dx[S.PHI2] = u[3]


@jitable
def plant_flow_kernel(xs, u, r, b):
    """x_dot = f(x) + B(x) u of the rigid-contact plant (plain floats; see plant_flow)."""
    dx = np.empty(N_STATE)
    tw = gen.sheet_twist(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                         xs[S.PHI1], xs[S.PHI2], r, b)
    plant_rates_into(xs, u, tw, dx)
    return dx


def plant_flow(t: float, xs: np.ndarray, u: np.ndarray, mech: MechanismParams) -> np.ndarray:
    """Rigid-contact plant x_dot = f(x) + B(x) u (eqs. 29-33).

    Parameters
    ----------
    t : float
        Time [s] (unused: the plant is time invariant).
    xs : ndarray, shape (9,)
        Plant state, see :class:`sheetsteer.model.state.S`.
    u : ndarray, shape (4,)
        (theta1_ddot [rad/s^2], theta2_ddot [rad/s^2], phi1_dot [rad/s], phi2_dot [rad/s]).
    mech : MechanismParams
    """
    return plant_flow_kernel(np.asarray(xs, dtype=float), np.asarray(u, dtype=float),
                             mech.r_mm, mech.b_mm)


@jitable
def spd_solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2):
    """x = A^-1 b for a symmetric positive definite 3 x 3 A (upper triangle a00..a22; LDL^T,
    3 divisions): the Newton steps of the force balance and the acquisition's Gauss-Newton
    steps.  NaNs if A is not positive definite."""
    if not a00 > 0.0:
        return math.nan, math.nan, math.nan
    i0 = 1.0 / a00
    l10 = a01 * i0
    l20 = a02 * i0
    d1 = a11 - l10 * a01
    if not d1 > 0.0:
        return math.nan, math.nan, math.nan
    i1 = 1.0 / d1
    e12 = a12 - l20 * a01
    l21 = e12 * i1
    d2 = a22 - l20 * a02 - l21 * e12
    if not d2 > 0.0:
        return math.nan, math.nan, math.nan
    y1 = b1 - l10 * b0
    x2 = (b2 - l20 * b0 - l21 * y1) / d2
    x1 = y1 * i1 - l21 * x2
    x0 = b0 * i0 - l10 * x1 - l20 * x2
    return x0, x1, x2


@jitable
def spd_solve3_adjugate(a00, a01, a02, a11, a12, a22, b0, b1, b2):
    """:func:`spd_solve3` by the adjugate: one division, against LDL^T's three in a row.

    The force balance's Newton steps, four solves per control period each on the
    sampled loop's chain of dependent operations (a stage's twist is the next stage's
    input), take this shorter chain.  Cramer's rule loses more to rounding on an
    ill-conditioned matrix, which a Newton step tolerates (the balance is judged by its
    net force, evaluated afresh); the acquisition's Gauss-Newton keeps :func:`spd_solve3`.
    NaNs if A is not positive definite (a leading minor <= 0).
    """
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not (a00 > 0.0 and c22 > 0.0 and det > 0.0):
        return math.nan, math.nan, math.nan
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    idet = 1.0 / det
    return ((c00 * b0 + c01 * b1 + c02 * b2) * idet, (c01 * b0 + c11 * b1 + c12 * b2) * idet,
            (c02 * b0 + c12 * b1 + c22 * b2) * idet)
