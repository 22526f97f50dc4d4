"""Twelve bad calls an importing tool may make, each tried on a fresh FMU instance.

``python tests/fmu_bad_calls.py DIR`` runs each case in its own process on the FMUs
``DIR/{controller,plant,closed-loop}.fmu`` (FMPy's FMI 3 API) and prints one line per
case and the count refused.  A case counts as refused only the way FMI says a call is
refused: a call that returns ``fmi3Error`` or ``fmi3Discard`` (FMPy raises
``FMICallException`` with the status), or, for the instantiation, a NULL instance; and
only with a logger message, from that call, that names the variable (or the function)
of the case.  Otherwise the line says ``ACCEPTED``, ``UNNAMED`` (refused without
naming it), ``STATUS`` (another status, such as ``fmi3Fatal``), ``ERROR`` (another
exception), ``CRASHED`` or ``HUNG``.
``tests/test_export_fmu_bad_calls.py`` imports :data:`CASES` and :func:`run`.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

#: name -> (FMU kind, what is done, the variable or function the refusal's message names)
CASES = {
    "r_mm = NaN": ("closed-loop", ("init", {"r_mm": math.nan}), "r_mm"),
    "r_mm = -1 (a negative wheel radius)": ("closed-loop", ("init", {"r_mm": -1.0}), "r_mm"),
    "steer_limit_rad = inf": ("plant", ("init", {"steer_limit_rad": math.inf}),
                              "steer_limit_rad"),
    "control_rate_hz = 1e300": ("closed-loop", ("init", {"control_rate_hz": 1e300}),
                                "control_rate_hz"),
    "x0_mm = 500 (the sheet off its nips)": ("closed-loop", ("init", {"x0_mm": 500.0}),
                                             "x0_mm"),
    "steer_servo = 0": ("closed-loop", ("init", {"steer_servo": 0.0}), "steer_servo"),
    "delay_samples = -1": ("plant", ("init", {"delay_samples": -1}), "delay_samples"),
    "sensor_seed = -5": ("plant", ("init", {"sensor_seed": -5}), "sensor_seed"),
    "r_mm set after initialization": ("closed-loop", ("after", {"r_mm": 12.0}), "r_mm"),
    "fmi3DoStep before initialization": ("closed-loop", ("step-first", {}), "fmi3DoStep"),
    "a mismatched instantiation token": ("closed-loop", ("token", {}), "instantiationToken"),
    "fmi3DoStep with a negative step": ("closed-loop", ("negative-step", {}), "fmi3DoStep"),
}
#: the statuses that refuse a call (FMI 3.0: fmi3Discard = 2, fmi3Error = 3)
REFUSING = {2: "fmi3Discard", 3: "fmi3Error"}


def run(case: str, folder: Path) -> str:
    """Try one case in this process: its verdict (``refused``, ``ACCEPTED``, ``UNNAMED``,
    ``STATUS``, ``ERROR``), then what the FMU said."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    kind, (what, values), named = CASES[case]
    path = str(Path(folder) / f"{kind}.fmu")
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    slave = FMU3Slave(guid="{wrong}" if what == "token" else md.guid,
                      unzipDirectory=extract(path), instanceName="bad",
                      modelIdentifier=md.coSimulation.modelIdentifier)
    log: list[str] = []
    mark = [0]  # where the log stood when the current call began

    def logger(env, status, category, message):
        log.append(message.decode(errors="replace"))

    def call(fn, *args):
        mark[0] = len(log)
        return fn(*args)

    def verdict(how: str) -> str:
        said = log[mark[0]:]
        if not any(named in m for m in said):
            return f"UNNAMED {how}, logged {said!r} (not naming {named})"
        return f"refused {how}: {said[-1]}"

    def put(vals):
        for k, v in vals.items():
            if types[k] == "Int32":
                call(slave.setInt32, [vr[k]], [int(v)])
            else:
                call(slave.setFloat64, [vr[k]], [float(v)])

    try:
        try:
            call(lambda: slave.instantiate(logMessage=logger))
        except Exception as exc:  # noqa: BLE001 - FMPy's plain Exception for a NULL instance
            if "Failed to instantiate" not in str(exc):
                raise
            return verdict("(a NULL instance)")
        if what == "step-first":
            call(slave.doStep, 0.0, 1e-3)
        call(slave.enterInitializationMode, None, 0.0)
        if what == "init":
            put(values)
        call(slave.exitInitializationMode)
        if what == "after":
            put(values)
        if what == "negative-step":
            call(slave.doStep, 0.0, -1e-3)
        for k in range(20):
            call(slave.doStep, k * 5e-4, 5e-4)
        call(slave.getFloat64, [vr[n] for n in vr if types[n] == "Float64"])
        call(slave.terminate)
    except FMICallException as exc:
        if exc.status not in REFUSING:
            return f"STATUS {exc.status} from {exc.function}, logged {log[mark[0]:]!r}"
        return verdict(f"({exc.function}: {REFUSING[exc.status]})")
    except Exception as exc:  # noqa: BLE001 - no refusal: say what it was
        return f"ERROR {type(exc).__name__}: {exc}"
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
        refused += out.split()[0] == "refused"
        print(f"{case}: {out}")
    print(f"{refused} of {len(CASES)} refused")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3:
        print(run(sys.argv[2], Path(sys.argv[1])))
    else:
        sys.exit(main(sys.argv[1]))
