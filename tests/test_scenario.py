"""Parameters: one flat namespace, validation with the parameter's name."""

from __future__ import annotations

import pytest

from sheetsteer import ConfigError, load_config, paper_scenario
from sheetsteer.scenario import flat_keys, scenario_from_params


def test_paper_scenario_defaults_and_overrides():
    sc = paper_scenario()
    assert (sc.x0_mm, sc.y0_mm, sc.phi0_deg) == (-10.0, 10.0, 4.0)
    sc2 = paper_scenario(x0_mm=3.0, r_mm=12.0, k_y=30.0)
    assert sc2.x0_mm == 3.0 and sc2.mechanism.r_mm == 12.0 and sc2.gains.k_y == 30.0
    assert sc.mechanism.r_mm == 10.0  # frozen: the original is untouched
    flat = sc2.flat()
    assert set(flat) == set(flat_keys())
    assert sc2.with_params(b_mm=40.0).mechanism.b_mm == 40.0


@pytest.mark.parametrize("kw,name", [
    (dict(r_mm=0.0), "r_mm"), (dict(b_mm=-1.0), "b_mm"),
    (dict(x0_mm=float("nan")), "x0_mm"), (dict(y0_mm=float("inf")), "y0_mm"),
    (dict(phi0_deg=float("-inf")), "phi0_deg"), (dict(bogus=1), "bogus"),
    (dict(wheel_speed_high_rad_s=0.1), "wheel_speed_high_rad_s"),
    (dict(t_end_s=0.0), "t_end_s"), (dict(max_jumps=0), "max_jumps"),
    (dict(k_x=-1.0), "k_x"), (dict(period_s=float("nan")), "period_s"),
])
def test_bad_parameters_name_themselves(kw, name):
    with pytest.raises(ConfigError, match=name):
        paper_scenario(**kw)


# a count past its limit used to hang the run (plant_substeps = 1e8), allocate beyond memory
# (max_jumps = 1e12, delay_samples = 1e19: a traceback) or, past 2**63 once packed for the
# compiled loop, wrap to a negative count and skip the plant silently (plant_substeps = 1e19)
RATE = dict(control_rate_hz=2000.0)
EDGES = dict(control_rate_hz=2000.0, sensing="edges")


@pytest.mark.parametrize("kw,name,hi", [
    (dict(max_jumps=10**12), "max_jumps", 500_000),
    (dict(RATE, plant_substeps=10**19), "plant_substeps", 1000),
    (dict(RATE, plant_substeps=10**8), "plant_substeps", 1000),
    (dict(RATE, delay_samples=10**19), "delay_samples", 10**6),
    (dict(RATE, encoder_counts_per_rev=10**19), "encoder_counts_per_rev", 2**32),
    (dict(EDGES, obs_acquire_iterations=10**19), "obs_acquire_iterations", 100),
    (dict(EDGES, obs_reacquire_samples=10**19), "obs_reacquire_samples", 10**6),
])
def test_a_count_beyond_its_limit_is_refused_with_the_limit(kw, name, hi):
    with pytest.raises(ConfigError, match=rf"^{name} must be .*{hi}") as exc:
        paper_scenario(**kw)
    assert "\n" not in str(exc.value)
    paper_scenario(**{**kw, name: hi})  # the limit itself is accepted


def test_a_boolean_is_not_a_count():
    with pytest.raises(ConfigError, match="max_jumps"):
        paper_scenario(max_jumps=True)


def test_load_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "b.toml"
    bad.write_text("r_mm = = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    bad.write_text("[gains]\nr_mm = 3.0\n")  # a key in the wrong table
    with pytest.raises(ConfigError, match="r_mm"):
        load_config(bad)
    bad.write_text("[nonsense]\na = 1\n")
    with pytest.raises(ConfigError, match="nonsense"):
        load_config(bad)


@pytest.mark.parametrize("text, places", [
    ("k_x = 10\n[gains]\nk_x = 20\n", "at the top level and in \\[gains\\]"),
    ("x0_mm = 1\n[scenario]\nx0_mm = 2\n", "at the top level and in \\[scenario\\]"),
])
def test_a_key_set_at_the_top_level_and_in_its_table_is_refused(tmp_path, text, places):
    # TOML itself allows it (two different tables); before, the table's value silently won
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"^config key '\w+' is set twice in .*: {places}"):
        load_config(path)
    path.write_text(text.split("[")[0])  # the top-level key alone is fine
    assert load_config(path) == {text.split(" ")[0]: int(text.split("= ")[1].split()[0])}

# The parameter table left the README for the generated parameter reference of the docs:
# tests/test_docs.py checks that every parameter has its meaning in its group's docstring
# and appears on the built page.


