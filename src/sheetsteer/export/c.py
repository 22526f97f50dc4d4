"""``sheetsteer export c DIR``: the sampled controller as a self-contained C99 library.

What is written (:func:`write_c`), for the scenario of a :class:`~sheetsteer.problem.Problem`:

* ``sheetsteer_model.h/.c``: the generated model functions, printed from the
  SymPy model by SymPy's C printer, and the plant kernels
  (:mod:`sheetsteer.export.csource`);
* ``sheetsteer_controller.h/.c``: the parameters as a struct whose defaults
  are the scenario's configured values, the control laws, references and
  guards translated from their ``@jitable`` kernels
  (:mod:`sheetsteer.export.ctranslate`: law_q1..law_q4 and the guards of
  :mod:`sheetsteer.nips.automaton` with everything they call), the board's
  kernels (:mod:`sheetsteer.nips.board`: each sheet's reference from its start,
  the screening of the measurements, the safe command), the edge table
  read from the automaton object (:func:`sheetsteer.nips.compiled.edge_table`),
  the plan's table for ``reference = "optimal"``, and the mode machine of
  :class:`sheetsteer.hybrid.Controller` (guards on each sample, dwell,
  priority, at most MAX_CHAIN edges per sample, a singular law holds the
  last command) as C in ``templates/sheetsteer_controller.c`` (the
  templates are filled by :mod:`sheetsteer.export.template`);
* ``replay.c``: a program that reads a ``samples.csv`` and writes the same
  table with the mode and the commands recomputed by the C controller;
* with ``reference = "onboard"``, ``sheetsteer_plans.c``: the on-board planner
  (:func:`sheetsteer.planning.onboard_kernel.onboard_plan`, translated) and its
  plan library's tables as ``static const double`` (:mod:`sheetsteer.planning.library`,
  built at export time or read from its cache): ``ref_kind`` 2, each sheet planned by
  ``begin_sheet`` (or the first step) from its own start, the paper's reference where
  the planner has no feasible plan (``sheetsteer_plan_status``).  The header carries the
  hash of the parameters the tables were built for, and ``sheetsteer_init`` refuses a
  change to any of them that is a field (:data:`PLAN_FIELDS`).  An export of
  ``reference = "optimal"`` carries instead the Python planner's plan of the exported
  start (``ref_kind`` 1): the other sheets track it on their own time base only.

The C API (``sheetsteer_controller.h``, which documents every status)::

    sheetsteer_params par;  sheetsteer_controller ctl;  double u[4];  int mode;
    sheetsteer_params_default(&par);            /* the exported scenario's values */
    par.k_x = 20.0;                             /* any field may be changed */
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) ...   /* bad parameters */
    /* each sheet: its measured start pose x, y [mm], phi [rad] at t [s] */
    sheetsteer_begin_sheet(&ctl, t, start);     /* its reference, from its own start */
    /* every period T: t [s]; x, y [mm], phi [rad], th1', th2' [rad/s], phi1, phi2 [rad] */
    const double meas[7] = {x, y, phi, th1d, th2d, phi1, phi2};
    int st = sheetsteer_step(&ctl, t, meas, u, &mode);  /* u: th1'', th2'' [rad/s^2],
                           phi1', phi2' [rad/s]; mode 1, 2, ... = q1, q2, ...;
                           st: SHEETSTEER_OK, _SINGULAR, _MAX_JUMPS, _ZENO,
                           _BAD_MEASUREMENT, _SAFE_STOP, _BAD_TIME */
    sheetsteer_reset(&ctl);       /* or: the next step begins a sheet from its measurement */

No field of ``sheetsteer_params`` belongs to one sheet: the reference's shape
(:class:`~sheetsteer.control.references.ReferenceParams`) is a run-time parameter, and
each sheet's coefficients (:data:`SHEET_FIELDS`) are built by ``begin_sheet`` (or the first
step) with the translated :func:`~sheetsteer.nips.board.sheet_reference`.

Resets: the automaton's resets (the steering set to zero on q1 -> q4 and
q1 -> q3) act on the plant state; a sampled controller cannot move the
plant, so, as in :class:`sheetsteer.hybrid.Controller`, they are not applied
(the q3/q4 laws steer to zero instead).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import NamedTuple

from sheetsteer.control import plan_reference as tab
from sheetsteer.control.references import (
    N_REFERENCE_PARAMS,
    RP_AMPLITUDE,
    RP_MAX_REF_STEER,
    RP_MAX_SKEW_RATIO,
    RP_MAX_START_PHASE,
    RP_MAX_TIMING_RATIO,
    RP_MIN_TRAVEL,
    RP_PERIOD,
    RP_SPEED,
    Reference,
)
from sheetsteer.estimation.acquisition import N_ACQ
from sheetsteer.export import checks, cobserver, csource, template
from sheetsteer.export.ctranslate import ARR, CARR, PK, D, Translator, arr, helper_source
from sheetsteer.export.replay import replay_source
from sheetsteer.hybrid.sampled_controller import MAX_CHAIN
from sheetsteer.model import symbolic
from sheetsteer.model.state import MEASURED, N_STATE, STATE_LABELS
from sheetsteer.nips import begin, board
from sheetsteer.nips.automaton import (
    CONTROL_PERIOD,
    GUARDS,
    LAWS,
    N_PACKED,
    PLAN_DWELL,
    PLAN_STEER_GAIN,
    REF_KIND,
    REF_TABLE,
    P,
)
from sheetsteer.nips.compiled import MODES, edge_table, mode_index
from sheetsteer.scenario import ConfigError

CONTROLLER_H = "sheetsteer_controller.h"
CONTROLLER_C = "sheetsteer_controller.c"
#: the on-board planner and its tables (reference "onboard" only)
PLANS_C = "sheetsteer_plans.c"
#: SHEETSTEER_API_VERSION: 2 added ref_kind 2 (on-board planning) and sheetsteer_plan_*
API_VERSION = 2
REPLAY_C = "replay.c"
#: the Gaussian elimination the kernels' ss_solveN call (a template)
SOLVE_C = "ss_solve.c"
#: entries of the packed vector before the plan's table
N_FIXED = REF_TABLE

class Param(NamedTuple):
    """A field of ``sheetsteer_params``: where ``sheetsteer_init`` puts it.

    ``index``: its entry of the packed parameter vector (None: none); ``rp``: of
    :meth:`ReferenceParams.packed <sheetsteer.control.references.ReferenceParams.packed>`
    (the reference's shape, read by each sheet's :func:`~sheetsteer.nips.board.sheet_reference`);
    ``bp``: of the board parameters (:mod:`sheetsteer.nips.board`).
    """

    name: str
    index: int | None
    unit: str
    text: str
    rp: int | None = None
    bp: int | None = None


#: every controller parameter
PARAMETERS = (
    Param("r_mm", P.R, "mm", "wheel radius"),
    Param("b_mm", P.B, "mm", "half the spacing of the two nips"),
    Param("k_x", P.K_X, "1/s", "q1/q2 velocity-error gain on x"),
    Param("q_x", P.Q_X, "1/s^2", "q1/q2 position-error gain on x"),
    Param("k_y", P.K_Y, "1/s", "q1 velocity-error gain on y"),
    Param("q_y", P.Q_Y, "1/s^2", "q1 position-error gain on y"),
    Param("k_phi", P.K_PHI, "1/s", "q1 velocity-error gain on phi"),
    Param("q_phi", P.Q_PHI, "1/s^2", "q1 position-error gain on phi"),
    Param("q_delta", P.Q_DELTA, "1/s", "q1/q2 constraint-error gain"),
    Param("kanayama_kx", P.KANAYAMA_KX, "1/s", "Kanayama's K_x in q3 and q4"),
    Param("wheel_servo", P.WHEEL_SERVO, "1/s", "q3 wheel-speed servo bandwidth"),
    Param("steer_servo", P.STEER_SERVO, "1/s", "q3/q4 servo holding the steering at zero"),
    Param("wheel_speed_low_rad_s", P.SPEED_LOW, "rad/s", "q1 -> q2/q3 below this wheel speed"),
    Param("wheel_speed_high_rad_s", P.SPEED_HIGH, "rad/s",
          "q2/q3 -> q1 above this wheel speed"),
    Param("aligned_y_mm", P.ALIGNED_Y, "mm", "lateral error of the hand-over to q4"),
    Param("aligned_phi_deg", P.ALIGNED_PHI_DEG, "deg", "skew error of the hand-over to q4"),
    Param("aligned_steer_deg", P.ALIGNED_STEER_DEG, "deg", "largest steering at the hand-over"),
    Param("q2_min_conditioning", P.Q2_MIN_COND, "1", "least E2 conditioning for q2"),
    Param("approach_servo", P.APPROACH_SERVO, "1/s", "q4 common-mode wheel-speed servo"),
    Param("approach_min_horizon_mm", P.APPROACH_HORIZON, "mm", "q4 least distance of its gains"),
    Param("approach_turn_rate", P.APPROACH_TURN, "1/s", "q4 skew rate k_turn"),
    Param("turn_servo", P.TURN_SERVO, "1/s", "q4 differential-mode (turn) servo"),
    Param("handover_speed_tol_mm_s", P.HANDOVER_SPEED_TOL, "mm/s",
          "slack of the hand-over sector"),
    Param("hold_enter_pos_mm", P.HOLD_POS_IN, "mm", "q4 -> q5 with x and y errors within this"),
    Param("hold_enter_phi_deg", P.HOLD_PHI_IN_DEG, "deg", "q4 -> q5 with the skew within this"),
    Param("hold_enter_steer_deg", P.HOLD_STEER_IN_DEG, "deg",
          "q4 -> q5 with the steering within this"),
    Param("hold_exit_pos_mm", P.HOLD_POS_OUT, "mm", "q5 -> q4 with an x or y error beyond this"),
    Param("hold_exit_phi_deg", P.HOLD_PHI_OUT_DEG, "deg", "q5 -> q4 with a skew beyond this"),
    Param("hold_servo", P.HOLD_SERVO, "1/s", "q5 wheel-speed servo bandwidth"),
    Param("hold_pose_gain", P.HOLD_POSE_GAIN, "1/s", "q5 gain of the pose anchor"),
    Param("hold_accel_rad_s2", P.HOLD_ACCEL, "rad/s^2", "q5 largest wheel acceleration"),
    Param("fly_creep_mm_s", P.FLY_CREEP, "mm/s",
          "q1/q2 creep feedforward on the fly (fly_law precision; 0: none)"),
    Param("x_target_mm", P.REF + 0, "mm", "target x"),
    Param("y_target_mm", P.REF + 1, "mm", "target y"),
    Param("phi_target_rad", P.REF + 2, "rad", "target skew"),
    Param("process_speed_mm_s", P.REF + 9, "mm/s", "process speed (0: rest to rest)",
          rp=RP_SPEED),
    # the reference's shape (ReferenceParams): each sheet's reference is built from it
    Param("amplitude_mm", None, "mm", "least amplitude of the sinusoid (rest to rest)",
          rp=RP_AMPLITUDE),
    Param("period_s", None, "s", "period of the sinusoid (rest to rest)", rp=RP_PERIOD),
    Param("max_start_phase_rad", None, "rad", "largest start phase of the sinusoid",
          rp=RP_MAX_START_PHASE),
    Param("max_ref_steer_rad", None, "rad", "steering the lateral reference asks at most",
          rp=RP_MAX_REF_STEER),
    Param("max_skew_speed_ratio", None, "1",
          "largest differential / mean wheel speed of the skew reference",
          rp=RP_MAX_SKEW_RATIO),
    Param("min_travel_mm", None, "mm", "least travel over which a correction is spread",
          rp=RP_MIN_TRAVEL),
    Param("max_timing_speed_ratio", None, "1",
          "on the fly: largest speed change of the timing correction / process speed",
          rp=RP_MAX_TIMING_RATIO),
    Param("ref_kind", N_PACKED, "1", "reference kind: 0 the paper's sinusoid, 1 the plan's table"),
    Param("plan_steer_gain", N_PACKED + 1, "1/s", "q2/q3 servo onto the plan's steering"),
    Param("min_dwell_s", PLAN_DWELL, "s", "least time in a mode before a dwell edge fires"),
    Param("control_period_s", CONTROL_PERIOD, "s",
          "the step's period, over which a plan's feedforward is averaged (0: at t)"),
    # the board: bad measurements and the safe command (sheetsteer.nips.board)
    Param("meas_wheel_speed_max_rad_s", None, "rad/s",
          "a measured |wheel speed| above this is bad", bp=board.BP_WHEEL_MAX),
    Param("meas_steer_max_rad", None, "rad", "a measured |steering angle| above this is bad",
          bp=board.BP_STEER_MAX),
    Param("meas_timeout_s", None, "s",
          "a measurement bad for longer than this: the safe command", bp=board.BP_TIMEOUT),
    Param("safe_wheel_accel_rad_s2", None, "rad/s^2",
          "largest wheel acceleration of the safe command", bp=board.BP_SAFE_ACCEL),
    Param("safe_steer_rate_rad_s", None, "rad/s", "largest steering rate of the safe command",
          bp=board.BP_SAFE_STEER_RATE),
)
#: the packed entries each sheet's start fills (sheet_reference's results, in order):
#: the reference's coefficients after the target, and t_lateral_done
SHEET_FIELDS = ("dy", "dphi", "amplitude", "omega", "phase", "travel", "t_lateral_done",
                "speed", "dx")
#: the board parameters that are the exported scenario's constants (no field)
BOARD_CONSTANTS = {board.BP_SHEET_LENGTH: "sheet_length_mm", board.BP_SHEET_WIDTH: "sheet_width_mm"}


def sheet_indices() -> tuple[int, ...]:
    """The packed index of each of SHEET_FIELDS: read off Reference.packed's layout."""
    names = [f.name for f in dataclasses.fields(Reference)]
    probe = Reference(*(float(k) for k in range(len(names))))
    packed = list(probe.packed())
    out = []
    for n in SHEET_FIELDS:
        if n == "t_lateral_done":
            out.append(int(P.T_LATERAL_DONE))
        else:
            out.append(int(P.REF) + packed.index(float(names.index(n))))
    return tuple(out)


