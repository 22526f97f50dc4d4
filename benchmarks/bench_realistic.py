"""Benchmarks of the realistic loop (issue 8, items 1, 2 and 5), side by side in one run.

Run:  python benchmarks/bench_realistic.py [--n 2000] [--robustness-n 200] [--quick]

Figures (ratios and end-to-end wall clocks; nothing here is a test assertion):

(a) the realistic paper scenario (2 kHz, sensor noise, compliant nips, 10 s simulated):
    the Python loop ("sampled-reference") against the compiled one ("sampled-fast"),
    both warm, as a ratio of wall clocks (target >= 200x) and of CPU times (which a
    loaded machine moves far less); the rigid plant alongside;
(b) ``sheetsteer sweep --n N`` over the core box at 2 kHz with noise, rigid and
    compliant (a TOML --config sets the rate, noise and plant), the whole command's
    wall clock as runs/s (targets >= 100 and >= 30 runs/s);
(c) ``sheetsteer robustness --n 200`` over its default factors, wall clock (target < 5 min);
(d) the compiled loop's CPU time per control period, rigid and compliant, and the
    numba cache load and cold compile of the compiled loop;
(e) the fixed costs a sweep pays before its first run (issue 8, item 4): importing the
    CLI, loading numba's cache, starting the workers (forked, as a local sweep does
    now, against a Dask LocalCluster, as it did before), and the plots.

The machine's load average is printed at the start and the end: on a shared machine
every wall clock here is pessimistic.  ``benchmarks/profile_sampled.py`` gives the
profile behind (d).

Each command runs in a fresh process with the package's numba cache warm (a first
call fills it), as a user would meet it after ``sheetsteer warmup``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import best_of, cpu_best_of, load, machine


def cli(*args: str, out: list | None = None) -> float:
    """Wall clock of one ``sheetsteer`` command in a fresh process [s].

    ``out`` (a list) receives its stdout and the CPU seconds it and its workers used.
    """
    import resource

    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", *args],
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"sheetsteer {' '.join(args)} failed:\n{proc.stderr}")
    if out is not None:
        out += [proc.stdout, ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime]
    return wall


def cpu_line(n: int, wall: float, cpu: float) -> str:
    """The CPU a command used, and what two idle cores would make of it (an estimate)."""
    return (f"CPU {cpu:.1f} s ({cpu / n * 1e3:.1f} ms a run, all in); on 2 idle cores "
            f"~{n / (cpu / 2):.0f} runs/s (CPU / 2, an estimate)")


def fresh(code: str) -> float:
    """A float printed by ``code`` run in a fresh interpreter."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    return float(proc.stdout.strip().splitlines()[-1])


