"""A train on the on-board reference: one plan library for the train, each sheet planned from it.

The library's box is a small one (2 x 3 x 3 nodes about the nominal sheet, built once into
a temporary cache by the train itself); the train's full box is the benchmark's
(benchmarks/bench_train.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fly_plan_support import integrate_table
from sheetsteer.control import plan_reference as tab
from sheetsteer.planning import library
from sheetsteer.planning.onboard import plan_onboard
from sheetsteer.planning.onboard_kernel import OnboardStatus
from sheetsteer.problem import Problem, system_of
from sheetsteer.scenario import ConfigError
from sheetsteer.studies.train import run_train
from sheetsteer.studies.train_path import SheetPath, feeder_draw, sheet_seeds, train_params
from sheetsteer.studies.train_sheets import (
    nominal_scenario,
    train_base,
    window_scenario,
)

pytest.importorskip("casadi")

V = 500.0
BASE = {"process_speed_mm_s": V, "control_rate_hz": 2000.0, "reference": "onboard"}
#: timing +-0.5 mm, lateral at the nips +-0.45 mm, skew +-0.5 deg: a feeder of 0.3 mm
#: lateral spread puts a few sheets of 20 outside it
DX, DY, DPHI, NODES = (-0.5, 0.5), (-0.45, 0.45), (-0.5, 0.5), (2, 3, 3)
TRAIN = train_params(ppm=90.0)
N, SEED = 20, 0


def _box(sc):
    return library.Box(DX, DY, DPHI, NODES, shear_mm_per_rad=-sc.x_target_mm)


def _path():
    return SheetPath.of(TRAIN, 297.0, V)


def _rows(table):
    n = int(table[0])
    return table[tab.HEADER:tab.HEADER + n * tab.N_COLS].reshape(n, tab.N_COLS)


@pytest.fixture(scope="module")
def train(tmp_path_factory):
    """A 20-sheet train on the on-board reference into an empty cache, library builds
    counted: (TrainResult, builds, base)."""
    builds = []
    real_build = library.build
    cache = tmp_path_factory.mktemp("plans")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SHEETSTEER_PLAN_CACHE", str(cache))
        mp.setattr(library, "box_for", _box)

        def counting_build(sc, box=None, **kw):
            builds.append((sc.x_target_mm, sc.t_end_s))
            return real_build(sc, box, **{**kw, "progress": None})

        mp.setattr(library, "build", counting_build)
        saved = dict(library._MEMORY)
        library._MEMORY.clear()
        try:
            res = run_train(N, train=TRAIN, base=BASE, seed=SEED, workers=2, chunk_size=5,
                            out_dir=tmp_path_factory.mktemp("train"), figures=False)
        finally:
            library._MEMORY.clear()
            library._MEMORY.update(saved)
    res.cache = cache
    return res, builds, train_base(BASE)


@pytest.fixture(scope="module")
def lib(train, tmp_path_factory):
    """The train's library (loaded again from the same box: the same tables)."""
    res, _, base = train
    sc = nominal_scenario(base, _path())
    out = library.build(sc, _box(sc), folder=tmp_path_factory.mktemp("again"), progress=None)
    assert out.hash == res.summary["run"]["library"]
    return out


def _sheet(base, k):
    return window_scenario(base, _path(), feeder_draw(TRAIN, SEED, k), sheet_seeds(SEED, k)[1])


def test_the_train_builds_one_library_from_its_nominal_sheet(train):
    res, builds, base = train
    nominal = nominal_scenario(base, _path())
    assert builds == [(nominal.x_target_mm, nominal.t_end_s)]
    # every sheet has its own target and window: a library per sheet would be 20 builds
    timing = res.columns["feeder_timing_mm"]
    assert len(set(np.round(timing, 12))) == N
    assert res.summary["run"]["library"] is not None and res.summary["run"]["library_s"] > 0


def test_fallbacks_are_the_sheets_outside_the_box_counted_with_their_reason(train):
    """Independent of the kernel: the sheets whose window start lies outside the box
    (Box.contains on the feeder's draws) are the outside_box fallbacks, and no others."""
    res, _, base = train
    box = _box(nominal_scenario(base, _path()))
    cols = res.columns
    outside = [k for k in range(N) if not box.contains(
        cols["feeder_timing_mm"][k], cols["feeder_lateral_mm"][k], cols["feeder_skew_deg"][k])]
    assert 0 < len(outside) < N // 2  # the box is chosen to leave a few out
    status = list(cols["onboard_status"])
    assert [k for k in range(N) if status[k] == "outside_box"] == outside
    assert all(status[k] == "planned" for k in range(N) if k not in outside)
    ob = res.summary["onboard"]
    n_out = len(outside)
    assert ob == {"planned": N - n_out, "fallbacks": n_out,
                  "fallback_reasons": {"outside_box": n_out}}
    assert all(math.isnan(cols["onboard_T_s"][k]) for k in outside)


