"""A sensor stuck at each onset of a maneuver: isolation delay and the run's end.

Paper scenario (2 kHz, edge sensing, noise), one sensor stuck from ``at`` to the end, over
onsets 0.1-1.5 s: per plant, observer and sensor, the delay from the onset to the stuck
sensor's first isolation, the estimate's end error and the verdict (``converged``: the
0.01 mm / 0.01 deg spec).  One JSON line a run::

    python benchmarks/bench_stuck_onsets.py [--plants compliant,rigid]
        [--observers ekf,luenberger] [--sensors 1,2,3] [--onsets 0.1:1.5:0.1]
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from sheetsteer import paper_scenario, simulate

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
NAMES = ("side1", "side2", "lead")


def onsets(spec: str) -> list[float]:
    a, b, s = (float(v) for v in spec.split(":"))
    n = int(round((b - a) / s))
    return [round(a + k * s, 6) for k in range(n + 1)]


def run(plant: str, obs: str, sensor: int, at: float) -> dict:
    sc = paper_scenario(edge_fault="stuck", edge_fault_sensor=sensor, edge_fault_at_s=at,
                        edge_fault_for_s=14.0, plant=plant, observer=obs, **EDGES)
    res = simulate(sc)
    s = res.summary()
    err = res.estimates["estimate"][-1, :3] - res.estimates["truth"][-1]
    first = s["edge_first_isolated_at_s"]
    name = NAMES[sensor - 1]
    return dict(plant=plant, obs=obs, sensor=name, at=at,
                delay=None if name not in first else round(first[name] - at, 4),
                others=[k for k in first if k != name],
                ex=round(err[0] * 1e3, 1), ey=round(err[1] * 1e3, 1),
                ephi=round(math.degrees(err[2]), 4), conv=s["converged"],
                reacq=s["observer_reacquisitions"], slips=s["nip_slip_samples"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="compliant,rigid")
    ap.add_argument("--observers", default="ekf,luenberger")
    ap.add_argument("--sensors", default="1,2,3")
    ap.add_argument("--onsets", default="0.1:1.5:0.1")
    a = ap.parse_args(argv)
    for plant in a.plants.split(","):
        for obs in a.observers.split(","):
            for sensor in (int(v) for v in a.sensors.split(",")):
                for at in onsets(a.onsets):
                    print(json.dumps(run(plant, obs, sensor, at)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