START_UP = {
    "import sheetsteer.cli": "import time; t=time.perf_counter(); import sheetsteer.cli; "
                             "print(time.perf_counter()-t)",
    "  of which scipy.integrate/optimize, no longer imported (before)":
        "import sheetsteer.cli, time; t=time.perf_counter(); import scipy.integrate, "
        "scipy.optimize; print(time.perf_counter()-t)",
    "load the compiled loop (numba cache)": "from sheetsteer.engines import compiled_loop; "
                                            "print(compiled_loop.warmup())",
    "fork 2 workers (a local sweep now)":
        "import time; from sheetsteer.engines import compiled_loop; compiled_loop.warmup(); "
        "import multiprocessing as mp; from concurrent.futures import ProcessPoolExecutor; "
        "t=time.perf_counter(); ex=ProcessPoolExecutor(2, mp_context=mp.get_context('fork')); "
        "list(ex.map(abs, [1, 2])); print(time.perf_counter()-t); ex.shutdown()",
    "Dask LocalCluster, 2 workers, each loading the cache (before)":
        "import time; t=time.perf_counter(); from dask.distributed import Client, LocalCluster; "
        "from sheetsteer.studies.sweep import _worker_warmup; "
        "c=LocalCluster(n_workers=2, threads_per_worker=1, processes=True, "
        "dashboard_address=None, host='127.0.0.1'); cl=Client(c); cl.run(_worker_warmup, True); "
        "print(time.perf_counter()-t); cl.close(); c.close()",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2000, help="runs per sweep (2000)")
    ap.add_argument("--robustness-n", type=int, default=200, help="runs per level (200)")
    ap.add_argument("--quick", action="store_true", help="one repeat of (a), no cold compile")
    args = ap.parse_args()

    from sheetsteer import paper_scenario, simulate
    from sheetsteer.engines import compiled_loop
    from sheetsteer.problem import Problem

    print(f"machine: {machine()}")
    print(f"at the start: {load()}")
    t0 = time.perf_counter()
    compiled_loop.warmup()
    print(f"compiled loop ready in {time.perf_counter() - t0:.2f} s in this process "
          "(cache load, or compile on a cold cache)")
    if not args.quick:
        cold = subprocess.run([sys.executable, "-c",
                               "from sheetsteer.engines import compiled_loop; "
                               "print(compiled_loop.warmup())"], capture_output=True, text=True,
                              env={**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp()})
        print(f"cold compile of the compiled loop (empty cache): {float(cold.stdout):.1f} s")

    # (a) the realistic paper scenario, Python against compiled
    reps = 1 if args.quick else 3
    print("\n(a) realistic paper scenario, 2 kHz, noise, 10 s simulated (warm, best of "
          f"{reps} compiled / {1 if args.quick else 2} Python; the ratio's compiled side the least "
          "of 20):")
    for plant in ("compliant", "rigid"):
        sc = paper_scenario(control_rate_hz=2000.0, sensor_noise=True, plant=plant)
        c0 = time.process_time()
        ref = simulate(sc, engine="reference")
        ref_cpu = time.process_time() - c0
        if not args.quick:  # the least of two Python runs
            again = simulate(sc, engine="reference")
            ref = again if again.wall_time_s < ref.wall_time_s else ref
        fast_s = best_of(lambda sc=sc: simulate(sc, engine="fast"), max(reps, 3))
        # the ratio's compiled side: the least of 20 runs' engine wall times (one 10 ms run
        # alone moves by +-30 % on this shared machine)
        fast = min((simulate(sc, engine="fast") for _ in range(20)),
                   key=lambda r: r.wall_time_s)
        fast_cpu = cpu_best_of(lambda sc=sc: simulate(sc, engine="fast"), max(reps, 3))
        same = (ref.x.shape == fast.x.shape and abs(ref.x - fast.x).max() <= 1e-6)
        target = "  (target >= 200x)" if plant == "compliant" else ""
        ratio = ref.wall_time_s / fast.wall_time_s
        print(f"  {plant:9s}  wall: Python {ref.wall_time_s:7.3f} s   compiled "
              f"{fast.wall_time_s * 1e3:6.1f} ms (simulate() {fast_s * 1e3:6.1f} ms)   "
              f"ratio {ratio:6.0f}x{target}   agree: {same}")
        print(f"  {'':9s}  CPU:  Python {ref_cpu:7.3f} s   simulate() {fast_cpu * 1e3:6.1f} ms"
              f"                    ratio {ref_cpu / fast_cpu:6.0f}x")

    # (d) CPU time per control period
    print("\n(d) compiled loop, CPU time per control period (15 s runs, 30,000 periods):")
    for plant in ("rigid", "compliant"):
        pb = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0, sensor_noise=True,
                                                  plant=plant, t_end_s=15.0))
        compiled_loop.run(pb, record=False)
        k = 5
        c0 = time.process_time()
        for _ in range(k):
            compiled_loop.run(pb, record=False)
        per_run = (time.process_time() - c0) / k
        print(f"  {plant:9s}  {per_run * 1e3:6.1f} ms per run, {per_run / 30000 * 1e9:6.0f} ns "
              f"per period  (one core: {1 / per_run:5.0f} runs/s)")

    # (b) sweeps, end to end
    print(f"\n(b) sheetsteer sweep --n {args.n}, core box, 2 kHz, noise, 15 s per run "
          "(whole command, fresh process):")
    with tempfile.TemporaryDirectory() as tmp:
        for plant, target in (("rigid", 100), ("compliant", 30)):
            cfg = Path(tmp) / f"{plant}.toml"
            cfg.write_text(f'control_rate_hz = 2000.0\nsensor_noise = true\nplant = "{plant}"\n')
            out = Path(tmp) / f"{plant}.parquet"
            text: list[str] = []
            wall = cli("sweep", "--n", str(args.n), "--config", str(cfg), "--out", str(out),
                       "--no-plots", "--quiet", out=text)
            import pyarrow.parquet as pq

            t = pq.read_table(out)
            engines = sorted(set(t.column("engine").to_pylist()))
            conv = sum(t.column("converged").to_pylist())
            print(f"  {plant:9s}  {wall:6.1f} s  {args.n / wall:6.1f} runs/s  (target >= "
                  f"{target})  engine {engines}, {conv}/{t.num_rows} converged")
            for line in text[0].splitlines():  # the command's own split of its wall clock
                if "start-up" in line or line.endswith("runs/s"):
                    print(f"             {line.strip()}")
            print(f"             {cpu_line(args.n, wall, text[1])}")

        # (c) the robustness study
        print(f"\n(c) sheetsteer robustness --n {args.robustness_n}, default factors "
              "(10 levels, compliant, 12 s per run):")
        text = []
        wall = cli("robustness", "--n", str(args.robustness_n), "--out",
                   str(Path(tmp) / "rob"), "--quiet", out=text)
        runs = 10 * args.robustness_n
        print(f"  {wall:6.1f} s = {wall / 60:.2f} min for {runs} runs ({runs / wall:.1f} runs/s)"
              "  (target < 5 min)")
        print(f"  {cpu_line(runs, wall, text[1])}")

        # (e) fixed costs before the first run
        print("\n(e) fixed costs of a sweep before its first run (fresh processes, best of 2):")
        for name, code in START_UP.items():
            print(f"  {name:62s} {min(fresh(code) for _ in range(2)):5.2f} s")
        cfg = Path(tmp) / "rigid.toml"
        small = ["sweep", "--n", "50", "--config", str(cfg), "--quiet"]
        w_plots = cli(*small, "--out", str(Path(tmp) / "p.parquet"))
        w_none = cli(*small, "--out", str(Path(tmp) / "q.parquet"), "--no-plots")
        print(f"  {'the plots (capture map, histograms), 50 runs':62s} {w_plots - w_none:5.2f} s")
        print(f"  {'sheetsteer sweep --n 50 (rigid, 2 kHz, noise), whole command':62s} "
              f"{w_none:5.2f} s")
    print(f"\nat the end: {load()}")


if __name__ == "__main__":
    main()
