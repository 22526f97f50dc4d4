"""``sheetsteer export fmu``: FMI 3.0 co-simulation FMUs of the controller, the plant, the loop.

Three kinds, each a zip with ``modelDescription.xml``, the C sources
(``sources/``, with ``buildDescription.xml``) and a binary for this platform
(``binaries/<platform>/<id>.so``, built here with the system compiler):

* ``controller``: the sampled controller of :mod:`sheetsteer.export.c`.
  Inputs: the seven measurements (``meas_*``, the units of ``samples.csv``);
  outputs: the four commands (``cmd_*``), ``mode`` (1..5 = q1..q5) and
  ``status``.  It samples at every communication point: the outputs at a
  point are the controller's step on the inputs set at that point (direct
  feedthrough; setting the inputs again at the same point redoes that step
  from the state before it), and ``fmi3DoStep`` commits it.
* ``plant``: the rigid steerable-nips plant behind its actuators (limits,
  lags, stops) and sensors (quantization, delay, freeze) of
  :mod:`sheetsteer.export.cloop`.  Inputs: the four commands, held over each
  communication step (RK4, steps of at most 1 / (control_rate_hz *
  plant_substeps)); outputs: the measurements taken at each communication
  point (``meas_*``) and the true state (``x_mm`` ...).
* ``closed-loop``: both, running the loop of ``sheetsteer simulate --rate``
  (rigid plant) with its own sample clock (k / control_rate_hz, whatever the
  communication step).  Parameters ``x0_mm``, ``y0_mm``, ``phi0_deg`` (and the
  initial wheel speeds and steering) place the sheet; outputs the true state,
  the measurements, the commands and ``mode``.

Time inside every kind is counted from the start time the importer gives
(``fmi3EnterInitializationMode``): the maneuver starts there.

Every controller parameter (:data:`sheetsteer.export.c.PARAMETERS`) is a
parameter of the FMUs that hold the controller, with its unit and
description; the plant's are the packed actuator and sensor values (limits
in rad, rad/s, rad/s^2; quanta in mm, rad, rad/s; the angles display in deg).
The defaults are the exported scenario's; the default experiment is its
run (0 .. t_end at the control period).  Changing ``x0_mm`` and friends moves
the start only: the reference (``ref_*``) stays the exported one, so export
with ``--x0 --y0 --phi0`` to track a matched reference.

Sensor noise (``sensor_noise``, off unless the scenario has it) draws from a
seeded C generator, not NumPy's ``SeedSequence`` stream: the same law as
``simulate --noise``, other numbers.

FMI 3.0 rather than 2.0: FMPy (0.3.32) imports, validates and simulates FMI
3.0 co-simulation FMUs fully, as do Dymola (2023x on), Simulink (R2023b on)
and the FMI reference tools; 3.0 has a proper Int32 for ``mode`` and
instance-local logging without the FMI 2 memory callbacks.  The FMI headers
come from the installed FMPy (``fmpy/c-code``), not from this repository.
"""

from __future__ import annotations

import math
import platform
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

from sheetsteer.export import c as export_c
from sheetsteer.export import cloop
from sheetsteer.model import actuators
from sheetsteer.model.state import MEASURED, S
from sheetsteer.result import SAMPLE_COLUMNS, SAMPLE_SCALES, STATE_COLUMNS
from sheetsteer.sensing import measurement

KINDS = ("controller", "plant", "closed-loop")
#: how the binary is built (the sources also compile with -Wextra -Werror -pedantic)
BUILD_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall")
FMU_C = "fmu.c"
DEG = math.degrees(1.0)


class FmuError(ValueError):
    """The FMU cannot be built (bad scenario, no FMPy headers, compiler failure)."""


def headers_dir() -> Path:
    """fmpy/c-code: the FMI 3.0 headers FMPy ships."""
    try:
        import fmpy
    except ImportError:
        raise FmuError("sheetsteer export fmu needs FMPy's FMI headers: "
                       "pip install 'sheetsteer[fmu]'") from None
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise FmuError(f"FMPy at {d.parent} has no c-code/fmi3Functions.h")
    return d


def model_identifier(kind: str) -> str:
    return "sheetsteer_" + kind.replace("-", "_")


def platform_tuple() -> str:
    """The FMI 3.0 platform tuple of this machine (e.g. x86_64-linux)."""
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64",
            "arm64": "aarch64"}.get(platform.machine().lower(), platform.machine().lower())
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}[platform.system()]
    return f"{arch}-{system}"


# --- the variables ---------------------------------------------------------------------
@dataclass(frozen=True)
class Var:
    """One FMU variable: its XML attributes and its C accessors (``v`` is the value)."""

    name: str
    type: str  # Float64 or Int32
    causality: str  # parameter, input, output
    get: str  # C expression of its value
    set: str | None = None  # C statement storing v (parameters and inputs)
    unit: str | None = None
    description: str = ""
    start: float | int | None = None
    variability: str | None = None  # default: fixed (parameters), continuous/discrete


