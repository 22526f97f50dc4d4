"""The FMUs under ``sensing = "edges"``: the plant's raw readings, co-simulation, the closed
loop with the observer inside (issue 18, item 3).

* The plant FMU gives the raw readings (``raw_*``: the three edge sensors and the wheel and
  steering encoders, translated from the ``@jitable`` sensing kernels); connected output to
  input with the controller-sensors FMU in FMPy, the two run the compiled loop of
  ``sheetsteer simulate --rate 2000 --sensing edges``: the same mode at every sample, the
  same raw readings and estimates, the final pose within 1e-6 mm.
* Against independent facts: the co-simulated sheet is registered within the scenario's
  spec; the plant FMU's edge readings at a known pose are the pixel centres of the edges'
  crossings computed here by hand (the rectangle's geometry), with the scans and their age
  of a 5 kHz line sensor sampled at 2 kHz; its wheel counts under a uniform acceleration are
  floor(a t^2 / 2 / q), its steering encoder the slewed angle within half its quantum.
* The closed-loop FMU with ``sensing = "edges"`` is ``simulate --sensing edges``.
"""

from __future__ import annotations

import math
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from sheetsteer import paper_scenario, simulate  # noqa: E402
from sheetsteer.cli import main  # noqa: E402
from sheetsteer.estimation.raw import RAW_COLUMNS  # noqa: E402
from sheetsteer.export import fmu  # noqa: E402
from sheetsteer.model.state import S  # noqa: E402
from sheetsteer.problem import Problem  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
import test_export_fmu as fmu_slave  # noqa: E402

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
RATE = 2000.0
T = 1.0 / RATE
EDGES = dict(control_rate_hz=RATE, sensing="edges")
EST = ("est_x_mm", "est_y_mm", "est_phi_deg")
VIEWS = [k for k, c in enumerate(RAW_COLUMNS) if c.endswith("_view")]
#: the final pose's agreement with the compiled loop [mm; phi at 100 mm]: the issue's figure
#: for the closed-loop FMU.  The plant FMU integrates as the compiled loop does (RK4,
#: plant_substeps steps per period under the held command, the stops after each), and the
#: controller FMU is the C library of the replay tests, so what differs is rounding: gcc's
#: and numba's order of operations and the importer's time (k T summed by fmi3DoStep).
#: Measured: 9.1e-12 mm in x, 1.0e-12 rad in phi after the 10 s paper run.
POSE_TOL_MM = 1e-6


@pytest.fixture(scope="module")
def sc():
    return paper_scenario(**EDGES)


@pytest.fixture(scope="module")
def fmus(sc, tmp_path_factory):
    d = tmp_path_factory.mktemp("edges")
    pb = Problem.from_scenario(sc)
    return {k: fmu.write_fmu(pb, k, d / f"{k}.fmu")
            for k in ("plant", "controller-sensors", "closed-loop")}


@pytest.fixture(scope="module")
def reference(sc):
    """``simulate --rate 2000 --sensing edges`` (the compiled sampled loop)."""
    return simulate(sc)


class Slave(fmu_slave.Slave):
    """One instance through FMPy's FMI 3.0 API (tests/test_export_fmu.py's), its variables
    read and written in lists of names."""

    def __init__(self, path, log: list | None = None) -> None:
        super().__init__(path, "s", log)

    def get(self, names):
        return np.array(self.fmu.getFloat64([self.vr[n] for n in names]))

    def put(self, names, values):
        self.fmu.setFloat64([self.vr[n] for n in names], [float(v) for v in values])


