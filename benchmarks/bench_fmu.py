"""The closed-loop FMU in FMPy beside `sheetsteer simulate --rate` (issue 10, item 4).

Run:  python benchmarks/bench_fmu.py [--repeat 3]

Builds the closed-loop FMU of the paper scenario (2 kHz, rigid plant; the
build time is reported), then times, best of ``--repeat``:

* ``fmpy.simulate_fmu`` at a 10 ms output interval (FMPy steps the FMU every
  10 ms; the FMU's own loop runs the 20,000 control periods inside);
* the same at a 0.5 ms output interval (one FMPy step per control period:
  FMPy's own per-step cost shows);
* ``sheetsteer.simulate`` on the compiled sampled loop (numba, cache loaded
  by a first call).

and prints the ratios.  Nothing here is a test assertion.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from timing import best_of


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from fmpy import simulate_fmu

    from sheetsteer.export import fmu
    from sheetsteer.problem import Problem
    from sheetsteer.scenario import paper_scenario
    from sheetsteer.simulate import simulate

    sc = paper_scenario(control_rate_hz=2000.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "loop.fmu"
        t0 = time.perf_counter()
        fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", path)
        t_build = time.perf_counter() - t0
        out = ["x_mm", "y_mm", "phi_deg", "mode"]
        t10 = best_of(lambda: simulate_fmu(str(path), output_interval=0.01, output=out),
                   args.repeat)
        t05 = best_of(lambda: simulate_fmu(str(path), output_interval=0.0005, output=out),
                   args.repeat)
    simulate(sc)  # compile or load the compiled loop first
    tpy = best_of(lambda: simulate(sc), args.repeat)
    load = os.getloadavg()[0]
    n = round(sc.t_end_s * sc.sampled.control_rate_hz)
    print(f"closed-loop FMU, paper scenario, {n} control periods (load average {load:.1f})")
    print(f"  build (export fmu)                 {t_build:8.2f} s")
    print(f"  FMPy, 10 ms output interval        {t10:8.3f} s   "
          f"{1e6 * t10 / n:6.2f} us per control period")
    print(f"  FMPy, 0.5 ms output interval       {t05:8.3f} s   {t05 / t10:5.1f}x the above")
    print(f"  simulate --rate (compiled loop)    {tpy:8.3f} s   {tpy / t10:5.1f}x the 10 ms FMU "
          "run (it also records every row)")


if __name__ == "__main__":
    main()