def defaults(pb) -> dict[str, float]:
    """The default of every field of ``sheetsteer_params``: the exported scenario's values.

    With ``reference = "onboard"`` the gains are the scenario's own (each planned sheet
    scales them as :func:`sheetsteer.problem.tracking_gains`), ``ref_kind`` is 2 and
    ``plan_steer_gain`` the scenario's ``plan_steer_servo``, whatever the exported start.
    """
    packed = pb.params
    if is_onboard(pb):
        from sheetsteer.problem import system_of

        packed = system_of(pb.scenario).packed.copy()
        packed[int(REF_KIND)] = 2.0
        packed[int(PLAN_STEER_GAIN)] = pb.scenario.gains.plan_steer_servo
    rp = pb.scenario.reference.packed()
    bp = board.board_defaults(pb.scenario)
    out = {}
    for f in PARAMETERS:
        if f.index is not None:
            out[f.name] = float(packed[int(f.index)])
        elif f.rp is not None:
            out[f.name] = float(rp[f.rp])
        else:
            out[f.name] = float(bp[f.bp])
    return out


#: status codes of sheetsteer_step, in order
STATUS = ("OK", "SINGULAR", "MAX_JUMPS", "ZENO", "BAD_MEASUREMENT", "SAFE_STOP", "BAD_TIME",
          "ACQUIRING")
