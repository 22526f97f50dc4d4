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
  last command) as a small C template;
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
                           phi1', phi2' [rad/s]; mode 1..4 = q1..q4; st: SHEETSTEER_OK,
                           _SINGULAR (held last command), _MAX_JUMPS, _ZENO */
    sheetsteer_reset(&ctl);                     /* back to q3, ready for the next sheet */

Resets: the automaton's resets (the steering set to zero on q1 -> q4 and
q1 -> q3) act on the plant state; a sampled controller cannot move the
plant, so, as in :class:`sheetsteer.hybrid.Controller`, they are not applied
(the q3/q4 laws steer to zero instead).
"""

from __future__ import annotations

import math
from pathlib import Path

from sheetsteer.export import csource
from sheetsteer.export.ctranslate import ARR, PK, D, Translator, helper_source
from sheetsteer.hybrid.sampled_controller import MAX_CHAIN
from sheetsteer.model.state import MEASURED, N_STATE, STATE_LABELS
from sheetsteer.nips.automaton import GUARDS, LAWS, N_PACKED, PLAN_DWELL, REF_TABLE, P
from sheetsteer.nips.compiled import MODES, edge_table, mode_index

CONTROLLER_H = "sheetsteer_controller.h"
CONTROLLER_C = "sheetsteer_controller.c"
REPLAY_C = "replay.c"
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


def _num(v: float) -> str:
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    if math.isnan(v):
        return "NAN"
    return repr(float(v))


def _header(pb, n_table: int) -> str:
    fields = "\n".join(f"    double {n}; /* [{u}] {d} */" for n, _, u, d in PARAMETERS)
    status = "\n".join(f"#define SHEETSTEER_{s} {k}" for k, s in enumerate(STATUS))
    sc = pb.scenario
    return f"""/* The steerable-nips sampled controller.
 * GENERATED by `sheetsteer export c`: do not edit.
 *
 * Scenario: x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, phi0 = {sc.phi0_deg:g} deg -> target
 * ({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g} deg),
 * reference "{pb.system.kind}", process speed {sc.reference.process_speed_mm_s:g} mm/s.
 * Units: mm, rad, s.  C99, no allocation, no global state, only <math.h>.
 *
 *   sheetsteer_params par;  sheetsteer_controller ctl;  double u[4];  int mode;
 *   sheetsteer_params_default(&par);         defaults: the exported scenario's values
 *   sheetsteer_init(&ctl, &par);             SHEETSTEER_OK, or SHEETSTEER_BAD_PARAMS
 *   status = sheetsteer_step(&ctl, t_s, meas, u, &mode);
 *       meas = x, y [mm], phi [rad], theta1_dot, theta2_dot [rad/s], phi1, phi2 [rad];
 *       u = theta1_ddot, theta2_ddot [rad/s^2], phi1_dot, phi2_dot [rad/s];
 *       mode 1..4 = q1..q4; status SHEETSTEER_OK, _SINGULAR (a singular law: the last
 *       command is held), _MAX_JUMPS (more than max_jumps switches), _ZENO (more than
 *       {MAX_CHAIN} switches in one sample: the mode is left as it was).
 *   sheetsteer_reset(&ctl);                  back to the initial mode, same parameters
 */
#ifndef SHEETSTEER_CONTROLLER_H
#define SHEETSTEER_CONTROLLER_H

#include "{csource.MODEL_H}"

{status}
#define SHEETSTEER_BAD_PARAMS (-1)
#define SHEETSTEER_N_MEAS 7
#define SHEETSTEER_N_CMD 4
/* entries of the packed parameter vector before the plan's table */
#define SS_N_FIXED {N_FIXED}
/* length of the exported plan's table (0: the paper's reference) */
#define SHEETSTEER_PLAN_TABLE_LEN {n_table}

typedef struct {{
{fields}
    long max_jumps; /* [1] most switches of a run (SHEETSTEER_MAX_JUMPS beyond) */
    const double *plan_table; /* the plan's table (ref_kind 1); default: the exported one */
    long plan_table_len; /* its length */
}} sheetsteer_params;

/* the packed parameters the kernels read: the fixed block, then the plan's table */
typedef struct {{
    double fixed[SS_N_FIXED];
    const double *table;
    long table_len;
}} ss_packed;

typedef struct {{
    ss_packed p;
    int mode;            /* index 0..3 of q1..q4 */
    double t_entry;      /* when the mode was entered [s] */
    long jumps;          /* switches so far */
    long singular_samples; /* samples where a law was singular */
    long max_jumps;
    double u[SHEETSTEER_N_CMD]; /* the last command */
}} sheetsteer_controller;

