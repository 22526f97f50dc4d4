"""Bad calls refused by the FMUs and by the C library (issue 19, item 1).

* The table of ranges (:mod:`sheetsteer.model.ranges`), which the parameter groups
  validate against and the C checks are printed from, probed at each bound through
  ``paper_scenario``: what the table says is what ``Scenario`` refuses and accepts.
* ``sheetsteer_init`` refuses every field out of its range and names it.
* Twelve bad calls through FMPy's FMI 3 API (tests/fmu_bad_calls.py), each
  refused with fmi3Error (or a NULL instance) and a message naming the variable, and
  seeded random sequences of calls (Hypothesis stateful testing) against a model of
  the FMI state machine, on the closed loop (ideal and edge sensing), the plant and
  the controller.
* A C harness calling the library and the FMUs' entry points with bad and good
  calls, under AddressSanitizer and UndefinedBehaviorSanitizer.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.stateful import (  # noqa: E402
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

from sheetsteer import paper_scenario  # noqa: E402
from sheetsteer.export import c as export_c  # noqa: E402
from sheetsteer.export import checks, fmu  # noqa: E402
from sheetsteer.model.ranges import RANGES, Range  # noqa: E402
from sheetsteer.problem import Problem  # noqa: E402
from sheetsteer.scenario import _GROUPS, ConfigError, flat_keys  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
import fmu_bad_calls  # noqa: E402

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
RATE = 2000.0


# --- the table against the groups' validation ----------------------------------------------
def _outside(r: Range) -> list[float]:
    out = [math.nan]
    step = 1 if r.integer else None
    for bound, closed, down in ((r.lo, r.lo_closed, True), (r.hi, r.hi_closed, False)):
        if math.isinf(bound):
            continue
        if closed:
            out.append(bound - step if step and down else bound + step if step
                       else math.nextafter(bound, -math.inf if down else math.inf))
        else:
            out.append(bound)
    if r.integer:
        out.append(r.lo + 0.5)
    return [v for v in out if r.off is None or v != r.off]


def _inside(r: Range) -> list[float]:
    out = []
    for bound, closed, down in ((r.lo, r.lo_closed, True), (r.hi, r.hi_closed, False)):
        if math.isinf(bound):
            continue
        out.append(bound if closed else math.nextafter(bound, math.inf if down else -math.inf))
    return out


def _value(name: str, v: float):
    r = RANGES[name]
    return int(v) if r.integer and float(v).is_integer() else v


@pytest.mark.parametrize("name", sorted(RANGES))
def test_the_table_refuses_and_accepts_as_the_scenario(name):
    """Just outside each bound (and NaN, and a fraction for a count) the scenario refuses
    with the parameter's name; at or just inside it the parameter's group accepts it."""
    r = RANGES[name]
    for v in _outside(r):
        assert not r.holds(v), (name, v)
        with pytest.raises(ConfigError, match=name.split("_")[0]):
            paper_scenario(**{name: _value(name, v)})
    group = flat_keys()[name]
    if not group or name in ("wheel_speed_high_rad_s", "approach_servo", "hold_servo",
                             "hold_enter_fraction", "hold_exit_fraction",
                             "side_fov_mm", "lead_fov_mm"):
        # checked with the other fields of its rule (the Scenario, the relations; a field
        # of view must hold a pixel, SensingParams)
        return
    for v in _inside(r):
        assert r.holds(v), (name, v)
        _GROUPS[group](**{name: _value(name, v)})  # no error


def test_every_c_parameter_has_a_range_from_the_table():
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE))
    names = {n for n, *_ in export_c.PARAMETERS}
    for kind in fmu.KINDS:
        names |= {v.name for v in fmu.variables(kind, pb) if v.causality == "parameter"}
    for n in sorted(names):
        r = checks.param_range(n)
        assert n in checks.DERIVED or checks.SOURCES[n][0] in RANGES, n
        assert not r.holds(math.nan), n
    # a scaled range: steer_limit_rad is steer_limit_deg's (0, 90) in rad
    assert checks.param_range("steer_limit_rad").hi == pytest.approx(math.pi / 2, rel=1e-15)
    assert checks.param_range("sigma_pos_mm").lo == 0.0


# --- sheetsteer_init ---------------------------------------------------------------------------
def _init_harness(cases: list[tuple[str, str]]) -> str:
    lines = []
    for field, value in cases:
        lines.append(f"    sheetsteer_params_default(&par); par.{field} = {value};\n"
                     f"    st = sheetsteer_init(&ctl, &par);\n"
                     f'    printf("%d %s|%s\\n", st, sheetsteer_bad_param(&ctl), '
                     f"sheetsteer_bad_rule(&ctl));")
    return ("#include <math.h>\n#include <stdio.h>\n#include \"sheetsteer_controller.h\"\n"
            "int main(void)\n{\n    sheetsteer_params par; sheetsteer_controller ctl; int st;\n"
            "    sheetsteer_params_default(&par);\n"
            '    st = sheetsteer_init(&ctl, &par);\n'
            '    printf("%d %s\\n", st, sheetsteer_bad_param(&ctl));\n'
            '    printf("%d\\n", sheetsteer_init(0, &par));\n'
            '    st = sheetsteer_init(&ctl, 0);\n'
            '    printf("%d %s\\n", st, sheetsteer_bad_param(&ctl));\n'
            + "\n".join(lines) + "\n    return 0;\n}\n")


@needs_cc
def test_sheetsteer_init_refuses_each_field_and_names_it(tmp_path):
    """NaN in any field, and the values the scenario refuses, are refused by name: the
    three bad values the FMUs used to take among them."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE))
    export_c.write_c(pb, tmp_path)
    cases = [(n, "NAN") for n, *_ in export_c.PARAMETERS]
    named = [("steer_servo", "0.0", "steer_servo"), ("r_mm", "-1.0", "r_mm"),
             ("wheel_speed_high_rad_s", "0.4", "wheel_speed_high_rad_s"),
             ("approach_servo", "15.0", "approach_servo"), ("x_target_mm", "500.0",
                                                             "x_target_mm"),
             ("phi_target_rad", "0.8", "phi_target_rad"), ("max_jumps", "0", "max_jumps"),
             ("ref_kind", "0.5", "ref_kind"), ("min_dwell_s", "-1e-9", "min_dwell_s"),
             # the reference's shape: max_start_phase_deg's (0, 90) deg in rad
             ("max_start_phase_rad", "1.5707963267948966", "max_start_phase_rad"),
             ("max_start_phase_rad", "1.5", ""),
             ("meas_timeout_s", "0.0", "")]  # 0: the first bad sample stops
    cases += [(f, v) for f, v, _ in named]
    (tmp_path / "h.c").write_text(_init_harness(cases))
    srcs = [str(p) for p in tmp_path.glob("*.c") if p.name != "replay.c"]
    proc = subprocess.run([CC, *STRICT, *srcs, "-lm", "-o", str(tmp_path / "h")],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = subprocess.run([str(tmp_path / "h")], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[:3] == ["0 ", "-1", "-1 par"]
    got = out[3:]
    for (field, _), line in zip(cases[:len(export_c.PARAMETERS)], got, strict=False):
        assert line.startswith(f"-1 {field}|must"), line
    for (_, _, name), line in zip(named, got[len(export_c.PARAMETERS):], strict=True):
        if name:
            assert line.startswith(f"-1 {name}|"), line
        else:
            assert line == "0 |", line
    assert "-1 steer_servo|must be > 0 [1/s]" in got


# --- the FMUs through FMPy ---------------------------------------------------------------------
#: the kinds whose C follows the scenario's sensing (under "edges": the plant's raw readings,
#: the closed loop's observer); their edge-sensing FMUs are keyed KIND-edges
EDGE_KINDS = ("plant", "closed-loop")
#: every kind built under sensing = "edges": the controller on raw readings exists only there
#: (``export fmu --kind controller-sensors`` refuses ideal sensing)
EDGES_BUILT = (*EDGE_KINDS, "controller-sensors")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Every kind of the paper scenario at 2 kHz, and (in a folder of their own, under the
    same file names, for tests/fmu_bad_calls.py) the edge-sensing plant and closed loop."""
    d = tmp_path_factory.mktemp("fmus")
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE))
    out = {k: fmu.write_fmu(pb, k, d / f"{k}.fmu") for k in fmu.KINDS}
    e = tmp_path_factory.mktemp("fmus-edges")
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, sensing="edges"))
    out |= {f"{k}-edges": fmu.write_fmu(pb, k, e / f"{k}.fmu") for k in EDGES_BUILT}
    return out


@pytest.fixture(scope="module")
def unzipped(fmus):
    out = {k: (read_model_description(str(p)), extract(str(p))) for k, p in fmus.items()}
    yield out
    for _, d in out.values():
        shutil.rmtree(d, ignore_errors=True)


class Slave:
    """One instance through FMPy's low-level FMI 3 API, with its log."""

    def __init__(self, unzipped, kind: str, token: str | None = None) -> None:
        md, folder = unzipped[kind]
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.log: list[str] = []
        self.fmu = FMU3Slave(guid=token or md.guid, unzipDirectory=folder, instanceName=kind,
                             modelIdentifier=md.coSimulation.modelIdentifier)

        def cb(env, status, category, message):
            self.log.append(message.decode())

        self.fmu.instantiate(logMessage=cb)

    def set(self, name, v):
        if self.type[name] == "Int32":
            self.fmu.setInt32([self.vr[name]], [int(v)])
        else:
            self.fmu.setFloat64([self.vr[name]], [float(v)])

    def outputs(self):
        return self.fmu.getFloat64([self.vr[n] for n in self.vr if self.type[n] == "Float64"])


@pytest.mark.parametrize("sensing", ["", "-edges"])
@pytest.mark.parametrize("case", list(fmu_bad_calls.CASES))
def test_each_bad_call_is_refused(case, sensing, fmus):
    """Refused as FMI says (fmi3Error or fmi3Discard, or a NULL instance), with a message
    from that call naming the case's variable."""
    got = fmu_bad_calls.run(case, fmus["closed-loop" + sensing].parent)
    assert got.startswith("refused ("), got
    assert fmu_bad_calls.CASES[case][2] in got, got


@pytest.mark.parametrize("case, verdict", [
    (("closed-loop", ("init", {"r_mm": 12.0}), "r_mm"), "ACCEPTED"),  # a good value
    (("closed-loop", ("init", {"r_mm": -1.0}), "steer_servo"), "UNNAMED"),  # another name
    (("closed-loop", ("init", {"no_such_variable": 1.0}), "no_such_variable"), "ERROR")])
def test_the_bad_call_count_takes_only_a_named_fmi_refusal(case, verdict, fmus, monkeypatch):
    """What tests/fmu_bad_calls.py does not count: a call that goes through, a refusal
    whose message does not name the variable, an exception that is no FMI status (here a
    KeyError: the FMU has no such variable; the count used to take any exception)."""
    monkeypatch.setitem(fmu_bad_calls.CASES, "probe", case)
    got = fmu_bad_calls.run("probe", fmus["closed-loop"].parent)
    assert got.split()[0] == verdict, got


@pytest.mark.parametrize("name, value, kind", [
    ("control_rate_hz", 1e300, "closed-loop"), ("x0_mm", 500.0, "closed-loop"),
    ("steer_servo", 0.0, "closed-loop"), ("steer_servo", 0.0, "controller"),
    ("r_mm", math.nan, "plant"), ("control_rate_hz", 100.0, "plant"),
    ("phi0_deg", 45.0, "plant"), ("delay_samples", 65, "plant"),
    ("steer_limit_rad", 2.0, "closed-loop"), ("phi_target_rad", 0.6, "closed-loop"),
    # under sensing = edges: the same checks, the sensors' quanta, and the export's rate
    ("r_mm", math.nan, "plant-edges"), ("encoder_quantum_rad", math.nan, "plant-edges"),
    ("steer_quantum_rad", -1e-3, "plant-edges"), ("control_rate_hz", 4000.0, "plant-edges"),
    ("x0_mm", 500.0, "closed-loop-edges"), ("steer_servo", 0.0, "closed-loop-edges"),
    ("control_rate_hz", 1e300, "closed-loop-edges"),
    ("control_rate_hz", 1500.0, "closed-loop-edges"),
    # the controller on raw readings: the controller's checks (its library's init)
    ("steer_servo", 0.0, "controller-sensors-edges"),
    ("r_mm", math.nan, "controller-sensors-edges"),
    ("x_target_mm", 500.0, "controller-sensors-edges"),
    # a switch is 0 or 1: another value was taken as 1 (noise on)
    ("sensor_noise", 2, "plant"), ("sensor_noise", -1, "closed-loop"),
    ("sensor_noise", 2, "plant-edges"),
    # the start beyond the actuators' own limits (100 rad/s, 30 deg by default)
    ("phi1_0_deg", -1e300, "plant"), ("phi2_0_deg", 30.5, "closed-loop"),
    ("theta1_dot0_rad_s", 100.5, "plant-edges"), ("theta2_dot0_rad_s", -1e3, "closed-loop"),
])
def test_a_bad_parameter_is_refused_naming_it(name, value, kind, unzipped):
    """fmi3ExitInitializationMode refuses (fmi3Error) and the log names the variable; the
    instance is then in the error state, and fmi3Reset makes it usable again."""
    s = Slave(unzipped, kind)
    s.fmu.enterInitializationMode(startTime=0.0)
    s.set(name, value)
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert any(name in m for m in s.log), s.log
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 1e-3)
    s.fmu.reset()
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()
    s.fmu.doStep(0.0, 1.0 / RATE)  # one control period (the edge-sensing plant's step)
    assert np.all(np.isfinite(s.outputs()))
    s.fmu.terminate()
    s.fmu.freeInstance()


@pytest.mark.parametrize("name, value", [("phi1_0_deg", -29.5), ("phi2_0_deg", 29.9),
                                         ("theta1_dot0_rad_s", 99.5),
                                         ("theta2_dot0_rad_s", -60.0)])
def test_a_start_within_the_actuator_limits_is_taken(name, value, unzipped):
    """Within +-30 deg of steering and +-100 rad/s of wheel speed the plant starts where
    it is told: the state output reads the value back after initialization."""
    s = Slave(unzipped, "plant")
    s.fmu.enterInitializationMode(startTime=0.0)
    s.set(name, value)
    s.fmu.exitInitializationMode()
    state = {"phi1_0_deg": "phi1_deg", "phi2_0_deg": "phi2_deg",
             "theta1_dot0_rad_s": "theta1_dot_rad_s", "theta2_dot0_rad_s": "theta2_dot_rad_s"}
    (got,) = s.fmu.getFloat64([s.vr[state[name]]])
    assert got == pytest.approx(value, rel=1e-12)
    s.fmu.terminate()
    s.fmu.freeInstance()


@pytest.mark.parametrize("kind", ["plant", "plant-edges"])
def test_a_non_finite_command_input_is_refused_and_the_old_value_kept(kind, unzipped):
    s = Slave(unzipped, kind)
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()
    s.set("cmd_theta1_ddot_rad_s2", 5.0)
    with pytest.raises(FMICallException):
        s.set("cmd_theta1_ddot_rad_s2", math.inf)
    assert any("cmd_theta1_ddot_rad_s2" in m and "finite" in m for m in s.log), s.log
    assert s.fmu.getFloat64([s.vr["cmd_theta1_ddot_rad_s2"]]) == [5.0]
    s.fmu.doStep(0.0, 1.0 / RATE)  # still usable
    s.fmu.terminate()
    s.fmu.freeInstance()


def test_a_non_finite_measurement_is_taken_and_screened_by_the_controller(unzipped):
    """A measurement is data, not a call argument: the controller FMU takes a NaN or an
    infinite reading and treats it as missing (status 4, bad measurement), its commands
    finite (tests/test_export_bad_measurements.py checks what it then commands)."""
    s = Slave(unzipped, "controller")
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()
    (status,) = s.fmu.getInt32([s.vr["status"]])
    assert status == 0
    s.fmu.doStep(0.0, 5e-4)
    for bad in (math.nan, math.inf, -math.inf):
        s.set("meas_phi1_deg", bad)
        (status,) = s.fmu.getInt32([s.vr["status"]])
        assert status == export_c.STATUS.index("BAD_MEASUREMENT")
        cmd = s.fmu.getFloat64([s.vr[n] for n in s.vr if n.startswith("cmd_")])
        assert len(cmd) == 4 and np.all(np.isfinite(cmd))
    assert not [m for m in s.log if "meas_phi1_deg" in m]
    s.fmu.terminate()
    s.fmu.freeInstance()


def _refused_before_initialization(s, an_input, step):
    """A step, exitInitializationMode, terminate and setting ``an_input`` in the
    instantiated state are each refused, with a message; the set's names the variable."""
    for call in (lambda: s.fmu.doStep(0.0, step), s.fmu.exitInitializationMode,
                 s.fmu.terminate):
        with pytest.raises(FMICallException):
            call()
    assert sum("not allowed in the instantiated state" in m for m in s.log) == 3, s.log
    with pytest.raises(FMICallException):
        s.set(an_input, 1.0)  # an input before initialization
    assert s.log[-1].endswith(f"fmi3SetFloat64 of {an_input} is not allowed in the "
                              "instantiated state"), s.log  # the variable named


@pytest.mark.parametrize("kind", ["plant", "plant-edges"])
def test_wrong_state_calls_are_refused_with_a_message(kind, unzipped):
    s = Slave(unzipped, kind)
    _refused_before_initialization(s, "cmd_phi1_dot_deg_s", 1e-3)
    with pytest.raises(FMICallException):
        s.fmu.enterInitializationMode(startTime=math.nan)
    s.fmu.enterInitializationMode(startTime=0.0)
    with pytest.raises(FMICallException):
        s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.set("r_mm", 12.0)  # a fixed parameter after initialization
    assert s.log[-1].endswith("fmi3SetFloat64 of r_mm is not allowed in the step mode "
                              "state"), s.log
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 1e9)  # more control periods than one run may hold
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.5, 1e-3)  # not the current time
    if kind.endswith("-edges"):  # its sensors sample once per control period
        with pytest.raises(FMICallException):
            s.fmu.doStep(0.0, 2.0 / RATE)
        assert "communicationStepSize must be 1 / control_rate_hz" in s.log[-1], s.log
    s.fmu.doStep(0.0, 1.0 / RATE)
    s.fmu.terminate()
    with pytest.raises(FMICallException):
        s.fmu.doStep(1.0 / RATE, 1e-3)
    s.outputs()  # reading after terminate is allowed
    s.fmu.freeInstance()