#: unit definitions: name -> (SI base exponents and factor, display units)
UNITS = {
    "mm": ({"m": 1}, 1e-3, ()),
    "mm/s": ({"m": 1, "s": -1}, 1e-3, ()),
    "rad": ({"rad": 1}, 1.0, (("deg", DEG),)),
    "deg": ({"rad": 1}, 1.0 / DEG, ()),
    "rad/s": ({"rad": 1, "s": -1}, 1.0, (("deg/s", DEG),)),
    "deg/s": ({"rad": 1, "s": -1}, 1.0 / DEG, ()),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0, ()),
    "s": ({"s": 1}, 1.0, ()),
    "1/s": ({"s": -1}, 1.0, ()),
    "1/s2": ({"s": -2}, 1.0, ()),
    "Hz": ({"s": -1}, 1.0, ()),
}


def _unit(u: str | None) -> str | None:
    """A PARAMETERS/column unit as a defined unit name (None: dimensionless)."""
    if u in (None, "1"):
        return None
    return {"1/s^2": "1/s2", "rad/s^2": "rad/s2"}.get(u, u)


def _column_unit(col: str) -> str:
    for suffix, u in (("_rad_s2", "rad/s2"), ("_deg_s", "deg/s"), ("_rad_s", "rad/s"),
                      ("_mm", "mm"), ("_deg", "deg")):
        if col.endswith(suffix):
            return u
    raise AssertionError(col)


_SCALE = dict(zip(SAMPLE_COLUMNS[2:], SAMPLE_SCALES, strict=True))
MEAS_COLS = [c for c in SAMPLE_COLUMNS if c.startswith("meas_")]
CMD_COLS = [c for c in SAMPLE_COLUMNS if c.startswith("cmd_")]
#: the packed actuator entries as parameters: name, index, unit, description
ACTUATOR_PARAMS = (
    ("wheel_accel_limit_rad_s2", actuators.A_ACCEL, "rad/s2", "wheel acceleration limit"),
    ("steer_rate_limit_rad_s", actuators.A_STEER_RATE, "rad/s", "steering slew-rate limit"),
    ("steer_limit_rad", actuators.A_STEER_MAX, "rad", "mechanical steering range +-"),
    ("wheel_speed_limit_rad_s", actuators.A_SPEED, "rad/s", "wheel speed limit"),
    ("wheel_lag_s", actuators.A_WHEEL_LAG, "s", "wheel-acceleration first-order lag (0: none)"),
    ("steer_lag_s", actuators.A_STEER_LAG, "s", "steering-rate first-order lag (0: none)"),
)
#: the packed sensor entries as parameters: name, index, unit, description
SENSOR_PARAMS = (
    ("sigma_pos_mm", measurement.P_S_POS, "mm", "noise on x and y (standard deviation)"),
    ("sigma_phi_rad", measurement.P_S_PHI, "rad", "noise on the skew (standard deviation)"),
    ("sigma_wheel_rad_s", measurement.P_S_WHEEL, "rad/s",
     "noise on each wheel-speed estimate (standard deviation)"),
    ("sigma_steer_rad", measurement.P_S_STEER, "rad",
     "noise on each steering angle (standard deviation)"),
    ("pos_quantum_mm", measurement.P_Q_POS, "mm", "quantization of x and y (0: none)"),
    ("encoder_quantum_rad", measurement.P_Q_ANGLE, "rad", "wheel-encoder angle quantum"),
    ("wheel_speed_quantum_rad_s", measurement.P_Q_SPEED, "rad/s",
     "quantum of the wheel-speed estimate"),
    ("steer_quantum_rad", measurement.P_Q_STEER, "rad", "quantization of the steering angles"),
    ("freeze_at_s", measurement.P_FREEZE_AT, "s", "fault: every measurement frozen from here"),
    ("freeze_for_s", measurement.P_FREEZE_FOR, "s", "fault: for this long (0: no fault)"),
)
#: the initial plant state as parameters: name, state index, factor to the parameter's unit
INITIAL_STATE = (("x0_mm", S.X, 1.0, "mm", "initial x"), ("y0_mm", S.Y, 1.0, "mm", "initial y"),
                 ("phi0_deg", S.PHI, DEG, "deg", "initial skew"),
                 ("theta1_dot0_rad_s", S.THETA1_DOT, 1.0, "rad/s", "initial wheel speed 1"),
                 ("theta2_dot0_rad_s", S.THETA2_DOT, 1.0, "rad/s", "initial wheel speed 2"),
                 ("phi1_0_deg", S.PHI1, DEG, "deg", "initial steering 1"),
                 ("phi2_0_deg", S.PHI2, DEG, "deg", "initial steering 2"))


def _num(v) -> str:
    return export_c._num(float(v))


def _xml_double(v: float) -> str:
    """A float as xs:double (INF, -INF, NaN; repr otherwise)."""
    v = float(v)
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return "NaN" if math.isnan(v) else repr(v)


