"""Sampled-data control with actuator limits, lags and sensor noise (rigid plant)."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import reversal_times
from sheetsteer import ConfigError, paper_scenario, simulate
from sheetsteer.hybrid import verify_hybrid_domain
from sheetsteer.model.state import S
from sheetsteer.problem import Problem

REALISTIC = dict(control_rate_hz=2000.0, sensor_noise=True, t_end_s=15.0)


def check_realistic_limits(res):
    """The realistic-plant limits: |x|, |y| <= 0.05 mm and |phi| <= 0.05 deg at rest
    (|theta_dot| <= 0.01 rad/s, |phi_i| <= 0.05 deg), steering within its limit, and the
    core issue's mode story (q3 first, q1 with q2 at the reversals, q4 last)."""
    s = res.summary()
    assert res.success, res.message
    f = s["final"]
    sc = res.scenario
    assert abs(f["x_mm"] - sc.x_target_mm) <= 0.05 and abs(f["y_mm"] - sc.y_target_mm) <= 0.05
    assert abs(f["phi_deg"] - sc.phi_target_deg) <= 0.05
    assert abs(f["theta1_dot_rad_s"]) <= 0.01 and abs(f["theta2_dot_rad_s"]) <= 0.01
    assert abs(f["phi1_deg"]) <= 0.05 and abs(f["phi2_deg"]) <= 0.05
    assert s["max_abs_steering_deg"] <= sc.actuators.steer_limit_deg + 1e-9
    modes = [m["mode"] for m in s["modes"]]
    assert modes[0] == "q3" and modes[-1] == "q4" and "q1" in modes
    # every reversal before q4 happens in q2 -- or in q3 when the steering is already
    # near zero, where E2 is singular (the corrected automaton's q1 -> q3 edge, errata E13)
    q2 = [(m["t_start"], m["t_end"]) for m in s["modes"] if m["mode"] == "q2"]
    for tr in reversal_times(res):
        k = int(np.searchsorted(res.t, tr))
        in_q3_straight = (res.mode[k] == "q3"
                          and np.degrees(np.abs(res.x[k, [S.PHI1, S.PHI2]])).max() <= 0.2)
        assert in_q3_straight or any(a - 1e-3 <= tr <= b + 1e-3 for a, b in q2), (
            f"reversal at {tr:.4f} s in {res.mode[k]}")
    assert set(s["saturated_s"]) == {"steer1", "steer2", "wheel1", "wheel2"}
    assert s["switch_count"] <= 40
    verify_hybrid_domain(res.hybrid)
    return s


@pytest.fixture(scope="module")
def realistic_paper():
    return simulate(paper_scenario(**REALISTIC))


def test_paper_scenario_at_2khz_with_noise_and_limits(realistic_paper):
    s = check_realistic_limits(realistic_paper)
    assert s["engine"] == "sampled-fast" and s["control_rate_hz"] == 2000.0
    # samples every control period
    assert np.diff(realistic_paper.t).max() <= 0.5e-3 + 1e-12


def _box(n, seed):
    rng = np.random.default_rng(seed)
    return [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-10, 10, n),
                                               rng.uniform(-5, 5, n)])]


@pytest.mark.slow
@pytest.mark.parametrize("x0,y0,phi0", list(itertools.product((-20.0, 20.0), (-10.0, 10.0),
                                                              (-5.0, 5.0)))
                         + [(0.0, 10.0, 5.0), (0.0, -5.0, 3.0)] + _box(6, 44))
def test_box_at_2khz(x0, y0, phi0):
    check_realistic_limits(simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0,
                                                   **REALISTIC)))


def test_noise_is_seeded_and_reproducible():
    kw = dict(control_rate_hz=2000.0, sensor_noise=True, t_end_s=0.4)
    a = simulate(paper_scenario(**kw))
    b = simulate(paper_scenario(**kw))
    c = simulate(paper_scenario(sensor_seed=1, **kw))
    assert np.array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)


def test_continuous_runs_report_time_beyond_the_limits(paper_result):
    s = paper_result.summary()
    # the ideal q1 re-steers at ~1200 deg/s after a reversal, past the 600 deg/s limit
    assert s["saturated_s"]["steer1"] > 0.0 and s["saturated_s"]["wheel1"] >= 0.0
    assert set(s["saturated_s"]) == {"steer1", "steer2", "wheel1", "wheel2"}


