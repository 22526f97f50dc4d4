"""The exported C controller's step time (issue 10, item 3), beside the Python controller's.

Run:  python benchmarks/bench_c_step.py [--passes 20]

For the paper scenario (2 kHz, sensor noise, compliant nips) with the paper's
reference and with the optimal one, it records a sampled run's measurements,
exports the controller (``sheetsteer export c``), builds a timing harness with
``cc -std=c99 -O2`` and replays the measurements through ``sheetsteer_step``
(the first step after each reset begins the sheet from its measurement).  It
reports:

* the mean CPU time per step over ``--passes`` whole runs (the process clock, which
  leaves out the time the shared machine runs others);
* the worst step: each sample is stepped ``--repeats`` (K) times from the same
  controller state and its least wall time kept (the monotonic clock: a call of
  ~20-40 ns, where the process clock's is a system call), so that preemption on a
  shared machine does not count; the worst is the largest of those over the samples
  (these single timings include the clock's own ~20-40 ns); the mean of them
  per mode;
* ``sheetsteer_begin_sheet``: each of ``--starts`` seeded starts of the core box
  and its 8 corners timed K times, the mean and the largest of the least times;
* the Python ``Controller.step`` on the same samples, as a ratio;
* on-board planning (``--reference onboard`` exports, ``ref_kind`` 2; skip with
  ``--no-plan``): the CPU time (``CLOCK_PROCESS_CPUTIME_ID``) of
  ``sheetsteer_begin_sheet`` from a start pose to the plan ready to track, over
  ``--plan-starts`` seeded poses plus the 8 corners of the core box (|x0| <= 20 mm,
  |y0| <= 10 mm, |phi0| <= 5 deg) and of the on-the-fly box at 500 mm/s (timing +-0.5 mm,
  |y0| <= 5 mm, |phi0| <= 2 deg): each pose's least of K, their median and worst (target
  2 ms), the statuses, and the largest relative difference of the C plan's T from the
  Python on-board planner's (numba) at the same pose.  The libraries are those of
  ``sheetsteer.planning.library`` (built on first use: minutes; cached).
* with the observer (issue 18, item 5): ``sheetsteer_step_sensors`` on the raw readings
  of a ``--sensing edges`` run (the paper case; EKF rigid and compliant, Luenberger): the
  mean CPU time over ``--passes`` whole runs (target <= 5 us) and the worst over the sheet, the
  largest over the samples of each sample's least of K repeats (target <= 20 us).

Nothing here is a test assertion.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import machine as host

#: what every harness begins with: the headers, the two clocks (wall and the process's
#: CPU time, which leaves out the time the shared machine runs others) and a loader
#: of a file of rows of doubles
PRELUDE = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "sheetsteer_controller.h"

static double now(void)
{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

static double cpu(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double *load(const char *path, long width, long *n)
{
    FILE *f = fopen(path, "rb");
    double *rows;
    fseek(f, 0, SEEK_END); *n = ftell(f) / (width * (long)sizeof(double)); fseek(f, 0, SEEK_SET);
    rows = malloc(*n * width * sizeof(double));
    if (fread(rows, width * sizeof(double), *n, f) != (size_t)*n) exit(1);
    fclose(f);
    return rows;
}

/* The two timings every harness takes, one clock rule for both:
 * MEAN_CPU: CPU time (cpu()) of PASSES whole runs of BODY after RESET, per call (N calls a
 *   pass), into MEAN: the process clock leaves out the time the shared machine runs others,
 *   and one reading per run costs nothing;
 * LEAST_OF_K: the least wall time (now(), a vDSO call of ~20-40 ns, where the process clock
 *   is a system call of several hundred) of K calls of STMT, each from WORK = SAVED, into
 *   BEST: the least of K leaves out preemption instead. */
#define MEAN_CPU(MEAN, PASSES, N, RESET, BODY) do {                                \
        long p_, k;                                                                 \
        double t0_ = cpu();                                                         \
        for (p_ = 0; p_ < (PASSES); ++p_) { RESET; for (k = 0; k < (N); ++k) { BODY; } } \
        (MEAN) = (cpu() - t0_) / ((double)(PASSES) * (N));                         \
    } while (0)
#define LEAST_OF_K(BEST, K, WORK, SAVED, STMT) do {                                \
        long r_;                                                                    \
        (BEST) = 1e30;                                                              \
        for (r_ = 0; r_ < (K); ++r_) {                                              \
            double a_, b_;                                                          \
            (WORK) = (SAVED);                                                       \
            a_ = now();                                                             \
            STMT;                                                                   \
            b_ = now() - a_;                                                        \
            if (b_ < (BEST)) (BEST) = b_;                                           \
        }                                                                           \
    } while (0)
"""