def variables(kind: str, pb) -> list[Var]:
    """The variables of one FMU kind, in value-reference order (from 1; 0 is time)."""
    sc = pb.scenario
    packed = pb.params
    has_ctl = kind in ("controller", "closed-loop")
    has_plant = kind in ("plant", "closed-loop")
    out: list[Var] = []
    for name, i, unit, text in export_c.PARAMETERS:
        if has_ctl or name in ("r_mm", "b_mm"):
            out.append(Var(name, "Float64", "parameter", f"I->par.{name}",
                           f"I->par.{name} = v;", _unit(unit), text, float(packed[int(i)])))
    if has_ctl:
        out.append(Var("max_jumps", "Int32", "parameter", "(fmi3Int32)I->par.max_jumps",
                       "I->par.max_jumps = v;", None, "most switches of a run",
                       int(sc.solver.max_jumps)))
    if has_plant:
        ap, sp = actuators.pack_actuators(sc.actuators), measurement.pack_sensors(sc.sensors)
        for name, i, unit, text in ACTUATOR_PARAMS:
            out.append(Var(name, "Float64", "parameter", f"I->ap[{i}]", f"I->ap[{i}] = v;",
                           unit, text, ap[i]))
        for name, i, unit, text in SENSOR_PARAMS:
            out.append(Var(name, "Float64", "parameter", f"I->sp[{i}]", f"I->sp[{i}] = v;",
                           unit, text, sp[i]))
        out.append(Var("sensor_noise", "Int32", "parameter",
                       f"(fmi3Int32)(I->sp[{measurement.P_NOISE}] > 0.0)",
                       f"I->sp[{measurement.P_NOISE}] = v ? 1.0 : 0.0;", None,
                       "1: add the Gaussian sensor noise (seeded by sensor_seed), 0: none",
                       int(sc.sensors.sensor_noise)))
        out.append(Var("sensor_seed", "Int32", "parameter", "(fmi3Int32)I->seed",
                       "I->seed = v;", None, "seed of the sensor noise (>= 0)",
                       int(sc.sensors.sensor_seed)))  # check_scenario: it fits
        d = measurement.P_DELAY
        out.append(Var("delay_samples", "Int32", "parameter", f"(fmi3Int32)I->sp[{d}]",
                       f"I->sp[{d}] = (double)v;", None,
                       f"measurement delay [samples, at most {cloop.MAX_DELAY}]",
                       int(sc.sensors.delay_samples)))
        out.append(Var("control_rate_hz", "Float64", "parameter", "I->rate_hz",
                       "I->rate_hz = v;", "Hz", "rate of the controller (sample clock)",
                       sc.sampled.control_rate_hz))
        out.append(Var("plant_substeps", "Int32", "parameter", "(fmi3Int32)I->n_sub",
                       "I->n_sub = v;", None, "RK4 steps of the plant per control period",
                       int(sc.sampled.plant_substeps)))
        for name, i, f, unit, text in INITIAL_STATE:
            out.append(Var(name, "Float64", "parameter", f"I->x0p[{int(i)}]",
                           f"I->x0p[{int(i)}] = v;", unit, text, float(pb.x0[int(i)]) * f))
    if kind == "controller":
        for k, col in enumerate(MEAS_COLS):
            out.append(Var(col, "Float64", "input", f"I->in[{k}]",
                           f"I->in[{k}] = v; I->evaluated = 0;", _column_unit(col),
                           "measured " + col[5:], float(pb.x0[int(MEASURED[k])])
                           * _SCALE[col], "continuous"))
        for k, col in enumerate(CMD_COLS):
            out.append(Var(col, "Float64", "output", f"ctl_u(I)[{k}] * {_num(_SCALE[col])}",
                           unit=_column_unit(col), description="command " + col[4:],
                           variability="discrete"))
    if kind == "plant":
        for k, col in enumerate(CMD_COLS):
            out.append(Var(col, "Float64", "input", f"I->in[{k}]", f"I->in[{k}] = v;",
                           _column_unit(col), "command " + col[4:], 0.0, "continuous"))
    if has_plant:
        for name, (i, f) in STATE_COLUMNS.items():
            out.append(Var(name, "Float64", "output", f"plant_z(I)[{int(i)}] * {_num(f)}",
                           unit=_column_unit(name), description="true " + name,
                           variability="continuous"))
        for k, col in enumerate(MEAS_COLS):
            out.append(Var(col, "Float64", "output",
                           f"plant_y(I)[{int(MEASURED[k])}] * {_num(_SCALE[col])}",
                           unit=_column_unit(col), description="measured " + col[5:],
                           variability="discrete"))
    if kind == "closed-loop":
        for k, col in enumerate(CMD_COLS):
            out.append(Var(col, "Float64", "output", f"I->loop.u[{k}] * {_num(_SCALE[col])}",
                           unit=_column_unit(col), description="command " + col[4:],
                           variability="discrete"))
    if has_ctl:
        out.append(Var("mode", "Int32", "output", "ctl_mode(I)",
                       description=f"the automaton's mode: 1..{len(export_c.MODES)} = "
                       f"q1..q{len(export_c.MODES)}",
                       variability="discrete"))
        out.append(Var("status", "Int32", "output", "ctl_status(I)",
                       description="the controller's last step: 0 ok, 1 singular law (last "
                       "command held), 2 too many switches, 3 Zeno", variability="discrete"))
    return out