def test_the_controller_on_raw_readings_refuses_wrong_state_calls(unzipped):
    """The controller-sensors FMU (issue 18's raw-readings controller) under the same
    state rules: nothing before initialization, no fixed parameter after it, no step
    that is not from the current time or not finite; usable after the refusals."""
    s = Slave(unzipped, "controller-sensors-edges")
    _refused_before_initialization(s, "raw_side1_mm", 1.0 / RATE)
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.set("r_mm", 12.0)
    assert s.log[-1].endswith("fmi3SetFloat64 of r_mm is not allowed in the step mode "
                              "state"), s.log
    for t, h in ((0.5, 1.0 / RATE), (0.0, math.nan), (0.0, -1.0 / RATE), (0.0, math.inf)):
        with pytest.raises(FMICallException):
            s.fmu.doStep(t, h)
    s.fmu.doStep(0.0, 1.0 / RATE)
    assert np.all(np.isfinite(s.fmu.getFloat64([s.vr[n] for n in s.vr
                                                if n.startswith("cmd_")])))
    s.fmu.terminate()
    with pytest.raises(FMICallException):
        s.fmu.doStep(1.0 / RATE, 1.0 / RATE)
    s.fmu.freeInstance()


def test_a_mismatched_or_missing_token_gives_no_instance(unzipped):
    md, folder = unzipped["closed-loop"]
    log: list[str] = []
    for token in ("{00000000-0000-0000-0000-000000000000}",):
        slave = FMU3Slave(guid=token, unzipDirectory=folder, instanceName="x",
                          modelIdentifier=md.coSimulation.modelIdentifier)
        with pytest.raises(Exception, match="(?i)instantiat"):
            slave.instantiate(logMessage=lambda env, st, cat, msg: log.append(msg.decode()))
    assert any("instantiationToken does not match" in m for m in log), log


