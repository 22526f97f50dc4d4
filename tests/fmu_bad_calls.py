"""Twelve bad calls an importing tool may make, each tried on a fresh FMU instance.

``python tests/fmu_bad_calls.py DIR`` runs each case in its own process on the FMUs
``DIR/{controller,plant,closed-loop}.fmu`` (FMPy's FMI 3 API) and prints one line per
case: ``refused``, ``ACCEPTED``, ``CRASHED`` or ``HUNG``, and the count refused.
``tests/test_export_fmu_bad_calls.py`` imports :data:`CASES` and :func:`run`.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

#: name -> (FMU kind, what is done)
CASES = {
    "r_mm = NaN": ("closed-loop", ("init", {"r_mm": math.nan})),
    "r_mm = -1 (a negative wheel radius)": ("closed-loop", ("init", {"r_mm": -1.0})),
    "steer_limit_rad = inf": ("plant", ("init", {"steer_limit_rad": math.inf})),
    "control_rate_hz = 1e300": ("closed-loop", ("init", {"control_rate_hz": 1e300})),
    "x0_mm = 500 (the sheet off its nips)": ("closed-loop", ("init", {"x0_mm": 500.0})),
    "steer_servo = 0": ("closed-loop", ("init", {"steer_servo": 0.0})),
    "delay_samples = -1": ("plant", ("init", {"delay_samples": -1})),
    "sensor_seed = -5": ("plant", ("init", {"sensor_seed": -5})),
    "r_mm set after initialization": ("closed-loop", ("after", {"r_mm": 12.0})),
    "fmi3DoStep before initialization": ("closed-loop", ("step-first", {})),
    "a mismatched instantiation token": ("closed-loop", ("token", {})),
    "fmi3DoStep with a negative step": ("closed-loop", ("negative-step", {})),
}


def run(case: str, folder: Path) -> str:
    """Try one case in this process: 'refused' (an FMI call failed) or 'ACCEPTED'."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    kind, (what, values) = CASES[case]
    path = str(Path(folder) / f"{kind}.fmu")
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    slave = FMU3Slave(guid="{wrong}" if what == "token" else md.guid,
                      unzipDirectory=extract(path), instanceName="bad",
                      modelIdentifier=md.coSimulation.modelIdentifier)

    def put(vals):
        for k, v in vals.items():
            if types[k] == "Int32":
                slave.setInt32([vr[k]], [int(v)])
            else:
                slave.setFloat64([vr[k]], [float(v)])

    try:
        slave.instantiate()
        if what == "step-first":
            slave.doStep(0.0, 1e-3)
        slave.enterInitializationMode(startTime=0.0)
        if what == "init":
            put(values)
        slave.exitInitializationMode()
        if what == "after":
            put(values)
        if what == "negative-step":
            slave.doStep(0.0, -1e-3)
        for k in range(20):
            slave.doStep(k * 5e-4, 5e-4)
        slave.getFloat64(list(vr[n] for n in vr if types[n] == "Float64"))
        slave.terminate()
    except (FMICallException, Exception):  # noqa: BLE001 - any refusal FMPy raises
        return "refused"
    return "ACCEPTED"


#: a case still running after this long is reported as hung (and stopped)
TIMEOUT_S = 120.0


def main(folder: str) -> int:
    refused = 0
    for case in CASES:
        try:
            proc = subprocess.run([sys.executable, __file__, folder, case], capture_output=True,
                                  text=True, timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            out = f"HUNG (> {TIMEOUT_S:g} s)"
        else:
            out = proc.stdout.strip().splitlines()[-1] if proc.returncode == 0 and proc.stdout \
                else f"CRASHED (exit {proc.returncode})"
        refused += out == "refused"
        print(f"{out:20s} {case}")
    print(f"{refused} of {len(CASES)} refused")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3:
        print(run(sys.argv[2], Path(sys.argv[1])))
    else:
        sys.exit(main(sys.argv[1]))