# --- modelDescription.xml ----------------------------------------------------------------
def model_description(kind: str, pb, vars_: list[Var], token: str) -> str:
    sc = pb.scenario
    mid = model_identifier(kind)
    used = {v.unit for v in vars_ if v.unit}
    units = []
    for name in sorted(used):
        base, factor, display = UNITS[name]
        attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
        fac = "" if factor == 1.0 else f' factor="{factor!r}"'
        disp = "".join(f'<DisplayUnit name="{escape(d)}" factor="{f!r}"/>' for d, f in display)
        units.append(f'    <Unit name="{escape(name)}"><BaseUnit {attrs}{fac}/>{disp}</Unit>')
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" '
            'variability="continuous" description="simulation time"/>']
    for vr, v in enumerate(vars_, start=1):
        variability = v.variability or "fixed"
        a = [f'name="{escape(v.name)}"', f'valueReference="{vr}"', f'causality="{v.causality}"',
             f'variability="{variability}"']
        if v.causality == "output":
            a.append('initial="calculated"')
        if v.description:
            a.append(f'description="{escape(v.description, {chr(34): "&quot;"})}"')
        if v.unit:
            a.append(f'unit="{escape(v.unit)}"')
        if v.start is not None:
            a.append(f'start="{_xml_double(v.start)}"' if v.type == "Float64"
                     else f'start="{int(v.start)}"')
        rows.append(f'    <{v.type} {" ".join(a)}/>')
    outs = [vr for vr, v in enumerate(vars_, start=1) if v.causality == "output"]
    structure = "\n".join([f'    <Output valueReference="{vr}"/>' for vr in outs]
                          + [f'    <InitialUnknown valueReference="{vr}"/>' for vr in outs])
    step = 1.0 / sc.sampled.control_rate_hz
    what = {"controller": "the sampled steerable-nips controller (measurements in, commands "
                          "and mode out)",
            "plant": "the rigid steerable-nips plant with its actuators and sensors "
                     "(commands in, measurements out)",
            "closed-loop": "the steerable-nips sampled loop: controller, rigid plant, "
                           "actuators, sensors"}[kind]
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("sheetsteer")
    except PackageNotFoundError:  # pragma: no cover - a source tree without metadata
        __version__ = "unknown"
    scen = (f"scenario x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, phi0 = {sc.phi0_deg:g} deg, "
            f"{sc.sampled.control_rate_hz:g} Hz")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="{mid}"
  description="{escape(what)}; {escape(scen)}"
  generationTool="sheetsteer {escape(__version__)} (sheetsteer export fmu)"
  instantiationToken="{token}"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="{mid}"
    canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    hasEventMode="false"/>
  <UnitDefinitions>
{chr(10).join(units)}
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="{sc.t_end_s!r}" stepSize="{step!r}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
{structure}
  </ModelStructure>
