"""The encoders' speed readings and the filter's model of them, against independent facts:
a windowed count difference of a constant-acceleration wheel is its speed at t - W/2, an
edge-timing reading is the speed at the midpoint of its two edges, which lie on count
boundaries, a still wheel gives no reading (and, after a timeout, the standstill flag),
a wheel inside the count it entered at its last edge gives that bound (by hand),
and the filter's offset of a mean-speed reading is the double integral of the
acceleration (checked by quadrature)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.encoders import (
    EDGE_TIMING,
    H_A1,
    H_T,
    N_ENC,
    N_HIST_COLS,
    W_BASE,
    W_STOP,
    W_T1,
    W_T2,
    W_VALID,
    W_Z,
    WINDOW,
    history_rows,
    speed_offset,
    speed_readings,
    window_samples,
)

T = 5e-4  # control period [s]
W = 5e-3  # speed window [s]


def wheel_state(t, th0, v0, a):
    """The plant state of a wheel pair under a constant acceleration a (both wheels)."""
    x = np.zeros(N_STATE)
    x[S.THETA1] = x[S.THETA2] = th0 + v0 * t + 0.5 * a * t * t
    x[S.THETA1_DOT] = x[S.THETA2_DOT] = v0 + a * t
    return x


def readings(mode, th0, v0, a, q, n_ticks, f_timer=1e9):
    """Run speed_readings over n_ticks samples; rows (t, z, valid, t1, t2, stop) of wheel 1."""
    n_win = window_samples(W, T)
    enc, ehist = np.zeros(N_ENC), np.zeros((history_rows(W, T), N_HIST_COLS))
    out = []
    x_prev = wheel_state(0.0, th0, v0, a)
    for k in range(n_ticks):
        t = k * T
        x = wheel_state(t, th0, v0, a)
        speed_readings(k, (k - 1) * T, t, x_prev, x, mode, n_win, T, f_timer, q, enc, ehist)
        o = W_BASE
        out.append((t, enc[o + W_Z], enc[o + W_VALID], enc[o + W_T1], enc[o + W_T2],
                    enc[o + W_STOP]))
        x_prev = x
    return np.array(out)


def test_window_of_a_constant_acceleration_wheel_is_its_speed_half_a_window_ago():
    """(theta(t) - theta(t - W)) / W = v0 + a (t - W/2) for theta = v0 t + a t^2/2; before
    t = W the counts before the run are those of the initial speed: v0 + a t^2 / (2 W).
    The count quantum of a 2^30-count encoder over 5 ms is 1.2e-6 rad/s (tolerance 2 q/W)."""
    q = 2 * math.pi / 2 ** 30
    v0, a = 1.5, 40.0
    r = readings(WINDOW, 0.3, v0, a, q, 40)
    t = r[:, 0]
    assert np.all(r[:, 2] == 1.0)
    late = t >= W - 1e-12
    np.testing.assert_allclose(r[late, 1], v0 + a * (t[late] - W / 2), atol=2 * q / W)
    np.testing.assert_allclose(r[~late, 1], v0 + a * t[~late] ** 2 / (2 * W), atol=2 * q / W)
    np.testing.assert_allclose(r[:, 4] - r[:, 3], W, rtol=1e-12)  # the interval is W long


def test_window_reading_is_quantized_to_one_count_per_window():
    """A 65536-count encoder: every windowed reading is a whole number of counts per 5 ms."""
    q = 2 * math.pi / 65536
    r = readings(WINDOW, 0.0, 2.0, 10.0, q, 30)
    counts = r[:, 1] * W / q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_edge_timing_reads_the_speed_between_two_count_edges():
    """q / (t2 - t1) of two successive count edges is the mean speed between them, the
    speed at their midpoint under a constant acceleration (1 GHz timer: 1e-9 s ticks,
    about 1e-5 relative at these edge periods); the edges lie on count boundaries, the
    last one inside the sample period, and a period without a new edge gives no reading."""
    q = 2 * math.pi / 8192  # 7.7e-4 rad: an edge every 0.4-0.8 ms at 1-2 rad/s
    v0, a = 1.0, 50.0
    r = readings(EDGE_TIMING, 0.0, v0, a, q, 40)
    t, z, valid, t1, t2 = r[:, 0], r[:, 1], r[:, 2] > 0, r[:, 3], r[:, 4]
    assert 5 < valid.sum() < len(t) - 5  # some samples see an edge, some do not
    mid = 0.5 * (t1[valid] + t2[valid])
    np.testing.assert_allclose(z[valid], v0 + a * mid, rtol=1e-5)
    th = lambda s: v0 * s + 0.5 * a * s * s  # noqa: E731 - the analytic angle
    for s in (t1[valid], t2[valid]):
        c = th(s) / q
        np.testing.assert_allclose(c, np.round(c), atol=1e-4)
    np.testing.assert_allclose(th(t2[valid]) - th(t1[valid]), q, rtol=1e-4)
    assert np.all(t2[valid] <= t[valid]) and np.all(t2[valid] > t[valid] - T)
    assert np.all(np.isnan(z[~valid]))
    # no new edge in the sample period: the angle stayed in one count
    for k in np.flatnonzero(~valid)[1:]:
        assert math.floor(th(t[k]) / q) == math.floor(th(t[k - 1]) / q) or not valid[k]


def test_edge_timing_gives_no_reading_at_standstill_and_flags_it_after_the_timeout():
    """A still wheel has no edges: never a reading; once no edge came for the timeout (the
    window, 10 periods), the standstill flag, bounding the mean speed over [t - W, t]."""
    q = 2 * math.pi / 65536
    r = readings(EDGE_TIMING, 0.1, 0.0, 0.0, q, 30)
    assert not r[:, 2].any() and np.all(np.isnan(r[:, 1]))
    n_win = window_samples(W, T)
    np.testing.assert_array_equal(r[:, 5], (np.arange(30) >= n_win).astype(float))
    np.testing.assert_allclose(r[n_win:, 4] - r[n_win:, 3], W, rtol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_edge_timing_bound_since_the_last_edge_by_hand(sign):
    """A slow wheel crosses a count boundary and stays in the new count: from the edge at
    te = (q - th0) / v0 on, the angle lies in [q, 2 q), so the mean speed over [te, t]
    lies in [0, q / (t - te)).  From a fifth of the timeout after the edge (10 periods
    here: 1 ms) until the timeout (5 ms, then the standstill flag) the interface hands
    that bound as a reading: its midpoint q / (2 (t - te)), with the uniform's variance
    (q / (t - te))^2 / 12.  Turning the other way gives the mirror.  By hand: 4,096
    counts, q = 1.534e-3 rad, v0 = 0.05 rad/s (an edge every 30.7 ms), th0 = 0.9 q
    (te = 3.068 ms; edge at the 1 GHz timer's tick)."""
    from sheetsteer.sensing.encoders import W_RQ

    q = 2 * math.pi / 4096
    v0 = 0.05
    th0 = 0.9 * q
    n_win = window_samples(W, T)
    enc, ehist = np.zeros(N_ENC), np.zeros((history_rows(W, T), N_HIST_COLS))
    # going down, floor(th / q) changes where -th0 - v0 t falls below -q: the same te
    te = (q - th0) / v0
    x_prev = wheel_state(0.0, sign * th0, sign * v0, 0.0)
    seen = []
    for k in range(1, 24):
        t = k * T
        x = wheel_state(t, sign * th0, sign * v0, 0.0)
        speed_readings(k, (k - 1) * T, t, x_prev, x, EDGE_TIMING, n_win, T, 1e9, q, enc,
                       ehist)
        x_prev = x
        o = W_BASE
        span = t - math.floor(te * 1e9) / 1e9
        if t <= te:
            continue
        if span >= n_win * T:
            assert enc[o + W_VALID] == 0.0 and enc[o + W_STOP] == 1.0  # the timeout
        elif span >= 0.2 * n_win * T:
            seen.append(k)
            assert enc[o + W_VALID] == 1.0 and enc[o + W_STOP] == 1.0  # a bound: both flags
            assert enc[o + W_T1] == pytest.approx(te, abs=2e-9)
            assert enc[o + W_T2] == t
            assert enc[o + W_Z] == pytest.approx(sign * q / (2 * span), rel=1e-6)
            assert enc[o + W_RQ] == pytest.approx((q / span) ** 2 / 12, rel=1e-6)
            lo, hi = sorted((0.0, 2 * enc[o + W_Z]))
            assert lo <= sign * v0 < hi  # the true mean speed lies in the bound
        else:
            assert enc[o + W_VALID] == 0.0  # too soon after the edge: no reading
    assert seen == list(range(9, 17))  # 4.5 .. 8.0 ms: 1 ms to 5 ms after te


def test_edge_timing_reversal_gives_no_reading():
    """Two edges of opposite direction (the wheel turned back) are no period: the sample
    of the first edge after the turn has a new count but no reading; every reading on
    either side is the speed at the midpoint of its two edges."""
    q = 2 * math.pi / 4096  # 1.5e-3 rad
    v0, a = 2.0, -400.0  # turns at 5 ms, 3.3 counts out, and back
    r = readings(EDGE_TIMING, 0.0, v0, a, q, 30)
    t, z = r[:, 0], r[:, 1]
    valid = (r[:, 2] > 0) & (r[:, 5] == 0)  # the edge pairs (a bound since the last edge has
    # both flags: test_edge_timing_bound_since_the_last_edge_by_hand)
    mid = 0.5 * (r[valid, 3] + r[valid, 4])
    np.testing.assert_allclose(z[valid], v0 + a * mid, rtol=1e-4, atol=1e-6)
    assert (z[valid] > 0).any() and (z[valid] < 0).any()
    c = np.floor((v0 * t + 0.5 * a * t * t) / q)
    new_edge = np.r_[False, c[1:] != c[:-1]]
    turned = new_edge & ~valid & (t > 5e-3)
    assert turned.any() and t[turned].min() < 7e-3  # the first edge back: no period


def offset_by_quadrature(acc, times, t, t1, t2):
    """(1/(t2-t1)) int_{t1}^{t2} int_s^t a(r) dr ds for piecewise-constant a by SciPy."""
    def a_of(r):
        for j in range(1, len(times)):
            if times[j - 1] < r <= times[j]:
                return acc[j]
        return 0.0

    def inner(s):
        pts = [p for p in times if s < p < t]
        return quad(a_of, s, t, points=pts or None, limit=200)[0]

    pts = [p for p in times if t1 < p < t2]
    return quad(inner, t1, t2, points=pts or None, limit=200)[0] / (t2 - t1)


@pytest.mark.parametrize("t1_back, t2_back", [(10, 0), (3.3, 1.7), (12.2, 11.9), (0.5, 0.0)])
def test_speed_offset_is_the_double_integral_of_the_acceleration(t1_back, t2_back):
    """The filter's offset of a mean-speed reading over [t1, t2] from theta_dot(t), for
    accelerations that change every period (and none before t = 0), against SciPy's
    quadrature of (1/(t2-t1)) int_{t1}^{t2} int_s^t a; and for a constant acceleration it
    is a (t - (t1 + t2)/2): the mean of a linear speed is its midpoint value (the speed
    before t = 0 held at its value at 0)."""
    k = 11
    nh = history_rows(W, T)
    rng = np.random.default_rng(3)
    times = np.arange(k + 1) * T
    acc = rng.uniform(-50, 50, k + 1)
    acc[0] = 0.0
    ehist = np.zeros((nh, N_HIST_COLS))
    for j in range(max(0, k - nh + 1), k + 1):
        ehist[j % nh, H_T] = times[j]
        ehist[j % nh, H_A1] = acc[j]
    t = times[k]
    t1, t2 = t - t1_back * T, t - t2_back * T
    got = speed_offset(ehist, k, 0, t, t1, t2)
    np.testing.assert_allclose(got, offset_by_quadrature(acc, times, t, t1, t2), rtol=1e-7,
                               atol=1e-12)
    ehist[:, H_A1] = 7.0  # constant since t = 0: theta_dot(s) = v(t) - 7 (t - max(s, 0))
    if t2 <= 0:
        mean_s = 0.0
    elif t1 >= 0:
        mean_s = 0.5 * (t1 + t2)
    else:
        mean_s = t2 * t2 / (2 * (t2 - t1))
    np.testing.assert_allclose(speed_offset(ehist, k, 0, t, t1, t2), 7.0 * (t - mean_s),
                               rtol=1e-12)


def test_speed_offset_past_its_history_is_nan():
    """A reading older than the ring of accelerations cannot be predicted: NaN, no update."""
    nh = history_rows(W, T)
    k = 40
    ehist = np.zeros((nh, N_HIST_COLS))
    for j in range(k - nh + 1, k + 1):
        ehist[j % nh, H_T] = j * T
    assert math.isnan(speed_offset(ehist, k, 0, k * T, (k - nh - 2) * T, (k - 1) * T))


# --- the controller on a filter fed by speed readings, in both sampled loops -------------
from sheetsteer import ConfigError, on_the_fly_scenario, paper_scenario, simulate  # noqa: E402

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
SPEC = dict(final_pos_tol_mm=0.05, final_phi_tol_deg=0.05, final_steer_tol_deg=0.05)
#: the filter's acceleration noise for speed readings (see README "Sensing")
SPEED_FILTER = dict(obs_accel_sigma_rad_s2=1.0)


def truth_at_samples(res):
    """The true state at each control sample (the row of the last jump at that time)."""
    return res.x[np.searchsorted(res.t, res.estimates["t"], side="right") - 1]


@pytest.mark.parametrize("mode", ["window", "edge_timing"])
def test_python_and_compiled_loops_agree_with_speed_encoders(mode):
    """Plumbing (the facts are above): the same estimates and final state, 0.3 s."""
    sc = paper_scenario(t_end_s=0.3, encoder_speed=mode, **SPEED_FILTER, **EDGES)
    a, b = simulate(sc), simulate(sc, engine="reference")
    assert a.engine == "sampled-fast" and b.engine == "sampled-reference"
    np.testing.assert_allclose(a.estimates["estimate"], b.estimates["estimate"], atol=1e-9)
    np.testing.assert_allclose(a.x[-1], b.x[-1], atol=1e-9)


@pytest.fixture(scope="module")
def window_runs():
    kw = dict(t_end_s=0.7, encoder_speed="window", **SPEED_FILTER, **EDGES)
    return simulate(paper_scenario(**kw)), simulate(paper_scenario(obs_raw_speed=True, **kw))


def test_filter_speed_has_not_the_lag_of_the_windowed_reading(window_runs):
    """On the paper scenario's q1 (0.01-0.6 s, wheels accelerating): the windowed reading
    of the true counts, (c(t) - c(t - 5 ms)) q / 5 ms, lags the true speed by about
    a W/2 (0.030 rad/s RMS here); the filter fed by those very readings is within
    0.0043 rad/s RMS of the true speed.  Bound: a fifth of the reading's lag error."""
    res, _ = window_runs
    t = res.estimates["t"]
    x = truth_at_samples(res)
    q, n = 2 * np.pi / 65536, window_samples(W, T)
    c = q * np.floor(x[:, S.THETA1] / q)
    e_read = (c[n:] - c[:-n]) / (n * T) - x[n:, S.THETA1_DOT]
    e_filt = res.estimates["estimate"][:, S.THETA1_DOT] - x[:, S.THETA1_DOT]
    m = (t > 0.01) & (t < 0.6)
    rms_read = np.sqrt(np.mean(e_read[m[n:]] ** 2))
    rms_filt = np.sqrt(np.mean(e_filt[m] ** 2))
    assert rms_read > 0.02  # the lag is real (q1 accelerates the wheels)
    assert rms_filt < 0.2 * rms_read


def test_windowed_speed_straight_to_the_q3_servo_overshoots(window_runs):
    """The q3 wheel servo (2000/s) on a speed 2.5 ms late (half the 5 ms window):
    k L = 5 > pi/2, beyond the delay margin of a first-order loop.  Fed the reading
    itself, the wheels overshoot the 2 rad/s they are commanded to over 3-fold before q1
    takes over; on the filter's speed they reach it without overshoot (1 %)."""
    res, raw = window_runs
    peaks = []
    for r in (res, raw):
        q3 = np.array([str(getattr(m, "value", m)) == "q3" for m in r.mode])
        peaks.append(np.abs(r.x[q3][:, [S.THETA1_DOT, S.THETA2_DOT]]).max())
    assert peaks[0] <= 2.0 * 1.01
    assert peaks[1] > 3.0 * 2.0


@pytest.mark.parametrize("plant", ["rigid", "compliant"])
@pytest.mark.parametrize("mode", ["window", "edge_timing"])
def test_box_corner_ends_within_spec_on_speed_encoders(plant, mode):
    """Issue 11's target on one core-box corner (-20, 10, -5 deg), 15 s: ends within
    0.05 mm and 0.05 deg, on a filter that reads only speeds from the wheel encoders."""
    res = simulate(paper_scenario(t_end_s=15.0, x0_mm=-20.0, y0_mm=10.0, phi0_deg=-5.0,
                                  plant=plant, encoder_speed=mode, **SPEED_FILTER, **SPEC,
                                  **EDGES))
    f = res.summary()["final"]
    assert res.success
    assert abs(f["x_mm"]) <= 0.05 and abs(f["y_mm"]) <= 0.05 and abs(f["phi_deg"]) <= 0.05


# --- slip as a filter state on the compliant plant ---------------------------------------
@pytest.fixture(scope="module")
def straight_compliant():
    """A pure translation (x0 = -20 mm, y0 = phi0 = 0) on the compliant plant, 1 s."""
    return simulate(paper_scenario(t_end_s=1.0, plant="compliant", x0_mm=-20.0, y0_mm=0.0,
                                   phi0_deg=0.0, **EDGES))


def test_slip_estimate_converges_to_the_steady_creep_under_drag(straight_compliant):
    """The sheet driven straight along x against the paper path's drag D (saturated: the
    sheet moves at 6-56 mm/s >> 1 mm/s): each nip creeps by -D / (2 c_long) = -0.1 mm/s
    along x, 0 across (the balance 2 c_long s + D = 0 in the linear creep range).  The
    plant's slip is that within 0.005 mm/s over 0.1-0.5 s, and the filter's estimate,
    from edge readings and odometry alone, within 0.01 mm/s (mean over the window)."""
    res = straight_compliant
    sc = res.scenario
    creep = -sc.contact.drag_n / (2 * sc.contact.creep_long_n_per_mm_s)
    r = res.estimates
    m = (r["t"] > 0.1) & (r["t"] < 0.5)
    for key, tol in (("slip_truth", 0.005), ("slip_estimate", 0.01)):
        mean = r[key][m].mean(axis=0)  # (s_A along x, across, s_B along x, across)
        np.testing.assert_allclose(mean[[0, 2]], creep, atol=tol)
        np.testing.assert_allclose(mean[[1, 3]], 0.0, atol=tol)


def test_slip_summary_keys(straight_compliant):
    """max_slip_estimate_error_mm_s is the largest |s_hat - s| at either nip, recomputed
    here; the rigid plant has no slip states and no such key."""
    s = straight_compliant.summary()
    r = straight_compliant.estimates
    e = r["slip_estimate"] - r["slip_truth"]
    worst = max(np.hypot(e[:, 0], e[:, 1]).max(), np.hypot(e[:, 2], e[:, 3]).max())
    assert s["max_slip_estimate_error_mm_s"] == pytest.approx(worst, rel=1e-12)
    assert 0.0 < s["rms_slip_estimate_error_mm_s"] < s["max_slip_estimate_error_mm_s"]
    assert r["creep"].shape == (len(r["t"]), 3) and r["estimate"].shape[1] == N_STATE
    rigid = simulate(paper_scenario(t_end_s=0.05, **EDGES))
    assert "max_slip_estimate_error_mm_s" not in rigid.summary()
    assert "creep" not in rigid.estimates


@pytest.mark.parametrize("fly", [False, True])
def test_python_and_compiled_loops_agree_on_the_slip_estimate(fly):
    """Plumbing: the compliant plant's filter (with its creep model and states) in both
    loops, at rest and on the fly (0.1 s: the acquisition, the hand-over and the lead edge
    leaving its view)."""
    sc = (on_the_fly_scenario(500.0, timing_error_mm=0.5, t_end_s=0.1, plant="compliant",
                              **EDGES) if fly else
          paper_scenario(t_end_s=0.2, plant="compliant", **EDGES))
    a, b = simulate(sc), simulate(sc, engine="reference")
    np.testing.assert_allclose(a.estimates["estimate"], b.estimates["estimate"], atol=1e-9)
    np.testing.assert_allclose(a.estimates["creep"], b.estimates["creep"], atol=1e-9)
    np.testing.assert_allclose(a.estimates["slip_estimate"], b.estimates["slip_estimate"],
                               atol=1e-9)


@pytest.mark.parametrize("window_s, rate", [(1e-4, 2000.0), (5.2e-3, 2000.0), (5e-3, 1500.0)])
def test_a_window_that_is_not_whole_periods_is_refused(window_s, rate):
    """The counts are latched at the samples: a window of 0.2, 10.4 or 7.5 periods is
    refused with one line naming speed_window_s (5 ms at 2 kHz or 3 kHz is fine)."""
    from sheetsteer.scenario import ConfigError

    with pytest.raises(ConfigError, match="speed_window_s"):
        paper_scenario(control_rate_hz=rate, sensing="edges", encoder_speed="window",
                       speed_window_s=window_s)
    paper_scenario(control_rate_hz=3000.0, sensing="edges", encoder_speed="window")


@pytest.mark.parametrize("kw, name", [(dict(encoder_speed="window"), "encoder_speed"),
                                      (dict(encoder_speed="edge_timing", control_rate_hz=2000.0),
                                       "encoder_speed"),
                                      (dict(obs_raw_speed=True, control_rate_hz=2000.0),
                                       "obs_raw_speed")])
def test_encoder_speed_without_the_observer_is_refused(kw, name):
    """Under sensing = 'ideal' nothing reads the encoders' speed: a run that silently
    ignored --encoder-speed would look like one that used it."""
    with pytest.raises(ConfigError, match=name):
        paper_scenario(**kw)


def test_edge_timing_timeout_from_the_quantum_by_hand():
    """The default timeout: the fewest 0.5 ms periods with q/W <= 0.2 x 0.01 rad/s.
    65,536 counts: q = 9.587e-5 rad, q / (0.002 x 0.0005) = 95.87 -> 96 periods (48 ms,
    q/W = 0.0019974 rad/s, against 0.0192 rad/s at the 5 ms window); 4,096 counts: 1534
    periods; a coarse limit never goes below the window; a given timeout is rounded up."""
    from sheetsteer.sensing.encoders import timing_timeout_samples

    n = timing_timeout_samples(65536, 0.005, 0.0, 0.0005, 0.01)
    assert n == 96
    assert 2 * math.pi / 65536 / (n * 0.0005) == pytest.approx(0.0019974, rel=1e-4)
    assert timing_timeout_samples(4096, 0.005, 0.0, 0.0005, 0.01) == 1534
    assert timing_timeout_samples(65536, 0.005, 0.0, 0.0005, 1.0) == 10
    assert timing_timeout_samples(65536, 0.005, 0.0101, 0.0005, 0.01) == 21


@pytest.mark.slow
@pytest.mark.parametrize("plant, obs", [("rigid", "ekf"), ("rigid", "luenberger"),
                                        ("compliant", "luenberger"), ("compliant", "ekf")])
def test_edge_timing_paper_scenario_converges_and_stays(plant, obs):
    """edge_timing at the default timeout (48 ms from the quantum) converges on the paper
    scenario, and t_converged_s is the same at t_end 12 and 20 s (at the 5 ms timeout it
    converged only in the run's last samples: 11.949 s, rigid EKF).  The compliant EKF
    held only with the bound since the last edge (without it: 6.62 s at 12, 19.94 s at
    20; docs/guide/sensing.md, "Faults and their limits")."""
    from sheetsteer import paper_scenario, simulate

    kw = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True, plant=plant,
              observer=obs, encoder_speed="edge_timing")
    a = simulate(paper_scenario(t_end_s=12.0, **kw)).summary()
    b = simulate(paper_scenario(t_end_s=20.0, **kw)).summary()
    assert a["converged"] and b["converged"]
    assert a["t_converged_s"] <= 6.0
    assert b["t_converged_s"] == pytest.approx(a["t_converged_s"], abs=1e-9)
