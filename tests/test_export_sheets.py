"""Each sheet from its own start, on board (issue 18, item 1 and 2).

The exported library builds each sheet's reference from that sheet's start with the
translated :func:`~sheetsteer.control.references.reference_fields`
(:func:`sheetsteer.nips.begin.sheet_reference`, which the sampled loops run too):

* in Python, the kernel gives the packed fields of the Problem of that start (and an
  on-the-fly travel checked by hand);
* in C, ``sheetsteer_begin_sheet`` of one exported library gives, bit for bit, the packed
  vector of each start's own Problem, over a seeded box sample and on the fly;
* the deploy guide's loop over several sheets (docs/guide/sheets_loop.c) builds with the
  strict flags and registers each sheet, running the modes of ``simulate --rate``;
* one closed-loop FMU started at each pose of a seeded box sample (the issue's two among
  them) and on the fly runs as ``sheetsteer simulate --rate`` at that pose: the same mode
  at every sample, the final pose within 1e-6 mm.  Ideal sensing here means no noise, at
  the default ``pos_resolution_um`` = 0.5: both the simulation and the C build the
  reference from the first measurement, the start quantized to 0.5 um (the seeded poses
  are not multiples of it; before the sampled loops read their start they built the true
  start's reference, and the FMU's final x differed from theirs by 0.07-0.62 um at the
  six drawn poses).
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario
from sheetsteer.export import c as export_c
from sheetsteer.nips.begin import sheet_reference
from sheetsteer.problem import Problem
from sheetsteer.simulate import simulate

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
ROOT = Path(__file__).resolve().parents[1]
RATE = 2000.0
T = 1.0 / RATE
#: the issue's two starts (x, y [mm], phi [deg]) and a seeded sample of the core box
ISSUE_POSES = [(12.0, -7.0, -3.5), (5.0, 9.0, -4.1)]
_RNG = np.random.default_rng(18)
BOX_POSES = ISSUE_POSES + [(float(_RNG.uniform(-20, 20)), float(_RNG.uniform(-10, 10)),
                            float(_RNG.uniform(-5, 5))) for _ in range(6)]
#: on the fly: (timing error [mm], y0 [mm], phi0 [deg]) in |y0| <= 5, |phi0| <= 2, +-0.5
_RNG_FLY = np.random.default_rng(5)
FLY_STARTS = [(float(_RNG_FLY.uniform(-0.5, 0.5)), float(_RNG_FLY.uniform(-5, 5)),
               float(_RNG_FLY.uniform(-2, 2))) for _ in range(4)]


def _ideal(**kw):
    return paper_scenario(control_rate_hz=RATE, **kw)


def _fly(te=0.0, y0=5.0, phi0=2.0):
    return on_the_fly_scenario(500.0, timing_error_mm=te, y0_mm=y0, phi0_deg=phi0,
                               control_rate_hz=RATE)


# --- the kernel, in Python -----------------------------------------------------------------
def _sheet_fields(p: np.ndarray) -> list[float]:
    return [float(p[i]) for i in export_c.sheet_indices()]


@pytest.mark.parametrize("pose", BOX_POSES[:4])
def test_the_kernel_gives_each_starts_own_packing(pose):
    """From the exported (default) problem's vector, the kernel at another start gives the
    fields of that start's own Problem: the reference Reference.build makes for it."""
    exported = Problem.from_scenario(_ideal())
    sc = _ideal(x0_mm=pose[0], y0_mm=pose[1], phi0_deg=pose[2])
    own = Problem.from_scenario(sc)
    got = sheet_reference(own.x0[0], own.x0[1], own.x0[2], exported.params,
                                sc.reference.packed())
    assert list(got) == _sheet_fields(own.params)