#: the measured values the step function takes, in order
MEASURED_NAMES = tuple(STATE_LABELS[i] for i in MEASURED)


def check_parameters() -> None:
    """PARAMETERS and each sheet's fields name every entry of the packed vector before the
    table once (process_speed_mm_s is both: its sheet field is the parameter's value), and
    every entry of ReferenceParams.packed and of the board parameters."""
    idx = sorted([int(f.index) for f in PARAMETERS if f.index is not None]
                 + [i for i, n in zip(sheet_indices(), SHEET_FIELDS, strict=True)
                    if n != "speed"])
    if idx != list(range(N_FIXED)):
        raise AssertionError(f"PARAMETERS covers {idx}, not 0..{N_FIXED - 1}")
    rp = sorted(f.rp for f in PARAMETERS if f.rp is not None)
    if rp != list(range(N_REFERENCE_PARAMS)):
        raise AssertionError(f"PARAMETERS covers the reference's shape {rp}")
    bp = sorted([f.bp for f in PARAMETERS if f.bp is not None] + list(BOARD_CONSTANTS))
    if bp != list(range(board.N_BOARD)):
        raise AssertionError(f"PARAMETERS covers the board parameters {bp}")


def translate_controller() -> Translator:
    """The laws and guards of the automaton, and everything they call, as C."""
    tr = Translator()
    for m in MODES:
        tr.function(LAWS[m], [D, ARR, PK])
    for g in GUARDS:
        tr.function(g, [D, ARR, PK])
    n, nb, nr = board.N_MEAS, board.N_BOARD, N_REFERENCE_PARAMS
    for fn, types in BOARD_KERNELS.items():
        tr.function(fn, [{"d": D, "p": PK, "meas": arr(n), "u": arr(4), "bp": arr(nb),
                          "rp": arr(nr), "acq": arr(N_ACQ)}[t] for t in types])
    unmeasured = [f"xs[{i}]" for i in range(N_STATE) if i not in MEASURED]
    for f in tr.functions:
        for ln in f.lines:
            if any(u in ln for u in unmeasured):  # the laws read only what is measured
                raise AssertionError(f"{f.name} reads a state the controller does not measure")
    return tr


