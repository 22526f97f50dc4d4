"""The on-board plan's convergence ratio with the final stop's sample phase averaged out.

Run: python benchmarks/bench_onboard_phase.py [--n 200] [--seed 2026] [--phases 4]
     [--nodes 40] [--json FILE]

Rest to rest (the core box of bench_onboard.py, the same seeded poses and corners, and
its nodes control), on the 2 kHz loop: a plan's final stop falls at some phase of the
0.5 ms sample grid, and that phase decides whether q1 stays on past T (docs/benchmarks.md,
"On-board planning"), so a single run's convergence time is a draw.  Here each plan, the
Python per-pose plan and the on-board one, is run K = ``--phases`` times, time-scaled to
T + j dt / K (j = 0 .. K-1: the same path at most one period slower, within every limit,
:func:`stretched`), and each pose's convergence time is the median over the K runs
(a run that never converges counts as infinite).  Reported: the ratio on-board / Python of
those medians (median, p90, worst) and the single-phase ratio (j = 0) of the same runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import time

import numpy as np
from timing import load, machine

from sheetsteer import paper_scenario
from sheetsteer.control import plan_reference as tab
from sheetsteer.engines import compiled_loop
from sheetsteer.files import write_text_atomic
from sheetsteer.planning import library
from sheetsteer.planning.onboard import plan_onboard
from sheetsteer.planning.tracking import reference_table
from sheetsteer.problem import Problem, plan_of, system_of

RATE_HZ = 2000.0


def stretched(table: np.ndarray, c: float) -> np.ndarray:
    """A rest-to-rest reference table run c >= 1 times slower: the same path, its knots
    c dt apart, slopes, steering rates and wheel speeds over c, curvatures and wheel
    accelerations over c^2 (a copy)."""
    out = np.array(table, dtype=float)
    n = int(out[0])
    rows = out[tab.HEADER:tab.HEADER + n * tab.N_COLS].reshape(n, tab.N_COLS)
    for col in (tab.COL_X, tab.COL_Y, tab.COL_PHI):
        rows[:, col + 1] /= c
        rows[:, col + 2:col + 4] /= c * c
    rows[:, tab.COL_STEER + 1] /= c
    rows[:, tab.COL_STEER + 3] /= c
    rows[:, tab.COL_WHEEL] /= c
    rows[:, tab.COL_WHEEL + 2] /= c
    rows[:, tab.COL_WHEEL + 1] /= c * c
    rows[:, tab.COL_WHEEL + 3] /= c * c
    out[1] *= c
    out[2] *= c
    out[tab.T_STOP] *= c
    return out


def t_conv(sc, table) -> float:
    """Convergence time [s] of the 2 kHz loop tracking ``table`` (inf: never)."""
    pb = Problem.from_scenario(sc.with_params(reference="paper"))
    pb = dataclasses.replace(pb, system=system_of(sc, table=table))
    tc = compiled_loop.run(pb, record=False).rows.t_converged
    return tc if tc >= 0.0 else math.inf


def run_pose(pose, lib, k: int) -> dict | None:
    sc = paper_scenario(x0_mm=pose[0], y0_mm=pose[1], phi0_deg=pose[2], t_end_s=0.5,
                        reference="optimal", control_rate_hz=RATE_HZ)
    try:
        py = reference_table(plan_of(sc, sc.reference.plan_limit_fraction))
    except ValueError:  # PlanInfeasible
        return None
    ob = plan_onboard(sc.with_params(reference="onboard"), lib)
    if not ob.planned or py[2] <= 0.0:
        return None
    dt = 1.0 / RATE_HZ
    out = {"pose": pose, "T": [float(py[2]), float(ob.T_s)]}
    for name, table in (("optimal", py), ("onboard", ob.table)):
        T = float(table[2])
        out[name] = [t_conv(sc, stretched(table, (T + j * dt / k) / T)) for j in range(k)]
    med = [float(np.median(out[n])) for n in ("optimal", "onboard")]
    out["ratio_phase_median"] = med[1] / med[0]
    out["ratio_single"] = out["onboard"][0] / out["optimal"][0]
    return out


def summarize(rows) -> dict:
    def stats(v):
        v = np.array(v)
        return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90,
                method="higher")), "max": float(v.max()), "over_1.3": int((v > 1.3).sum()),
                "under_1/1.3": int((v < 1 / 1.3).sum())}
    return {"poses": len(rows), "phase_median": stats([r["ratio_phase_median"] for r in rows]),
            "single_phase": stats([r["ratio_single"] for r in rows])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="random core-box poses (default 200)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--phases", type=int, default=4, help="sample phases per plan (K)")
    ap.add_argument("--nodes", type=int, default=40, help="library nodes of the control")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    print(machine())
    t0 = time.perf_counter()
    lib = library.load(paper_scenario(t_end_s=0.5, reference="onboard",
                                      control_rate_hz=RATE_HZ))
    lo, hi = (-20, -10, -5), (20, 10, 5)
    rng = np.random.default_rng(args.seed)
    core = list(itertools.product(*zip(lo, hi, strict=True))) + [
        tuple(float(v) for v in row) for row in rng.uniform(lo, hi, (args.n, 3))]
    axes = library.CORE_BOX.axes()
    rng = np.random.default_rng(args.seed + 1)  # bench_onboard.py's control nodes
    nodes = [tuple(float(rng.choice(a)) for a in axes) for _ in range(args.nodes)]
    out = {"machine": machine(), "phases": args.phases, "results": {}}
    for name, poses in (("nodes", nodes), ("core", core)):
        rows = []
        for i, pose in enumerate(poses):
            r = run_pose(pose, lib, args.phases)
            if r is not None:
                rows.append(r)
            if (i + 1) % 20 == 0:
                print(f"  {name}: {i + 1}/{len(poses)}, {time.perf_counter() - t0:.0f} s",
                      flush=True)
        out["results"][name] = {**summarize(rows), "rows": rows}
        s = out["results"][name]
        for kind in ("single_phase", "phase_median"):
            v = s[kind]
            print(f"{name:5s} {kind:13s} ratio median {v['median']:.3f} p90 {v['p90']:.3f} "
                  f"max {v['max']:.3f}; over 1.3: {v['over_1.3']}, under 1/1.3: "
                  f"{v['under_1/1.3']} of {s['poses']}", flush=True)
    out["load"] = load()
    if args.json:
        write_text_atomic(args.json, json.dumps(out, indent=1))
    print(f"total {time.perf_counter() - t0:.0f} s; {out['load']}")


if __name__ == "__main__":
    main()
