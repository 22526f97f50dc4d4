"""The on-board near-optimal planner in Python: ``reference = "onboard"``.

The run-time part is :func:`sheetsteer.planning.onboard_kernel.onboard_plan`,
compiled here with numba (the C library will translate the same kernel); the
tables come from :mod:`sheetsteer.planning.library`.  :func:`plan_onboard` runs
it from a scenario's start pose and says what it did: a table to track, or a
fallback to the paper's reference (outside the library's box, no plan there, or
a plan that would break a limit), named by :class:`OnboardStatus`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from sheetsteer.nips.begin import plan_sheet
from sheetsteer.planning import library as libmod
from sheetsteer.planning.onboard_kernel import OnboardStatus, onboard_plan, table_size
from sheetsteer.scenario import Scenario

_JIT = None
_SHEET_JIT = None
#: the sources the compiled planner is built from (its numba cache is dropped when one changes)
KERNEL_SOURCES = ("planning/onboard.py", "planning/onboard_kernel.py", "nips/begin.py",
                  "control/plan_reference.py", "model/_generated.py")


def _entry(lib, x0, y0, phi0, U, jac, table):
    return onboard_plan(lib, x0, y0, phi0, U, jac, table)


def _sheet_entry(lib, x_target, x0, y0, phi0, U, jac, table):
    return plan_sheet(lib, x_target, x0, y0, phi0, math.inf, U, jac, table)


def _compiled(fn):
    from sheetsteer.jit import Jit, drop_stale_cache

    # numba watches only this file; the kernels are built from these
    drop_stale_cache("onboard", KERNEL_SOURCES, folder="planning")
    return Jit()(fn)


def kernel():
    """The compiled planner ``(lib, x0, y0, phi0, U, jac, table) -> (status, T, worst, shots)``."""
    global _JIT
    if _JIT is None:
        _JIT = _compiled(_entry)
    return _JIT


def sheet_kernel():
    """The compiled planner of a sheet in the library's frame, ``(lib, x_target, x0, y0, phi0,
    U, jac, table) -> (status, T, worst, shots)``: :func:`sheetsteer.nips.begin.plan_sheet`
    with no time budget (what :func:`plan_onboard` runs)."""
    global _SHEET_JIT
    if _SHEET_JIT is None:
        _SHEET_JIT = _compiled(_sheet_entry)
    return _SHEET_JIT


@dataclass(frozen=True)
class OnboardResult:
    """What the on-board planner made of one start pose.

    Attributes
    ----------
    status : OnboardStatus
        PLANNED, or why the paper's reference is used instead.
    table : ndarray or None
        The reference table (:mod:`sheetsteer.control.plan_reference`) when
        PLANNED, else None.
    T_s : float
        The plan's duration [s] (nan unless PLANNED).
    worst_limit_ratio : float
        Largest input, wheel speed or steering angle over its actuator limit.
    shots : int
        Integrations the shooting took.
    compute_s : float
        Wall time of the kernel call [s] (its compilation excluded).
    library_hash : str
        The library's fingerprint hash.
    library : Library or None
        The library planned with (what ``export c`` prints as the C library's tables).
    """

    status: OnboardStatus
    table: np.ndarray | None
    T_s: float
    worst_limit_ratio: float
    shots: int
    compute_s: float
    library_hash: str
    library: libmod.Library | None = field(default=None, repr=False, compare=False)

    @property
    def planned(self) -> bool:
        return self.status is OnboardStatus.PLANNED

    @property
    def travel_mm(self) -> float:
        return float(self.table[3]) * self.T_s if self.planned else math.nan

    def summary(self) -> dict:
        """The summary's ``onboard_*`` entries (``onboard_fallback``: the paper's reference)."""
        return {"onboard_status": self.status.name.lower(), "onboard_fallback": not self.planned,
                "onboard_T_s": self.T_s if self.planned else None,
                "onboard_worst_limit_ratio": self.worst_limit_ratio,
                "onboard_shots": self.shots, "onboard_compute_s": self.compute_s,
                "onboard_library": self.library_hash}


def plan_onboard(sc: Scenario, lib: libmod.Library | None = None,
                 start: tuple[float, float, float] | None = None) -> OnboardResult:
    """Run the on-board planner from ``start`` (default the scenario's start pose).

    Parameters
    ----------
    sc : Scenario
    lib : Library, optional
        Default :func:`sheetsteer.planning.library.load` (built if missing).
    start : (x0 [mm], y0 [mm], phi0 [rad]), optional
        The pose the controller sees at the start.

    On the fly ``lib`` may have been built for another target x (a train's
    nominal sheet, :meth:`Library.check`): the sheet is planned in the
    library's frame, s = :meth:`Library.frame_shift_mm` away, and the table
    carried back (:func:`sheetsteer.nips.begin.plan_sheet`, the kernel the
    sampled loops and the C run at a sheet's begin), so that it starts at the
    start and ends on the scenario's own target; a shift beyond the box's
    reach is ``OUTSIDE_BOX``.  On the fly a plan longer than the scenario's
    ``t_end_s`` (its time budget: on a train, the sheet's own window) is not
    tracked: ``WINDOW`` (the exported C refuses a plan longer than the export's
    ``t_end_s`` the same way).  Rest to rest ``t_end_s`` is only the run's
    length, which a board does not know: the plan is tracked whatever its
    length, so that a run's verdict does not depend on where it ends.

    Raises
    ------
    ConfigError
        When ``lib`` was built for other parameters (:meth:`Library.check`).
    """
    if lib is None:
        lib = libmod.load(sc)
    else:
        lib.check(sc)
    if start is None:
        start = (sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg))
    shift = lib.frame_shift_mm(sc)
    if abs(shift) > lib.x_reach_mm:
        return OnboardResult(OnboardStatus.OUTSIDE_BOX, None, math.nan, 0.0, 0, 0.0,
                             lib.hash, lib)
    n = libmod.N_INTERVALS
    U, jac = np.zeros(4 * n), np.zeros(9)
    table = np.zeros(table_size(n, libmod.PER_INTERVAL))
    fn = sheet_kernel()
    args = (lib.packed, float(sc.x_target_mm), float(start[0]), float(start[1]),
            float(start[2]), U, jac, table)
    if not getattr(fn, "signatures", True):  # compile (or load) first: not the planner's time
        fn(*args)
    t0 = time.perf_counter()
    status, T, worst, shots = fn(*args)
    wall = time.perf_counter() - t0
    st = OnboardStatus(int(status))
    if st is OnboardStatus.PLANNED and lib.on_the_fly and not T <= sc.t_end_s:
        st = OnboardStatus.WINDOW
    planned = st is OnboardStatus.PLANNED
    n_knots = int(table[0]) if planned else 0
    from sheetsteer.control import plan_reference as tab

    out = table[:tab.HEADER + n_knots * tab.N_COLS].copy() if planned else None
    return OnboardResult(st, out, float(T) if planned else math.nan, float(worst), int(shots),
                         wall, lib.hash, lib)


__all__ = ["OnboardResult", "OnboardStatus", "kernel", "plan_onboard", "sheet_kernel"]
