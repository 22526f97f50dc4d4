"""Every engine's answers over a box sample, to the bit: for an A/B check of a refactoring.

Run: python benchmarks/engine_fingerprint.py --out A.json   (in tree A)
     python benchmarks/engine_fingerprint.py --compare A.json   (in tree B)

Writes (or compares with) a JSON of, per case and engine: every recorded row's final
state, the row count, the jumps (edge, time), and the sweep row (``run_metrics``),
floats as exact hex.  Only the public API (``simulate``, ``run_metrics``) is used, so
both sides may differ in everything behind it.  ``--compare`` prints the largest
difference of each kind and exits 1 when any figure differs by more than ``--tol``
(0: bit for bit).  Nothing here is a test assertion; ``tests/test_engine.py`` pins the
engines to independent facts.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def _h(v):
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v).hex()
    return str(v)


def cases(n: int):
    rng = np.random.default_rng(2026)
    box = np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-10, 10, n),
                           rng.uniform(-5, 5, n)])
    return [dict(zip(("x0_mm", "y0_mm", "phi0_deg"), map(float, v), strict=True)) for v in box]


def fingerprint(n: int) -> dict:
    from sheetsteer import paper_scenario, simulate
    from sheetsteer.scenario import on_the_fly_scenario
    from sheetsteer.simulate import run_metrics

    runs = []
    box = cases(n)
    for k, c in enumerate(box):
        runs.append((f"fast-{k}", paper_scenario(t_end_s=15.0, **c), ("fast",)))
    for k, c in enumerate(box[:2]):
        runs.append((f"reference-{k}", paper_scenario(t_end_s=15.0, **c), ("reference",)))
    realistic = dict(control_rate_hz=2000.0, sensor_noise=True)
    for plant in ("rigid", "compliant"):
        for k, c in enumerate(box[:4]):
            runs.append((f"sampled-{plant}-{k}", paper_scenario(t_end_s=6.0, plant=plant,
                                                                **realistic, **c),
                         ("fast", "reference") if k == 0 else ("fast",)))
    runs.append(("sampled-edges", paper_scenario(t_end_s=3.0, sensing="edges", **realistic),
                 ("fast",)))
    runs.append(("fly", on_the_fly_scenario(500.0, timing_error_mm=0.5, y0_mm=2.0,
                                            phi0_deg=1.0), ("fast", "reference")))
    runs.append(("fly-sampled", on_the_fly_scenario(500.0, timing_error_mm=0.5, y0_mm=2.0,
                                                    phi0_deg=1.0, plant="compliant",
                                                    **realistic), ("fast",)))
    runs.append(("max-jumps", paper_scenario(max_jumps=3), ("fast", "reference")))
    out = {}
    for name, sc, engines in runs:
        for eng in engines:
            res = simulate(sc, engine=eng)
            rec = {"engine": res.engine, "n_rows": len(res.t),
                   "x_end": [_h(v) for v in res.x[-1]],
                   "jumps": [[j.edge, _h(j.t)] for j in res.hybrid.jumps],
                   "termination": res.termination.value, "message": res.message}
            if eng == "fast":
                rec["row"] = {k: _h(v) for k, v in run_metrics(sc).row().items()}
            out[f"{name}/{eng}"] = rec
    return out


def _num(v):
    return float.fromhex(v) if isinstance(v, str) and v.startswith(("0x", "-0x", "inf", "-inf",
                                                                      "nan")) else v


def compare(a: dict, b: dict, tol: float) -> int:
    worst: dict[str, float] = {}
    bad = []
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            bad.append(f"{key}: only in one")
            continue
        ra, rb = a[key], b[key]
        for f in ("engine", "n_rows", "termination", "message"):
            if ra[f] != rb[f]:
                bad.append(f"{key}: {f} {ra[f]!r} != {rb[f]!r}")
        if [j[0] for j in ra["jumps"]] != [j[0] for j in rb["jumps"]]:
            bad.append(f"{key}: jump edges differ")
        pairs = [("x_end", x, y) for x, y in zip(ra["x_end"], rb["x_end"], strict=True)]
        pairs += [("jump t", x[1], y[1]) for x, y in zip(ra["jumps"], rb["jumps"], strict=False)]
        for k in ra.get("row", {}):
            pairs.append((f"row {k}", ra["row"][k], rb["row"][k]))
        for kind, x, y in pairs:
            x, y = _num(x), _num(y)
            if isinstance(x, float) and isinstance(y, float):
                if math.isnan(x) and math.isnan(y):
                    continue
                d = abs(x - y)
                worst[kind.split()[0]] = max(worst.get(kind.split()[0], 0.0), d)
                if not d <= tol:
                    bad.append(f"{key}: {kind} {x!r} != {y!r}")
            elif x != y:
                bad.append(f"{key}: {kind} {x!r} != {y!r}")
    print(f"{len(a)} runs compared; largest differences: "
          + ", ".join(f"{k} {v:.3g}" for k, v in sorted(worst.items())))
    for line in bad[:40]:
        print("  DIFF", line)
    print("identical" if not bad else f"{len(bad)} differences")
    return 1 if bad else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", help="write the fingerprint here")
    ap.add_argument("--compare", help="compare with this fingerprint")
    ap.add_argument("--cases", type=int, default=20, help="box cases (20)")
    ap.add_argument("--tol", type=float, default=0.0, help="--compare: allowed difference")
    args = ap.parse_args()
    fp = fingerprint(args.cases)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(fp, fh, indent=0)
    if args.compare:
        with open(args.compare) as fh:
            sys.exit(compare(json.load(fh), fp, args.tol))


if __name__ == "__main__":
    main()