def test_the_train_is_within_spec(train):
    """20 sheets, the fallbacks on the paper's reference with the precision law: all in the
    0.05 mm / 0.05 deg spec, the 99.73 % quantiles well inside it."""
    s = train[0].summary
    assert s["yield"] == 1.0 and s["failures"] == dict.fromkeys(s["failures"], 0)
    assert s["lateral_error_p9973_um"] < 25.0 and s["timing_error_p9973_um"] < 25.0
    assert s["skew_error_p9973_deg"] < 0.025


def test_each_sheet_is_planned_as_alone_from_the_nominal_library(train, lib):
    """Sheet k's plan in the train (another process) is the plan of its own scenario from
    the nominal library; it starts at the sheet's start and ends on the sheet's own target
    on the schedule (x_target + v T, y = phi = 0), within the shooting's 1e-7 mm."""
    res, _, base = train
    T = res.columns["onboard_T_s"]
    for k in (0, 1, 7, 19):
        sc = _sheet(base, k)
        assert sc.x_target_mm != lib.fingerprint["x_target_mm"]
        out = plan_onboard(sc, lib)
        assert out.status is OnboardStatus.PLANNED
        assert out.T_s == T[k]
        rows = _rows(out.table)
        np.testing.assert_allclose(rows[0, [tab.COL_X, tab.COL_Y]], [sc.x0_mm, sc.y0_mm],
                                   atol=1e-12)
        assert rows[0, tab.COL_PHI] == pytest.approx(math.radians(sc.phi0_deg), abs=1e-15)
        np.testing.assert_allclose(rows[-1, [tab.COL_X, tab.COL_Y]],
                                   [sc.x_target_mm + V * out.T_s, 0.0], atol=2e-7)
        assert abs(rows[-1, tab.COL_PHI]) < 1e-8


def test_the_shifted_plan_ends_on_the_sheets_own_target_from_its_true_start(train, lib):
    """The kinematics integrated independently: from the sheet's true start the table's
    inputs end on the sheet's own target (x_target + v T, y = phi = 0: the plan is carried
    from the library's frame exactly, nips.begin.plan_sheet); from the start shifted
    along x alone (x0 - s, the former frame shift) they miss the lateral target by
    +s phi0 (the omega x term of the lateral rate), which the exact frame removes."""
    _, _, base = train
    sc = _sheet(base, 6)  # timing error 0.33 mm: the largest shift of the 20
    s = lib.frame_shift_mm(sc)
    assert s == pytest.approx(-feeder_draw(TRAIN, SEED, 6)["timing_error_mm"], abs=1e-12)
    out = plan_onboard(sc, lib)
    rows = _rows(out.table)
    m = sc.mechanism
    phi0 = math.radians(sc.phi0_deg)
    x, y, f = integrate_table(rows, out.T_s, sc.x0_mm, sc.y0_mm, phi0, m.r_mm, m.b_mm)
    assert x == pytest.approx(sc.x_target_mm + V * out.T_s, abs=1e-5)
    assert abs(y) < 1e-5 and abs(f) < 1e-8
    x, y, f = integrate_table(rows, out.T_s, sc.x0_mm - s, sc.y0_mm, phi0, m.r_mm, m.b_mm)
    assert abs(s * phi0) > 1e-4
    assert y == pytest.approx(s * phi0, rel=1e-3)
    assert abs(f) < 1e-8  # the skew rate does not depend on x


def test_check_frees_the_frame_and_the_budget_only(lib):
    nominal = nominal_scenario(train_base(BASE), _path())
    sheet = nominal.with_params(x_target_mm=nominal.x_target_mm - 0.3, t_end_s=0.2)
    lib.check(sheet)
    for change in ({"sheet_width_mm": 200.0}, {"steer_limit_deg": 20.0},
                   {"y_target_mm": 0.1}):
        with pytest.raises(ConfigError, match=next(iter(change))):
            lib.check(nominal.with_params(**change))


def test_at_rest_the_target_is_not_free(tmp_path):
    from sheetsteer import paper_scenario

    sc = paper_scenario(x0_mm=6.0, y0_mm=3.0, phi0_deg=2.0, t_end_s=0.5)
    rest = library.build(sc, library.Box((4.0, 8.0), (2.0, 4.0), (1.0, 3.0), (2, 2, 2)),
                         folder=tmp_path, progress=None)
    rest.check(sc.with_params(t_end_s=0.7))  # rest to rest the budget is not in it at all
    with pytest.raises(ConfigError, match="x_target_mm"):
        rest.check(sc.with_params(x_target_mm=0.5))
    assert rest.frame_shift_mm(sc) == 0.0


