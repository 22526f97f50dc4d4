"""A sheet's start: its reference built from the controller's own view of its start pose.

The one rule the C library (``sheetsteer_begin_sheet``, or the step after
``sheetsteer_init`` / ``sheetsteer_reset`` that begins the sheet: :mod:`sheetsteer.export.c`
translates :func:`sheet_reference`, :func:`schedule_target`, :func:`awaits_hand_over`,
:func:`plan_sheet` and :func:`sheetsteer.nips.board.wait_command`) and the sampled loops
(:mod:`sheetsteer.engines.python_loop`, :mod:`sheetsteer.engines.compiled_loop`:
:func:`begin_sheet`) run, so that a simulated sheet begins as a board begins it: from
what the controller sees, not from the scenario's true start.

* :func:`sheet_reference`: the per-sheet entries of the packed parameters for a sheet
  that starts at a pose, by :func:`sheetsteer.control.references.reference_fields` (the
  computation of :meth:`Reference.build <sheetsteer.control.references.Reference.build>`),
  and on a plan at rest its hand-over time (:func:`sheetsteer.nips.automaton.plan_lateral_done`);
* :func:`schedule_target`: the target x of a sheet begun after its first sample;
* :func:`begin_sheet`: both written into a packed vector, in place: ``P.REF`` (the target
  x), the slots ``P.REF + 3 .. P.REF + 10`` (:data:`SHEET_SLOTS`) and ``P.T_LATERAL_DONE``;
* :func:`plan_sheet`, :func:`plan_at_begin`: with ``reference = "onboard"`` the sheet's
  plan from its view at the begin, written into the packed vector before
  :func:`begin_sheet`;
* :func:`awaits_hand_over`: whether a sheet under ``sensing = "edges"`` may not begin yet;
* :func:`acquiring`: whether the acquisition still lacks the pose.

**The rule.**  At each sample before its sheet has begun the controller reads its view:
the measurement (with its noise and quantization), or under ``sensing = "edges"`` the
observer's estimate (:mod:`sheetsteer.estimation.acquisition` solves it from the readings
so far).  The sheet begins at the first sample where its view is a pose the scenario
accepts as a start (:func:`sheetsteer.nips.board.pose_plausible`: finite, |phi| < 45
deg, both nips under the sheet) and

* ideal sensing: always (so at the first sample, but for a bad measurement);
* edge sensing on the fly: once the acquisition has handed over (its sigmas within
  ``obs_acquire_handover_mm`` and ``_deg``).  Moving, that takes some milliseconds (28 ms
  at the on-the-fly default start);
* edge sensing at rest: always, so at the first sample, from the estimate so far.  Where the
  first readings fix the pose (the three sensors see their edges) that is the acquired
  pose; at the four core-box corners whose side edge lies outside its sensor's view it is
  not yet, and with the wheels at zero it never would be (the sheet does not move), so
  the sheet begins from the estimate so far and the acquisition fixes the pose as the
  sheet moves (the laws track the refined estimate from then on).

Until it begins the controller issues the safe command of its situation
(:func:`sheetsteer.nips.board.wait_command` on its screened view: the wheels servoed to
the process speed on the fly, to zero at rest, the steering to zero), the mode stays the
initial one, and the C library's step reports ``SHEETSTEER_ACQUIRING`` while the
acquisition has not handed over (``SHEETSTEER_BAD_MEASUREMENT`` for a bad pose).  At
the begin, ``elapsed`` = t - t_first after the sheet's first sample, the sheet runs on
its own time t - t_begin with the schedule kept: on the fly its
target x moves on to x_T + v elapsed (:func:`schedule_target`), so that its reference is
the original schedule x_T + v t and its timing correction dx the lead on it; at rest, and
for a sheet begun at its first sample, the target stays exactly as it was.

With ``reference = "onboard"`` the sheet is planned at its begin from the same view,
by the C and by the loops alike (:func:`plan_at_begin` inside the loop, with the C's
:func:`plan_sheet`): for its own target, so that on the fly a sheet begun ``elapsed``
after its first sample is planned in the library's frame v elapsed away (exactly: the
plan of a material point of the sheet, carried back, as
:func:`sheetsteer.planning.onboard.plan_onboard` plans a train's sheet) and its plan ends
on x_T + v (elapsed + T), its schedule; a plan that would end after the window (the time
budget less ``elapsed``) is not tracked (``WINDOW``).

With ideal sensing and no noise at a start the 0.5 um quantum leaves as it is, and under
edge sensing wherever the acquisition hands over at the first sample, nothing changes: the
sheet begins at t = 0 from its first view with ``elapsed`` 0.

Units: mm, rad, s.
"""

