"""Fault isolation of the edge sensors (:mod:`sheetsteer.estimation.edge_faults`): the
differential test against the odometry by hand, a stuck sensor isolated and the run
ending within its bound, the isolated direction's error within the honestly grown sigma,
a recovered sensor let back, no false alarm on healthy runs, and both loops agreeing."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from sheetsteer import ConfigError, paper_scenario, simulate
from sheetsteer.estimation import edge_faults as ef
from sheetsteer.estimation.params import ObserverParams, chi2_1_quantile
from sheetsteer.sensing.edge_sensors import SensingParams, pack_sensing

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)


def stuck(sensor, at=1.0, for_s=14.0, **kw):
    return paper_scenario(edge_fault="stuck", edge_fault_sensor=sensor, edge_fault_at_s=at,
                          edge_fault_for_s=for_s, **EDGES, **kw)


def test_chi_square_threshold_is_the_normal_quantile_squared():
    """P(chi2_1 > c) = alpha: 6.109^2 at 1e-9 (two-sided normal tail 1e-9), 3.29^2 at 1e-3."""
    assert chi2_1_quantile(1e-9) == pytest.approx(6.10941 ** 2, rel=1e-4)
    assert chi2_1_quantile(1e-3) == pytest.approx(3.29053 ** 2, rel=1e-4)
    assert math.erfc(math.sqrt(chi2_1_quantile(1e-6) / 2.0)) == pytest.approx(1e-6, rel=1e-6)


def test_differential_of_a_stuck_side_sensor_by_hand():
    """Side sensor 1 at x_s = -100 mm, sheet at phi = 0: its crossing is y - W/2.  The
    odometry moves the sheet 0.2 mm in y over 30 ms, the reading stays: d = -0.2 mm, and
    var d = R + R_a + q_pos dt (J = (0, 1, x_s - x) with phi's share q_phi (x_s - x)^2 dt)."""
    ep = pack_sensing(SensingParams(sensing="edges"), 297.0, 210.0, 0.0, True)
    fm = np.zeros(ef.N_FM)
    xh = np.array([0.0, 0.0, 0.0])
    ef.synchronize(fm, xh)
    z0 = -105.0
    ef.anchor(fm, ep, 0, z0, 1e-5, 1.0)
    ef.before_prediction(fm, xh)
    ef.after_prediction(fm, np.array([0.0, 0.2, 0.0]), 0.0, 0.0, 0.0)
    q_pos, q_phi = 9e-4, math.radians(0.005) ** 2
    d, var, dh = ef.differential(fm, ep, 0, z0, 2e-5, 1.03, q_pos, q_phi, 0.0, 0.0)
    assert dh == pytest.approx(0.2, abs=1e-12)
    assert d == pytest.approx(-0.2, abs=1e-12)
    assert var == pytest.approx(3e-5 + q_pos * 0.03 + q_phi * 100.0 ** 2 * 0.03, rel=1e-9)
    # 0.2 mm against sigma 9.8 um: 20 sigma, beyond the 6.1 sigma of the default alarm
    assert d * d / var > chi2_1_quantile(ObserverParams().obs_fault_alarm)


def test_repeat_of_a_stuck_side_sensor_by_hand():
    """Side sensor 1 (crossing y - W/2 at phi = 0) reads -105 mm at 1 s and the same value
    bit for bit at 1.03 s while the odometry moved the sheet 0.2 mm in y: two equal readings
    put their edges within a pixel (10 um), so d = 0.2 - 0.01 mm, against the noise's
    difference (2 sigma^2, 5 um a scan) and the odometry's error over the 30 ms run
    (q_pos dt + q_phi (x_s - x)^2 dt); a reading that changes restarts the run."""
    ep = pack_sensing(SensingParams(sensing="edges"), 297.0, 210.0, 0.0, True)
    fm = np.zeros(ef.N_FM)
    ef.synchronize(fm, np.zeros(3))
    q_pos, q_phi, tw = 9e-4, math.radians(0.005) ** 2, np.zeros(3)
    first = ef.repeated(fm, ep, 0, -105.0, -105.0, 1.0, 5e-4, tw, q_pos, q_phi, 0.0, 0.0)
    assert first == (0.0, 0.0)
    ef.before_prediction(fm, np.zeros(3))
    ef.after_prediction(fm, np.array([0.0, 0.2, 0.0]), 0.0, 0.0, 0.0)
    nr, d = ef.repeated(fm, ep, 0, -105.0, -105.0, 1.03, 5e-4, tw, q_pos, q_phi, 0.0, 0.0)
    var = 2.0 * 0.005 ** 2 + q_pos * 0.03 + q_phi * 100.0 ** 2 * 0.03
    assert d == pytest.approx(-0.2, abs=1e-12)
    assert nr == pytest.approx((0.2 - 0.010) ** 2 / var, rel=1e-9)
    assert ef.repeated(fm, ep, 0, -104.8, -104.8, 1.0305, 5e-4, tw, q_pos, q_phi, 0.0,
                       0.0) == (0.0, 0.0)
    assert fm[ef.F_RT] == 1.0305 and fm[ef.F_RZ] == -104.8


@pytest.fixture(scope="module")
def stuck_runs():
    """A sensor stuck from t = 1 s to the end (10 s) on the paper scenario (2 kHz, noise)."""
    out = {}
    for sensor in (1, 2, 3):
        for plant in ("rigid", "compliant"):
            for obs in ("ekf", "luenberger"):
                out[sensor, plant, obs] = simulate(stuck(sensor, plant=plant, observer=obs))
    return out


@pytest.mark.parametrize("sensor", [1, 2, 3])
@pytest.mark.parametrize("plant", ["rigid", "compliant"])
@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_a_stuck_sensor_is_isolated_and_the_run_ends_within_its_bound(stuck_runs, sensor,
                                                                      plant, obs):
    """The stuck sensor is the first isolated, within 0.15 s of the fault (its edge must
    move ~6 sigma of the differential first; on the compliant plant the creep's allowance
    widens it), and stays isolated to the end; no re-acquisition.  The estimate ends within
    0.2 mm and 0.1 deg of the truth (metres without the isolation: bench_faults.py).  On
    the compliant plant, where the creep states are held at zero while a sensor is out, the
    run converges, the estimate ends within 0.05 mm and 0.05 deg, and it holds at rest.
    On the rigid plant the sheet ends within 0.05 mm and 0.05 deg of the target."""
    res = stuck_runs[sensor, plant, obs]
    s = res.summary()
    name = ("side1", "side2", "lead")[sensor - 1]
    first = s["edge_first_isolated_at_s"]
    assert name in first and first[name] == min(first.values())
    assert 1.0 <= first[name] <= 1.15
    assert s["edge_isolations"][name] == 1 and s["edge_isolated_s"][name] >= 8.8
    assert s["observer_reacquisitions"] == 0
    r = res.estimates
    err = r["estimate"][-1, :3] - r["truth"][-1]
    assert abs(err[0]) <= 0.2 and abs(err[1]) <= 0.2 and abs(math.degrees(err[2])) <= 0.1
    if plant == "compliant":
        # the sheet at rest does not creep (independent fact: the creep follows the motion):
        # from 5 s, at rest, the dead-reckoned error holds (a creep held from before the
        # fault drifted it by 8 um/s; the filter's correlations swung it by 0.25 mm)
        t = r["t"]
        i5 = np.searchsorted(t, 5.0)
        e5 = r["estimate"][i5, :3] - r["truth"][i5]
        assert np.all(np.abs(err[:2] - e5[:2]) <= 0.005)
        assert abs(math.degrees(err[2] - e5[2])) <= 0.003
        assert abs(err[0]) <= 0.05 and abs(err[1]) <= 0.05 and abs(math.degrees(err[2])) <= 0.05
        assert s["converged"]
    if plant == "rigid":
        assert s["edge_sensors_isolated"] == [name]
        assert abs(err[1]) <= 0.05 and abs(math.degrees(err[2])) <= 0.05
        f = s["final"]
        assert abs(f["x_mm"]) <= 0.05 and abs(f["y_mm"]) <= 0.05 and abs(f["phi_deg"]) <= 0.05


@pytest.mark.parametrize("sensor, at", [(1, 0.52), (1, 0.3), (2, 0.5)])
@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_a_sensor_stuck_while_the_sheet_moves_is_isolated_by_its_repeat(obs, sensor, at):
    """Stuck in mid-maneuver on the compliant plant (side 1 from 0.52 s: the gap found, its
    edge at about 2 mm/s; side 1 from 0.3 s, side 2 from 0.5 s).  Before the repeat test
    side 1 from 0.52 s was isolated only at 1.0855 s and the run ended 0.139 mm / 0.078 deg
    off, not converged (the differential's statistic leveled off at 28.5 against 37.3);
    side 2 from 0.5 s was isolated in 9.5 ms but ended 19 um off, not converged.  Now the
    stuck sensor is the one isolated, within 25 ms (its edge must move a pixel plus 3.3
    sigma of the noise's difference and the odometry's error: 10 + 3.3 x 7.1 um at least,
    about 15 ms at 2 mm/s), stays out, and the run converges (the 0.01 mm / 0.01 deg spec:
    independent of the estimate) with the estimate within 10 um / 0.005 deg at the end."""
    res = simulate(stuck(sensor, at=at, plant="compliant", observer=obs))
    s = res.summary()
    name = ("side1", "side2", "lead")[sensor - 1]
    assert s["edge_sensors_isolated"] == [name]
    assert at <= s["edge_first_isolated_at_s"][name] <= at + 0.025
    assert s["edge_isolations"][name] == 1
    assert s["converged"]
    err = res.estimates["estimate"][-1, :3] - res.estimates["truth"][-1]
    assert abs(err[0]) <= 0.01 and abs(err[1]) <= 0.01 and abs(math.degrees(err[2])) <= 0.005


@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_the_isolated_direction_is_dead_reckoned_within_its_grown_sigma(stuck_runs, obs):
    """With the lead sensor isolated no sensor sees x: its sigma grows with the odometry's
    random walk (independent fact: sqrt(P_x0 + q_pos t) at least), and the true error of x
    stays within 3 sigma of it: the rigid odometry's drift (encoder counts, steering)."""
    res = stuck_runs[3, "rigid", obs]
    r = res.estimates
    t = r["t"]
    iso = t >= 1.2
    q_pos = ObserverParams().obs_pose_sigma_mm_s ** 2
    sig_x = r["sigma"][iso, 0]
    assert sig_x[-1] >= math.sqrt(q_pos * (t[-1] - 1.2))  # grown, not held
    assert np.all(np.diff(sig_x) >= -1e-9)  # never shrinks: no reading observes it
    err_x = r["estimate"][iso, 0] - r["truth"][iso, 0]
    assert np.all(np.abs(err_x) <= 3.0 * sig_x + 0.01)


def test_a_stuck_sensor_that_recovers_is_let_back():
    """The lead sensor stuck from 1 s for 1 s: isolated at once, back within 0.5 s of its
    recovery, and the run ends registered (rigid, EKF)."""
    res = simulate(stuck(3, for_s=1.0))
    s = res.summary()
    assert s["edge_isolations"]["lead"] == 1
    assert 1.0 <= s["edge_isolated_s"]["lead"] <= 1.5
    f = s["final"]
    assert abs(f["x_mm"]) <= 0.05 and abs(f["y_mm"]) <= 0.05 and abs(f["phi_deg"]) <= 0.05


@pytest.mark.parametrize("plant", ["rigid", "compliant"])
def test_healthy_paper_scenario_isolates_nothing_and_is_unchanged(plant):
    """No false alarm, and the estimates are those of the observer without the monitor
    (bit for bit: it only reads while no sensor is isolated)."""
    a = simulate(paper_scenario(plant=plant, **EDGES))
    b = simulate(paper_scenario(plant=plant, obs_fault_isolation=False, **EDGES))
    assert a.summary()["edge_sensors_isolated"] == []
    np.testing.assert_array_equal(a.estimates["estimate"], b.estimates["estimate"])


@pytest.mark.slow
@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
@pytest.mark.parametrize("plant", ["rigid", "compliant"])
def test_no_false_alarm_over_the_box(obs, plant):
    """The 12 box cases of bench_sensing (8 corners, 4 seeded inner points): nothing
    isolated (the alarm's rate, 1e-9 per test, allows one in 1.7e5 s)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_sensing import box_points

    for x0, y0, p0 in box_points(False):
        res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, plant=plant,
                                      observer=obs, **EDGES))
        assert res.summary()["edge_sensors_isolated"] == [], (x0, y0, p0)


@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_python_and_compiled_loops_agree_on_a_stuck_sensor(obs):
    """Plumbing: side sensor 1 stuck from 0.5 s, to 0.7 s: the same isolation, estimates
    within 1e-9 mm."""
    sc = stuck(1, at=0.5, for_s=5.0, t_end_s=0.7, observer=obs)
    a, b = simulate(sc), simulate(sc, engine="reference")
    sa, sb = a.summary(), b.summary()
    assert sa["edge_sensors_isolated"] == sb["edge_sensors_isolated"] == ["side1"]
    assert sa["edge_first_isolated_at_s"] == sb["edge_first_isolated_at_s"]
    np.testing.assert_allclose(a.estimates["estimate"], b.estimates["estimate"], atol=1e-9)


@pytest.mark.parametrize("key, value", [("obs_fault_alarm", 0.0), ("obs_fault_alarm", 1.5),
                                        ("obs_fault_suspect", -1e-3),
                                        ("obs_fault_window_s", 0.0),
                                        ("obs_fault_rejoin_s", -1.0),
                                        ("obs_fault_creep_mm_s", -0.1),
                                        ("obs_fault_isolation", "yes")])
def test_bad_fault_values_are_refused_by_name(key, value):
    with pytest.raises(ValueError, match=key):
        ObserverParams(**{key: value})


@pytest.mark.parametrize("kw, needle", [
    (dict(edge_fault="stuck", edge_fault_at_s=1.0, edge_fault_for_s=1.0),
     "edge_fault = 'stuck' needs the sensor it strikes"),
    (dict(edge_fault="biased", edge_fault_sensor=1, edge_fault_at_s=1.0),
     "edge_fault = 'biased' needs edge_fault_for_s > 0"),
    (dict(plant="compliant", slip_fault_wheel=2, slip_fault_at_s=0.4),
     "slip_fault_wheel = 2 needs slip_fault_for_s > 0"),
    (dict(slip_fault_wheel=1, slip_fault_at_s=0.4, slip_fault_for_s=0.05),
     "needs plant = 'compliant'"),
])
def test_a_fault_that_cannot_strike_is_refused_by_name(kw, needle):
    """A fault kind with no sensor, no duration, or (a slip) no compliant contact to slip
    in did nothing, silently: robustness --factor edge_fault=stuck ran at the yield of no
    fault.  Its first level (none / 0) with the rest set stays valid."""
    with pytest.raises(ConfigError, match=re.escape(needle)):
        paper_scenario(**EDGES, **kw)
    paper_scenario(**EDGES, **{**kw, "edge_fault": "none", "slip_fault_wheel": 0})


def test_isolation_is_recorded_per_sample_in_samples_csv():
    """samples.csv carries the monitor's isolation per sample (``isolated_*``, 0 or 1) from
    both sampled loops, column for column.  The lead sensor stuck from 1 s for 1 s (rigid,
    EKF): no sensor is flagged before the fault starts (a stuck sensor repeats a true
    reading until then), side1 and side2 never; the lead's flag rises within 0.15 s of the
    fault, at the summary's first isolation, and falls no earlier than the fault's end plus
    ``obs_fault_rejoin_s`` (the rejoin rule), for one isolation in all; the flagged samples
    times the period are the summary's isolated time, within one period."""
    sc = stuck(3, for_s=1.0, t_end_s=3.0)
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    period = 1.0 / sc.sampled.control_rate_hz
    cols = {}
    for res in (fast, ref):
        lines = res.samples_csv().splitlines()
        head = lines[0].split(",")
        rows = [ln.split(",") for ln in lines[1:]]
        cols[res is fast] = {c: np.array([float(r[head.index(c)]) for r in rows])
                             for c in ("t_s", "isolated_side1", "isolated_side2",
                                       "isolated_lead")}
    np.testing.assert_array_equal(cols[True]["isolated_lead"], cols[False]["isolated_lead"])
    c = cols[True]
    t, lead = c["t_s"], c["isolated_lead"]
    assert set(np.unique(lead)) == {0.0, 1.0}
    assert not c["isolated_side1"].any() and not c["isolated_side2"].any()
    assert not lead[t < 1.0].any()
    rise = np.flatnonzero(np.diff(lead) > 0) + 1
    fall = np.flatnonzero(np.diff(lead) < 0) + 1
    assert len(rise) == 1 and len(fall) == 1
    s = fast.summary()
    assert 1.0 <= t[rise[0]] <= 1.15
    assert t[rise[0]] == pytest.approx(s["edge_first_isolated_at_s"]["lead"], abs=1e-12)
    rejoin = ObserverParams().obs_fault_rejoin_s
    assert t[fall[0]] >= 2.0 + rejoin
    assert lead.sum() * period == pytest.approx(s["edge_isolated_s"]["lead"], abs=period)


def slipping(wheel, **kw):
    """Nip ``wheel`` loses its grip (friction limit x 1e-3) for 50 ms in mid-q1 (0.4 s)."""
    return paper_scenario(plant="compliant", slip_fault_wheel=wheel, slip_fault_at_s=0.4,
                          slip_fault_for_s=0.05, **EDGES, **kw)


@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_a_nip_slip_is_not_isolated_as_a_sensor_fault(obs):
    """Nip 2 slipping for 50 ms moves the sheet off the odometry in both side sensors at
    once (the slip turns the sheet: y and phi): the monitor reads it as a slip (samples
    counted, the first within 20 ms of its start), isolates no sensor, and the run
    converges with the estimate within 5 um / 0.005 deg of the truth at the end (before
    the slip rule both side sensors were isolated at 0.411 and 0.4125 s)."""
    res = simulate(slipping(2, observer=obs))
    s = res.summary()
    assert s["edge_sensors_isolated"] == []
    assert s["nip_slip_samples"] >= 1 and 0.4 <= s["nip_slip_first_at_s"] <= 0.42
    assert s["converged"]
    err = res.estimates["estimate"][-1, :3] - res.estimates["truth"][-1]
    assert abs(err[0]) <= 0.005 and abs(err[1]) <= 0.005
    assert abs(math.degrees(err[2])) <= 0.005


@pytest.mark.parametrize("sensor, name", [(1, "side1"), (3, "lead")])
@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_a_bias_within_the_gate_is_kept_out_by_the_track_test(obs, sensor, name):
    """Side sensor 1 or the lead biased by 50 um from 1 s (rigid), on both observers (the
    issue's fault: the Luenberger gate never rejected it): isolated at its step within
    5 ms, and never let back (before: it rejoined after 0.2 s, the bias within the 6 sigma
    gate of the dead-reckoned estimate, and the estimate ended 25 um / 0.014 deg off with
    side 1 out, 49 um in x with the lead out).
    Independent fact: after 0.2 s out, the estimate's sigma along the sensor's coordinate
    is at least sqrt(q_pos 0.2) = 13.4 um, so the gate's 6 sigma (80 um) passes the 50 um
    bias; the track test asks |d'| < D / 2 = 25 um against the step D it failed by.  The
    estimate ends within 5 um (and 0.005 deg) of the truth along what the sensor read (y
    and phi for side 1, x for the lead; one bias left in, b/2 = 25 um or b = 50 um), and
    the sheet registered."""
    q_pos = ObserverParams().obs_pose_sigma_mm_s ** 2
    assert 6.0 * math.sqrt(q_pos * 0.2) > 0.050  # the gate alone cannot keep it out
    sc = paper_scenario(edge_fault="biased", edge_fault_sensor=sensor, edge_fault_at_s=1.0,
                        edge_fault_for_s=14.0, observer=obs, **EDGES)
    res = simulate(sc)
    s = res.summary()
    assert s["edge_sensors_isolated"] == [name]
    assert 1.0 <= s["edge_first_isolated_at_s"][name] <= 1.005
    assert s["edge_isolations"][name] == 1 and s["edge_isolated_s"][name] >= 8.9
    err = res.estimates["estimate"][-1, :3] - res.estimates["truth"][-1]
    if name == "lead":
        assert abs(err[0]) <= 0.005
    else:
        assert abs(err[1]) <= 0.005 and abs(math.degrees(err[2])) <= 0.005
    assert s["converged"]


def test_back_on_track_by_hand():
    """d' = (z - z_pre) - (h(o) - h_pre) against the step D: a 50 um bias (d' = 50 um,
    D = 50 um) stays out, a recovered reading (d' = 3 um) is back; no step: no objection."""
    ep = pack_sensing(SensingParams(sensing="edges"), 297.0, 210.0, 0.0, True)
    fm = np.zeros(ef.N_FM)
    ef.synchronize(fm, np.array([0.0, 0.0, 0.0]))
    ef.anchor(fm, ep, 0, -105.0, 1e-5, 1.0)
    fm[ef.F_STEP] = 0.050
    ef.isolate(fm, 0, 1.001)
    assert not ef.back_on_track(fm, ep, 0, -105.0 + 0.050)
    assert ef.back_on_track(fm, ep, 0, -105.0 + 0.003)
    fm[ef.F_STEP] = 0.0
    assert ef.back_on_track(fm, ep, 0, -105.0 + 0.050)


def study_run(wheel, run_id, **kw):
    """Run ``run_id`` of the robustness study's level ``slip_fault_wheel = wheel`` (seed 0,
    the box and sensor seed the study draws: ``make_cases``, ``run_sensor_seed``; the
    realistic base, edge sensing, nip ``wheel`` at 1e-3 of its grip for 50 ms from 0.4 s)."""
    from sheetsteer.studies.robustness import REALISTIC_BASE
    from sheetsteer.studies.sweep import DEFAULT_RANGES, make_cases, run_sensor_seed

    cases = make_cases(run_id + 1, 0, DEFAULT_RANGES)
    start = {k: float(cases[k][run_id]) for k in DEFAULT_RANGES}
    return paper_scenario(**{**REALISTIC_BASE, "sensing": "edges", "slip_fault_wheel": wheel,
                             "slip_fault_at_s": 0.4, "slip_fault_for_s": 0.05, **start,
                             "sensor_seed": run_sensor_seed(0, run_id), **kw})


def test_the_study_runs_are_those_it_drew():
    """Plumbing: run 94 of the study starts from (1.70, 6.42, 3.28 deg) (the user guide's
    figure, from the study's table)."""
    sc = study_run(1, 94)
    assert (sc.x0_mm, sc.y0_mm) == pytest.approx((1.6978, 6.4168), abs=1e-4)
    assert sc.phi0_deg == pytest.approx(3.2780, abs=1e-4)


@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_both_side_sensors_are_not_isolated_by_a_slip(obs):
    """Run 94 of nip 1's slip level (the study's EKF; the Luenberger observer as well): a
    side-2 test failed alone 4.5 ms after a sample both side sensors saw as the slip
    (isolated at 0.4255 s), and the gate's suspicion isolated side 1 at 0.429 s, 3.5 ms
    later; their tracks before the "fault", which the slip had moved, kept both out to the
    end and the sheet ended 0.056 deg off.  Two side sensors failing within a window is
    the slip (independent fact: a nip slip turns the sheet, which the two side edges see
    with opposite signs: their failing steps d were +30 and -36 um).  Now nothing
    is isolated, the slip is seen, and the run converges within spec, the estimate within
    5 um / 0.005 deg of the truth at the end."""
    res = simulate(study_run(1, 94, observer=obs))
    s = res.summary()
    assert s["edge_sensors_isolated"] == []
    assert s["nip_slip_samples"] >= 1 and 0.4 <= s["nip_slip_first_at_s"] <= 0.45
    assert s["converged"]
    f = s["final"]
    assert abs(f["x_mm"]) <= 0.05 and abs(f["y_mm"]) <= 0.05 and abs(f["phi_deg"]) <= 0.05
    err = res.estimates["estimate"][-1, :3] - res.estimates["truth"][-1]
    assert abs(err[0]) <= 0.005 and abs(err[1]) <= 0.005
    assert abs(math.degrees(err[2])) <= 0.005


@pytest.mark.parametrize("obs", ["ekf", "luenberger"])
def test_the_slips_end_is_not_isolated_as_a_sensor_fault(obs):
    """Run 60 of nip 2's slip level (the study's EKF; the Luenberger observer as well): the
    slip seen by both side sensors up to 0.447 s; at
    its end (0.45 s, the grip back) the gate rejected side 1 ten times in a row and its
    test was beyond the suspect threshold (13.5 against 10.8) while side 2's was not (5.4):
    side 1 isolated through the suspicion at 0.449 s, out for 0.26 s, the estimate of y
    1.47 mm off meanwhile.  Now the slip settles for a window from its last sample seen by
    two sensors: nothing is isolated, the estimate of y stays within 0.1 mm of the truth
    over the run, and the run converges."""
    res = simulate(study_run(2, 60, observer=obs))
    s = res.summary()
    assert s["edge_sensors_isolated"] == []
    assert s["nip_slip_samples"] >= 1
    assert s["converged"]
    r = res.estimates
    assert np.abs(r["estimate"][:, 1] - r["truth"][:, 1]).max() <= 0.1


def test_settling_and_suspicion_by_hand():
    """The slip settles for a window from its last sample seen by two sensors; the gate's
    suspicion isolates nothing meanwhile, nor within a window of another isolation, and
    otherwise isolates a sensor beyond the threshold."""
    fm = np.zeros(ef.N_FM)
    ef.synchronize(fm, np.zeros(3))
    window, thr = 0.05, chi2_1_quantile(1e-3)
    assert not ef.settling(fm, 0.01, window)  # no slip seen: nothing settles
    fm[ef.M_SLIPS], fm[ef.M_SLIP_LAST] = 3.0, 0.447
    assert ef.settling(fm, 0.449, window) and ef.settling(fm, 0.497, window)
    assert not ef.settling(fm, 0.498, window)
    fm[ef.F_NIS] = 13.5  # side 1 beyond the suspect threshold, side 2 not
    fm[ef.F_PER + ef.F_NIS] = 5.4
    assert not ef.suspected(fm, 0, 0.449, thr, True, window)
    assert not ef.isolated(fm, 0)
    assert ef.suspected(fm, 0, 0.51, thr, True, window)  # settled: a fault, isolated
    assert ef.isolated(fm, 0)
    fm[ef.F_ISO_T] = 0.0035  # side 1 isolated 3.5 ms ago: side 2 suspected is the slip
    fm[ef.F_PER + ef.F_NIS] = 26.9
    assert not ef.suspected(fm, 1, 0.52, thr, True, window)
    fm[ef.F_ISO_T] = 0.06  # a window later: a second fault
    assert ef.suspected(fm, 1, 0.58, thr, True, window)


def test_a_fault_while_a_slip_settles_is_isolated_a_window_later():
    """The cost of the settling: side sensor 1 stuck from 0.45 s, the end of nip 2's slip
    (the paper scenario, compliant, EKF).  It is isolated, later than without the slip
    (0.511 s against 0.475 s) but within a window (0.05 s) of the last sample the slip was
    seen in plus the 0.15 s a stuck sensor takes, and stays out to the end.  What its stuck
    readings dragged into the estimate meanwhile stays (the slip moved its anchor onto the
    stuck reading, so the realignment has no track to go back to): measured, y 79 um and
    phi 0.046 deg off at the end, which misses the 0.05 mm spec (the limit the user guide
    states); without the slip the same fault ends within 7 um."""
    slip = dict(slip_fault_wheel=2, slip_fault_at_s=0.4, slip_fault_for_s=0.05)
    kw = dict(plant="compliant", edge_fault="stuck", edge_fault_sensor=1, edge_fault_at_s=0.45,
              edge_fault_for_s=14.0, **EDGES)
    a, b = simulate(paper_scenario(**slip, **kw)), simulate(paper_scenario(**kw))
    sa, sb = a.summary(), b.summary()
    assert sa["nip_slip_samples"] >= 1 and sb["nip_slip_samples"] == 0
    assert sa["edge_sensors_isolated"] == sb["edge_sensors_isolated"] == ["side1"]
    ta, tb = sa["edge_first_isolated_at_s"]["side1"], sb["edge_first_isolated_at_s"]["side1"]
    assert 0.45 <= tb < ta <= 0.45 + 0.05 + 0.15
    assert sa["edge_isolated_s"]["side1"] >= 9.0
    err = a.estimates["estimate"][-1, :3] - a.estimates["truth"][-1]
    assert abs(err[1]) <= 0.1 and abs(math.degrees(err[2])) <= 0.06
    assert sb["converged"]
