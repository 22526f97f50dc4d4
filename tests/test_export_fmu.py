"""FMUs of the controller, the plant and the closed loop (issue 10, item 4); FMPy the client.

Plumbing (the FMUs against ``sheetsteer simulate --rate``, against each other
and against the recorded samples of the compiled loop) is paired with facts
the plant FMU must meet on its own: uniform wheel acceleration from rest
(x = r a t^2 / 2), the acceleration, wheel-speed and steering-rate limits and
the steering stop, and the sensor's quantum.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from sheetsteer import paper_scenario  # noqa: E402
from sheetsteer.cli import main  # noqa: E402
from sheetsteer.export import c as export_c  # noqa: E402
from sheetsteer.export import fmu  # noqa: E402
from sheetsteer.model.state import S  # noqa: E402
from sheetsteer.nips.board import board_defaults  # noqa: E402
from sheetsteer.nips.compiled import MODES  # noqa: E402
from sheetsteer.problem import Problem  # noqa: E402
from sheetsteer.simulate import simulate  # noqa: E402

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")

RATE = 2000.0
T = 1.0 / RATE
STATE = ("x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s", "theta2_dot_rad_s", "phi1_deg",
         "phi2_deg")


def _scenario(**kw):
    return paper_scenario(control_rate_hz=RATE, **kw)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The three FMUs of the paper scenario at 2 kHz, built once."""
    d = tmp_path_factory.mktemp("fmus")
    pb = Problem.from_scenario(_scenario())
    return {k: fmu.write_fmu(pb, k, d / f"{k}.fmu") for k in fmu.KINDS}


@pytest.fixture(scope="module")
def reference():
    """`sheetsteer simulate --rate` of the paper scenario (the compiled sampled loop)."""
    return simulate(_scenario())


class Slave:
    """One FMU instance through FMPy's FMI 3.0 API, variables by name."""

    def __init__(self, path: Path, name: str, log: list | None = None) -> None:
        self.md = read_model_description(str(path))
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir, instanceName=name,
                             modelIdentifier=self.md.coSimulation.modelIdentifier)
        cb = None
        if log is not None:
            def cb(env, status, category, message):
                log.append(message.decode())
        self.fmu.instantiate(logMessage=cb)

    def f(self, *names):
        return self.fmu.getFloat64([self.vr[n] for n in names])

    def i(self, *names):
        return self.fmu.getInt32([self.vr[n] for n in names])

    def set(self, **values):
        for k, v in values.items():
            if isinstance(v, int):
                self.fmu.setInt32([self.vr[k]], [v])
            else:
                self.fmu.setFloat64([self.vr[k]], [float(v)])

    def start(self, **params):
        self.fmu.enterInitializationMode(startTime=0.0)
        self.set(**params)
        self.fmu.exitInitializationMode()

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def _mode_sequence(modes) -> list[int]:
    seq = [int(modes[0])]
    for m in modes[1:]:
        if int(m) != seq[-1]:
            seq.append(int(m))
    return seq


def test_validate_fmu_reports_nothing(fmus):
    for kind, path in fmus.items():
        assert validate_fmu(str(path)) == [], kind
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
        mid = fmu.model_identifier(kind)
        assert f"binaries/{fmu.platform_tuple()}/{mid}.so" in names
        assert {"sources/fmu.c", "sources/sheetsteer_controller.c",
                "sources/buildDescription.xml"} <= names
        assert not any(n.endswith("fmi3Functions.h") for n in names)


