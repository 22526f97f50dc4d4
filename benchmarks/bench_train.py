"""A 1,000-sheet train end to end, and the on-the-fly precision a train measures today.

Run:  python benchmarks/bench_train.py [--sheets 1000] [--repeat 2] [--reference onboard,paper]
      [--item4] [--no-speed] [--laws paper,precision] [--json FILE]

Speed (issue 20, item 5): ``sheetsteer train --sheets N --ppm 90 --rate 2000 --noise
--plant compliant --sensing edges --reference R`` as a whole process (imports, numba's
cache load, the plan library's load, the workers' start, the sheets, the table,
summary.json and the figures), after one warm-up run that fills numba's cache; the least
wall time of ``--repeat`` runs, with the CPU time of the process and its workers, against
the 20 s target.  R is ``onboard`` by default, the on-board planner the rig runs (item 5:
never a per-sheet CasADi solve), ``paper`` (today's on-the-fly reference) for comparison.
The train's own figures are given beside it (summary.json's ``run``): its sheets alone,
sheets/s, and the plan library's load, or its build when the cache
(``SHEETSTEER_PLAN_CACHE``) does not hold it yet (the warm-up run builds it then: its
``library_s`` is the build).  ``--build`` also times a cold build of that library on the
2 cores, into an empty folder (wall and CPU of the process and its workers).

Precision (``--item4``): the same 1,000-sheet train, in-process, on each on-the-fly law
(``fly_law``: today's ``paper`` and the ``precision`` law of
:mod:`sheetsteer.control.precision`): the 99.73 % quantile of |timing error| at the
transfer nip (target <= 15 um without an actuator lag, <= 25 um with a 5 ms lag), lateral
and skew (targets 0.05 mm, 0.05 deg), with the filter's drag model at 1, 0.7 and 1.3
times the plant's (``obs_drag_ratio``), and whether each target holds.  Figures, not
assertions.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import load, machine

TRAIN = ["--ppm", "90", "--rate", "2000", "--noise", "--plant", "compliant",
         "--sensing", "edges"]
BASE = {"process_speed_mm_s": 500.0, "control_rate_hz": 2000.0, "sensor_noise": True,
        "plant": "compliant", "sensing": "edges"}
#: item 4's cases: (name, changes to BASE)
CASES = (("no lag", {}), ("5 ms lag", {"wheel_lag_s": 0.005, "steer_lag_s": 0.005}),
         ("drag model x0.7", {"obs_drag_ratio": 0.7}),
         ("drag model x1.3", {"obs_drag_ratio": 1.3}),
         ("5 ms lag, drag model x0.7", {"wheel_lag_s": 0.005, "steer_lag_s": 0.005,
                                        "obs_drag_ratio": 0.7}),
         ("5 ms lag, drag model x1.3", {"wheel_lag_s": 0.005, "steer_lag_s": 0.005,
                                        "obs_drag_ratio": 1.3}))
#: the on-the-fly laws item 4 compares (GainParams.fly_law)
LAWS = ("paper", "precision")
#: item 4's targets: |timing| p99.73 without / with the lag [um], lateral [um], skew [deg]
TIMING_TARGET_UM, TIMING_LAG_TARGET_UM, LATERAL_TARGET_UM, SKEW_TARGET_DEG = 15.0, 25.0, 50.0, 0.05


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def end_to_end(sheets: int, out: Path, reference: str = "onboard") -> dict:
    """One ``sheetsteer train`` process: wall and CPU [s] and the train's own figures."""
    cmd = [sys.executable, "-m", "sheetsteer.cli", "train", "--sheets", str(sheets), *TRAIN,
           "--reference", reference, "--out", str(out), "--quiet"]
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        raise SystemExit(f"sheetsteer train failed: {proc.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    r = s["run"]
    return {"reference": reference, "wall_s": wall, "cpu_s": cpu, "sheets_wall_s": r["wall_s"],
            "sheets_per_s": r["sheets_per_s"], "compile_s": r["compile_s"],
            "startup_s": r["startup_s"], "library_s": r.get("library_s", 0.0),
            "library": r.get("library"), "workers": r["workers"], "yield": s["yield"],
            **{k: s[k] for k in ("timing_error_p9973_um", "lateral_error_p9973_um",
                                 "skew_error_p9973_deg")},
            "onboard": s.get("onboard"), "load_after": load()}


def cold_build(out: Path, workers: int = 2) -> dict:
    """Build the 1,000-sheet train's plan library into the empty folder ``out``, in a
    process of its own: wall and CPU [s] (with its workers')."""
    code = ("import sys; from pathlib import Path; from sheetsteer.planning import library; "
            "from sheetsteer.studies.train_path import SheetPath, train_params; "
            "from sheetsteer.studies.train_sheets import nominal_scenario, train_base; "
            f"b = train_base({{**{BASE!r}, 'reference': 'onboard'}}); "
            "sc = nominal_scenario(b, SheetPath.of(train_params(ppm=90.0), 297.0, 500.0)); "
            f"lib = library.build(sc, folder=Path({str(out)!r}), workers={workers}, "
            "progress=None); print(lib.hash, lib.box.n_nodes, int(lib.node_ok.sum()))")
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        raise SystemExit(f"the library build failed: {proc.stderr.strip()}")
    key, nodes, ok = proc.stdout.split()
    return {"wall_s": wall, "cpu_s": cpu, "library": key, "nodes": int(nodes),
            "nodes_planned": int(ok), "workers": workers, "load_after": load()}


def meets(row: dict) -> dict[str, bool]:
    """Which of item 4's targets a row of :func:`precision` meets."""
    lag = row.get("wheel_lag_s", 0.0) > 0.0
    return {"timing": row["timing_error_p9973_um"] <= (TIMING_LAG_TARGET_UM if lag
                                                       else TIMING_TARGET_UM),
            "lateral": row["lateral_error_p9973_um"] <= LATERAL_TARGET_UM,
            "skew": row["skew_error_p9973_deg"] <= SKEW_TARGET_DEG}


def precision(sheets: int, out: Path, laws: tuple[str, ...] = LAWS,
              workers: int | None = None) -> list[dict]:
    """Item 4's figures: one train per law and case (:data:`CASES`)."""
    from sheetsteer.studies.train import run_train, train_params

    rows = []
    for law in laws:
        for name, changes in CASES:
            res = run_train(sheets, train=train_params(ppm=90.0),
                            base={**BASE, "fly_law": law, **changes}, workers=workers,
                            out_dir=out / f"{law}-{name.replace(' ', '_').replace(',', '')}",
                            figures=False)
            s = res.summary
            r = {"law": law, "case": name, **changes, "yield": s["yield"],
                 "failures": s["failures"],
                 "timing_error_p9973_um": s["timing_error_p9973_um"],
                 "timing_error_mean_um": s["timing_error_mean_um"],
                 "timing_error_std_um": s["timing_error_std_um"],
                 "lateral_error_p9973_um": s["lateral_error_p9973_um"],
                 "skew_error_p9973_deg": s["skew_error_p9973_deg"]}
            r["meets"] = meets(r)
            rows.append(r)
            held = ", ".join(k for k, v in r["meets"].items() if v) or "none"
            print(f"  {law:9s} {name:26s} timing p99.73 {r['timing_error_p9973_um']:6.1f} um "
                  f"(mean {r['timing_error_mean_um']:+6.1f}), lateral "
                  f"{r['lateral_error_p9973_um']:6.1f} um, skew {r['skew_error_p9973_deg']:.4f}"
                  f" deg, yield {r['yield']:.2%}; meets: {held}", flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sheets", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--reference", default="onboard",
                    help="the references timed, of onboard, paper (default onboard)")
    ap.add_argument("--item4", action="store_true", help="also the precision figures")
    ap.add_argument("--build", action="store_true",
                    help="also time a cold build of the on-board train's plan library")
    ap.add_argument("--no-speed", action="store_true", help="skip the end-to-end timing")
    ap.add_argument("--laws", default=",".join(LAWS),
                    help=f"the on-the-fly laws of --item4, of {', '.join(LAWS)} (default both)")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    laws = tuple(v.strip() for v in args.laws.split(",") if v.strip())
    refs = tuple(v.strip() for v in args.reference.split(",") if v.strip())
    if not refs or set(refs) - {"onboard", "paper"}:
        print(f"bench_train: --reference must name some of onboard, paper, got "
              f"{args.reference!r}", file=sys.stderr)
        return 2
    if not laws or set(laws) - set(LAWS):
        print(f"bench_train: --laws must name some of {', '.join(LAWS)}, got {args.laws!r}",
              file=sys.stderr)
        return 2
    out: dict = {"machine": machine(), "cores": os.cpu_count(), "command":
                 f"sheetsteer train --sheets {args.sheets} {' '.join(TRAIN)}"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.no_speed:
            out["load_before"] = load()
            out["speed"] = {}
            for ref in refs:
                warm = end_to_end(20, tmp / f"warm-{ref}", ref)  # numba's caches, the library
                runs = [end_to_end(args.sheets, tmp / f"run{i}-{ref}", ref)
                        for i in range(args.repeat)]
                best = min(runs, key=lambda r: r["wall_s"])
                out["speed"][ref] = {"warmup": warm, "runs": runs, "best_wall_s": best["wall_s"],
                                     "target_s": 20.0,
                                     "best_over_target": best["wall_s"] / 20.0}
                lib = (f"; library {best['library']} loaded in {best['library_s']:.2f} s "
                       f"(warm-up: {warm['library_s']:.2f} s)" if best["library"] else "")
                ob = best["onboard"]
                plans = (f"; {ob['planned']} planned on board, {ob['fallbacks']} fallbacks "
                         f"{ob['fallback_reasons']}" if ob else "")
                print(f"{out['command']} --reference {ref}\n  best of {args.repeat}: "
                      f"{best['wall_s']:.2f} s wall ({best['cpu_s']:.2f} s CPU; the sheets "
                      f"alone {best['sheets_wall_s']:.2f} s, {best['sheets_per_s']:.1f} "
                      f"sheets/s on {best['workers']} workers; start-up "
                      f"{best['startup_s']:.2f} s, numba cache {best['compile_s']:.2f} s{lib})"
                      f", target 20 s: {best['wall_s'] / 20:.2f} of it; yield "
                      f"{best['yield']:.2%}, p99.73 |timing| "
                      f"{best['timing_error_p9973_um']:.1f} um, lateral "
                      f"{best['lateral_error_p9973_um']:.1f} um, skew "
                      f"{best['skew_error_p9973_deg']:.4f} deg{plans}; {best['load_after']}",
                      flush=True)
                for i, r in enumerate(runs):
                    print(f"    run {i}: {r['wall_s']:.2f} s wall, {r['cpu_s']:.2f} s CPU, "
                          f"{r['sheets_per_s']:.1f} sheets/s; {r['load_after']}")
            out["load_after"] = load()
        if args.build:
            b = out["build"] = cold_build(tmp / "plans")
            print(f"plan library {b['library']} built cold: {b['wall_s']:.1f} s wall, "
                  f"{b['cpu_s']:.1f} s CPU on {b['workers']} workers, {b['nodes_planned']} of "
                  f"{b['nodes']} nodes planned; {b['load_after']}", flush=True)
        if args.item4:
            print(f"precision at the transfer nip, {args.sheets} sheets "
                  f"({', '.join(laws)}):")
            out["precision"] = precision(args.sheets, tmp / "item4", laws)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
