"""The extended Kalman filter against independent facts: the Riccati equation of its linear
encoder channel, the information form of a static pose, the pose from three readings,
NEES consistency on seeded runs, and the covariance growing while every sheet sensor is
blind."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from sheetsteer import paper_scenario, simulate
from sheetsteer.estimation import acquisition
from sheetsteer.estimation.ekf import ekf_correct, ekf_predict, held_creep
from sheetsteer.estimation.observer import acquire_tick, observer_tick
from sheetsteer.estimation.params import (
    ObserverParams,
    initial_estimate,
    observer_arrays,
    pack_observer,
    work_rows,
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

T = 5e-4
EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)


class Filter:
    """The filter kernels on their own arrays (no sensors: the test gives the readings)."""

    def __init__(self, x0, **obs):
        self.op = pack_observer(ObserverParams(**obs), SensorParams(), SensingParams(), 10.0,
                                50.0, noise=False)
        self.ep = pack_sensing(SensingParams(), 297.0, 210.0, 0.0, False)
        self.ap = pack_actuators(ActuatorParams())
        xh, p = initial_estimate(np.asarray(x0, float), ObserverParams(**obs))
        self.ob = observer_arrays(xh, p, 1)
        self.xh, self.p, self.acq, self.stats = xh, p, self.ob.acq, self.ob.stats
        self.e = held_creep(self.ob.w)  # the modelled creep (zero: rigid)

    def predict(self):
        ekf_predict(self.xh, self.p, np.zeros(4), T, self.ap, self.op, self.ob.w)

    def correct(self, truth, edges=True, first=False):
        enc = np.array([truth[S.THETA1], truth[S.THETA2], truth[S.PHI1], truth[S.PHI2]])
        ev = np.array([edge_crossing(self.ep, i, *truth[:3])[0] for i in range(N_EDGE)])
        rd = EdgeReadings(ev, np.full(N_EDGE, 1.0 if edges else 0.0), np.zeros(N_EDGE),
                          np.full(N_EDGE, 2.0), np.full(N_EDGE, np.nan))
        op = self.op._replace(gate=0.0)
        ob = self.ob
        if first:
            acquisition.start(self.acq, self.p[0, 0], self.p[1, 1], self.p[2, 2])
            ekf_correct(self.xh, self.p, enc, rd, self.ep, op, ob.ph, ob.hrow, self.stats,
                        self.e, False)
            acquire_tick(0.0, ob, rd, self.ep, op, self.e)
        else:
            ekf_correct(self.xh, self.p, enc, rd, self.ep, op, ob.ph, ob.hrow, self.stats,
                        self.e)


def test_encoder_channel_reaches_the_riccati_solution():
    """Wheel angle and speed under counts alone form the linear double integrator
    (F = [[1, T], [0, 1]] exactly, as A^2 = 0); its covariance must converge to the
    solution of the discrete algebraic Riccati equation, computed here by SciPy."""
    f = Filter(np.zeros(N_STATE), obs_accel_sigma_rad_s2=50.0)
    for _ in range(4000):
        f.predict()
        f.correct(np.zeros(N_STATE), edges=False)
    F = np.array([[1.0, T], [0.0, 1.0]])
    Q = np.diag([0.0, 50.0 ** 2 * T])
    H = np.array([[1.0, 0.0]])
    R = np.array([[f.op.r_theta]])
    prior = solve_discrete_are(F.T, H.T, Q, R)
    post = prior - prior @ H.T @ np.linalg.inv(H @ prior @ H.T + R) @ H @ prior
    idx = [S.THETA1, S.THETA1_DOT]
    np.testing.assert_allclose(f.p[np.ix_(idx, idx)], post, rtol=1e-6)


def test_static_pose_covariance_is_the_information_sum():
    """A sheet at rest without process noise: after n samples of the three edge readings
    the pose covariance is (P0^-1 + n sum H^T H / R)^-1, the information form."""
    truth = np.zeros(N_STATE)
    f = Filter(truth, obs_pose_sigma_mm_s=0.0, obs_phi_sigma_deg_s=0.0,
               obs_accel_sigma_rad_s2=0.0, obs_p0_speed_rad_s=1e-9)
    n = 50
    f.correct(truth)
    for _ in range(n - 1):
        f.predict()
        f.correct(truth)
    info = np.linalg.inv(np.diag([20.0 ** 2, 20.0 ** 2, math.radians(5.0) ** 2]))
    r = f.op.r_edge_scan / 2.0
    for i in range(N_EDGE):
        h = np.array(edge_jacobian(f.ep, i, 0.0, 0.0, 0.0))
        info += n * np.outer(h, h) / r
    np.testing.assert_allclose(f.p[:3, :3], np.linalg.inv(info), rtol=1e-6, atol=1e-15)


def test_first_update_recovers_the_pose_from_three_readings():
    """Three exact readings fix (x, y, phi): the acquisition's batch solve at the first
    sample must land on the pose from the nominal start 5 mm, 3 mm and 2 deg off."""
    truth = np.zeros(N_STATE)
    truth[:3] = (-5.0, 3.0, math.radians(2.0))
    f = Filter(np.zeros(N_STATE))
    f.correct(truth, first=True)
    np.testing.assert_allclose(f.xh[:2], truth[:2], atol=1e-5)
    assert abs(f.xh[S.PHI] - truth[S.PHI]) < 1e-7


def test_tick_compiled_equals_tick_in_python():
    """Plumbing: the numba-compiled tick is the Python one (the facts are tested above and
    in test_acquisition.py), through an acquisition: side1 sees no edge at the start."""
    from sheetsteer.engines.sensing import compiled_tick

    rng = np.random.default_rng(0)
    x = np.zeros(N_STATE)
    x[:3] = (20.0, 10.0, math.radians(-5.0))
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = 2.0
    fa, fb = Filter(np.zeros(N_STATE)), Filter(np.zeros(N_STATE))
    tick = compiled_tick()
    x_prev = x.copy()
    for k in range(40):
        t = k * T
        x_new = x.copy()
        x_new[S.X] += 20.0 * t
        x_new[S.THETA1] = x_new[S.THETA2] = 2.0 * t
        u = rng.standard_normal(4)
        en, sn = rng.standard_normal((N_EDGE, 3)), rng.standard_normal(7)
        for fn, f in ((observer_tick, fa), (tick, fb)):
            fn(k, (k - 1) * T, t, x_prev, x_new, u, en, sn, f.ep, f.op, f.ap, f.ob)
        x_prev = x_new
    assert fa.acq[0] == 1.0 and fa.acq[1] > 0  # still acquiring, with readings
    np.testing.assert_allclose(fa.acq, fb.acq, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fa.xh, fb.xh, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fa.p, fb.p, rtol=1e-10, atol=1e-18)


@pytest.fixture(scope="module")
def blackout_runs():
    return [simulate(paper_scenario(t_end_s=1.0, sensor_seed=seed,
                                    sheet_sensor_blackout_at_s=0.3,
                                    sheet_sensor_blackout_for_s=0.05, **EDGES),
                     engine="reference") for seed in (0, 1, 2)]


def test_nees_is_consistent_on_seeded_runs(blackout_runs):
    """The pose's normalized estimation error squared, e^T P^-1 e, over three seeded runs:
    a consistent filter has mean 3 (three degrees of freedom); an overconfident one lies
    above it.  Required: mean within [1, 3.5] (the quantization makes the filter a little
    cautious; measured 2.3) and at most 0.5 % of samples above the 99.9 % point, 16.27."""
    nees = []
    for res in blackout_runs:
        r = res.estimates
        e = r["estimate"][:, :3] - r["truth"]
        nees.append(np.einsum("ki,kij,kj->k", e, np.linalg.inv(r["cov"]), e))
    nees = np.concatenate(nees)
    assert 1.0 <= nees.mean() <= 3.5, nees.mean()
    assert np.mean(nees > 16.27) <= 0.005


def test_covariance_grows_honestly_while_blind(blackout_runs):
    for res in blackout_runs:
        r = res.estimates
        t, sig = r["t"], r["sigma"]
        blind = (t >= 0.3) & (t < 0.35)
        assert not r["seen"][blind].any() and r["seen"][~blind].any(axis=1).all()
        assert res.summary()["blind_s"] == pytest.approx(0.05, abs=T)
        for c in range(3):  # x, y and phi: strictly growing through the blackout
            assert np.all(np.diff(sig[blind, c]) > 0)
        # y's growth is the pose noise's random walk: sqrt(sigma^2 + q t) at its end
        q = ObserverParams().obs_pose_sigma_mm_s ** 2
        s0 = sig[np.argmax(blind) - 1, 1]
        assert sig[blind, 1][-1] == pytest.approx(math.sqrt(s0 ** 2 + q * 0.05), rel=0.1)
        err = r["estimate"][:, :3] - r["truth"]
        assert np.all(np.abs(err[blind]) <= 4 * sig[blind])
        after = np.searchsorted(t, 0.36)
        assert sig[after, 1] <= 1.5 * s0 < sig[blind, 1][-1] / 3  # readings back: it closes


def test_blackout_mid_q1_is_survived(blackout_runs):
    s = blackout_runs[0].summary()
    assert s["termination"] == "end-of-time"
    assert np.all(np.isfinite(blackout_runs[0].x))


# --- the creep model of the compliant plant's filter ---------------------------------------
def _steady_creep_by_hand(w, contact):
    """The slip s [mm/s] of both nips of a sheet rolled straight along x at wheel surface
    speed w (> 0): by symmetry s is along x and equal at the nips, and the balance of the
    two saturated creep forces against the drag (module doc of model.compliance) is

        2 c s / sqrt(1 + (c s / F)^2) = -D v / sqrt(v^2 + 1),  v = w + s,

    solved for c s in closed form at fixed v, by fixed point in v (contraction ~1e-6)."""
    c, f_max, d = (contact.creep_long_n_per_mm_s, contact.friction_limit_n, contact.drag_n)
    s = 0.0
    for _ in range(20):
        v = w + s
        g = 0.5 * d * v / math.sqrt(v * v + 1.0)
        s = -g / math.sqrt(1.0 - (g / f_max) ** 2) / c
    return s


def _compliant_filter(x0, contact, **obs):
    op = pack_observer(ObserverParams(**obs), SensorParams(), SensingParams(), 10.0, 50.0,
                       noise=False, contact=contact)
    xh, p = initial_estimate(np.asarray(x0, float), ObserverParams(), True, 50.0)
    return op, xh, p, np.zeros((work_rows(xh.shape[0]), xh.shape[0]))


@pytest.mark.parametrize("drag_n, ratio", [(0.2, 1.0), (0.5, 1.0), (0.3, 2.0 / 3.0)])
def test_model_creep_in_straight_rolling_is_the_hand_balance(drag_n, ratio):
    """At 500 mm/s straight along x the filter's creep model is the hand balance above
    (-0.100125 mm/s at the default 0.2 N drag: -D / (2 c_long) with the creep law's
    saturation), along x only, to 1e-9 mm/s; with ``obs_drag_ratio`` that of the drag
    times the ratio (0.3 N x 2/3: the default's)."""
    import dataclasses

    from sheetsteer.estimation.ekf import model_creep
    from sheetsteer.model.compliance import ContactParams

    contact = ContactParams(plant="compliant", drag_n=drag_n)
    x0 = np.zeros(N_STATE)
    x0[S.X] = -130.0
    x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = 50.0  # r = 10 mm: 500 mm/s
    op, *_ = _compliant_filter(x0, contact, obs_drag_ratio=ratio)
    e = np.zeros(3)
    model_creep(x0, op, e, np.empty(3), np.empty(4))
    s = _steady_creep_by_hand(500.0, dataclasses.replace(contact, drag_n=drag_n * ratio))
    assert s == pytest.approx(-drag_n * ratio / 2.0, rel=0.03)
    np.testing.assert_allclose(e, [s, 0.0, 0.0], atol=1e-9)


def test_dead_reckoned_x_drifts_by_the_creep_speed_times_the_time():
    """Blind (no edge reading, no encoder update) at 500 mm/s straight, the compliant
    filter's x moves by (w + s) t over 0.46 s (the on-the-fly runs' time after the lead
    edge leaves its view): 46 um behind the rigid odometry w t, within 1e-6 mm (RK4 is
    exact at constant speed); the rigid plant's filter drifts by none of it."""
    from sheetsteer.model.compliance import ContactParams

    contact = ContactParams(plant="compliant")
    x0 = np.zeros(N_STATE)
    x0[S.X] = -130.0
    x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = 50.0
    op, xh, p, w = _compliant_filter(x0, contact)
    ap = pack_actuators(ActuatorParams())
    n = 920
    for _ in range(n):
        ekf_predict(xh, p, np.zeros(4), T, ap, op, w)
    t = n * T
    s = _steady_creep_by_hand(500.0, contact)
    assert xh[S.X] - (-130.0 + 500.0 * t) == pytest.approx(s * t, abs=1e-6)
    assert s * t == pytest.approx(-0.0461, abs=1e-4)
    assert abs(xh[S.Y]) < 1e-9 and abs(xh[S.PHI]) < 1e-12
    rigid = Filter(x0)
    for _ in range(n):
        rigid.predict()
    assert rigid.xh[S.X] == pytest.approx(-130.0 + 500.0 * t, abs=1e-9)
