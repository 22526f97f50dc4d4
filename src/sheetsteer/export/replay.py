"""``replay.c``: the C controller driven by a recorded ``samples.csv``.

``replay samples.csv`` (or ``-`` for standard input) writes to standard output
a CSV with the input's header: ``t_s`` and the measurement columns (and any
other column) copied as they are, ``mode`` and the ``cmd_...`` columns
recomputed by the C controller from the ``meas_...`` columns.  The column
names and units are :data:`sheetsteer.result.SAMPLE_COLUMNS` and
:data:`~sheetsteer.result.SAMPLE_SCALES` (the file's units: mm, deg, rad/s).
It is the only file of the export with a ``main``, and the only one that
uses ``<stdio.h>``.  It reports on standard error how many samples had each status of
:data:`STATUS_REPORT` (a bad time, a bad measurement, the safe stop, ...), with the line
of the first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sheetsteer.estimation.raw import RAW_COLUMNS
from sheetsteer.export import template
from sheetsteer.result import ESTIMATE_COLUMNS, SAMPLE_COLUMNS, SAMPLE_SCALES

#: what replay.c says on stderr of the samples of each status (``sheetsteer_step``'s); OK
#: and ACQUIRING (on the fly, the wait for the acquisition's hand-over) say nothing
STATUS_REPORT = {
    "SINGULAR": "with a singular law (SHEETSTEER_SINGULAR: the last command held)",
    "MAX_JUMPS": "beyond max_jumps switches (SHEETSTEER_MAX_JUMPS)",
    "ZENO": "with Zeno switching (SHEETSTEER_ZENO)",
    "BAD_MEASUREMENT": "with a bad measurement (SHEETSTEER_BAD_MEASUREMENT: treated as "
                       "missing)",
    "SAFE_STOP": "on the safe command (SHEETSTEER_SAFE_STOP)",
    "BAD_TIME": "refused for a time that does not advance (SHEETSTEER_BAD_TIME: the "
                "controller unchanged, the last command repeated)",
}


def replay_source(status: Sequence[str]) -> str:
    """The text of replay.c: templates/replay.c with the sample columns and their units.

    ``status`` is the controller's status names in code order
    (:data:`sheetsteer.export.c.STATUS`, which the caller hands, so that this module
    does not import the one that includes its source).
    """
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
                         EST_SCALE=q(repr(v) for v in (1.0, 1.0, math.degrees(1.0))),
                         N_STATUS=len(status),
                         STATUS_TEXT=q(f'"{STATUS_REPORT.get(n, "")}"' for n in status))


__all__ = ["STATUS_REPORT", "replay_source"]