from __future__ import annotations

import math

from sheetsteer.control import plan_reference as tab
from sheetsteer.control.references import RP_SPEED, reference_fields
from sheetsteer.estimation.acquisition import A_ON
from sheetsteer.jit import jitable
from sheetsteer.nips.automaton import REF_KIND, REF_TABLE, P, plan_lateral_done
from sheetsteer.planning.onboard_kernel import LibField, OnboardStatus, onboard_plan

#: header index of the plan's end t_end (:mod:`sheetsteer.control.plan_reference`)
PLAN_T_END = 2
_PLANNED = float(OnboardStatus.PLANNED)
_WINDOW = float(OnboardStatus.WINDOW)
#: the slots of a sheet's plan record (:func:`plan_at_begin`): status, T, worst, shots, begin
PLAN_STATUS, PLAN_T, PLAN_WORST, PLAN_SHOTS, PLAN_BEGIN = range(5)
#: its length
N_PLAN_OUT = 5
#: the packed slots :func:`begin_sheet` writes, in :func:`sheet_reference`'s order (dy,
#: dphi, amplitude, omega, phase, travel, t_lateral_done, speed, dx): the reference's
#: coefficients after the target (:meth:`Reference.packed
#: <sheetsteer.control.references.Reference.packed>`) and t_lateral_done
SHEET_SLOTS = (int(P.REF) + 3, int(P.REF) + 4, int(P.REF) + 5, int(P.REF) + 6, int(P.REF) + 7,
               int(P.REF) + 8, int(P.T_LATERAL_DONE), int(P.REF) + 9, int(P.REF) + 10)


@jitable
def sheet_reference(x0, y0, phi0, p, rp):
    """The per-sheet fields of a sheet starting at (x0, y0, phi0) [mm, mm, rad].

    ``p`` is the packed parameter vector (its target, b, reference kind, wheel servo
    and plan table are read), ``rp`` :meth:`ReferenceParams.packed
    <sheetsteer.control.references.ReferenceParams.packed>`.  Returns
    :func:`~sheetsteer.control.references.reference_fields`' (dy, dphi, amplitude, omega,
    phase, travel, t_lateral_done, speed, dx), with t_lateral_done the plan's hand-over
    time on a plan at rest, as :attr:`sheetsteer.nips.automaton.SheetSystem.t_lateral_done`.
    """
    k = P.REF
    dy, dphi, amp, omega, phase, travel, t_done, v, dx = reference_fields(
        x0, y0, phi0, p[k], p[k + 1], p[k + 2], rp, p[P.B])
    if p[REF_KIND] > 0.5 and v <= 0.0:
        t_done = plan_lateral_done(p[REF_TABLE + PLAN_T_END], p[P.WHEEL_SERVO])
    return dy, dphi, amp, omega, phase, travel, t_done, v, dx


@jitable
def schedule_target(x_target, speed, elapsed):
    """The target x [mm] of a sheet that begins ``elapsed`` [s] after its first sample:
    the schedule's x_T + v t at that time (``speed`` v [mm/s], 0 at rest: x_T itself).
    A sheet begun late thus keeps its schedule: its reference (on the sheet's own time,
    from the begin) is x_T + v elapsed + v t, and its timing correction dx is the lead on
    the original schedule."""
    return x_target + speed * elapsed


