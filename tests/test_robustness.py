"""The robustness study command (a small run: two factors, two levels each)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sheetsteer import ConfigError
from sheetsteer.studies.robustness import (
    ESTIMATION_COLUMNS,
    FAULT_COLUMNS,
    SENSING_FACTORS,
    parse_factor,
    robustness_study,
)


def test_small_study_writes_yield_table_and_plot(tmp_path):
    res = robustness_study({"control_rate_hz": [1200.0, 2000.0],
                            "steer_rate_limit_deg_s": [600.0]}, n=2, seed=3,
                           base={"plant": "rigid", "t_end_s": 8.0}, out_dir=tmp_path,
                           workers=0)
    rows = res["rows"]
    assert [(r["factor"], r["level"]) for r in rows] == [
        ("control_rate_hz", 1200.0), ("control_rate_hz", 2000.0),
        ("steer_rate_limit_deg_s", 600.0)]
    assert all(r["n_runs"] == 2 and 0.0 <= r["yield"] <= 1.0 for r in rows)
    assert all(r["yield"] == 1.0 for r in rows)  # the defaults are robust to these levels
    saved = json.loads((tmp_path / "yield.json").read_text())
    assert saved["rows"] == rows
    assert (tmp_path / "yield.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "yield.csv").read_text().count("\n") == 4


def test_an_interrupted_study_resumes_without_running_finished_levels(tmp_path):
    """Ctrl-C in the second level, then --resume: the first level is not run again, the
    second goes on from its chunks on disk, and the rows are those of a study never cut."""
    factors = {"control_rate_hz": [1200.0, 2000.0]}
    kw = dict(n=4, seed=3, base={"plant": "rigid", "t_end_s": 1.0}, workers=0, chunk_size=2)
    labels, runs = [], []

    def progress(done, total, elapsed):
        runs.append((labels[-1], done))
        if labels[-1].startswith("level 2/2") and done == 2:
            raise KeyboardInterrupt  # a Ctrl-C between the second level's two chunks

    with pytest.raises(KeyboardInterrupt):
        robustness_study(factors, out_dir=tmp_path / "r", progress=progress,
                         on_level=labels.append, **kw)
    assert labels == ["level 1/2: control_rate_hz=1200", "level 2/2: control_rate_hz=2000"]
    assert not (tmp_path / "r" / "yield.json").exists()
    runs.clear()
    res = robustness_study(factors, out_dir=tmp_path / "r", progress=progress, resume=True,
                           on_level=labels.append, **kw)
    # level 1 was complete: nothing run; level 2 ran its second chunk only
    assert runs == [("level 2/2: control_rate_hz=2000", 4)]
    fresh = robustness_study(factors, out_dir=tmp_path / "f", **kw)
    assert res["rows"] == fresh["rows"]
    assert (tmp_path / "r" / "yield.csv").read_text() == (tmp_path / "f" / "yield.csv").read_text()


def test_cli_robustness_labels_its_levels_and_resumes(tmp_path, capsys):
    from sheetsteer.cli import main

    cfg = tmp_path / "base.toml"
    cfg.write_text('plant = "rigid"\nt_end_s = 1.0\n')
    argv = ["robustness", "--n", "2", "--factor", "control_rate_hz=1200,2000", "--config",
            str(cfg), "--out", str(tmp_path / "r"), "--workers", "0"]
    assert main(argv) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[-1].startswith("level 2/2: control_rate_hz=2000: 2/2 runs (100%)"), err
    yield_csv = (tmp_path / "r" / "yield.csv").read_text()
    assert main(argv + ["--resume", "--quiet"]) == 0  # every level on disk: nothing runs
    assert (tmp_path / "r" / "yield.csv").read_text() == yield_csv


def test_cli_robustness_extend_checks_each_verdict_on_longer_runs(tmp_path, capsys):
    """``--extend S`` runs every level again to S s on the same cases and noise: a run
    converged at 6 s on the rigid loop stays converged with the same t_converged (stable
    counts every converged run, moved none), and the table and yield.csv carry both."""
    from sheetsteer.cli import main

    cfg = tmp_path / "base.toml"
    cfg.write_text('plant = "rigid"\nt_end_s = 6.0\n')
    argv = ["robustness", "--n", "2", "--factor", "control_rate_hz=2000", "--config",
            str(cfg), "--out", str(tmp_path / "r"), "--workers", "0", "--extend=8"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "level 1/1: control_rate_hz=2000, to 8 s" in cap.err
    res = json.loads((tmp_path / "r" / "yield.json").read_text())
    row = res["rows"][0]
    assert res["extend_s"] == 8.0 and row["converged"] >= 1
    assert row["stable"] == row["converged"] and row["moved"] == 0
    head, first = (tmp_path / "r" / "yield.csv").read_text().splitlines()[:2]
    assert head.endswith(",stable,moved") and first.endswith(f",{row['stable']},0")
    assert (tmp_path / "r" / "control_rate_hz=2000-extended.parquet").exists()


@pytest.mark.parametrize("value", ["1", "0.5", "-3", "nan", "1e400"])
def test_cli_robustness_extend_must_lie_beyond_the_end(value, tmp_path):
    """A time not beyond t_end_s (1 s here), or not a number, is one line naming --extend,
    exit 2, before any run and with nothing written."""
    cfg = tmp_path / "base.toml"
    cfg.write_text('plant = "rigid"\nt_end_s = 1.0\n')
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "robustness", "--n", "1",
                           "--config", str(cfg), "--out", str(tmp_path / "r"),
                           f"--extend={value}"], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "--extend" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("factor,base,needle", [
    # a factor the box already sweeps: not "both swept and fixed in base" (no base was given)
    ({"x0_mm": [1.0, 2.0]}, {}, "factor 'x0_mm': every level sweeps x0_mm, y0_mm, phi0_deg"),
    ({"timing_error_mm": [0.1]}, {"process_speed_mm_s": 500.0}, "sweeps y0_mm, phi0_deg, "
     "timing_error_mm"),
    # a level far beyond a count's range shows as the number given, not int(1e300)'s digits
    ({"max_jumps": [1e300]}, {}, "got 1e+300"),
])
def test_a_factor_the_study_cannot_take_is_named(factor, base, needle, tmp_path):
    with pytest.raises(ConfigError) as exc:
        robustness_study(factor, n=1, base=base, out_dir=tmp_path / "x", workers=0)
    assert needle in str(exc.value) and len(str(exc.value)) < 300
    assert not (tmp_path / "x").exists()


def test_bad_factor_is_named_before_any_run(tmp_path):
    with pytest.raises(ConfigError, match="bogus") as err:
        parse_factor("bogus=1,2")
    assert "did you mean" not in str(err.value)  # nothing close to suggest
    with pytest.raises(ConfigError, match=r"'sigma_pos_mm' in --factor \(did you mean "
                                          r"'sigma_pos_um'\?\)"):
        parse_factor("sigma_pos_mm=1,2")
    with pytest.raises(ConfigError, match="control_rate_hz"):
        robustness_study({"control_rate_hz": [100.0]}, n=1, out_dir=tmp_path / "x", workers=0)
    assert not (tmp_path / "x").exists()
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "robustness", "--factor",
                           "r_mm=abc", "--out", str(tmp_path / "y")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "r_mm" in proc.stderr and "Traceback" not in proc.stderr


# --- sensing "edges" (issue 11) -----------------------------------------------------------
RIGID_EDGES = {"plant": "rigid", "t_end_s": 4.0}


def test_coarser_pixel_pitch_never_improves_the_estimation_of_y(tmp_path):
    """The designed case: the same four box runs (the same noise seeds at every level) at
    10, 42.3 and 84.7 um of pixel pitch.  Per run, the RMS estimation error of y never
    falls as the pitch grows; at 84.7 um, far above the 5 um scan noise that dithers the
    quantizer, the error is the quantizer's: at most half a pixel (|e| <= q/2 for every
    reading, and y averages the two side sensors), and above the dithered 10 um level's."""
    import pyarrow.parquet as pq

    levels = [10.0, 42.3, 84.7]
    res = robustness_study({"edge_pixel_um": levels}, n=4, seed=2, base=RIGID_EDGES,
                           out_dir=tmp_path, workers=0, sensing="edges")
    assert res["base"]["sensing"] == "edges"
    rms = np.array([[r["estimation_rms_y_mm"] for r in
                     pq.read_table(tmp_path / f"edge_pixel_um={v:g}.parquet").to_pylist()]
                    for v in levels])
    assert rms.shape == (3, 4) and np.all(np.isfinite(rms))
    assert np.all(np.diff(rms, axis=0) >= 0.0), rms
    q = 84.7e-3
    assert np.all(rms[2] <= q / 2) and np.all(rms[2] > 5 * rms[0])
    rows = res["rows"]
    assert [r["level"] for r in rows] == levels
    for r, col in zip(rows, rms, strict=True):  # the row's p95 is over the level's runs
        assert r["estimation_rms_y_mm_p95"] == pytest.approx(np.percentile(col, 95),
                                                             rel=1e-12)
        assert r["runs_failed"] == 0 and r["n_runs"] == 4
    csv = (tmp_path / "yield.csv").read_text().splitlines()
    assert csv[0].endswith(",".join((*ESTIMATION_COLUMNS, *FAULT_COLUMNS))) and len(csv) == 4


