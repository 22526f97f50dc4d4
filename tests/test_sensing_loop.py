"""``sensing = "edges"``: the controller on the observer's estimates, in both sampled loops,
the summary's contract keys, and the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.estimation.raw import RAW_COLUMNS
from sheetsteer.model.state import S
from sheetsteer.result import ESTIMATE_COLUMNS, SAMPLE_COLUMNS
from sheetsteer.sensing.edge_sensors import SENSOR_NAMES

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
SPEC = dict(final_pos_tol_mm=0.05, final_phi_tol_deg=0.05, final_steer_tol_deg=0.05)
KEYS = ("estimation_rms_y_mm", "estimation_max_y_mm", "estimation_rms_phi_deg",
        "estimation_rms_x_mm", "blind_s")


def ends_within(res, pos_mm=0.05, phi_deg=0.05):
    f = res.summary()["final"]
    return (res.success and abs(f["x_mm"]) <= pos_mm and abs(f["y_mm"]) <= pos_mm
            and abs(f["phi_deg"]) <= phi_deg)


@pytest.fixture(scope="module")
def paper_edges():
    return simulate(paper_scenario(t_end_s=15.0, **SPEC, **EDGES))


def test_paper_scenario_on_estimates_meets_the_targets(paper_edges):
    """The issue's targets on the paper scenario (2 kHz, noise, rigid): <= 5 um RMS and
    <= 20 um max in y, <= 0.005 deg RMS in phi, and the run ends within 0.05 mm / 0.05 deg.
    The estimation errors are recomputed here from the recorded truth and estimates."""
    s = paper_edges.summary()
    assert s["engine"] == "sampled-fast" and s["sensing"] == "edges"
    for k in KEYS:
        assert k in s
    r = paper_edges.estimates
    ey = r["estimate"][:, S.Y] - r["truth"][:, 1]
    assert s["estimation_rms_y_mm"] == pytest.approx(np.sqrt(np.mean(ey ** 2)), rel=1e-12)
    assert s["estimation_rms_y_mm"] <= 0.005 and s["estimation_max_y_mm"] <= 0.020
    assert s["estimation_rms_phi_deg"] <= 0.005
    assert s["blind_s"] == 0.0
    assert ends_within(paper_edges)
    modes = [m["mode"] for m in s["modes"]]
    assert modes[0] == "q3" and modes[-1] == "q5"  # q5: the hold on the estimates
    # the controller ran on the estimates: they differ from the truth, within the target
    assert 0 < np.abs(ey).max() <= 0.020


def test_python_and_compiled_loops_agree_on_estimates():
    """Plumbing (the facts are in test_observer.py): the same modes, switches and final
    pose, estimates within 1e-9 mm."""
    sc = paper_scenario(t_end_s=1.0, **EDGES)
    a, b = simulate(sc), simulate(sc, engine="reference")
    assert a.engine == "sampled-fast" and b.engine == "sampled-reference"
    assert [m["mode"] for m in a.summary()["modes"]] == [m["mode"] for m in b.summary()["modes"]]
    ta = [j.t for j in a.hybrid.jumps]
    tb = [j.t for j in b.hybrid.jumps]
    np.testing.assert_allclose(ta, tb, atol=5e-4)
    np.testing.assert_allclose(a.x[-1], b.x[-1], atol=1e-6)
    np.testing.assert_allclose(a.estimates["estimate"], b.estimates["estimate"], atol=1e-9)


def test_blackout_of_every_sheet_sensor_mid_q1_is_survived():
    res = simulate(paper_scenario(t_end_s=15.0, sheet_sensor_blackout_at_s=0.3,
                                  sheet_sensor_blackout_for_s=0.05, **SPEC, **EDGES))
    s = res.summary()
    k = np.searchsorted(res.t, 0.3)
    assert res.mode[k] == "q1"
    assert s["blind_s"] == pytest.approx(0.05, abs=5e-4)
    assert ends_within(res)


def test_ideal_sensing_is_unchanged_by_the_edge_parameters():
    """sensing = ideal ignores the edge sensors: a blackout does nothing there."""
    kw = dict(control_rate_hz=2000.0, sensor_noise=True, t_end_s=0.5)
    a = simulate(paper_scenario(**kw))
    b = simulate(paper_scenario(sheet_sensor_blackout_at_s=0.1,
                                sheet_sensor_blackout_for_s=0.2, **kw))
    assert np.array_equal(a.x, b.x) and a.estimates is None
    assert "estimation_rms_y_mm" not in a.summary()


def test_cli_sensing_edges(tmp_path):
    out = tmp_path / "o"
    run = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--rate", "--noise",
                          "--sensing", "edges", "--t-end", "0.3", "--no-figures", "--quiet",
                          "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["params"]["sensing"] == "edges"
    for k in KEYS:
        assert isinstance(s[k], float)
    assert "estimation rms x, y" in run.stdout
    head = (out / "samples.csv").read_text().splitlines()[0].split(",")
    assert head == [*SAMPLE_COLUMNS, *ESTIMATE_COLUMNS, *RAW_COLUMNS]
    bad = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--sensing", "edges",
                          "--out", str(tmp_path / "b")], capture_output=True, text=True,
                         timeout=600)
    assert bad.returncode == 2 and "control_rate_hz" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "b").exists()


# --- the estimates in samples.csv ------------------------------------------------------------
def _read_samples(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.splitlines()
    head = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    vals = np.array([[float(v) for i, v in enumerate(r) if i != 1] for r in rows])
    return head, vals


@pytest.fixture(scope="module")
def blackout_runs():
    """0.5 s of the paper scenario with a 50 ms blackout of every sheet sensor at 0.3 s, on
    both sampled loops."""
    sc = paper_scenario(t_end_s=0.5, sheet_sensor_blackout_at_s=0.3,
                        sheet_sensor_blackout_for_s=0.05, **EDGES)
    return simulate(sc), simulate(sc, engine="reference")


def test_samples_csv_carries_the_estimates_and_covariances(blackout_runs):
    """Under edges samples.csv adds the pose estimate, its 1-sigma, the correlations and the
    sensors that read, from both loops with the same columns; the covariance rebuilt from
    the file equals ``res.estimates``; the rows without any reading are the 50 ms blackout,
    and sigma_y grows through it (dead reckoning) and falls at the first reading."""
    fast, ref = blackout_runs
    head, v = _read_samples(fast.samples_csv())
    head_r, v_r = _read_samples(ref.samples_csv())
    assert head == head_r == [*SAMPLE_COLUMNS, *ESTIMATE_COLUMNS, *RAW_COLUMNS]
    assert v.shape == v_r.shape == (len(fast.samples), len(head) - 1)
    np.testing.assert_allclose(v, v_r, rtol=1e-9, atol=1e-12)  # the loops agree (plumbing)
    col = {c: v[:, i - 1 if i > 1 else i] for i, c in enumerate(head) if c != "mode"}
    # the controller read the estimate: the meas_ pose columns are the est_ ones
    for q in ("x_mm", "y_mm", "phi_deg"):
        assert np.array_equal(col[f"est_{q}"], col[f"meas_{q}"])
    # the covariance rebuilt from sigma and rho (mm, deg in the file; mm, rad recorded)
    r = fast.estimates
    n = len(v)
    sig = np.column_stack([col["sigma_x_mm"], col["sigma_y_mm"], np.radians(col["sigma_phi_deg"])])
    cov = np.empty((n, 3, 3))
    for i in range(3):
        cov[:, i, i] = sig[:, i] ** 2
    for (i, j), name in (((0, 1), "rho_xy"), ((0, 2), "rho_xphi"), ((1, 2), "rho_yphi")):
        cov[:, i, j] = cov[:, j, i] = col[name] * sig[:, i] * sig[:, j]
    np.testing.assert_allclose(cov, r["cov"][:n], rtol=1e-12, atol=1e-30)
    np.testing.assert_allclose(col["est_phi_deg"], np.degrees(r["estimate"][:n, S.PHI]),
                               rtol=1e-15)
    assert np.all(np.abs(np.column_stack([col["rho_xy"], col["rho_xphi"], col["rho_yphi"]]))
                  <= 1.0)
    # which sensors read: 0/1 flags; none during the blackout (100 samples at 2 kHz)
    flags = np.column_stack([col[f"read_{s}"] for s in SENSOR_NAMES])
    assert set(np.unique(flags)) <= {0.0, 1.0}
    blind = np.flatnonzero(~flags.any(axis=1))
    t = col["t_s"]
    assert len(blind) == 100 and t[blind[0]] == pytest.approx(0.3, abs=1e-9)
    assert np.all(np.diff(blind) == 1)
    assert len(blind) / 2000.0 == pytest.approx(fast.summary()["blind_s"], abs=1e-12)
    sy = col["sigma_y_mm"]
    assert np.all(np.diff(sy[blind]) > 0)  # dead reckoning: the band opens
    assert sy[blind[-1] + 1] < 0.5 * sy[blind[-1]]  # and closes at the first reading
    # a sweep row of either loop keeps the summary's estimation figures
    for res in (fast, ref):
        m, s = res.metrics(), res.summary()
        assert m.estimation_rms_y_mm == s["estimation_rms_y_mm"] and m.blind_s == s["blind_s"]


def test_samples_csv_under_ideal_has_no_estimate_columns():
    res = simulate(paper_scenario(control_rate_hz=2000.0, sensor_noise=True, t_end_s=0.05))
    assert res.samples_csv().splitlines()[0].split(",") == list(SAMPLE_COLUMNS)