def test_on_the_fly_travel_by_hand():
    """dy = 3 mm, dphi = 0, dx = 0.3 mm at 500 mm/s: S_f = (15/8) 3 / tan 15 deg = 20.99 mm
    (above the timing term (15/8) 0.3 / 0.2 = 2.8 mm and min_travel 10 mm); never done."""
    sc = _fly(te=0.3, y0=3.0, phi0=0.0)
    pb = Problem.from_scenario(sc)
    got = dict(zip(export_c.SHEET_FIELDS, sheet_reference(
        sc.x0_mm, 3.0, 0.0, pb.params, sc.reference.packed()), strict=True))
    assert got["travel"] == pytest.approx(15.0 / 8.0 * 3.0 / math.tan(math.radians(15.0)),
                                          rel=1e-14)
    assert got["dx"] == pytest.approx(0.3, abs=1e-13) and got["speed"] == 500.0
    assert got["t_lateral_done"] == math.inf and got["dy"] == 3.0


def test_sheet_indices_name_the_reference_block():
    from sheetsteer.nips.automaton import P

    idx = dict(zip(export_c.SHEET_FIELDS, export_c.sheet_indices(), strict=True))
    assert idx["dy"] == P.REF + 3 and idx["dx"] == P.REF + 10 and idx["speed"] == P.REF + 9
    assert idx["t_lateral_done"] == P.T_LATERAL_DONE


# --- sheetsteer_begin_sheet in C ----------------------------------------------------------
_BEGIN = r"""
#include <stdio.h>
#include "sheetsteer_controller.h"
static const double starts[][3] = {STARTS};
int main(void)
{
    sheetsteer_params par; sheetsteer_controller ctl; unsigned s; int i, st;
    sheetsteer_params_default(&par);
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) return 1;
    for (s = 0; s < sizeof starts / sizeof starts[0]; ++s) {
        st = sheetsteer_begin_sheet(&ctl, 0.25 * s, starts[s]);
        printf("%d", st);
        for (i = 0; i < SS_N_FIXED; ++i) printf(" %.17g", ctl.p.fixed[i]);
        printf("\n");
    }
    return 0;
}
"""


