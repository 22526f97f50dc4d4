"""A stuck edge sensor on the paper scenario, with and without the fault isolation.

Run:  python benchmarks/bench_faults.py [--fault stuck|biased|blocked|slip]
      [--isolation both|on|off] [--plant both|rigid|compliant] [--sensors 1,2,3]
      [--drag-ratio 1[,R...]] [--json FILE]

Each sensor in turn (side1, side2, lead) does ``--fault`` from t = 1 s to the end of the
10 s run (``edge_fault_for_s`` 14), on the rigid and the compliant plant, with the
extended Kalman filter and the extended Luenberger observer (2 kHz, default noise,
compiled loop), once with ``obs_fault_isolation`` (the default,
sheetsteer.estimation.edge_faults) and once without.  Per run: the sensors isolated and when
first, the re-acquisitions, the final estimation error of x, y [mm] and phi [deg], and
the final pose's offset from the target.  ``--fault slip``: in place of a sensor, nip 1
and nip 2 in turn lose their grip (friction limit x 1e-3) for 50 ms from 0.4 s (mid-q1) on
the compliant plant (the "sensor" column is the nip): what the monitor isolates, the
samples it read as a slip.  ``--drag-ratio``: the filter's creep model under a drag
``obs_drag_ratio`` times the plant's (compliant plant; 1: the plant's), each ratio in turn;
the row then also gives the largest estimation error from the fault on (``max_err_*``).
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from sheetsteer import paper_scenario, simulate

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)


def run(sensor: int, plant: str, obs: str, fault: str, isolation: bool,
        drag_ratio: float = 1.0) -> dict:
    extra = {} if drag_ratio == 1.0 else {"obs_drag_ratio": drag_ratio}
    if fault == "slip":
        sc = paper_scenario(slip_fault_wheel=sensor, slip_fault_at_s=0.4, slip_fault_for_s=0.05,
                            plant=plant, observer=obs, obs_fault_isolation=isolation, **EDGES,
                            **extra)
        at = 0.4
    else:
        sc = paper_scenario(edge_fault=fault, edge_fault_sensor=sensor, edge_fault_at_s=1.0,
                            edge_fault_for_s=14.0, plant=plant, observer=obs,
                            obs_fault_isolation=isolation, **EDGES, **extra)
        at = 1.0
    res = simulate(sc)
    s = res.summary()
    r = res.estimates
    e_all = r["estimate"][:, :3] - r["truth"]
    err = e_all[-1]
    after = np.abs(e_all[r["t"] >= at])
    f = s["final"]
    return {"sensor": sensor, "plant": plant, "observer": obs, "fault": fault,
            "isolation": isolation, "isolated": s["edge_sensors_isolated"],
            "first_isolated_s": s["edge_first_isolated_at_s"],
            "reacquisitions": s["observer_reacquisitions"],
            "slip_samples": s["nip_slip_samples"],
            "est_err_x_mm": float(err[0]), "est_err_y_mm": float(err[1]),
            "est_err_phi_deg": math.degrees(float(err[2])),
            "final_dx_mm": f["x_mm"] - sc.x_target_mm, "final_dy_mm": f["y_mm"] - sc.y_target_mm,
            "final_dphi_deg": f["phi_deg"] - sc.phi_target_deg,
            "converged": s["converged"], "drag_ratio": drag_ratio,
            "max_err_x_mm": float(after[:, 0].max()), "max_err_y_mm": float(after[:, 1].max()),
            "max_err_phi_deg": math.degrees(float(after[:, 2].max()))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fault", default="stuck", choices=("stuck", "biased", "blocked", "slip"))
    ap.add_argument("--json", default=None)
    ap.add_argument("--isolation", default="both", choices=("both", "on", "off"))
    ap.add_argument("--plant", default="both", choices=("both", "rigid", "compliant"))
    ap.add_argument("--sensors", default="1,2,3", help="the faulty sensors (nips for slip)")
    ap.add_argument("--drag-ratio", default="1", help="obs_drag_ratio values, comma-separated")
    args = ap.parse_args()
    try:
        ratios = [float(v) for v in args.drag_ratio.split(",")]
        sensors = [int(v) for v in args.sensors.split(",")]
    except ValueError:
        ap.error("--drag-ratio wants numbers and --sensors integers, comma-separated")
    if not all(math.isfinite(v) and v > 0.0 for v in ratios):
        ap.error("--drag-ratio: each ratio must be a finite number > 0")
    rows = []
    print("sensor plant     observer   isol  isolated (first at s)          reacq "
          "est err x/y [mm], phi [deg]      final offset x/y [mm], phi [deg]  conv"
          "  drag  max err x/y [mm], phi [deg]")
    for isolation in {"both": (False, True), "on": (True,), "off": (False,)}[args.isolation]:
        slip = args.fault == "slip"
        for sensor, ratio in ((s, d) for s in sensors for d in ratios):
            if slip and sensor not in (1, 2):
                continue
            plants = ("rigid", "compliant") if args.plant == "both" else (args.plant,)
            for plant in ("compliant",) if slip else plants:
                for obs in ("ekf", "luenberger"):
                    r = run(sensor, plant, obs, args.fault, isolation, ratio)
                    rows.append(r)
                    iso = ", ".join(f"{k} {v:.4f}" for k, v in r["first_isolated_s"].items())
                    print(f"{sensor:6d} {plant:9s} {obs:10s} {'on' if isolation else 'off':4s}"
                          f"  {iso or '-':30s} {r['reacquisitions']:5d} "
                          f"{r['est_err_x_mm']:+9.4f} {r['est_err_y_mm']:+9.4f} "
                          f"{r['est_err_phi_deg']:+8.4f}   {r['final_dx_mm']:+9.4f} "
                          f"{r['final_dy_mm']:+9.4f} {r['final_dphi_deg']:+8.4f}  "
                          f"{'yes' if r['converged'] else 'no':4s} {ratio:5.2f} "
                          f"{r['max_err_x_mm']:8.4f} {r['max_err_y_mm']:8.4f} "
                          f"{r['max_err_phi_deg']:7.4f}", flush=True)
    if args.json:
        from sheetsteer.files import write_text_atomic

        write_text_atomic(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
