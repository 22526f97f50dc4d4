"""``sheetsteer export c DIR``: the sampled controller as a self-contained C99 library.

What is written (:func:`write_c`), for one maneuver (a :class:`~sheetsteer.problem.Problem`):

* ``sheetsteer_model.h/.c``: the generated model functions, printed from the
  SymPy model by SymPy's C printer, and the plant kernels
  (:mod:`sheetsteer.export.csource`);
* ``sheetsteer_controller.h/.c``: the parameters as a struct whose defaults
  are this maneuver's configured values, the control laws, references and
  guards translated from their ``@jitable`` kernels
  (:mod:`sheetsteer.export.ctranslate`: law_q1..law_q4 and the guards of
  :mod:`sheetsteer.nips.automaton` with everything they call), the edge table
  read from the automaton object (:func:`sheetsteer.nips.compiled.edge_table`),
  the plan's table for ``reference = "optimal"``, and the mode machine of
  :class:`sheetsteer.hybrid.Controller` (guards on each sample, dwell,
  priority, at most MAX_CHAIN edges per sample, a singular law holds the
  last command) as C in ``templates/sheetsteer_controller.c`` (the
  templates are filled by :mod:`sheetsteer.export.template`);
* ``replay.c``: a program that reads a ``samples.csv`` and writes the same
  table with the mode and the commands recomputed by the C controller.

The C API (``sheetsteer_controller.h``)::

    sheetsteer_params par;  sheetsteer_controller ctl;  double u[4];  int mode;
    sheetsteer_params_default(&par);            /* the exported scenario's values */
    par.k_x = 20.0;                             /* any field may be changed */
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) ...   /* bad parameters */
    /* every period T: t [s]; x, y [mm], phi [rad], th1', th2' [rad/s], phi1, phi2 [rad] */
    const double meas[7] = {x, y, phi, th1d, th2d, phi1, phi2};
    int st = sheetsteer_step(&ctl, t, meas, u, &mode);  /* u: th1'', th2'' [rad/s^2],
                           phi1', phi2' [rad/s]; mode 1..5 = q1..q5; st: SHEETSTEER_OK,
                           _SINGULAR (held last command), _MAX_JUMPS, _ZENO */
    sheetsteer_reset(&ctl);                     /* back to q3, ready for the next sheet */

Resets: the automaton's resets (the steering set to zero on q1 -> q4 and
q1 -> q3) act on the plant state; a sampled controller cannot move the
plant, so, as in :class:`sheetsteer.hybrid.Controller`, they are not applied
(the q3/q4 laws steer to zero instead).
"""

from __future__ import annotations

from pathlib import Path

from sheetsteer.export import checks, csource, template
from sheetsteer.export.ctranslate import ARR, PK, D, Translator, helper_source
from sheetsteer.hybrid.sampled_controller import MAX_CHAIN
from sheetsteer.model.state import MEASURED, N_STATE, STATE_LABELS
from sheetsteer.nips.automaton import GUARDS, LAWS, N_PACKED, PLAN_DWELL, REF_TABLE, P
from sheetsteer.nips.compiled import MODES, edge_table, mode_index

CONTROLLER_H = "sheetsteer_controller.h"
CONTROLLER_C = "sheetsteer_controller.c"
REPLAY_C = "replay.c"
#: the Gaussian elimination the kernels' ss_solveN call (a template)
SOLVE_C = "ss_solve.c"
#: entries of the packed vector before the plan's table
N_FIXED = REF_TABLE

