"""The exported C controller's step time (issue 10, item 3), beside the Python controller's.

Run:  python benchmarks/bench_c_step.py [--passes 20]

For the paper scenario (2 kHz, sensor noise, compliant nips) with the paper's
reference and with the optimal one, it records a sampled run's measurements,
exports the controller (``sheetsteer export c``), builds a timing harness with
``cc -std=c99 -O2`` and replays the measurements through ``sheetsteer_step``
``--passes`` times (a reset between passes).  It reports the mean time per
step over whole runs, the mean per mode (each step timed on its own, so those
include the clock's own ~20-40 ns), the slowest step, and the Python
``Controller.step`` on the same samples as a ratio.  Target: <= 1 us per step.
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

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "sheetsteer_controller.h"

static double now(void)
{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    long n, k, passes = atol(argv[2]), p;
    double *rows, u[4], t0, total, worst = 0.0, per_mode[5] = {0}, sink = 0.0;
    long count[5] = {0};
    int mode;
    sheetsteer_params par; sheetsteer_controller ctl;
    (void)argc;
    fseek(f, 0, SEEK_END); n = ftell(f) / (8 * sizeof(double)); fseek(f, 0, SEEK_SET);
    rows = malloc(n * 8 * sizeof(double));
    if (fread(rows, 8 * sizeof(double), n, f) != (size_t)n) return 1;
    sheetsteer_params_default(&par);
    sheetsteer_init(&ctl, &par);
    t0 = now();
    for (p = 0; p < passes; ++p) {
        sheetsteer_reset(&ctl);
        for (k = 0; k < n; ++k) {
            sheetsteer_step(&ctl, rows[8 * k], rows + 8 * k + 1, u, &mode);
            sink += u[0];
        }
    }
    total = (now() - t0) / (passes * n);
    sheetsteer_reset(&ctl);
    for (k = 0; k < n; ++k) {
        double a = now(), b;
        sheetsteer_step(&ctl, rows[8 * k], rows + 8 * k + 1, u, &mode);
        b = now() - a;
        sink += u[1];
        per_mode[mode] += b; count[mode] += 1;
        if (b > worst) worst = b;
    }
    printf("%ld %.6g %.6g", n, total * 1e9, worst * 1e9);
    for (k = 1; k <= 4; ++k) printf(" %.6g", count[k] ? 1e9 * per_mode[k] / count[k] : 0.0);
    printf(" %g\n", sink == 12345.678 ? 1.0 : 0.0);
    free(rows);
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


def one(reference: str, passes: int, folder: Path) -> dict:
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
    srcs = [str(p) for p in d.glob("*.c") if p.name != "replay.c"]
    subprocess.run(["cc", "-std=c99", "-O2", *srcs, "-lm", "-o", str(d / "bench")], check=True)
    out = subprocess.run([str(d / "bench"), str(d / "meas.bin"), str(passes)],
                         capture_output=True, text=True, check=True).stdout.split()
    n, mean, worst, q1, q2, q3, q4 = (float(v) for v in out[:7])
    py = python_step_us(pb, res.samples)
    return dict(reference=reference, n=int(n), mean_ns=mean, worst_ns=worst,
                modes_ns=(q1, q2, q3, q4), python_us=py)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--passes", type=int, default=20)
    args = ap.parse_args()
    if shutil.which("cc") is None:
        print("no C compiler (cc): nothing to measure")
        return 1
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        for ref in ("paper", "optimal"):
            r = one(ref, args.passes, Path(tmp))
            q = ", ".join(f"q{k + 1} {v:.0f}" for k, v in enumerate(r["modes_ns"]) if v > 0)
            print(f"reference {ref:8s}: {r['n']} samples x {args.passes} passes: "
                  f"C step {r['mean_ns'] / 1000:.3f} us mean (target <= 1 us), "
                  f"slowest {r['worst_ns'] / 1000:.2f} us; per mode [ns, timed singly] {q}; "
                  f"Python Controller.step {r['python_us']:.1f} us "
                  f"({r['python_us'] * 1000 / r['mean_ns']:.0f}x the C)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