void sheetsteer_params_default(sheetsteer_params *par);
int sheetsteer_init(sheetsteer_controller *ctl, const sheetsteer_params *par);
void sheetsteer_reset(sheetsteer_controller *ctl);
int sheetsteer_step(sheetsteer_controller *ctl, double t_s, const double meas[SHEETSTEER_N_MEAS],
                    double cmd[SHEETSTEER_N_CMD], int *mode);
/* "q1".."q4" for a mode number 1..4 */
const char *sheetsteer_mode_name(int mode);

#endif
"""


def _source(pb, tr: Translator) -> str:
    packed = pb.params
    table = packed[N_FIXED:]
    n_table = len(table)
    et = edge_table(pb.automaton)
    dwell = pb.scenario.switching.min_dwell_s
    for d in et.min_dwell_s:
        if d not in (0.0, dwell):
            raise ValueError(f"an edge dwell {d} is neither 0 nor min_dwell_s = {dwell}")
    defaults = "\n".join(f"    par->{n} = {_num(packed[int(i)])};" for n, i, _, _ in PARAMETERS)
    packs = "\n".join(f"    ctl->p.fixed[{int(i)}] = par->{n};" for n, i, _, _ in PARAMETERS)
    checks = " ||\n        ".join(f"!isfinite(par->{n})" for n, _, _, _ in PARAMETERS
                                   if n not in ("t_lateral_done_s",))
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
    laws = "\n".join(f"    case {k}: return {law_fns[LAWS[m]]}(t, xs, p); /* {m.value} */"
                     for k, m in enumerate(MODES))
    guards = "\n".join(f"    case {k}: return {law_fns[g]}(t, xs, p);"
                       for k, g in enumerate(GUARDS))
    names = ", ".join(f'"{m.value}"' for m in MODES)
    kernels = "\n".join(f.source() for f in tr.functions)
    state_of_meas = "\n".join(
        f"    xs[{i}] = {f'meas[{MEASURED.index(i)}]' if i in MEASURED else '0.0'};"
        f"{'' if i in MEASURED else ' /* not measured: read by no law or guard */'}"
        for i in range(N_STATE))
    protos = "\n".join(f.prototype() + ";" for f in tr.functions)
    return f"""/* GENERATED by `sheetsteer export c`: do not edit (see {CONTROLLER_H}). */
#include "{CONTROLLER_H}"

#define SS_N_EDGES {len(et.names)}
#define SS_MAX_CHAIN {MAX_CHAIN}
#define SS_MODE0 {mode_index(pb.mode0)}

static double ss_min(double a, double b) {{ return b < a ? b : a; }}
static double ss_max(double a, double b) {{ return b > a ? b : a; }}

static double ss_p(const ss_packed *p, long i)
{{
    return i < SS_N_FIXED ? p->fixed[i] : p->table[i - SS_N_FIXED];
}}

{_solvers(tr)}
{helper_source(tr.helpers)}
{table_c}
/* the automaton's edges (sheetsteer.nips.compiled.edge_table of the automaton object) */
{edge_c}

/* --- the kernels, translated from sheetsteer.nips.automaton and sheetsteer.control --- */
{protos}

{kernels}
static ss_v4 ss_law(int mode, double t, double *xs, const ss_packed *p)
{{
    switch (mode) {{
{laws}
    }}
    return ss_nan_v4();
}}

static double ss_guard(int guard, double t, double *xs, const ss_packed *p)
{{
    switch (guard) {{
{guards}
    }}
    return -1.0;
}}

/* --- the API ---------------------------------------------------------------------- */
void sheetsteer_params_default(sheetsteer_params *par)
{{
{defaults}
    par->max_jumps = {pb.scenario.solver.max_jumps};
    par->plan_table = {table_default};
    par->plan_table_len = SHEETSTEER_PLAN_TABLE_LEN;
}}

int sheetsteer_init(sheetsteer_controller *ctl, const sheetsteer_params *par)
{{
    if ({checks}) {{
        return SHEETSTEER_BAD_PARAMS;
    }}
    if (par->r_mm <= 0.0 || par->b_mm <= 0.0 || par->min_dwell_s < 0.0 ||
        par->wheel_speed_high_rad_s <= par->wheel_speed_low_rad_s || par->max_jumps < 1) {{
        return SHEETSTEER_BAD_PARAMS;
    }}
    if (par->ref_kind > 0.5 && (par->plan_table == 0 || par->plan_table_len < 5 + 20 ||
        par->plan_table_len != 5 + 20 * (long)par->plan_table[0])) {{
        return SHEETSTEER_BAD_PARAMS;
    }}
{packs}
    ctl->p.table = par->plan_table;
    ctl->p.table_len = par->plan_table_len;
    ctl->max_jumps = par->max_jumps;
    sheetsteer_reset(ctl);
    return SHEETSTEER_OK;
}}

