"""The extended Luenberger observer (``observer = "luenberger"``) against independent facts:
the placed eigenvalues of its wheel and creep channels (python-control's Ackermann formula),
the edge-observed pose error decaying at the designed rate while the unobserved part stays,
its Joseph-form sigma against the spread of seeded errors; the two sampled loops agreeing
on it (plumbing); and bad values refused with the parameter's name."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.estimation.ekf import ekf_predict
from sheetsteer.estimation.luenberger import (
    double_pole_gains,
    edge_correct,
    first_order_gain,
    pole_pair_gains,
)
from sheetsteer.estimation.observer import observer_tick
from sheetsteer.estimation.params import (
    ObserverParams,
    initial_estimate,
    observer_arrays,
    pack_observer,
)
from sheetsteer.model.actuators import ActuatorParams, pack_actuators
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    EdgeReadings,
    SensingParams,
    edge_crossing,
    edge_jacobian,
    pack_sensing,
)
from sheetsteer.sensing.measurement import SensorParams

RATE = 5000.0  # the default line rate [Hz]
EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True, observer="luenberger")


@pytest.mark.parametrize("omega1, omega2, dt", [(1000.0, 1000.0, 5e-4), (200.0, 200.0, 4e-4),
                                                (5e3, 5e3, 1e-4), (10.0, 10.0, 2e-3),
                                                (200.0, 10.0, 4e-4), (200.0, 20.0, 6e-4)])
def test_pole_pair_gains_place_the_eigenvalues(omega1, omega2, dt):
    """(I - l c) A of the double integrator has its eigenvalues at exp(-omega_i dt): its
    characteristic polynomial is (z - p1)(z - p2) (numpy.poly, to 1e-12), and the gain is
    the one Ackermann's formula gives for the pair (A, c A) (python-control, to 1e-9
    relative)."""
    ct = pytest.importorskip("control")
    a = np.array([[1.0, dt], [0.0, 1.0]])
    c = np.array([[1.0, 0.0]])
    l1, l2 = pole_pair_gains(omega1, omega2, dt)
    lv = np.array([[l1], [l2]])
    p1, p2 = math.exp(-omega1 * dt), math.exp(-omega2 * dt)
    np.testing.assert_allclose(np.poly((np.eye(2) - lv @ c) @ a), [1.0, -(p1 + p2), p1 * p2],
                               atol=1e-12)
    # e+ = (A - L (c A)) e: the observer problem of (A, cA), by duality acker(A^T, (cA)^T)
    l_ack = np.asarray(ct.acker(a.T, (c @ a).T, [p1, p2])).reshape(2, 1)
    np.testing.assert_allclose(lv, l_ack, rtol=1e-9)
    if omega1 == omega2:
        assert double_pole_gains(omega1, dt) == (l1, l2)
        assert first_order_gain(omega1, dt) == pytest.approx(1.0 - p1, rel=1e-15)


class Observer:
    """The observer's edge correction and the shared prediction on their own arrays, at rest
    (zero wheel speeds: the twist is zero, so the pose error sees only the corrections)."""

    def __init__(self, compliant=False, **obs):
        self.opar = ObserverParams(observer="luenberger", **obs)
        self.op = pack_observer(self.opar, SensorParams(), SensingParams(), 10.0, 50.0,
                                noise=False, period_s=5e-4)
        self.ep = pack_sensing(SensingParams(), 297.0, 210.0, 0.0, False)
        self.ap = pack_actuators(ActuatorParams())
        self.xh, self.p = initial_estimate(np.zeros(N_STATE), self.opar, compliant, 50.0)
        self.ob = observer_arrays(self.xh, self.p, 1)
        self.w, self.stats, self.acq = self.ob.w, self.ob.stats, self.ob.acq
        self.p[:3, :3] = np.diag([1e-4, 1e-4, 1e-8])  # a fixed pose: nothing gated
        self.r_scan = 1e-6  # [mm^2]
        # the edge correction's own test: that scan variance, no gate
        self.op_edges = self.op._replace(r_edge_scan=self.r_scan, gate=0.0)

    def step(self, truth, valid, nscan, dt):
        ekf_predict(self.xh, self.p, np.zeros(4), dt, self.ap, self.op, self.w)
        ev = np.array([edge_crossing(self.ep, i, *truth)[0] for i in range(N_EDGE)])
        rd = EdgeReadings(ev, np.asarray(valid, float), np.zeros(N_EDGE),
                          np.asarray(nscan, float), np.full(N_EDGE, np.nan))
        edge_correct(self.xh, self.p, rd, self.ep, (0.0, 0.0, 0.0), self.op_edges, self.stats,
                     self.w)


def _jacobian(ep, sensors, pose):
    return np.array([edge_jacobian(ep, i, *pose) for i in sensors])


def test_edge_observed_pose_error_decays_at_the_designed_rate():
    """Three sensors in view, exact readings at 5 kHz in a 2 kHz loop (2 or 3 scans a
    sample): every sensor's coordinate H_i e of the pose error decays as exp(-w t), t the
    time its scans covered, to 1e-3 of the start (the edge model's curvature over a 40 um,
    0.006 deg error) -- the eigenvalue exp(-w D) per reading, whatever its scans."""
    ob = Observer()
    omega = ob.opar.luen_pose_rad_s
    truth = np.array([0.0, 0.0, 0.0])
    e0 = np.array([0.03, -0.04, 1e-4])
    ob.xh[:3] = truth + e0
    h = _jacobian(ob.ep, range(3), truth)
    s0 = h @ e0
    covered = 0.0
    rng = np.random.default_rng(3)
    for k in range(40):
        n = float(rng.choice([2.0, 3.0]))
        ob.step(truth, [1.0, 1.0, 1.0], [n, n, n], 5e-4)
        covered += n / RATE
        s = h @ (ob.xh[:3] - truth)
        np.testing.assert_allclose(s, s0 * math.exp(-omega * covered), atol=1e-3 * 0.04,
                                   err_msg=f"sample {k}")
    assert covered > 3.0 / omega  # three time constants: the decay is seen, not assumed


def test_one_side_sensor_corrects_only_what_it_observes():
    """Under side sensor 1 alone the coordinate h e decays at the designed rate and the
    rest of the error, (I - G h) e with G = W h^T / (h W h^T), stays what it was (the
    observer dead-reckons what no sensor sees); to 1e-6 mm, the size of the edge model's
    second-order term e_x e_phi here."""
    ob = Observer()
    omega, ell = ob.opar.luen_pose_rad_s, ob.opar.luen_skew_length_mm
    truth = np.zeros(3)
    e0 = np.array([0.01, 0.02, -1e-4])
    ob.xh[:3] = e0
    h = _jacobian(ob.ep, [0], truth)[0]
    wm = np.diag([1.0, 1.0, 1.0 / ell ** 2])
    g = wm @ h / (h @ wm @ h)
    rest0 = e0 - g * (h @ e0)
    for k in range(1, 11):
        ob.step(truth, [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], 5e-4)
        e = ob.xh[:3]
        assert h @ e == pytest.approx((h @ e0) * math.exp(-omega * k * 2 / RATE), abs=1e-6)
        np.testing.assert_allclose(e - g * (h @ e), rest0, atol=1e-6)


def test_creep_channel_places_both_eigenvalues_per_coordinate():
    """Compliant plant: the pose and the creep twist along each observed coordinate form
    the double integrator; with the sample as long as the scans (2 scans, 0.4 ms) the pair
    (H e, H c) follows M^k of M = (I - l c) A with its eigenvalues at exp(-w D) and
    exp(-w_c D), to 1e-3 of the start."""
    ob = Observer(compliant=True)
    omega, omega_c = ob.opar.luen_pose_rad_s, ob.opar.luen_creep_rad_s
    dt = 2.0 / RATE
    truth = np.zeros(3)
    e0, c0 = np.array([0.02, -0.03, 5e-5]), np.array([0.05, -0.02, 1e-4])  # mm, mm/s, rad/s
    ob.xh[:3], ob.xh[N_STATE:] = e0, c0
    h = _jacobian(ob.ep, range(3), truth)
    l1, l2 = pole_pair_gains(omega, omega_c, dt)
    m = (np.eye(2) - np.array([[l1], [l2]]) @ np.array([[1.0, 0.0]])) @ np.array(
        [[1.0, dt], [0.0, 1.0]])
    z = np.vstack([h @ e0, h @ c0])  # (2, 3): per coordinate
    for k in range(30):
        ob.step(truth, [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], dt)
        z = m @ z
        np.testing.assert_allclose(h @ ob.xh[:3], z[0], atol=1e-3 * 0.03, err_msg=f"{k}")
        np.testing.assert_allclose(h @ ob.xh[N_STATE:], z[1], atol=1e-3 * 0.05, err_msg=f"{k}")


@pytest.fixture(scope="module")
def blackout_runs():
    """0.5 s of the paper scenario with a 50 ms blackout of every sheet sensor at 0.3 s,
    on the Luenberger observer, in both sampled loops."""
    sc = paper_scenario(t_end_s=0.5, sheet_sensor_blackout_at_s=0.3,
                        sheet_sensor_blackout_for_s=0.05, **EDGES)
    return simulate(sc), simulate(sc, engine="reference")


def test_python_and_compiled_loops_agree_on_the_luenberger_observer(blackout_runs):
    """Plumbing (the facts are above): the same modes, switches, final pose (1e-6 mm and
    1e-6 deg) and estimates (1e-9 mm)."""
    a, b = blackout_runs
    assert a.engine == "sampled-fast" and b.engine == "sampled-reference"
    assert a.summary()["observer"] == b.summary()["observer"] == "luenberger"
    assert [m["mode"] for m in a.summary()["modes"]] == [m["mode"] for m in b.summary()["modes"]]
    np.testing.assert_allclose([j.t for j in a.hybrid.jumps], [j.t for j in b.hybrid.jumps],
                               atol=5e-4)
    np.testing.assert_allclose(a.x[-1][:2], b.x[-1][:2], atol=1e-6)
    assert math.degrees(abs(a.x[-1][S.PHI] - b.x[-1][S.PHI])) <= 1e-6
    np.testing.assert_allclose(a.estimates["estimate"], b.estimates["estimate"], atol=1e-9)


def test_luenberger_sigma_grows_while_blind_and_bounds_its_error(blackout_runs):
    """Its sigma is the Joseph-form covariance of the designed gains under the filter's
    noise model: while every sheet sensor is blind it grows at every sample; seeing, the
    x, y and phi errors stay within 4 sigma at 99.9 % of the samples after the pose is
    fixed.  The sigma bounds the error, conservatively (the model's white wheel
    accelerations, which the rigid actuators do not have, and which the observer's edges
    do not correct as the filter's do): the test asks only that it stays useful, y's
    median below the 5 um target.  The run's error meets the issue's estimation targets
    on this span."""
    r = blackout_runs[0].estimates
    t, sig = r["t"], r["sigma"]
    blind = (t > 0.3 + 1e-9) & (t < 0.35 - 1e-9)
    assert not r["seen"][blind].any()
    assert np.all(np.diff(sig[blind, 1]) > 0) and np.all(np.diff(sig[blind, 2]) > 0)
    err = r["estimate"][:, :3] - r["truth"]
    fixed = t >= 0.01
    for i in (0, 1, 2):
        assert np.mean(np.abs(err[fixed, i]) <= 4 * sig[fixed, i]) >= 0.999
    assert np.median(sig[fixed, 1]) <= 0.005
    assert np.all(np.isfinite(sig))
    s = blackout_runs[0].summary()
    assert s["estimation_rms_y_mm"] <= 0.005 and s["estimation_max_y_mm"] <= 0.020
    assert s["estimation_rms_phi_deg"] <= 0.005


@pytest.mark.parametrize("key, value", [("observer", "kalman"), ("observer", 1),
                                        ("luen_pose_rad_s", -1.0), ("luen_pose_rad_s", 0.0),
                                        ("luen_wheel_rad_s", float("nan")),
                                        ("luen_steer_rad_s", float("inf")),
                                        ("luen_skew_length_mm", 0.0)])
def test_bad_observer_values_are_refused_by_name(key, value):
    from sheetsteer.scenario import ConfigError

    with pytest.raises((ConfigError, ValueError), match=key):
        paper_scenario(**{**EDGES, key: value})


def test_luenberger_needs_the_edge_sensing():
    from sheetsteer.scenario import ConfigError

    with pytest.raises(ConfigError, match="observer"):
        paper_scenario(control_rate_hz=2000.0, observer="luenberger")


def test_cli_observer_flag(tmp_path):
    """--observer luenberger runs and the summary says so; a bad kind or a bad config value
    is one line naming it, exit 2, no traceback, nothing written."""
    out = tmp_path / "o"
    run = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--rate", "--noise",
                          "--sensing", "edges", "--observer", "luenberger", "--t-end", "0.05",
                          "--no-figures", "--quiet", "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["observer"] == "luenberger" and s["params"]["observer"] == "luenberger"
    cfg = tmp_path / "c.toml"
    cfg.write_text("[observer]\nluen_pose_rad_s = -5.0\n")
    for extra in (["--observer", "kalman"], ["--config", str(cfg), "--observer", "luenberger"]):
        bad = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--rate",
                              "--sensing", "edges", *extra, "--out", str(tmp_path / "b")],
                             capture_output=True, text=True, timeout=600)
        assert bad.returncode == 2, bad.stderr
        err = bad.stderr.strip().splitlines()
        assert len(err) == 1 and "Traceback" not in bad.stderr
        assert ("--observer" in err[0]) if extra[0] == "--observer" else (
            "luen_pose_rad_s" in err[0])
        assert not (tmp_path / "b").exists()


def test_readings_that_fix_no_independent_coordinates_leave_the_estimate():
    """The singular point: two side sensors on one line give equal H rows, so H W H^T is
    singular; the correction is skipped (the estimate stays, finite) rather than divided
    by zero."""
    ob = Observer()
    line = ob.ep.line
    ob.ep = ob.ep._replace(line=(line[0], line[0], line[2]))  # sensor 2 on sensor 1's line
    ob.xh[:3] = (0.01, 0.02, 1e-4)
    before = ob.xh.copy()
    ob.step(np.zeros(3), [1.0, 1.0, 0.0], [2.0, 2.0, 0.0], 5e-4)
    assert np.all(np.isfinite(ob.xh)) and np.all(np.isfinite(ob.p))
    np.testing.assert_array_equal(ob.xh[:3], before[:3])


@pytest.mark.parametrize("compliant", [False, True])
def test_tick_compiled_equals_tick_in_python(compliant):
    """Plumbing: the numba-compiled tick is the plain-Python one on the Luenberger observer
    (the facts are above), moving at 2 rad/s with all three sensors in view, so that its
    encoder and edge corrections run from the first sample."""
    from sheetsteer.engines.sensing import compiled_tick

    rng = np.random.default_rng(1)
    x = np.zeros(N_STATE)
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = 2.0
    obs = [Observer(compliant) for _ in range(2)]
    for ob in obs:
        ob.xh[S.THETA1_DOT] = ob.xh[S.THETA2_DOT] = 2.0
        ob.p[:3, :3] = np.diag([400.0, 400.0, math.radians(5.0) ** 2])
    tick = compiled_tick()
    x_prev = x.copy()
    t_s = 5e-4
    for k in range(40):
        t = k * t_s
        x_new = x.copy()
        x_new[S.X] += 20.0 * t
        x_new[S.THETA1] = x_new[S.THETA2] = 2.0 * t
        u = 0.1 * rng.standard_normal(4)
        en, sn = rng.standard_normal((N_EDGE, 3)), rng.standard_normal(7)
        for fn, ob in ((observer_tick, obs[0]), (tick, obs[1])):
            fn(k, (k - 1) * t_s, t, x_prev, x_new, u, en, sn, ob.ep, ob.op, ob.ap, ob.ob)
        x_prev = x_new
    fa, fb = obs
    assert fa.acq[0] == 0.0 and fa.stats[0] > 40  # handed over: the observer corrected
    np.testing.assert_allclose(fa.xh, fb.xh, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fa.p, fb.p, rtol=1e-10, atol=1e-18)
    assert abs(fa.xh[S.Y]) < 0.01  # and it estimated (the truth's y is 0)


def test_noise_left_in_the_pose_is_the_designed_first_order_filters():
    """An independent fact of the gains' noise: at rest under three sensors, reading i's
    coordinate s_i = H_i e of the error is the first-order filter s+ = (1 - a) s + a v, so
    its steady variance is a / (2 - a) r_i (r_i = r_scan / n); the pose's covariance is
    H^-1 diag(.) H^-T.  Measured over 200000 seeded samples (compiled), within 8 % (about 5
    standard errors of a variance over ~7700 independent stretches); the Joseph-form P the
    observer carries reaches the same matrix (1 %)."""
    numba = pytest.importorskip("numba")

    @numba.njit
    def run(xh, p, ep, noise, rd, op, stats, w, out):
        for k in range(noise.shape[0]):
            for i in range(3):
                rd.value[i] = edge_crossing(ep, i, 0.0, 0.0, 0.0)[0] + noise[k, i]
            edge_correct(xh, p, rd, ep, (0.0, 0.0, 0.0), op, stats, w)
            for j in range(3):
                out[k, j] = xh[j]

    ob = Observer()
    r_scan, n = 33.3e-6, 2.0  # one scan's 5.8 um [mm^2], two scans a reading
    noise = np.random.default_rng(7).standard_normal((200_000, 3)) * math.sqrt(r_scan / n)
    out = np.empty_like(noise)
    ob.p[:] = 0.0
    rd = EdgeReadings(np.zeros(3), np.ones(3), np.zeros(3), np.full(3, 2.0), np.zeros(3))
    run(ob.xh, ob.p, ob.ep, noise, rd, ob.op._replace(r_edge_scan=r_scan, gate=0.0), ob.stats,
        ob.w, out)
    a = 1.0 - math.exp(-ob.opar.luen_pose_rad_s * n / RATE)
    h_inv = np.linalg.inv(_jacobian(ob.ep, range(3), np.zeros(3)))
    want = h_inv @ np.diag(np.full(3, a / (2.0 - a) * r_scan / n)) @ h_inv.T
    got = np.cov(out[1000:].T)
    np.testing.assert_allclose(np.diag(got), np.diag(want), rtol=0.08)
    np.testing.assert_allclose(ob.p[:3, :3], want, rtol=0.01, atol=1e-3 * np.abs(want).max())