def test_saturation_is_applied_reported_and_handled():
    res = simulate(paper_scenario(steer_rate_limit_deg_s=200.0, **REALISTIC))
    s = check_realistic_limits(res)
    assert s["saturated_s"]["steer1"] > 0.05 and s["saturated_s"]["steer2"] > 0.05
    rates = np.abs(np.diff(res.x[:, S.PHI1])) / np.maximum(np.diff(res.t), 1e-12)
    assert np.degrees(rates[np.diff(res.t) > 0]).max() <= 200.0 * (1 + 1e-6)


def test_lagged_actuators_converge():
    check_realistic_limits(simulate(paper_scenario(wheel_lag_s=0.002, steer_lag_s=0.002,
                                                   **REALISTIC)))


@pytest.mark.parametrize("freeze_at", [0.3, 0.63])  # mid-q1, and across the first reversal
def test_sensor_freeze_for_20ms_recovers(freeze_at):
    res = simulate(paper_scenario(freeze_at_s=freeze_at, freeze_for_s=0.02, **REALISTIC))
    assert np.all(np.isfinite(res.x))
    check_realistic_limits(res)


def test_controller_is_usable_on_its_own():
    pb = Problem.from_scenario(paper_scenario())
    ctl = pb.controller()
    y = pb.x0.copy()
    u = ctl.step(0.0, y)
    assert ctl.mode.value == "q3" and u.shape == (4,) and u[0] > 0 and u[1] > 0
    y[S.THETA1_DOT] = y[S.THETA2_DOT] = 2.0  # above wheel_speed_high_rad_s
    ctl.step(0.001, y)
    assert ctl.mode.value == "q1" and ctl.jumps[-1].edge.startswith("q3->q1")
    y[S.THETA1_DOT] = 0.3  # below wheel_speed_low, but the 1 ms dwell has not passed
    ctl.step(0.0015, y)
    assert ctl.mode.value == "q1"


@pytest.mark.parametrize("kw,name", [
    (dict(control_rate_hz=150.0), "control_rate_hz"),
    (dict(control_rate_hz=900.0), "control_rate_hz"),
    (dict(steer_limit_deg=-5.0), "steer_limit_deg"),
    (dict(wheel_speed_limit_rad_s=0.0), "wheel_speed_limit_rad_s"),
    (dict(wheel_lag_s=-0.001), "wheel_lag_s"),
    (dict(sigma_pos_um=-1.0), "sigma_pos_um"),
    (dict(delay_samples=-1), "delay_samples"),
    (dict(sensor_noise="yes"), "sensor_noise"),
    (dict(phi_target_deg=35.0), "phi_target_deg"),
])
def test_bad_realism_parameters_name_themselves(kw, name):
    with pytest.raises(ConfigError, match=name):
        paper_scenario(**kw)


def test_cli_rate_noise_and_target(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--rate",
                           "--noise", "--target", "2,1,0.5", "--t-end", "0.5", "--out", str(out),
                           "--quiet", "--no-figures"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["control_rate_hz"] == 2000.0 and s["sensor_noise"] is True
    assert s["params"]["x_target_mm"] == 2.0 and s["params"]["phi_target_deg"] == 0.5
    assert "saturated_s" in s
    bad = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--rate", "100",
                          "--out", str(tmp_path / "n"), "--quiet"], capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "control_rate_hz" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "n").exists()


@pytest.mark.parametrize("target", [(6.1, 6.2, 0.1), (-4.3, -8.9, -0.7), (9.98, 3.05, -1.59)])
def test_random_target_poses_reached_at_rest(target):
    """Three target poses within +-10 mm and +-3 deg, continuous control, core limits."""
    xt, yt, pt = target
    res = simulate(paper_scenario(x_target_mm=xt, y_target_mm=yt, phi_target_deg=pt,
                                  t_end_s=15.0))
    s = res.summary()
    f = s["final"]
    assert abs(f["x_mm"] - xt) <= 0.01 and abs(f["y_mm"] - yt) <= 0.01
    assert abs(f["phi_deg"] - pt) <= 0.01 and s["converged"]
    assert abs(f["theta1_dot_rad_s"]) <= 0.01 and abs(f["phi1_deg"]) <= 0.01
    assert s["max_abs_steering_deg"] <= 30.0