void sheetsteer_reset(sheetsteer_controller *ctl)
{{
    int i;
    ctl->mode = SS_MODE0;
    ctl->t_entry = 0.0;
    ctl->jumps = 0;
    ctl->singular_samples = 0;
    for (i = 0; i < SHEETSTEER_N_CMD; ++i) {{
        ctl->u[i] = 0.0;
    }}
}}

const char *sheetsteer_mode_name(int mode)
{{
    static const char *const names[4] = {{{names}}};
    return (mode >= 1 && mode <= 4) ? names[mode - 1] : "?";
}}

/* One sample, as sheetsteer.hybrid.Controller.step: take the enabled edge of highest
 * priority (lowest number) while one is enabled, then the new mode's law. */
int sheetsteer_step(sheetsteer_controller *ctl, double t_s, const double meas[SHEETSTEER_N_MEAS],
                    double cmd[SHEETSTEER_N_CMD], int *mode)
{{
    double xs[SS_N_STATE];
    const double dwell = ctl->p.fixed[{int(PLAN_DWELL)}];
    int m = ctl->mode, n_chain = 0, it, e, i, status = SHEETSTEER_OK, finite = 1;
    ss_v4 u;
{state_of_meas}
    for (it = 0; it <= SS_MAX_CHAIN; ++it) {{
        int best = -1;
        for (e = 0; e < SS_N_EDGES; ++e) {{
            if (ss_edge_source[e] != m) continue;
            if (t_s - ctl->t_entry < (ss_edge_dwell[e] ? dwell : 0.0)) continue;
            if (ss_guard(ss_edge_guard[e], t_s, xs, &ctl->p) >= 0.0 &&
                (best < 0 || ss_edge_priority[e] < ss_edge_priority[best])) {{
                best = e;
            }}
        }}
        if (best < 0) break;
        ++n_chain;
        m = ss_edge_target[best];
        ctl->t_entry = t_s;
    }}
    if (n_chain == SS_MAX_CHAIN + 1) {{ /* Zeno: the mode stays, the last command is held */
        ctl->jumps += n_chain;
        for (i = 0; i < SHEETSTEER_N_CMD; ++i) cmd[i] = ctl->u[i];
        *mode = ctl->mode + 1;
        return SHEETSTEER_ZENO;
    }}
    ctl->mode = m;
    ctl->jumps += n_chain;
    u = ss_law(m, t_s, xs, &ctl->p);
    for (i = 0; i < SHEETSTEER_N_CMD; ++i) {{
        if (!isfinite(u.v[i])) finite = 0;
    }}
    if (finite) {{
        for (i = 0; i < SHEETSTEER_N_CMD; ++i) ctl->u[i] = u.v[i];
    }} else {{
        ++ctl->singular_samples;
        status = SHEETSTEER_SINGULAR;
    }}
    if (ctl->jumps > ctl->max_jumps) status = SHEETSTEER_MAX_JUMPS;
    for (i = 0; i < SHEETSTEER_N_CMD; ++i) cmd[i] = ctl->u[i];
    *mode = m + 1;
    return status;
}}
"""


def _solvers(tr: Translator) -> str:
    """Gaussian elimination with partial pivoting for each n the kernels solve (a template)."""
    out = []
    for n in sorted({int(ln.split("ss_solve")[1].split("(")[0])
                     for f in tr.functions for ln in f.lines if "ss_solve" in ln}):
        out.append(f"""/* x = A^-1 b (A row-major {n} x {n}); a zero pivot gives a non-finite x */
static ss_v{n} ss_solve{n}(ss_v{n * n} a, ss_v{n} b)
{{
    int i, j, k;
    for (k = 0; k < {n}; ++k) {{
        int piv = k;
        for (i = k + 1; i < {n}; ++i) {{
            if (fabs(a.v[i * {n} + k]) > fabs(a.v[piv * {n} + k])) piv = i;
        }}
        if (piv != k) {{
            for (j = 0; j < {n}; ++j) {{
                double s = a.v[k * {n} + j]; a.v[k * {n} + j] = a.v[piv * {n} + j];
                a.v[piv * {n} + j] = s;
            }}
            {{ double s = b.v[k]; b.v[k] = b.v[piv]; b.v[piv] = s; }}
        }}
        for (i = k + 1; i < {n}; ++i) {{
            double f = a.v[i * {n} + k] / a.v[k * {n} + k];
            for (j = k; j < {n}; ++j) a.v[i * {n} + j] -= f * a.v[k * {n} + j];
            b.v[i] -= f * b.v[k];
        }}
    }}
    for (i = {n} - 1; i >= 0; --i) {{
        double s = b.v[i];
        for (j = i + 1; j < {n}; ++j) s -= a.v[i * {n} + j] * b.v[j];
        b.v[i] = s / a.v[i * {n} + i];
    }}
    return b;
}}
""")
    return "\n".join(out)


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