# --- the FMI state machine, by Hypothesis ------------------------------------------------------
#: good and bad values of a few parameters of each kind (good: any mix keeps a valid
#: scenario; bad: each is refused alone).  The plant has no gains, the controller no start
#: and no rate (it takes the sample time at each step).
GOOD = {"x0_mm": [-15.0, -10.0, 5.0], "y0_mm": [-8.0, 10.0], "steer_servo": [10.0, 50.0],
        "control_rate_hz": [1500.0, 4000.0], "r_mm": [8.0, 12.0]}
BAD = {"x0_mm": [500.0, math.nan], "y0_mm": [math.inf], "steer_servo": [0.0, -1.0],
       "control_rate_hz": [1e300, 900.0, 0.0], "r_mm": [-1.0, math.nan]}
PLANT_GOOD = {"x0_mm": [-15.0, -10.0, 5.0], "y0_mm": [-8.0, 10.0],
              "control_rate_hz": [900.0, 1500.0, 4000.0], "r_mm": [8.0, 12.0],
              "steer_limit_rad": [0.3, 1.0]}
PLANT_BAD = {"x0_mm": [500.0, math.nan], "y0_mm": [math.inf],
             "control_rate_hz": [1e300, 100.0, 0.0], "r_mm": [-1.0, math.nan],
             "steer_limit_rad": [math.pi / 2, math.inf, 0.0]}
