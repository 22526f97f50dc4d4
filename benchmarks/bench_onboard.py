"""The on-board planner (reference = "onboard") against the Python per-pose plan ("optimal").

Run: python benchmarks/bench_onboard.py [--n 200] [--fly-n 200] [--seed 2026] [--json FILE]
     [--only core|fly] [--worst K]

Over a seeded sample of the core box (|x0| <= 20 mm, |y0| <= 10 mm, |phi0| <= 5 deg; n
uniform poses plus the 8 corners) and of the on-the-fly box at 500 mm/s (timing +-0.5 mm,
|y0| <= 5 mm, |phi0| <= 2 deg; fly-n poses plus its 8 corners), each pose on the 2 kHz
sampled loop (limits applied, no noise) twice: tracking the Python plan (CasADi/IPOPT,
``reference = "optimal"``) and the on-board one.  Reported:

* convergence time ratio onboard / optimal, median and worst (targets 1.15 and 1.3), both
  as simulated and with the planner's own compute time added to the onboard run's (the
  board plans before the sheet starts; on the fly the added time is an approximation);
* fallbacks inside the box (a miss unless the Python planner has no plan either);
* compute from start pose to plan-ready of the jitted kernel: least CPU time of K calls
  per pose, the median and the worst over the poses (target 2 ms; the C figure later);
* the static tables' size (target 2 MB);
* the plan durations' ratio T_onboard / T_python, for reference;
* the ``--worst`` poses of each box, one line each (the JSON has every pose's row);
* the control: ``--nodes`` library nodes of the core box, where the two plans agree to the
  solver's tolerance, so that their spread of ratios is the sampled loop's own sensitivity.

The libraries are built on first use (minutes; cached, see sheetsteer.planning.library).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time

import numpy as np
from timing import cpu_best_of, load, machine

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.files import write_text_atomic
from sheetsteer.planning import library
from sheetsteer.planning.onboard import kernel, plan_onboard
from sheetsteer.planning.onboard_kernel import table_size

LOOP = {"control_rate_hz": 2000.0}


def box_poses(n: int, seed: int, lo, hi) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    corners = list(itertools.product(*zip(lo, hi, strict=True)))
    return corners + [tuple(float(v) for v in row) for row in rng.uniform(lo, hi, (n, 3))]


def compute_cpu_s(sc, lib, k: int) -> float:
    """Least CPU time of k calls of the jitted kernel from sc's start [s]."""
    fn = kernel()
    n = library.N_INTERVALS
    U, jac = np.zeros(4 * n), np.zeros(9)
    table = np.zeros(table_size(n, library.PER_INTERVAL))
    args = (lib.packed, sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg), U, jac, table)
    return cpu_best_of(lambda: fn(*args), k)