_num = checks.cnum


def _header(pb, n_table: int, observer_parts: dict, lib=None) -> str:
    """sheetsteer_controller.h: templates/sheetsteer_controller.h with the parameter fields."""
    sc = pb.scenario
    scenario = (f"/* Scenario: x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, phi0 = "
                f"{sc.phi0_deg:g} deg -> target\n"
                f" * ({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g} deg), "
                f"reference \"{pb.system.kind}\",\n"
                f" * process speed {sc.reference.process_speed_mm_s:g} mm/s. */")
    return template.fill(
        CONTROLLER_H, SCENARIO=scenario, MAX_CHAIN=MAX_CHAIN, N_FIXED=N_FIXED,
        PLAN_TABLE_LEN=n_table,
        STATUS="\n".join(f"#define SHEETSTEER_{s} {k}" for k, s in enumerate(STATUS)),
        N_RP=N_REFERENCE_PARAMS, N_BOARD=board.N_BOARD, N_POSE=board.N_POSE,
        API_VERSION=API_VERSION, **_onboard_defines(pb, lib),
        FIELDS="\n".join(f"    double {f.name}; /* [{f.unit}] {_field_text(f, lib)} */"
                         for f in PARAMETERS),
        **observer_parts)


def _source(pb, tr: Translator, observer_parts: dict, observer_helpers: set, lib=None) -> str:
    """sheetsteer_controller.c: templates/sheetsteer_controller.c with the generated parts."""
    packed = pb.params
    table = packed[N_FIXED:] if lib is None else packed[:0]  # on board: no exported plan
    n_table = len(table)
    et = edge_table(pb.automaton)
    dwell = pb.scenario.switching.min_dwell_s
    for d in et.min_dwell_s:
        if d not in (0.0, dwell):
            raise ValueError(f"an edge dwell {d} is neither 0 nor min_dwell_s = {dwell}")
    if n_table:
        rows = ",\n    ".join(", ".join(_num(v) for v in table[k:k + 5])
                              for k in range(0, n_table, 5))
        table_c = (f"/* the tracked plan's table (sheetsteer.control.plan_reference layout) */\n"
                   f"static const double ss_plan_table[{n_table}] = {{\n    {rows}\n}};\n")
        table_default = "ss_plan_table"
    else:
        table_c, table_default = "", "0"
    edges = {
        "source": et.source, "target": et.target, "guard": et.guard, "priority": et.priority,
    }
    edge_c = "\n".join(f"static const int ss_edge_{k}[SS_N_EDGES] = {{"
                       f"{', '.join(str(int(v)) for v in arr)}}};" for k, arr in edges.items())
    edge_c += ("\n/* 1: the edge waits min_dwell_s after its source mode is entered */\n"
               f"static const int ss_edge_dwell[SS_N_EDGES] = {{"
               f"{', '.join('1' if d > 0 else '0' for d in et.min_dwell_s)}}};\n"
               f"/* {'; '.join(et.names)} */")
    law_fns = {f.py: f.name for f in tr.functions}
    state_of_meas = "\n".join(
        f"    xs[{i}] = {f'ctl->held[{MEASURED.index(i)}]' if i in MEASURED else '0.0'};"
        f"{'' if i in MEASURED else ' /* not measured: read by no law or guard */'}"
        for i in range(N_STATE))
    return template.fill(
        CONTROLLER_C, N_EDGES=len(et.names), MODE0=mode_index(pb.mode0),
        DWELL_INDEX=int(PLAN_DWELL), SOLVERS=_solvers(tr),
        HELPERS=helper_source(tr.helpers | observer_helpers),
        PLAN_TABLE=table_c, EDGES=edge_c,
        PROTOTYPES="\n".join(f.prototype() + ";" for f in tr.functions),
        KERNELS="\n".join(f.source() for f in tr.functions),
        LAW_CASES="\n".join(f"    case {k}: return {law_fns[LAWS[m]]}(t, xs, p); /* {m.value} */"
                             for k, m in enumerate(MODES)),
        GUARD_CASES="\n".join(f"    case {k}: return {law_fns[g]}(t, xs, p);"
                               for k, g in enumerate(GUARDS)),
        DEFAULTS="\n".join(f"    par->{n} = {_num(v)};" for n, v in defaults(pb).items()),
        MAX_JUMPS=pb.scenario.solver.max_jumps, PLAN_TABLE_DEFAULT=table_default,
        **_init_checks(pb.scenario, onboard=lib is not None),
        ONBOARD_GAIN_TABLE=_gain_table(pb.scenario), ONBOARD_CHECKS=_onboard_checks(pb, lib),
        PACK=_pack(pb.scenario), SHEET_FIELDS="\n".join(
            f"    ctl->p.fixed[{i}] = f.v[{k}]; /* {n} */"
            for k, (i, n) in enumerate(zip(sheet_indices(), SHEET_FIELDS, strict=True))),
        SHEET_REFERENCE=law_fns[board.sheet_reference],
        POSE_PLAUSIBLE=law_fns[board.pose_plausible],
        SCREEN=law_fns[board.screen_measurement], SAFE_COMMAND=law_fns[board.safe_command],
        SAFE_WHEEL_SPEED=law_fns[board.safe_wheel_speed],
        WAIT_COMMAND=law_fns[board.wait_command],
        SCHEDULE_TARGET=law_fns[begin.schedule_target],
        AWAITS_HAND_OVER=law_fns[begin.awaits_hand_over],
        P_X_TARGET=int(P.REF), RP_SPEED=RP_SPEED,
        BP_TIMEOUT=board.BP_TIMEOUT, BP_SHEET_LENGTH=board.BP_SHEET_LENGTH,
        BP_SHEET_WIDTH=board.BP_SHEET_WIDTH, P_B=int(P.B), P_R=int(P.R),
        P_SPEED=int(P.REF) + 9, P_WHEEL_SERVO=int(P.WHEEL_SERVO),
        P_STEER_SERVO=int(P.STEER_SERVO),
        MODE_NAMES=", ".join(f'"{m.value}"' for m in MODES), N_MODES=len(MODES),
        STATE_OF_MEAS=state_of_meas, **observer_parts)


