"""A 1,000-sheet train end to end, and the on-the-fly precision a train measures today.

Run:  python benchmarks/bench_train.py [--sheets 1000] [--repeat 2] [--item4] [--no-speed]
      [--laws paper,precision] [--json FILE]

Speed (issue 20, item 5): ``sheetsteer train --sheets N --ppm 90 --rate 2000 --noise
--plant compliant --sensing edges`` as a whole process (imports, numba's cache load, the
workers' start, the sheets, the table, summary.json and the figures), after one warm-up
run that fills numba's cache; the least wall time of ``--repeat`` runs, with the CPU time
of the process and its workers, against the 20 s target.  The train's own figure for its
sheets alone (``run.wall_s`` of summary.json) is given beside it.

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
    ap.add_argument("--item4", action="store_true", help="also the precision figures")
    ap.add_argument("--no-speed", action="store_true", help="skip the end-to-end timing")
    ap.add_argument("--laws", default=",".join(LAWS),
                    help=f"the on-the-fly laws of --item4, of {', '.join(LAWS)} (default both)")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    laws = tuple(v.strip() for v in args.laws.split(",") if v.strip())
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
            print(f"precision at the transfer nip, {args.sheets} sheets "
                  f"({', '.join(laws)}):")
            out["precision"] = precision(args.sheets, tmp / "item4", laws)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
