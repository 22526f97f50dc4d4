"""Mode q2: linearization on (x, delta) with the steering held (paper §3.2, eqs. 38-42)."""

from __future__ import annotations

import numpy as np

from sheetsteer.control.errors import ControlSingularityError
from sheetsteer.control.gains import GainParams
from sheetsteer.model import numeric
from sheetsteer.model.params import MechanismParams
from sheetsteer.model.state import S

#: |sin(phi1+phi2) - (y/b) sin(phi1-phi2)| below which E2 is treated as singular
SINGULAR_CONDITIONING = 1e-9


def singular_speed_law(t: float, xs: np.ndarray, ref: tuple, gains: GainParams,
                       mech: MechanismParams) -> np.ndarray:
    """u2 = E2^-1 (v2 - C2) (eq. 41), steering rates zero.

    v2 = (x_r'' + k_x (x_r' - x') + q_x (x_r - x), -q_delta delta).

    Raises
    ------
    ControlSingularityError
        If det E2 = -(r^2/2)(sin(phi1+phi2) - (y/b) sin(phi1-phi2)) is zero.
    """
    cond = numeric.q2_conditioning(xs, mech)
    if abs(cond) < SINGULAR_CONDITIONING:
        raise ControlSingularityError(
            f"q2 decoupling matrix E2 is singular at t={t:.6g} s: "
            f"sin(phi1+phi2) - (y/b) sin(phi1-phi2) = {cond:.3g}")
    xr, xr_d, xr_dd = ref[0], ref[1], ref[2]
    xd = numeric.sheet_twist(xs, mech)[0]
    delta = numeric.constraint_error(xs, mech)
    v = np.array([xr_dd + gains.k_x * (xr_d - xd) + gains.q_x * (xr - xs[S.X]),
                  -gains.q_delta * delta])
    C2, E2 = numeric.decoupling_q2(xs, mech)
    acc = np.linalg.solve(E2, v - C2)
    return np.array([acc[0], acc[1], 0.0, 0.0])
