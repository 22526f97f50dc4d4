"""Event options: how guards are watched and located, one set for every engine.

Both the reference simulator (:func:`sheetsteer.hybrid.simulate_hybrid`) and
the compiled engine take their event constants from :class:`EventOptions`, so
a change of tolerance reaches both through the same object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EventOptions:
    """How crossings of guards and domains are detected and located.

    Parameters
    ----------
    guard_subsamples : int
        Interior points per integrator step at which every monitored function
        is evaluated, besides the step's two ends; 8 catches a guard that is
        crossed and crossed back within one step unless the excursion is
        shorter than 1/9 of the step.
    event_xtol_s : float
        Absolute time tolerance [s] of the root finder; crossings within
        ``10 * event_xtol_s`` of the earliest are simultaneous (priority decides).
    guard_tol : float
        Guards within ``[-guard_tol, guard_tol]`` at a segment start do not fire
        there (they fire when they leave the band), so that a reset landing
        exactly on a guard does not chatter.
    zeno_max_jumps, zeno_window_s : int, float
        More than ``zeno_max_jumps`` jumps within ``zeno_window_s`` of ordinary
        time stop the run with ``ZENO``.
    """

    guard_subsamples: int = 8
    event_xtol_s: float = 1e-13
    guard_tol: float = 1e-12
    zeno_max_jumps: int = 20
    zeno_window_s: float = 1e-6

    def __post_init__(self) -> None:
        if not isinstance(self.guard_subsamples, int) or self.guard_subsamples < 0:
            raise ValueError(f"guard_subsamples must be an integer >= 0, got "
                             f"{self.guard_subsamples!r}")
        if not isinstance(self.zeno_max_jumps, int) or self.zeno_max_jumps < 1:
            raise ValueError(f"zeno_max_jumps must be an integer >= 1, got "
                             f"{self.zeno_max_jumps!r}")
        for name in ("event_xtol_s", "guard_tol", "zeno_window_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


#: the options every engine uses unless told otherwise
DEFAULT_EVENTS = EventOptions()
