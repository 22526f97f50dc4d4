"""sheetsteer_step_sensors: the C observer and controller on the raw readings of samples.csv.

Plumbing: ``replay`` on a ``--sensing edges`` run's samples.csv (its raw_* columns) gives
the compiled loop's mode at every sample, its commands within 1e-9 relative (1e-12
absolute) and its estimates within 1e-9 mm and 1e-9 deg, over the observer kinds, the
rigid and compliant plants, a blackout, a stuck sensor, the speed interfaces, a seeded box
sample and on the fly.  Facts: a bad reading flagged valid never gives a non-finite
command and is reported (SHEETSTEER_BAD_MEASUREMENT, the bad bit), an encoder bad for
longer than meas_timeout_s stops the sheet safely, a time that does not advance is
refused with the state unchanged, and the C estimate lies within its designed bound of
the true pose.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

from fly_plan_support import build_fly_library, fly_onboard
from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.estimation.raw import N_RAW, RAW_COLUMNS
from sheetsteer.export import c as export_c
from sheetsteer.problem import Problem

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
CMD = ("cmd_theta1_ddot_rad_s2", "cmd_theta2_ddot_rad_s2", "cmd_phi1_dot_deg_s",
       "cmd_phi2_dot_deg_s")
EST = ("est_x_mm", "est_y_mm", "est_phi_deg")


def _export(tmp_path, sc) -> None:
    export_c.write_c(Problem.from_scenario(sc), tmp_path)
    sources = sorted(str(p) for p in tmp_path.glob("*.c"))
    proc = subprocess.run([CC, *STRICT, *sources, "-lm", "-o", str(tmp_path / "replay")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[:3000]


def _table(text: str) -> tuple[list[str], list[str], np.ndarray]:
    lines = text.strip().splitlines()
    head = lines[0].split(",")
    im = head.index("mode")
    rows = [ln.split(",") for ln in lines[1:]]
    vals = np.array([[float(v) for i, v in enumerate(r) if i != im] for r in rows])
    return [c for c in head if c != "mode"], [r[im] for r in rows], vals


def replay_agrees(tmp_path, sc) -> tuple:
    """Export, replay the run's samples.csv (the sheet begins from the first estimate, as
    the simulation's loops begin it), and compare."""
    res = simulate(sc)
    _export(tmp_path, sc)
    (tmp_path / "samples.csv").write_text(res.samples_csv())
    out = subprocess.run([str(tmp_path / "replay"), str(tmp_path / "samples.csv")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    head, modes, a = _table(res.samples_csv())
    head_c, modes_c, b = _table(out.stdout)
    assert head == head_c and set(RAW_COLUMNS) <= set(head)
    assert modes == modes_c
    for name in CMD:
        j = head.index(name)
        np.testing.assert_allclose(b[:, j], a[:, j], rtol=1e-9, atol=1e-12, err_msg=name)
    for name in EST:
        j = head.index(name)
        np.testing.assert_allclose(b[:, j], a[:, j], rtol=0.0, atol=1e-9, err_msg=name)
    return res, head, b


def test_replay_on_raw_readings_is_the_compiled_loop_on_the_paper_case(tmp_path):
    res, head, b = replay_agrees(tmp_path, paper_scenario(t_end_s=1.0, **EDGES))
    # an independent fact: after the first millisecond the C estimate is within 0.05 mm
    # and 0.01 deg of the true pose (the edge sensors' 10 um pixels, averaged)
    truth = res.estimates["truth_state"]
    k = slice(2, None)
    assert np.max(np.abs(b[k, head.index("est_x_mm")] - truth[k, 0])) < 0.05
    assert np.max(np.abs(b[k, head.index("est_y_mm")] - truth[k, 1])) < 0.05
    assert np.max(np.abs(b[k, head.index("est_phi_deg")] - np.degrees(truth[k, 2]))) < 0.01


@pytest.mark.parametrize("kw", [
    dict(plant="compliant", t_end_s=0.6),
    dict(edge_fault_sensor=2, edge_fault="stuck", edge_fault_at_s=0.2, edge_fault_for_s=0.3,
         t_end_s=0.8),
    dict(encoder_speed="edge_timing", obs_raw_speed=True, t_end_s=0.8),
], ids=["compliant", "stuck", "edge-timing"])
def test_replay_on_raw_readings_is_the_compiled_loop(tmp_path, kw):
    replay_agrees(tmp_path, paper_scenario(**EDGES, **kw))


@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    dict(),
    dict(observer="luenberger"),
    dict(plant="compliant"),
    dict(sheet_sensor_blackout_at_s=0.3, sheet_sensor_blackout_for_s=0.05),
    dict(edge_fault_sensor=3, edge_fault="stuck", edge_fault_at_s=0.3, edge_fault_for_s=0.5),
    dict(encoder_speed="window"),
    dict(encoder_speed="edge_timing", obs_raw_speed=True),
    dict(observer="luenberger", plant="compliant"),
], ids=["ekf", "luenberger", "compliant", "blackout", "stuck-lead", "window", "edge-timing",
        "luenberger-compliant"])