</fmiModelDescription>
"""


def build_description(kind: str, files: list[str]) -> str:
    srcs = "\n".join(f'      <SourceFile name="{f}"/>' for f in files if f.endswith(".c"))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{model_identifier(kind)}">
    <SourceFileSet language="C99">
{srcs}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


# --- fmu.c ---------------------------------------------------------------------------------
#: the FMI 3.0 functions fmu.c implements; every other one is a stub returning fmi3Error
IMPLEMENTED = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation", "fmi3InstantiateScheduledExecution", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
    "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3SetInt32", "fmi3DoStep",
    "fmi3EnterStepMode",
}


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


def _accessors(vars_: list[Var], typ: str, ctype: str) -> tuple[str, str]:
    gets, sets = [], []
    for vr, v in enumerate(vars_, start=1):
        if v.type != typ:
            continue
        gets.append(f"    case {vr}: *v = ({ctype})({v.get}); return 1;")
        if v.set:
            when = "input" if v.causality == "input" else "parameter"
            sets.append(f"    case {vr}: if (!can_set_{when}(I)) return -1; {v.set} return 1;")
    return "\n".join(gets), "\n".join(sets)


def fmu_source(kind: str, vars_: list[Var], token: str, header: str) -> str:
    g64, s64 = _accessors(vars_, "Float64", "fmi3Float64")
    g32, s32 = _accessors(vars_, "Int32", "fmi3Int32")
    n_in = sum(v.causality == "input" for v in vars_)
    has_ctl = kind in ("controller", "closed-loop")
    has_plant = kind in ("plant", "closed-loop")
    checks = [f'if (!isfinite({v.get})) return bad(I, "{v.name} is not finite");'
              if math.isfinite(v.start) else  # e.g. t_lateral_done_s = inf: never done
              f'if (isnan({v.get})) return bad(I, "{v.name} is not a number");'
              for v in vars_ if v.type == "Float64" and v.causality == "parameter"]
    if has_plant:
        checks += [f'if (!(I->ap[{i}] {"> 0.0" if "lag" not in n else ">= 0.0"})) '
                   f'return bad(I, "{n} must be {"> 0" if "lag" not in n else ">= 0"}");'
                   for n, i, _, _ in ACTUATOR_PARAMS]
        checks += [f'if (!(I->sp[{i}] >= 0.0)) return bad(I, "{n} must be >= 0");'
                   for n, i, _, _ in SENSOR_PARAMS]
        checks += [f'if (I->sp[{measurement.P_DELAY}] < 0 || I->sp[{measurement.P_DELAY}] > '
                   f'{cloop.MAX_DELAY}) return bad(I, "delay_samples must be 0..'
                   f'{cloop.MAX_DELAY}");',
                   'if (!(I->rate_hz > 0.0)) return bad(I, "control_rate_hz must be > 0");',
                   'if (I->n_sub < 1) return bad(I, "plant_substeps must be >= 1");',
                   'if (I->seed < 0) return bad(I, "sensor_seed must be >= 0");']
    check_c = "\n    ".join(checks)
    if kind == "controller":
        build = """if (sheetsteer_init(&I->ctl0, &I->par) != SHEETSTEER_OK) {
        return bad(I, "the controller parameters are invalid (sheetsteer_init)");
    }
    I->ctl = I->ctl0;
    I->evaluated = 0;"""
    elif kind == "plant":
        build = """{
        double x0[SS_N_STATE]; int i;
        for (i = 0; i < SS_N_STATE; ++i) x0[i] = I->x0p[i];
        for (i = 0; i < 3; ++i) x0[INIT_ANGLE[i]] = I->x0p[INIT_ANGLE[i]] * (M_PI_ / 180.0);
        if (ss_plant_init(&I->plant, x0, I->ap, I->sp, I->par.r_mm, I->par.b_mm,
                          (unsigned long)I->seed) != 0) {
            return bad(I, "the plant parameters are invalid");
        }
        ss_plant_measure(&I->plant, I->time - I->t0, I->y);
    }"""
    else:
        build = """{
        double x0[SS_N_STATE]; int i, st;
        for (i = 0; i < SS_N_STATE; ++i) x0[i] = I->x0p[i];
        for (i = 0; i < 3; ++i) x0[INIT_ANGLE[i]] = I->x0p[INIT_ANGLE[i]] * (M_PI_ / 180.0);
        st = ss_loop_init(&I->loop, &I->par, x0, I->ap, I->sp, 1.0 / I->rate_hz, I->n_sub,
                          (unsigned long)I->seed);
        if (st != 0) return bad(I, "the parameters are invalid (ss_loop_init)");
    }"""
    if kind == "controller":
        step = """ctl_u(I);  /* the sample at this point, if not yet taken */
    I->ctl0 = I->ctl;
    I->evaluated = 0;"""
    elif kind == "plant":
        step = """{
        const double hs = 1.0 / (I->rate_hz * (double)I->n_sub);
        long n = (long)ceil(h / hs - 1e-6);
        double u[SHEETSTEER_N_CMD]; int k;
        for (k = 0; k < SHEETSTEER_N_CMD; ++k) u[k] = I->in[k] / CMD_SCALE[k];
        if (n < 1) n = 1;
        ss_plant_advance(&I->plant, u, h, n);
        ss_plant_measure(&I->plant, t + h - I->t0, I->y);
    }"""
    else:
        step = """{
        int st = ss_loop_advance(&I->loop, t + h - I->t0);
        if (st == SHEETSTEER_MAX_JUMPS || st == SHEETSTEER_ZENO) {
            log_msg(I, fmi3Warning, st == SHEETSTEER_ZENO ? "Zeno switching: the run ends"
                    : "more than max_jumps switches: the run ends");
            *terminateSimulation = fmi3True;
        }
    }"""
    finite = ""
    if has_plant:
        z = "I->plant.z" if kind == "plant" else "I->loop.plant.z"
        finite = f"""{{ int i; for (i = 0; i < SS_N_Z; ++i) if (!isfinite({z}[i])) {{
        log_msg(I, fmi3Error, "non-finite plant state"); I->phase = PH_ERROR; return fmi3Error;
    }} }}"""
    tables = ""
    if kind == "controller":
        tables += ("static const double MEAS_SCALE[SHEETSTEER_N_MEAS] = {"
                   + ", ".join(_num(_SCALE[c]) for c in MEAS_COLS) + "};\n")
    if kind == "plant":
        tables += ("static const double CMD_SCALE[SHEETSTEER_N_CMD] = {"
                   + ", ".join(_num(_SCALE[c]) for c in CMD_COLS) + "};\n")
    if has_plant:
        tables += ("static const int INIT_ANGLE[3] = {"
                   + ", ".join(str(int(i)) for _, i, f, _, _ in INITIAL_STATE if f != 1.0)
                   + "}; /* initial-state entries given in deg */\n")
    can_set_input = ("static int can_set_input(Inst *I) { return I->phase == PH_INIT || "
                     "I->phase == PH_STEP; }" if n_in else "")
    fields = ["    sheetsteer_params par;"]
    if kind == "controller":
        fields += ["    sheetsteer_controller ctl0, ctl; /* before, after this point's sample */",
                   "    int evaluated, mode, status;", "    double u[SHEETSTEER_N_CMD];"]
    if has_plant:
        fields += ["    double ap[SS_N_ACT], sp[SS_N_SENS], x0p[SS_N_STATE], rate_hz;",
                   "    long n_sub, seed;"]
    if kind == "plant":
        fields += ["    ss_plant plant;", "    double y[SS_N_STATE];"]
    if kind == "closed-loop":
        fields += ["    ss_loop loop;"]
    fields.append(f"    double in[{max(n_in, 1)}];")
    defaults = []
    for v in vars_:
        if v.set and v.start is not None:
            defaults.append("    { " + ("fmi3Float64" if v.type == "Float64" else "fmi3Int32")
                            + f" v = {_num(v.start) if v.type == 'Float64' else int(v.start)};"
                            + f" {v.set} }}")
    defaults_c = "\n".join(defaults)
    ctl_helpers = ""
    if kind == "controller":
        ctl_helpers = """static const double *ctl_u(Inst *I)
{
    if (!I->evaluated) {
        double meas[SHEETSTEER_N_MEAS]; int k;
        for (k = 0; k < SHEETSTEER_N_MEAS; ++k) meas[k] = I->in[k] / MEAS_SCALE[k];
        I->ctl = I->ctl0;
        I->status = sheetsteer_step(&I->ctl, I->time - I->t0, meas, I->u, &I->mode);
        I->evaluated = 1;
    }
    return I->u;
}
static fmi3Int32 ctl_mode(Inst *I) { ctl_u(I); return I->mode; }
static fmi3Int32 ctl_status(Inst *I) { ctl_u(I); return I->status; }
"""
    elif kind == "closed-loop":
        ctl_helpers = """static const double *plant_z(Inst *I) { return I->loop.plant.z; }
