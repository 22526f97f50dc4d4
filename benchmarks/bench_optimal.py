"""Issue 9, items 2-4: tracking the time-optimal plan, measured against the targets.

Run: python benchmarks/bench_optimal.py [--box N] [--seeds K] [--sampled-box]

* the paper case (-10 mm, 10 mm, 4 deg), reference = "optimal": t_converged
  over T* on the continuous engines (target <= 1.5) and on the 2 kHz sampled
  loop with noise and limits, K sensor seeds (target <= 2);
* the core box (x0 +-20 mm, y0 +-10 mm, phi0 +-5 deg; the 8 corners, 4 cases
  with x0 = 0 and N seeded random ones, the sample of benchmarks/box_core.py):
  yield and the optimality ratio's median and p95 (targets: all converge,
  median <= 1.5, p95 <= 2), continuous; with --sampled-box also on the 2 kHz
  noisy loop, against the paper's sinusoid there (the study of item 4), run
  as two sweeps over the same cases (the CSV it writes), the command-line
  equivalent of::

      sheetsteer sweep --cases box.csv --config loop.toml --reference optimal
      sheetsteer sweep --cases box.csv --config loop.toml --reference paper --optimality

  with loop.toml = control_rate_hz = 2000, sensor_noise = true, t_end_s = 1 (optimal)
  or 15 (paper);
* on the fly at 500 mm/s with 5 mm / 2 deg: correction distance (0.05 mm,
  0.05 deg) over the minimum travel (target <= 1.2), both references;
* planning time per maneuver.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import time

import numpy as np

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate


def box_cases(n: int, seed: int = 2026) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    cases = list(itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)))
    cases += [(0.0, 10.0, 5.0), (0.0, -10.0, -5.0), (0.0, 5.0, -3.0), (0.0, 0.0, 0.0)]
    cases += [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, n),
                                                 rng.uniform(-10, 10, n),
                                                 rng.uniform(-5, 5, n)])]
    return cases


def box(cases, reference: str, t_end: float, **kw) -> dict:
    ratios, conv, plan_s = [], 0, []
    for x0, y0, p0 in cases:
        res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=t_end,
                                      reference=reference, **kw))
        s = res.summary()
        conv += bool(s["converged"])
        if s["optimality"] is not None:
            ratios.append(s["optimality"])
        elif s["t_optimal_s"] not in (None, 0.0):
            ratios.append(np.inf)  # did not converge: counts as infinitely far
        if "plan" in s:
            plan_s.append(s["plan"]["wall_time_s"])
    r = np.array(ratios)
    return {"n": len(cases), "converged": conv, "median": float(np.median(r)),
            "p95": float(np.percentile(r, 95, method="higher")), "max": float(r.max()),
            "plan_wall_s": float(np.median(plan_s)) if plan_s else float("nan")}


def sampled_box_study(cases, workers: int) -> None:
    """Item 4: the box on the 2 kHz noisy loop with limits, both references, as sweeps."""
    import tempfile
    from pathlib import Path

    from sheetsteer.studies.sweep import sweep

    loop = {"control_rate_hz": 2000.0, "sensor_noise": True}
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "box.csv"
        lines = [f"{float(x)!r},{float(y)!r},{float(p)!r}\n" for x, y, p in cases]
        csv.write_text("x0_mm,y0_mm,phi0_deg\n" + "".join(lines))
        for ref, t_end in (("optimal", 1.0), ("paper", 15.0)):
            t0 = time.perf_counter()
            res = sweep(cases_csv=csv, base={**loop, "reference": ref, "t_end_s": t_end},
                        out=Path(tmp) / f"{ref}.parquet", workers=workers, optimality=True)
            s, o = res.summary, res.summary["optimality"]
            rows = res.table.to_pylist()
            misses = [(r["x0_mm"], r["y0_mm"], r["phi0_deg"]) for r in rows
                      if not r["converged"]]
            print(f"core box, {s['n_runs']} cases, 2 kHz noisy loop, {ref:7s}: converged "
                  f"{s['converged']}/{s['n_runs']} within {t_end:g} s, optimality median "
                  f"{o['p50']:.3f}, p95 {o['p95']:.3f}, max {o['max']:.3f} (a miss counts as "
                  f"inf); {time.perf_counter() - t0:.0f} s")
            if misses:
                print("  missed: " + ", ".join(f"({x:+.1f}, {y:+.1f}, {p:+.1f})"
                                               for x, y, p in misses))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--box", type=int, default=50, help="random box cases (default 50)")
    ap.add_argument("--seeds", type=int, default=5, help="sensor seeds, sampled paper case")
    ap.add_argument("--sampled-box", action="store_true", help="also the box on the 2 kHz loop")
    ap.add_argument("--workers", type=int, default=0,
                    help="sweep workers for --sampled-box (default 0: in this process)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"{platform.processor() or platform.machine()}, python {platform.python_version()}")

    print("\npaper case, reference = optimal")
    for engine in ("fast", "reference"):
        s = simulate(paper_scenario(t_end_s=0.5, reference="optimal"), engine=engine).summary()
        print(f"  continuous ({engine:9s}): T* = {s['t_optimal_s']:.4f} s, tracked plan "
              f"T = {s['plan']['T_s']:.4f} s, t_converged = {s['t_converged_s']:.4f} s, "
              f"optimality {s['optimality']:.3f}  (target <= 1.5)")
    got = []
    for seed in range(args.seeds):
        s = simulate(paper_scenario(t_end_s=0.5, reference="optimal", control_rate_hz=2000,
                                    sensor_noise=True, sensor_seed=seed)).summary()
        got.append(np.inf if s["optimality"] is None else s["optimality"])
    print(f"  sampled 2 kHz, noise, limits, {args.seeds} seeds: optimality "
          f"{', '.join(f'{g:.3f}' for g in got)}  (target <= 2)")
    s = simulate(paper_scenario()).summary()
    print(f"  paper's sinusoid for comparison: t_converged = {s['t_converged_s']:.3f} s, "
          f"optimality {s['optimality']:.1f}")

    cases = box_cases(args.box)
    b = box(cases, "optimal", 0.5)
    print(f"\ncore box, {b['n']} cases, continuous (fast), optimal: converged "
          f"{b['converged']}/{b['n']}, optimality median {b['median']:.3f} (<= 1.5), "
          f"p95 {b['p95']:.3f} (<= 2), max {b['max']:.3f}; planning + tabulating "
          f"{b['plan_wall_s']:.2f} s per case (median)")
    if args.sampled_box:
        sampled_box_study(cases, args.workers)

    print("\non the fly, 500 mm/s, 5 mm / 2 deg (registered: 0.05 mm, 0.05 deg)")
    for ref in ("optimal", "paper"):
        s = simulate(on_the_fly_scenario(500.0, y0_mm=5.0, phi0_deg=2.0, reference=ref,
                                         final_pos_tol_mm=0.05,
                                         final_phi_tol_deg=0.05)).summary()
        print(f"  {ref:7s}: correction {s['correction_distance_mm']:.1f} mm, minimum "
              f"{s['travel_optimal_mm']:.1f} mm, optimality {s['optimality']:.3f} "
              "(target <= 1.2)")
    load = os.getloadavg()
    print(f"\ntotal {time.perf_counter() - t0:.0f} s; load average {load[0]:.1f}, "
          f"{load[1]:.1f}, {load[2]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