#: every controller parameter: (struct field, packed index, unit, description)
PARAMETERS = (
    ("r_mm", P.R, "mm", "wheel radius"),
    ("b_mm", P.B, "mm", "half the spacing of the two nips"),
    ("k_x", P.K_X, "1/s", "q1/q2 velocity-error gain on x"),
    ("q_x", P.Q_X, "1/s^2", "q1/q2 position-error gain on x"),
    ("k_y", P.K_Y, "1/s", "q1 velocity-error gain on y"),
    ("q_y", P.Q_Y, "1/s^2", "q1 position-error gain on y"),
    ("k_phi", P.K_PHI, "1/s", "q1 velocity-error gain on phi"),
    ("q_phi", P.Q_PHI, "1/s^2", "q1 position-error gain on phi"),
    ("q_delta", P.Q_DELTA, "1/s", "q1/q2 constraint-error gain"),
    ("kanayama_kx", P.KANAYAMA_KX, "1/s", "Kanayama's K_x in q3 and q4"),
    ("wheel_servo", P.WHEEL_SERVO, "1/s", "q3 wheel-speed servo bandwidth"),
    ("steer_servo", P.STEER_SERVO, "1/s", "q3/q4 servo holding the steering at zero"),
    ("wheel_speed_low_rad_s", P.SPEED_LOW, "rad/s", "q1 -> q2/q3 below this wheel speed"),
    ("wheel_speed_high_rad_s", P.SPEED_HIGH, "rad/s", "q2/q3 -> q1 above this wheel speed"),
    ("aligned_y_mm", P.ALIGNED_Y, "mm", "lateral error of the hand-over to q4"),
    ("aligned_phi_deg", P.ALIGNED_PHI_DEG, "deg", "skew error of the hand-over to q4"),
    ("aligned_steer_deg", P.ALIGNED_STEER_DEG, "deg", "largest steering at the hand-over"),
    ("q2_min_conditioning", P.Q2_MIN_COND, "1", "least E2 conditioning for q2"),
    ("t_lateral_done_s", P.T_LATERAL_DONE, "s", "when the lateral reference is complete"),
    ("approach_servo", P.APPROACH_SERVO, "1/s", "q4 common-mode wheel-speed servo"),
    ("approach_min_horizon_mm", P.APPROACH_HORIZON, "mm", "q4 least distance of its gains"),
    ("approach_turn_rate", P.APPROACH_TURN, "1/s", "q4 skew rate k_turn"),
    ("turn_servo", P.TURN_SERVO, "1/s", "q4 differential-mode (turn) servo"),
    ("handover_speed_tol_mm_s", P.HANDOVER_SPEED_TOL, "mm/s", "slack of the hand-over sector"),
    ("hold_enter_pos_mm", P.HOLD_POS_IN, "mm", "q4 -> q5 with x and y errors within this"),
    ("hold_enter_phi_deg", P.HOLD_PHI_IN_DEG, "deg", "q4 -> q5 with the skew within this"),
    ("hold_enter_steer_deg", P.HOLD_STEER_IN_DEG, "deg", "q4 -> q5 with the steering within this"),
    ("hold_exit_pos_mm", P.HOLD_POS_OUT, "mm", "q5 -> q4 with an x or y error beyond this"),
    ("hold_exit_phi_deg", P.HOLD_PHI_OUT_DEG, "deg", "q5 -> q4 with a skew beyond this"),
    ("hold_servo", P.HOLD_SERVO, "1/s", "q5 wheel-speed servo bandwidth"),
    ("hold_pose_gain", P.HOLD_POSE_GAIN, "1/s", "q5 gain of the pose anchor"),
    ("hold_accel_rad_s2", P.HOLD_ACCEL, "rad/s^2", "q5 largest wheel acceleration"),
    ("x_target_mm", P.REF + 0, "mm", "target x"),
    ("y_target_mm", P.REF + 1, "mm", "target y"),
    ("phi_target_rad", P.REF + 2, "rad", "target skew"),
    ("ref_dy_mm", P.REF + 3, "mm", "reference: y0 - y_target"),
    ("ref_dphi_rad", P.REF + 4, "rad", "reference: phi0 - phi_target"),
    ("ref_amplitude_mm", P.REF + 5, "mm", "reference: amplitude of the sinusoid"),
    ("ref_omega_rad_s", P.REF + 6, "rad/s", "reference: angular frequency of the sinusoid"),
    ("ref_phase_rad", P.REF + 7, "rad", "reference: start phase of the sinusoid"),
    ("ref_travel_mm", P.REF + 8, "mm", "reference: travel of the lateral correction"),
    ("process_speed_mm_s", P.REF + 9, "mm/s", "process speed (0: rest to rest)"),
    ("ref_dx_mm", P.REF + 10, "mm", "reference: timing error removed on the fly"),
    ("ref_kind", N_PACKED, "1", "reference kind: 0 the paper's sinusoid, 1 the plan's table"),
    ("plan_steer_gain", N_PACKED + 1, "1/s", "q2/q3 servo onto the plan's steering"),
    ("min_dwell_s", PLAN_DWELL, "s", "least time in a mode before a dwell edge fires"),
)

#: status codes of sheetsteer_step, in order
STATUS = ("OK", "SINGULAR", "MAX_JUMPS", "ZENO")
#: the measured values the step function takes, in order
MEASURED_NAMES = tuple(STATE_LABELS[i] for i in MEASURED)


