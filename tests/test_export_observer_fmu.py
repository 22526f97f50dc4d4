"""The controller FMU on raw sensor readings (``export fmu --kind controller-sensors``).

Plumbing: driven through FMPy by a ``--sensing edges`` run's raw readings, the FMU gives the
modes, commands and estimates of the exported library's own ``replay`` on the same file
(the library's step on raw readings, itself equal to the compiled loop:
tests/test_export_observer_replay.py); a bad reading flagged valid gives a finite command
and SHEETSTEER_BAD_MEASUREMENT through the FMU too.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from sheetsteer import paper_scenario, simulate  # noqa: E402
from sheetsteer.estimation.raw import RAW_COLUMNS  # noqa: E402
from sheetsteer.export import c as export_c  # noqa: E402
from sheetsteer.export import fmu  # noqa: E402
from sheetsteer.problem import Problem  # noqa: E402

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
T = 5e-4
EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True, t_end_s=0.5)
EST = ("est_x_mm", "est_y_mm", "est_phi_deg")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    sc = paper_scenario(**EDGES)
    res = simulate(sc)
    d = tmp_path_factory.mktemp("sensors")
    pb = Problem.from_scenario(sc)
    path = fmu.write_fmu(pb, "controller-sensors", d / "ctl.fmu")
    export_c.write_c(pb, d / "lib")
    srcs = sorted(str(p) for p in (d / "lib").glob("*.c"))
    subprocess.run([CC, "-std=c99", "-O2", *srcs, "-lm", "-o", str(d / "replay")], check=True)
    (d / "samples.csv").write_text(res.samples_csv())
    out = subprocess.run([str(d / "replay"), str(d / "samples.csv")], capture_output=True,
                         text=True, check=True).stdout.strip().splitlines()
    head = out[0].split(",")
    rows = [r.split(",") for r in out[1:]]
    return res, path, head, rows


class _Slave:
    def __init__(self, path) -> None:
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir, instanceName="c",
                             modelIdentifier=self.md.coSimulation.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def run(self, raw: np.ndarray, corrupt=None):
        """Each sample: the raw inputs, then the outputs; yields (k, cmd, mode, status, est)."""
        vin = [self.vr[c] for c in RAW_COLUMNS]
        vcmd = [self.vr[c] for c in fmu.CMD_COLS]
        vest = [self.vr[c] for c in EST]
        for k, r in enumerate(raw):
            r = np.array(r, dtype=float)
            if corrupt is not None:
                corrupt(k, r)
            self.fmu.setFloat64(vin, list(r))
            cmd = self.fmu.getFloat64(vcmd)
            mode, status = self.fmu.getInt32([self.vr["mode"], self.vr["status"]])
            yield k, cmd, mode, status, self.fmu.getFloat64(vest)
            self.fmu.doStep(k * T, T)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def test_the_sensors_fmu_validates_and_takes_the_raw_inputs(built):
    _, path, _, _ = built
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs == list(RAW_COLUMNS)


def test_the_sensors_fmu_is_the_library_step_on_raw_readings(built):
    res, path, head, rows = built
    s = _Slave(path)
    im = head.index("mode")
    ic = [head.index(c) for c in fmu.CMD_COLS]
    ie = [head.index(c) for c in EST]
    for k, cmd, mode, status, est in s.run(res.estimates["raw"]):
        assert export_c.MODES[mode - 1].value == rows[k][im], k
        want = np.array([float(rows[k][i]) for i in ic])
        # the tolerances: the FMU's time is the importer's (k T summed by doStep)
        np.testing.assert_allclose(cmd, want, rtol=1e-9, atol=1e-12, err_msg=str(k))
        np.testing.assert_allclose(est, [float(rows[k][i]) for i in ie], rtol=0.0,
                                   atol=1e-9, err_msg=str(k))
        assert status == export_c.STATUS.index("OK"), k
    s.close()


def test_a_bad_raw_input_gives_a_finite_command_and_the_status(built):
    res, path, _, _ = built
    i_side = RAW_COLUMNS.index("raw_side1_mm")

    def corrupt(k, r):
        if 200 <= k < 205:  # flagged valid (the recorded flag) but infinite, NaN, or far
            # outside the view: the FMU takes any value, the controller screens it
            r[i_side] = (math.inf, math.nan, 1e6, -math.inf, 1e6)[k - 200]
    s = _Slave(path)
    bad = export_c.STATUS.index("BAD_MEASUREMENT")
    for k, cmd, _, status, est in s.run(res.estimates["raw"], corrupt):
        assert all(math.isfinite(v) for v in (*cmd, *est)), k
        if 200 <= k < 205 and res.estimates["raw"][k][i_side + 1] > 0.5:
            assert status == bad, k
    s.close()
