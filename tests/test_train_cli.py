"""``sheetsteer train``: bad input is one line, exit 2, nothing written; a train and a
throughput study write their files; Ctrl-C is one line and exit 130."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from sheetsteer.cli import main


@pytest.mark.parametrize("argv, text", [
    (["--ppm", "60", "--gap-mm", "10"], "--ppm or by --gap-mm, not both"),
    (["--ppm", "60", "--upstream-nip", "10"], "steering window"),
    (["--ppm", "nan"], "--ppm: must be a finite number"),
    (["--ppm=-5"], "ppm must be > 0"),
    (["--ppm", "-5"], "ppm must be > 0"),
    (["--sheets", "0", "--ppm", "60"], "--sheets must be an integer 1..1000000"),
    (["--max-ppm", "80:20"], "--max-ppm must be LO:HI with 0 < LO <= HI"),
    (["--max-ppm", "20:nan"], "--max-ppm must be LO:HI"),
    (["--max-ppm", "20:80", "--ppm", "60"], "give no --ppm"),
    (["--ppm", "120"], "overlap"),
    ([], "give the pitch"),
    (["--ppm", "60", "--process-speed", "420,500"], "several are for --max-ppm"),
    (["--ppm", "60", "--rate", "0"], "--rate must be > 0 Hz (control_rate_hz)"),
    (["--ppm", "60", "--observer", "luenberger"], "--observer luenberger needs --sensing edges"),
    (["--ppm", "60", "--feeder-skew", "-1"], "feeder_skew_deg must be >= 0"),
    (["--ppm", "60", "--transfer-nip", "400"], "transfer_nip_mm = 400"),
    (["--max-ppm", "20:80", "--process-speed", "500,0"], "must be a finite speed > 0"),
    (["--ppm", "60", "--process-speed", "1e400"], "--process-speed must be a finite speed > 0"),
    (["--max-ppm", "200:300"], "overlap from 101 ppm on"),
    (["--max-ppm", "60:80", "--process-speed", "500,500"], "must differ"),
    (["--ppm", "60", "--process-speed", "5000"], "process_speed_mm_s = 5000"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(argv, text, tmp_path, capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:  # argparse's own errors exit, ours return
        raise SystemExit(main(["train", *argv, "--out", str(out)]))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0], err
    assert not out.exists()


def test_a_config_with_a_per_sheet_key_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("y0_mm = 2.0\n")
    assert main(["train", "--ppm", "60", "--config", str(cfg), "--out",
                 str(tmp_path / "o")]) == 2
    assert "y0_mm is set for each sheet" in capsys.readouterr().err
    cfg.write_text("[train]\nppm = 60\nfeeder_lateral = 1\n")
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'feeder_lateral_mm'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_train_writes_its_folder(tmp_path, capsys):
    out = tmp_path / "t"
    cfg = tmp_path / "c.toml"
    cfg.write_text("process_speed_mm_s = 420.0\n[train]\nppm = 70\nfeeder_timing_mm = 0.05\n")
    assert main(["train", "--sheets", "6", "--config", str(cfg), "--noise", "--out", str(out),
                 "--workers", "0", "--quiet", "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "6 sheets at 420 mm/s, 70 ppm" in text and "steering window 133 mm" in text
    s = json.loads((out / "summary.json").read_text())
    assert s["sheets"] == 6 and s["train"]["ppm"] == 70 and s["train"]["feeder_timing_mm"] == 0.05
    assert s["base"]["control_rate_hz"] == 2000.0 and s["base"]["sensor_noise"] is True
    assert (out / "sheets.parquet").is_file() and not (out / "errors.png").exists()


def test_a_throughput_study_writes_max_ppm_per_speed(tmp_path, capsys):
    out = tmp_path / "tp"
    assert main(["train", "--max-ppm", "70:90", "--sheets", "8", "--process-speed", "420,500",
                 "--out", str(out), "--workers", "0", "--quiet"]) == 0
    r = json.loads((out / "throughput.json").read_text())
    assert set(r["max_ppm"]) == {"420", "500"}
    assert (out / "throughput.png").is_file()
    for e in r["speeds"]:
        assert [lv["ppm"] for lv in e["levels"]] == list(range(70, 91))
        assert e["monotone"]
    # 420 mm/s: the sheets touch at 60 * 420 / 297 = 84.8 ppm
    e420 = r["speeds"][0]
    assert [lv["feasible"] for lv in e420["levels"]] == [p < 84.85 for p in range(70, 91)]
    assert "max ppm" in capsys.readouterr().out


@pytest.mark.slow
def test_ctrl_c_is_one_line_exit_130_and_resume_finishes(tmp_path):
    out = tmp_path / "t"
    cmd = [sys.executable, "-m", "sheetsteer.cli", "train", "--sheets", "400", "--ppm", "80",
           "--noise", "--out", str(out), "--workers", "0", "--chunk-size", "10", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = out / "sheets.parquet.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("chunk-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sheetsteer: interrupted: "), err
    assert "--resume" in lines[0]
    assert not (out / "summary.json").exists()
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resumed:" in done.stdout and (out / "summary.json").is_file()
