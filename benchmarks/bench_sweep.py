"""Benchmarks of the fast-engine issue, side by side in one run (ratios, not assertions).

Run: python benchmarks/bench_sweep.py [--n 2000] [--quick]
     python benchmarks/bench_sweep.py --core [--baseline main] [--sweep-n 20000]

(a) one paper-scenario run, fast against reference, warm, as a ratio;
(b) sweep throughput in runs/s for N runs of the core box, 1 and 2 local workers;
(c) the cost in microseconds of one controller evaluation called from Python;
plus compile time (cold, in a fresh process) and peak memory of the sweep process.

``--core`` (issue 8, item 3) measures the core engine instead, this tree and,
with ``--baseline REF``, the git revision REF checked out in a temporary
worktree, each in its own process, alternately (so both see the same load):

(d) one 15 s box run on the continuous fast engine, warm: the median over
    ``--repeat`` runs of each of ``--cases`` seeded box cases (and the paper
    scenario), wall clock and CPU time, the kernel alone (``fast.run``) and the
    whole run (``run_metrics``: scenario -> Problem -> kernel -> metrics row);
(e) ``sheetsteer sweep --n N`` (continuous core box) end to end: the whole
    command's wall clock, start-up included, in runs/s.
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
from timing import best_of

#: the child of --core: one tree's figures (d), printed as JSON
CORE_CHILD = r"""
import json, sys, time
import numpy as np
from sheetsteer import paper_scenario
from sheetsteer.engines import fast
from sheetsteer.problem import Problem
from sheetsteer.simulate import run_metrics
n_cases, repeat = int(sys.argv[1]), int(sys.argv[2])
fast.warmup()


def kernel_run(pb):  # (steps, t_converged, x_end) of a run without rows, in this tree's API
    if hasattr(fast, "run_fast"):  # a baseline before the engine contract
        _, m, _ = fast.run_fast(pb, record=False)
        return m["n_steps"], m["t_converged"], m["x_end"]
    run = fast.run(pb, record=False)
    return run.figures["n_steps"], run.rows.t_converged, run.x_end


rng = np.random.default_rng(2026)
box = np.column_stack([rng.uniform(-20, 20, n_cases), rng.uniform(-10, 10, n_cases),
                       rng.uniform(-5, 5, n_cases)])
out = {}
for k, case in enumerate([None] + [tuple(v) for v in box]):
    over = {} if case is None else dict(zip(("x0_mm", "y0_mm", "phi0_deg"), case))
    sc = paper_scenario(t_end_s=15.0, **over)
    pb = Problem.from_scenario(sc)
    kernel_run(pb)
    rows = []
    for _ in range(repeat):
        c0, w0 = time.thread_time(), time.perf_counter()
        steps, t_conv, x_end = kernel_run(pb)
        c1, w1 = time.thread_time(), time.perf_counter()
        run_metrics(sc)
        rows.append((w1 - w0, c1 - c0, time.perf_counter() - w1))
    a = np.median(np.array(rows), axis=0)
    out["paper" if case is None else f"box{k}"] = dict(
        kernel_wall=a[0], kernel_cpu=a[1], run_wall=a[2], steps=steps,
        t_converged=t_conv, x_end=list(map(float, x_end[:3])))
