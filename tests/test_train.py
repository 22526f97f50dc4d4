"""A train's sheets on the compiled loop: each a single on-the-fly run, seeds that do not
depend on chunking, late and not-registered sheets counted with their reasons, the
summary against its table, an interrupted train resumed."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sheetsteer import simulate
from sheetsteer.model.state import S
from sheetsteer.problem import initial_state
from sheetsteer.studies import train_sheets
from sheetsteer.studies.train import SUMMARY_FILE, run_train
from sheetsteer.studies.train_path import SheetPath, feeder_draw, sheet_seeds, train_params
from sheetsteer.studies.train_ready import ready_time_s
from sheetsteer.studies.train_sheets import (
    run_sheets,
    sheet_row,
    table_columns,
    train_base,
    window_scenario,
)
from sheetsteer.studies.train_summary import FIGURE_FILES

BASE = {"process_speed_mm_s": 500.0, "control_rate_hz": 2000.0, "sensor_noise": True}


def test_a_train_sheet_is_the_single_on_the_fly_run_of_its_window():
    """Sheet 4 of a compliant, edge-sensing train against ``simulate`` of the same window
    (the recorded engine path and SheetResult's own figures): every error, the
    correction distance, the estimation error and the ready time from its last state."""
    base = train_base({**BASE, "plant": "compliant", "sensing": "edges"})
    train = train_params(ppm=90.0)
    row = sheet_row(base, train, 297.0, 5, 4)
    draw = feeder_draw(train, 5, 4)
    assert (row["feeder_lateral_mm"], row["feeder_skew_deg"]) == (draw["y0_mm"],
                                                                  draw["phi0_deg"])
    sc = window_scenario(base, SheetPath.of(train, 297.0, 500.0), draw, sheet_seeds(5, 4)[1])
    # the window: from the feeder's release (centre at 148.5 - 150) to the transfer, by
    # the clock: (133 + e) / 500 s, the schedule e behind the sheet
    assert sc.x0_mm == pytest.approx(-1.5) and sc.t_end_s == pytest.approx(
        (133.0 + draw["timing_error_mm"]) / 500.0)
    assert sc.x0_mm - sc.x_target_mm == pytest.approx(draw["timing_error_mm"])
    res = simulate(sc)
    s = res.summary()
    end = res.x[-1]
    assert res.t[-1] == pytest.approx(sc.t_end_s, abs=1e-12)
    assert row["lateral_error_mm"] == pytest.approx(end[S.Y], abs=1e-12)
    assert row["skew_error_deg"] == pytest.approx(math.degrees(end[S.PHI]), abs=1e-12)
    assert row["timing_error_mm"] == pytest.approx(s["timing_error_mm"], abs=1e-12)
    assert row["correction_distance_mm"] == pytest.approx(s["correction_distance_mm"])
    est = res.estimates
    err = est["estimate"][-1, :3] - est["truth"][-1]
    assert row["estimation_error_y_mm"] == pytest.approx(err[1], abs=1e-12)
    assert row["ready_time_s"] == ready_time_s(sc, end, initial_state(sc))
    registered = (abs(end[S.Y]) <= 0.05 and abs(math.degrees(end[S.PHI])) <= 0.05)
    timing_ok = abs(s["timing_error_mm"]) <= 0.05
    assert row["own_failure"] == ("" if registered and timing_ok else
                                  "timing" if registered else "not_registered")


def test_the_table_does_not_depend_on_chunks_or_workers(tmp_path):
    base = train_base(BASE)
    train = train_params(ppm=80.0)
    a = run_sheets(9, train=train, base=base, seed=3, out=tmp_path / "a.parquet",
                   workers=0, chunk_size=4)
    b = run_sheets(9, train=train, base=base, seed=3, out=tmp_path / "b.parquet",
                   workers=2, chunk_size=2)
    assert a.table.replace_schema_metadata(None).equals(b.table.replace_schema_metadata(None))
    # a longer train begins with the same sheets
    c = run_sheets(12, train=train, base=base, seed=3, out=tmp_path / "c.parquet", workers=0)
    assert c.table.slice(0, 9).replace_schema_metadata(None).equals(
        a.table.replace_schema_metadata(None))
    assert len(set(a.table.column("sensor_seed").to_pylist())) == 9


@pytest.fixture(scope="module")
def failing_train(tmp_path_factory):
    """Uniform lateral errors of +-2 mm (today's law leaves ~0.1 mm of 1 mm uncorrected in
    the 133 mm window) and a slow steering servo (10/s) at a 1 mm gap: sheets that end
    steered take longer to get ready than the ~36 ms to the next lead edge (today's law
    pinned: the precision law, a train's default, leaves no sheet steered)."""
    out = tmp_path_factory.mktemp("train")
    train = train_params(gap_mm=1.0, feeder_lateral_dist="uniform", feeder_lateral_mm=2.0)
    res = run_train(40, train=train, base={**BASE, "steer_servo": 10.0, "fly_law": "paper"},
                    seed=1, out_dir=out, workers=0, chunk_size=20)
    return res, out


def test_late_and_not_registered_sheets_are_counted_with_their_reasons(failing_train):
    res, _ = failing_train
    c = res.columns
    # by hand from the table: the nips open T / v after the lead edge is due, the next
    # lead edge arrives (L + gap - e_next) / v after it
    avail = (297.0 + 1.0 - 280.0 - c["next_feeder_timing_mm"]) / 500.0
    np.testing.assert_allclose(c["ready_available_s"], avail, rtol=1e-12)
    late = np.r_[False, (c["ready_time_s"] > avail)[:-1]]
    assert late.sum() > 0 and (late == c["late"]).all()
    registered = ((np.abs(c["lateral_error_mm"]) <= 0.05)
                  & (np.abs(c["skew_error_deg"]) <= 0.05))
    timing_ok = np.abs(c["timing_error_mm"]) <= 0.05
    want = np.where(late, "late", np.where(~registered, "not_registered",
                                           np.where(~timing_ok, "timing", "")))
    assert (c["failure"] == want).all()
    counts = res.summary["failures"]
    assert counts["late"] == late.sum()
    assert counts["not_registered"] == ((~late) & ~registered).sum() > 0
    assert res.summary["within_spec"] + sum(counts.values()) == 40
    assert res.summary["yield"] == pytest.approx(np.mean(want == ""))


def test_the_summary_and_files_agree_with_the_table(failing_train):
    import pyarrow.parquet as pq

    res, out = failing_train
    for name in ("sheets.parquet", SUMMARY_FILE, *FIGURE_FILES):
        assert (out / name).is_file(), name
    assert not (out / "sheets.parquet.parts").exists()
    s = json.loads((out / SUMMARY_FILE).read_text())
    t = pq.read_table(out / "sheets.parquet")
    assert t.num_rows == s["sheets"] == 40
    c = table_columns(t)
    assert s["yield"] == pytest.approx(c["within_spec"].mean())
    for name, col, scale in (("timing_error_p9973_um", "timing_error_mm", 1e3),
                             ("lateral_error_p9973_um", "lateral_error_mm", 1e3),
                             ("skew_error_p9973_deg", "skew_error_deg", 1.0)):
        assert s[name] == pytest.approx(np.quantile(np.abs(c[col]) * scale, 0.9973))
    assert s["lateral_error_mean_um"] == pytest.approx(1e3 * c["lateral_error_mm"].mean())
    assert s["timing_error_std_um"] == pytest.approx(1e3 * c["timing_error_mm"].std(ddof=1))
    ratio = np.maximum(np.abs(c["lateral_error_mm"]) / 0.05, np.abs(c["skew_error_deg"]) / 0.05)
    ratio = np.maximum(ratio, np.abs(c["timing_error_mm"]) / 0.05)
    assert s["worst_sheet"]["sheet"] == int(np.argmax(ratio))
    assert s["schedule"]["window_mm"] == 133.0 and s["schedule"]["gap_mm"] == pytest.approx(1.0)
    assert s["spec"] == {"final_pos_tol_mm": 0.05, "final_phi_tol_deg": 0.05}


def test_an_interrupted_train_resumes_to_the_same_table(tmp_path, monkeypatch):
    base = train_base(BASE)
    train = train_params(ppm=80.0)
    whole = run_sheets(7, train=train, base=base, seed=2, out=tmp_path / "w.parquet",
                       workers=0, chunk_size=3)
    real = train_sheets.sheet_row

    def stop_at_five(b, t, length, seed, k, onboard_library=None):
        if k == 5:
            raise KeyboardInterrupt
        return real(b, t, length, seed, k, onboard_library)

    monkeypatch.setattr(train_sheets, "sheet_row", stop_at_five)
    out = tmp_path / "r.parquet"
    with pytest.raises(KeyboardInterrupt):
        run_sheets(7, train=train, base=base, seed=2, out=out, workers=0, chunk_size=3)
    parts = tmp_path / "r.parquet.parts"
    assert sorted(p.name for p in parts.glob("chunk-*")) == ["chunk-000000.parquet"]
    monkeypatch.setattr(train_sheets, "sheet_row", real)
    with pytest.raises(Exception, match="different train"):
        run_sheets(7, train=train, base=base, seed=3, out=out, workers=0, chunk_size=3,
                   resume=True)
    again = run_sheets(7, train=train, base=base, seed=2, out=out, workers=0, chunk_size=3,
                       resume=True)
    assert again.chunks_skipped == 1 and again.chunks_run == 2
    assert again.table.replace_schema_metadata(None).equals(
        whole.table.replace_schema_metadata(None))
    done = run_sheets(7, train=train, base=base, seed=2, out=out, workers=0, chunk_size=3,
                      resume=True)
    assert done.chunks_run == 0


def test_a_draw_that_makes_no_run_is_an_invalid_sheet_and_jams_the_next():
    """A 50 deg feeder skew makes no valid window (|phi0| < 45 deg): the sheet fails as
    ``invalid`` with the scenario's message, is never ready, and its successor is late."""
    train = train_params(ppm=80.0, feeder_skew_mean_deg=50.0, feeder_skew_deg=0.0)
    row = sheet_row(train_base(BASE), train, 297.0, 0, 0)
    assert row["own_failure"] == "invalid" and "phi0_deg" in row["message"]
    assert row["ready_time_s"] == math.inf and row["lateral_error_mm"] is None
    cols = {"sheet": np.arange(2), "ready_time_s": np.array([row["ready_time_s"], 0.0]),
            "next_feeder_timing_mm": np.zeros(2),
            "own_failure": np.array([row["own_failure"], ""], dtype=object)}
    from sheetsteer.studies.train_path import TrainSchedule

    out = train_sheets.apply_schedule(cols, TrainSchedule(train, 297.0, 500.0))
    assert out["failure"].tolist() == ["invalid", "late"]
