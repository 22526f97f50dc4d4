"""Bad measurements and bad times on the board (issue 18, item 4), in C and through FMPy.

A C harness drives the exported library (built with the strict flags, and again under
AddressSanitizer and UndefinedBehaviorSanitizer):

* each ``meas[]`` slot NaN, +-inf or out of its range after a good sample: the status is
  SHEETSTEER_BAD_MEASUREMENT, the bad slots are named, and the command is exactly the one
  a second controller gives on the value held (the pose) or coasted on the last command
  (speed += acceleration T, angle += rate T);
* a slot bad for longer than ``meas_timeout_s``: SHEETSTEER_SAFE_STOP from the first sample
  the rule predicts, with the documented safe command computed here by hand (at rest the
  wheels to zero, on the fly to the process speed, the steering to zero, within the safe
  bounds), latched until the next sheet; with every slot bad the coasted wheels come to
  rest no faster than the acceleration bound allows;
* a time that does not advance (the same, earlier, NaN, inf) is refused with
  SHEETSTEER_BAD_TIME and the controller's bytes unchanged; so is a begin_sheet before the
  last step, and a bad start pose (SHEETSTEER_BAD_MEASUREMENT);
* before a sheet has begun, a bad pose gets the safe command and the next good one begins
  the sheet at its own time;
* 20,000 steps with random corruption: every command finite.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario
from sheetsteer.export import c as export_c
from sheetsteer.nips import board
from sheetsteer.problem import Problem

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
SANITIZE = ["-std=c99", "-Wall", "-Wextra", "-fsanitize=address,undefined",
            "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1"]
RATE = 2000.0
ST = {s: k for k, s in enumerate(export_c.STATUS)}

_HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "sheetsteer_controller.h"

#define T (1.0 / 2000.0)
static const double GOOD[7] = {GOOD_MEAS};
static sheetsteer_params par;

static void fresh(sheetsteer_controller *c)
{
    if (sheetsteer_init(c, &par) != SHEETSTEER_OK) { printf("init failed\n"); }
}

static int finite4(const double *u)
{
    return isfinite(u[0]) && isfinite(u[1]) && isfinite(u[2]) && isfinite(u[3]);
}

static unsigned long long rng = 88172645463325252ULL;
static double uniform(void)
{
    rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17;
    return (double)(rng >> 11) * (1.0 / 9007199254740992.0);
}

int main(void)
{
    static const double bad_pose[4][3] = {{NAN, 0, 0}, {500.0, 0, 0}, {0, 0, 0.8}, {0, 1e300, 0}};
    const double bad_values[4] = {NAN, INFINITY, -INFINITY, 1e300};
    const double out_of_range[7] = {500.0, 200.0, 0.8, WHEEL_OUT, -WHEEL_OUT, STEER_OUT,
                                    -STEER_OUT};
    sheetsteer_controller a, b, keep;
    double u0[4], u[4], v[4], m[7];
    int mode, st, k, i, kind, n_bad = 0;
    long step;
    sheetsteer_params_default(&par);

    /* 1: one bad slot after a good sample */
    for (k = 0; k < 7; ++k) {
        for (kind = 0; kind < 5; ++kind) {
            fresh(&a);
            sheetsteer_step(&a, 0.0, GOOD, u0, &mode);
            b = a;
            memcpy(m, GOOD, sizeof m);
            m[k] = kind < 4 ? bad_values[kind] : out_of_range[k];
            st = sheetsteer_step(&a, T, m, u, &mode);
            memcpy(m, GOOD, sizeof m);
            if (k >= SS_N_POSE) m[k] = GOOD[k] + T * u0[k - SS_N_POSE];
            sheetsteer_step(&b, T, m, v, &mode);
            printf("slot %d %d %d %d %d %d\n", k, kind, st, sheetsteer_bad_slots(&a),
                   memcmp(u, v, sizeof u) == 0, finite4(u));
        }
    }
    /* 2: the pose bad from the second sample on: coasting, then the safe command */
    fresh(&a);
    sheetsteer_step(&a, 0.0, GOOD, u, &mode);
    memcpy(m, GOOD, sizeof m);
    m[0] = NAN;
    for (step = 1; step <= 20; ++step) {
        st = sheetsteer_step(&a, step * T, m, u, &mode);
        if (st == SHEETSTEER_SAFE_STOP) break;
    }
    printf("safe %ld %.17g %.17g %.17g %.17g\n", step, u[0], u[1], u[2], u[3]);
    st = sheetsteer_step(&a, (step + 1) * T, GOOD, u, &mode);
    printf("latched %d\n", st);
    st = sheetsteer_begin_sheet(&a, (step + 2) * T, GOOD);
    printf("next-sheet %d %d\n", st, sheetsteer_step(&a, (step + 2) * T, GOOD, u, &mode));

    /* 3: every slot bad, the wheels at 50 rad/s, meas_timeout_s = 0: the safe command
     * from the first bad sample brings the coasted wheels (an ideal actuator: speed +=
     * acceleration T, as the controller coasts them) to rest */
    {
        double w = 50.0, amax = 0.0, t_rest = -1.0, t_safe = -1.0, w_safe = 0.0;
        const double all_bad[7] = {NAN, NAN, NAN, NAN, NAN, NAN, NAN};
        par.meas_timeout_s = 0.0;
        fresh(&a);
        memcpy(m, GOOD, sizeof m);
        m[3] = m[4] = w;
        m[5] = m[6] = 0.0;
        sheetsteer_step(&a, 0.0, m, u, &mode);
        for (step = 1; step < 400; ++step) {
            w += T * u[0];
            st = sheetsteer_step(&a, step * T, all_bad, u, &mode);
            if (st != SHEETSTEER_SAFE_STOP) break;
            if (t_safe < 0) { t_safe = step * T; w_safe = w; }
            if (fabs(u[0]) > amax) amax = fabs(u[0]);
            if (t_rest < 0 && fabs(w) < 1e-9) t_rest = step * T;
        }
        printf("rest %ld %.17g %.17g %.17g %.17g %.17g %.17g\n", step, t_safe, w_safe, t_rest,
               amax, w, u[0]);
        sheetsteer_params_default(&par);
    }

    /* 4: times that do not advance, and bad begins: refused, nothing changed */
    fresh(&a);
    sheetsteer_step(&a, 0.0, GOOD, u, &mode);
    sheetsteer_step(&a, T, GOOD, u, &mode);
    {
        const double times[4] = {T, 0.5 * T, NAN, INFINITY};
        for (i = 0; i < 4; ++i) {
            keep = a;
            st = sheetsteer_step(&a, times[i], GOOD, v, &mode);
            printf("time %d %d %d %d\n", i, st, memcmp(&keep, &a, sizeof a) == 0,
                   memcmp(u, v, sizeof u) == 0);
        }
        keep = a;
        st = sheetsteer_begin_sheet(&a, 0.5 * T, GOOD);
        printf("begin-early %d %d\n", st, memcmp(&keep, &a, sizeof a) == 0);
        for (i = 0; i < 4; ++i) {
            keep = a;
            st = sheetsteer_begin_sheet(&a, 2.0 * T, bad_pose[i]);
            printf("begin-bad %d %d %d\n", i, st, memcmp(&keep, &a, sizeof a) == 0);
        }
        printf("null %d %d %d\n", sheetsteer_step(0, T, GOOD, u, &mode),
               sheetsteer_step(&a, 2.0 * T, 0, u, &mode),
               sheetsteer_begin_sheet(&a, 2.0 * T, 0));
        sheetsteer_reset(&a); /* a new time base */
        printf("after-reset %d\n", sheetsteer_step(&a, 0.0, GOOD, u, &mode));
    }

    /* 5: before a sheet has begun, a bad pose: the safe command; then a good one begins it */
    fresh(&a);
    memcpy(m, GOOD, sizeof m);
    m[1] = NAN;
    st = sheetsteer_step(&a, 0.1, m, u, &mode);
    printf("unbegun %d %d %d %.17g %.17g\n", st, mode, a.begun, u[0], u[2]);
    fresh(&b);
    sheetsteer_begin_sheet(&b, 0.1 + T, GOOD);
    sheetsteer_step(&a, 0.1 + T, GOOD, u, &mode);
    sheetsteer_step(&b, 0.1 + T, GOOD, v, &mode);
    printf("begins %d %d\n", a.begun, memcmp(u, v, sizeof u) == 0);

    /* 6: random corruption over a run */
    fresh(&a);
    for (step = 0; step < 20000; ++step) {
        memcpy(m, GOOD, sizeof m);
        for (k = 0; k < 7; ++k) {
            double r = uniform();
            if (r < 0.02) m[k] = NAN;
            else if (r < 0.03) m[k] = (uniform() < 0.5 ? -1.0 : 1.0) * INFINITY;
            else if (r < 0.04) m[k] = (uniform() - 0.5) * 1e6;
            else if (r < 0.05) m[k] = (uniform() - 0.5) * 1e300;
        }
        if (step % 5000 == 4999) sheetsteer_begin_sheet(&a, step * T, GOOD);
        st = sheetsteer_step(&a, step * T, m, u, &mode);
        if (!finite4(u)) ++n_bad;
    }
    printf("fuzz %d\n", n_bad);
    return 0;
}
"""


