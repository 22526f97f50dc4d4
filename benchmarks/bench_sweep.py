"""Benchmarks of the fast-engine issue, side by side in one run (ratios, not assertions).

Run: python benchmarks/bench_sweep.py [--n 2000] [--quick]

(a) one paper-scenario run, fast against reference, warm, as a ratio;
(b) sweep throughput in runs/s for N runs of the core box, 1 and 2 local workers;
(c) the cost in microseconds of one controller evaluation called from Python;
plus compile time (cold, in a fresh process) and peak memory of the sweep process.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def best_of(fn, k):
    times = []
    for _ in range(k):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    from sheetsteer import paper_scenario, simulate
    from sheetsteer.engines import fast
    from sheetsteer.nips.automaton import flow_q1
    from sheetsteer.problem import system_of
    from sheetsteer.studies.sweep import sweep

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
          f"{platform.python_version()}, numpy {np.__version__}")
    cold = subprocess.run([sys.executable, "-c", "from sheetsteer.engines import fast; "
                           "print(fast.warmup())"], capture_output=True, text=True,
                          env={**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp()})
    print(f"compile, cold (fresh cache): {float(cold.stdout.strip()):.2f} s")
    print(f"compile or cache load, this process: {fast.warmup():.2f} s")

    # (a) paper scenario, warm
    sc = paper_scenario()
    k = 2 if args.quick else 5
    t_ref = best_of(lambda: simulate(sc, engine="reference"), max(1, k // 2))
    t_fast = best_of(lambda: simulate(sc, engine="fast"), k)
    print(f"(a) paper scenario: reference {t_ref * 1e3:.1f} ms, fast {t_fast * 1e3:.2f} ms, "
          f"ratio {t_ref / t_fast:.0f}x")

    # (c) one controller evaluation from Python (q1 closed loop: reference, law, plant)
    res = simulate(sc, engine="fast")
    xs = res.x[len(res.t) // 4].copy()
    p = system_of(sc).packed
    n_eval = 2000
    t_py = best_of(lambda: [flow_q1(0.3, xs, p) for _ in range(n_eval)], 3) / n_eval
    import numba

    from sheetsteer.control.feedback_linearization import normal_mode_kernel
    from sheetsteer.nips.automaton import P, reference_of

    @numba.njit(cache=False)
    def q1_law(t, xs, p):  # the q1 control law alone, compiled from the same kernels
        return normal_mode_kernel(t, xs, reference_of(t, p), p[P.K_X], p[P.Q_X], p[P.K_Y],
                                  p[P.Q_Y], p[P.K_PHI], p[P.Q_PHI], p[P.Q_DELTA], p[P.R],
                                  p[P.B])

    q1_law(0.3, xs, p)
    t_jit = best_of(lambda: [q1_law(0.3, xs, p) for _ in range(n_eval)], 3) / n_eval
    t_law_py = best_of(lambda: [q1_law.py_func(0.3, xs, p) for _ in range(n_eval)], 3) / n_eval
    print(f"(c) one q1 control-law evaluation called from Python: compiled {t_jit * 1e6:.2f} us,"
          f" interpreted {t_law_py * 1e6:.1f} us (whole closed-loop flow, interpreted: "
          f"{t_py * 1e6:.1f} us)")

    # (b) sweep throughput, 1 and 2 workers, same cases
    with tempfile.TemporaryDirectory() as d:
        rates = {}
        peak0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        for w in (1, 2):
            r = sweep(args.n, seed=1, out=Path(d) / f"w{w}.parquet", workers=w)
            rates[w] = r.runs_per_s
            print(f"(b) sweep N={args.n}, {w} worker(s): {r.runs_per_s:.1f} runs/s "
                  f"(work {r.wall_s:.2f} s; start-up {r.startup_s:.2f} s apart)")
        print(f"(b) scaling 1 -> 2 workers: {rates[2] / rates[1]:.2f}x")
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(f"peak RSS of the driving process: {peak / 1024:.0f} MB (before sweeps "
              f"{peak0 / 1024:.0f} MB)")


if __name__ == "__main__":
    main()