def build_strict(path: Path, d: Path) -> None:
    """The FMU's sources/ built in ``d`` with the strict flags of the C export, against
    FMPy's FMI headers: no error, no warning."""
    with zipfile.ZipFile(path) as z:
        z.extractall(d)
    srcs = sorted(str(p) for p in (d / "sources").glob("*.c"))
    proc = subprocess.run([CC, *fmu.BUILD_FLAGS, "-Wextra", "-Werror", "-pedantic",
                           f"-I{fmu.headers_dir()}", *srcs, "-lm", "-o", str(d / "x.so")],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


def test_fmu_sources_compile_warning_free(fmus, tmp_path):
    """sources/ builds with the strict flags of the C export, against FMPy's FMI headers."""
    for kind, path in fmus.items():
        build_strict(path, tmp_path / kind)


def test_every_controller_parameter_is_an_fmu_parameter(fmus):
    sc = _scenario()
    pb = Problem.from_scenario(sc)
    packed, rp = pb.params, sc.reference.packed()
    for kind in ("controller", "closed-loop"):
        md = read_model_description(str(fmus[kind]))
        by_name = {v.name: v for v in md.modelVariables}
        for f in export_c.PARAMETERS:
            v = by_name[f.name]
            assert v.causality == "parameter" and v.description == f.text
            assert v.unit == (None if f.unit == "1" else f.unit.replace("^", ""))
            want = (packed[int(f.index)] if f.index is not None
                    else rp[f.rp] if f.rp is not None else board_defaults(sc)[f.bp])
            assert float(v.start) == float(want)
        # no export-time reference: each sheet builds its own
        assert not {n for n in by_name if n.startswith("ref_") and n != "ref_kind"}
        assert "t_lateral_done_s" not in by_name
        assert int(by_name["max_jumps"].start) == sc.solver.max_jumps
        ex = md.defaultExperiment
        assert float(ex.stopTime) == sc.t_end_s and float(ex.stepSize) == T
    md = read_model_description(str(fmus["closed-loop"]))
    names = {v.name for v in md.modelVariables}
    assert {"x0_mm", "y0_mm", "phi0_deg", *STATE, "mode"} <= names


def test_closed_loop_matches_simulate_rate(fmus, reference):
    r = simulate_fmu(str(fmus["closed-loop"]), output_interval=T, output=[*STATE, "mode"])
    x = reference.hybrid.x[-1]
    assert r["time"][-1] == pytest.approx(10.0)
    for col, k, f in (("x_mm", S.X, 1.0), ("y_mm", S.Y, 1.0), ("phi_deg", S.PHI, math.degrees(1))):
        assert abs(r[col][-1] - f * x[k]) <= 1e-6, col  # mm, deg
    assert abs(math.radians(r["phi_deg"][-1]) * 100.0 - x[S.PHI] * 100.0) <= 1e-6  # at 100 mm
    ref_seq = [MODES.index(reference.hybrid.mode[0]) + 1] + [
        MODES.index(j.target) + 1 for j in reference.hybrid.jumps]
    assert _mode_sequence(r["mode"]) == ref_seq
    assert np.array_equal(r["mode"], reference.samples[:, 1] + 1)  # at every sample
    assert ref_seq[-1] == 4 and len(ref_seq) > 4  # the paper run: q3 q1 q2 ... q4
    # the same at a communication step the sample clock does not divide: the loop keeps its
    # own clock, the importer only reads it more rarely
    r2 = simulate_fmu(str(fmus["closed-loop"]), output_interval=0.0173, output=["x_mm", "y_mm"])
    assert abs(r2["x_mm"][-1] - x[S.X]) <= 1e-6 and abs(r2["y_mm"][-1] - x[S.Y]) <= 1e-6
    # the maneuver starts at the importer's start time
    r3 = simulate_fmu(str(fmus["closed-loop"]), start_time=5.0, stop_time=15.0,
                      output_interval=T, output=["x_mm", "y_mm", "mode"])
    assert abs(r3["x_mm"][-1] - x[S.X]) <= 1e-6 and abs(r3["y_mm"][-1] - x[S.Y]) <= 1e-6
    assert np.array_equal(r3["mode"], r["mode"])


def test_closed_loop_on_the_fly_matches_simulate_rate(tmp_path):
    """On the fly (a 500 mm/s sheet, its lateral reference never done: t_lateral_done = inf
    from the sheet's start): the same final pose and mode sequence as `simulate --rate`."""
    from sheetsteer.scenario import on_the_fly_scenario

    sc = on_the_fly_scenario(500.0, y0_mm=3.0, phi0_deg=1.0, control_rate_hz=RATE)
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "otf.fmu")
    assert validate_fmu(str(path)) == []
    res = simulate(sc)
    r = simulate_fmu(str(path), output_interval=T, output=["x_mm", "y_mm", "phi_deg", "mode"])
    x = res.hybrid.x[-1]
    assert r["time"][-1] == pytest.approx(sc.t_end_s)
    assert abs(r["x_mm"][-1] - x[S.X]) <= 1e-6 and abs(r["y_mm"][-1] - x[S.Y]) <= 1e-6
    assert abs(math.radians(r["phi_deg"][-1]) - x[S.PHI]) * 100.0 <= 1e-6
    # the mode at every sample (the FMU's mode at t = 0 is the one the first sample chose)
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)
    assert _mode_sequence(r["mode"])[-1] == MODES.index(res.hybrid.mode[-1]) + 1