def _harness(pb: Problem, good: list[float], folder: Path, flags: list[str],
             env: dict | None = None) -> dict[str, list[list[str]]]:
    export_c.write_c(pb, folder)
    bp = board.board_defaults(pb.scenario)
    text = (_HARNESS.replace("GOOD_MEAS", ", ".join(repr(v) for v in good))
            .replace("WHEEL_OUT", repr(float(1.001 * bp[board.BP_WHEEL_MAX])))
            .replace("STEER_OUT", repr(float(1.001 * bp[board.BP_STEER_MAX]))))
    (folder / "h.c").write_text(text)
    srcs = [str(folder / n) for n in ("h.c", "sheetsteer_controller.c", "sheetsteer_model.c")]
    exe = folder / "h"
    proc = subprocess.run([CC, *flags, *srcs, "-lm", "-o", str(exe)], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    if "-Werror" in flags:
        assert proc.stderr == "", proc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    out: dict[str, list[list[str]]] = {}
    for ln in run.stdout.splitlines():
        w = ln.split()
        out.setdefault(w[0], []).append(w[1:])
    return out


#: a good sample: the paper start, the wheels turning at 1 rad/s, a little steering
GOOD = [-10.0, 10.0, math.radians(4.0), 1.0, 1.0, 0.01, -0.02]


def _check(out, sc, good) -> None:
    g = sc.gains
    bp = board.board_defaults(sc)
    # 1: every slot, every kind of bad value: reported, named, the held/coasted command
    rows = out["slot"]
    assert len(rows) == 7 * 5
    for k, kind, st, slots, same, finite in (map(int, r) for r in rows):
        assert st == ST["BAD_MEASUREMENT"], (k, kind)
        assert slots == (7 if k < board.N_POSE else 1 << k), (k, kind, slots)
        assert same == 1 and finite == 1, (k, kind)
    # 2: the first sample past meas_timeout_s (the pose good at t = 0 only) is safe
    first = next(k for k in range(1, 21) if k / RATE - 0.0 > bp[board.BP_TIMEOUT])
    step, *u = out["safe"][0]
    assert int(step) == first
    w = board.safe_wheel_speed(sc.reference.process_speed_mm_s, sc.mechanism.r_mm)
    amax, smax = bp[board.BP_SAFE_ACCEL], bp[board.BP_SAFE_STEER_RATE]
    want = [max(-amax, min(amax, -g.wheel_servo * (good[3] - w))),
            max(-amax, min(amax, -g.wheel_servo * (good[4] - w))),
            max(-smax, min(smax, -g.steer_servo * good[5])),
            max(-smax, min(smax, -g.steer_servo * good[6]))]
    assert [float(v) for v in u] == pytest.approx(want, rel=1e-15, abs=1e-12)
    assert int(out["latched"][0][0]) == ST["SAFE_STOP"]
    assert [int(v) for v in out["next-sheet"][0]] == [ST["OK"], ST["OK"]]
    # 3: from the first safe sample on, the wheels come to the safe speed no faster than
    # the bound allows, never beyond it, and stay there
    n, t_safe, w_safe, t_rest, a_seen, w_end, u_end = (float(v) for v in out["rest"][0])
    assert n == 400 and t_safe == 1 / RATE and a_seen <= amax * (1 + 1e-15)
    assert w_end == pytest.approx(w, abs=1e-9) and abs(u_end) < 1e-6
    if w == 0.0:
        t_min = abs(w_safe) / amax  # at the bound all the way
        assert t_safe + t_min - 1e-12 <= t_rest + 1 / RATE <= t_safe + t_min + 3 / RATE
    # 4: times and begins refused, the state's bytes unchanged
    assert [r[1:] for r in out["time"]] == [[str(ST["BAD_TIME"]), "1", "1"]] * 4
    assert out["begin-early"][0] == [str(ST["BAD_TIME"]), "1"]
    assert [r[1:] for r in out["begin-bad"]] == [[str(ST["BAD_MEASUREMENT"]), "1"]] * 4
    assert [int(v) for v in out["null"][0]] == [-1, -1, -1]
    assert int(out["after-reset"][0][0]) == ST["OK"]
    # 5: not begun: the safe command; then the good pose begins the sheet at its time
    st, mode, begun, a1, r1 = out["unbegun"][0]
    assert (int(st), int(mode), int(begun)) == (ST["BAD_MEASUREMENT"], 3, 0)
    assert float(a1) == want[0] and float(r1) == want[2]
    assert out["begins"][0] == ["1", "1"]
    # 6: never a non-finite command
    assert out["fuzz"][0] == ["0"]


@needs_cc
def test_bad_measurements_at_rest(tmp_path):
    sc = paper_scenario(control_rate_hz=RATE)
    _check(_harness(Problem.from_scenario(sc), GOOD, tmp_path, STRICT), sc, GOOD)


@needs_cc
def test_bad_measurements_on_the_fly(tmp_path):
    """On the fly the safe command holds the process speed: wheels 1 rad/s above it are
    servoed back to it, not stopped."""
    sc = on_the_fly_scenario(500.0, control_rate_hz=RATE)
    w = sc.reference.process_speed_mm_s / sc.mechanism.r_mm  # 50 rad/s
    good = [sc.x0_mm, 5.0, math.radians(2.0), w + 1.0, w + 1.0, 0.01, -0.02]
    out = _harness(Problem.from_scenario(sc), good, tmp_path, STRICT)
    _check(out, sc, good)
    assert float(out["safe"][0][1]) == pytest.approx(-sc.gains.wheel_servo * 1.0, rel=1e-12)


@needs_cc
def test_bad_measurements_under_the_sanitizers(tmp_path):
    sc = paper_scenario(control_rate_hz=RATE)
    out = _harness(Problem.from_scenario(sc), GOOD, tmp_path, SANITIZE,
                   env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
                        "UBSAN_OPTIONS": "print_stacktrace=1"})
    _check(out, sc, GOOD)