def cosimulate(fmus, n: int):
    """The plant FMU's raw outputs into the controller-sensors FMU's inputs, its commands
    back into the plant, n periods: the raw readings, modes, estimates and final pose."""
    plant, ctl = Slave(fmus["plant"]), Slave(fmus["controller-sensors"])
    plant.start()
    ctl.start()
    raws, modes, ests = [], [], []
    for k in range(n + 1):
        raw = plant.get(RAW_COLUMNS)
        ctl.put(RAW_COLUMNS, raw)
        u = ctl.get(fmu.CMD_COLS)
        raws.append(raw)
        modes.append(ctl.fmu.getInt32([ctl.vr["mode"]])[0])
        ests.append(ctl.get(EST))
        if k == n:
            break
        plant.put(fmu.CMD_COLS, u)
        plant.fmu.doStep(k * T, T)
        ctl.fmu.doStep(k * T, T)
    pose = plant.get(("x_mm", "y_mm", "phi_deg"))
    plant.close()
    ctl.close()
    return np.array(raws), np.array(modes), np.array(ests), pose


@pytest.fixture(scope="module")
def cosim(fmus, sc):
    return cosimulate(fmus, int(round(sc.t_end_s * RATE)))


def test_the_edge_fmus_validate_and_connect(fmus):
    for kind, path in fmus.items():
        assert validate_fmu(str(path)) == [], kind
    plant = read_model_description(str(fmus["plant"]))
    ctl = read_model_description(str(fmus["controller-sensors"]))
    outs = [v.name for v in plant.modelVariables if v.causality == "output"]
    ins = [v.name for v in ctl.modelVariables if v.causality == "input"]
    assert [c for c in outs if c.startswith("raw_")] == list(RAW_COLUMNS) == ins
    units = {v.name: v.unit for v in plant.modelVariables}
    assert units["raw_side1_mm"] == "mm" and units["raw_steer1_rad"] == "rad"
    assert units["raw_side1_age_s"] == "s" and units["raw_wheel1_count"] is None
    loop = {v.name for v in read_model_description(str(fmus["closed-loop"])).modelVariables}
    assert {*RAW_COLUMNS, *EST, "x_mm", "mode", "status"} <= loop
    with zipfile.ZipFile(fmus["plant"]) as z:
        assert {"sources/sheetsteer_sensors.c", "sources/sheetsteer_sensors.h"} <= set(
            z.namelist())


def test_the_edge_fmu_sources_compile_warning_free(fmus, tmp_path):
    for kind in ("plant", "closed-loop"):
        fmu_slave.build_strict(fmus[kind], tmp_path / kind)