@pytest.mark.slow
def test_closed_loop_optimal_reference_matches_simulate_rate(tmp_path):
    """The tracked time-optimal plan (its table in the FMU's C): the same final pose and the
    same mode at every sample as `simulate --rate --reference optimal`."""
    pytest.importorskip("casadi")
    sc = _scenario(reference="optimal")
    path = fmu.write_fmu(Problem.from_scenario(sc), "closed-loop", tmp_path / "opt.fmu")
    res = simulate(sc)
    r = simulate_fmu(str(path), output_interval=T, output=["x_mm", "y_mm", "phi_deg", "mode"])
    x = res.hybrid.x[-1]
    assert abs(r["x_mm"][-1] - x[S.X]) <= 1e-6 and abs(r["y_mm"][-1] - x[S.Y]) <= 1e-6
    assert abs(math.radians(r["phi_deg"][-1]) - x[S.PHI]) * 100.0 <= 1e-6
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)


def test_controller_fmu_issues_the_recorded_commands(fmus, reference):
    """Driven by the compiled loop's recorded measurements, the controller FMU issues its
    commands (1e-9 relative or 1e-12 absolute) and modes; inputs set twice at one point
    redo that point's sample."""
    s = reference.samples
    ctl = Slave(fmus["controller"], "ctl")
    ctl.start()
    meas = fmu.MEAS_COLS
    scale = np.array([fmu._SCALE[c] for c in meas])
    cscale = np.array([fmu._SCALE[c] for c in fmu.CMD_COLS])
    t = 0.0
    for k, row in enumerate(s):
        assert row[0] == pytest.approx(t, abs=1e-12)
        if k % 997 == 0:  # a wrong measurement first, then the right one at the same point
            ctl.set(**{c: 1.0 for c in meas})
            ctl.f(*fmu.CMD_COLS)
        ctl.set(**dict(zip(meas, row[2:9] * scale, strict=True)))
        u = np.array(ctl.f(*fmu.CMD_COLS)) / cscale
        assert ctl.i("mode")[0] == int(row[1]) + 1, k
        err = np.abs(u - row[9:13])
        assert np.all((err <= 1e-9 * np.abs(row[9:13])) | (err <= 1e-12)), (k, u, row[9:13])
        if k < len(s) - 1:
            ctl.fmu.doStep(t, T)
            t = (k + 1) * T
    ctl.close()


def _connected(fmus, n: int, **start):
    """The controller and plant FMUs connected in FMPy: the loop of the closed-loop FMU."""
    ctl, plant = Slave(fmus["controller"], "ctl"), Slave(fmus["plant"], "plant")
    ctl.start()
    plant.start(**start)
    rows, modes = [], []
    for k in range(n + 1):
        y = plant.f(*fmu.MEAS_COLS)
        ctl.set(**dict(zip(fmu.MEAS_COLS, y, strict=True)))
        u = ctl.f(*fmu.CMD_COLS)
        modes.append(ctl.i("mode")[0])
        rows.append(plant.f(*STATE))
        if k == n:
            break
        plant.set(**dict(zip(fmu.CMD_COLS, u, strict=True)))
        plant.fmu.doStep(k * T, T)
        ctl.fmu.doStep(k * T, T)
    ctl.close()
    plant.close()
    return np.array(rows), modes