def test_the_board_kernels_by_hand():
    """pose_plausible and safe_command in Python, against the rules they state."""
    sc = paper_scenario()
    bp = board.board_defaults(sc)
    b, half = sc.mechanism.b_mm, sc.sheet_length_mm / 2 - 10.0
    ok = board.pose_plausible
    assert ok(0.0, 0.0, 0.0, b, sc.sheet_length_mm, sc.sheet_width_mm) == 1.0
    # the nips at x = 0 lie half - |x| inside the sheet's long edges: 10 mm margin at half
    assert ok(half, 0.0, 0.0, b, sc.sheet_length_mm, sc.sheet_width_mm) == 1.0
    assert ok(half + 1e-9, 0.0, 0.0, b, sc.sheet_length_mm, sc.sheet_width_mm) == 0.0
    assert ok(0.0, 0.0, math.radians(45.0), b, sc.sheet_length_mm, sc.sheet_width_mm) == 0.0
    assert ok(math.nan, 0.0, 0.0, b, sc.sheet_length_mm, sc.sheet_width_mm) == 0.0
    held = np.array([0, 0, 0, 3.0, -1.0, 0.1, -0.15])
    u = board.safe_command(held, 0.0, 10.0, 1000.0, 50.0, bp)
    assert u == pytest.approx((-3000.0, 1000.0, -5.0, 7.5))  # below the bounds
    u = board.safe_command(held, 0.0, 10.0, 1e6, 1e4, bp)  # the bounds
    assert u == pytest.approx((-bp[board.BP_SAFE_ACCEL], bp[board.BP_SAFE_ACCEL],
                               -bp[board.BP_SAFE_STEER_RATE], bp[board.BP_SAFE_STEER_RATE]))
    assert board.safe_wheel_speed(500.0, 10.0) == 50.0


