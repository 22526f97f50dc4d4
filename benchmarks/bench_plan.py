"""Planning time and optima of the time-optimal planner (issue 9, part 1).

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py [--repeat 5] [--intervals 60]

For each case it prints the optimum (T* or the on-the-fly travel), the median
and spread of the planning time over ``--repeat`` plans (the NLP is built once
per grid size and cached; its build time is printed apart), the IPOPT
iterations, and the re-simulation error of the plan's final pose (scipy DOP853,
rtol = atol = 1e-12, the plan's held inputs).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from sheetsteer.model import numeric
from sheetsteer.model.state import S
from sheetsteer.planning import plan
from sheetsteer.planning.transcription import transcription
from sheetsteer.scenario import on_the_fly_scenario, paper_scenario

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


if __name__ == "__main__":
    main()