def test_a_timing_error_off_the_sheet_is_named_as_the_timing_error():
    """On the fly the start is x_T + timing_error_mm: a huge timing error is refused naming
    timing_error_mm (what was given), not only x0_mm (which was not)."""
    with pytest.raises(ConfigError, match=r"^timing_error_mm = 1e\+300 \(the start x0_mm = "
                       r"x_target_mm \+ timing_error_mm\): x0_mm/y0_mm/phi0_deg"):
        scenario_from_params({"process_speed_mm_s": 500.0, "timing_error_mm": 1e300})


def test_too_many_rows_advises_a_slower_rate_only_where_one_is_allowed():
    """MAX_OUTPUT_ROWS / t_end below the slowest allowed rate (200 Hz) is no advice."""
    slow = {"process_speed_mm_s": 1e-300, "control_rate_hz": 2000.0}
    with pytest.raises(ConfigError) as exc:
        scenario_from_params(slow)
    assert "control_rate_hz <=" not in str(exc.value) and "t_end_s <= 500 s" in str(exc.value)
    # 0.4 mm/s: t_end = 650 s by hand (260 mm of travel), so 1e6 / 650 = 1538.46 Hz is allowed
    with pytest.raises(ConfigError, match=r"use control_rate_hz <= 1538\.46 or t_end_s <= 500 s"):
        scenario_from_params({"process_speed_mm_s": 0.4, "control_rate_hz": 2000.0})


def test_every_numeric_field_of_every_group_has_its_range_in_the_table():
    """No group types a bound of its own: each int or float field (a bool is a switch, a
    str a choice) has its entry in the table that the group's validation reads."""
    from dataclasses import fields

    from sheetsteer.model.ranges import RANGES
    from sheetsteer.scenario import _GROUPS, Scenario

    missing = [f"{cls.__name__}.{f.name}" for cls in (*_GROUPS.values(), Scenario)
               for f in fields(cls)
               if isinstance(f.default, (int, float)) and not isinstance(f.default, bool)
               and f.name not in RANGES]
    assert missing == []


def test_the_edge_fault_sensor_range_counts_the_edge_sensors():
    from sheetsteer.model.ranges import RANGES
    from sheetsteer.sensing.edge_sensors import N_EDGE, SENSOR_NAMES

    assert RANGES["edge_fault_sensor"].hi == N_EDGE == len(SENSOR_NAMES) == 3


@pytest.mark.parametrize("make, message", [
    (lambda g: g.MechanismParams(r_mm=-1.0), "r_mm must be > 0, got -1.0"),
    (lambda g: g.MechanismParams(b_mm=float("nan")), "b_mm must be a finite number, got nan"),
    (lambda g: g.SampledParams(control_rate_hz=150.0),
     "control_rate_hz must be >= 200 (or 0: continuous control; a slower rate cannot "
     "resolve the closed-loop dynamics), got 150.0"),
    (lambda g: g.SensorParams(encoder_counts_per_rev=2**32 + 1),
     "encoder_counts_per_rev must be an integer in [1, 4294967296] (counts per wheel "
     "revolution: a 32-bit encoder), got 4294967297"),
    (lambda g: g.SensorParams(delay_samples=1.0),
     "delay_samples must be an integer in [0, 1000000] (control periods of measurement "
     "delay: more than a run can last), got 1.0"),
    (lambda g: g.ObserverParams(obs_fault_alarm=1.0),
     "obs_fault_alarm must be in (0, 1) (a probability), got 1.0"),
    (lambda g: g.ActuatorParams(steer_limit_deg=90.0),
     "steer_limit_deg must be in (0, 90), got 90.0"),
    (lambda g: g.GainParams(hold_servo=3.0, hold_pose_gain=1.0),
     "hold_servo must be >= 4 hold_pose_gain (real q5 poles), got hold_servo = 3.0, "
     "hold_pose_gain = 1.0"),
    (lambda g: g.SwitchingParams(wheel_speed_low_rad_s=1.0, wheel_speed_high_rad_s=1.0),
     "wheel_speed_high_rad_s must be > wheel_speed_low_rad_s (hysteresis), got "
     "wheel_speed_high_rad_s = 1.0, wheel_speed_low_rad_s = 1.0"),
])
def test_a_group_refuses_in_one_line_with_the_tables_bound(make, message):
    """The bound the message gives is the table's, written out: the 2**32 counts in full,
    the rate's floor of 200 Hz with its off value 0, a rule between two fields with both."""
    from sheetsteer import scenario as g

    with pytest.raises(ValueError) as exc:
        make(g)
    assert str(exc.value) == message
