"""The command line: contract files, summary table, bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from sheetsteer.cli import main

CONTRACT_COLUMNS = ["t_s", "mode", "x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s",
                    "theta2_dot_rad_s", "phi1_deg", "phi2_deg", "delta_mm_s"]


def test_simulate_writes_contract_files(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--x0", "-10", "--y0", "10", "--phi0", "4", "--out", str(out),
               "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "converged" in text and "yes" in text
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig5_path.png", "fig6_position.png", "fig7_steering.png",
                     "fig8_wheel_speeds.png", "summary.json", "trajectory.csv"]
    s = json.loads((out / "summary.json").read_text())
    for key in ("converged", "t_converged_s", "final", "modes", "switch_count",
                "max_abs_steering_deg", "max_abs_delta_mm_s", "params"):
        assert key in s
    assert set(s["final"]) == {"x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s",
                               "theta2_dot_rad_s", "phi1_deg", "phi2_deg"}
    assert s["params"]["r_mm"] == 10.0 and s["params"]["b_mm"] == 50.0
    assert all(set(m) == {"mode", "t_start", "t_end"} for m in s["modes"])
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:10] == CONTRACT_COLUMNS
    t = [float(r[0]) for r in rows[1:]]
    assert max(b - a for a, b in zip(t, t[1:], strict=False)) <= 1e-3 + 1e-9
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_config_file_sets_parameters(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('x0_mm = 5.0\n[mechanism]\nr_mm = 12.0\n[scenario]\nt_end_s = 0.2\n')
    out = tmp_path / "o"
    assert main(["simulate", "--config", str(cfg), "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["params"]["r_mm"] == 12.0 and s["params"]["x0_mm"] == 5.0
    assert s["params"]["t_end_s"] == 0.2


BAD = [
    ("r_mm = 0.0\n", "r_mm"),
    ("b_mm = -5.0\n", "b_mm"),
    ("y0_mm = nan\n", "y0_mm"),
    ("x0_mm = inf\n", "x0_mm"),
    ("wheel_radius = 3\n", "wheel_radius"),
    ("[mechanism]\nfoo = 1\n", "foo"),
    ("r_mm = [1, \n", "not valid TOML"),
    ("r_mm = 'ten'\n", "r_mm"),
]


@pytest.mark.parametrize("text,needle", BAD)
def test_bad_config_is_one_line_error_and_writes_nothing(tmp_path, text, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--config",
                           str(cfg), "--out", str(out), "--quiet"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("argv,needle", [
    (["--x0", "nan"], "--x0"),
    (["--y0", "inf"], "--y0"),
    (["--phi0", "abc"], "--phi0"),
    (["--config", "/nonexistent/c.toml"], "not found"),
    (["--phi0", "60"], "phi0_deg"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, argv, needle):
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", *argv,
                           "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_describe_lists_modes_and_edges(capsys):
    assert main(["describe"]) == 0
    text = capsys.readouterr().out
    for name in ("q1", "q2", "q3", "q4", "q1->q4", "q3->q1", "q1->q2", "q2->q1"):
        assert name in text


def test_run_stopped_early_exits_3_and_still_writes(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("max_jumps = 2\n")
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--config",
                           str(cfg), "--out", str(out), "--quiet", "--no-figures"],
                          capture_output=True, text=True)
    assert proc.returncode == 3
    assert "max" in proc.stderr.lower() and "Traceback" not in proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["termination"] == "max-jumps" and s["converged"] is False
    assert s["switch_count"] == 2
