"""The acquisition's batch solve against independent facts: the odometry frame's constancy
under the generated kinematics, a known pose recovered from exact readings under one side
sensor as the sheet moves (and not from one pose: rank 2), the negative information of a
sensor without an edge, the merging of readings; and (slow) the four box corners that start
with a side edge out of view, and on-the-fly registration."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.estimation import acquisition as acq_mod
from sheetsteer.estimation.acquisition import (
    A_COV,
    A_DPHI,
    A_DX,
    A_DY,
    A_N,
    A_VIEW,
    ACQ_CAPACITY,
    B_OX,
    B_W,
    B_Z,
    N_ACQ,
    N_BUF_COLS,
)
from sheetsteer.model import _generated as gen
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    SensingParams,
    edge_crossing,
    edge_jacobian,
    edge_view,
    edge_visible,
    pack_sensing,
)

EP = pack_sensing(SensingParams(), 297.0, 210.0, 0.0, False)
CORNER = (20.0, 10.0, math.radians(-5.0))  # side1 (x = -100 mm) sees no edge at the start
P0 = (20.0 ** 2, 20.0 ** 2, math.radians(5.0) ** 2)


def batch(readings, views=None, w=1e12, iterations=20):
    """The batch over (sensor, value, odometry pose) readings, from D = 0 with prior P0."""
    acq, buf = np.zeros(N_ACQ), np.zeros((ACQ_CAPACITY, N_BUF_COLS))
    acq_mod.start(acq, *P0)
    for i, z, o in readings:
        acq_mod.push(acq, buf, i, z, w, *o, 0.0, 0.0, 148.5)
    if views is not None:
        o, v = views
        acq[A_VIEW:A_VIEW + N_EDGE] = v
        acq_mod.set_bounds(acq, EP, np.array([0.0 if vi != 0 else 1.0 for vi in v]), *o, w)
    nmat, g, step = np.zeros((3, 3)), np.zeros(3), np.zeros(3)
    assert acq_mod.solve(acq, buf, EP, iterations, nmat, g, step)
    return acq, buf


def moved(pose, s):
    return (pose[0] + s, pose[1], pose[2])


def test_compose_and_inverse():
    a = (3.0, -2.0, 0.3)
    ai = acq_mod.inverse(*a)
    np.testing.assert_allclose(acq_mod.compose(*a, *ai), (0.0, 0.0, 0.0), atol=1e-15)
    # a * b moves b's origin by a's rotation and translation
    b = (1.0, 0.0, 0.1)
    x, y, phi = acq_mod.compose(*a, *b)
    assert (x, y, phi) == pytest.approx((3.0 + math.cos(0.3), -2.0 + math.sin(0.3), 0.4))


def test_odometry_frame_is_constant_under_the_generated_kinematics():
    """The premise of the batch: two sheets at different poses driven by the same wheels
    through the generated twist (17)-(19) move by the same world rigid motion, so
    o^-1 * true stays constant (RK4, 2000 steps of 0.5 ms, 1e-9)."""
    def rk4(pose, wheels, h):
        def f(p):
            return np.array(gen.sheet_twist(*p, *wheels, 10.0, 50.0))
        k1 = f(pose)
        k2 = f(pose + 0.5 * h * k1)
        k3 = f(pose + 0.5 * h * k2)
        k4 = f(pose + h * k3)
        return pose + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    true, odo = np.array(CORNER), np.zeros(3)
    d0 = acq_mod.compose(*acq_mod.inverse(*odo), *true)
    for k in range(2000):
        t = k * 5e-4
        wheels = (3.0 + math.sin(5 * t), 2.5, math.radians(4.0) * math.cos(3 * t),
                  math.radians(-2.0))
        true, odo = rk4(true, wheels, 5e-4), rk4(odo, wheels, 5e-4)
    d1 = acq_mod.compose(*acq_mod.inverse(*odo), *true)
    assert abs(odo[0]) > 5.0 and abs(odo[2]) > 1e-3  # it moved and turned
    np.testing.assert_allclose(d1, d0, atol=1e-9)


def exact_readings(travel_mm, n):
    """Exact readings of the visible sensors at n poses over ``travel_mm`` of travel in -x
    (odometry from the nominal pose 0)."""
    out = []
    for s in np.linspace(0.0, -travel_mm, n):
        true = moved(CORNER, s)
        for i in range(N_EDGE):
            if edge_visible(EP, i, *true):
                out.append((i, edge_crossing(EP, i, *true)[0], (s, 0.0, 0.0)))
    return out


def test_batch_recovers_a_known_pose_under_one_side_sensor_as_the_sheet_moves():
    """From 20 mm, 10 mm and 5 deg off, under side2 and the lead sensor only: exact readings
    over 5 mm of travel fix the pose (1e-7 mm, 1e-9 rad); the readings of one pose do not,
    their information has rank 2 and y keeps over 1 mm of uncertainty."""
    assert not edge_visible(EP, 0, *CORNER) and edge_visible(EP, 1, *CORNER)
    acq, _ = batch(exact_readings(5.0, 11))
    np.testing.assert_allclose(acq[[A_DX, A_DY]], CORNER[:2], atol=1e-7)
    assert abs(acq[A_DPHI] - CORNER[2]) < 1e-9
    one = exact_readings(0.0, 1)
    rows = [edge_jacobian(EP, i, *CORNER) for i, _, _ in one]
    assert len(rows) == 2 and np.linalg.matrix_rank(np.array(rows)) == 2
    acq1, _ = batch(one)
    assert math.sqrt(acq1[A_COV + 4]) > 1.0


def test_a_clear_view_bounds_the_unobservable_pose():
    """At the single start pose, side1 sees its view all background: its edge lies above
    the view (-85 mm).  Bounded there, the batch puts that crossing at the end of the view
    and y within 0.2 mm (without the bound: over 1 mm off); its covariance is that of the
    readings alone (the bound is no measurement): y still over 1 mm of sigma."""
    assert edge_view(EP, 0, 0.0, *CORNER) == -1.0
    assert edge_crossing(EP, 0, *CORNER)[0] > -85.0
    one = exact_readings(0.0, 1)
    free, _ = batch(one)
    bounded, _ = batch(one, views=((0.0, 0.0, 0.0), np.array([-1.0, 0.0, 0.0])))
    est = bounded[[A_DX, A_DY, A_DPHI]]
    assert edge_crossing(EP, 0, *est)[0] == pytest.approx(-85.0, abs=1e-6)
    assert abs(est[1] - CORNER[1]) < 0.2 < 1.0 < abs(free[A_DY] - CORNER[1])
    assert math.sqrt(bounded[A_COV + 4]) > 1.0


def test_edge_view_covered_clear_and_unknown():
    """A side edge below the view: all sheet (1); above it: all background (-1); the lead
    edge beyond the view: the sheet covers it (1); a blackout: unknown (0)."""
    assert edge_view(EP, 1, 0.0, 0.0, -30.0, 0.0) == 1.0
    assert edge_view(EP, 1, 0.0, 0.0, 30.0, 0.0) == -1.0
    assert edge_view(EP, 2, 0.0, 40.0, 0.0, 0.0) == 1.0
    assert edge_view(EP, 2, 0.0, -40.0, 0.0, 0.0) == -1.0
    black = pack_sensing(SensingParams(sheet_sensor_blackout_at_s=0.0,
                                       sheet_sensor_blackout_for_s=1.0), 297.0, 210.0, 0.0,
                         False)
    assert edge_view(black, 1, 0.5, 0.0, -30.0, 0.0) == 0.0


def test_readings_within_a_bin_merge_into_their_weighted_mean():
    acq, buf = np.zeros(N_ACQ), np.zeros((ACQ_CAPACITY, N_BUF_COLS))
    acq_mod.start(acq, *P0)
    acq_mod.push(acq, buf, 1, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.25, 148.5)
    acq_mod.push(acq, buf, 1, 4.0, 3.0, 0.2, 0.0, 0.0, 0.0, 0.25, 148.5)  # 0.2 mm: merged
    assert acq[A_N] == 1
    assert buf[0, B_Z] == pytest.approx(3.25) and buf[0, B_W] == 4.0
    assert buf[0, B_OX] == pytest.approx(0.15)
    acq_mod.push(acq, buf, 1, 2.0, 1.0, 0.5, 0.0, 0.0, 0.0, 0.25, 148.5)  # 0.35 mm on: new
    acq_mod.push(acq, buf, 2, 2.0, 1.0, 0.5, 0.0, 0.0, 0.0, 0.25, 148.5)  # another sensor: new
    assert acq[A_N] == 3


EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
SPEC = dict(final_pos_tol_mm=0.05, final_phi_tol_deg=0.05, final_steer_tol_deg=0.05)
#: the box corners where one side edge starts out of its sensor's view
CORNERS_OUT = [(-20.0, -10.0, -5.0), (-20.0, 10.0, 5.0), (20.0, -10.0, 5.0),
               (20.0, 10.0, -5.0)]


@pytest.mark.slow
@pytest.mark.parametrize("x0,y0,p0", CORNERS_OUT)
def test_box_corner_with_a_side_edge_out_of_view(x0, y0, p0):
    """The start cannot fix the pose (one side sensor sees nothing).  While the recorded
    sigmas exceed the hand-over bounds (0.01 mm, 0.01 deg) the acquisition stays
    consistent axis by axis (every error within 4 sigma); it hands over within 0.15 s
    (measured 0.032-0.135 s); from then on the issue's estimation targets hold (y <= 5 um
    RMS, <= 20 um max, phi <= 0.005 deg RMS) with a consistent NEES (at most 0.5 % of
    samples beyond the 99.9 % point of chi2(3)), and the run ends within 0.05 mm /
    0.05 deg.  Over the whole run the targets are missed: see the README."""
    res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=15.0, **SPEC,
                                  **EDGES))
    r = res.estimates
    assert not r["seen"][0].all()
    err, sig, t = r["estimate"][:, :3] - r["truth"], r["sigma"], r["t"]
    fixed = (sig[:, 0] <= 0.01) & (sig[:, 1] <= 0.01) & (sig[:, 2] <= math.radians(0.01))
    assert fixed.any() and not fixed[0]
    after = t >= t[np.argmax(fixed)]
    assert t[np.argmax(fixed)] <= 0.15
    assert np.all(np.abs(err[~after]) <= 4 * sig[~after])
    ey, ephi = err[after, 1], np.degrees(err[after, 2])
    assert np.sqrt(np.mean(ey ** 2)) <= 0.005 and np.abs(ey).max() <= 0.020
    assert np.sqrt(np.mean(ephi ** 2)) <= 0.005
    nees = np.einsum("ki,kij,kj->k", err[after], np.linalg.inv(r["cov"][after]), err[after])
    assert np.mean(nees > 16.27) <= 0.005
    f = res.summary()["final"]
    assert res.success and abs(f["x_mm"]) <= 0.05 and abs(f["y_mm"]) <= 0.05
    assert abs(f["phi_deg"]) <= 0.05


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["rigid", "compliant"])
def test_on_the_fly_registers_within_300_mm(plant):
    """Issue 11's target: at 500 mm/s with 5 mm / 2 deg of error and +-0.5 mm of timing,
    every corner registers to 0.05 mm / 0.05 deg within 300 mm of travel, and ends with
    y, phi and the timing error x - (x_T + v t) within 0.05 mm / 0.05 deg (on the
    compliant plant x is dead-reckoned for the last 0.46 s, through the filter's creep
    model: the timing error was 31-53 um without it, 21-25 um with it)."""
    for y0, p0, te in itertools.product((-5.0, 5.0), (-2.0, 2.0), (-0.5, 0.5)):
        res = simulate(on_the_fly_scenario(500.0, timing_error_mm=te, y0_mm=y0, phi0_deg=p0,
                                           plant=plant, **SPEC, **EDGES))
        s = res.summary()
        assert s["correction_distance_mm"] is not None, (y0, p0, te)
        assert s["correction_distance_mm"] <= 300.0, (y0, p0, te)
        f = s["final"]
        assert res.success and abs(s["timing_error_mm"]) <= 0.05, (y0, p0, te)
        assert abs(f["y_mm"]) <= 0.05 and abs(f["phi_deg"]) <= 0.05, (y0, p0, te)