@jitable
def begin_sheet(p, rp, x0, y0, phi0, elapsed=0.0):
    """Begin a sheet at (x0, y0, phi0) [mm, mm, rad], ``elapsed`` [s] after its first
    sample: the target x moved on to :func:`schedule_target` (``p[P.REF]`` read as the
    schedule's x_T, so call this once per sheet; the C library keeps x_T apart), then
    :func:`sheet_reference`'s fields written into the packed vector ``p`` (float64 array,
    in place) at :data:`SHEET_SLOTS`; everything else in ``p`` is left as it is.  ``rp``:
    as :func:`sheet_reference`'s.  With ``elapsed`` 0 (a sheet begun at its first
    sample) or at rest the target stays exactly as it was.

    Returns True; False, writing nothing, when the pose is not finite (no pose to begin
    from; the loops and the C begin only from a pose
    :func:`sheetsteer.nips.board.pose_plausible` accepts, and wait before).
    """
    if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(phi0)):
        return False
    k = P.REF
    p[k] = schedule_target(p[k], rp[RP_SPEED], elapsed)
    dy, dphi, amp, omega, phase, travel, t_done, v, dx = sheet_reference(x0, y0, phi0, p, rp)
    p[k + 3] = dy
    p[k + 4] = dphi
    p[k + 5] = amp
    p[k + 6] = omega
    p[k + 7] = phase
    p[k + 8] = travel
    p[k + 9] = v
    p[k + 10] = dx
    p[P.T_LATERAL_DONE] = t_done
    return True


@jitable(refcount=False)
def plan_sheet(lib, x_target, x0, y0, phi0, budget, U, jac, table):
    """The on-board plan of a sheet that starts at (x0, y0, phi0) [mm, mm, rad] and ends on
    its own target: on the fly the schedule's target x at the sheet's time 0 is ``x_target``
    [mm] (:func:`schedule_target`: a sheet begun after its first sample, or a train's sheet,
    has another than the library's ``lib[LibField.X_TARGET]``).

    On the fly the sheet is planned in the library's frame, s = ``x_target`` less the
    library's target x away (0 rest to rest, where the target is the library's), exactly:
    the sheet's kinematics are a rigid body's velocity field (the lateral rate carries
    omega x, the longitudinal -omega y), so the same inputs move every material point of
    the sheet, and the library's problem is the sheet's for the material point Q that
    sits where the library's target does when the sheet is on its own, Q = P - s (cos,
    sin)(phi - phi_T) for the sheet's reference point P.  The planner
    (:func:`~sheetsteer.planning.onboard_kernel.onboard_plan`) plans Q from its start,
    and the table is carried back to P: x += s cos(phi - phi_T), y += s sin(phi - phi_T),
    their slopes and curvatures by the chain rule (the steering and wheel columns are
    the inputs, unchanged).  The plan starts at (x0, y0) and its inputs end the sheet on
    x_target + v T, y_T, phi_T, as they end Q on the library's target (a shift of the x
    start alone, as before, missed the lateral target by about s (phi_T - phi0): 0.49 mm
    for a sheet begun at the hand-over, 14 mm on, at 2 deg).  The planner's checks are
    made on Q's plan: the limits on the inputs (the same), the sheet under the nips on a
    sheet s mm off along x (a margin of s on the sheet's length, 14 mm of some 300 on the
    fly).  A plan longer than
    ``budget`` [s] (the sheet's time left: inf rest to rest) is ``WINDOW``.

    ``U``, ``jac``, ``table``: onboard_plan's work arrays, ``table`` receiving the sheet's
    reference table (valid when PLANNED).  Returns onboard_plan's (status, T [s], worst,
    shots), the status WINDOW for a plan that does not fit.
    """
    shift = 0.0
    if lib[LibField.SPEED] > 0.0:
        shift = x_target - lib[LibField.X_TARGET]
    pt = lib[LibField.PHI_TARGET]
    qx = x0 - shift * math.cos(phi0 - pt)
    qy = y0 - shift * math.sin(phi0 - pt)
    status, T, worst, shots = onboard_plan(lib, qx, qy, phi0, U, jac, table)
    if status == _PLANNED and not T <= budget:
        return _WINDOW, 0.0, worst, shots
    if status == _PLANNED and shift != 0.0:
        for i in range(int(table[0])):
            r = tab.HEADER + i * tab.N_COLS
            f = table[r + tab.COL_PHI] - pt
            w = table[r + tab.COL_PHI + 1]
            am = table[r + tab.COL_PHI + 2]
            ap = table[r + tab.COL_PHI + 3]
            c = shift * math.cos(f)
            sn = shift * math.sin(f)
            table[r + tab.COL_X] += c
            table[r + tab.COL_X + 1] -= sn * w
            table[r + tab.COL_X + 2] -= c * w * w + sn * am
            table[r + tab.COL_X + 3] -= c * w * w + sn * ap
            table[r + tab.COL_Y] += sn
            table[r + tab.COL_Y + 1] += c * w
            table[r + tab.COL_Y + 2] += c * am - sn * w * w
            table[r + tab.COL_Y + 3] += c * ap - sn * w * w
    return status, T, worst, shots