CONTROLLER_GOOD = {"x_target_mm": [0.0, 2.0, -3.0], "steer_servo": [10.0, 50.0],
                   "r_mm": [8.0, 12.0], "k_x": [1.0, 5.0]}
CONTROLLER_BAD = {"x_target_mm": [500.0, math.nan], "steer_servo": [0.0, -1.0],
                  "r_mm": [-1.0, math.nan], "k_x": [0.0, math.inf]}
#: an input of each kind that has one, and its values: a plant's command must be finite
#: (refused otherwise, the old value kept); a controller's measurement is data, taken
#: whatever it is (a non-finite one is screened as missing)
INPUTS = {"plant": ("cmd_theta1_ddot_rad_s2", [1.0, -50.0, math.nan, math.inf]),
          "controller": ("meas_x_mm", [-10.0, 0.5, math.nan, -math.inf])}
STEPS = [1e-3, 5e-4, 2.5e-3]
BAD_STEPS = [0.0, -1e-3, math.nan, math.inf, 1e9]
IN, INIT, STEP, TERM, ERR = "instantiated", "init", "step", "terminated", "error"


class FmiMachine(RuleBasedStateMachine):
    """An FMU against a model of its FMI 3.0 co-simulation states: each call succeeds
    exactly when the model says it may, and leaves the state the model predicts."""

    folder: dict = {}
    kind = "closed-loop"
    good, bad_values = GOOD, BAD

    @initialize()
    def start(self):
        self.s = Slave(self.folder, self.kind)
        self.state, self.bad, self.t = IN, set(), 0.0
        self.input = INPUTS.get(self.kind)
        self.held = None  # the input's value the model expects (None: never set)

    def teardown(self):
        if hasattr(self, "s"):
            self.s.fmu.freeInstance()

    def _call(self, ok: bool, fn, *args):
        try:
            fn(*args)
        except FMICallException as exc:
            assert not ok, f"refused in {self.state}: {self.s.log[-1:]}"
            assert exc.status == 3, exc  # fmi3Error, never fmi3Fatal
            return False
        assert ok, f"accepted in {self.state}"
        return True

    @rule(i=st.integers(0, 4), good=st.booleans(), k=st.integers(0, 2))
    def set_parameter(self, i, good, k):
        name = sorted(self.good)[i % len(self.good)]
        vals = self.good[name] if good else self.bad_values[name]
        if self._call(self.state in (IN, INIT), self.s.set, name, vals[k % len(vals)]):
            (self.bad.discard if good else self.bad.add)(name)

    @precondition(lambda self: self.input is not None)
    @rule(k=st.integers(0, 3))
    def set_input(self, k):
        name, vals = self.input
        v = vals[k]
        ok = self.state in (INIT, STEP) and (self.kind == "controller" or math.isfinite(v))
        if self._call(ok, self.s.set, name, v):
            self.held = v
        elif self.state in (INIT, STEP):  # refused: the old value is kept, and said why
            assert name in self.s.log[-1] and "finite" in self.s.log[-1], self.s.log[-1:]

    @rule()
    def enter_init(self):
        if self._call(self.state == IN, self.s.fmu.enterInitializationMode, None, 0.0):
            self.state, self.t = INIT, 0.0

    @rule()
    def exit_init(self):
        ok = self.state == INIT and not self.bad
        if self._call(ok, self.s.fmu.exitInitializationMode):
            self.state = STEP
        elif self.state == INIT:
            self.state = ERR  # the model could not be built

    @rule(k=st.integers(0, len(STEPS) - 1), bad=st.booleans())
    def do_step(self, k, bad):
        h = BAD_STEPS[k] if bad else STEPS[k]
        if self._call(self.state == STEP and not bad, self.s.fmu.doStep, self.t, h):
            self.t += h

    @rule()
    def step_from_elsewhere(self):
        self._call(False, self.s.fmu.doStep, self.t + 1.0, 1e-3)

    @rule()
    def read_outputs(self):
        ok = self.state in (STEP, TERM) or (self.state in (IN, INIT) and not self.bad)
        self._call(ok, self.s.outputs)

    @rule()
    def terminate(self):
        if self._call(self.state in (INIT, STEP, ERR), self.s.fmu.terminate):
            self.state = TERM

    @precondition(lambda self: self.state != IN)
    @rule()
    def reset(self):
        self._call(True, self.s.fmu.reset)
        self.state, self.bad, self.t, self.held = IN, set(), 0.0, None

    @invariant()
    def time_is_the_models(self):
        if hasattr(self, "s") and self.state in (STEP, TERM):
            (t,) = self.s.fmu.getFloat64([0])
            assert t == pytest.approx(self.t, abs=1e-12)

    @invariant()
    def the_input_holds_the_last_value_taken(self):
        if hasattr(self, "s") and self.held is not None and self.state in (INIT, STEP, TERM):
            name = self.input[0]
            (v,) = self.s.fmu.getFloat64([self.s.vr[name]])
            assert v == self.held or (math.isnan(v) and math.isnan(self.held)), (v, self.held)

    @invariant()
    def the_outputs_stay_finite(self):
        """Stepped from a valid model, every output is finite, whatever the inputs were."""
        if hasattr(self, "s") and self.state == STEP:
            outs = [n for n in self.s.vr if self.s.type[n] == "Float64" and
                    (self.input is None or n != self.input[0])]
            assert np.all(np.isfinite(self.s.fmu.getFloat64([self.s.vr[n] for n in outs])))


