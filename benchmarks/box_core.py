"""The core issue's box of initial errors: convergence time, steering, switches, wall time.

Run: python benchmarks/box_core.py [--n 50] [--seed 2026] [--engine reference|fast]
Prints one row per maneuver and a summary; the same sample as tests/test_simulate.py.
"""

from __future__ import annotations

import argparse
import itertools
import platform
import time

import numpy as np

from sheetsteer import paper_scenario, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--engine", choices=("fast", "reference"), default="reference")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    cases = list(itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)))
    cases += [(0.0, 10.0, 5.0), (0.0, -10.0, -5.0), (0.0, 5.0, -3.0), (0.0, 0.0, 0.0)]
    cases += [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, args.n),
                                                 rng.uniform(-10, 10, args.n),
                                                 rng.uniform(-5, 5, args.n)])]
    rows = []
    t0 = time.perf_counter()
    for k, (x0, y0, p0) in enumerate(cases):
        res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=15.0),
                       engine=args.engine)
        s = res.summary()
        tc = s["t_converged_s"]
        rows.append((s["converged"], np.inf if tc is None else tc, s["max_abs_steering_deg"],
                     s["switch_count"], res.wall_time_s))
        print(f"{k:3d} x0={x0:+7.2f} y0={y0:+7.2f} phi0={p0:+6.2f}  conv={s['converged']!s:5} "
              f"t_conv={rows[-1][1]:6.3f} s  steer={rows[-1][2]:5.2f} deg "
              f"switches={rows[-1][3]:2d}  wall={rows[-1][4]:.2f} s", flush=True)
    a = np.array(rows, dtype=float)
    machine = platform.processor() or platform.machine()
    print(f"\n{len(cases)} maneuvers ({args.engine} engine) on {machine}, "
          f"python {platform.python_version()}: converged {int(a[:, 0].sum())}/{len(cases)}; "
          f"t_converged max {a[:, 1].max():.3f} s, median {np.median(a[:, 1]):.3f} s; "
          f"max |steering| {a[:, 2].max():.2f} deg; switches max {int(a[:, 3].max())}; "
          f"wall per run median {np.median(a[:, 4]):.2f} s; total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