print("JSON" + json.dumps(out))
"""


def _tree_env(src: Path | None) -> dict:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src)
        env["NUMBA_CACHE_DIR"] = str(src.parent / ".numba-cache")
    return env


def _core_child(src: Path | None, n_cases: int, repeat: int) -> dict:
    import json

    proc = subprocess.run([sys.executable, "-c", CORE_CHILD, str(n_cases), str(repeat)],
                          capture_output=True, text=True, env=_tree_env(src), check=True)
    line = next(li for li in proc.stdout.splitlines() if li.startswith("JSON"))
    return json.loads(line[4:])


def _sweep_wall(src: Path | None, n: int, out_dir: Path) -> float:
    out = out_dir / f"sweep-{'base' if src else 'this'}.parquet"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sheetsteer.cli", "sweep", "--n", str(n), "--out",
                    str(out), "--no-plots", "--quiet"], check=True, env=_tree_env(src),
                   capture_output=True, text=True)
    return time.perf_counter() - t0


def core_main(args) -> None:
    """(d) and (e): this tree, and the baseline revision beside it (module doc)."""
    repo = Path(__file__).resolve().parent.parent
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}; load at start "
          f"{os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this": None}
        if args.baseline:
            wt = Path(tmp) / "baseline"
            subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(wt),
                            args.baseline], check=True, capture_output=True)
            trees["base"] = wt / "src"
        try:
            res = {k: [] for k in trees}
            sweeps = {k: [] for k in trees}
            for _ in range(args.rounds):  # alternate, so both trees see the same load
                for k, src in trees.items():
                    res[k].append(_core_child(src, args.cases, args.repeat))
            for _ in range(args.sweep_rounds):
                for k, src in trees.items():
                    sweeps[k].append(_sweep_wall(src, args.sweep_n, Path(tmp)))
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force",
                                str(wt)], capture_output=True)
    print(f"load at end {os.getloadavg()[0]:.2f}")
    summary = {}
    for k in trees:
        cases = res[k][0].keys()
        med = {c: {q: float(np.median([r[c][q] for r in res[k]]))
                   for q in ("kernel_wall", "kernel_cpu", "run_wall", "steps")} for c in cases}
        box = [c for c in cases if c != "paper"]
        summary[k] = dict(
            paper=med["paper"],
            box={q: float(np.median([med[c][q] for c in box])) for q in med["paper"]},
            sweep=float(np.median(sweeps[k])) if sweeps[k] else None)
        s = summary[k]
        print(f"[{k}] (d) paper scenario: kernel {s['paper']['kernel_wall'] * 1e3:.3f} ms wall, "
              f"{s['paper']['kernel_cpu'] * 1e3:.3f} ms cpu, whole run "
              f"{s['paper']['run_wall'] * 1e3:.3f} ms, {s['paper']['steps']:.0f} steps")
        print(f"[{k}] (d) box, median of {len(box)} cases: kernel "
              f"{s['box']['kernel_wall'] * 1e3:.3f} ms wall, {s['box']['kernel_cpu'] * 1e3:.3f}"
              f" ms cpu, whole run {s['box']['run_wall'] * 1e3:.3f} ms, "
              f"{s['box']['steps']:.0f} steps")
        if s["sweep"] is not None:
            print(f"[{k}] (e) sheetsteer sweep --n {args.sweep_n}: {s['sweep']:.1f} s end to end, "
                  f"{args.sweep_n / s['sweep']:.0f} runs/s")
    if "base" in summary:
        a, b = summary["this"], summary["base"]
        for name in ("paper", "box"):
            print(f"ratio base/this (d) {name}: kernel wall "
                  f"{b[name]['kernel_wall'] / a[name]['kernel_wall']:.2f}x, cpu "
                  f"{b[name]['kernel_cpu'] / a[name]['kernel_cpu']:.2f}x, whole run "
                  f"{b[name]['run_wall'] / a[name]['run_wall']:.2f}x")
        if a["sweep"]:
            print(f"ratio base/this (e) sweep: {b['sweep'] / a['sweep']:.2f}x")
        dev = max(abs(x - y) for c in res["this"][0] for x, y in
                  zip(res["this"][0][c]["x_end"], res["base"][0][c]["x_end"], strict=True))
        print(f"largest |x_end - x_end(base)| over the cases (x, y, phi): {dev:.2e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--core", action="store_true", help="the core engine's figures (d), (e)")
    ap.add_argument("--baseline", default=None, help="--core: git revision to compare with")
    ap.add_argument("--cases", type=int, default=20, help="--core: box cases")
    ap.add_argument("--repeat", type=int, default=21, help="--core: runs per case")
    ap.add_argument("--rounds", type=int, default=2, help="--core: alternations of the trees")
    ap.add_argument("--sweep-n", type=int, default=20000, help="--core: runs of the sweep")
    ap.add_argument("--sweep-rounds", type=int, default=1, help="--core: sweeps per tree")
    args = ap.parse_args()
    if args.core:
        core_main(args)
        return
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