def test_controller_and_plant_connected_match_the_closed_loop(fmus):
    n = 20000
    rows, modes = _connected(fmus, n)
    r = simulate_fmu(str(fmus["closed-loop"]), output_interval=T, output=[*STATE, "mode"])
    assert len(r) == n + 1
    cl = np.column_stack([r[c] for c in STATE])
    assert np.abs(rows - cl).max() <= 1e-9
    assert list(r["mode"]) == modes


def test_two_instances_side_by_side(fmus):
    """Two closed-loop instances from other starts, stepped in turn in one process, each
    give their solo run exactly."""
    starts = ({}, {"x0_mm": -5.0, "y0_mm": 4.0, "phi0_deg": -2.0})
    n = 4000
    solo = [simulate_fmu(str(fmus["closed-loop"]), stop_time=n * T, output_interval=T,
                         start_values=s, output=["x_mm", "y_mm", "mode"]) for s in starts]
    a, b = (Slave(fmus["closed-loop"], f"i{k}") for k in range(2))
    a.start(**starts[0])
    b.start(**starts[1])
    got = ([], [])
    for k in range(n + 1):
        for inst, out in ((a, got[0]), (b, got[1])):
            out.append((*inst.f("x_mm", "y_mm"), inst.i("mode")[0]))
        if k < n:
            a.fmu.doStep(k * T, T)
            b.fmu.doStep(k * T, T)
    for s, g in zip(solo, got, strict=True):
        g = np.array(g)
        assert np.array_equal(g[:, 0], s["x_mm"]) and np.array_equal(g[:, 1], s["y_mm"])
        assert np.array_equal(g[:, 2], s["mode"])
    ya, yb = (np.array([row[1] for row in g]) for g in got)
    assert np.abs(ya - yb).max() > 1.0  # they did run different maneuvers (mm)
    a.close()
    b.close()


def test_plant_fmu_hand_calculations(fmus):
    """Straight run from rest: x = r a t^2 / 2 below the limits; the acceleration and speed
    limits, the slew-rate limit and the stop; the position quantum of the sensor."""
    sc = _scenario()
    r_mm, act = sc.mechanism.r_mm, sc.actuators
    p = Slave(fmus["plant"], "plant")
    p.start(x0_mm=0.0, y0_mm=0.0, phi0_deg=0.0)
    a = 100.0  # rad/s^2, below the 4000 limit
    p.set(cmd_theta1_ddot_rad_s2=a, cmd_theta2_ddot_rad_s2=a)
    for k in range(200):  # 0.1 s
        p.fmu.doStep(k * T, T)
    x, y, phi, w1, w2 = p.f("x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s", "theta2_dot_rad_s")
    assert x == pytest.approx(0.5 * r_mm * a * 0.1 ** 2, rel=1e-12)
    assert w1 == pytest.approx(a * 0.1, rel=1e-12) and w2 == pytest.approx(a * 0.1, rel=1e-12)
    assert abs(y) < 1e-12 and abs(phi) < 1e-12
    q = sc.sensors.pos_resolution_um * 1e-3
    (mx,) = p.f("meas_x_mm")
    assert abs(mx - x) <= 0.5 * q + 1e-12 and abs(mx / q - round(mx / q)) < 1e-6
    # beyond the limits: the acceleration limit, then the wheel-speed limit; the steering
    # slews at its rate limit, then rests on its stop
    p.set(cmd_theta1_ddot_rad_s2=1e5, cmd_theta2_ddot_rad_s2=1e5, cmd_phi1_dot_deg_s=5000.0)
    p.fmu.doStep(0.1, 0.001)
    w1, s1 = p.f("theta1_dot_rad_s", "phi1_deg")
    assert w1 == pytest.approx(10.0 + act.wheel_accel_limit_rad_s2 * 0.001, rel=1e-12)
    assert s1 == pytest.approx(act.steer_rate_limit_deg_s * 0.001, rel=1e-12)
    p.fmu.doStep(0.101, 0.1)
    w1, w2, s1, s2 = p.f("theta1_dot_rad_s", "theta2_dot_rad_s", "phi1_deg", "phi2_deg")
    assert w1 == pytest.approx(act.wheel_speed_limit_rad_s, rel=1e-12)
    assert s1 == pytest.approx(act.steer_limit_deg, rel=1e-12) and s2 == 0.0
    p.close()