#: under sensing = "edges" the rate is the export's: another is a bad value
EDGE_GOOD = {**GOOD, "control_rate_hz": [RATE]}
EDGE_BAD = {**BAD, "control_rate_hz": [*BAD["control_rate_hz"], *GOOD["control_rate_hz"]]}
#: each kind's good and bad values
VALUES = {"closed-loop": (GOOD, BAD), "closed-loop-edges": (EDGE_GOOD, EDGE_BAD),
          "plant": (PLANT_GOOD, PLANT_BAD), "controller": (CONTROLLER_GOOD, CONTROLLER_BAD)}
MACHINE_KINDS = list(VALUES)


def _run_machine(unzipped, n: int, kind: str = "closed-loop") -> None:
    FmiMachine.folder = unzipped
    FmiMachine.kind = kind
    FmiMachine.good, FmiMachine.bad_values = VALUES[kind]
    case = FmiMachine.TestCase
    case.settings = settings(max_examples=n, stateful_step_count=25, deadline=None,
                             derandomize=True, database=None,
                             suppress_health_check=list(HealthCheck))
    case().runTest()


@pytest.mark.parametrize("kind", MACHINE_KINDS)
def test_random_call_sequences_follow_the_fmi_state_machine(kind, unzipped):
    """Seeded (derandomized) sequences of 25 calls, 40 of them per kind: a few seconds."""
    _run_machine(unzipped, 40, kind)


