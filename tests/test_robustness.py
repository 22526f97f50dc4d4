"""The robustness study command (a small run: two factors, two levels each)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sheetsteer import ConfigError
from sheetsteer.studies.robustness import parse_factor, robustness_study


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


def test_bad_factor_is_named_before_any_run(tmp_path):
    with pytest.raises(ConfigError, match="bogus"):
        parse_factor("bogus=1,2")
    with pytest.raises(ConfigError, match="control_rate_hz"):
        robustness_study({"control_rate_hz": [100.0]}, n=1, out_dir=tmp_path / "x", workers=0)
    assert not (tmp_path / "x").exists()
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "robustness", "--factor",
                           "r_mm=abc", "--out", str(tmp_path / "y")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "r_mm" in proc.stderr and "Traceback" not in proc.stderr