static const double *plant_y(Inst *I) { return I->loop.y; }
static fmi3Int32 ctl_mode(Inst *I) { return I->loop.mode; }
static fmi3Int32 ctl_status(Inst *I) { return I->loop.status; }
"""
    else:
        ctl_helpers = """static const double *plant_z(Inst *I) { return I->plant.z; }
static const double *plant_y(Inst *I) { return I->y; }
"""
    outputs_c = "\n".join(f"    case {vr}:" for vr, v in enumerate(vars_, start=1)
                          if v.causality == "output")
    includes = '#include "sheetsteer_controller.h"'
    if has_plant:
        includes += f'\n#include "{cloop.LOOP_H}"'
    del has_ctl
    return f"""/* FMI 3.0 co-simulation wrapper of the sheetsteer {kind}.
 * GENERATED by `sheetsteer export fmu --kind {kind}`: do not edit.
 * Build: cc -std=c99 -O2 -shared -fPIC -fvisibility=hidden -I<FMI 3.0 headers> *.c -lm
 * The instance is the only allocation (FMI 3.0 has no memory callbacks); no global state.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
{includes}

#define TOKEN "{token}"
#define M_PI_ {math.pi!r}
enum {{ PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR }};

{tables}
typedef struct {{
    fmi3String name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int logging, phase;
    double time, t0;
{chr(10).join(fields)}
}} Inst;

static void log_msg(Inst *I, fmi3Status st, const char *msg)
{{
    if (I->logger && (I->logging || st > fmi3Warning)) {{
        I->logger(I->env, st, st > fmi3Warning ? "logStatusError" : "logEvents", msg);
    }}
}}

static int bad(Inst *I, const char *msg)
{{
    log_msg(I, fmi3Error, msg);
    return -1;
}}

static void set_defaults(Inst *I)
{{
    sheetsteer_params_default(&I->par);
{defaults_c}
    memset(I->in, 0, sizeof I->in);
}}

static int can_set_parameter(Inst *I)
{{
    return I->phase == PH_INSTANTIATED || I->phase == PH_INIT;
}}
{can_set_input}

/* the model from the parameters, at I->time (0 on success) */
static int build(Inst *I)
{{
    {check_c}
    {build}
    return 0;
}}

