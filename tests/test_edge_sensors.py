"""Edge sensors: the derived crossing geometry against hand calculations, the reading
rules (no reading is NaN with flag 0, not zero), pixels, line rate, faults, blackout, and
the layout check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import ConfigError, on_the_fly_scenario, paper_scenario
from sheetsteer.model import symbolic
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    EdgeReadings,
    LayoutError,
    SensingParams,
    check_layout,
    edge_crossing,
    edge_readings,
    edge_visible,
    max_scans,
    pack_sensing,
    predicted_reading,
    reading_variance,
)

L, W = 297.0, 210.0


def pack(noise=False, **kw):
    return pack_sensing(SensingParams(**kw), L, W, 0.0, noise)


def corners(x, y, phi):
    """The sheet's four corners in the world, by a plain rotation matrix (independent)."""
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    local = {"lead_left": (L / 2, W / 2), "lead_right": (L / 2, -W / 2),
             "trail_right": (-L / 2, -W / 2)}
    return {k: np.array([x, y]) + rot @ np.array(v) for k, v in local.items()}


def crossing_by_interpolation(p, q, axis, value):
    """Where the segment p-q crosses the line coordinate[axis] = value: the other coordinate."""
    a = (value - p[axis]) / (q[axis] - p[axis])
    return p + a * (q - p)


def test_phi_zero_crossings_by_hand():
    ep = pack()
    # at phi = 0 the lower side edge is the line y - 105 and the lead edge x + 148.5
    for x, y in ((0.0, 0.0), (3.0, 2.0), (-7.5, -4.25)):
        assert edge_crossing(ep, 0, x, y, 0.0)[0] == pytest.approx(y - 105.0, abs=1e-12)
        assert edge_crossing(ep, 1, x, y, 0.0)[0] == pytest.approx(y - 105.0, abs=1e-12)
        assert edge_crossing(ep, 2, x, y, 0.0)[0] == pytest.approx(x + 148.5, abs=1e-12)
        # along the edge: the side sensor at x = -100 meets it at u = -100 - x
        assert edge_crossing(ep, 0, x, y, 0.0)[1] == pytest.approx(-100.0 - x, abs=1e-12)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 4.0), (-10.0, 10.0, 4.0), (20.0, -10.0, -5.0),
                                  (3.0, 7.0, 12.0)])
def test_rotated_crossings_by_trigonometry(pose):
    x, y, phi = pose[0], pose[1], math.radians(pose[2])
    ep = pack()
    cs = corners(x, y, phi)
    for i, xs in ((0, -100.0), (1, 100.0)):
        want = crossing_by_interpolation(cs["trail_right"], cs["lead_right"], 0, xs)
        assert edge_crossing(ep, i, x, y, phi)[0] == pytest.approx(want[1], abs=1e-9)
    want = crossing_by_interpolation(cs["lead_right"], cs["lead_left"], 1, 0.0)
    assert edge_crossing(ep, 2, x, y, phi)[0] == pytest.approx(want[0], abs=1e-9)


def test_jacobians_are_the_derivatives_of_the_crossings():
    """The generated Jacobians against central differences of the generated crossings."""
    from sheetsteer.model import _generated as gen

    args = (4.0, -3.0, 0.07, 100.0, 105.0)
    for fn, jac in ((gen.side_edge_crossing, gen.side_edge_jacobian),
                    (gen.lead_edge_crossing, gen.lead_edge_jacobian)):
        for k in range(3):
            hp, hm = list(args), list(args)
            step = 1e-6
            hp[k] += step
            hm[k] -= step
            fd = (fn(*hp)[0] - fn(*hm)[0]) / (2 * step)
            assert jac(*args)[k] == pytest.approx(fd, rel=1e-6, abs=1e-8)
    assert symbolic.side_edge_crossing().shape == (2, 1)


def test_visibility_field_of_view_and_sheet():
    ep = pack()
    assert all(edge_visible(ep, i, 0.0, 0.0, 0.0) for i in range(N_EDGE))
    # side view -125..-85: y = 20.5 puts the edge at -84.5, out of view
    assert not edge_visible(ep, 0, 0.0, 20.5, 0.0)
    assert edge_visible(ep, 0, 0.0, 19.5, 0.0)
    # the sheet far downstream: its trailing edge passes x = -100, the edge leaves side1
    assert not edge_visible(ep, 0, 50.0, 0.0, 0.0) and edge_visible(ep, 1, 50.0, 0.0, 0.0)