def test_replay_on_raw_readings_over_a_sheet(tmp_path, kw):
    replay_agrees(tmp_path, paper_scenario(t_end_s=3.0, **EDGES, **kw))


@pytest.mark.slow
def test_replay_on_raw_readings_on_the_fly(tmp_path):
    replay_agrees(tmp_path, on_the_fly_scenario(**EDGES))


@pytest.fixture(scope="module")
def fly_lib(tmp_path_factory):
    pytest.importorskip("casadi")
    return build_fly_library(tmp_path_factory.mktemp("fly_plans"))


def test_replay_on_raw_readings_on_the_fly_planned_at_the_hand_over(tmp_path, fly_lib,
                                                                    monkeypatch):
    """On the fly under edge sensing with reference "onboard": the compiled loop and the C
    both plan the sheet when it begins, at the acquisition's hand-over, from the estimate
    then, for the schedule's target moved on (nips.begin.plan_sheet): the C on the
    recorded raw readings gives the loop's mode at every sample, its commands within 1e-9
    relative (1e-12 absolute) and its estimates within 1e-9."""
    from sheetsteer.planning import library

    monkeypatch.setattr(library, "load", lambda sc, *a, **k: fly_lib)
    res, _, _ = replay_agrees(tmp_path, fly_onboard())
    s = res.summary()
    assert s["onboard_status"] == "planned" and s["onboard_view"] == "hand-over"
    assert s["onboard_t_begin_s"] > 0.02  # the acquisition hands over after ~28 ms


@pytest.mark.slow
def test_replay_on_raw_readings_at_a_box_corner(tmp_path):
    """At rest at a core-box corner whose side edge is outside its sensor's view: the sheet
    begins at the first sample from the estimate so far (the acquisition has not handed
    over), in the C as in the compiled loop."""
    replay_agrees(tmp_path, paper_scenario(t_end_s=3.0, x0_mm=-20.0, y0_mm=-10.0,
                                           phi0_deg=-5.0, **EDGES))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_replay_on_raw_readings_over_a_seeded_box_sample(tmp_path, seed):
    """Starts drawn from the core box (|x0| <= 20 mm, |y0| <= 10 mm, |phi0| <= 5 deg)."""
    rng = np.random.default_rng(seed)
    x0, y0, phi0 = rng.uniform(-1, 1, 3) * (20.0, 10.0, 5.0)
    replay_agrees(tmp_path, paper_scenario(t_end_s=3.0, x0_mm=float(x0), y0_mm=float(y0),
                                           phi0_deg=float(phi0), **EDGES))


