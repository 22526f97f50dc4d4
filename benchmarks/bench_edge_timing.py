"""``encoder_speed = "edge_timing"`` at rest: does t_converged_s stay when the run grows?

Run:  python benchmarks/bench_edge_timing.py [--json FILE]

The paper scenario (2 kHz, default noise, edge sensing, compiled loop) on both plants and
both observers at 65,536, 4,096 and 1,024 counts per revolution, and four core-box corners
(x0 +-20 mm, y0 +-10 mm, phi0 +-5 deg; 65,536 counts) on the compliant plant (both
observers) and the rigid plant (EKF), each run to t_end 12 s and to 20 s on the same noise.
Per case: t_converged_s at both ends (None: not converged; equal: the verdict held) and the
largest true wheel speed from 6 s to the end of the 20 s run [rad/s] (the at-rest limit is
0.01).  Figures, not assertions.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.model.state import S

CORNERS = ((-20.0, 10.0, -5.0), (20.0, 10.0, 5.0), (20.0, -10.0, -5.0), (-20.0, -10.0, 5.0))


def cases() -> list[dict]:
    out = [dict(encoder_counts_per_rev=counts, plant=plant, observer=obs)
           for counts in (65536, 4096, 1024) for plant in ("rigid", "compliant")
           for obs in ("ekf", "luenberger")]
    out += [dict(x0_mm=x0, y0_mm=y0, phi0_deg=p0, plant=plant, observer=obs)
            for x0, y0, p0 in CORNERS
            for plant, obs in (("compliant", "ekf"), ("compliant", "luenberger"), ("rigid", "ekf"))]
    return out


def run(case: dict) -> dict:
    row = dict(case)
    for te in (12.0, 20.0):
        res = simulate(paper_scenario(control_rate_hz=2000.0, sensing="edges",
                                      sensor_noise=True, encoder_speed="edge_timing",
                                      t_end_s=te, **case))
        row[f"t_converged_{int(te)}_s"] = res.summary()["t_converged_s"]
        if te == 20.0:
            e = res.estimates
            late = e["t"] >= 6.0
            row["wheel_max_after_6s_rad_s"] = float(
                np.abs(e["truth_state"][late][:, [S.THETA1_DOT, S.THETA2_DOT]]).max())
    row["held"] = (row["t_converged_12_s"] is not None
                   and row["t_converged_12_s"] == row["t_converged_20_s"])
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for case in cases():
        r = run(case)
        rows.append(r)
        print(json.dumps(r), flush=True)
    if args.json:
        from sheetsteer.files import write_text_atomic

        write_text_atomic(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
