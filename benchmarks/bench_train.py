"""A 1,000-sheet train end to end, and the on-the-fly precision a train measures today.

Run:  python benchmarks/bench_train.py [--sheets 1000] [--repeat 2] [--item4] [--json FILE]

Speed (issue 20, item 5): ``sheetsteer train --sheets N --ppm 90 --rate 2000 --noise
--plant compliant --sensing edges`` as a whole process (imports, numba's cache load, the
workers' start, the sheets, the table, summary.json and the figures), after one warm-up
run that fills numba's cache; the least wall time of ``--repeat`` runs, with the CPU time
of the process and its workers, against the 20 s target.  The train's own figure for its
sheets alone (``run.wall_s`` of summary.json) is given beside it.

Precision (``--item4``): the same 1,000-sheet train, in-process, on today's on-the-fly
law: the 99.73 % quantile of |timing error| at the transfer nip (target <= 15 um without
an actuator lag, <= 25 um with a 5 ms lag), lateral and skew (targets 0.05 mm, 0.05 deg),
with the filter's drag model at 1, 0.7 and 1.3 times the plant's (``obs_drag_ratio``).
Figures, not assertions.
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


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def end_to_end(sheets: int, out: Path) -> dict:
    """One ``sheetsteer train`` process: wall and CPU [s] and the train's own figures."""
    cmd = [sys.executable, "-m", "sheetsteer.cli", "train", "--sheets", str(sheets), *TRAIN,
           "--out", str(out), "--quiet"]
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        raise SystemExit(f"sheetsteer train failed: {proc.stderr.strip()}")
    s = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "sheets_wall_s": s["run"]["wall_s"],
            "sheets_per_s": s["run"]["sheets_per_s"], "compile_s": s["run"]["compile_s"],
            "workers": s["run"]["workers"]}


def precision(sheets: int, out: Path) -> list[dict]:
    """Item 4's figures on today's law, one train per case."""
    from sheetsteer.studies.train import run_train, train_params

    rows = []
    for name, changes in CASES:
        res = run_train(sheets, train=train_params(ppm=90.0), base={**BASE, **changes},
                        out_dir=out / name.replace(" ", "_").replace(",", ""), figures=False)
        s = res.summary
        rows.append({"case": name, **changes, "yield": s["yield"], "failures": s["failures"],
                     "timing_error_p9973_um": s["timing_error_p9973_um"],
                     "timing_error_mean_um": s["timing_error_mean_um"],
                     "lateral_error_p9973_um": s["lateral_error_p9973_um"],
                     "skew_error_p9973_deg": s["skew_error_p9973_deg"]})
        r = rows[-1]
        print(f"  {name:26s} timing p99.73 {r['timing_error_p9973_um']:6.1f} um (mean "
              f"{r['timing_error_mean_um']:+6.1f}), lateral {r['lateral_error_p9973_um']:6.1f}"
              f" um, skew {r['skew_error_p9973_deg']:.4f} deg, yield {r['yield']:.2%}",
              flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sheets", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--item4", action="store_true", help="also the precision figures")
    ap.add_argument("--no-speed", action="store_true", help="skip the end-to-end timing")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    out: dict = {"machine": machine(), "cores": os.cpu_count(), "command":
                 f"sheetsteer train --sheets {args.sheets} {' '.join(TRAIN)}"}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if not args.no_speed:
            out["load_before"] = load()
            warm = end_to_end(20, tmp / "warm")  # fills numba's caches
            runs = [end_to_end(args.sheets, tmp / f"run{i}") for i in range(args.repeat)]
            best = min(runs, key=lambda r: r["wall_s"])
            out.update(warmup=warm, runs=runs, best_wall_s=best["wall_s"],
                       target_s=20.0, best_over_target=best["wall_s"] / 20.0,
                       load_after=load())
            print(f"{out['command']}\n  best of {args.repeat}: {best['wall_s']:.2f} s wall "
                  f"({best['cpu_s']:.2f} s CPU; the sheets alone {best['sheets_wall_s']:.2f} s,"
                  f" {best['sheets_per_s']:.1f} sheets/s on {best['workers']} workers), "
                  f"target 20 s: {best['wall_s'] / 20:.2f} of it; {out['load_after']}")
        if args.item4:
            print(f"precision at the transfer nip, {args.sheets} sheets, today's law:")
            out["precision"] = precision(args.sheets, tmp / "item4")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