# --- through FMPy: the controller FMU ------------------------------------------------------
def test_the_controller_fmu_coasts_then_stops_safely(tmp_path):
    """The controller FMU fed a NaN skew from its second point on: status 4 (bad
    measurement) until meas_timeout_s has passed, then 5 with the safe command, in the
    FMU's units (rad/s^2, deg/s)."""
    pytest.importorskip("fmpy")
    if CC is None:
        pytest.skip("no C compiler")
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    from sheetsteer.export import fmu

    sc = paper_scenario(control_rate_hz=RATE)
    path = fmu.write_fmu(Problem.from_scenario(sc), "controller", tmp_path / "ctl.fmu")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(path)), instanceName="c",
                  modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    meas = {"meas_x_mm": -10.0, "meas_y_mm": 10.0, "meas_phi_deg": 4.0,
            "meas_theta1_dot_rad_s": 1.0, "meas_theta2_dot_rad_s": 1.0,
            "meas_phi1_deg": 0.5, "meas_phi2_deg": -1.0}
    cmd = [n for n in vr if n.startswith("cmd_")]
    statuses = []
    for k in range(20):
        if k == 1:
            meas["meas_phi_deg"] = math.nan
        s.setFloat64([vr[n] for n in meas], list(meas.values()))
        (st,) = s.getInt32([vr["status"]])
        u = s.getFloat64([vr[n] for n in cmd])
        assert np.all(np.isfinite(u))
        statuses.append(st)
        s.doStep(k / RATE, 1.0 / RATE)
    first = next(k for k in range(1, 21) if k / RATE > board.MEAS_TIMEOUT_S)
    assert statuses == [0] + [4] * (first - 1) + [5] * (20 - first)
    g = sc.gains
    assert u[0] == pytest.approx(-g.wheel_servo * 1.0, rel=1e-12)
    assert u[2] == pytest.approx(-g.steer_servo * 0.5, rel=1e-12)  # deg/s from deg
    assert u[3] == pytest.approx(g.steer_servo * 1.0, rel=1e-12)
    s.terminate()
    s.freeInstance()