def test_sensing_study_rows_do_not_depend_on_the_workers(tmp_path):
    """Each run's own seed: the rows are the same in this process and on two forked
    workers with one run per task; the encoder counts are an integer parameter."""
    kw = dict(n=2, seed=4, base={"plant": "rigid", "t_end_s": 1.0}, sensing="edges")
    f = {"encoder_counts_per_rev": [4096, 65536.0]}
    a = robustness_study(f, out_dir=tmp_path / "a", workers=0, **kw)
    b = robustness_study(f, out_dir=tmp_path / "b", workers=2, chunk_size=1, **kw)
    assert a["rows"] == b["rows"]
    assert [r["level"] for r in a["rows"]] == [4096, 65536]
    assert all(isinstance(r["level"], int) for r in a["rows"])
    with pytest.raises(ConfigError, match="encoder_counts_per_rev"):
        robustness_study({"encoder_counts_per_rev": [1024.5]}, out_dir=tmp_path / "c",
                         workers=0, **kw)


def test_sensing_defaults_and_command_line(tmp_path):
    assert set(SENSING_FACTORS) == {"edge_pixel_um", "edge_noise_um", "edge_line_rate_hz",
                                    "encoder_counts_per_rev"}
    assert all(len(v) >= 3 for v in SENSING_FACTORS.values())
    cfg = tmp_path / "c.toml"
    cfg.write_text('plant = "rigid"\nt_end_s = 0.5\n')
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "robustness", "--sensing",
                           "edges", "--n", "1", "--factor", "edge_noise_um=5,50", "--config",
                           str(cfg), "--out", str(out), "--quiet", "--workers", "0"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "edge-sensor estimates" in proc.stdout and "est y RMS p95" in proc.stdout
    saved = json.loads((out / "yield.json").read_text())
    assert saved["base"]["sensing"] == "edges"
    assert [r["level"] for r in saved["rows"]] == [5.0, 50.0]
    assert all(r["estimation_rms_y_mm_p95"] > 0 for r in saved["rows"])