HARNESS = PRELUDE + r"""
/* argv: meas.bin (t + 7 measurements a row), starts.bin (3 a row), passes, K */
int main(int argc, char **argv)
{
    long n, n_starts, k, passes = atol(argv[3]), K = atol(argv[4]);
    double *rows = load(argv[1], 8, &n), *starts = load(argv[2], 3, &n_starts);
    double u[4], total, worst = 0.0, per_mode[8] = {0}, sink = 0.0, begin_sum = 0.0;
    double begin_worst = 0.0, best;
    long count[8] = {0};
    int mode;
    sheetsteer_params par; sheetsteer_controller ctl, c;
    (void)argc;
    sheetsteer_params_default(&par);
    sheetsteer_init(&ctl, &par);
    /* the mean: whole runs, a reset (the first step begins the sheet) between passes */
    MEAN_CPU(total, passes, n, sheetsteer_reset(&ctl),
             sheetsteer_step(&ctl, rows[8 * k], rows + 8 * k + 1, u, &mode); sink += u[0]);
    /* the worst: each sample's least over K repeats from the same state, the largest */
    sheetsteer_reset(&ctl);
    for (k = 0; k < n; ++k) {
        LEAST_OF_K(best, K, c, ctl, sheetsteer_step(&c, rows[8 * k], rows + 8 * k + 1, u, &mode));
        ctl = c;
        sink += u[1];
        if (mode > 0 && mode < 8) { per_mode[mode] += best; count[mode] += 1; }
        if (best > worst) worst = best;
    }
    /* begin_sheet: each start's least over K, their mean and the largest */
    for (k = 0; k < n_starts; ++k) {
        LEAST_OF_K(best, K, c, ctl, sheetsteer_begin_sheet(&c, 100.0, starts + 3 * k));
        sink += c.p.fixed[SS_N_FIXED - 1];
        begin_sum += best;
        if (best > begin_worst) begin_worst = best;
    }
    printf("%ld %.6g %.6g", n, total * 1e9, worst * 1e9);
    for (k = 1; k <= 4; ++k) printf(" %.6g", count[k] ? 1e9 * per_mode[k] / count[k] : 0.0);
    printf(" %.6g %.6g %ld %g\n", 1e9 * begin_sum / n_starts, 1e9 * begin_worst, n_starts,
           sink == 12345.678 ? 1.0 : 0.0);
    free(rows);
    free(starts);
    return 0;
}
"""


PLAN_HARNESS = PRELUDE + r"""
/* argv: starts file ("x y phi" a line: mm, mm, rad), K; prints, per start, the plan status,
 * T [s] and the least CPU time of K begin_sheet calls [s] */
int main(int argc, char **argv)
{
    static sheetsteer_controller ctl;
    sheetsteer_params par;
    double s[3];
    long K = argc > 2 ? atol(argv[2]) : 1, r;
    FILE *f = argc > 1 ? fopen(argv[1], "r") : 0;
    if (!f) return 2;
    sheetsteer_params_default(&par);
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) return 3;
    while (fscanf(f, "%lf %lf %lf", s, s + 1, s + 2) == 3) {
        double best = 1e30;
        for (r = 0; r < K; ++r) {
            double a = cpu(), b;
            sheetsteer_begin_sheet(&ctl, 0.0, s);
            b = cpu() - a;
            if (b < best) best = b;
        }
        printf("%d %.17g %.9g\n", sheetsteer_plan_status(&ctl), sheetsteer_plan_duration(&ctl),
               best);
    }
    fclose(f);
    return 0;
}
"""