def test_cosimulation_is_the_compiled_loop_on_edges(cosim, reference):
    raws, modes, ests, pose = cosim
    assert np.array_equal(modes, reference.samples[:, 1] + 1)  # the mode at every sample
    x = reference.hybrid.x[-1]
    assert abs(pose[0] - x[S.X]) <= POSE_TOL_MM and abs(pose[1] - x[S.Y]) <= POSE_TOL_MM
    assert abs(math.radians(pose[2]) - x[S.PHI]) * 100.0 <= POSE_TOL_MM
    rec = reference.estimates["raw"]
    assert raws.shape == rec.shape
    other = [k for k in range(len(RAW_COLUMNS)) if k not in VIEWS]
    np.testing.assert_allclose(raws[:, other], rec[:, other], rtol=0.0, atol=1e-9,
                               equal_nan=True)
    # a view is what the sensor shows without an edge; the recorded one is after the
    # observer's update, which sets it to 0 where an edge was read (estimation.raw)
    for k in VIEWS:
        free = raws[:, k - 3] < 0.5  # no edge read
        assert np.array_equal(raws[free, k], rec[free, k])
        assert set(np.unique(raws[:, k])) <= {-1.0, 0.0, 1.0}
    est = reference.estimates["estimate"]
    np.testing.assert_allclose(ests[:, :2], est[:, :2], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(np.radians(ests[:, 2]), est[:, 2], rtol=0.0, atol=1e-11)


def test_cosimulation_registers_the_sheet_within_spec(cosim, sc):
    """The independent fact: the co-simulated rig ends at the target within the spec."""
    _, modes, ests, pose = cosim
    spec = sc.spec
    assert abs(pose[0] - sc.x_target_mm) <= spec.final_pos_tol_mm
    assert abs(pose[1] - sc.y_target_mm) <= spec.final_pos_tol_mm
    assert abs(pose[2] - sc.phi_target_deg) <= spec.final_phi_tol_deg
    assert modes[-1] in (4, 5)  # q4, the stop, or q5, the hold at rest
    assert abs(ests[-1, 0] - pose[0]) <= spec.final_pos_tol_mm  # the observer agrees


def _scans(t_prev: float, t: float, rate: float, first: bool) -> list[float]:
    """The scan times of a line sensor at ``rate`` in (t_prev, t] (at t = 0: t alone)."""
    hi = math.floor(t * rate + 1e-9)
    lo = hi if first else math.floor(t_prev * rate + 1e-9) + 1
    return [m / rate for m in range(lo, hi + 1)]


def test_edge_readings_are_the_hand_computed_crossings(fmus, sc):
    """At rest at (5 mm, 3 mm, 2 deg): each sensor reads the pixel centre of where the
    sheet's edge crosses its line, computed here from the rectangle (its lower side edge at
    v = -W/2, its lead edge at u = +L/2), and averages the scans its 5 kHz line took since
    the last 2 kHz sample (2 or 3), aged by their mean time."""
    x0, y0, phi = 5.0, 3.0, math.radians(2.0)
    se, w_half, l_half = sc.sensing, sc.sheet_width_mm / 2, sc.sheet_length_mm / 2
    pitch = 1e-3 * se.edge_pixel_um

    def side(xs):  # the lower side edge y = y0 + tan(phi) (xs - x0) - (W/2) / cos(phi)
        return y0 + math.tan(phi) * (xs - x0) - w_half / math.cos(phi)

    lead_y = se.lead_sensor_y_mm  # the lead edge x = x0 + (L/2) / cos(phi) - tan(phi) (ys - y0)
    want = {"side1": side(se.side_sensor_x1_mm), "side2": side(se.side_sensor_x2_mm),
            "lead": x0 + l_half / math.cos(phi) - math.tan(phi) * (lead_y - y0)}
    starts = {"side1": se.side_sensor_y_mm - se.side_fov_mm / 2,
              "side2": se.side_sensor_y_mm - se.side_fov_mm / 2,
              "lead": sc.x_target_mm + l_half + se.lead_sensor_offset_mm - se.lead_fov_mm / 2}
    p = Slave(fmus["plant"])
    p.start(x0_mm=x0, y0_mm=y0, phi0_deg=2.0)
    t_prev = 0.0
    for k in range(6):
        t = k * T
        scans = _scans(t_prev, t, se.edge_line_rate_hz, k == 0)
        for name, v in want.items():
            got = p.get([f"raw_{name}_{c}" for c in ("mm", "valid", "age_s", "scans")])
            pixel = starts[name] + pitch * (math.floor((v - starts[name]) / pitch) + 0.5)
            assert got[0] == pytest.approx(pixel, abs=1e-9), (k, name)
            assert abs(got[0] - v) <= pitch / 2 + 1e-12
            assert got[1] == 1.0 and got[3] == len(scans), (k, name, got)
            assert got[2] == pytest.approx(t - sum(scans) / len(scans), abs=1e-12)
        p.fmu.doStep(t, T)
        t_prev = t
    p.close()


def test_encoder_readings_are_the_hand_computed_counts_and_angles(fmus, sc):
    """From rest under a uniform wheel acceleration a: the count is floor(a t^2 / 2 / q)
    (q = 2 pi / counts per rev); the steering encoder under a slew rate w reads w t within
    half its quantum."""
    a, w = 40.0, math.radians(20.0)  # rad/s^2, rad/s: below the limits
    q = 2.0 * math.pi / sc.sensors.encoder_counts_per_rev
    q_steer = math.radians(1e-3 * sc.sensors.steer_resolution_mdeg)
    p = Slave(fmus["plant"])
    p.start(x0_mm=0.0, y0_mm=0.0, phi0_deg=0.0)
    p.put(fmu.CMD_COLS, [a, a, math.degrees(w), 0.0])
    counts = []
    for k in range(1, 201):
        p.fmu.doStep((k - 1) * T, T)
        t = k * T
        c1, c2, s1, s2 = p.get(("raw_wheel1_count", "raw_wheel2_count", "raw_steer1_rad",
                              "raw_steer2_rad"))
        theta = 0.5 * a * t * t
        # a count boundary within rounding of the angle may fall either way
        assert c1 == c2 and abs(c1 - math.floor(theta / q)) <= (
            1 if abs(theta / q - round(theta / q)) < 1e-6 else 0), (k, c1, theta / q)
        assert abs(s1 - w * t) <= q_steer / 2 + 1e-12 and s2 == 0.0, (k, s1)
        counts.append(c1)
    assert counts[-1] == math.floor(0.5 * a * 0.1 ** 2 / q) > 100  # a real count
    p.close()


def test_closed_loop_fmu_on_edges_is_simulate_sensing_edges(fmus, reference, sc):
    r = simulate_fmu(str(fmus["closed-loop"]), output_interval=T,
                     output=["x_mm", "y_mm", "phi_deg", "mode", *EST, "raw_lead_mm"])
    x = reference.hybrid.x[-1]
    assert r["time"][-1] == pytest.approx(sc.t_end_s)
    assert abs(r["x_mm"][-1] - x[S.X]) <= POSE_TOL_MM
    assert abs(r["y_mm"][-1] - x[S.Y]) <= POSE_TOL_MM
    assert abs(math.radians(r["phi_deg"][-1]) - x[S.PHI]) * 100.0 <= POSE_TOL_MM
    assert np.array_equal(r["mode"], reference.samples[:, 1] + 1)
    est = reference.estimates["estimate"]
    np.testing.assert_allclose(r["est_x_mm"], est[:, 0], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(r["est_y_mm"], est[:, 1], rtol=0.0, atol=1e-9)
    rec = reference.estimates["raw"][:, RAW_COLUMNS.index("raw_lead_mm")]
    np.testing.assert_allclose(r["raw_lead_mm"], rec, rtol=0.0, atol=1e-9, equal_nan=True)


def test_closed_loop_on_edges_from_another_start(tmp_path):
    """With the start values of one export (the observer acquires the sheet where it is):
    the run of ``simulate --sensing edges`` at that pose."""
    sc = paper_scenario(**EDGES, t_end_s=4.0)
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "cl.fmu")
    start = {"x0_mm": -8.0, "y0_mm": 4.0, "phi0_deg": -1.5}
    r = simulate_fmu(str(path), output_interval=T, start_values=start,
                     output=["x_mm", "y_mm", "phi_deg", "mode"])
    res = simulate(paper_scenario(**EDGES, t_end_s=4.0, **start))
    x = res.hybrid.x[-1]
    assert abs(r["x_mm"][-1] - x[S.X]) <= POSE_TOL_MM
    assert abs(r["y_mm"][-1] - x[S.Y]) <= POSE_TOL_MM
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)