def test_plant_fmu_sensor_noise(fmus):
    """sensor_noise = 1 adds zero-mean Gaussian noise of the configured sigmas (quantization
    off): the sample mean and standard deviation over 4000 samples, to 5 standard errors;
    a seed repeats its draws, another seed gives others."""
    sens = _scenario().sensors
    n = 4000

    def run(seed):
        p = Slave(fmus["plant"], f"noise{seed}")
        p.start(sensor_noise=1, sensor_seed=seed, pos_quantum_mm=0.0, steer_quantum_rad=0.0,
                wheel_speed_quantum_rad_s=0.0)
        rows = []
        for k in range(n):
            rows.append(np.array(p.f("meas_x_mm", "x_mm", "meas_phi1_deg", "phi1_deg",
                                     "meas_theta1_dot_rad_s", "theta1_dot_rad_s")))
            p.fmu.doStep(k * T, T)
        p.close()
        rows = np.array(rows)
        return rows[:, 0::2] - rows[:, 1::2]  # noise on x [mm], phi1 [deg], wheel 1 [rad/s]

    e = run(7)
    for col, sigma in ((0, 1e-3 * sens.sigma_pos_um), (1, 1e-3 * sens.sigma_steer_mdeg),
                       (2, sens.sigma_wheel_rad_s)):
        assert abs(e[:, col].mean()) <= 5 * sigma / math.sqrt(n), col
        assert abs(e[:, col].std() / sigma - 1) <= 5 / math.sqrt(2 * n), col
    assert abs(np.corrcoef(e[:, 0], e[:, 2])[0, 1]) < 5 / math.sqrt(n)  # independent draws
    assert np.array_equal(run(7), e) and not np.array_equal(run(8)[:, 0], e[:, 0])


def test_bad_parameter_is_refused_with_a_message(fmus):
    log: list[str] = []
    inst = Slave(fmus["closed-loop"], "bad", log)
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.set(r_mm=-1.0)
    with pytest.raises(FMICallException):
        inst.fmu.exitInitializationMode()
    assert any("invalid" in m for m in log), log
    inst.fmu.freeInstance()
    log.clear()
    inst = Slave(fmus["plant"], "bad2", log)
    inst.fmu.enterInitializationMode(startTime=0.0)
    inst.set(steer_limit_rad=float("nan"))
    with pytest.raises(FMICallException):
        inst.fmu.exitInitializationMode()
    assert any("steer_limit_rad" in m for m in log), log
    inst.fmu.freeInstance()


def test_cli_export_fmu_and_its_errors(tmp_path, capsys):
    out = tmp_path / "loop.fmu"
    assert main(["export", "fmu", "--kind", "closed-loop", "--out", str(out), "--x0", "-5",
                 "--quiet"]) == 0
    md = read_model_description(str(out))
    assert float(next(v for v in md.modelVariables if v.name == "x0_mm").start) == -5.0
    before = out.read_bytes()
    for argv, text in (
        (["--kind", "plant", "--out", str(tmp_path / "x.zip")], "must name a .fmu"),
        (["--kind", "plant", "--out", str(tmp_path / "no" / "x.fmu")], "does not exist"),
        (["--kind", "plant", "--out", str(out), "--rate", "-5"], "--rate must be > 0"),
        (["--kind", "plant", "--out", str(out), "--rate", "50"], "control_rate_hz"),
        # the 1e6 control periods of one run over t_end_s = 10 s: 1e5 Hz, not trajectory rows
        (["--kind", "plant", "--out", str(out), "--rate", "1e300"],
         "--rate (control_rate_hz) must be in 200 .. 100000 Hz for t_end_s = 10 s, got 1e+300"),
        (["--kind", "plant", "--out", str(out), "--rate", "3e5", "--t-end", "4"],
         "must be in 200 .. 250000 Hz for t_end_s = 4 s, got 300000"),
        (["--kind", "nope", "--out", str(out)], "invalid choice"),
    ):
        with pytest.raises(SystemExit) if "nope" in argv else _nullcontext():
            code = main(["export", "fmu", *argv])
            assert code == 2, argv
        err = capsys.readouterr().err
        assert text in err and len(err.strip().splitlines()) == 1, err
    cfg = tmp_path / "c.toml"
    for line, text in (('plant = "compliant"', "rigid plant"), ("r_mm = -1.0", "r_mm"),
                       ("control_rate_hz = 1e9", "control_rate_hz) must be in 200 .. 100000")):
        cfg.write_text(line + "\n")
        assert main(["export", "fmu", "--kind", "closed-loop", "--out", str(out),
                     "--config", str(cfg)]) == 2
        err = capsys.readouterr().err
        assert text in err and len(err.strip().splitlines()) == 1, err
    assert out.read_bytes() == before  # nothing half-written over the earlier FMU
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "loop.fmu"]