def plan_poses(name: str, n: int, seed: int):
    """The box's 8 corners and n seeded poses, as the scenarios they start."""
    from bench_onboard import box_poses

    from sheetsteer import on_the_fly_scenario, paper_scenario

    if name == "core":
        lo, hi = (-20.0, -10.0, -5.0), (20.0, 10.0, 5.0)

        def make(x, y, p):
            return paper_scenario(x0_mm=x, y0_mm=y, phi0_deg=p, t_end_s=0.5,
                                  control_rate_hz=2000.0, reference="onboard")
    else:
        lo, hi = (-0.5, -5.0, -2.0), (0.5, 5.0, 2.0)

        def make(dx, y, p):
            return on_the_fly_scenario(500.0, timing_error_mm=dx, y0_mm=y, phi0_deg=p,
                                       control_rate_hz=2000.0, reference="onboard")
    return [make(*pose) for pose in box_poses(n, seed, lo, hi)]


def plan_time(name: str, n: int, seed: int, repeats: int, folder: Path) -> dict:
    """C on-board planning time over a box (the module docstring)."""
    import math

    from sheetsteer.export.c import write_c
    from sheetsteer.planning import library
    from sheetsteer.planning.onboard import plan_onboard
    from sheetsteer.problem import Problem

    scs = plan_poses(name, n, seed)
    lib = library.load(scs[0])
    pb = Problem.from_scenario(scs[0], onboard_library=lib)
    d = folder / f"plan_{name}"
    write_c(pb, d)
    (d / "plan_main.c").write_text(PLAN_HARNESS)
    starts = [(sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg)) for sc in scs]
    (d / "starts.txt").write_text("".join(f"{x!r} {y!r} {p!r}\n" for x, y, p in starts))
    srcs = [str(p) for p in d.glob("*.c") if p.name != "replay.c"]
    subprocess.run(["cc", "-std=c99", "-O2", *srcs, "-lm", "-o", str(d / "plan")], check=True)
    out = subprocess.run([str(d / "plan"), str(d / "starts.txt"), str(repeats)],
                         capture_output=True, text=True, check=True).stdout.split("\n")
    rows = [line.split() for line in out if line]
    status = np.array([int(r[0]) for r in rows])
    t_c = np.array([float(r[1]) for r in rows])
    cpu = np.array([float(r[2]) for r in rows])
    rel = 0.0
    for sc, st, t in zip(scs, status, t_c, strict=True):
        py = plan_onboard(sc, lib, start=None)
        if int(py.status) != st:
            rel = math.inf
        elif py.planned:
            rel = max(rel, abs(t - py.T_s) / py.T_s)
    return dict(box=name, poses=len(rows), planned=int((status == 0).sum()),
                statuses={int(k): int((status == k).sum()) for k in np.unique(status)},
                cpu_median_s=float(np.median(cpu)), cpu_max_s=float(cpu.max()),
                fallbacks=[(sc.x0_mm, sc.y0_mm, sc.phi0_deg, int(st))
                           for sc, st in zip(scs, status, strict=True) if st != 0],
                T_rel_diff_max=rel,
                library_bytes=lib.nbytes, library_hash=lib.hash)


HARNESS_SENSORS = PRELUDE + r"""
/* argv: raw.bin (t + SS_N_RAW a row), passes, K */
int main(int argc, char **argv)
{
    long n, k, passes = atol(argv[2]), K = atol(argv[3]);
    double *rows, total, worst = 0.0, sink = 0.0, u[4], least_sum = 0.0, best;
    sheetsteer_readings *rd;
    int mode;
    long width = 1 + SS_N_RAW;
    static sheetsteer_params par;
    static sheetsteer_controller ctl, c;
    (void)argc;
    rows = load(argv[1], width, &n);
    rd = malloc(n * sizeof *rd);
    for (k = 0; k < n; ++k) sheetsteer_readings_from_raw(rows + width * k + 1, rd + k);
    sheetsteer_params_default(&par);
    sheetsteer_init(&ctl, &par);
    MEAN_CPU(total, passes, n, sheetsteer_reset(&ctl),
             sheetsteer_step_sensors(&ctl, rows[width * k], rd + k, u, &mode); sink += u[0]);
    sheetsteer_reset(&ctl);
    for (k = 0; k < n; ++k) {
        LEAST_OF_K(best, K, c, ctl, sheetsteer_step_sensors(&c, rows[width * k], rd + k, u, &mode));
        ctl = c;
        sink += u[1];
        least_sum += best;
        if (best > worst) worst = best;
    }
    printf("%ld %.6g %.6g %.6g %g\n", n, total * 1e9, worst * 1e9, 1e9 * least_sum / n,
           sink == 12345.678 ? 1.0 : 0.0);
    free(rows);
    free(rd);
    return 0;
}
"""