#: the scenario values the library's rules read as constants (no field of sheetsteer_params)
CONSTANTS = ("sheet_length_mm", "sheet_width_mm")
#: the board kernels the controller calls, with their arguments' kinds
BOARD_KERNELS = {
    board.sheet_reference: ("d", "d", "d", "p", "rp"),
    board.pose_plausible: ("d",) * 6,
    board.screen_measurement: ("d", "d", "meas", "u", "p", "bp", "meas", "meas"),
    board.safe_command: ("meas", "d", "d", "d", "d", "bp"),
    board.wait_command: ("d", "d", "meas", "u", "p", "bp", "meas", "meas"),
    begin.schedule_target: ("d", "d", "d"),
    begin.awaits_hand_over: ("acq", "d"),
}


def _pack(sc) -> str:
    """sheetsteer_init's copy of the fields into the packed vectors, and the constants."""
    lines = []
    for f in PARAMETERS:
        if f.index is not None:
            lines.append(f"    ctl->p.fixed[{int(f.index)}] = par->{f.name};")
        if f.rp is not None:
            lines.append(f"    ctl->rp[{f.rp}] = par->{f.name};")
        if f.bp is not None:
            lines.append(f"    ctl->bp[{f.bp}] = par->{f.name};")
    for i, name in BOARD_CONSTANTS.items():
        lines.append(f"    ctl->bp[{i}] = {_num(getattr(sc, name))}; /* {name} */")
    return "\n".join(lines)


