"""CPU time of every engine path, best of N, through the public API only: for an A/B of two trees.

Run, alternating the two trees in fresh processes (a 10 ms run moves by +-30 % on a shared
machine, so compare the least of several rounds, by CPU time):

    for r in 1 2 3; do
      python benchmarks/engine_cpu.py --repeat 7
      PYTHONPATH=/path/to/other/src NUMBA_CACHE_DIR=/tmp/nbc-other \\
          /path/to/other/venv/bin/python benchmarks/engine_cpu.py --repeat 7
    done

Prints one JSON line of the least CPU seconds of ``--repeat`` calls of: ``run_metrics``
(a sweep's run: no rows) on the continuous engine, summed over 6 box cases, and on the
sampled-data loop (15 s at 2 kHz with noise, rigid and compliant; 3 s with edge sensing);
``simulate`` (rows recorded) on the continuous engine and on each sampled plant.  Only
``simulate`` and ``run_metrics`` are called, so both trees may differ in everything behind
them.  Nothing here is a test assertion.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.simulate import run_metrics


def cpu_best(fn, k: int) -> float:
    """Least CPU time of this process over k calls of fn [s]."""
    best = float("inf")
    for _ in range(k):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="calls per figure (7)")
    n = ap.parse_args().repeat
    rng = np.random.default_rng(2026)
    box = [dict(x0_mm=a, y0_mm=b, phi0_deg=c) for a, b, c in
           zip(rng.uniform(-20, 20, 6), rng.uniform(-10, 10, 6), rng.uniform(-5, 5, 6),
               strict=True)]
    out = {}
    cont = [paper_scenario(t_end_s=15.0, **c) for c in box]
    run_metrics(cont[0])
    simulate(cont[0])  # compile or load the cache first
    out["cont_row"] = sum(cpu_best(lambda sc=sc: run_metrics(sc), n) for sc in cont)
    out["cont_sim"] = cpu_best(lambda: simulate(cont[0]), n)
    for plant in ("rigid", "compliant"):
        sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, plant=plant,
                            t_end_s=15.0, **box[1])
        run_metrics(sc)
        simulate(sc)
        out[f"{plant}_row"] = cpu_best(lambda sc=sc: run_metrics(sc), n)
        out[f"{plant}_sim"] = cpu_best(lambda sc=sc: simulate(sc), n)
    sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, sensing="edges", t_end_s=3.0)
    run_metrics(sc)
    out["edges_row"] = cpu_best(lambda: run_metrics(sc), n)
    print("JSON" + json.dumps(out))


if __name__ == "__main__":
    main()
