"""Tests written against the survivors of the sensing package's mutation sample
(docs/mutation.md), each against an independent fact: the analytic angle of a wheel
under a constant acceleration, a constant-speed wheel on a dyadic time grid (every
figure exact in binary), and the noise draws of the documented seed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.encoders import (
    EDGE_TIMING,
    N_ENC,
    N_HIST_COLS,
    W_BASE,
    W_STOP,
    W_T1,
    W_T2,
    W_VALID,
    W_Z,
    history_rows,
    speed_readings,
    window_samples,
)
from sheetsteer.sensing.measurement import (
    N_NOISE,
    SensorParams,
    Sensors,
    measure_kernel,
    pack_sensors,
    quantize,
)


def _edge_readings(th0, v0, a, q, n_ticks, period, window, f_timer):
    """speed_readings in edge-timing mode over n_ticks samples of a wheel pair at angle
    th0 + v0 t + a t^2 / 2; rows (t, z, valid, t1, t2, stop) of wheel 1."""
    n_win = window_samples(window, period)
    enc, ehist = np.zeros(N_ENC), np.zeros((history_rows(window, period), N_HIST_COLS))

    def state(t):
        x = np.zeros(N_STATE)
        x[S.THETA1] = x[S.THETA2] = th0 + v0 * t + 0.5 * a * t * t
        x[S.THETA1_DOT] = x[S.THETA2_DOT] = v0 + a * t
        return x

    out, x_prev = [], state(0.0)
    for k in range(n_ticks):
        t = k * period
        x = state(t)
        speed_readings(k, (k - 1) * period, t, x_prev, x, EDGE_TIMING, n_win, period,
                       f_timer, q, enc, ehist)
        o = W_BASE
        out.append((t, enc[o + W_Z], enc[o + W_VALID], enc[o + W_T1], enc[o + W_T2],
                    enc[o + W_STOP]))
        x_prev = x
    return np.array(out)


def test_two_count_edges_in_one_period_give_the_speed_between_them():
    """A sample period in which the angle crosses two count boundaries (the count steps
    by 2, from the analytic angle) has both edges inside it: a reading, the mean speed
    between them, v0 + a * (t1 + t2) / 2 under a constant acceleration, from two edges on
    count boundaries one count apart (1 GHz timer: ~1e-5 relative)."""
    q, period = 2 * math.pi / 8192, 5e-4
    v0, a = 1.0, 50.0
    th = lambda s: v0 * s + 0.5 * a * s * s  # noqa: E731 - the analytic angle
    r = _edge_readings(0.0, v0, a, q, 40, period, 5e-3, 1e9)
    counts = np.array([math.floor(th(k * period) / q) for k in range(40)])
    double = np.flatnonzero(np.diff(counts) == 2) + 1  # samples whose period saw 2 edges
    assert len(double) >= 2  # the case exists in this run (hand count: k = 31 and 36)
    t1, t2 = r[double, 3], r[double, 4]
    assert np.all(r[double, 2] == 1.0)
    assert np.all(t1 > r[double, 0] - period) and np.all(t2 <= r[double, 0])  # both inside
    np.testing.assert_allclose(r[double, 1], v0 + a * 0.5 * (t1 + t2), rtol=1e-5)
    np.testing.assert_allclose(th(t2) - th(t1), q, rtol=1e-4)


def test_an_edge_period_of_exactly_the_timeout_is_read():
    """The capture timer times out only *after* the window W: a wheel at one count per W
    exactly is read, at its speed q / W.  Everything is dyadic (T = 2^-11 s, W = 8 T,
    a 2^14 Hz timer) and the edges fall half a tick after a tick, so the latched edge
    times are exact and W apart to the bit."""
    period, window, f_timer = 2.0 ** -11, 2.0 ** -8, 2.0 ** 14
    q = 2 * math.pi / 4096
    v = q / window
    # edges (angle on a count boundary) at t = W/2 + n W + half a tick
    th0 = -v * (window / 2 + 0.5 / f_timer)
    r = _edge_readings(th0, v, 0.0, q, 40, period, window, f_timer)
    valid = (r[:, 2] > 0) & (r[:, 5] == 0)  # edge readings, not the bounds between edges
    assert valid.sum() >= 3  # a reading at every edge after the first (edges at 4.5, 12.5, ...)
    np.testing.assert_array_equal(r[valid, 4] - r[valid, 3], window)
    np.testing.assert_allclose(r[valid, 1], v, rtol=1e-12)
    # between edges, from W/5 after an edge, the bound since it: the midpoint q / (2 span)
    # of [0, q / span), span = t - te from the latched edge time te (going up)
    bound = (r[:, 2] > 0) & (r[:, 5] == 1)
    assert bound.sum() >= 3
    span = r[bound, 4] - r[bound, 3]
    np.testing.assert_array_equal(r[bound, 4], r[bound, 0])
    assert np.all(span >= window / 5) and np.all(span <= window)  # timeout only after W
    np.testing.assert_allclose(r[bound, 1], 0.5 * q / span, rtol=1e-12)


def test_noise_off_reads_the_truth_whatever_the_draws():
    """Without sensor noise the kernel reads the true state (quantized), even when handed
    nonzero draws (the compiled loop hands it its own buffer): the noise flag gates them."""
    p = SensorParams(sensor_noise=False, sigma_pos_um=50.0, sigma_wheel_rad_s=0.5)
    sp = pack_sensors(p)
    x = np.zeros(N_STATE)
    x[S.X], x[S.Y], x[S.THETA1_DOT] = 12.0, -3.0, 2.0
    out = np.empty(N_STATE)
    measure_kernel(0, 0.0, x, np.ones(N_NOISE), sp, np.zeros((1, N_STATE)),
                   np.zeros(N_STATE), np.zeros(1), out)
    assert out[S.X] == quantize(12.0, 1e-3 * p.pos_resolution_um)
    assert out[S.Y] == quantize(-3.0, 1e-3 * p.pos_resolution_um)
    speed_q = 2 * math.pi / (p.encoder_counts_per_rev * p.speed_window_s)
    assert abs(out[S.THETA1_DOT] - 2.0) <= speed_q / 2


def test_successive_measurements_read_successive_noise_draws():
    """Sample k of a noisy run reads row k of the seed's standard normals (drawn here by
    hand from default_rng(SeedSequence(seed))): x + sigma_pos * draw[k, 0], within half
    the 0.5 um position quantum; sigma 50 um makes a wrong row obvious."""
    p = SensorParams(sensor_noise=True, sigma_pos_um=50.0, sensor_seed=7)
    draws = np.random.default_rng(np.random.SeedSequence(7)).standard_normal((5, 7))
    sensors = Sensors(p, 5e-4, 5)
    x = np.zeros(N_STATE)
    x[S.X], x[S.Y] = 10.0, 1.0
    for k in range(4):
        y = sensors.measure(k * 5e-4, x)
        assert abs(y[S.X] - (10.0 + 0.05 * draws[k, 0])) <= 0.5 * 5e-4 + 1e-12
        assert abs(y[S.Y] - (1.0 + 0.05 * draws[k, 1])) <= 0.5 * 5e-4 + 1e-12


def test_a_sheet_whose_corner_is_on_the_line_reaches_it():
    """The sheet is a closed rectangle: at phi = 0 a side sensor's line at x_line is
    reached when the sheet's front edge x + L/2 is at x_line exactly (along = x_line - x
    = L/2: exact in binary for the A4 sheet's 148.5 mm), as it is 0.5 mm further in; a
    sheet 0.5 mm short of the line leaves it clear (all background)."""
    from sheetsteer.sensing.edge_sensors import SensingParams, edge_view, pack_sensing

    p = SensingParams()
    ep = pack_sensing(p, 297.0, 210.0, 0.0, False)
    x_line, y = p.side_sensor_x1_mm, p.side_sensor_y_mm + 105.0 - 1.0  # edge 1 mm below
    assert edge_view(ep, 0, 0.0, x_line - 148.0, y, 0.0) == 1.0  # covered, inside
    assert edge_view(ep, 0, 0.0, x_line - 148.5, y, 0.0) == 1.0  # the corner on the line
    assert edge_view(ep, 0, 0.0, x_line - 149.0, y, 0.0) == -1.0  # short of the line


# --- the kernels decorated @jitable(refcount=False), mutated since the third session ---------
def test_a_fault_window_blinds_the_faulty_sensor_only():
    from sheetsteer.scenario import paper_scenario as _paper
    from sheetsteer.sensing.edge_sensors import N_EDGE, edge_view, pack_sensing

    # sensor 1 (index 0) faulty from 0.1 s for 0.2 s
    sc = _paper(sensing="edges", control_rate_hz=2000.0, edge_fault_sensor=1,
                edge_fault_at_s=0.1, edge_fault_for_s=0.2)
    ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm, sc.x_target_mm,
                      False)
    pose = (sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg))
    assert edge_view(ep, 0, 0.15, *pose) == 0.0  # in its window: unknown
    assert edge_view(ep, 0, 0.35, *pose) in (-1.0, 1.0)  # after it: sees again
    for j in range(1, N_EDGE):  # the others see as before the window
        assert edge_view(ep, j, 0.15, *pose) == edge_view(ep, j, 0.05, *pose) != 0.0


def test_the_steering_encoders_quantum_is_their_resolution():
    from sheetsteer.sensing.measurement import P_Q_STEER, SensorParams, pack_sensors

    for mdeg in (1.0, 10.0, 0.5):  # a count of steer_resolution_mdeg millidegrees
        q = pack_sensors(SensorParams(steer_resolution_mdeg=mdeg))[P_Q_STEER]
        assert q == pytest.approx(math.radians(mdeg / 1000.0), rel=1e-15)


def test_a_fault_window_of_a_quarter_second_holds_a_quarter_second_of_samples():
    """The fault acts from ``edge_fault_at_s`` for ``edge_fault_for_s``: the window
    [at, at + for) holds for x rate samples, its end the first instant after it.  At 2048
    samples/s (times k / 2048, exact in binary) a window from 0.5 s for 0.25 s holds 512,
    k = 1024 .. 1535."""
    from sheetsteer.sensing.edge_sensors import SensingParams, fault_on, pack_sensing

    ep = pack_sensing(SensingParams(sensing="edges", edge_fault="stuck", edge_fault_sensor=1,
                                    edge_fault_at_s=0.5, edge_fault_for_s=0.25),
                      297.0, 210.0, 0.0, False)
    on = [k for k in range(4096) if fault_on(ep, k / 2048.0)]
    assert on == list(range(1024, 1536))
    assert not fault_on(ep, 0.75) and fault_on(ep, 0.5)