def machine() -> str:
    cc = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    return f"{host()}, {cc}, load average {os.getloadavg()[0]:.2f}"


def python_step_us(pb, samples: np.ndarray) -> float:
    """Mean Controller.step time [us] of the Python controller on the recorded samples."""
    from sheetsteer.model.state import MEASURED

    ctl = pb.controller()
    y = np.zeros(9)
    t0 = time.perf_counter()
    for row in samples:
        y[list(MEASURED)] = row[2:9]
        ctl.step(row[0], y)
    return (time.perf_counter() - t0) / len(samples) * 1e6


def box_starts(n: int, seed: int = 18) -> np.ndarray:
    """n seeded starts of the core box and its 8 corners: x, y [mm], phi [rad]."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([-20.0, -10.0, -5.0]), np.array([20.0, 10.0, 5.0])
    pts = rng.uniform(lo, hi, size=(n, 3))
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                        for c in (lo[2], hi[2])])
    out = np.vstack([pts, corners])
    out[:, 2] = np.radians(out[:, 2])
    return np.ascontiguousarray(out)


def one(reference: str, passes: int, repeats: int, n_starts: int, folder: Path) -> dict:
    from sheetsteer import paper_scenario
    from sheetsteer.export.c import write_c
    from sheetsteer.problem import Problem
    from sheetsteer.simulate import simulate

    kw = dict(control_rate_hz=2000.0, sensor_noise=True, plant="compliant",
              reference=reference)
    if reference == "optimal":
        kw["t_end_s"] = 1.0
    sc = paper_scenario(**kw)
    res = simulate(sc)
    pb = Problem.from_scenario(sc)
    d = folder / reference
    write_c(pb, d)
    (d / "bench_main.c").write_text(HARNESS)
    rows = np.ascontiguousarray(res.samples[:, [0, 2, 3, 4, 5, 6, 7, 8]])
    rows.tofile(d / "meas.bin")
    box_starts(n_starts).tofile(d / "starts.bin")
    srcs = [str(p) for p in d.glob("*.c") if p.name != "replay.c"]
    subprocess.run(["cc", "-std=c99", "-O2", *srcs, "-lm", "-o", str(d / "bench")], check=True)
    out = subprocess.run([str(d / "bench"), str(d / "meas.bin"), str(d / "starts.bin"),
                          str(passes), str(repeats)],
                         capture_output=True, text=True, check=True).stdout.split()
    n, mean, worst, q1, q2, q3, q4, b_mean, b_worst, nb = (float(v) for v in out[:10])
    py = python_step_us(pb, res.samples)
    return dict(reference=reference, n=int(n), mean_ns=mean, worst_ns=worst,
                modes_ns=(q1, q2, q3, q4), python_us=py, begin_mean_ns=b_mean,
                begin_worst_ns=b_worst, n_starts=int(nb))


def observer_step(label: str, kw: dict, passes: int, repeats: int, folder: Path) -> dict:
    """``sheetsteer_step_sensors`` (the observer and the controller) on a ``--sensing edges``
    run's raw readings: mean and worst step [ns]."""
    from sheetsteer import paper_scenario
    from sheetsteer.export.c import write_c
    from sheetsteer.problem import Problem
    from sheetsteer.simulate import simulate

    sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, sensing="edges", **kw)
    res = simulate(sc)
    d = folder / f"sensors-{label}"
    write_c(Problem.from_scenario(sc), d)
    (d / "bench_main.c").write_text(HARNESS_SENSORS)
    rows = np.ascontiguousarray(np.column_stack([res.samples[:, 0], res.estimates["raw"]]))
    rows.tofile(d / "raw.bin")
    srcs = [str(p) for p in d.glob("*.c") if p.name != "replay.c"]
    subprocess.run(["cc", "-std=c99", "-O2", *srcs, "-lm", "-o", str(d / "bench")], check=True)
    out = subprocess.run([str(d / "bench"), str(d / "raw.bin"), str(passes), str(repeats)],
                         capture_output=True, text=True, check=True).stdout.split()
    return dict(label=label, n=int(float(out[0])), mean_ns=float(out[1]),
                worst_ns=float(out[2]), least_mean_ns=float(out[3]))


