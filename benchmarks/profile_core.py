"""Where the time of one continuous fast-engine run goes (issue 8, item 3).

Run: python benchmarks/profile_core.py [--x0 MM --y0 MM --phi0 DEG] [--t-end 15] [--repeat 200]

Prints, for one 15 s run of the paper scenario (or a given box case):

* the kernel's counts: accepted steps and right-hand sides per mode, guard
  evaluations (scan points and bisection), sample rows;
* the cost of each building block, compiled, called in a compiled loop (so
  no Python call overhead): the closed-loop right-hand side of each mode, its
  control law, the reference, the plant, each guard, one sample row, one
  dense-output evaluation;
* the estimated breakdown (count x cost) against the measured kernel time, and
  the Python around the kernel (scenario -> Problem -> metrics row).

The per-call costs are medians of ``--repeat`` timed loops of 2000 calls.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.engines import _fast_flow as fk
from sheetsteer.engines import fast
from sheetsteer.engines._fast_rows import record_row
from sheetsteer.engines.kernel_io import N_RUNNING, row_buffers
from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.nips import automaton as au
from sheetsteer.problem import Problem
from sheetsteer.simulate import run_metrics

N_CALL = 2000


@numba.njit(cache=False)
def _loop_rhs(mode, t, x, p, n):
    acc = 0.0
    out = np.empty(x.shape[0])
    for k in range(n):
        fk.rhs_into(mode, t + 1e-9 * k, x, p, out)
        acc += out[0]
    return acc


@numba.njit(cache=False)
def _loop_law(mode, t, x, p, n):
    acc = 0.0
    for k in range(n):
        tk = t + 1e-9 * k
        if mode == 0:
            acc += au.law_q1(tk, x, p)[0]
        elif mode == 1:
            acc += au.law_q2(tk, x, p)[0]
        elif mode == 2:
            acc += au.law_q3(tk, x, p)[0]
        else:
            acc += au.law_q4(tk, x, p)[0]
    return acc


@numba.njit(cache=False)
def _loop_ref(t, p, n):
    acc = 0.0
    for k in range(n):
        acc += au.reference_of(t + 1e-9 * k, p)[0]
    return acc


@numba.njit(cache=False)
def _loop_plant(x, u, r, b, n):
    acc = 0.0
    for k in range(n):
        acc += plant_flow_kernel(x, u, r + 1e-12 * k, b)[0]
    return acc


@numba.njit(cache=False)
def _loop_guard(gid, t, x, p, n):
    acc = 0.0
    for k in range(n):
        acc += fk.guard(gid, t + 1e-9 * k, x, p, 1e-12)
    return acc


@numba.njit(cache=False)
def _loop_observe(t, x, p, spec, rows, n):
    state = np.zeros(N_RUNNING)
    for k in range(n):
        record_row(t + 1e-9 * k, 0, 3, x, p, spec, state, rows)
    return state[3]


@numba.njit(cache=False)
def _loop_dense(x, Q, h, n):
    acc = 0.0
    buf = np.empty(x.shape[0])
    for k in range(n):
        fk.dense_into(buf, x, Q, h, 0.5 + 1e-9 * k)
        acc += buf[0]
    return acc


@numba.njit(cache=False)
def _loop_empty(x, n):
    acc = 0.0
    for k in range(n):
        acc += x[k % x.shape[0]]
    return acc


def per_call(fn, args, repeat):
    fn(*args, N_CALL)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args, N_CALL)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) / N_CALL


def median_time(fn, repeat):
    """Median CPU time of this thread (the machine is shared: wall time is not the work)."""
    ts = []
    for _ in range(repeat):
        t0 = time.thread_time()
        fn()
        ts.append(time.thread_time() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--x0", type=float, default=None)
    ap.add_argument("--y0", type=float, default=None)
    ap.add_argument("--phi0", type=float, default=None)
    ap.add_argument("--t-end", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    over = {k: v for k, v in (("x0_mm", args.x0), ("y0_mm", args.y0), ("phi0_deg", args.phi0))
            if v is not None}
    sc = paper_scenario(t_end_s=args.t_end, **over)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.2f}, numba {numba.__version__}")
    fast.warmup()
    pb = Problem.from_scenario(sc)
    run = fast.run(pb, record=False)
    m = {**run.rows._asdict(), **run.figures, "termination": run.termination}
    kern = median_time(lambda: fast.run(pb, record=False), args.repeat)
    whole = median_time(lambda: run_metrics(sc), args.repeat)
    build = median_time(lambda: Problem.from_scenario(sc), args.repeat)
    print(f"case: {over or 'paper scenario'}, t_end {args.t_end} s; status "
          f"{m['termination'].value}, t_converged {m['t_converged']:.3f} s")
    print(f"CPU time, medians: kernel (fast.run, record=False) {kern * 1e3:.3f} ms; run_metrics "
          f"(scenario -> row) {whole * 1e3:.3f} ms; Problem.from_scenario {build * 1e3:.3f} ms")

    # -- counts
    names = tuple(m)
    have_modes = "n_steps_q1" in names
    steps = [m[f"n_steps_q{k}"] for k in range(1, 5)] if have_modes else None
    times = [m[f"time_q{k}"] for k in range(1, 5)]
    print(f"steps {m['n_steps']:.0f}, rhs {m['n_rhs']:.0f}, rows {m['n_rows']:.0f}, "
          f"jumps {m['n_jumps']:.0f}")
    for k in range(4):
        s = f"{steps[k]:6.0f} steps" if have_modes else ""
        print(f"  q{k + 1}: {times[k]:7.3f} s {s}")
    for key in ("n_rejected", "n_tail_tries", "t_exact_tail", "n_tail_rows"):
        if key in names:
            print(f"  {key}: {m[key]:.3f}")

    # -- building blocks, at a state from the middle of each mode's first visit
    res = simulate(sc, engine="fast")
    p = pb.params
    spec = pb.spec
    base = per_call(_loop_empty, (res.x[0].copy(),), args.repeat)
    print(f"building blocks, per call, compiled (loop overhead {base * 1e9:.0f} ns subtracted):")
    cost = {}
    for k, mode in enumerate(("q1", "q2", "q3", "q4")):
        iv = [(a, b) for q, a, b in res.mode_intervals() if q == mode]
        if not iv:
            continue
        a, b = iv[0]
        i = int(np.searchsorted(res.t, 0.5 * (a + b)))
        t, x = float(res.t[i]), res.x[i].copy()
        c_rhs = per_call(_loop_rhs, (k, t, x, p), args.repeat) - base
        c_law = per_call(_loop_law, (k, t, x, p), args.repeat) - base
        u = np.asarray(au.LAWS[au.SheetMode(mode)](t, x, p), float)
        c_pl = per_call(_loop_plant, (x, u, p[au.P.R], p[au.P.B]), args.repeat) - base
        gids = sorted({int(g) for s_, g in zip(pb.edges.source, pb.edges.guard, strict=True)
                       if s_ == k})
        c_g = [per_call(_loop_guard, (g, t, x, p), args.repeat) - base for g in gids]
        cost[mode] = (c_rhs, sum(c_g))
        gs = ", ".join(f"{au.GUARDS[g].__name__} {c * 1e9:.0f}" for g, c in
                       zip(gids, c_g, strict=True))
        print(f"  {mode}: rhs {c_rhs * 1e9:6.0f} ns = law {c_law * 1e9:.0f} + plant "
              f"{c_pl * 1e9:.0f} + dispatch; guards: {gs or 'none'} ns")
    c_ref = per_call(_loop_ref, (0.3, p), args.repeat) - base
    x = res.x[len(res.t) // 2].copy()
    c_obs = per_call(_loop_observe, (5.0, x, p, spec, row_buffers(1, False)), args.repeat) - base
    Q = np.full((x.shape[0], 4), 1e-3)
    c_den = per_call(_loop_dense, (x, Q, 1e-3), args.repeat) - base
    print(f"  reference_of {c_ref * 1e9:.0f} ns; one sample row (record_row) {c_obs * 1e9:.0f} ns;"
          f" one dense output (into a buffer) {c_den * 1e9:.0f} ns")

    # -- estimate
    if have_modes:
        n_sub = pb.events.guard_subsamples
        est_rhs = sum(steps[k] * 6.3 * cost[q][0] for k, q in enumerate(("q1", "q2", "q3", "q4"))
                      if q in cost)
        watched = [k for k, q in enumerate(("q1", "q2", "q3", "q4"))
                   if q in cost and (k == 0 or cost[q][1] > 0)]
        est_scan = sum(steps[k] * (n_sub + 2) * cost[q][1]
                       for k, q in enumerate(("q1", "q2", "q3", "q4")) if k in watched)
        est_dense = sum(steps[k] * n_sub for k in watched) * c_den
        rows = m["n_rows"]
        if m.get("t_exact_tail", -1.0) >= 0.0:  # rows evaluated: before the tail, in the tail
            rows = min(rows, m["t_exact_tail"] / sc.solver.sample_dt_s + m["n_jumps"]
                       + m["n_tail_rows"])
        est_obs = rows * (c_obs + c_den)
        tot = est_rhs + est_scan + est_dense + est_obs
        print("estimated breakdown of the kernel time (count x cost):")
        for name, v in (("right-hand sides (~6.3 per step)", est_rhs),
                        ("guard scan (guards at n_sub + 2 points per step)", est_scan),
                        ("dense output at the scan points", est_dense),
                        (f"sample rows evaluated ({rows:.0f}: dense + observe)", est_obs),
                        ("rest (stepper, bisection, bookkeeping)", kern - tot)):
            print(f"  {name:52s} {v * 1e3:7.3f} ms  {100 * v / kern:5.1f} %")
    print(f"Python around the kernel (run_metrics - kernel): {(whole - kern) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