{ctl_helpers}
/* 1 for an output: before the step mode, reading one builds the model from the parameters */
static int is_output(fmi3ValueReference vr)
{{
    switch (vr) {{
{outputs_c}
        return 1;
    }}
    return 0;
}}

static int fresh(Inst *I, const fmi3ValueReference vr[], size_t nvr)
{{
    size_t i;
    if (I->phase != PH_INSTANTIATED && I->phase != PH_INIT) return 0;
    for (i = 0; i < nvr; ++i) {{
        if (is_output(vr[i])) return build(I);
    }}
    return 0;
}}

static int get_f64(Inst *I, fmi3ValueReference vr, fmi3Float64 *v)
{{
    switch (vr) {{
    case 0: *v = I->time; return 1;
{g64}
    }}
    return 0;
}}

static int set_f64(Inst *I, fmi3ValueReference vr, fmi3Float64 v)
{{
    switch (vr) {{
{s64}
    }}
    (void)v;
    return 0;
}}

static int get_i32(Inst *I, fmi3ValueReference vr, fmi3Int32 *v)
{{
    switch (vr) {{
{g32}
    }}
    (void)v;
    return 0;
}}

static int set_i32(Inst *I, fmi3ValueReference vr, fmi3Int32 v)
{{
    switch (vr) {{
{s32}
    }}
    (void)v;
    return 0;
}}

