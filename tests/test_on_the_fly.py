"""On-the-fly registration at process speed."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from sheetsteer import ConfigError, on_the_fly_scenario, simulate

SPEC_005 = dict(final_pos_tol_mm=0.05, final_phi_tol_deg=0.05)
CORNERS = list(itertools.product((-5.0, 5.0), (-2.0, 2.0), (-0.5, 0.5)))


def check_registration(res):
    """Lateral and skew corrected to 0.05 mm / 0.05 deg within 300 mm of travel and kept,
    timing error under 0.1 mm, no reversal, steering within 30 deg."""
    s = res.summary()
    assert res.success, res.message
    assert s["correction_distance_mm"] is not None and s["correction_distance_mm"] <= 300.0
    assert abs(s["timing_error_mm"]) < 0.1
    assert np.all(res.derived["x_dot"] > 0.0)  # keeps moving: no reversal
    assert s["max_abs_steering_deg"] <= 30.0
    assert [m["mode"] for m in s["modes"]][-1] == "q1"
    return s


@pytest.mark.parametrize("engine", ["reference", "fast"])
@pytest.mark.parametrize("y0,phi0,dt", CORNERS)
def test_on_the_fly_corners_continuous(y0, phi0, dt, engine):
    sc = on_the_fly_scenario(500.0, timing_error_mm=dt, y0_mm=y0, phi0_deg=phi0, **SPEC_005)
    check_registration(simulate(sc, engine=engine))


@pytest.mark.parametrize("y0,phi0,dt", [(5.0, 2.0, 0.5), (-5.0, -2.0, -0.5), (5.0, -2.0, 0.5)])
def test_on_the_fly_realistic(y0, phi0, dt):
    """2 kHz, default noise and limits, compliant nips."""
    sc = on_the_fly_scenario(500.0, timing_error_mm=dt, y0_mm=y0, phi0_deg=phi0,
                             control_rate_hz=2000.0, sensor_noise=True, plant="compliant",
                             **SPEC_005)
    s = check_registration(simulate(sc))
    assert s["plant"] == "compliant"


def test_process_speed_beyond_the_wheel_limit_is_rejected():
    with pytest.raises(ConfigError, match="process_speed_mm_s"):
        on_the_fly_scenario(1500.0)  # 150 rad/s > wheel_speed_limit_rad_s = 100
    with pytest.raises(ConfigError, match="t_end_s"):
        on_the_fly_scenario(500.0, t_end_s=2.0)  # the sheet would leave the nips


def test_cli_process_speed(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate",
                           "--process-speed", "500", "--y0", "4", "--phi0", "1.5",
                           "--timing-error", "0.3", "--out", str(out), "--quiet",
                           "--no-figures"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["process_speed_mm_s"] == 500.0 and s["correction_distance_mm"] <= 300.0
    assert "correction distance" in proc.stdout
    bad = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate",
                          "--timing-error", "1", "--out", str(tmp_path / "n")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--process-speed" in bad.stderr