# --- bad readings in C ------------------------------------------------------------------------
HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "sheetsteer_controller.h"
static const double RAW[][SS_N_RAW] = {
@ROWS@
};
static const double T[] = {@TIMES@};
static void readings(const double *r, sheetsteer_readings *rd)
{
    int i;
    for (i = 0; i < 3; ++i) {
        rd->edge_mm[i] = r[SS_R_EDGE_PER * i + SS_R_VALUE];
        rd->edge_valid[i] = r[SS_R_EDGE_PER * i + SS_R_VALID] > 0.5;
        rd->edge_age_s[i] = r[SS_R_EDGE_PER * i + SS_R_AGE];
        rd->edge_scans[i] = r[SS_R_EDGE_PER * i + SS_R_SCANS];
        rd->edge_view[i] = (int)r[SS_R_EDGE_PER * i + SS_R_VIEW];
    }
    for (i = 0; i < 2; ++i) {
        rd->wheel_count[i] = r[SS_R_COUNT + i];
        rd->steer_rad[i] = r[SS_R_STEER + i];
        rd->speed_rad_s[i] = 0.0; rd->speed_valid[i] = 0; rd->speed_t1_s[i] = 0.0;
        rd->speed_t2_s[i] = 0.0; rd->speed_var[i] = 0.0; rd->speed_stop[i] = 0;
        rd->speed_held_rad_s[i] = 0.0;
    }
}
int main(void)
{
    static sheetsteer_controller ctl;
    sheetsteer_params par;
    sheetsteer_readings rd;
    double cmd[4], before[SS_OBS_NF];
    int k, i, mode, st, same = 1;
    sheetsteer_params_default(&par);
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) return 3;
    for (k = 0; k < (int)(sizeof T / sizeof T[0]); ++k) {
        readings(RAW[k], &rd);
@CORRUPT@
        st = sheetsteer_step_sensors(&ctl, T[k], &rd, cmd, &mode);
        printf("%d %d %d %.17g %.17g %.17g %.17g %.17g\n", k, st, sheetsteer_bad_readings(&ctl),
               cmd[0], cmd[1], cmd[2], cmd[3], sheetsteer_estimate(&ctl)[0]);
    }
    /* a time that does not advance: refused, the observer unchanged */
    for (i = 0; i < SS_OBS_NF; ++i) before[i] = sheetsteer_estimate(&ctl)[i];
    st = sheetsteer_step_sensors(&ctl, T[k - 1], &rd, cmd, &mode);
    for (i = 0; i < SS_OBS_NF; ++i) same &= sheetsteer_estimate(&ctl)[i] == before[i];
    printf("time %d %d\n", st, same);
    /* the same, earlier, NaN, inf: refused, the whole controller's bytes unchanged and
     * the last command returned */
    {
        static sheetsteer_controller keep;
        const double bad_t[4] = {T[k - 1], T[k - 1] - 1e-3, NAN, INFINITY};
        double last[4], again[4];
        sheetsteer_step_sensors(&ctl, T[k - 1] + 5e-4, &rd, last, &mode);
        for (i = 0; i < 4; ++i) {
            keep = ctl;
            st = sheetsteer_step_sensors(&ctl, bad_t[i], &rd, again, &mode);
            printf("badtime %d %d %d %d\n", i, st, memcmp(&keep, &ctl, sizeof ctl) == 0,
                   memcmp(last, again, sizeof last) == 0);
        }
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def paper_raw(tmp_path_factory):
    """0.3 s of the paper case, its raw readings, and the exported library."""
    sc = paper_scenario(t_end_s=0.3, **EDGES)
    res = simulate(sc)
    d = tmp_path_factory.mktemp("lib")
    export_c.write_c(Problem.from_scenario(sc), d)
    return res, d


def _run_harness(tmp_path, paper_raw, corrupt: str) -> list[list[float]]:
    res, lib = paper_raw
    raw = res.estimates["raw"]
    assert raw.shape[1] == N_RAW

    def num(v):
        return "NAN" if math.isnan(v) else repr(float(v))

    rows = ",\n".join("{" + ", ".join(num(v) for v in r) + "}" for r in raw)
    text = (HARNESS.replace("@ROWS@", rows).replace("@CORRUPT@", corrupt)
            .replace("@TIMES@", ", ".join(repr(float(t)) for t in res.samples[:, 0])))
    (tmp_path / "h.c").write_text(text)
    exe = tmp_path / "h"
    proc = subprocess.run([CC, *STRICT, "-I", str(lib), str(tmp_path / "h.c"),
                           str(lib / "sheetsteer_controller.c"), str(lib / "sheetsteer_model.c"),
                           "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[:3000]
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return [ln.split() for ln in out.strip().splitlines()]


OK, BAD, SAFE, TIME = (export_c.STATUS.index(s) for s in ("OK", "BAD_MEASUREMENT",
                                                            "SAFE_STOP", "BAD_TIME"))


@pytest.mark.parametrize("corrupt, bit", [
    ("if (k >= 100 && k < 110) rd.edge_mm[0] = NAN;", 0),
    ("if (k >= 100 && k < 110) rd.edge_mm[1] = INFINITY;", 1),
    ("if (k >= 100 && k < 110) rd.edge_mm[2] = 1e6;", 2),
    ("if (k >= 100 && k < 110) rd.edge_age_s[0] = -1.0;", 0),
    ("if (k >= 100 && k < 110) rd.edge_view[1] = 7;", 1),
    ("if (k >= 100 && k < 110) rd.wheel_count[0] = NAN;", 3),
    ("if (k >= 100 && k < 110) rd.steer_rad[1] = 1e9;", 6),
], ids=["nan", "inf", "out-of-view", "negative-age", "bad-view", "count-nan", "steer-range"])
def test_a_bad_reading_is_missing_and_reported(tmp_path, paper_raw, corrupt, bit):
    """Ten samples with one reading bad: each is SHEETSTEER_BAD_MEASUREMENT with its bit,
    every command finite, the rest OK; the estimate stays finite and the run goes on."""
    out = _run_harness(tmp_path, paper_raw, corrupt)
    steps = [r for r in out if r[0] not in ("time", "badtime")]
    for r in steps:
        k, st, bad = int(r[0]), int(r[1]), int(r[2])
        assert all(math.isfinite(float(v)) for v in r[3:]), r
        if 100 <= k < 110:
            assert st == BAD and bad == 1 << bit, r
        else:
            assert st == OK and bad == 0, r
    clean = [r for r in _run_harness(tmp_path, paper_raw, "") if r[0] not in ("time",
                                                                              "badtime")]
    # the observer coasted: back on the clean run's estimate within 0.05 mm at the end
    assert abs(float(steps[-1][7]) - float(clean[-1][7])) < 0.05


def test_an_encoder_bad_for_longer_than_the_timeout_stops_safely(tmp_path, paper_raw):
    """A wheel count NaN from sample 100 on: BAD_MEASUREMENT until meas_timeout_s has
    passed, then SAFE_STOP (rest to rest: the wheels servoed to rest) for the rest of the
    sheet, with finite commands throughout."""
    out = [r for r in _run_harness(tmp_path, paper_raw, "if (k >= 100) rd.wheel_count[1] = NAN;")
           if r[0] not in ("time", "badtime")]
    sts = [int(r[1]) for r in out]
    assert all(math.isfinite(float(v)) for r in out for v in r[3:])
    assert SAFE in sts and sts.index(SAFE) > 100
    first = sts.index(SAFE)
    assert all(s == BAD for s in sts[100:first]) and all(s == SAFE for s in sts[first:])


def test_a_time_that_does_not_advance_is_refused_and_changes_nothing(tmp_path, paper_raw):
    """The last sample's time again: the observer's estimate unchanged; then the same time,
    an earlier one, NaN and inf after a good step: SHEETSTEER_BAD_TIME, the controller's
    bytes (observer, mode machine, held command) unchanged and the last command returned,
    as on the measured-pose step (tests/test_export_bad_measurements.py)."""
    out = _run_harness(tmp_path, paper_raw, "")
    assert ["time", str(TIME), "1"] in out
    assert [r for r in out if r[0] == "badtime"] == [
        ["badtime", str(i), str(TIME), "1", "1"] for i in range(4)]


def test_on_the_fly_the_c_reports_acquiring_until_the_hand_over(tmp_path, monkeypatch):
    """On the fly the C's step on raw readings returns SHEETSTEER_ACQUIRING, with the safe
    command, at every sample before the acquisition hands over, and begins the sheet at
    the sample where the Python loop begins it (its begin_sheet, spied); its commands there
    are the loop's."""
    from sheetsteer.engines import python_loop
    from sheetsteer.nips.begin import begin_sheet

    sc = on_the_fly_scenario(t_end_s=0.06, **EDGES)
    begun = []

    def spy(p, rp, x, y, phi, elapsed=0.0):
        begun.append(elapsed)
        return begin_sheet(p, rp, x, y, phi, elapsed)

    monkeypatch.setattr(python_loop, "begin_sheet", spy)
    res = python_loop.run(Problem.from_scenario(sc))
    (t_h,) = begun
    k_h = int(round(t_h * 2000.0))
    assert k_h > 0
    lib = tmp_path / "lib"
    export_c.write_c(Problem.from_scenario(sc), lib)
    out = _run_harness(tmp_path, (res, lib), "")
    steps = [r for r in out if r[0] not in ("time", "badtime")]
    acquiring = export_c.STATUS.index("ACQUIRING")
    sts = [int(r[1]) for r in steps]
    assert sts[:k_h] == [acquiring] * k_h and acquiring not in sts[k_h:], sts[:k_h + 3]
    cmds = np.array([[float(v) for v in r[3:7]] for r in steps])
    np.testing.assert_allclose(cmds, res.samples[:, 9:13], rtol=1e-9, atol=1e-12)