def _init_checks(sc, onboard: bool = False) -> dict[str, str]:
    """sheetsteer_init's checks: every field in its range, then the rules between fields
    (all from :mod:`sheetsteer.model.ranges`, through :mod:`sheetsteer.export.checks`);
    with on-board planning ``ref_kind`` may be 2 too."""
    lines, available = [], {}
    fields = [(f.name, f.unit) for f in PARAMETERS] + [("max_jumps", "1")]
    for n, u in fields:
        r = checks.param_range(n)
        if onboard and n == "ref_kind":
            r = dataclasses.replace(r, hi=2)
        lines.append(f"    if (!({checks.condition(f'par->{n}', r)})) "
                     f"return ss_refuse(ctl, \"{n}\", "
                     f"{checks.c_string(checks.rule(r, u))});")
        src = checks.scenario_expr(n, f"par->{n}")
        if src:
            available[src[0]] = src[1]
    kernels, rels = checks.relations(available, {k: getattr(sc, k) for k in CONSTANTS})
    rel_lines = [f"    if (!({cond})) return ss_refuse(ctl, \"{name}\", {checks.c_string(why)});"
                 for cond, name, why in rels]
    return {"PARAM_CHECKS": "\n".join(lines), "RELATION_CHECKS": "\n".join(rel_lines),
            "RELATION_KERNELS": kernels}


def _solvers(tr: Translator) -> str:
    """templates/ss_solve.c and an ``ss_solveN`` for each n the kernels solve ('' if none)."""
    sizes = sorted({int(ln.split("ss_solve")[1].split("(")[0])
                    for f in tr.functions for ln in f.lines if "ss_solve" in ln})
    if not sizes:
        return ""
    return template.load(SOLVE_C) + "".join(
        f"\nstatic ss_v{n} ss_solve{n}(ss_v{n * n} a, ss_v{n} b)\n"
        f"{{\n    ss_solve(a.v, b.v, {n});\n    return b;\n}}\n" for n in sizes)


# --- on-board planning (reference "onboard": ref_kind 2) --------------------------------------
#: the fields of sheetsteer_params the plan library's tables depend on, and their entry of the
#: library's header: with ref_kind 2, sheetsteer_init refuses any other value
PLAN_FIELDS = {"r_mm": "R", "b_mm": "B", "x_target_mm": "X_TARGET", "y_target_mm": "Y_TARGET",
               "phi_target_rad": "PHI_TARGET", "process_speed_mm_s": "SPEED"}


def is_onboard(pb) -> bool:
    """Whether the export of ``pb`` plans each sheet on board (reference "onboard")."""
    return pb.scenario.reference.reference == "onboard"


def onboard_library(pb):
    """The plan library an export of ``pb`` carries: the one ``pb`` planned with, else
    :func:`sheetsteer.planning.library.load`'s (built if missing); None unless
    :func:`is_onboard`.

    Raises
    ------
    ConfigError
        When the library was built for other parameters (:meth:`Library.check`).
    """
    if not is_onboard(pb):
        return None
    from sheetsteer.planning import library as libmod

    lib = getattr(pb.onboard, "library", None)
    if lib is None:
        lib = libmod.load(pb.scenario)
    lib.check(pb.scenario)
    return lib


