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
* ``controller-sensors``: the controller on raw sensor readings (``sensing = "edges"``):
  inputs the raw readings (``raw_*``, :data:`sheetsteer.estimation.raw.RAW_COLUMNS`:
  the three edge sensors' values, flags, ages, scans and views, the wheel counts, the
  steering angles, the speed interface's readings); the library's
  ``sheetsteer_step_sensors`` runs the C observer (translated from
  :mod:`sheetsteer.estimation`) and the controller on its estimate; outputs the commands,
  ``mode``, ``status`` and the estimate ``est_x_mm``, ``est_y_mm``, ``est_phi_deg``.
  It samples as ``controller`` does.
* ``closed-loop``: both, running the loop of ``sheetsteer simulate --rate``
  (rigid plant) with its own sample clock (k / control_rate_hz, whatever the
  communication step).  Parameters ``x0_mm``, ``y0_mm``, ``phi0_deg`` (and the
  initial wheel speeds and steering) place the sheet, whose reference the
  controller builds from its first measurement (as a board does); outputs the
  true state, the measurements, the commands and ``mode``.

Under ``sensing = "edges"`` (:func:`is_edges`) the plant and the closed loop hold the
edge sensors and encoders too (:mod:`sheetsteer.export.csensors`, translated from the
sensing kernels): the plant outputs each communication point's raw readings (``raw_*``,
the controller-sensors kind's inputs in their order), and the closed loop's controller
steps on them (``sheetsteer_step_sensors``, its observer inside; outputs also the raw
readings and ``est_*``), as ``simulate --sensing edges`` does.  Their sensors' scans and
the observer's period are the export's: ``control_rate_hz`` must stay the exported rate.

Time inside every kind is counted from the start time the importer gives
(``fmi3EnterInitializationMode``): the maneuver starts there.

Every controller parameter (:data:`sheetsteer.export.c.PARAMETERS`) is a
parameter of the FMUs that hold the controller, with its unit and
description; the plant's are the packed actuator and sensor values (limits
in rad, rad/s, rad/s^2; quanta in mm, rad, rad/s; the angles display in deg).
The defaults are the exported scenario's; the default experiment is its
run (0 .. t_end at the control period).  The controller builds each sheet's
reference at its first sample from that sample's measurement, so ``x0_mm`` and
friends start a sheet that the controller registers from where it is.

Bad calls are refused with ``fmi3Error`` and a logged line naming the
variable (:mod:`sheetsteer.export.fmu_c`; docs/guide/deploy-bad-calls.md): the
parameters' ranges and the rules between them are the scenario's
(:mod:`sheetsteer.model.ranges`), checked when the model is built; a
non-finite input, a call in the wrong state and a bad step are refused at once.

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

KINDS = ("controller", "plant", "closed-loop", "controller-sensors")
#: the kinds that hold the controller alone (no plant)
CONTROLLER_KINDS = ("controller", "controller-sensors")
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


#: the ``status`` output's description: the codes of sheetsteer_step
STATUS_TEXT = "the controller's last step (sheetsteer_step): " + ", ".join(
    f"{k} {text}" for k, text in enumerate((
        "ok", "singular law (last command held)", "too many switches", "Zeno",
        "bad measurement (treated as missing)", "safe command (cannot go on)",
        "time not advancing (refused)")))

#: the plan_status output's description: sheetsteer_plan_status's codes (the header's)
PLAN_STATUS_TEXT = "the sheet's on-board plan (sheetsteer_plan_status): " + ", ".join(
    f"{v} {k.lower()}" for k, v in sorted(export_c.plan_status_names().items(),
                                          key=lambda kv: kv[1]))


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
    has_ctl = kind in ("controller", "closed-loop", "controller-sensors")
    has_plant = kind in ("plant", "closed-loop")
    out: list[Var] = []
    defaults = export_c.defaults(pb)
    for f in export_c.PARAMETERS:
        if has_ctl or f.name in ("r_mm", "b_mm"):
            out.append(Var(f.name, "Float64", "parameter", f"I->par.{f.name}",
                           f"I->par.{f.name} = v;", _unit(f.unit), f.text, defaults[f.name]))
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
                       f"(fmi3Int32)I->sp[{measurement.P_NOISE}]",
                       # stored as set, so that its range check (0 or 1) sees it: a
                       # nonzero value used to be taken as 1
                       f"I->sp[{measurement.P_NOISE}] = (double)v;", None,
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
    if kind == "controller-sensors":
        out += _sensor_variables()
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
    if has_plant and is_edges(sc):
        out += _raw_outputs()
    if kind == "closed-loop":
        for k, col in enumerate(CMD_COLS):
            out.append(Var(col, "Float64", "output", f"I->loop.u[{k}] * {_num(_SCALE[col])}",
                           unit=_column_unit(col), description="command " + col[4:],
                           variability="discrete"))
        if is_edges(sc):
            out += _estimate_outputs()
    if has_ctl:
        out.append(Var("mode", "Int32", "output", "ctl_mode(I)",
                       description=f"the automaton's mode: 1..{len(export_c.MODES)} = "
                       f"q1..q{len(export_c.MODES)}",
                       variability="discrete"))
        out.append(Var("status", "Int32", "output", "ctl_status(I)",
                       description=STATUS_TEXT, variability="discrete"))
        out.append(Var("plan_status", "Int32", "output", "ctl_plan_status(I)",
                       description=PLAN_STATUS_TEXT, variability="discrete"))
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
                           "actuators, sensors",
            "controller-sensors": "the sampled steerable-nips controller on raw sensor "
                                  "readings (its observer inside; commands, mode and "
                                  "estimate out)"}[kind]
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
def _sensor_variables() -> list[Var]:
    """The controller-sensors kind's raw inputs (mm, rad, s, the flags 0/1), its commands
    and its estimate."""
    from sheetsteer.estimation.raw import RAW_COLUMNS

    out = [Var(col, "Float64", "input", f"I->in[{k}]", f"I->in[{k}] = v; I->evaluated = 0;",
               _raw_unit(col), "raw reading " + col[4:], 0.0, "continuous")
           for k, col in enumerate(RAW_COLUMNS)]
    for k, col in enumerate(CMD_COLS):
        out.append(Var(col, "Float64", "output", f"ctl_u(I)[{k}] * {_num(_SCALE[col])}",
                       unit=_column_unit(col), description="command " + col[4:],
                       variability="discrete"))
    return out + _estimate_outputs()


