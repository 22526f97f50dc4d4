"""Tests written against the survivors of the estimation package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: an observer follows a
sheet held at rest, whatever its encoders' speed mode; the fault monitor's rules for
isolating a sensor, reading a slip and letting a sensor back, on readings made by hand;
the EKF's gate counts, the batch's weights of old readings, the acquisition's readings
brought to their time, the filter's wheel accelerations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.engines.sensing import EdgeObserver
from sheetsteer.estimation import acquisition as acqm
from sheetsteer.estimation import edge_faults as ef
from sheetsteer.estimation.ekf import ekf_correct
from sheetsteer.estimation.observer import acquire_tick
from sheetsteer.estimation.params import (
    N_REJECTED,
    N_STATS,
    N_USED,
    NIS_SUM,
    REJECT_RUN,
    PackedObserver,
    chi2_1_quantile,
    observer_arrays,
)
from sheetsteer.model.state import N_STATE, S
from sheetsteer.problem import Problem
from sheetsteer.scenario import paper_scenario
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    EdgeReadings,
    SensingParams,
    pack_sensing,
)
from sheetsteer.sensing.encoders import H_A1, H_A2, WINDOW
from sheetsteer.sensing.measurement import noise_draws

RATE = 2000.0


def _observer(n=6, **kw):
    sc = paper_scenario(control_rate_hz=RATE, sensing="edges", t_end_s=0.1, **kw)
    pb = Problem.from_scenario(sc)
    return sc, pb, EdgeObserver(pb, 1.0 / RATE, n, noise_draws(sc.sensors, n),
                                compiled=False)


@pytest.mark.parametrize("mode", ["counts", "window", "edge_timing"])
def test_the_observer_follows_a_sheet_at_rest_whatever_the_encoders_speed_mode(mode):
    sc, pb, ob = _observer(encoder_speed=mode)
    for k in range(5):
        y = ob.step(k / RATE, pb.x0, np.zeros(4))
        assert np.all(np.isfinite(y)), (mode, k)
    assert abs(y[S.X] - sc.x0_mm) < 0.1 and abs(y[S.Y] - sc.y0_mm) < 0.1
    assert abs(y[S.THETA1_DOT]) < 0.5 and abs(y[S.THETA2_DOT]) < 0.5  # the wheels at rest


# --- the fourth session: the fault monitor's rules, the EKF's gate count, the batch's
# aged weights, the acquisition's readings brought to their time, the filter's wheel
# accelerations; each by hand on arrays built here (no closed loop)


# the default layout on a 297 x 210 mm sheet at the target (0, 0, 0): side sensors 1 and 2
# at x = -100 and +100 mm read y - W/2 = -105 mm (Jacobian (0, 1, x_s)), the lead reads
# x + L/2 = 148.5 mm (Jacobian (1, 0, 0))
EP = pack_sensing(SensingParams(sensing="edges"), 297.0, 210.0, 0.0, True)
Z0 = (-105.0, -105.0, 148.5)
R = 2.0 ** -16  # one scan's variance [mm^2]: a difference of two readings has 2R = 2^-15
DT = 1.0 / 64.0  # the sample period [s] (dyadic: every time below is exact)
ALARM, SUSPECT = chi2_1_quantile(1e-9), chi2_1_quantile(1e-3)  # 37.3, 10.8
MONITOR_OP = PackedObserver(r=10.0, b=50.0, r_edge_scan=R, gate=0.0, f_on=1.0,
                            f_alarm=ALARM, f_suspect=SUSPECT, f_window=4 * DT,
                            f_rejoin=16 * DT)
NAMES = ("side1", "side2", "lead")


class _Monitor:
    """The fault monitor on a sheet held at rest at the target (the odometry does not
    move: q_pos = q_phi = 0, so var d = 2R and d^2 / var d = d^2 2^15 exactly)."""

    def __init__(self, op=MONITOR_OP, xh=None, p=None):
        self.fm = np.zeros(ef.N_FM)
        self.op = op
        self.xh = np.zeros(N_STATE) if xh is None else xh
        self.p = np.zeros((N_STATE, N_STATE)) if p is None else p
        ef.synchronize(self.fm, np.zeros(3))
        self.k = -1

    def step(self, offsets=(0.0, 0.0, 0.0)):
        """The next sample, each sensor reading its crossing plus its offset [mm]."""
        self.k += 1
        rd = EdgeReadings(np.array(Z0) + np.array(offsets), np.ones(N_EDGE),
                          np.zeros(N_EDGE), np.ones(N_EDGE), np.full(N_EDGE, np.nan))
        return ef.monitor(self.fm, EP, rd, self.k * DT, DT, self.xh, self.p, (0.0, 0.0, 0.0),
                          self.op, False)

    def isolated(self):
        return tuple(bool(ef.isolated(self.fm, i)) for i in range(N_EDGE))

    def use(self):
        return tuple(float(u) for u in self.fm[ef.M_USE:ef.M_USE + N_EDGE])

    def summary(self):
        return ef.isolation_summary(self.fm, NAMES)


def test_the_monitor_thresholds_by_hand():
    """What the tests below rest on: a 0.25 mm step is d^2 / var d = 0.0625 x 2^15 = 2048
    (beyond the alarm, 37.3), a 25 um one 20.48 (between the suspect threshold, 10.8, and
    the alarm), a 2 um jitter 0.13 (within both)."""
    assert 0.25 ** 2 * 2 ** 15 == 2048.0 > ALARM
    assert SUSPECT < 0.025 ** 2 * 2 ** 15 < ALARM
    assert 0.002 ** 2 * 2 ** 15 < SUSPECT


def test_a_sensor_that_fails_alone_is_isolated_and_the_others_stay():
    m = _Monitor()
    assert m.step() == 0  # the anchors
    assert m.step((0.25, 0.0, 0.0)) == 1  # bit 0: side 1 isolated at this sample
    assert m.isolated() == (True, False, False)
    assert m.use() == (0.0, 1.0, 1.0)
    s = m.summary()
    assert s["edge_isolations"] == {"side1": 1}
    assert s["edge_first_isolated_at_s"] == {"side1": DT}
    assert s["nip_slip_samples"] == 0


def test_one_failing_test_with_another_sensor_beyond_the_suspect_threshold_is_a_slip():
    """Module doc: "a sample where one test fails while another sensor's is beyond
    suspect ... is read as a slip: no sensor is isolated"; side 1 steps 0.25 mm (2048),
    side 2 25 um (20.5): one failing test, two doubtful."""
    m = _Monitor()
    m.step()
    assert m.step((0.25, 0.025, 0.0)) == 0
    assert m.isolated() == (False, False, False)
    s = m.summary()
    assert s["nip_slip_samples"] == 1 and s["nip_slip_first_at_s"] == DT
    assert s["edge_sensors_isolated"] == []


def test_a_failure_within_a_window_of_an_isolation_revokes_it_and_counts_nothing_else():
    """Side 1 isolated at t = 1/64 s; side 2 fails alone one sample later, within the
    window (4/64 s): the same slip seen a sample apart (module doc), so side 1's isolation
    is revoked and no isolation is left on record.  The slip settles for a window (to
    6/64 s); the lead then fails alone at 7/64 s (the anchors moved on at the slip): a
    fault, its first isolation, counted once at its own time."""
    m = _Monitor()
    m.step()
    assert m.step((0.25, 0.0, 0.0)) == 1
    assert m.step((0.25, 0.25, 0.0)) == 0
    assert m.isolated() == (False, False, False)
    s = m.summary()
    assert s["edge_sensors_isolated"] == [] and s["edge_isolations"] == {}
    assert s["nip_slip_samples"] == 1 and s["nip_slip_first_at_s"] == 2 * DT
    for _k in range(3, 7):  # consistent with the anchors the slip moved on
        assert m.step((0.25, 0.25, 0.0)) == 0
    assert m.step((0.25, 0.25, 0.25)) == 4  # bit 2: the lead, at t = 7/64 s
    s = m.summary()
    assert s["edge_sensors_isolated"] == ["lead"]
    assert s["edge_isolations"] == {"lead": 1}
    assert s["edge_first_isolated_at_s"] == {"lead": 7 * DT}
    assert s["nip_slip_samples"] == 1


def _isolate_side1_then(m, reading, samples=64):
    """Side 1 steps 0.25 mm at sample 1 (isolated, its track before: -105 mm), then reads
    ``reading(k)`` (an offset from -105 mm) from sample 2 on; the others read true.
    Returns the samples k after which it was isolated."""
    m.step()
    assert m.step((0.25, 0.0, 0.0)) == 1
    out = []
    for k in range(2, samples):
        m.step((reading(k), 0.0, 0.0))
        if m.isolated()[0]:
            out.append(k)
    return out


def test_an_isolated_sensor_back_on_its_track_rejoins_after_the_rejoin_time():
    """The rule for letting a sensor back (module doc, "Rejoining"): side 1 recovers at
    sample 2 (reads its true -105 mm again, with a 0-2 um jitter, so its reading changes):
    that sample fails against the faulty anchor (-104.75), which moves to it; from there
    its readings pass, and once the anchor is ``rejoin`` = 16/64 s old (sample 18) it is
    back on its track (d' = jitter, against half its 0.25 mm step) and takes part again.
    Time isolated: samples 2..18 count 1/64 s each, 17/64 s."""
    m = _Monitor()
    held = _isolate_side1_then(m, lambda k: 0.001 * (k % 3))
    assert held == list(range(2, 18))
    assert m.use() == (1.0, 1.0, 1.0)
    s = m.summary()
    assert s["edge_isolations"] == {"side1": 1}
    assert s["edge_isolated_s"] == {"side1": 17 * DT}


def test_a_stuck_reading_on_a_sheet_at_rest_is_never_let_back():
    """A stuck sensor repeats one value: with the odometry at rest its edge did not move
    (dh = 0) and its reading did not change, so nothing tells it from a healthy one: it
    stays out (1 s)."""
    m = _Monitor()
    held = _isolate_side1_then(m, lambda k: 0.25)
    assert held == list(range(2, 64))


def test_a_bias_that_persists_stays_out_though_its_readings_agree_with_each_other():
    """Side 1 keeps its 0.25 mm step (a bias, with a jitter: consistent with its anchor
    and changing): d' against the track before the fault is 0.25 mm, not below half the
    step, so it is not back on track and stays out (1 s)."""
    m = _Monitor()
    held = _isolate_side1_then(m, lambda k: 0.25 + 0.001 * (k % 3))
    assert held == list(range(2, 64))


@pytest.mark.parametrize("p_yy, back", [(1e-8, False), (1e-3, True)])
def test_a_recovered_sensor_rejoins_only_within_the_gate_of_the_estimate(p_yy, back):
    """The last condition: the reading within ``gate`` = 6 sigma of the estimate, here
    50 um off in y.  Innovation 50 um against sqrt(p_yy + R): 3.9 um (p_yy 1e-8: 12.8
    sigma, stays out) or 32 um (p_yy 1e-3, an estimate whose covariance has grown while
    dead-reckoning: 1.6 sigma, back at sample 18)."""
    xh = np.zeros(N_STATE)
    xh[1] = 0.05
    p = np.zeros((N_STATE, N_STATE))
    p[1, 1] = p_yy
    sigmas = 0.05 / math.sqrt(p_yy + R)
    assert (sigmas <= 6.0) == back
    m = _Monitor(MONITOR_OP._replace(gate=6.0), xh, p)
    held = _isolate_side1_then(m, lambda k: 0.001 * (k % 3))
    assert held == (list(range(2, 18)) if back else list(range(2, 64)))


def test_the_ekf_counts_each_gated_reading_as_rejected_or_used():
    """At rest at the target, pose variances (1e-4, 1e-4, 1e-10), R = 2^-16, gate 3 sigma:
    side 1 reading 0.2 mm off has S = 1e-4 + 100^2 1e-10 + R, NIS 344: rejected (the
    estimate untouched); side 2 on its crossing: used, NIS 0; the lead 10 um off: used,
    NIS = 1e-4 / (1e-4 + R) (x is uncorrelated with what side 2 corrected).  Twice: two
    rejections, a run of two."""
    op = PackedObserver(r=10.0, b=50.0, r_edge_scan=R, gate=3.0, enc_mode=float(WINDOW),
                        r_steer=1e-6)
    xh = np.zeros(N_STATE)
    p = np.diag([1e-4, 1e-4, 1e-10, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    stats = np.zeros(N_STATS)
    rd = EdgeReadings(np.array([-105.0 + 0.2, -105.0, 148.5 + 0.01]), np.ones(N_EDGE),
                      np.zeros(N_EDGE), np.ones(N_EDGE), np.full(N_EDGE, np.nan))
    p_xx = p[0, 0]
    ekf_correct(xh, p, np.zeros(4), rd, EP, op, np.zeros(N_STATE), np.zeros(N_STATE), stats,
                np.zeros(3))
    assert stats[N_REJECTED] == 1.0 and stats[REJECT_RUN + 0] == 1.0
    assert stats[REJECT_RUN + 1] == 0.0 and stats[REJECT_RUN + 2] == 0.0
    assert stats[N_USED] == 2.0
    innov = (148.5 + 0.01) - 148.5  # 0.01 as the floats give it
    assert stats[NIS_SUM] == pytest.approx(innov ** 2 / (p_xx + R), rel=1e-12)
    assert xh[1] == pytest.approx(0.0, abs=1e-15)  # side 1 rejected, side 2 read 0 in y
    ekf_correct(xh, p, np.zeros(4), rd, EP, op, np.zeros(N_STATE), np.zeros(N_STATE), stats,
                np.zeros(3))
    assert stats[N_REJECTED] == 2.0 and stats[REJECT_RUN + 0] == 2.0
    assert stats[N_USED] == 4.0


@pytest.mark.parametrize("sensor, jac_sq", [(2, 1.0), (0, None)])
def test_an_old_readings_weight_is_one_over_its_variance_grown_by_the_random_walk(sensor,
                                                                                  jac_sq):
    """A reading ``age`` s old weighs 1 / (R + (J_x^2 + J_y^2) q_pos age + J_phi^2 q_phi
    age): the lead (J = (1, 0, 0)) at R = 2^-16, q_pos = 1e-4 mm^2/s, 0.5 s: 1 / (R + 5e-5);
    side 1 (J = (0, 1, -100)), also q_phi = 1e-9 rad^2/s: 1 / (R + 5e-5 + 100^2 5e-10)."""
    acq = np.zeros(acqm.N_ACQ)
    acq[acqm.A_QPOS], acq[acqm.A_QPHI] = 1e-4, 1e-9
    nmat, g = np.zeros((3, 3)), np.zeros(3)
    res = 0.01
    acqm._add_row(acq, EP, sensor, 0.0, 0.0, 0.0, Z0[sensor] + res, 1.0 / R, 0.5, nmat, g)
    if sensor == 2:
        w = 1.0 / (R + 1e-4 * 0.5)
        assert nmat[0, 0] == pytest.approx(w, rel=1e-12)
        assert g[0] == pytest.approx(w * res, rel=1e-12)
        assert nmat[1, 1] == 0.0 and nmat[2, 2] == 0.0
    else:
        w = 1.0 / (R + 1e-4 * 0.5 + 100.0 ** 2 * 1e-9 * 0.5)
        assert nmat[1, 1] == pytest.approx(w, rel=1e-12)
        assert nmat[2, 2] == pytest.approx(w * 100.0 ** 2, rel=1e-12)
        assert nmat[1, 2] == pytest.approx(-100.0 * w, rel=1e-12)
        assert g[1] == pytest.approx(w * res, rel=1e-12)
    # with age 0 the weight is the reading's own
    nmat0, g0 = np.zeros((3, 3)), np.zeros(3)
    acqm._add_row(acq, EP, 2, 0.0, 0.0, 0.0, Z0[2] + res, 1.0 / R, 0.0, nmat0, g0)
    assert nmat0[0, 0] == 1.0 / R


def test_the_acquisition_brings_old_readings_to_the_sample_time_on_the_compliant_filter():
    """Both wheels at 10 rad/s, no steering: the sheet moves at r omega = 100 mm/s in x.
    Readings 1 ms old of a sheet at (0.3, -0.2, 0) at the sample time: the sides read
    y - 105 = -105.2 (x does not move them at phi = 0), the lead x + 148.5 as it was 1 ms
    before, 148.8 - 0.1.  The batch, its readings taken where the odometry was 1 ms before,
    puts the sheet at (0.3, -0.2, 0) now (to the 1e-2 mm^2 prior's pull, < 1e-6 mm);
    leaving the age out would put it 0.1 mm behind."""
    nf = N_STATE + 3
    xh = np.zeros(nf)
    xh[S.THETA1_DOT] = xh[S.THETA2_DOT] = 10.0
    ob = observer_arrays(xh, np.zeros((nf, nf)), 4)
    op = PackedObserver(r=10.0, b=50.0, r_edge_scan=R, iterations=10.0, bin=1e-3,
                        handover_pos=1e-3, handover_phi=1e-6)
    acqm.start(ob.acq, 1e2, 1e2, 1e-2)
    tau = 1e-3
    rd = EdgeReadings(np.array([-105.2, -105.2, 148.8 - 100.0 * tau]), np.ones(N_EDGE),
                      np.full(N_EDGE, tau), np.ones(N_EDGE), np.full(N_EDGE, np.nan))
    acquire_tick(0.0, ob, rd, EP, op, np.zeros(3))
    assert xh[S.X] == pytest.approx(0.3, abs=1e-6)
    assert xh[S.Y] == pytest.approx(-0.2, abs=1e-6)
    assert xh[S.PHI] == pytest.approx(0.0, abs=1e-9)


def test_the_filters_wheel_accelerations_under_a_speed_mode_are_the_held_command():
    """Under the window encoders the observer records the wheel accelerations it believes
    over each period: the prediction integrates theta_ddot = u exactly (RK4 of a constant
    rate), so they are the held command (2, -3) rad/s^2 (far within the 4000 rad/s^2
    limit) whatever the speeds the corrections left."""
    sc, pb, ob = _observer(n=8, encoder_speed="window")
    ehist = ob.run.arrays.ehist
    u = np.array([2.0, -3.0, 0.0, 0.0])
    for k in range(8):
        ob.step(k / RATE, pb.x0, u)
        if k >= 1:
            row = k % ehist.shape[0]
            assert ehist[row, H_A1] == pytest.approx(2.0, rel=1e-6), k
            assert ehist[row, H_A2] == pytest.approx(-3.0, rel=1e-6), k
    assert abs(ob.run.arrays.xh[S.THETA2_DOT]) > 0.0  # the speeds were not left at 0
