"""Planning time and optima of the time-optimal planner (issue 9, part 1).

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py [--repeat 5] [--intervals 60] [--box N]

For each case it prints the optimum (T* or the on-the-fly travel), the median
and spread of the planning time over ``--repeat`` plans (the NLP is built once
per grid size and cached; its build time is printed apart), the IPOPT
iterations, and the re-simulation error of the plan's final pose (scipy DOP853,
rtol = atol = 1e-12, the plan's held inputs).

``--box N`` also times what a run on reference = "optimal" plans before it
starts, over the core box (benchmarks/bench_optimal.py's sample with N random
poses): the optimum (cold, from the guess), the tracked plan at
plan_limit_fraction (warm, from the optimum) and its table, per pose, median
and worst, with the machine's load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from sheetsteer.model import numeric
from sheetsteer.model.state import S
from sheetsteer.planning import plan
from sheetsteer.planning.transcription import transcription
from sheetsteer.scenario import on_the_fly_scenario, paper_scenario

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_optimal import box_cases  # noqa: E402

CASES = {
    "paper, nominal limits": (paper_scenario, {}),
    "paper, 200 deg/s, 1000 rad/s^2": (paper_scenario, {"steer_rate_limit_deg_s": 200.0,
                                                         "wheel_accel_limit_rad_s2": 1000.0}),
    "on the fly 500 mm/s, 5 mm, 2 deg": (lambda **kw: on_the_fly_scenario(500.0, **kw), {}),
}


def resimulation_error_mm(p, mech) -> float:
    """Largest |x|, |y| gap [mm] between the plan's end and its re-simulated controls."""
    xs = p.state_at(0.0)
    for k in range(p.n_intervals):
        u = p.inputs[:, k]
        sol = solve_ivp(lambda t, x, u=u: numeric.plant_flow(t, x, u, mech), (0.0, p.h_s), xs,
                        method="DOP853", rtol=1e-12, atol=1e-12)
        xs = sol.y[:, -1]
    end = p.state_at(p.T_s)
    return float(np.abs(xs[[S.X, S.Y]] - end[[S.X, S.Y]]).max())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--intervals", type=int, default=60)
    ap.add_argument("--box", type=int, default=None, metavar="N",
                    help="also time a run's planning over the core box (N random poses)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    transcription(args.intervals)
    print(f"NLP build (N = {args.intervals}, once per process, incl. SymPy derivation): "
          f"{time.perf_counter() - t0:.2f} s")
    print(f"{'case':34s} {'optimum':>14s} {'median s':>9s} {'min s':>7s} {'max s':>7s} "
          f"{'iter':>5s} {'resim mm':>9s}")
    for name, (make, kw) in CASES.items():
        sc = make(**kw)
        times, p = [], None
        for _ in range(args.repeat):
            t = time.perf_counter()
            p = plan(sc, n_intervals=args.intervals)
            times.append(time.perf_counter() - t)
        optimum = (f"{p.travel_mm:.2f} mm" if p.process_speed_mm_s > 0 else f"{p.T_s:.4f} s")
        err = resimulation_error_mm(p, sc.mechanism)
        print(f"{name:34s} {optimum:>14s} {statistics.median(times):9.3f} {min(times):7.3f} "
              f"{max(times):7.3f} {p.iterations:5d} {err:9.1e}")


    if args.box is not None:
        box(args.box)


def box(n: int) -> None:
    """Planning before a run on reference = "optimal", per pose of the core box."""
    from sheetsteer.planning import cache as plan_cache
    from sheetsteer.planning.tracking import reference_table

    rows = []
    for x0, y0, p0 in box_cases(n):
        sc = paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, reference="optimal")
        plan_cache._PLANS.clear()
        c0, t0 = time.process_time(), time.perf_counter()
        opt = plan_cache.plan_of(sc)
        t1 = time.perf_counter()
        tracked = plan_cache.plan_of(sc, sc.reference.plan_limit_fraction)
        t2 = time.perf_counter()
        reference_table(tracked)
        t3, c3 = time.perf_counter(), time.process_time()
        rows.append((t3 - t0, t1 - t0, t2 - t1, t3 - t2, c3 - c0, opt.iterations,
                     tracked.iterations))
    a = np.array(rows)
    load = os.getloadavg()
    print(f"\nplanning per run, core box ({len(rows)} poses; load average {load[0]:.1f}, "
          f"{load[1]:.1f}, {load[2]:.1f} on {os.cpu_count()} cores)")
    for k, name in enumerate(("total (wall)", "optimum (cold)", "tracked (warm)", "table",
                              "total (CPU)")):
        print(f"  {name:15s} median {np.median(a[:, k]):6.3f} s   worst {a[:, k].max():6.3f} s")
    print(f"  IPOPT iterations: optimum median {np.median(a[:, 5]):.0f}, worst "
          f"{a[:, 5].max():.0f}; tracked median {np.median(a[:, 6]):.0f}, worst "
          f"{a[:, 6].max():.0f}")


if __name__ == "__main__":
    main()