@pytest.mark.slow
@pytest.mark.fuzz
@pytest.mark.parametrize("kind", MACHINE_KINDS)
def test_random_call_sequences_long_run(kind, unzipped):
    """The same machine over 2000 sequences (``pytest -m fuzz``)."""
    _run_machine(unzipped, 2000, kind)


# --- under AddressSanitizer and UndefinedBehaviorSanitizer ------------------------------------
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer",
            "-g", "-O1"]

_FMU_HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "fmi3Functions.h"
#include "sheetsteer_controller.h"

static int n_log;
static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg)
{ (void)env; (void)st; (void)cat; ++n_log; printf("log %s\n", msg); }

static fmi3Instance make(const char *token)
{
    return fmi3InstantiateCoSimulation("h", token, NULL, fmi3False, fmi3False, fmi3False,
                                       fmi3False, NULL, 0, NULL, logger, NULL);
}

#define CHECK(what, call, want) do { fmi3Status s_ = (call); \
    printf("%s %s\n", what, s_ == (want) ? "ok" : "WRONG"); } while (0)

int main(void)
{
    fmi3Instance I;
    fmi3ValueReference vr = VR_PARAM, vin = VR_INPUT, vt = 0;
    fmi3Float64 v = NAN, out[1], huge = 1e300;
    fmi3Boolean a, b, c; fmi3Float64 last;
    sheetsteer_params par; sheetsteer_controller ctl;
    int k;
    sheetsteer_params_default(&par);
    par.steer_servo = 0.0;
    k = sheetsteer_init(&ctl, &par);
    printf("init %d %s\n", k, sheetsteer_bad_param(&ctl));
    printf("init-null %d %d\n", sheetsteer_init(NULL, &par), sheetsteer_init(&ctl, NULL));
    printf("no-token %d\n", make(NULL) == NULL);
    printf("bad-token %d\n", make("{nope}") == NULL);
    CHECK("null-instance", fmi3DoStep(NULL, 0.0, 1e-3, fmi3True, &a, &b, &c, &last), fmi3Error);
    CHECK("null-get", fmi3GetFloat64(NULL, &vt, 1, out, 1), fmi3Error);
    fmi3FreeInstance(NULL);
    I = make(TOKEN);
    if (!I) return 1;
    CHECK("step-first", fmi3DoStep(I, 0.0, 1e-3, fmi3True, &a, &b, &c, &last), fmi3Error);
    CHECK("null-values", fmi3SetFloat64(I, &vr, 1, NULL, 1), fmi3Error);
    CHECK("n-mismatch", fmi3GetFloat64(I, &vt, 1, out, 2), fmi3Error);
    CHECK("unknown-vr", fmi3GetFloat64(I, &vt, 0, out, 0), fmi3OK);
    CHECK("set-nan", fmi3SetFloat64(I, &vr, 1, &v, 1), fmi3OK);
    CHECK("enter", fmi3EnterInitializationMode(I, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    CHECK("exit-bad", fmi3ExitInitializationMode(I), fmi3Error);
    CHECK("get-error", fmi3GetFloat64(I, &vt, 1, out, 1), fmi3Error);
    CHECK("terminate", fmi3Terminate(I), fmi3OK);
    CHECK("reset", fmi3Reset(I), fmi3OK);
    CHECK("enter-nan", fmi3EnterInitializationMode(I, fmi3False, 0.0, NAN, fmi3False, 0.0),
          fmi3Error);
    CHECK("enter", fmi3EnterInitializationMode(I, fmi3False, 0.0, 0.0, fmi3True, 1.0), fmi3OK);
    if (VR_INPUT) {
        CHECK("input-inf", fmi3SetFloat64(I, &vin, 1, &huge, 1), fmi3OK);
        v = INFINITY; /* a command must be finite; a measurement is screened */
        CHECK("input-nonfinite", fmi3SetFloat64(I, &vin, 1, &v, 1),
              HAS_CLOCK ? fmi3Error : fmi3OK);
    }
    CHECK("exit", fmi3ExitInitializationMode(I), fmi3OK);
    v = 12.0;
    CHECK("set-after-init", fmi3SetFloat64(I, &vr, 1, &v, 1), fmi3Error);
#if HAS_CLOCK /* a plant's step of more control periods than one run may hold */
    CHECK("step-huge", fmi3DoStep(I, 0.0, huge, fmi3True, &a, &b, &c, &last), fmi3Error);
#endif
    CHECK("step-nan", fmi3DoStep(I, 0.0, NAN, fmi3True, &a, &b, &c, &last), fmi3Error);
    CHECK("step-out-null", fmi3DoStep(I, 0.0, 1e-3, fmi3True, NULL, &b, &c, &last), fmi3Error);
    vt = 100000;
    CHECK("unknown-vr", fmi3GetFloat64(I, &vt, 1, out, 1), fmi3Error);
    vt = 0;
    for (k = 0; k < 200; ++k) {
        if (fmi3DoStep(I, k * 5e-4, 5e-4, fmi3True, &a, &b, &c, &last) != fmi3OK) {
            printf("step %d failed\n", k);
            break;
        }
    }
    CHECK("get", fmi3GetFloat64(I, &vt, 1, out, 1), fmi3OK);
    printf("time %.6f\n", out[0]);
    CHECK("unsupported", fmi3GetFMUState(I, NULL), fmi3Error);
    CHECK("terminate", fmi3Terminate(I), fmi3OK);
    CHECK("terminate-twice", fmi3Terminate(I), fmi3Error);
    fmi3FreeInstance(I);
    printf("logged %d\n", n_log);
    return 0;
}
"""


@needs_cc
@pytest.mark.parametrize("kind, sensing", [*((k, "ideal") for k in fmu.KINDS),
                                           *((k, "edges") for k in EDGES_BUILT)])
def test_bad_calls_under_the_sanitizers(kind, sensing, tmp_path):
    """The C library and the FMU entry points, called with bad and good arguments from C,
    built with -fsanitize=address,undefined (leak detection on): every call gives its
    status, nothing is reported, the run ends normally."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, sensing=sensing))
    token = "{11111111-2222-3333-4444-555555555555}"
    for name, text in fmu.sources(pb, kind, token).items():
        (tmp_path / name).write_text(text)
    vars_ = fmu.variables(kind, pb)
    vr = {v.name: k for k, v in enumerate(vars_, start=1)}
    inputs = [k for k, v in enumerate(vars_, start=1) if v.causality == "input"]
    (tmp_path / "harness.c").write_text(_FMU_HARNESS)
    exe = tmp_path / "harness"
    defs = [f"-DVR_PARAM={vr['r_mm']}", f"-DVR_INPUT={inputs[0] if inputs else 0}",
            f'-DTOKEN="{token}"',
            f"-DHAS_CLOCK={int(kind not in fmu.CONTROLLER_KINDS)}"]
    proc = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", *SANITIZE, *defs,
                           f"-I{fmu.headers_dir()}", f"-I{tmp_path}",
                           *sorted(str(p) for p in tmp_path.glob("*.c")), "-lm", "-o",
                           str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300,
                         env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
                              "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr, run.stderr
    lines = run.stdout.splitlines()
    assert "init -1 steer_servo" in lines and "init-null -1 -1" in lines
    assert "no-token 1" in lines and "bad-token 1" in lines
    assert not [ln for ln in lines if ln.endswith("WRONG")], lines
    assert "time 0.100000" in lines
    assert any(ln.startswith("log invalid parameter or input r_mm") for ln in lines), lines
