"""The cli package: --out is a folder (old spellings still read), one flag-to-parameter map,
--observer without --sensing edges, a parser built without side effects."""

from __future__ import annotations

import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from sheetsteer.cli import build_parser, main
from sheetsteer.cli.params import FLAG_PARAMS, scenario_params
from sheetsteer.cli.parser import OBSERVER_CHOICES
from sheetsteer.scenario import flat_keys

FAST_SWEEP = ["--n", "2", "--workers", "0", "--quiet", "--vary", "t_end_s=0.2:0.2"]


def files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def err_lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


# --- --out is a folder ---------------------------------------------------------------------
def test_sweep_out_is_a_folder(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", *FAST_SWEEP, "--out", str(out)]) == 0
    assert files(tmp_path) == ["sw", "sw/capture.png", "sw/final_errors.png",
                               "sw/sweep.parquet"]
    assert pq.read_table(out / "sweep.parquet").num_rows == 2
    assert err_lines(capsys) == []  # the new spelling: no note
    assert main(["sweep", *FAST_SWEEP, "--format", "csv", "--no-plots", "--out", str(out)]) == 0
    assert "sweep.csv" in files(out)


@pytest.mark.parametrize("name,fmt", [("t.parquet", "parquet"), ("T.CSV", "csv")])
def test_sweep_out_file_is_the_old_spelling_with_a_note(name, fmt, tmp_path, capsys):
    """`sweep --out X.parquet` writes X.parquet and X_capture.png as it always did."""
    out = tmp_path / name
    assert main(["sweep", *FAST_SWEEP, "--out", str(out)]) == 0
    stem = out.with_suffix("").name
    assert files(tmp_path) == sorted([name, f"{stem}_capture.png", f"{stem}_final_errors.png"])
    if fmt == "parquet":
        assert pq.read_table(out).num_rows == 2
    else:
        assert out.read_text().splitlines()[0].startswith('"run_id"')
    (line,) = err_lines(capsys)
    assert line.startswith("sheetsteer: note: --out is a folder now") and str(out) in line


def test_an_existing_folder_named_like_a_file_is_a_folder(tmp_path, capsys):
    out = tmp_path / "runs.parquet"
    out.mkdir()
    assert main(["sweep", *FAST_SWEEP, "--no-plots", "--out", str(out)]) == 0
    assert files(out) == ["sweep.parquet"] and err_lines(capsys) == []


def test_a_sweep_refused_leaves_no_folder(tmp_path, capsys):
    """Bad input found by the sweep itself (an unknown parameter in --vary, after --out was
    checked): one line, and the folder made for --out is gone again."""
    out = tmp_path / "a" / "b"
    assert main(["sweep", "--n", "2", "--workers", "0", "--vary", "r_m=1:2",
                 "--out", str(out)]) == 2
    (line,) = err_lines(capsys)
    assert "r_m" in line and "did you mean 'r_mm'" in line
    assert list(tmp_path.iterdir()) == []


def test_plan_out_is_a_folder_and_the_csv_the_old_spelling(tmp_path, capsys):
    assert main(["plan", "--out", str(tmp_path / "p"), "--quiet"]) == 0
    assert files(tmp_path) == ["p", "p/plan.csv"] and err_lines(capsys) == []
    header = (tmp_path / "p" / "plan.csv").read_text().splitlines()[0]
    assert main(["plan", "--out", str(tmp_path / "old.csv"), "--quiet"]) == 0
    assert (tmp_path / "old.csv").read_text().splitlines()[0] == header
    (line,) = err_lines(capsys)
    assert "note" in line and str(tmp_path / "old" / "plan.csv") in line


def test_export_c_out_and_the_old_positional_folder(tmp_path, capsys):
    assert main(["export", "c", "--out", str(tmp_path / "new"), "--quiet"]) == 0
    assert err_lines(capsys) == []
    assert main(["export", "c", str(tmp_path / "old"), "--quiet"]) == 0
    (line,) = err_lines(capsys)
    assert f"export c --out {tmp_path / 'old'}" in line and line.startswith("sheetsteer: note")
    assert files(tmp_path / "new") == files(tmp_path / "old")
    assert "sheetsteer_controller.c" in files(tmp_path / "new")
    # the same folder both ways is one folder; two folders, or none, are refused
    assert main(["export", "c", str(tmp_path / "old"), "--out", str(tmp_path / "old"),
                 "--quiet"]) == 0
    capsys.readouterr()
    for argv, needle in ((["export", "c", str(tmp_path / "x"), "--out", str(tmp_path / "y")],
                          "two folders"), (["export", "c"], "needs --out DIR")):
        assert main(argv) == 2
        (line,) = err_lines(capsys)
        assert needle in line
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


# --- one map from flags to parameters ----------------------------------------------------------
def test_every_mapped_flag_is_a_parameter_and_an_option():
    keys = {*flat_keys(), "timing_error_mm"}
    options = {o for a in _all_actions(build_parser()) for o in a.option_strings}
    for dest, (flag, key) in FLAG_PARAMS.items():
        assert key in keys, key
        assert flag in options, flag
        assert flag.lstrip("-").replace("-", "_") == dest


def _all_actions(parser):
    from sheetsteer.cli.parser import _subcommands

    yield from parser._actions
    for sub in _subcommands(parser).values():
        yield from _all_actions(sub)


SHARED = ["--rate", "1000", "--plant", "compliant", "--noise", "--sensing", "edges",
          "--observer", "luenberger", "--encoder-speed", "window", "--reference", "optimal"]
#: what SHARED sets, written out by hand
SHARED_PARAMS = {"control_rate_hz": 1000.0, "plant": "compliant", "sensor_noise": True,
                 "sensing": "edges", "observer": "luenberger", "encoder_speed": "window",
                 "reference": "optimal"}


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_the_shared_flags_mean_the_same_in_every_command(command, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('r_mm = 11.0\nplant = "rigid"\n')  # the flag wins over the config
    args = build_parser().parse_args([command, *SHARED, "--config", str(cfg)])
    assert scenario_params(args) == {"r_mm": 11.0, **SHARED_PARAMS}


def test_robustness_and_export_take_their_share_of_the_flags():
    rb = build_parser().parse_args(["robustness", "--sensing=edges", "--observer", "ekf",
                                    "--encoder-speed", "counts"])
    assert scenario_params(rb) == {"sensing": "edges", "observer": "ekf",
                                   "encoder_speed": "counts"}
    ex = build_parser().parse_args(["export", "c", "--out", "d", "--x0", "-3", "--target",
                                    "1,-2,0.5", "--process-speed", "400", "--timing-error",
                                    "0.2"])
    assert scenario_params(ex) == {"x0_mm": -3.0, "x_target_mm": 1.0, "y_target_mm": -2.0,
                                   "phi_target_deg": 0.5, "process_speed_mm_s": 400.0,
                                   "timing_error_mm": 0.2}


def test_simulate_with_a_config_on_the_fly_is_on_the_fly(tmp_path, capsys):
    """A config's process_speed_mm_s makes simulate on the fly as it makes a sweep (one
    map): the start, target and t_end_s of on_the_fly_scenario, not the paper's."""
    from sheetsteer.cli.params import scenario_from_args
    from sheetsteer.scenario import on_the_fly_scenario

    cfg = tmp_path / "c.toml"
    cfg.write_text("process_speed_mm_s = 500.0\n")
    sc = scenario_from_args(build_parser().parse_args(["simulate", "--config", str(cfg),
                                                       "--y0", "2"]))
    assert sc == on_the_fly_scenario(500.0, y0_mm=2.0)
    assert sc.x0_mm == -130.0 and sc.t_end_s == pytest.approx(260.0 / 500.0)


# --- --observer without --sensing edges ------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["simulate", "--rate", "--observer", "luenberger"],
    ["simulate", "--rate", "--observer", "ekf"],  # the default kind: still said, not silent
    ["simulate", "--rate", "--sensing", "ideal", "--encoder-speed", "counts"],
    ["sweep", "--n", "2", "--rate", "--observer", "luenberger"],
    ["robustness", "--n", "1", "--observer", "luenberger"],
])
def test_an_observer_flag_without_edge_sensing_is_refused(argv, tmp_path, capsys):
    flag = "--observer" if "--observer" in argv else "--encoder-speed"
    assert main([*argv, "--out", str(tmp_path / "never"), "--quiet"]) == 2
    (line,) = err_lines(capsys)
    assert f"{flag} " in line and "needs --sensing edges" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["robustness", "--n", "1", "--factor", "edge_fault=none,stuck"],
    ["simulate", "--rate", "--config", "CFG"],
])
def test_an_edge_sensor_fault_without_edge_sensing_is_refused(argv, tmp_path, capsys):
    """Under sensing = "ideal" there is no edge sensor to fail: a stuck one was silently
    without effect (the robustness factor edge_fault=stuck gave 2 of 2 runs, 100 %, the
    yield of no fault). Refused before any run, naming edge_fault."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('edge_fault = "biased"\n')
    argv = [str(cfg) if a == "CFG" else a for a in argv]
    out = tmp_path / "never"
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    (line,) = err_lines(capsys)
    assert "edge_fault = " in line and "sensing = 'edges'" in line, line
    assert not out.exists()


def test_an_observer_flag_with_edges_from_the_config_is_taken(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('sensing = "edges"\ncontrol_rate_hz = 2000.0\n')
    args = build_parser().parse_args(["simulate", "--config", str(cfg), "--observer",
                                      "luenberger"])
    assert scenario_params(args)["observer"] == "luenberger"


def test_the_parser_s_observer_choices_are_the_estimators():
    from sheetsteer.estimation.luenberger import OBSERVER_KINDS

    assert OBSERVER_CHOICES == tuple(OBSERVER_KINDS)


# --- the parser: a function without side effects --------------------------------------------
def test_build_parser_has_no_side_effects(tmp_path):
    """What a documentation tool does: import the package's cli, build the parser twice.
    Nothing is written, no module is imported that the package's import had not loaded
    (no engine, no planner, no plotting) but the train command's own option tables, and
    both parsers are the same."""
    code = (
        "import sys\n"
        "import sheetsteer.cli as cli\n"
        "before = set(sys.modules)\n"
        "a, b = cli.build_parser(), cli.build_parser()\n"
        "new = sorted(m for m in set(sys.modules) - before if not m.startswith("
        "('sheetsteer.studies', 'sheetsteer.estimation.luenberger')))\n"
        "assert a.format_help() == b.format_help()\n"
        "heavy = [m for m in sys.modules if m.startswith(('sheetsteer.studies.sweep',"
        " 'sheetsteer.export', 'casadi', 'matplotlib.pyplot', 'pyarrow', 'dask'))]\n"
        "print(new, heavy)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[] []"
    assert list(tmp_path.iterdir()) == []


def test_python_dash_m_runs_the_cli():
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "simulate" in proc.stdout and proc.stderr == ""