def run_box(name: str, make, poses, k: int) -> dict:
    rows = []
    t0 = time.perf_counter()
    lib = library.load(make(0.0, 0.0, 0.0, "onboard"))
    for i, pose in enumerate(poses):
        row = {"pose": pose}
        for ref in ("optimal", "onboard"):
            sc = make(*pose, ref)
            try:
                s = simulate(sc).summary()
            except ValueError as exc:  # PlanInfeasible: the Python planner has no plan
                row[ref] = {"t_converged_s": None, "error": str(exc)}
                continue
            row[ref] = {"t_converged_s": s["t_converged_s"],
                        "T_s": s["plan"]["T_s"] if "plan" in s else s.get("onboard_T_s"),
                        "status": s.get("onboard_status")}
        sc = make(*pose, "onboard")
        res = plan_onboard(sc, lib)
        row["compute_cpu_s"] = compute_cpu_s(sc, lib, k)
        row["shots"] = res.shots
        row["worst_limit_ratio"] = res.worst_limit_ratio
        a, b = row["optimal"]["t_converged_s"], row["onboard"]["t_converged_s"]
        row["ratio"] = (math.inf if b is None else b / a) if a else None
        row["ratio_with_compute"] = (math.inf if b is None else (b + row["compute_cpu_s"]) / a) \
            if a else None
        ta, tb = row["optimal"].get("T_s"), row["onboard"].get("T_s")
        row["T_ratio"] = tb / ta if ta and tb else None
        rows.append(row)
        if (i + 1) % 20 == 0 or i + 1 == len(poses):
            print(f"  {name}: {i + 1}/{len(poses)} poses, {time.perf_counter() - t0:.0f} s",
                  flush=True)
    ratios = np.array([r["ratio"] for r in rows if r["ratio"] is not None])
    with_c = np.array([r["ratio_with_compute"] for r in rows if r["ratio"] is not None])
    t_ratio = np.array([r["T_ratio"] for r in rows if r["T_ratio"] is not None])
    cpu = np.array([r["compute_cpu_s"] for r in rows])
    misses = [r["pose"] for r in rows if r["onboard"].get("status") != "planned"
              and r["optimal"]["t_converged_s"] is not None]
    worst = rows[int(np.argmax([r["ratio"] if r["ratio"] is not None else -1 for r in rows]))]
    conv = {ref: [r[ref]["t_converged_s"] for r in rows if r[ref]["t_converged_s"] is not None]
            for ref in ("optimal", "onboard")}
    return {
        "converged_optimal": len(conv["optimal"]), "converged_onboard": len(conv["onboard"]),
        "t_converged_median_optimal_s": float(np.median(conv["optimal"])),
        "t_converged_median_onboard_s": float(np.median(conv["onboard"])),
        "ratio_of_medians": float(np.median(conv["onboard"]) / np.median(conv["optimal"])),
        "ratio_p90": float(np.percentile(ratios, 90, method="higher")),  # a miss is inf
        "box": name, "poses": len(rows), "library_hash": lib.hash, "library_bytes": lib.nbytes,
        "library_nodes": int(lib.node_ok.size), "library_nodes_without_plan":
            int((~lib.node_ok).sum()),
        "ratio_median": float(np.median(ratios)), "ratio_max": float(ratios.max()),
        "ratio_with_compute_median": float(np.median(with_c)),
        "ratio_with_compute_max": float(with_c.max()),
        "worst_pose": worst["pose"], "T_ratio_median": float(np.median(t_ratio)),
        "T_ratio_max": float(t_ratio.max()), "compute_cpu_median_s": float(np.median(cpu)),
        "compute_cpu_max_s": float(cpu.max()), "fallback_misses": misses,
        "python_no_plan": sum("error" in r["optimal"] for r in rows),
        "python_not_converged": sum(r["optimal"]["t_converged_s"] is None for r in rows),
        "onboard_not_converged": sum(r["onboard"]["t_converged_s"] is None for r in rows),
        "rows": rows,
    }


def worst_rows(rows: list[dict], k: int) -> list[dict]:
    """The k rows of the largest ratio (a run that never converges first; rows where the
    Python plan has no convergence time, which have no ratio, left out)."""
    rated = [r for r in rows if r["ratio"] is not None]
    return sorted(rated, key=lambda r: -r["ratio"])[:k]


