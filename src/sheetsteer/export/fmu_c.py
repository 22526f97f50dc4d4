"""fmu.c: the FMI 3.0 wrapper of :mod:`sheetsteer.export.fmu`, templates/fmu.c filled in.

Generated here: each variable's accessors (``get_f64`` / ``set_f64`` ...), the
parameters' defaults, their checks and the stubs of the FMI functions the FMU
does not offer.  The checks come from :mod:`sheetsteer.export.checks` (the
scenario's ranges and relations, :mod:`sheetsteer.model.ranges`):

* a command input (the plant's) must be finite: ``fmi3Set*`` refuses another
  value with ``fmi3Error`` and a message naming the input, and keeps the value
  it had; a measurement input (the controller's) takes any value, which the
  controller screens (:mod:`sheetsteer.nips.board`: a NaN, infinite or
  out-of-range reading is treated as missing and ``status`` reports it);
* the parameters may be set in any order, so they are checked together when
  the model is built (``fmi3ExitInitializationMode``, or reading an output
  before it): each in its range, then the rules between them that
  ``sheetsteer_init`` does not check itself.  A refusal names the parameter.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

from sheetsteer.export import checks, cloop, template
from sheetsteer.export.c import CONSTANTS as LIBRARY_CONSTANTS
from sheetsteer.export.c import PARAMETERS
from sheetsteer.model.ranges import FINITE

FMU_C = "fmu.c"
#: the FMI 3.0 functions fmu.c implements; every other one is a stub returning fmi3Error
IMPLEMENTED = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation", "fmi3InstantiateScheduledExecution", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
    "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3SetInt32", "fmi3DoStep",
    "fmi3EnterStepMode",
}
#: scenario values the FMUs' rules read as constants: the sheet, and the run's length
CONSTANTS = (*LIBRARY_CONSTANTS, "t_end_s")


def var_range(v, onboard: bool = False):
    """The range a variable's values must lie in (None for an output or a measurement).

    A measurement (the controller's ``meas_*`` inputs, the sensors controller's ``raw_*``)
    may take any value: the controller screens it (a bad one is treated as missing,
    ``status`` says so).  With on-board planning (``onboard``: reference "onboard", the
    plan library in the sources) ``ref_kind`` may be 2 too, as ``sheetsteer_init`` takes it.
    """
    if v.causality == "input":
        return None if v.name.startswith(("meas_", "raw_")) else FINITE
    if v.causality != "parameter":
        return None
    r = replace(checks.param_range(v.name), off=None)  # the FMUs are sampled: rate > 0
    if v.name == "delay_samples":  # the FMU's fixed delay line
        r = replace(r, hi=min(r.hi, cloop.MAX_DELAY))
    if onboard and v.name == "ref_kind":
        r = replace(r, hi=2)
    return r


def _stubs(header: str) -> str:
    """A stub, returning an error, of every function type of fmi3FunctionTypes.h not in
    IMPLEMENTED (FMPy, as any importer, binds them all)."""
    out = []
    for ret, name, args in re.findall(r"typedef\s+([\w\s\*]+?)\s*(fmi3\w+)TYPE\s*\((.*?)\);",
                                      header, re.S):
        if name in IMPLEMENTED or "(*" in ret:
            continue
        args = " ".join(args.split())
        names = [] if args == "void" else [
            re.findall(r"(\w+)\s*(?:\[\s*\])?\s*$", a.strip())[0] for a in args.split(",")]
        uses = " ".join(f"(void){n};" for n in names)
        body = "return fmi3Error;" if ret.strip() == "fmi3Status" else "return 0;"
        if names:
            body = f'{uses}\n    if (instance) log_msg((Inst *)instance, fmi3Error, "{name} ' \
                   f'is not supported");\n    {body}'
        out.append(f"FMI3_Export {ret.strip()} {name}({args})\n{{\n    {body}\n}}\n")
    return "\n".join(out)


def _accessors(vars_, typ: str, ctype: str) -> tuple[str, str]:
    gets, sets = [], []
    for vr, v in enumerate(vars_, start=1):
        if v.type != typ:
            continue
        gets.append(f"    case {vr}: *v = ({ctype})({v.get}); return 1;")
        if v.set:
            when = "input" if v.causality == "input" else "parameter"
            guard = ""
            if v.causality == "input" and var_range(v):  # parameters: checked when built
                guard = (f" if (!({checks.condition('v', var_range(v))})) return "
                         f'out_of_range(I, "{v.name}", "must be finite", (double)v);')
            sets.append(f"    case {vr}: if (!can_set_{when}(I)) return -1;{guard} "
                        f"{v.set} return 1;")
    return "\n".join(gets), "\n".join(sets)


#: the plant FMUs' initial wheel speeds and steering angles: the actuator limit each must lie
#: within (+-), and the factor from the limit's unit to the parameter's
INITIAL_LIMITS = {
    **dict.fromkeys(("theta1_dot0_rad_s", "theta2_dot0_rad_s"), ("wheel_speed_limit_rad_s", 1.0)),
    **dict.fromkeys(("phi1_0_deg", "phi2_0_deg"), ("steer_limit_rad", 180.0 / math.pi)),
}


def _initial_state_checks(vars_) -> list[str]:
    """The plant's start within its own actuator limits (:data:`INITIAL_LIMITS`).

    No scenario parameter holds these (a scenario starts at rest, steering straight), so
    the table gives them only FINITE; the rule is the actuator model's, which never takes
    a state beyond those limits (an initial steering of -1e300 deg used to be taken, and
    stepped)."""
    get = {v.name: (v.get, v.unit) for v in vars_ if v.causality == "parameter"}
    out = []
    for name, (lim, f) in INITIAL_LIMITS.items():
        if name not in get:
            continue
        (expr, unit), (lim_expr, _) = get[name], get[lim]
        rule = checks.c_string(f"must be within +-{lim} [{unit}]")
        out.append(f"    if (!(fabs({expr}) <= ({lim_expr}) * {checks.cnum(f)})) return "
                   f'out_of_range(I, "{name}", {rule}, {expr});')
    return out


def _checks(kind: str, vars_, sc) -> tuple[str, str, str]:
    """(the build's checks, the relation kernels, the step's check) of one kind."""
    lines, available = [], {}
    onboard = sc.reference.reference == "onboard"
    for v in vars_:
        r = var_range(v, onboard)
        if v.causality != "parameter" or r is None:
            continue
        rule = checks.c_string(checks.rule(r, v.unit))
        lines.append(f"    if (!({checks.condition(v.get, r)})) return out_of_range(I, "
                     f'"{v.name}", {rule}, (double)({v.get}));')
        src = checks.scenario_expr(v.name, v.get)
        if src:
            available[src[0]] = src[1]
    library = set()
    if kind != "plant":  # sheetsteer_init checks the rules among its own fields
        library = {s for n, *_ in PARAMETERS if (s := checks.scenario_expr(n, n))} | {
            ("max_jumps", "max_jumps")}
        library = {s[0] for s in library} | set(LIBRARY_CONSTANTS)
    constants = {k: getattr(sc, k) for k in CONSTANTS}
    kernels, rels = checks.relations(available, constants, prefix="ss_f_",
                                     skip=lambda args: all(a in library for a in args))
    lines += [f"    if (!({cond})) return bad(I, {checks.c_string('invalid parameters: ' + why)});"
              for cond, _, why in rels]
    lines += _initial_state_checks(vars_)
    if kind not in ("controller", "controller-sensors") and sc.sensing.sensing == "edges":
        rate = sc.sampled.control_rate_hz  # the sensors' scans and the observer's period
        rule = checks.c_string(f"must be {rate:g} Hz under sensing = edges (the edge "
                               "sensors' and the observer's period are fixed at export)")
        lines.append(f"    if (!(I->rate_hz == {checks.cnum(rate)})) return out_of_range(I, "
                     f'"control_rate_hz", {rule}, I->rate_hz);')
    step = ""
    if kind not in ("controller", "controller-sensors"):  # a step of more control periods
        # than one run may hold
        step = ("    if (!(ss_f_output_rows_margin(I->rate_hz, h) >= 0.0)) {\n"
                "        log_msg(I, fmi3Error, \"fmi3DoStep: communicationStepSize covers more "
                "control periods than one run may hold\");\n        return fmi3Error;\n    }")
        assert "ss_f_output_rows_margin" in kernels
        if kind == "plant" and sc.sensing.sensing == "edges":  # one sensor sample a period
            step += ("\n    if (!(fabs(h * I->rate_hz - 1.0) <= 1e-9)) {\n        log_msg(I, "
                     "fmi3Error, \"fmi3DoStep: under sensing = edges the plant samples its "
                     "sensors once per control period: communicationStepSize must be "
                     "1 / control_rate_hz\");\n        return fmi3Error;\n    }")
    return "\n".join(lines), kernels, step


def fmu_source(kind: str, vars_, token: str, header: str, tables: str, sc) -> str:
    """fmu.c: templates/fmu.c with the variables' accessors, defaults, checks and tables."""
    g64, s64 = _accessors(vars_, "Float64", "fmi3Float64")
    g32, s32 = _accessors(vars_, "Int32", "fmi3Int32")
    check_c, kernels, step = _checks(kind, vars_, sc)
    defaults = []
    for v in vars_:
        if v.set and v.start is not None:
            value = checks.cnum(v.start) if v.type == "Float64" else int(v.start)
            defaults.append("    { " + ("fmi3Float64" if v.type == "Float64" else "fmi3Int32")
                            + f" v = {value}; {v.set} }}")
    names = ("/* each variable's name by value reference (1, 2, ...), for the log */\n"
             f"#define SS_N_VARS {len(vars_)}\n"
             "static const char *const VAR_NAMES[SS_N_VARS + 1] = {\"?\", "
             + ", ".join(f'"{v.name}"' for v in vars_) + "};\n")
    return template.fill(
        FMU_C, KIND=f"SS_FMU_{kind.replace('-', '_').upper()}",
        N_IN=sum(v.causality == "input" for v in vars_), TOKEN=token, TABLES=tables + names,
        DEFAULTS="\n".join(defaults), CHECKS=check_c, RELATION_KERNELS=kernels, STEP_CHECK=step,
        OUTPUT_CASES="\n".join(f"    case {vr}:" for vr, v in enumerate(vars_, start=1)
                                if v.causality == "output"),
        GET_FLOAT64=g64, SET_FLOAT64=s64, GET_INT32=g32, SET_INT32=s32, STUBS=_stubs(header))


__all__ = ["CONSTANTS", "FMU_C", "IMPLEMENTED", "fmu_source", "var_range"]
