"""Fuzzing the file inputs: a TOML config and a sweep's cases CSV, random keys, values and
types, give a valid Scenario or a one-line ConfigError naming what is wrong, never another
exception.  (The settings, and how to run longer: tests/fuzzing.py.)"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
from hypothesis import event, given

from fuzzing import cases_csv_texts, config_texts, fuzz_settings, toml_names
from sheetsteer.scenario import ConfigError, load_config, paper_scenario, scenario_from_params

pytestmark = pytest.mark.fuzz


def check_config_error(exc: ConfigError, names, also=()) -> None:
    """One line, naming one of ``names`` (or saying which file could not be read)."""
    msg = str(exc)
    assert msg and "\n" not in msg, msg
    assert any(n in msg for n in (*names, *also)), (msg, names)


@fuzz_settings(80)
@given(config_texts())
def test_a_random_config_gives_a_scenario_or_an_error_naming_a_key(text):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "c.toml"
        path.write_text(text, encoding="utf-8")
        try:
            sc = scenario_from_params(load_config(path))
        except ConfigError as exc:
            check_config_error(exc, toml_names(text), also=("not valid TOML",))
            event("refused")
            return
    event("a scenario")
    # a valid scenario: every parameter reads back as it is, and builds the same scenario
    assert paper_scenario(**sc.flat()) == sc


@fuzz_settings(80)
@given(cases_csv_texts())
def test_a_random_cases_csv_gives_scenarios_or_an_error_naming_a_column(case):
    from sheetsteer.studies.sweep import as_parameter, read_cases_csv, run_sensor_seed

    text, cols = case
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "cases.csv"
        path.write_text(text, encoding="utf-8")
        try:
            cases = read_cases_csv(path)
        except ConfigError as exc:
            check_config_error(exc, cols, also=(str(path),))
            return
    n = len(cases["run_id"])
    assert n >= 1 and all(len(v) == n for v in cases.values())
    for rid in cases["run_id"]:  # each run's id keys its sensor seed
        assert 0 <= run_sensor_seed(0, int(rid)) < 2**63
    for i in range(n):  # each row as a sweep runs it (run_case): a scenario or its error
        row = {k: as_parameter(k, v[i].item()) for k, v in cases.items() if k != "run_id"}
        try:
            scenario_from_params(row)
        except ConfigError as exc:
            check_config_error(exc, list(row))