def test_the_rate_is_fixed_at_export_under_edges(fmus):
    """The edge sensors' scans and the observer's period are the export's: another
    control_rate_hz is refused by name (fmi3Error), and fmi3Reset makes the FMU usable."""
    for kind in ("plant", "closed-loop"):
        log: list[str] = []
        s = Slave(fmus[kind], log)
        s.fmu.enterInitializationMode(startTime=0.0)
        s.fmu.setFloat64([s.vr["control_rate_hz"]], [4000.0])
        with pytest.raises(FMICallException):
            s.fmu.exitInitializationMode()
        assert any("control_rate_hz" in m and "sensing = edges" in m for m in log), log
        s.fmu.reset()
        s.start()
        s.fmu.doStep(0.0, T)
        assert np.all(np.isfinite(s.get(("x_mm", "raw_lead_mm"))))
        s.close()


def test_export_fmu_takes_sensing_edges_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "p.fmu"
    assert main(["export", "fmu", "--kind", "plant", "--sensing", "edges", "--out",
                 str(out)]) == 0
    names = {v.name for v in read_model_description(str(out)).modelVariables}
    assert set(RAW_COLUMNS) <= names
    assert main(["export", "fmu", "--kind", "plant", "--out", str(tmp_path / "i.fmu")]) == 0
    names = {v.name for v in read_model_description(str(tmp_path / "i.fmu")).modelVariables}
    assert not {n for n in names if n.startswith("raw_")}  # ideal sensing: none
    assert main(["export", "fmu", "--kind", "closed-loop", "--observer", "luenberger",
                 "--out", str(tmp_path / "c.fmu")]) == 2
    assert "--sensing edges" in capsys.readouterr().err and not (tmp_path / "c.fmu").exists()