def readings(ep, x_prev, x_now, k=1, t_prev=0.0, t=0.0005, noise=None, held=None):
    nk = np.zeros((N_EDGE, 4)) if noise is None else noise
    held = np.full(N_EDGE, np.nan) if held is None else held
    rd = EdgeReadings(*(np.zeros(N_EDGE) for _ in range(4)), held)
    edge_readings(k, t_prev, t, np.asarray(x_prev, float), np.asarray(x_now, float), nk, ep, rd)
    return rd.value, rd.valid, rd.tau, rd.nscan


def test_no_reading_is_nan_with_flag_zero_and_zero_is_a_reading():
    # side sensors centred at y = 0: a sheet at y = 105 puts the edge exactly at 0.0 mm
    ep = pack(side_sensor_y_mm=0.0, lead_sensor_offset_mm=0.0)
    x = [0.0, 105.0, 0.0]
    val, valid, _, _ = readings(ep, x, x, k=0, t=0.0)
    assert valid[0] == 1.0 and val[0] == pytest.approx(0.005)  # the centre of pixel [0, 10 um)
    x_far = [0.0, 140.0, 0.0]  # edge at +35: out of the 40 mm view
    val, valid, _, _ = readings(ep, x_far, x_far, k=0, t=0.0)
    assert valid[0] == 0.0 and math.isnan(val[0])


def test_pixel_quantization_and_scan_average():
    ep = pack()
    x = [0.0, 0.00123, 0.0]  # edge at -104.99877 mm
    val, valid, tau, nscan = readings(ep, x, x)
    assert nscan[0] == 2  # 5 kHz scans at 0.2 and 0.4 ms in (0, 0.5 ms]
    true = 0.00123 - 105.0
    assert abs(val[0] - true) <= 0.005 + 1e-12
    pixels = (val[0] + 125.0) / 0.01 - 0.5  # a pixel centre: a whole number of pixels
    assert abs(pixels - round(pixels)) <= 1e-6
    assert tau[0] == pytest.approx(0.0005 - 0.0003)  # the mean scan time is 0.3 ms


def test_line_rate_counts_the_scans():
    ep = pack()
    counts = [readings(ep, [0, 0, 0], [0, 0, 0], k=k, t_prev=(k - 1) * 5e-4, t=k * 5e-4)[3][0]
              for k in range(1, 7)]
    assert counts == [2, 3, 2, 3, 2, 3]  # 5 scans per ms
    slow = pack(edge_line_rate_hz=1000.0)
    got = [readings(slow, [0, 0, 0], [0, 0, 0], k=k, t_prev=(k - 1) * 5e-4, t=k * 5e-4)[1][0]
           for k in range(1, 7)]
    assert got == [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]  # a 1 kHz sensor reads every other sample
    assert max_scans(SensingParams(), 5e-4) == 3


def test_noise_dithers_the_pixels():
    """With half a pixel of noise the mean of many scans resolves far below the pitch."""
    ep = pack(noise=True)
    rng = np.random.default_rng(3)
    x = [0.0, 0.00123, 0.0]
    vals = [readings(ep, x, x, noise=rng.standard_normal((N_EDGE, 4)))[0][0]
            for _ in range(4000)]
    assert np.mean(vals) == pytest.approx(0.00123 - 105.0, abs=0.0005)


@pytest.mark.parametrize("fault", ["blocked", "stuck", "biased"])
def test_faults(fault):
    ep = pack(edge_fault_sensor=2, edge_fault=fault, edge_fault_at_s=0.001,
              edge_fault_for_s=0.001)
    held = np.full(N_EDGE, np.nan)
    before = readings(ep, [0, 0.1, 0], [0, 0.1, 0], k=1, t_prev=0.0, t=0.0005, held=held)
    during = readings(ep, [0, 0.3, 0], [0, 0.3, 0], k=3, t_prev=0.001, t=0.0015, held=held)
    after = readings(ep, [0, 0.3, 0], [0, 0.3, 0], k=5, t_prev=0.002, t=0.0025, held=held)
    assert before[1][1] == 1.0 and after[1][1] == 1.0
    assert after[0][1] == pytest.approx(0.3 - 105.0, abs=0.005)
    assert during[1][0] == 1.0 and during[0][0] == pytest.approx(0.3 - 105, abs=0.005)
    if fault == "blocked":
        assert during[1][1] == 0.0 and math.isnan(during[0][1])
    elif fault == "stuck":
        assert during[1][1] == 1.0 and during[0][1] == before[0][1]
    else:
        assert during[0][1] == pytest.approx(0.3 - 105.0 + 0.05, abs=0.005)