def test_a_window_shorter_than_the_plan_is_a_fallback(train, lib):
    """The plan must end within the sheet's own window: one that would not is never tracked
    (status WINDOW, the paper's reference instead)."""
    _, _, base = train
    sc = _sheet(base, 0)
    T = plan_onboard(sc, lib).T_s
    short = sc.with_params(t_end_s=0.999 * T)
    out = plan_onboard(short, lib)
    assert out.status is OnboardStatus.WINDOW and out.table is None and math.isnan(out.T_s)
    assert plan_onboard(sc.with_params(t_end_s=T), lib).planned  # ending on time is in time
    pb = Problem.from_scenario(short, onboard_library=lib)
    assert pb.onboard.status is OnboardStatus.WINDOW
    np.testing.assert_array_equal(pb.params, system_of(short).packed)  # no table in it


def test_the_c_refuses_a_plan_longer_than_its_window_as_python_does(train, lib, tmp_path):
    """The exported C holds the export's t_end_s as its plan budget: the same start gives
    WINDOW in C and in Python when the window is a hair shorter than the plan, and the
    plan itself when it is as long (SHEETSTEER_PLAN_* codes are OnboardStatus's)."""
    import test_export_onboard as harness
    from sheetsteer.export import c as export_c

    _, _, base = train
    sc = nominal_scenario(base, _path())  # the library's own frame: the C plans in it
    T = plan_onboard(sc, lib).T_s
    start = [(sc.x0_mm, sc.y0_mm)]
    for t_end, want in ((0.999 * T, OnboardStatus.WINDOW), (T, OnboardStatus.PLANNED)):
        case = sc.with_params(t_end_s=t_end)
        assert plan_onboard(case, lib).status is want
        folder = tmp_path / f"export{int(want)}"
        export_c.write_c(Problem.from_scenario(case, onboard_library=lib), folder)
        _, _, rows = harness._c_plans((folder, None), [start[0][:2] + (sc.phi0_deg,)],
                                      tmp_path)
        (st, plan_st, t_plan, table, _), = rows
        assert st == 0 and plan_st == int(want)
        if want is OnboardStatus.PLANNED:
            assert t_plan == pytest.approx(T, rel=1e-9)
        else:
            assert table is None and math.isnan(t_plan)


def test_a_frame_shift_beyond_the_box_is_outside_it(train, lib):
    _, _, base = train
    sc = _sheet(base, 0)
    far = sc.with_params(x_target_mm=lib.fingerprint["x_target_mm"] - 0.51,
                         x0_mm=lib.fingerprint["x_target_mm"] - 0.51)
    out = plan_onboard(far, lib)
    assert out.status is OnboardStatus.OUTSIDE_BOX and not out.planned


@pytest.fixture
def no_build(train, monkeypatch):
    """The train's cache and box in place, and any library build an error."""
    monkeypatch.setenv("SHEETSTEER_PLAN_CACHE", str(train[0].cache))
    monkeypatch.setattr(library, "box_for", _box)

    def refuse(*a, **kw):
        raise AssertionError("a library was built")

    monkeypatch.setattr(library, "build", refuse)
    monkeypatch.setattr(library, "_MEMORY", {})


def test_the_trains_animation_plans_from_the_trains_library(no_build):
    """``train --animate`` simulates sheets again: from the train's one library (now in the
    cache), never one per sheet."""
    from sheetsteer.viz.track import track_of_train

    tr = track_of_train(TRAIN, BASE, SEED, range(0, 2))
    assert len(tr.spans) == 2
    assert tr.spans[1].scenario.x_target_mm != tr.spans[0].scenario.x_target_mm


def test_the_command_counts_the_plans(train, no_build, tmp_path, capsys):
    """``sheetsteer train --reference onboard`` plans from the train's library (in the cache:
    nothing built) and prints the plans and fallbacks; summary.json holds them."""
    import json

    from sheetsteer.cli import main

    res, _, _ = train
    out = tmp_path / "run"
    assert main(["train", "--sheets", "13", "--ppm", "90", "--reference", "onboard",
                 "--workers", "0", "--no-figures", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    line = next(v for v in text.splitlines() if "on-board plans" in v)
    # sheet 12 is the first outside the box (its draws, as above)
    assert line.split("on-board plans")[1].strip() == (
        "12 planned, 1 on the paper's reference (outside_box 1)")
    s = json.loads((out / "summary.json").read_text())
    assert s["onboard"] == {"planned": 12, "fallbacks": 1,
                            "fallback_reasons": {"outside_box": 1}}
    assert s["base"]["reference"] == "onboard" and s["run"]["library"] == res.run.library


def test_a_chunk_carries_the_library_once(lib):
    """A chunk of sheets pickles to the library and a few hundred bytes: the library goes to
    a worker once per chunk (its sheets plan from it there), not once per sheet."""
    import pickle

    from sheetsteer.studies.train_sheets import TrainChunk

    one = TrainChunk(0, 0, 50, train_base(BASE), TRAIN, 297.0, SEED, "parts", lib)
    size, lib_size = len(pickle.dumps(one)), len(pickle.dumps(lib))
    assert lib_size > lib.packed.nbytes and lib_size < size < lib_size + 4096