def describe(row: dict) -> str:
    """One line for a pose's row: pose, ratio, both runs' t_conv and plan T, status."""
    def ms(v):
        return "never" if v is None else f"{v * 1e3:.1f}"

    p, a, b = row["pose"], row["optimal"], row["onboard"]
    return (f"({p[0]:+8.3f}, {p[1]:+7.3f}, {p[2]:+6.3f}): ratio {row['ratio']:.3f}, "
            f"t_conv {ms(a['t_converged_s'])} / {ms(b['t_converged_s'])} ms, "
            f"T {ms(a.get('T_s'))} / {ms(b.get('T_s'))} ms, {b.get('status')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="random core-box poses (default 200)")
    ap.add_argument("--fly-n", type=int, default=200, help="random on-the-fly poses")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--repeats", type=int, default=5, help="kernel calls per pose (best of)")
    ap.add_argument("--json", default=None, help="write the figures here")
    ap.add_argument("--only", choices=("core", "fly"), default=None, help="one box only")
    ap.add_argument("--worst", type=int, default=5,
                    help="list this many worst poses of each box (default 5)")
    ap.add_argument("--nodes", type=int, default=40,
                    help="core-box library nodes run as the control (default 40)")
    args = ap.parse_args()
    print(machine())
    t0 = time.perf_counter()

    def core(x, y, p, ref):
        return paper_scenario(x0_mm=x, y0_mm=y, phi0_deg=p, t_end_s=0.5, reference=ref, **LOOP)

    def fly(dx, y, p, ref):
        return on_the_fly_scenario(500.0, timing_error_mm=dx, y0_mm=y, phi0_deg=p,
                                   reference=ref, **LOOP)

    out = {"machine": machine(), "seed": args.seed, "results": []}
    for name, make, lo, hi, n in (("core", core, (-20, -10, -5), (20, 10, 5), args.n),
                                  ("fly", fly, (-0.5, -5, -2), (0.5, 5, 2), args.fly_n)):
        if args.only not in (None, name):
            continue
        out["results"].append(run_box(name, make, box_poses(n, args.seed, lo, hi),
                                      args.repeats))
    if args.nodes and args.only in (None, "core"):
        # the control: at a library node the on-board plan is the Python plan (to ~1e-5 in T,
        # 1e-6 mm in pose), so the spread of the ratio there is the sampled loop's own
        # sensitivity to a plan's last digits, not the planner's
        axes = library.CORE_BOX.axes()
        rng = np.random.default_rng(args.seed + 1)
        nodes = [tuple(float(rng.choice(a)) for a in axes) for _ in range(args.nodes)]
        out["results"].append(run_box("nodes", core, nodes, args.repeats))
    out["load"] = load()
    out["total_s"] = time.perf_counter() - t0
    if args.json:
        write_text_atomic(args.json, json.dumps(out, indent=1))
    print(f"\n{'box':5s} {'poses':>5s} {'conv opt/onb':>12s} {'t_conv ratio med/p90/max':>25s}"
          f" {'+compute med/max':>17s} {'med(onb)/med(opt)':>17s} {'T ratio med/max':>16s}"
          f" {'CPU med/max ms':>15s} {'tables':>10s} {'misses':>6s}")
    for r in out["results"]:
        print(f"{r['box']:5s} {r['poses']:5d}"
              f" {r['converged_optimal']:5d}/{r['converged_onboard']:<6d}"
              f" {r['ratio_median']:8.3f}/{r['ratio_p90']:.3f}/{r['ratio_max']:<8.3f}"
              f" {r['ratio_with_compute_median']:8.3f}/{r['ratio_with_compute_max']:<8.3f}"
              f" {r['ratio_of_medians']:17.3f}"
              f" {r['T_ratio_median']:7.3f}/{r['T_ratio_max']:<8.3f}"
              f" {r['compute_cpu_median_s'] * 1e3:7.3f}/{r['compute_cpu_max_s'] * 1e3:<7.3f}"
              f" {r['library_bytes'] / 1e6:6.3f} MB {len(r['fallback_misses']):6d}")
        print(f"      worst pose {tuple(round(v, 3) for v in r['worst_pose'])}")
    if args.worst > 0:
        for r in out["results"]:
            print(f"\n{r['box']}: the {args.worst} worst poses (t_conv ratio; t_conv and plan T,"
                  " Python / on-board)")
            for row in worst_rows(r["rows"], args.worst):
                print("  " + describe(row))
    print("targets: t_conv ratio median <= 1.15 and max <= 1.3, CPU <= 2 ms, tables <= 2 MB, "
          "no misses; 'nodes' is the control (see --nodes)")
    print(f"total {out['total_s']:.0f} s; {out['load']}")


if __name__ == "__main__":
    main()