# --- faults as factors (issue 19): a slip told from a sensor fault, in the study's rows ------
def test_the_study_counts_the_runs_isolated_and_the_runs_a_slip_was_seen(tmp_path):
    """Each row under edges says how many runs had an edge sensor isolated and how many had
    samples the monitor read as a nip slip.  Independent facts: without a fault nothing is
    isolated or seen; nip 2 losing its grip for 50 ms at 0.4 s (every box run is in q1
    then, the sheet moving) is seen as a slip in every run and isolates no sensor; the lead
    stuck from 1 s (the sheet still moving) is isolated in every run and is no slip."""
    base = {"sensing": "edges", "t_end_s": 6.0, "slip_fault_at_s": 0.4,
            "slip_fault_for_s": 0.05, "edge_fault_sensor": 3, "edge_fault_at_s": 1.0,
            "edge_fault_for_s": 5.0}
    res = robustness_study({"slip_fault_wheel": [0, 2], "edge_fault": ["stuck"]}, n=3,
                           seed=0, base=base, out_dir=tmp_path, workers=1)
    got = {(r["factor"], r["level"]): (r["runs_isolated"], r["runs_slip_seen"], r["yield"])
           for r in res["rows"]}
    assert got[("slip_fault_wheel", 0)][:2] == (0, 0)
    assert got[("slip_fault_wheel", 2)][:2] == (0, 3)
    assert got[("edge_fault", "stuck")][:2] == (3, 0)
    assert all(0.0 <= y <= 1.0 for *_, y in got.values())
    lines = (tmp_path / "yield.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert head[-2:] == ["runs_isolated", "runs_slip_seen"]
    assert [ln.split(",")[-2:] for ln in lines[1:]] == [["0", "0"], ["0", "3"], ["3", "0"]]
