"""State layout of the steerable-nips plant.

The minimal state of the dynamic model (paper §2.5 with its redundant entries
x_dot, y_dot, phi_dot and delta removed; those are outputs, see
:mod:`sheetsteer.model.numeric`).  Internal units: mm, rad, s.
"""

from __future__ import annotations

from enum import IntEnum


class S(IntEnum):
    """Named indices into the plant state vector."""

    X = 0  #: longitudinal position of the sheet's reference point [mm]
    Y = 1  #: lateral position [mm]
    PHI = 2  #: skew [rad]
    THETA1 = 3  #: wheel 1 angle [rad]
    THETA2 = 4  #: wheel 2 angle [rad]
    THETA1_DOT = 5  #: wheel 1 speed [rad/s]
    THETA2_DOT = 6  #: wheel 2 speed [rad/s]
    PHI1 = 7  #: steering angle of nip 1 [rad]
    PHI2 = 8  #: steering angle of nip 2 [rad]


STATE_LABELS: tuple[str, ...] = tuple(m.name.lower() for m in S)
STATE_UNITS: tuple[str, ...] = ("mm", "mm", "rad", "rad", "rad", "rad/s", "rad/s", "rad", "rad")
N_STATE = len(S)
#: the entries a sampled controller measures (the wheel angles are not read by any law)
MEASURED: tuple[int, ...] = tuple(int(i) for i in (S.X, S.Y, S.PHI, S.THETA1_DOT,
                                                   S.THETA2_DOT, S.PHI1, S.PHI2))

#: inputs u = (theta1_ddot [rad/s^2], theta2_ddot [rad/s^2], phi1_dot [rad/s], phi2_dot [rad/s])
INPUT_LABELS: tuple[str, ...] = ("theta1_ddot", "theta2_ddot", "phi1_dot", "phi2_dot")
