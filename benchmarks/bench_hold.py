"""The registered sheet held at rest with ordinary encoders (issue 19, item 3): the yield
table (encoder counts x plant) and whether each verdict survives a longer run.

Run:  python benchmarks/bench_hold.py [--n 300] [--counts 1024,2048,4096]
          [--plants rigid,compliant] [--t-end 12] [--t-extend 20] [--workers W]
          [--seed 0] [--set KEY=VALUE ...] [--json FILE]

Every cell is one seeded box sweep (``sheetsteer.studies.sweep``: x0 +-20 mm, y0 +-10 mm,
phi0 +-5 deg, uniform) on the compiled sampled loop at the robustness study's realistic base
(``studies.robustness.REALISTIC_BASE``: 2 kHz, noise, 0.05 mm / 0.05 deg / 0.05 deg
steering / 0.01 rad/s at rest) under ``sensing = "edges"``, run twice on the same cases and
noise seeds: to ``--t-end`` and to ``--t-extend``.  Per cell:

* ``yield`` at each end time (converged: within spec from ``t_converged_s`` to the end);
* ``stable``: runs converged at ``--t-end`` that are converged at ``--t-extend`` with the
  same ``t_converged_s`` (to 1e-9 s), and ``moved``: those whose verdict or time changed;
* ``held``: runs that entered the hold (q5) and were in it at the end, and the p95 of
  ``t_converged_s``.

``--set hold=never`` measures the four-mode automaton of before (q4 to the end).  Figures,
not assertions; the JSON holds every cell.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, val = item.partition("=")
        if not _:
            sys.exit(f"--set wants KEY=VALUE, got {item!r}")
        low = val.strip().lower()
        if low in ("true", "false"):
            out[key] = low == "true"
        else:
            try:
                out[key] = int(val)
            except ValueError:
                try:
                    out[key] = float(val)
                except ValueError:
                    out[key] = val
    return out


def cell(n: int, seed: int, base: dict, t_end: float, t_extend: float, workers: int | None,
         tmp: Path) -> dict:
    """One (counts, plant) cell: the same box to t_end and to t_extend."""
    from sheetsteer.studies.sweep import sweep

    cols = {}
    wall = 0.0
    for tag, te in (("short", t_end), ("long", t_extend)):
        res = sweep(n, seed=seed, base={**base, "t_end_s": te}, workers=workers,
                    out=tmp / f"{tag}-{time.monotonic_ns()}.parquet")
        wall += res.wall_s
        cols[tag] = res.table.to_pydict()
    a, b = cols["short"], cols["long"]
    assert a["run_id"] == b["run_id"]
    conv_a, conv_b = np.array(a["converged"], bool), np.array(b["converged"], bool)
    tc_a = np.array(a["t_converged_s"], float)
    tc_b = np.array(b["t_converged_s"], float)
    same_t = np.abs(tc_a - tc_b) <= 1e-9
    stable = conv_a & conv_b & same_t
    held = np.array(b["time_q5_s"], float) > 0.0 if "time_q5_s" in b else np.zeros(n, bool)
    moved = [int(r) for r, ok, c in zip(a["run_id"], stable, conv_a, strict=True) if c and not ok]
    return {
        "n_runs": n,
        "yield_t_end": float(conv_a.mean()), "yield_t_extend": float(conv_b.mean()),
        "converged_t_end": int(conv_a.sum()), "converged_t_extend": int(conv_b.sum()),
        "stable": int(stable.sum()), "moved": len(moved), "moved_run_ids": moved[:20],
        "ended_early": int(sum(s != "ok" for s in b["status"])),
        "entered_hold": int(held.sum()),
        "t_converged_p95_s": (float(np.nanpercentile(tc_b[conv_b], 95)) if conv_b.any()
                              else math.nan),
        "t_converged_max_s": float(np.nanmax(tc_b[conv_b])) if conv_b.any() else math.nan,
        "wall_s": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--counts", default="1024,2048,4096")
    ap.add_argument("--plants", default="rigid,compliant")
    ap.add_argument("--t-end", type=float, default=12.0)
    ap.add_argument("--t-extend", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from sheetsteer.studies.robustness import REALISTIC_BASE

    extra = parse_set(args.set)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for plant in args.plants.split(","):
            for counts in (int(c) for c in args.counts.split(",")):
                base = {**REALISTIC_BASE, "sensing": "edges", "plant": plant,
                        "encoder_counts_per_rev": counts, **extra}
                r = {"plant": plant, "counts": counts,
                     **cell(args.n, args.seed, base, args.t_end, args.t_extend, args.workers,
                            Path(d))}
                rows.append(r)
                print(f"{plant:9s} {counts:6d}  yield {100 * r['yield_t_end']:5.1f} % "
                      f"({args.t_end:g} s) {100 * r['yield_t_extend']:5.1f} % "
                      f"({args.t_extend:g} s)  stable {r['stable']}/{r['converged_t_end']}  "
                      f"moved {r['moved']}  held {r['entered_hold']}  ended early "
                      f"{r['ended_early']}  t95 {r['t_converged_p95_s']:.3f} s  "
                      f"[{r['wall_s']:.0f} s]", flush=True)
    out = {"n": args.n, "seed": args.seed, "t_end_s": args.t_end,
           "t_extend_s": args.t_extend, "set": extra, "rows": rows}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