def test_blackout_silences_every_sheet_sensor():
    ep = pack(sheet_sensor_blackout_at_s=0.001, sheet_sensor_blackout_for_s=0.001)
    x = [0.0, 0.0, 0.0]
    assert readings(ep, x, x, k=1, t_prev=0.0, t=0.0005)[1].tolist() == [1.0, 1.0, 1.0]
    v, valid, _, _ = readings(ep, x, x, k=3, t_prev=0.001, t=0.0015)
    assert valid.tolist() == [0.0, 0.0, 0.0] and np.isnan(v).all()
    assert readings(ep, x, x, k=4, t_prev=0.0015, t=0.002)[1].tolist() == [1.0, 1.0, 1.0]


def test_layout_check_accepts_the_defaults_and_refuses_the_blind():
    check_layout(pack(), -10.0, 10.0, math.radians(4.0))
    for x0 in (-20.0, 20.0):  # every core-box corner: one side sensor may be out of view
        for y0 in (-10.0, 10.0):
            for p0 in (-5.0, 5.0):
                check_layout(pack(), x0, y0, math.radians(p0))
    with pytest.raises(LayoutError, match="side1.*side2"):
        check_layout(pack(side_sensor_y_mm=-150.0), 0.0, 0.0, 0.0)
    with pytest.raises(LayoutError, match="out of view: lead"):
        check_layout(pack(lead_sensor_offset_mm=80.0), 0.0, 0.0, 0.0)


def test_one_side_sensor_with_motion_observes_but_not_at_rest():
    """Under one side sensor the skew shows only as the reading drifts with x."""
    ep = pack(side_sensor_x2_mm=400.0)  # side2 beyond the sheet
    check_layout(ep, 0.0, 0.0, 0.0, travel_mm=1.0)
    with pytest.raises(LayoutError):
        check_layout(ep, 0.0, 0.0, 0.0, travel_mm=0.0)


def test_scenario_refuses_a_blind_layout_and_edges_without_rate():
    with pytest.raises(ConfigError, match="cannot observe the pose"):
        paper_scenario(control_rate_hz=2000.0, sensing="edges", side_fov_mm=2.0)
    with pytest.raises(ConfigError, match="control_rate_hz"):
        paper_scenario(sensing="edges")
    on_the_fly_scenario(500.0, timing_error_mm=0.5, control_rate_hz=2000.0, sensing="edges")


@pytest.mark.parametrize("kw,name", [
    (dict(sensing="cis"), "sensing"),
    (dict(edge_fault="smudged"), "edge_fault"),
    (dict(side_fov_mm=0.0), "side_fov_mm"),
    (dict(edge_pixel_um=-1.0), "edge_pixel_um"),
    (dict(edge_noise_um=float("nan")), "edge_noise_um"),
    (dict(edge_line_rate_hz=0.0), "edge_line_rate_hz"),
    (dict(edge_fault_sensor=4), "edge_fault_sensor"),
    (dict(side_sensor_x2_mm=-100.0), "side_sensor_x2_mm"),
    (dict(sheet_sensor_blackout_for_s=-0.01), "sheet_sensor_blackout_for_s"),
    (dict(obs_gate_sigma=-1.0), "obs_gate_sigma"),
    (dict(obs_acquire_iterations=0), "obs_acquire_iterations"),
    (dict(obs_acquire_handover_mm=0.0), "obs_acquire_handover_mm"),
])
def test_bad_sensing_parameters_name_themselves(kw, name):
    with pytest.raises(ConfigError, match=name) as err:
        paper_scenario(control_rate_hz=2000.0, **kw)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("i", range(N_EDGE))
def test_a_readings_prediction_is_the_crossing_where_the_pose_was_at_its_age(i):
    """predicted_reading: the crossing of the pose moved back along its twist by the age,
    to first order: the gap to the exact crossing at (x, y, phi) - tau tw shrinks as tau^2
    (a quarter when tau halves); and J P J^T + rv against numpy."""
    ep, pose, tw = pack(), (1.5, -2.0, math.radians(1.2)), (400.0, 30.0, 0.4)

    def gap(tau):
        pred, _ = predicted_reading(ep, i, *pose, tw, tau)
        back = [q - tau * v for q, v in zip(pose, tw, strict=True)]
        return abs(pred - edge_crossing(ep, i, *back)[0])

    assert gap(0.0) == 0.0
    g1, g2 = gap(2e-3), gap(1e-3)
    assert g1 > 0.0 and g2 / g1 == pytest.approx(0.25, rel=0.02)
    _, jac = predicted_reading(ep, i, *pose, tw, 1e-3)
    p = np.array([[4.0, 0.5, 0.01], [0.5, 2.0, -0.02], [0.01, -0.02, 3e-4]])
    j = np.array(jac)
    assert reading_variance(jac, p, 0.7) == pytest.approx(j @ p @ j + 0.7, rel=1e-14)
