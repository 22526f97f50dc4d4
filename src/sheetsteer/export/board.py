"""The board's kernels as the C export reads them: :mod:`sheetsteer.nips.board`.

They live in :mod:`sheetsteer.nips.board` since the sampled loops run them too (the wait
before a sheet begins, the start rule), and a lower layer may not import the export; this
module keeps the name :mod:`sheetsteer.export.c` and the C tests use.
"""

from __future__ import annotations

from sheetsteer.nips.board import (
    BP_SAFE_ACCEL,
    BP_SAFE_STEER_RATE,
    BP_SHEET_LENGTH,
    BP_SHEET_WIDTH,
    BP_STEER_MAX,
    BP_TIMEOUT,
    BP_WHEEL_MAX,
    MEAS_MARGIN,
    MEAS_TIMEOUT_S,
    N_BOARD,
    N_MEAS,
    N_POSE,
    PHI_HI_DEG,
    PHI_LO_DEG,
    board_defaults,
    pose_plausible,
    safe_command,
    safe_wheel_speed,
    screen_measurement,
    sheet_reference,
    wait_command,
)

__all__ = ["BP_SAFE_ACCEL", "BP_SAFE_STEER_RATE", "BP_SHEET_LENGTH", "BP_SHEET_WIDTH",
           "BP_STEER_MAX", "BP_TIMEOUT", "BP_WHEEL_MAX", "MEAS_MARGIN", "MEAS_TIMEOUT_S",
           "N_BOARD", "N_MEAS", "N_POSE", "PHI_HI_DEG", "PHI_LO_DEG", "board_defaults",
           "pose_plausible", "safe_command", "safe_wheel_speed", "screen_measurement",
           "sheet_reference", "wait_command"]