#: the planner's own copies of the model functions it calls (static in sheetsteer_plans.c):
#: its shooting integrates 2,400 twists a shot, and a call into sheetsteer_model.c, which
#: the compiler cannot inline without link-time optimization, took 40 % of the planning
#: time (gcc 12 -O2)
PLAN_MODEL_PREFIX = "ss_pgen_"


def translate_planner() -> Translator:
    """The on-board planner of a sheet (:func:`sheetsteer.nips.begin.plan_sheet`: on the
    fly in the library's frame, :func:`~sheetsteer.planning.onboard_kernel.onboard_plan`,
    the time budget) as C, its library a read-only array."""
    tr = Translator(model_prefix=PLAN_MODEL_PREFIX)
    tr.function(begin.plan_sheet, [CARR, D, D, D, D, D, ARR, ARR, ARR])
    return tr


def _field_text(f: Param, lib) -> str:
    if lib is not None and f.name == "ref_kind":
        return f.text + ", 2 planned on board for each sheet"
    return f.text


def _plan_gains(sc) -> list[tuple[int, float, str]]:
    """(packed index, factor, name) of each gain a plan scales: those
    :func:`sheetsteer.problem.tracking_gains` changes (probed at another scale), each
    factor its scaled value over the scenario's."""
    from sheetsteer.problem import tracking_gains

    g = sc.gains
    names = [f.name for f in PARAMETERS if f.index is not None and hasattr(g, f.name)]
    probe = tracking_gains(dataclasses.replace(g, plan_gain_scale=2.0 * g.plan_gain_scale))
    scaled = tracking_gains(g)
    index = {f.name: int(f.index) for f in PARAMETERS if f.index is not None}
    return [(index[n], float(getattr(scaled, n)) / float(getattr(g, n)), n) for n in names
            if getattr(probe, n) != getattr(g, n)]


def _gain_table(sc) -> str:
    gains = _plan_gains(sc)
    return (f"#define SS_REF_KIND {int(REF_KIND)}\n"
            f"#define SS_PLAN_HEADER {tab.HEADER}\n#define SS_PLAN_N_COLS {tab.N_COLS}\n"
            "/* the gains a plan scales (sheetsteer.problem.tracking_gains): "
            f"{', '.join(n for *_, n in gains)} */\n"
            "static const int ss_plan_gain_index[SS_PLAN_N_GAINS] = {"
            f"{', '.join(str(i) for i, *_ in gains)}}};\n"
            "static const double ss_plan_gain_factor[SS_PLAN_N_GAINS] = {"
            f"{', '.join(_num(v) for _, v, _ in gains)}}};")


#: SHEETSTEER_PLAN_* besides the planner's statuses (OnboardStatus)
PLAN_NONE = -1


def plan_status_names() -> dict[str, int]:
    """The SHEETSTEER_PLAN_* status codes (:class:`OnboardStatus`, and NONE)."""
    from sheetsteer.planning.onboard_kernel import OnboardStatus

    return {"NONE": PLAN_NONE, **{m.name: int(m) for m in OnboardStatus}}


def _onboard_defines(pb, lib) -> dict[str, object]:
    """The header's on-board planning markers (the parameters built for, the hash, the
    memory, the statuses)."""
    from sheetsteer.planning import library as libmod
    from sheetsteer.planning.onboard_kernel import table_size

    status = "\n".join(f"#define SHEETSTEER_PLAN_{k} {v if v >= 0 else f'({v})'}"
                       for k, v in plan_status_names().items())
    if lib is None:
        return {"PLAN_BUILT": "/* no plan library */", "PLAN_ON_BOARD": 0,
                "PLAN_LIBRARY_HASH": '""', "PLAN_LIBRARY_BYTES": "0L", "PLAN_N_GAINS": 1,
                "PLAN_N_U": 1, "PLAN_TABLE_MAX": 1, "PLAN_STATUS": status}
    built = [f" *   {k} = {json.dumps(v, sort_keys=True)}"
             for k, v in sorted(lib.fingerprint.items())]
    fields = f" * the fields sheetsteer_init holds to these values: {', '.join(PLAN_FIELDS)}"
    return {"PLAN_BUILT": "\n".join(["/* the plan library was built for:", *built, fields
                                     + " */"]),
            "PLAN_ON_BOARD": 1, "PLAN_LIBRARY_HASH": f'"{lib.hash}"',
            "PLAN_LIBRARY_BYTES": f"{lib.nbytes}L",
            "PLAN_N_GAINS": len(_plan_gains(pb.scenario)), "PLAN_N_U": 4 * libmod.N_INTERVALS,
            "PLAN_TABLE_MAX": table_size(libmod.N_INTERVALS, libmod.PER_INTERVAL),
            "PLAN_STATUS": status}