FMI3_Export const char *fmi3GetVersion(void) {{ return fmi3Version; }}

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[])
{{
    (void)nCategories; (void)categories;
    ((Inst *)instance)->logging = loggingOn;
    return fmi3OK;
}}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
    fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)instanceEnvironment; (void)logMessage;
    return NULL; /* co-simulation only */
}}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
    fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)instanceEnvironment; (void)logMessage; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    return NULL; /* co-simulation only */
}}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName,
    fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{{
    Inst *I;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instantiationToken && strcmp(instantiationToken, TOKEN) != 0) {{
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "instantiationToken does not match this FMU");
        return NULL;
    }}
    if (eventModeUsed) {{
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   "this FMU has no event mode");
        return NULL;
    }}
    I = (Inst *)calloc(1, sizeof(Inst));
    if (!I) return NULL;
    I->name = instanceName;
    I->env = instanceEnvironment;
    I->logger = logMessage;
    I->logging = loggingOn;
    I->phase = PH_INSTANTIATED;
    set_defaults(I);
    return I;
}}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) {{ free(instance); }}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
    fmi3Boolean toleranceDefined, fmi3Float64 tolerance, fmi3Float64 startTime,
    fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{{
    Inst *I = (Inst *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (I->phase != PH_INSTANTIATED) return fmi3Error;
    I->time = I->t0 = startTime;
    I->phase = PH_INIT;
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{{
    Inst *I = (Inst *)instance;
    if (I->phase != PH_INIT) return fmi3Error;
    if (build(I) != 0) {{
        I->phase = PH_ERROR;
        return fmi3Error;
    }}
    I->phase = PH_STEP;
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{{
    Inst *I = (Inst *)instance;
    return I->phase == PH_STEP ? fmi3OK : fmi3Error;
}}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{{
    ((Inst *)instance)->phase = PH_TERMINATED;
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{{
    Inst *I = (Inst *)instance;
    I->phase = PH_INSTANTIATED;
    I->time = I->t0 = 0.0;
    set_defaults(I);
    return fmi3OK;
}}

static fmi3Status unknown_vr(Inst *I, fmi3ValueReference vr, const char *what)
{{
    char msg[96];
    snprintf(msg, sizeof msg, "%s: no variable with value reference %u", what, (unsigned)vr);
    log_msg(I, fmi3Error, msg);
    return fmi3Error;
}}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
    size_t nvr, fmi3Float64 values[], size_t nValues)
{{
    Inst *I = (Inst *)instance;
    size_t i;
    if (nvr != nValues) return fmi3Error;
    if (I->phase == PH_ERROR || fresh(I, vr, nvr) != 0) return fmi3Error;
    for (i = 0; i < nvr; ++i) {{
        if (!get_f64(I, vr[i], &values[i])) return unknown_vr(I, vr[i], "fmi3GetFloat64");
    }}
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
    size_t nvr, const fmi3Float64 values[], size_t nValues)
{{
    Inst *I = (Inst *)instance;
    size_t i;
    if (nvr != nValues) return fmi3Error;
    for (i = 0; i < nvr; ++i) {{
        int r = set_f64(I, vr[i], values[i]);
        if (r == 0) return unknown_vr(I, vr[i], "fmi3SetFloat64");
        if (r < 0) {{
            log_msg(I, fmi3Error, "fmi3SetFloat64: this variable cannot be set now");
            return fmi3Error;
        }}
    }}
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
    size_t nvr, fmi3Int32 values[], size_t nValues)
{{
    Inst *I = (Inst *)instance;
    size_t i;
    if (nvr != nValues) return fmi3Error;
    if (I->phase == PH_ERROR || fresh(I, vr, nvr) != 0) return fmi3Error;
    for (i = 0; i < nvr; ++i) {{
        if (!get_i32(I, vr[i], &values[i])) return unknown_vr(I, vr[i], "fmi3GetInt32");
    }}
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[],
    size_t nvr, const fmi3Int32 values[], size_t nValues)
{{
    Inst *I = (Inst *)instance;
    size_t i;
    if (nvr != nValues) return fmi3Error;
    for (i = 0; i < nvr; ++i) {{
        int r = set_i32(I, vr[i], values[i]);
        if (r == 0) return unknown_vr(I, vr[i], "fmi3SetInt32");
        if (r < 0) {{
            log_msg(I, fmi3Error, "fmi3SetInt32: this variable cannot be set now");
            return fmi3Error;
        }}
    }}
    return fmi3OK;
}}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
    fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
    fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
    fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{{
    Inst *I = (Inst *)instance;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t;
    if (I->phase != PH_STEP) return fmi3Error;
    if (!(h > 0.0) || fabs(t - I->time) > 1e-9 * (1.0 + fabs(t))) {{
        log_msg(I, fmi3Error, "fmi3DoStep: the step must start at the current time and be > 0");
        return fmi3Error;
    }}
    {step}
    {finite}
    I->time = t + h;
    *lastSuccessfulTime = I->time;
    return fmi3OK;
}}

/* --- the rest of FMI 3.0: not supported -------------------------------------------------- */
{_stubs(header)}"""


# --- the FMU ---------------------------------------------------------------------------------
#: the largest FMI Int32 (``sensor_seed`` is one)
INT32_MAX = 2**31 - 1


def sources(pb, kind: str, token: str | None = None) -> dict[str, str]:
    """The C sources of one FMU kind, by file name (fmu.c last)."""
    if kind not in KINDS:
        raise FmuError(f"--kind must be one of {', '.join(KINDS)}, got {kind!r}")
    check_scenario(pb.scenario, kind)
    token = token or "{" + str(uuid.uuid4()) + "}"
    files = {k: v for k, v in export_c.sources(pb).items() if k != export_c.REPLAY_C}
    if kind != "controller":
        files.update(cloop.sources())
    header = (headers_dir() / "fmi3FunctionTypes.h").read_text()
    files[FMU_C] = fmu_source(kind, variables(kind, pb), token, header)
    return files


def check_scenario(sc, kind: str) -> None:
    """One-line refusals of what the FMUs do not model."""
    if kind != "controller":
        if sc.contact.plant != "rigid":
            raise FmuError("the plant and closed-loop FMUs hold the rigid plant: "
                           "plant = 'compliant' is not offered")
        if sc.sensors.delay_samples > cloop.MAX_DELAY:
            raise FmuError(f"delay_samples must be <= {cloop.MAX_DELAY} in an FMU, got "
                           f"{sc.sensors.delay_samples}")
        if sc.sensors.sensor_seed > INT32_MAX:
            raise FmuError(f"sensor_seed must be in 0 .. {INT32_MAX} in an FMU (an FMI Int32 "
                           f"parameter), got {sc.sensors.sensor_seed}")
    if not sc.sampled.control_rate_hz > 0:
        raise FmuError("the FMUs are sampled: control_rate_hz must be > 0 (--rate)")


def compile_binary(src_dir: Path, kind: str, out: Path) -> None:
    """Build the shared library with the system compiler (cc, else gcc)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise FmuError("no C compiler (cc or gcc) on PATH: the FMU needs one to build its binary")
    cmd = [cc, *BUILD_FLAGS,
           f"-I{headers_dir()}", f"-I{src_dir}", *sorted(str(p) for p in src_dir.glob("*.c")),
           "-lm", "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        first = (r.stderr.strip().splitlines() or ["(no message)"])[0]
        raise FmuError(f"building the {kind} FMU's binary failed: {first}")


def write_fmu(pb, kind: str, path: str | Path) -> Path:
    """Build the FMU of ``kind`` for problem ``pb`` and write it to ``path`` atomically."""
    from sheetsteer.files import atomic_path

    files = sources(pb, kind)
    token = re.search(r'#define TOKEN "(.*?)"', files[FMU_C]).group(1)
    mid = model_identifier(kind)
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="sheetsteer-fmu-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, text in files.items():
            (src / name).write_text(text)
        lib = Path(tmp) / f"{mid}.so"
        compile_binary(src, kind, lib)
        md = model_description(kind, pb, variables(kind, pb), token)
        with atomic_path(path) as part:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", md)
                z.write(lib, f"binaries/{platform_tuple()}/{mid}.so")
                for name, text in files.items():
                    z.writestr(f"sources/{name}", text)
                z.writestr("sources/buildDescription.xml", build_description(kind, list(files)))
    return path


__all__ = ["KINDS", "FmuError", "Var", "check_scenario", "model_description", "sources",
           "variables", "write_fmu"]
