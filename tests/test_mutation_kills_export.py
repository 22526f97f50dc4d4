"""Tests written against the survivors of the export package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: C99's spellings of
the non-finite constants, an array's extent, the source line a refusal names."""

from __future__ import annotations

import math

import pytest

from sheetsteer.export.cfunction import D, grid
from sheetsteer.export.checks import cnum
from sheetsteer.export.ctranslate import TranslationError, Translator


def test_cnum_spells_floats_as_c99_constants():
    # <math.h>: INFINITY and NAN; a negative infinity parenthesized, so that it stays one
    # operand after a minus sign (x - (-INFINITY))
    assert cnum(math.inf) == "INFINITY"
    assert cnum(-math.inf) == "(-INFINITY)"
    assert cnum(math.nan) == "NAN"
    assert cnum(0.1) == "0.1" and cnum(3) == "3.0" and cnum(-2.5e-300) == "-2.5e-300"


def _rows_past_the_end(g):
    b = g[1:5, :]
    return b[0, 0]


def _rows_to_the_end(g):
    b = g[1:, :]
    return b[1, 1]


def test_a_block_of_rows_must_lie_in_the_grid():
    # a grid of 3 rows: rows 1:5 run past its end, rows 1: are rows 1 and 2
    with pytest.raises(TranslationError, match="a slice 1:5 of an axis of 3"):
        Translator().function(_rows_past_the_end, [grid(3, 2)])
    f = Translator().function(_rows_to_the_end, [grid(3, 2)])
    assert f.name.endswith("_rows_to_the_end")


def _attribute_of_a_double(x):
    return x.real


def test_a_refused_attribute_names_its_own_line():
    line = _attribute_of_a_double.__code__.co_firstlineno + 1  # the return statement
    with pytest.raises(TranslationError, match=rf"\(line {line}\): attribute x\.real of a"):
        Translator().function(_attribute_of_a_double, [D])


def test_a_relation_is_checked_once_its_arguments_are_parameters_or_constants():
    from sheetsteer.export.checks import relations

    hi = {"wheel_speed_high_rad_s": ("p->hi", "hi")}
    lo = {"wheel_speed_low_rad_s": ("p->lo", "lo")}
    # both speeds parameters: the one relation between them, strict (the hysteresis)
    _, out = relations({**hi, **lo}, {})
    assert [c for c, _, _ in out] == ["ss_r_hysteresis_margin(p->hi, p->lo) > 0.0"]
    assert out[0][1] == "hi" and out[0][2].endswith("(hi, lo)")
    # the low speed a constant: still checked, the constant written in
    _, out = relations(hi, {"wheel_speed_low_rad_s": 2.0})
    assert [c for c, _, _ in out] == ["ss_r_hysteresis_margin(p->hi, 2.0) > 0.0"]
    assert relations(hi, {}) == ("", [])  # an argument neither: nothing to check


# --- the fourth session: the FMU's variables, tables and checks, from the generated
# sources (no compiler needed)

from xml.etree import ElementTree  # noqa: E402

from sheetsteer.export import fmu, fmu_c  # noqa: E402
from sheetsteer.problem import Problem  # noqa: E402
from sheetsteer.scenario import paper_scenario  # noqa: E402

RATE = 2000.0


def _pb(**kw):
    return Problem.from_scenario(paper_scenario(control_rate_hz=RATE, **kw))