def check_parameters() -> None:
    """PARAMETERS names every entry of the packed vector before the table, once."""
    idx = sorted(int(i) for _, i, _, _ in PARAMETERS)
    if idx != list(range(N_FIXED)):
        raise AssertionError(f"PARAMETERS covers {idx}, not 0..{N_FIXED - 1}")


def translate_controller() -> Translator:
    """The laws and guards of the automaton, and everything they call, as C."""
    tr = Translator()
    for m in MODES:
        tr.function(LAWS[m], [D, ARR, PK])
    for g in GUARDS:
        tr.function(g, [D, ARR, PK])
    unmeasured = [f"xs[{i}]" for i in range(N_STATE) if i not in MEASURED]
    for f in tr.functions:
        for ln in f.lines:
            if any(u in ln for u in unmeasured):  # the laws read only what is measured
                raise AssertionError(f"{f.name} reads a state the controller does not measure")
    return tr


_num = checks.cnum


def _header(pb, n_table: int) -> str:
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
        FIELDS="\n".join(f"    double {n}; /* [{u}] {d} */" for n, _, u, d in PARAMETERS))


def _source(pb, tr: Translator) -> str:
    """sheetsteer_controller.c: templates/sheetsteer_controller.c with the generated parts."""
    packed = pb.params
    table = packed[N_FIXED:]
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
        f"    xs[{i}] = {f'meas[{MEASURED.index(i)}]' if i in MEASURED else '0.0'};"
        f"{'' if i in MEASURED else ' /* not measured: read by no law or guard */'}"
        for i in range(N_STATE))
    return template.fill(
        CONTROLLER_C, N_EDGES=len(et.names), MODE0=mode_index(pb.mode0),
        DWELL_INDEX=int(PLAN_DWELL), SOLVERS=_solvers(tr), HELPERS=helper_source(tr.helpers),
        PLAN_TABLE=table_c, EDGES=edge_c,
        PROTOTYPES="\n".join(f.prototype() + ";" for f in tr.functions),
        KERNELS="\n".join(f.source() for f in tr.functions),
        LAW_CASES="\n".join(f"    case {k}: return {law_fns[LAWS[m]]}(t, xs, p); /* {m.value} */"
                             for k, m in enumerate(MODES)),
        GUARD_CASES="\n".join(f"    case {k}: return {law_fns[g]}(t, xs, p);"
                               for k, g in enumerate(GUARDS)),
        DEFAULTS="\n".join(f"    par->{n} = {_num(packed[int(i)])};" for n, i, _, _ in PARAMETERS),
        MAX_JUMPS=pb.scenario.solver.max_jumps, PLAN_TABLE_DEFAULT=table_default,
        **_init_checks(pb.scenario),
        PACK="\n".join(f"    ctl->p.fixed[{int(i)}] = par->{n};" for n, i, _, _ in PARAMETERS),
        MODE_NAMES=", ".join(f'"{m.value}"' for m in MODES), N_MODES=len(MODES),
        STATE_OF_MEAS=state_of_meas)


#: the scenario values the library's rules read as constants (no field of sheetsteer_params)
CONSTANTS = ("sheet_length_mm", "sheet_width_mm")


def _init_checks(sc) -> dict[str, str]:
    """sheetsteer_init's checks: every field in its range, then the rules between fields
    (all from :mod:`sheetsteer.model.ranges`, through :mod:`sheetsteer.export.checks`)."""
    lines, available = [], {}
    fields = [(n, u) for n, _, u, _ in PARAMETERS] + [("max_jumps", "1")]
    for n, u in fields:
        lines.append(f"    if (!({checks.condition(f'par->{n}', checks.param_range(n))})) "
                     f"return ss_refuse(ctl, \"{n}\", "
                     f"{checks.c_string(checks.rule(checks.param_range(n), u))});")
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


def sources(pb) -> dict[str, str]:
    """Every file of the export, by name (text)."""
    from sheetsteer.export.replay import replay_source

    check_parameters()
    tr = translate_controller()
    n_table = len(pb.params) - N_FIXED
    return {
        csource.MODEL_H: csource.model_header(tr.vector_sizes | {4}),
        csource.MODEL_C: csource.model_source(),
        CONTROLLER_H: _header(pb, n_table),
        CONTROLLER_C: _source(pb, tr),
        REPLAY_C: replay_source(),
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


__all__ = ["CONTROLLER_C", "CONTROLLER_H", "MEASURED_NAMES", "PARAMETERS", "REPLAY_C", "STATUS",
           "check_parameters", "sources", "translate_controller", "write_c"]