def _begin_rows(pb: Problem, starts: list[np.ndarray], folder: Path) -> list[list[float]]:
    export_c.write_c(pb, folder)
    text = ", ".join("{" + ", ".join(repr(float(v)) for v in s[:3]) + "}" for s in starts)
    (folder / "begin.c").write_text(_BEGIN.replace("STARTS", text))
    srcs = [str(folder / n) for n in ("begin.c", "sheetsteer_controller.c",
                                      "sheetsteer_model.c")]
    proc = subprocess.run([CC, *STRICT, *srcs, "-lm", "-o", str(folder / "begin")],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = subprocess.run([str(folder / "begin")], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    rows = [[float(v) for v in ln.split()] for ln in out]
    assert [r[0] for r in rows] == [0.0] * len(starts)  # SHEETSTEER_OK
    return [r[1:] for r in rows]


@needs_cc
def test_begin_sheet_builds_each_starts_packing_bit_for_bit(tmp_path):
    """One library exported at the default start; begun at each pose of the box sample, its
    packed vector is that pose's own Problem's, bit for bit (rest to rest)."""
    problems = [Problem.from_scenario(_ideal(x0_mm=x, y0_mm=y, phi0_deg=p))
                for x, y, p in BOX_POSES]
    rows = _begin_rows(Problem.from_scenario(_ideal()), [pb.x0 for pb in problems], tmp_path)
    for pb, row in zip(problems, rows, strict=True):
        assert row == list(pb.params[:export_c.N_FIXED]), pb.scenario.x0_mm


@needs_cc
def test_begin_sheet_on_the_fly_carries_each_timing_error(tmp_path):
    problems = [Problem.from_scenario(_fly(*s)) for s in FLY_STARTS]
    rows = _begin_rows(Problem.from_scenario(_fly()), [pb.x0 for pb in problems], tmp_path)
    for pb, row in zip(problems, rows, strict=True):
        assert row == list(pb.params[:export_c.N_FIXED])
    dx = export_c.sheet_indices()[export_c.SHEET_FIELDS.index("dx")]
    assert [r[dx] for r in rows] == pytest.approx([s[0] for s in FLY_STARTS], abs=1e-12)


# --- the deploy guide's loop over several sheets ----------------------------------------------
@needs_cc
def test_the_guides_loop_over_several_sheets(tmp_path):
    """docs/guide/sheets_loop.c on the paper scenario's library: each of its four sheets
    begins from its own measured pose and ends registered in q4 (10 um, 1e-4 deg); the
    glitch (a NaN x) is one bad sample; each sheet runs the modes `simulate --rate` runs at
    its start."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE))
    export_c.write_c(pb, tmp_path)
    srcs = [str(ROOT / "docs" / "guide" / "sheets_loop.c"),
            str(tmp_path / "sheetsteer_controller.c"), str(tmp_path / "sheetsteer_model.c")]
    proc = subprocess.run([CC, *STRICT, f"-I{tmp_path}", *srcs, "-lm", "-o",
                           str(tmp_path / "loop")], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = subprocess.run([str(tmp_path / "loop")], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert len(out) == 4, out
    for k, line in enumerate(out):
        w = line.split()
        assert w[0] == "sheet" and int(w[1]) == k + 1, line
        x0, y0, phi0 = (float(v) for v in w[3:6])
        x, y, phi = (float(v) for v in w[7:10])
        assert abs(x) < 0.01 and abs(y) < 0.01 and abs(phi) < 1e-4, line
        assert int(w[11]) == (1 if k == 1 else 0), line
        modes = w[13:]
        assert modes[-1] == "q4"
        res = simulate(paper_scenario(control_rate_hz=RATE, x0_mm=x0, y0_mm=y0,
                                      phi0_deg=phi0))
        ref = [res.hybrid.mode[0].value] + [j.target.value for j in res.hybrid.jumps]
        assert modes == ref, (line, ref)


# --- the closed-loop FMU at other starts ------------------------------------------------------
def _fmu_run(path: Path, start: dict):
    from fmpy import simulate_fmu

    return simulate_fmu(str(path), output_interval=T, start_values=start,
                        output=["x_mm", "y_mm", "phi_deg", "mode"])


def _assert_same_run(r, res) -> None:
    x = res.hybrid.x[-1]
    assert abs(r["x_mm"][-1] - x[0]) <= 1e-6 and abs(r["y_mm"][-1] - x[1]) <= 1e-6
    assert abs(math.radians(r["phi_deg"][-1]) - x[2]) * 100.0 <= 1e-6  # at 100 mm
    assert np.array_equal(r["mode"], res.samples[:, 1] + 1)  # the mode at every sample


@pytest.fixture(scope="module")
def box_fmu(tmp_path_factory) -> Path:
    pytest.importorskip("fmpy")
    if CC is None:
        pytest.skip("no C compiler")
    from sheetsteer.export import fmu

    d = tmp_path_factory.mktemp("sheets")
    return fmu.write_fmu(Problem.from_scenario(_ideal()), "closed-loop", d / "loop.fmu")


@pytest.mark.parametrize("pose", BOX_POSES)
def test_the_closed_loop_fmu_runs_each_start_as_simulate(pose, box_fmu):
    """One FMU, exported at the default start, started at x0_mm, y0_mm, phi0_deg."""
    sc = _ideal(x0_mm=pose[0], y0_mm=pose[1], phi0_deg=pose[2])
    res = simulate(sc)
    r = _fmu_run(box_fmu, dict(x0_mm=pose[0], y0_mm=pose[1], phi0_deg=pose[2]))
    _assert_same_run(r, res)
    # registered: the issue's (5, 9, -4.1 deg) used to stall in q2, 9.37 mm off
    assert math.hypot(r["x_mm"][-1], r["y_mm"][-1]) < 0.05 and r["mode"][-1] == 4


def test_the_closed_loop_fmu_on_the_fly_runs_each_start_as_simulate(tmp_path):
    pytest.importorskip("fmpy")
    if CC is None:
        pytest.skip("no C compiler")
    from sheetsteer.export import fmu

    path = fmu.write_fmu(Problem.from_scenario(_fly()), "closed-loop", tmp_path / "fly.fmu")
    for te, y0, phi0 in FLY_STARTS:
        sc = _fly(te, y0, phi0)
        res = simulate(sc)
        r = _fmu_run(path, dict(x0_mm=sc.x0_mm, y0_mm=y0, phi0_deg=phi0))
        _assert_same_run(r, res)
        assert abs(r["y_mm"][-1]) < 0.05  # the lateral error removed