def _onboard_checks(pb, lib) -> str:
    """sheetsteer_init's refusal of a changed table parameter (:data:`PLAN_FIELDS`)."""
    if lib is None:
        return ""
    from sheetsteer.planning.onboard_kernel import LibField

    units = {f.name: f.unit for f in PARAMETERS}
    dflt = defaults(pb)
    lines = []
    for name, entry in PLAN_FIELDS.items():
        built = float(lib.packed[int(LibField[entry])])
        if dflt[name] != built:  # on the fly Library.check lets the frame (x target) move
            raise ConfigError(f"{name} = {dflt[name]!r}: the C plans in the plan library "
                              f"{lib.hash}'s own frame, built for {built!r}; export the "
                              f"scenario the library was built for (a train's nominal sheet)")
        why = (f"must be {built!r} [{units[name]}] with ref_kind 2: the plan library "
               f"{lib.hash} was built for it (export again for another value)")
        lines.append(f"    if (par->ref_kind > 1.5 && !(par->{name} == {_num(built)})) "
                     f"return ss_refuse(ctl, \"{name}\", {checks.c_string(why)});")
    return "\n".join(lines)


def _plans_source(lib, tr: Translator, budget_s: float) -> str:
    """sheetsteer_plans.c: the library's tables, the translated planner and the time
    budget ``budget_s`` [s] a plan must fit (on the fly the export's ``t_end_s``, less the
    time a sheet begun late has spent, as the loops refuse it: sheetsteer.nips.begin.
    plan_sheet; rest to rest none: inf)."""
    v = lib.packed
    rows = ",\n    ".join(", ".join(_num(x) for x in v[k:k + 6]) for k in range(0, len(v), 6))
    budget = _num(budget_s) if math.isfinite(budget_s) else "HUGE_VAL"
    table = (f"/* the plan library {lib.hash} (sheetsteer.planning.onboard_kernel's layout), "
             f"{lib.nbytes} bytes */\n"
             f"static const double ss_onboard_library[{len(v)}] = {{\n    {rows}\n}};\n"
             f"/* the longest plan tracked [s]: a longer one is SHEETSTEER_PLAN_WINDOW */\n"
             f"static const double ss_plan_budget_s = {budget};")
    name = {f.py: f.name for f in tr.functions}[begin.plan_sheet]
    exprs = symbolic.generated_expressions()
    model = "\n".join(csource.model_function(k, exprs[k], PLAN_MODEL_PREFIX, static=True)
                      for k in sorted(tr.model_calls))
    return template.fill(PLANS_C, HELPERS=helper_source(tr.helpers), LIBRARY=table,
                         MODEL_FUNCTIONS=model,
                         PROTOTYPES="\n".join(f.prototype() + ";" for f in tr.functions),
                         KERNELS="\n".join(f.source() for f in tr.functions), PLAN_KERNEL=name)


def sources(pb) -> dict[str, str]:
    """Every file of the export, by name (text).

    With ``reference = "onboard"`` also :data:`PLANS_C`, with the library of
    :func:`onboard_library`.

    Raises
    ------
    ConfigError
        When that library was built for other parameters than the scenario's.
    """
    check_parameters()
    tr = translate_controller()
    obs_h, obs_c, obs_tr = cobserver.library_parts(pb)  # the step on raw readings
    lib = onboard_library(pb)
    n_table = len(pb.params) - N_FIXED if lib is None else 0
    sizes = tr.vector_sizes | obs_tr.vector_sizes | {4}
    plans = {}
    if lib is not None:
        ptr = translate_planner()
        sizes |= ptr.vector_sizes
        budget = pb.scenario.t_end_s if lib.on_the_fly else math.inf
        plans[PLANS_C] = _plans_source(lib, ptr, budget)
    return {
        csource.MODEL_H: csource.model_header(sizes),
        csource.MODEL_C: csource.model_source(),
        CONTROLLER_H: _header(pb, n_table, obs_h, lib),
        CONTROLLER_C: _source(pb, tr, obs_c, obs_tr.helpers, lib),
        **plans,
        REPLAY_C: replay_source(STATUS),
    }


def write_c(pb, directory: str | Path) -> list[Path]:
    """Write the export into ``directory`` (created if missing); each file atomically."""
    from sheetsteer.files import write_text_atomic

    files = sources(pb)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in files.items():
        write_text_atomic(out / name, text)
        paths.append(out / name)
    return paths


__all__ = ["API_VERSION", "CONTROLLER_C", "CONTROLLER_H", "MEASURED_NAMES", "PARAMETERS",
           "PLANS_C", "PLAN_FIELDS", "REPLAY_C", "SHEET_FIELDS", "STATUS", "Param",
           "check_parameters", "defaults", "is_onboard", "onboard_library", "plan_status_names",
           "sheet_indices", "sources", "translate_controller", "translate_planner", "write_c"]