def _pixel_moments(v: float, lo: float, pitch: float, sigma: float) -> tuple[float, float]:
    """Mean and variance of one scan, the pixel centre of v + sigma Z (Z standard normal)
    on pixels of ``pitch`` from ``lo``: summed over the pixels by the normal law."""
    def cdf(z):
        return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))

    j0 = math.floor((v - lo) / pitch)
    m1 = m2 = 0.0
    for j in range(j0 - 12, j0 + 13):
        prob = cdf((lo + pitch * (j + 1) - v) / sigma) - cdf((lo + pitch * j - v) / sigma)
        c = lo + pitch * (j + 0.5)
        m1 += prob * c
        m2 += prob * c * c
    return m1, m2 - m1 * m1


def test_noisy_edge_readings_have_the_scan_noise_law(tmp_path):
    """With ``sensor_noise``, at rest, 4000 readings of each edge sensor: their mean and
    standard deviation are the law of the mean of n pixel-quantized scans of the crossing
    plus N(0, edge_noise^2), computed here pixel by pixel (n = 2 or 3 in turn, so the
    variance is the scan's times E[1/n] = 5/12); consecutive readings are uncorrelated.
    Bounds: 4 standard errors of 4000 samples (the mean: 4 s / sqrt(n); the standard
    deviation: 4 s / sqrt(2 n), 4.5 %)."""
    sc = paper_scenario(**EDGES, sensor_noise=True)
    path = fmu.write_fmu(Problem.from_scenario(sc), "plant", tmp_path / "noisy.fmu")
    x0, y0, phi = 5.0, 3.0, math.radians(2.0)
    se = sc.sensing
    pitch, sigma = 1e-3 * se.edge_pixel_um, 1e-3 * se.edge_noise_um
    lo_side = se.side_sensor_y_mm - se.side_fov_mm / 2
    p = Slave(path)
    p.start(x0_mm=x0, y0_mm=y0, phi0_deg=2.0)
    n = 4000
    names = ("raw_side1_mm", "raw_side2_mm", "raw_side1_scans")
    rows = []
    for k in range(n + 1):
        rows.append(p.get(names))
        p.fmu.doStep(k * T, T)
    p.close()
    rows = np.array(rows[1:])  # k = 0 reads one scan
    assert np.mean(1.0 / rows[:, 2]) == pytest.approx(5.0 / 12.0, abs=1e-12)
    for col, xs in ((0, se.side_sensor_x1_mm), (1, se.side_sensor_x2_mm)):
        v = y0 + math.tan(phi) * (xs - x0) - (sc.sheet_width_mm / 2) / math.cos(phi)
        mean, var = _pixel_moments(v, lo_side, pitch, sigma)
        sd = math.sqrt(var * 5.0 / 12.0)
        got = rows[:, col]
        assert abs(got.mean() - mean) <= 4 * sd / math.sqrt(n), (col, got.mean(), mean)
        assert abs(got.std() / sd - 1.0) <= 4 / math.sqrt(2 * n), (col, got.std(), sd)
        lag = np.corrcoef(got[1:], got[:-1])[0, 1]
        assert abs(lag) <= 4 / math.sqrt(n), lag