@jitable(refcount=False)
def plan_at_begin(p, rp, x0, y0, phi0, elapsed, on, lib, fixed, budget, U, jac, table, out):
    """Plan a sheet at its begin, ``elapsed`` [s] after its first sample, from the
    controller's view (x0, y0, phi0) [mm, mm, rad], as the C library's begin plans it
    (``reference = "onboard"``): :func:`plan_sheet` for the sheet's own target
    (:func:`schedule_target` of ``p[P.REF]``, the schedule's x_T) within the time left,
    ``budget`` - ``elapsed`` [s]; planned, the plan is written into ``p`` (float64 array,
    in place): the planned packing's block before the table, ``fixed`` (the plan's gains,
    reference kind and q2 steering gain: :func:`sheetsteer.problem.system_of` with a
    table), then the table at ``REF_TABLE`` (``p`` has room for the largest); else ``p``
    is left as it is (the paper's reference, its gains as packed).  Call it before
    :func:`begin_sheet`, which then writes the sheet's fields (on a plan at rest its
    t_lateral_done from the plan's end).

    ``out`` (float64, :data:`N_PLAN_OUT`) receives the status, T [s], worst limit ratio,
    shots and ``elapsed`` (:data:`PLAN_STATUS` ...).  With ``on`` False (no plan possible
    for the scenario: its status already in ``out``) only ``elapsed`` is written.  Returns
    True when planned.
    """
    out[PLAN_BEGIN] = elapsed
    if not on:
        return False
    target = schedule_target(p[P.REF], rp[RP_SPEED], elapsed)
    status, T, worst, shots = plan_sheet(lib, target, x0, y0, phi0, budget - elapsed, U,
                                         jac, table)
    out[PLAN_STATUS] = status
    out[PLAN_T] = T
    out[PLAN_WORST] = worst
    out[PLAN_SHOTS] = shots
    if status != _PLANNED:
        return False
    for i in range(REF_TABLE):
        p[i] = fixed[i]
    n = tab.HEADER + tab.N_COLS * int(table[0])
    for i in range(n):
        p[REF_TABLE + i] = table[i]
    return True


@jitable
def awaits_hand_over(acq, speed):
    """True while a sheet under edge sensing may not begin yet: on the fly (process speed
    ``speed`` [mm/s] > 0) while the acquisition ``acq`` (its state vector) has not handed
    over; the controller then issues the safe command (process speed, zero steering).  At
    rest never: with the wheels at zero the sheet stays where it is and a pose the first
    readings do not fix (a side edge outside its sensor's view) would never be fixed, so
    the sheet begins at its first sample from the acquisition's estimate so far, which the
    acquisition goes on refining as the sheet moves."""
    return speed > 0.0 and acquiring(acq)


@jitable
def acquiring(acq):
    """True while the acquisition ``acq`` (its state vector,
    :mod:`sheetsteer.estimation.acquisition`) has not yet handed over to the filter."""
    return acq[A_ON] > 0.0


__all__ = ["N_PLAN_OUT", "PLAN_BEGIN", "PLAN_SHOTS", "PLAN_STATUS", "PLAN_T", "PLAN_T_END",
           "PLAN_WORST", "SHEET_SLOTS", "acquiring", "awaits_hand_over", "begin_sheet",
           "plan_at_begin", "plan_sheet", "schedule_target", "sheet_reference"]