@pytest.mark.parametrize("kind", fmu.KINDS)
def test_every_fmu_variable_is_an_fmi3_float64_or_int32(kind):
    """FMI 3.0 names a variable's element by its type, <Float64> and <Int32> among them
    (case-sensitive XML); the controller's integer parameters (max_jumps) are Int32, the
    initial state, the commands and the outputs Float64.  The model description holds the
    same elements (and the independent variable, time)."""
    pb = _pb()
    vars_ = fmu.variables(kind, pb)
    assert {v.type for v in vars_} <= {"Float64", "Int32"}
    by_name = {v.name: v for v in vars_}
    if kind != "plant":  # the kinds with the controller (the automaton's jump limit)
        assert by_name["max_jumps"].type == "Int32"
    if kind not in fmu.CONTROLLER_KINDS:
        assert by_name["x0_mm"].type == "Float64" and by_name["x0_mm"].causality == "parameter"
    outputs = [v for v in vars_ if v.causality == "output"]
    assert outputs and all(v.type in ("Float64", "Int32") for v in outputs)
    xml = ElementTree.fromstring(fmu.model_description(kind, pb, vars_, "{token}"))
    tags = {e.get("name"): e.tag for e in xml.find("ModelVariables")}
    assert all(tags[v.name] == v.type for v in vars_)
    assert set(tags.values()) <= {"Float64", "Int32"}


def test_the_tables_name_the_initial_state_entries_given_in_degrees():
    """phi0, phi1_0 and phi2_0 are given in degrees: the state's entries 2 (phi), 7 and 8
    (the steering angles, model/state.py's S); a controller FMU has no initial state."""
    assert "static const int INIT_ANGLE[3] = {2, 7, 8};" in fmu._tables("closed-loop")
    assert "INIT_ANGLE" in fmu._tables("plant") and "CMD_SCALE" in fmu._tables("plant")
    assert "INIT_ANGLE" not in fmu._tables("controller")
    assert fmu._tables("controller-sensors") == ""


def test_a_measurement_input_takes_any_value_and_a_command_input_a_finite_one():
    """var_range's rule: the controller screens its measurements (``meas_*``, ``raw_*``),
    so they have no range; any other input (a command) must be finite; an output none."""
    meas = fmu.Var("meas_x_mm", "Float64", "input", "0")
    raw = fmu.Var("raw_lead_mm", "Float64", "input", "0")
    cmd = fmu.Var("theta1_ddot_cmd", "Float64", "input", "0")
    out = fmu.Var("x_mm", "Float64", "output", "0")
    assert fmu_c.var_range(meas) is None and fmu_c.var_range(raw) is None
    assert fmu_c.var_range(cmd) is not None
    assert fmu_c.var_range(out) is None


def test_an_edge_fmu_refuses_another_rate_saying_why():
    """Under sensing = edges the sensors' scans and the observer's period are the export's:
    the plant FMU's check of control_rate_hz names the rate and says that it is fixed at
    export (the relations between parameters are checked there too)."""
    src = fmu.sources(_pb(sensing="edges"), "plant")[fmu.FMU_C]
    line = next(ln for ln in src.splitlines() if "under sensing = edges" in ln)
    assert "must be 2000 Hz under sensing = edges" in line
    assert "(the edge sensors' and the observer's period are fixed at export)" in line
    assert "invalid parameters: " in src


def _a_set(x):
    return {x}


def _an_f_string(x):
    return f"{x}"


def test_an_unsupported_expression_is_named_by_its_python_construct():
    """C has no set and no string formatting: the refusal names the construct as Python's
    grammar does (ast.Set, ast.JoinedStr), so that the author finds it."""
    with pytest.raises(TranslationError, match="unsupported expression Set$"):
        Translator().function(_a_set, [D])
    with pytest.raises(TranslationError, match="unsupported expression JoinedStr$"):
        Translator().function(_an_f_string, [D])


def _double_then_pair(x):
    a = x
    a = (x, x)
    return a[0]


def _truth_then_double(x):
    a = x > 0.0
    a = 1.0
    return a


def test_a_local_may_only_change_between_a_truth_value_and_a_double():
    """A C local has one type: a double rebound to a pair of doubles is refused by name;
    a truth value rebound to a double (a kernel's 0.0/1.0 flags) becomes a double."""
    with pytest.raises(TranslationError, match=r"a changes type \(d -> "):
        Translator().function(_double_then_pair, [D])
    assert Translator().function(_truth_then_double, [D]).name.endswith("_truth_then_double")