#: the observer variants timed: label -> scenario keywords
OBSERVER_CASES = {"ekf": dict(), "ekf-compliant": dict(plant="compliant"),
                  "luenberger": dict(observer="luenberger")}


def observer_section(passes: int, repeats: int, folder: Path) -> None:
    """Print the full step with the observer, per variant."""
    for label, kw in OBSERVER_CASES.items():
        r = observer_step(label, kw, passes, repeats, folder)
        print(f"step_sensors {label:13s}: {r['n']} samples: {r['mean_ns'] / 1000:.3f} us mean "
              f"CPU time over {passes} passes (target <= 5 us), worst "
              f"{r['worst_ns'] / 1000:.3f} us (target <= 20 us; the largest over the samples "
              f"of each sample's least of {repeats}; their mean "
              f"{r['least_mean_ns'] / 1000:.3f} us)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--passes", type=int, default=20, help="whole runs timed for the mean")
    ap.add_argument("--repeats", type=int, default=20,
                    help="K: repeats of each sample (and start) for its least time")
    ap.add_argument("--starts", type=int, default=200,
                    help="seeded box starts timed for begin_sheet (plus the 8 corners)")
    ap.add_argument("--plan-starts", type=int, default=200,
                    help="seeded poses of each box timed for on-board planning (plus 8 corners)")
    ap.add_argument("--seed", type=int, default=2026, help="the planning poses' seed")
    ap.add_argument("--no-plan", action="store_true", help="skip the on-board planning section")
    ap.add_argument("--only-plan", action="store_true", help="the on-board planning section only")
    ap.add_argument("--only-observer", action="store_true",
                    help="time only sheetsteer_step_sensors (the observer section)")
    ap.add_argument("--no-observer", action="store_true", help="skip the observer section")
    args = ap.parse_args()
    if shutil.which("cc") is None:
        print("no C compiler (cc): nothing to measure")
        return 1
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        if not (args.no_observer or args.only_plan):
            observer_section(args.passes, args.repeats, Path(tmp))
        if args.only_observer:
            return 0
        for ref in () if args.only_plan else ("paper", "optimal"):
            r = one(ref, args.passes, args.repeats, args.starts, Path(tmp))
            q = ", ".join(f"q{k + 1} {v:.0f}" for k, v in enumerate(r["modes_ns"]) if v > 0)
            print(f"reference {ref:8s}: {r['n']} samples: C step {r['mean_ns'] / 1000:.3f} us "
                  f"mean CPU time over {args.passes} passes (target <= 1 us), worst "
                  f"{r['worst_ns'] / 1000:.3f} us (the largest over the samples of each "
                  f"sample's least of {args.repeats}); per mode [ns, least of "
                  f"{args.repeats}] {q}; Python Controller.step {r['python_us']:.1f} us "
                  f"({r['python_us'] * 1000 / r['mean_ns']:.0f}x the C)")
            print(f"{'':20s}begin_sheet {r['begin_mean_ns'] / 1000:.3f} us mean, "
                  f"{r['begin_worst_ns'] / 1000:.3f} us worst over {r['n_starts']} box "
                  f"starts (each start's least of {args.repeats})")
        for name in () if args.no_plan else ("core", "fly"):
            r = plan_time(name, args.plan_starts, args.seed, args.repeats, Path(tmp))
            print(f"on-board planning, {name} box: C begin_sheet from the start pose to the "
                  f"plan ready, CPU {r['cpu_median_s'] * 1e3:.3f} ms median, "
                  f"{r['cpu_max_s'] * 1e3:.3f} ms worst over {r['poses']} poses (each "
                  f"pose's least of {args.repeats}; target <= 2 ms); planned "
                  f"{r['planned']}/{r['poses']} (statuses {r['statuses']}); C T vs the "
                  f"Python planner's: {r['T_rel_diff_max']:.1e} rel at most; tables "
                  f"{r['library_bytes'] / 1e6:.3f} MB ({r['library_hash']})")
            for x, y, p, st in r["fallbacks"]:
                print(f"{'':20s}fallback at x0 {x:.3f} mm, y0 {y:.3f} mm, phi0 {p:.3f} deg: "
                      f"status {st}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
