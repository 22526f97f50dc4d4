"""The command line: contract files, summary table, bad input."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest

from sheetsteer import paper_scenario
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


# --- progress and tables -------------------------------------------------------------------
class _Terminal:
    """A stream that says it is a terminal (to see what a user's terminal gets)."""

    def __init__(self):
        import io

        self.buf = io.StringIO()

    def write(self, s):
        return self.buf.write(s)

    def flush(self):
        pass

    def isatty(self):
        return True

    def getvalue(self):
        return self.buf.getvalue()


def test_piped_output_is_plain_text(tmp_path):
    out = tmp_path / "p"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--engine",
                           "reference", "--t-end", "2", "--out", str(out), "--no-figures"],
                          capture_output=True, text=True, env={**os.environ, "FORCE_COLOR": "1",
                                                                "TERM": "xterm-256color"})
    assert proc.returncode == 0, proc.stderr
    for text in (proc.stdout, proc.stderr):
        assert "\x1b" not in text  # no ANSI code, not even with FORCE_COLOR set
        assert all(line == line.rstrip() for line in text.splitlines())
    assert "\n  converged             NO\n" in proc.stdout  # 2 s is too short to converge
    assert "\n  termination           end-of-time\n" in proc.stdout
    progress = [ln for ln in proc.stderr.splitlines() if ln.startswith("simulate:")]
    assert 9 <= len(progress) <= 11 and progress[-1].startswith("simulate: 2.00/2.00 s (100%)")
    assert "s/s, ETA" in progress[0]


def test_a_terminal_gets_a_rich_bar_with_rate_and_eta():
    from sheetsteer.ui.console import ProgressBar

    term = _Terminal()
    with ProgressBar("sweep", 40, "runs", stream=term, number=".0f") as bar:
        for k in range(1, 41):
            bar.update(k)
    text = term.getvalue()
    assert "\x1b[" in text and "40/40 runs" in text and "runs/s" in text
    assert "100%" in text and "0:00:00" in text  # the time left, at the end


def test_plain_progress_is_a_line_per_tenth():
    import io

    from sheetsteer.ui.console import RunsProgress

    buf = io.StringIO()
    prog = RunsProgress("sweep", stream=buf)
    for done in range(7, 701, 7):
        prog(done, 700, done / 100.0)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 10 and lines[-1] == "sweep: 700/700 runs (100%), 100.0 runs/s"
    assert lines[0] == "sweep: 70/700 runs (10%), 100.0 runs/s, ETA 6 s"
    prog(350, 350, 1.0)  # the next sweep (a robustness level) gets its own bar
    assert buf.getvalue().splitlines()[-1].startswith("sweep: 350/350 runs (100%)")


def test_tables_keep_their_text_and_style_only_a_terminal():
    from sheetsteer.cli.report import format_summary, summary_table
    from sheetsteer.simulate import simulate
    from sheetsteer.studies.robustness import format_table
    from sheetsteer.ui.console import print_table

    s = simulate(paper_scenario(t_end_s=0.2)).summary()
    plain = format_summary(s)
    assert plain.splitlines()[0].split() == ["converged", "NO"]
    assert "termination           end-of-time" in plain and "\x1b" not in plain
    term = _Terminal()
    print_table(summary_table(s), term)
    assert "\x1b[" in term.getvalue() and "converged" in term.getvalue()
    rows = [{"factor": "sigma_pos_um", "level": 5.0, "yield": 0.9, "runs_failed": 1,
             "t_converged_p95_s": 4.25, "max_abs_steering_deg": 17.5}]
    lines = format_table(rows).splitlines()
    assert lines[0].split() == ["factor", "level", "yield", "failed", "t95", "[s]", "steer",
                                "[deg]"]
    assert lines[1].split() == ["sigma_pos_um", "5", "90.0%", "1", "4.250", "17.50"]


# --- Ctrl-C --------------------------------------------------------------------------------
def test_ctrl_c_during_simulate_is_one_line_and_writes_nothing(tmp_path):
    import signal

    out = tmp_path / "never"
    proc = subprocess.Popen([sys.executable, "-m", "sheetsteer.cli", "simulate", "--engine",
                             "reference", "--t-end", "200", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stderr.readline()  # the first progress line: the run is under way
    assert first.startswith("simulate:"), first
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sheetsteer: interrupted"), err
    assert not out.exists()


def test_outputs_are_written_all_or_nothing(tmp_path):
    """An interruption while the files are written leaves --out as it was."""
    from sheetsteer.cli.outputs import write_outputs

    out = tmp_path / "a" / "b"

    def boom(p):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_outputs(out, {"summary.json": lambda p: p.write_text("{}"), "x.png": boom})
    assert not (tmp_path / "a").exists()
    out.mkdir(parents=True)
    (out / "summary.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        write_outputs(out, {"summary.json": lambda p: p.write_text("new"), "x.png": boom})
    assert [p.name for p in out.iterdir()] == ["summary.json"]
    assert (out / "summary.json").read_text() == "old"
    write_outputs(out, {"summary.json": lambda p: p.write_text("new")})
    assert [p.name for p in out.iterdir()] == ["summary.json"]
    assert (out / "summary.json").read_text() == "new"
