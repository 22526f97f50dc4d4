"""The controller as C99 (issue 10, items 1-3): it compiles cleanly, and it agrees.

Agreement is plumbing (the C controller against the Python/compiled one on
recorded samples); it is paired with facts the C must meet on its own: the
model functions against hand calculations, the automaton's dwell, hysteresis
and priority on a designed measurement sequence, a sheet at rest on the
target handed to q4 with a zero command, and the status codes.
"""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario
from sheetsteer.cli import main
from sheetsteer.engines.python_loop import n_samples
from sheetsteer.export import c as export_c
from sheetsteer.export.ctranslate import D, TranslationError, Translator
from sheetsteer.nips.automaton import N_PACKED
from sheetsteer.problem import Problem
from sheetsteer.result import SAMPLE_COLUMNS
from sheetsteer.simulate import simulate

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


def _export(pb: Problem, folder: Path) -> Path:
    export_c.write_c(pb, folder)
    return folder


def _build(folder: Path, main_c: str | None = None, name: str = "replay") -> Path:
    """Compile the export (with ``main_c`` instead of replay.c when given), strict flags."""
    srcs = sorted(str(p) for p in folder.glob("*.c"))
    if main_c is not None:
        (folder / "harness_main.c").write_text(main_c)
        srcs = [s for s in srcs if not s.endswith("replay.c")] + [str(folder / "harness_main.c")]
    exe = folder / name
    proc = subprocess.run([CC, *STRICT, *srcs, "-lm", "-o", str(exe)], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr  # warning-free
    return exe


def _replay(res, folder: Path) -> tuple[list[list[str]], list[list[str]]]:
    """The C replay of a run's samples.csv: the sheet begins from its first recorded
    measurement, as the simulation's did."""
    (folder / "samples.csv").write_text(res.samples_csv())
    exe = _build(folder)
    out = subprocess.run([str(exe), str(folder / "samples.csv")],
                         capture_output=True, text=True, check=True).stdout
    rec = list(csv.reader((folder / "samples.csv").read_text().splitlines()))
    rep = list(csv.reader(out.splitlines()))
    return rec, rep


def _assert_agree(rec, rep) -> None:
    n = len(SAMPLE_COLUMNS)  # sensing "edges" adds the estimate columns after these
    assert rep[0] == rec[0] and rec[0][:n] == list(SAMPLE_COLUMNS)
    assert len(rep) == len(rec)
    rec_modes = [r[1] for r in rec[1:]]
    rep_modes = [r[1] for r in rep[1:]]
    pairs = enumerate(zip(rec_modes, rep_modes, strict=True))
    first_bad = next((k for k, (a, b) in pairs if a != b), None)
    assert first_bad is None, f"mode differs at sample {first_bad}: {rec[first_bad + 1][:2]}"
    head = rec[0]
    # the C observer's estimate where the raw readings were replayed (sensing "edges")
    est = [head.index(c) for c in ("est_x_mm", "est_y_mm", "est_phi_deg") if c in head]
    for a, b in zip(rec[1:], rep[1:], strict=True):
        assert a[:9] == b[:9]  # t, measurements copied
        assert all(a[i] == b[i] for i in range(n, len(a)) if i not in est)
        assert all(abs(float(a[i]) - float(b[i])) <= 1e-9 for i in est)
    ca = np.array([[float(v) for v in r[9:n]] for r in rec[1:]])
    cb = np.array([[float(v) for v in r[9:n]] for r in rep[1:]])
    err = np.abs(ca - cb)
    ok = (err <= 1e-9 * np.abs(ca)) | (err <= 1e-12)  # the tolerance
    assert ok.all(), f"{(~ok).sum()} commands differ, first at sample {np.argwhere(~ok)[0]}"


# --- agreement on recorded runs ---------------------------------------------------------------
_RNG = np.random.default_rng(20261213)
_BOX = dict(x0_mm=float(_RNG.uniform(-20, 20)), y0_mm=float(_RNG.uniform(-10, 10)),
            phi0_deg=float(_RNG.uniform(-5, 5)))
CASES = {
    "paper-rigid-noise": dict(sensor_noise=True),
    "paper-compliant-noise": dict(sensor_noise=True, plant="compliant"),
    "paper-faults": dict(sensor_noise=True, delay_samples=2, freeze_at_s=0.8,
                         freeze_for_s=0.05, wheel_lag_s=0.002, steer_lag_s=0.003),
    "box-compliant-noise": dict(_BOX, sensor_noise=True, plant="compliant", sensor_seed=7),
    "optimal-noise": dict(sensor_noise=True, reference="optimal", t_end_s=0.5),
    "optimal-compliant-faults": dict(sensor_noise=True, reference="optimal", t_end_s=0.5,
                                     plant="compliant", delay_samples=1, freeze_at_s=0.05,
                                     freeze_for_s=0.004),
    "on-the-fly-noise": dict(fly=500.0, timing_error_mm=0.3, y0_mm=2.0, phi0_deg=1.0,
                             sensor_noise=True),
    # the controller on the observer's estimates: samples.csv carries them after the
    # command columns, and replay copies them through
    "paper-edges-blackout": dict(sensor_noise=True, sensing="edges", t_end_s=2.0,
                                 sheet_sensor_blackout_at_s=0.3,
                                 sheet_sensor_blackout_for_s=0.05),
}


@needs_cc
@pytest.mark.parametrize("case", CASES)
def test_c_controller_agrees_with_the_compiled_loop(case, tmp_path):
    kw = dict(control_rate_hz=2000.0)
    kw.update(CASES[case])
    if "fly" in kw:
        sc = on_the_fly_scenario(kw.pop("fly"), **kw)
    else:
        sc = paper_scenario(**{"t_end_s": 5.0, **kw})
    res = simulate(sc)
    assert res.samples is not None and len(res.samples) == n_samples(sc) + 1
    if "fly" not in CASES[case]:
        assert {"q1", "q3"} <= set(res.mode)  # the recording visits the automaton's modes
    rec, rep = _replay(res, _export(Problem.from_scenario(sc), tmp_path))
    _assert_agree(rec, rep)


@needs_cc
def test_c_controller_agrees_with_the_python_loop(tmp_path):
    sc = paper_scenario(control_rate_hz=2000.0, t_end_s=4.5, sensor_noise=True)
    res = simulate(sc, engine="reference")
    assert {"q1", "q2", "q3", "q4"} <= set(res.mode)
    rec, rep = _replay(res, _export(Problem.from_scenario(sc), tmp_path))
    _assert_agree(rec, rep)


# --- it compiles cleanly, and the C holds on its own ------------------------------------------
@needs_cc
@pytest.mark.parametrize("reference", ["paper", "optimal"])
def test_export_compiles_warning_free_with_strict_flags(reference, tmp_path):
    pb = Problem.from_scenario(paper_scenario(reference=reference, control_rate_hz=2000.0))
    folder = _export(pb, tmp_path)
    _build(folder)
    text = "".join(p.read_text() for p in folder.glob("sheetsteer_*"))
    for banned in ("malloc", "calloc", "free(", "stdio", "stdlib", "static double ss_state"):
        assert banned not in text
    includes = {ln.split()[1] for ln in text.splitlines() if ln.startswith("#include")}
    assert includes == {"<math.h>", '"sheetsteer_model.h"', '"sheetsteer_controller.h"'}


_HARNESS = r"""
#include <stdio.h>
#include "sheetsteer_controller.h"
static void show(const char *what, int st, int mode, const double *u)
{ printf("%s %d %d %.17g %.17g %.17g %.17g\n", what, st, mode, u[0], u[1], u[2], u[3]); }
int main(void)
{
    sheetsteer_params par; sheetsteer_controller ctl; double u[4]; int mode, st, i;
    const double start[3] = {START};
    ss_v1 d; ss_v3 tw;
    sheetsteer_params_default(&par);
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) return 1;
    if (sheetsteer_begin_sheet(&ctl, 0.0, start) != SHEETSTEER_OK) return 1;
    for (i = 0; i < SS_N_FIXED; ++i) printf("p %.17g\n", ctl.p.fixed[i]);
    sheetsteer_reset(&ctl);
    d = ss_gen_constraint_error(0.0, 0.0, 0.0, 2.0, 1.0, 0.5235987755982988,
                                0.5235987755982988, 10.0, 40.0);
    tw = ss_gen_sheet_twist(3.0, 0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 10.0, 40.0);
    printf("delta %.17g\ntwist %.17g %.17g %.17g\n", d.v[0], tw.v[0], tw.v[1], tw.v[2]);
    {   /* rest at the target (the scenario starts there): q3 -> q4 at once, zero command */
        const double m0[7] = {0, 0, 0, 0, 0, 0, 0};
        st = sheetsteer_step(&ctl, 0.0, m0, u, &mode); show("rest", st, mode, u);
    }
    sheetsteer_reset(&ctl);
    par.x_target_mm = 5.0; /* now 5 mm away: q3 spins up */
    sheetsteer_init(&ctl, &par);
    {
        const double rest[7] = {0, 0, 0, 0, 0, 0.05, 0.05};
        const double fast[7] = {0, 0, 0, 1.5, 1.5, 0.05, 0.05};
        const double band[7] = {0, 0, 0, 0.7, 0.7, 0.05, 0.05};
        const double slow[7] = {0, 0, 0, 0.3, 0.3, 0.05, 0.05};
        const double bad[7] = {0, 0, 0, 0.3, 0.3, NAN, 0.05};
        st = sheetsteer_step(&ctl, 0.0, rest, u, &mode); show("start", st, mode, u);
        st = sheetsteer_step(&ctl, 0.0005, fast, u, &mode); show("fast", st, mode, u);
        st = sheetsteer_step(&ctl, 0.0010, slow, u, &mode); show("slow-dwell", st, mode, u);
        st = sheetsteer_step(&ctl, 0.0020, band, u, &mode); show("band", st, mode, u);
        st = sheetsteer_step(&ctl, 0.0025, slow, u, &mode); show("slow", st, mode, u);
        st = sheetsteer_step(&ctl, 0.0030, bad, u, &mode); show("nan", st, mode, u);
        printf("slots %d\n", sheetsteer_bad_slots(&ctl));
    }
    par.r_mm = -1.0;
    printf("bad %d\n", sheetsteer_init(&ctl, &par));
    return 0;
}
"""


@needs_cc
def test_c_meets_designed_facts(tmp_path):
    """Hand calculations and the automaton's rules, on the C alone."""
    sc = paper_scenario(x0_mm=0.0, y0_mm=0.0, phi0_deg=0.0, control_rate_hz=2000.0)
    pb = Problem.from_scenario(sc)
    start = ", ".join(repr(float(pb.x0[i])) for i in range(3))
    exe = _build(_export(pb, tmp_path), _HARNESS.replace("START", start), "harness")
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    rows = [ln.split() for ln in lines.splitlines()]
    packed = [float(r[1]) for r in rows if r[0] == "p"]
    # the defaults and the sheet's reference built from its start, bit for bit
    assert packed == list(pb.params[:export_c.N_FIXED])
    got = {r[0]: r[1:] for r in rows if r[0] != "p"}
    # delta = r (sin(phi1) th1' - sin(phi2) th2') = 10 (0.5 * 2 - 0.5 * 1) = 5 mm/s
    assert float(got["delta"][0]) == pytest.approx(5.0, rel=1e-15)
    # straight wheels, the nips at (0, +-b) moving the sheet at r th1' = 20 and r th2' =
    # 10 mm/s along x: a rigid body turning at phi' = (10 - 20) / (2 b) = -1/8 rad/s whose
    # point under the nips' midpoint moves at 15 mm/s; the reference point (3, 0) then moves
    # at y' = phi' * 3 = -0.375 mm/s
    assert [float(v) for v in got["twist"]] == pytest.approx([15.0, -0.375, -0.125], rel=1e-15)
    st, mode, *u = got["rest"]
    assert (int(st), int(mode)) == (0, 4) and [float(v) for v in u] == [0.0] * 4
    # start: q3, spinning up towards the target (both wheels the same way, steering to zero)
    st, mode, *u = got["start"]
    assert (int(st), int(mode)) == (0, 3)
    u = [float(v) for v in u]
    assert u[0] == pytest.approx(u[1]) and abs(u[0]) > 0
    assert u[2] == pytest.approx(-sc.gains.steer_servo * 0.05)
    assert int(got["fast"][1]) == 1  # both wheels above 1 rad/s: q3 -> q1 (no dwell)
    assert int(got["slow-dwell"][1]) == 1  # slow, but 0.5 ms < the 1 ms dwell: still q1
    assert int(got["band"][1]) == 1  # inside the hysteresis band: still q1
    assert int(got["slow"][1]) == 2  # slow after the dwell, E2 well conditioned: q2
    # a NaN steering angle: treated as missing (coasted on the last command), reported
    st, mode, *u = got["nan"]
    assert int(st) == export_c.STATUS.index("BAD_MEASUREMENT") and int(mode) == 2
    assert all(math.isfinite(float(v)) for v in u) and int(got["slots"][0]) == 1 << 5
    assert int(got["bad"][0]) == -1


@needs_cc
def test_replay_rejects_broken_input_in_one_line(tmp_path):
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0))
    exe = _build(_export(pb, tmp_path))
    cases = {"no-column.csv": "t_s,mode\n0,q3\n",
             "text.csv": ",".join(SAMPLE_COLUMNS) + "\n0,q3,abc" + ",0" * 10 + "\n",
             "short.csv": ",".join(SAMPLE_COLUMNS) + "\n0,q3,1\n",
             "empty.csv": ""}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        proc = subprocess.run([str(exe), str(tmp_path / name)], capture_output=True, text=True)
        assert proc.returncode == 2, name
        assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("replay: "), proc.stderr
    proc = subprocess.run([str(exe), str(tmp_path / "missing.csv")], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "cannot open" in proc.stderr


@needs_cc
def test_replay_reports_bad_times_and_bad_measurements(tmp_path):
    """A recorded log with a repeated time, a time going back, a NaN position and a wheel
    speed of -1e308: replay goes on (exit 0; they are the data's faults), repeats the last
    command on a refused time (the controller unchanged), and says on stderr how many
    samples had each status and the line of the first (counted here by hand: the header is
    line 1).  A clean log says nothing.  Before, replay reported only singular laws and
    Zeno switching, so a log with a broken clock replayed in silence."""
    from sheetsteer.export.replay import STATUS_REPORT

    sc = paper_scenario(control_rate_hz=2000.0, t_end_s=0.05)
    exe = _build(_export(Problem.from_scenario(sc), tmp_path))
    rows = simulate(sc).samples_csv().splitlines()
    head, body = rows[0], rows[1:]
    assert len(body) == 101
    bad = body[:30] + [body[29], body[10]] + body[30:]  # lines 32 and 33: t repeated, back
    for k, col in ((40, 2), (41, 5)):  # lines 42 and 43: meas_x_mm NaN, a wheel -1e308
        f = bad[k].split(",")
        f[col] = "nan" if col == 2 else "-1e308"
        bad[k] = ",".join(f)
    (tmp_path / "bad.csv").write_text("\n".join([head, *bad]) + "\n")
    proc = subprocess.run([str(exe), str(tmp_path / "bad.csv")], capture_output=True,
                          text=True)
    assert proc.returncode == 0
    out = proc.stdout.splitlines()
    assert len(out) == 1 + len(bad)
    cmd = slice(9, 13)
    last = out[30].split(",")[cmd]  # line 31, out[k] being line k + 1
    assert out[31].split(",")[cmd] == last and out[32].split(",")[cmd] == last  # repeated
    assert out[33].split(",")[cmd] != last
    assert proc.stderr.splitlines() == [
        f"replay: 2 samples {STATUS_REPORT['BAD_MEASUREMENT']}, the first at line 42",
        f"replay: 2 samples {STATUS_REPORT['BAD_TIME']}, the first at line 32"]
    (tmp_path / "good.csv").write_text("\n".join(rows) + "\n")
    proc = subprocess.run([str(exe), str(tmp_path / "good.csv")], capture_output=True,
                          text=True)
    assert proc.returncode == 0 and proc.stderr == ""


def test_parameters_name_every_packed_entry():
    meas = [c for c in SAMPLE_COLUMNS if c.startswith("meas_")]
    assert [c[5:].startswith(n + "_") for c, n in zip(meas, export_c.MEASURED_NAMES,
                                                       strict=True)] == [True] * 7
    export_c.check_parameters()
    assert export_c.N_FIXED == N_PACKED + 4  # ref kind, q2 steer gain, dwell, period
    names = [n for n, *_ in export_c.PARAMETERS]
    assert len(set(names)) == len(names)


SHADOWED = 3.0  # a module constant that a kernel's own variable shadows


def _kernel_sample(t, xs, p):
    """Constructs the kernels use: shadowing, tuple swaps, loops, min/max, conditionals."""
    SHADOWED = t * 2.0  # noqa: N806 - the point of the test
    a, b = xs[0], xs[1]
    a, b = b, a  # Python evaluates the right side first
    acc = 0.0
    for k in range(3):
        acc += k * a
    for ix in (1, 0):
        acc -= xs[ix]
    v = (min(a, b, SHADOWED), max(a, -b), abs(b) if a > b else -abs(b), int(-2.7),
         math.degrees(acc) + SHADOWED, (-1.0) ** 3.0 * a / 4)
    return v


@needs_cc
def test_translated_c_evaluates_as_the_python(tmp_path):
    from sheetsteer.export import csource
    from sheetsteer.export.ctranslate import ARR, PK

    tr = Translator()
    f = tr.function(_kernel_sample, [D, ARR, PK])
    (tmp_path / "k.c").write_text(
        "#include <stdio.h>\n#include <math.h>\n"
        + csource.vector_types(tr.vector_sizes)
        + "typedef struct { double fixed[1]; const double *table; long table_len; } ss_packed;\n"
        "static double ss_min(double a, double b) { return b < a ? b : a; }\n"
        "static double ss_max(double a, double b) { return b > a ? b : a; }\n"
        + f.source()
        + "int main(void) { double xs[2] = {1.5, -4.0}; ss_packed p = {{0.0}, 0, 0}; int i;\n"
        f"  ss_v6 v = {f.name}(0.75, xs, &p);\n"
        '  for (i = 0; i < 6; ++i) printf("%.17g\\n", v.v[i]);\n  return 0;\n}\n')
    exe = tmp_path / "k"
    proc = subprocess.run([CC, *STRICT, str(tmp_path / "k.c"), "-lm", "-o", str(exe)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    got = [float(v) for v in subprocess.run([str(exe)], capture_output=True, text=True,
                                            check=True).stdout.split()]
    assert got == list(_kernel_sample(0.75, [1.5, -4.0], None))


def test_translator_refuses_what_it_cannot_translate():
    def loops_forever(t, xs, p):
        while t > 0.0:
            t = t - 1.0
        return t

    with pytest.raises(TranslationError, match="loops_forever"):
        Translator().function(loops_forever, [D, D, D])


# --- the command line ---------------------------------------------------------------------
def test_cli_export_c_writes_the_sources(tmp_path, capsys):
    out = tmp_path / "ctl"
    assert main(["export", "c", str(out), "--x0", "-5", "--y0=2", "--phi0", "-1",
                 "--target", "1,0,0", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["replay.c", "sheetsteer_controller.c", "sheetsteer_controller.h",
         "sheetsteer_model.c", "sheetsteer_model.h"])
    head = (out / "sheetsteer_controller.h").read_text()
    assert "x0 = -5 mm, y0 = 2 mm, phi0 = -1 deg -> target" in head
    text = (out / "sheetsteer_controller.c").read_text()
    assert "par->x_target_mm = 1.0;" in text


@pytest.mark.parametrize("argv, message", [
    (["--x0", "nan"], "--x0"),
    (["--target", "1,2"], "--target"),
    (["--config", "missing.toml"], "config file not found"),
    (["--timing-error", "1"], "--process-speed"),
])
def test_cli_export_c_bad_input_writes_nothing(argv, message, tmp_path, capsys):
    out = tmp_path / "new" / "ctl"
    with pytest.raises(SystemExit) if argv[0] == "--x0" else _no_raise():
        code = main(["export", "c", str(out), *argv])
        assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "new").exists()


@needs_cc
def test_cli_export_c_sensing_edges_is_the_library_of_an_edges_run(tmp_path, capsys):
    """`export c --sensing edges` exports the observer and the automaton of `simulate
    --sensing edges` (q5, the hold, among its modes; the observer at 2000 Hz, simulate
    --rate's default), so that the replay of such a run gives its mode at every sample.
    Before, export c took no --sensing and a config with sensing = "edges" was refused for
    want of a --rate it did not take; the export without them never enters q5."""
    sc = paper_scenario(control_rate_hz=2000.0, sensing="edges", t_end_s=5.0)
    res = simulate(sc)
    assert "q5" in res.mode  # the hold, from 3.66 s in the paper run
    out = tmp_path / "ctl"
    assert main(["export", "c", "--sensing", "edges", "--t-end", "5", "--out", str(out),
                 "--quiet"]) == 0
    rec, rep = _replay(res, out)
    _assert_agree(rec, rep)
    cfg = tmp_path / "edges.toml"  # the config's way, no rate in it: the same sources
    cfg.write_text('sensing = "edges"\nt_end_s = 5.0\n')
    assert main(["export", "c", "--config", str(cfg), "--out", str(tmp_path / "ctl2"),
                 "--quiet"]) == 0
    for f in out.glob("sheetsteer_*"):
        assert (tmp_path / "ctl2" / f.name).read_text() == f.read_text(), f.name
    plain = tmp_path / "plain"  # without --sensing edges: no hold, the replay leaves q5 out
    assert main(["export", "c", "--t-end", "5", "--out", str(plain), "--quiet"]) == 0
    _, rep_plain = _replay(res, plain)
    assert "q5" not in {r[1] for r in rep_plain[1:]}
    assert capsys.readouterr().err == ""


@needs_cc
def test_cli_export_c_takes_the_runs_plant_and_noise(tmp_path, capsys):
    """`export c --plant compliant --noise` is the library of a run with them.  Under edge
    sensing they set the observer's noise model and creep states, so a noisy compliant edges
    run replays through the CLI's export (the same mode at every sample, commands within
    1e-9, estimates within 1e-9 mm), and not through an export without them (before, export
    c took neither flag: its observer was the noise-free rigid one, off from the first
    sample).  On the fly with the precision law on the compliant plant the export's
    fly_creep_mm_s is the steady creep of the force balance solved by hand (0.100 mm/s),
    and 0 without --plant compliant (the rigid plant has no creep)."""
    from test_precision import _closed_form_creep

    sc = paper_scenario(control_rate_hz=2000.0, sensing="edges", plant="compliant",
                        sensor_noise=True, t_end_s=0.6)
    res = simulate(sc)
    flags = ["--sensing", "edges", "--t-end", "0.6", "--quiet"]
    out = tmp_path / "ctl"
    assert main(["export", "c", *flags, "--plant", "compliant", "--noise", "--out",
                 str(out)]) == 0
    _assert_agree(*_replay(res, out))
    plain = tmp_path / "plain"
    assert main(["export", "c", *flags, "--out", str(plain)]) == 0
    rec, rep = _replay(res, plain)
    est = rec[0].index("est_x_mm")
    assert abs(float(rec[1][est]) - float(rep[1][est])) > 1e-9  # off from the first sample
    fly = ["--process-speed", "500", "--fly-law", "precision", "--quiet"]
    for plant, want in (("compliant", _closed_form_creep(sc.contact, 500.0)), ("rigid", 0.0)):
        d = tmp_path / f"fly-{plant}"
        assert main(["export", "c", *fly, "--plant", plant, "--out", str(d)]) == 0
        text = (d / export_c.CONTROLLER_C).read_text()
        got = float(text.split("par->fly_creep_mm_s = ")[1].split(";")[0])
        assert got == pytest.approx(want, rel=2e-6, abs=1e-12), plant
    assert _closed_form_creep(sc.contact, 500.0) == pytest.approx(0.1, rel=2e-3)
    assert capsys.readouterr().err == ""


def test_cli_export_c_observer_needs_sensing_edges(tmp_path, capsys):
    out = tmp_path / "ctl"
    assert main(["export", "c", "--observer", "luenberger", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--observer" in err and "--sensing edges" in err and err.count("\n") == 1
    assert not out.exists()


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_dir_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["export", "c", str(f)]) == 2
    assert "DIR" in capsys.readouterr().err and f.read_text() == "x"


# --- samples.csv --------------------------------------------------------------------------
def test_samples_record_what_the_controller_saw(tmp_path):
    """Noise off: each measurement is the true state quantized; both loops record the same."""
    sc = paper_scenario(control_rate_hz=2000.0, t_end_s=0.3)
    fast = simulate(sc)
    ref = simulate(sc, engine="reference")
    np.testing.assert_array_equal(fast.samples, ref.samples)
    s = fast.samples
    assert np.allclose(s[:, 0], np.arange(len(s)) / 2000.0, rtol=0, atol=1e-15)
    # rows of trajectory at the sample times (the last row of each time: after the switches)
    t, x = fast.t, fast.x
    last = np.r_[np.flatnonzero(np.diff(t) > 0), len(t) - 1]
    assert len(last) == len(s)
    q = sc.sensors.pos_resolution_um * 1e-3
    assert np.abs(s[:, 2] - x[last, 0]).max() <= q / 2 + 1e-12
    assert np.abs(s[:, 3] - x[last, 1]).max() <= q / 2 + 1e-12
    assert [fast.mode[k] for k in last] == [f"q{int(m) + 1}" for m in s[:, 1]]
    text = fast.samples_csv().splitlines()
    assert text[0].split(",") == list(SAMPLE_COLUMNS)
    row = text[1].split(",")
    assert float(row[4]) == pytest.approx(math.degrees(s[0, 4]), rel=1e-15)


def test_simulate_writes_samples_csv_beside_the_trajectory(tmp_path):
    out = tmp_path / "run"
    assert main(["simulate", "--rate", "--t-end", "0.05", "--no-figures", "--quiet",
                 "--out", str(out)]) == 0
    rows = (out / "samples.csv").read_text().splitlines()
    assert rows[0].split(",") == list(SAMPLE_COLUMNS) and len(rows) == 1 + 101
    assert main(["simulate", "--t-end", "0.05", "--no-figures", "--quiet",
                 "--out", str(out)]) == 0
    assert not (out / "samples.csv").exists()  # a continuous run has none: the stale one goes