def test_cli_controller_sensors_needs_sensing_edges(tmp_path, capsys):
    """Without --sensing edges the kind on raw readings was built silently with the ideal
    scenario's automaton (no q5 hold) and observer, not those of the edges run it reads."""
    out = tmp_path / "ctl-raw.fmu"
    assert main(["export", "fmu", "--kind", "controller-sensors", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "controller-sensors" in err and "--sensing edges" in err, err
    assert len(err.strip().splitlines()) == 1 and not list(tmp_path.iterdir())


def test_a_sensor_seed_beyond_int32_is_refused_not_wrapped(tmp_path, capsys):
    """sensor_seed is an FMI Int32: 2**31 - 1 is carried whole, 2**31 is refused in one line
    (it used to wrap to 0, the default seed's noise)."""
    top = 2**31 - 1
    pb = Problem.from_scenario(_scenario(sensor_seed=top))
    (seed,) = [v for v in fmu.variables("plant", pb) if v.name == "sensor_seed"]
    assert seed.start == top
    fmu.check_scenario(_scenario(sensor_seed=top), "closed-loop")
    for kind in ("plant", "closed-loop"):
        with pytest.raises(fmu.FmuError, match=rf"sensor_seed must be in 0 \.\. {top}"):
            fmu.check_scenario(_scenario(sensor_seed=top + 1), kind)
    fmu.check_scenario(_scenario(sensor_seed=top + 1), "controller")  # holds no sensor
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[sensors]\nsensor_seed = {2**40}\n")
    out = tmp_path / "p.fmu"
    assert main(["export", "fmu", "--kind", "plant", "--out", str(out), "--config",
                 str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "sensor_seed" in err and str(top) in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.slow
def test_fmu_runs_in_a_fresh_venv_without_sheetsteer(fmus, tmp_path):
    """A virtual environment with FMPy and no sheetsteer runs the closed-loop FMU (pip
    installs FMPy from the cache or the registry)."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    subprocess.run([str(py), "-m", "pip", "install", "-q", "fmpy>=0.3.32"], check=True,
                   env=env, cwd=tmp_path)
    script = tmp_path / "run.py"
    script.write_text(
        "import importlib.util, json, sys\n"
        "assert importlib.util.find_spec('sheetsteer') is None\n"
        "from fmpy import simulate_fmu\n"
        f"r = simulate_fmu(sys.argv[1], output_interval={T!r}, output=['x_mm', 'y_mm', 'mode'])\n"
        "print(json.dumps([float(r['x_mm'][-1]), float(r['y_mm'][-1]), int(r['mode'][-1])]))\n")
    proc = subprocess.run([str(py), str(script), str(fmus["closed-loop"])], env=env,
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    x, y, mode = json.loads(proc.stdout.strip().splitlines()[-1])
    here = simulate_fmu(str(fmus["closed-loop"]), output_interval=T, output=["x_mm", "y_mm"])
    assert x == here["x_mm"][-1] and y == here["y_mm"][-1] and mode == 4