#: sensing variants: the observer, the speed interface, the coarse encoders, the faults
VARIANTS = {
    "luenberger": dict(observer="luenberger"),
    "window": dict(encoder_speed="window"),
    "edge_timing": dict(encoder_speed="edge_timing"),
    "counts_4096": dict(encoder_counts_per_rev=4096),
    "stuck side1": dict(edge_fault_sensor=1, edge_fault="stuck", edge_fault_at_s=0.5,
                        edge_fault_for_s=0.5),
    "blackout": dict(sheet_sensor_blackout_at_s=0.5, sheet_sensor_blackout_for_s=0.05),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_closed_loop_on_edges_variants_are_simulate(variant, tmp_path):
    """Each variant's translated sensors and observer in the closed-loop FMU: the mode at
    every sample, the estimate to 1e-9 mm and the final pose to 1e-6 mm of ``simulate``
    (3 s runs)."""
    sc = paper_scenario(**EDGES, t_end_s=3.0, **VARIANTS[variant])
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "v.fmu")
    r = simulate_fmu(str(path), output_interval=T, output=["x_mm", "y_mm", "phi_deg", "mode",
                                                           "est_x_mm"])
    res = simulate(sc)
    x = res.hybrid.x[-1]
    assert abs(r["x_mm"][-1] - x[S.X]) <= POSE_TOL_MM
    assert abs(r["y_mm"][-1] - x[S.Y]) <= POSE_TOL_MM
    assert abs(math.radians(r["phi_deg"][-1]) - x[S.PHI]) * 100.0 <= POSE_TOL_MM
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)
    np.testing.assert_allclose(r["est_x_mm"], res.estimates["estimate"][:, 0], rtol=0.0,
                               atol=1e-9)


def test_closed_loop_on_noisy_edges_registers_within_spec(tmp_path):
    """With the scan noise, the steering noise and the state noise drawn by the FMU's own
    generator (seeds 0, 1, 2): the sheet ends within the spec, in the at-rest modes."""
    sc = paper_scenario(**EDGES, sensor_noise=True)
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "noisy.fmu")
    finals = []
    for seed in range(3):
        r = simulate_fmu(str(path), output_interval=T, start_values={"sensor_seed": seed},
                         output=["x_mm", "y_mm", "phi_deg", "mode", "raw_side1_mm"])
        assert abs(r["x_mm"][-1] - sc.x_target_mm) <= sc.spec.final_pos_tol_mm, seed
        assert abs(r["y_mm"][-1] - sc.y_target_mm) <= sc.spec.final_pos_tol_mm, seed
        assert abs(r["phi_deg"][-1] - sc.phi_target_deg) <= sc.spec.final_phi_tol_deg, seed
        assert r["mode"][-1] in (4, 5), seed
        finals.append(tuple(r["raw_side1_mm"][-100:]))
    assert len(set(finals)) > 1  # the seeds draw other noise


def test_closed_loop_on_edges_on_the_fly_is_simulate(tmp_path):
    from sheetsteer.scenario import on_the_fly_scenario

    sc = on_the_fly_scenario(500.0, y0_mm=3.0, phi0_deg=1.0, **EDGES)
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "otf.fmu")
    r = simulate_fmu(str(path), output_interval=T, output=["x_mm", "y_mm", "phi_deg", "mode"])
    res = simulate(sc)
    x = res.hybrid.x[-1]
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)
    assert abs(r["x_mm"][-1] - x[S.X]) <= POSE_TOL_MM
    assert abs(r["y_mm"][-1] - x[S.Y]) <= POSE_TOL_MM
