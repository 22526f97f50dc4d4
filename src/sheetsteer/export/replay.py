"""``replay.c``: the C controller driven by a recorded ``samples.csv``.

``replay samples.csv`` (or ``-`` for standard input) writes to standard output
a CSV with the input's header: ``t_s`` and the measurement columns (and any
other column) copied as they are, ``mode`` and the ``cmd_...`` columns
recomputed by the C controller from the ``meas_...`` columns.  The column
names and units are :data:`sheetsteer.result.SAMPLE_COLUMNS` and
:data:`~sheetsteer.result.SAMPLE_SCALES` (the file's units: mm, deg, rad/s).
It is the only file of the export with a ``main``, and the only one that
uses ``<stdio.h>``.
"""

from __future__ import annotations

import math

from sheetsteer.estimation.raw import RAW_COLUMNS
from sheetsteer.export import template
from sheetsteer.result import ESTIMATE_COLUMNS, SAMPLE_COLUMNS, SAMPLE_SCALES


def replay_source() -> str:
    """The text of replay.c: templates/replay.c with the sample columns and their units."""
    meas = [c for c in SAMPLE_COLUMNS if c.startswith("meas_")]
    cmd = [c for c in SAMPLE_COLUMNS if c.startswith("cmd_")]
    scales = dict(zip(SAMPLE_COLUMNS[2:], SAMPLE_SCALES, strict=True))
    q = ", ".join
    return template.fill("replay.c", MEAS_COLS=q(f'"{c}"' for c in meas),
                         MEAS_SCALE=q(repr(scales[c]) for c in meas),
                         CMD_COLS=q(f'"{c}"' for c in cmd),
                         CMD_SCALE=q(repr(scales[c]) for c in cmd),
                         RAW_COLS=q(f'"{c}"' for c in RAW_COLUMNS),
                         EST_COLS=q(f'"{c}"' for c in ESTIMATE_COLUMNS[:3]),
                         EST_SCALE=q(repr(v) for v in (1.0, 1.0, math.degrees(1.0))))


__all__ = ["replay_source"]