def _estimate_outputs() -> list[Var]:
    """The observer's estimate of the pose (``est_x_mm``, ``est_y_mm``, ``est_phi_deg``)."""
    return [Var(col, "Float64", "output", f"ctl_estimate(I)[{k}] * {_num(f)}",
                unit=_column_unit(col), description="the observer's estimate of " + col[4:],
                variability="discrete")
            for k, (col, f) in enumerate((("est_x_mm", 1.0), ("est_y_mm", 1.0),
                                          ("est_phi_deg", math.degrees(1.0))))]


def _raw_outputs() -> list[Var]:
    """The plant's raw readings under ``sensing = "edges"`` (the controller-sensors kind's
    inputs, in their order: :data:`sheetsteer.estimation.raw.RAW_COLUMNS`)."""
    from sheetsteer.estimation.raw import RAW_COLUMNS

    return [Var(col, "Float64", "output", f"plant_raw(I)[{k}]", unit=_raw_unit(col),
                description="raw reading " + col[4:], variability="discrete")
            for k, col in enumerate(RAW_COLUMNS)]


def is_edges(sc) -> bool:
    """The scenario's controller sees edge sensors (``sensing = "edges"``): the plant FMU
    gives the raw readings, the closed loop's controller steps on them."""
    return sc.sensing.sensing == "edges"


def _raw_unit(col: str) -> str | None:
    """A raw column's unit: mm, rad, rad/s, s, or none (flags, counts, views)."""
    for suffix, unit in (("_mm", "mm"), ("_rad_s", "rad/s"), ("_rad", "rad"), ("_s", "s")):
        if col.endswith(suffix):
            return _unit(unit)
    return None


def _tables(kind: str) -> str:
    """The unit and index tables fmu.c reads (C declarations)."""
    tables = ""
    if kind == "controller":
        tables += ("static const double MEAS_SCALE[SHEETSTEER_N_MEAS] = {"
                   + ", ".join(_num(_SCALE[c]) for c in MEAS_COLS) + "};\n")
    if kind == "plant":
        tables += ("static const double CMD_SCALE[SHEETSTEER_N_CMD] = {"
                   + ", ".join(_num(_SCALE[c]) for c in CMD_COLS) + "};\n")
    if kind not in CONTROLLER_KINDS:
        tables += ("static const int INIT_ANGLE[3] = {"
                   + ", ".join(str(int(i)) for _, i, f, _, _ in INITIAL_STATE if f != 1.0)
                   + "}; /* initial-state entries given in deg */\n")
    return tables


def fmu_source(kind: str, vars_: list[Var], token: str, header: str, sc) -> str:
    """fmu.c of one kind (:func:`sheetsteer.export.fmu_c.fmu_source`)."""
    from sheetsteer.export import fmu_c

    return fmu_c.fmu_source(kind, vars_, token, header, _tables(kind), sc)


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
    if kind not in CONTROLLER_KINDS:
        edges = is_edges(pb.scenario)
        files.update(cloop.sources(edges))
        if edges:
            from sheetsteer.export import csensors

            sens, sizes = csensors.sources(pb, files[export_c.CONTROLLER_H])
            model_h = files["sheetsteer_model.h"]
            missing = [n for n in sorted(sizes) if f"}} ss_v{n};" not in model_h]
            if missing:  # pragma: no cover - the observer's translation declares them
                raise FmuError(f"the sensors' C needs vector types {missing}")
            files.update(sens)
    header = (headers_dir() / "fmi3FunctionTypes.h").read_text()
    files[FMU_C] = fmu_source(kind, variables(kind, pb), token, header, pb.scenario)
    return files


def check_scenario(sc, kind: str) -> None:
    """One-line refusals of what the FMUs do not model."""
    if kind not in CONTROLLER_KINDS:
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


__all__ = ["CONTROLLER_KINDS", "KINDS", "FmuError", "Var", "check_scenario",
           "model_description", "sources", "variables", "write_fmu"]
