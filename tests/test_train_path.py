"""The train's bookkeeping against hand counts: pitch, window, each sheet's clock, the
feeder's draws and seeds, the ready-state rule and the failure reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.scenario import ConfigError
from sheetsteer.studies.train_path import (
    SheetPath,
    TrainParams,
    TrainSchedule,
    feeder_draw,
    load_train_config,
    most_ppm,
    sheet_seeds,
    train_params,
)
from sheetsteer.studies.train_sheets import apply_schedule, failure_counts

L, V = 297.0, 500.0


def test_pitch_window_and_times_by_hand():
    s = TrainSchedule(train_params(ppm=60.0), L, V)
    # pitch 60 v / ppm = 60 * 500 / 60 = 500 mm; gap 500 - 297 = 203 mm
    assert s.pitch_mm == pytest.approx(500.0, abs=1e-12)
    assert s.gap_mm == pytest.approx(203.0, abs=1e-12)
    # window 150 + 280 - 297 = 133 mm, 0.266 s at 500 mm/s
    assert s.path.window_mm == pytest.approx(133.0, abs=1e-12)
    assert s.flat()["window_s"] == pytest.approx(0.266, abs=1e-15)
    # sheet 3 with a feeder lead of 0.2 mm: due at 3 * 500 / 500 = 3 s at the nips, there
    # 0.2 / 500 = 0.4 ms early; the feeder lets go at 3 + (297 - 150 - 0.2) / 500 = 3.2936 s;
    # the transfer nip takes it at 3 + 280 / 500 = 3.56 s; it is steered 0.2664 s
    assert s.lead_due_s(3) == pytest.approx(3.0, abs=1e-12)
    assert 3.0 + s.path.lead_arrival_s(0.2) == pytest.approx(2.9996, abs=1e-12)
    assert 3.0 + s.path.release_s(0.2) == pytest.approx(3.2936, abs=1e-12)
    assert 3.0 + s.path.transfer_s() == pytest.approx(3.56, abs=1e-12)
    assert s.path.steering_s(0.2) == pytest.approx(0.2664, abs=1e-12)
    # the next sheet 0.1 mm late: its lead edge at 4 + 0.0002 s; the nips open at 3.56 s:
    # 0.4402 s to get ready, (500 - 280 + 0.1) / 500
    assert s.ready_available_s(-0.1) == pytest.approx(0.4402, abs=1e-12)
    # the release (window) and transfer agree: release + steering = transfer
    assert s.path.release_s(0.2) + s.path.steering_s(0.2) == pytest.approx(s.path.transfer_s())


def test_pitch_by_gap_and_ppm_agree():
    g = TrainSchedule(train_params(gap_mm=20.0), L, V)
    assert g.pitch_mm == 317.0
    assert g.ppm == pytest.approx(60 * 500 / 317, rel=1e-15)  # 94.637 ppm
    p = TrainSchedule(train_params(ppm=g.ppm), L, V)
    assert p.pitch_mm == pytest.approx(317.0, rel=1e-14)
    assert most_ppm(L, V) == pytest.approx(101.0101, abs=1e-4)


def test_window_start_is_the_feeder_phase_rigid_motion():
    """The feeder carries the sheet rigidly: its lateral error and skew reach the window
    unchanged, its centre from -L/2 (lead edge at the nips) to L/2 - U = -1.5 mm."""
    path = SheetPath(150.0, 280.0, L, V)
    x, y, phi = path.window_start((-L / 2, 0.7, math.radians(0.3)))
    assert x == pytest.approx(-1.5, abs=1e-12)
    assert (y, phi) == (0.7, math.radians(0.3))


@pytest.mark.parametrize("upstream, transfer, text", [
    (10.0, 280.0, "steering window"),      # 10 + 280 - 297 = -7 mm
    (100.0, 197.0, "steering window"),     # exactly 0: refused too
    (290.0, 280.0, "upstream_nip_mm = 290"),  # the lead edge 7 mm past the nips at release
    (150.0, 290.0, "transfer_nip_mm = 290"),  # the tail 7 mm short of the nips at transfer
])
def test_a_window_without_room_is_refused_with_its_name(upstream, transfer, text):
    with pytest.raises(ConfigError, match=text):
        SheetPath(upstream, transfer, L, V)


@pytest.mark.parametrize("kw, text", [
    ({"ppm": 60.0, "gap_mm": 10.0}, "not both"),
    ({}, "give the pitch by ppm"),
    ({"ppm": math.nan}, "ppm must be a finite number"),
    ({"ppm": -5.0}, "ppm must be > 0"),
    ({"gap_mm": 0.0}, "gap_mm must be > 0"),
    ({"ppm": 60.0, "feeder_skew_deg": -0.1}, "feeder_skew_deg must be >= 0"),
    ({"ppm": 60.0, "feeder_timing_mm": math.inf}, "feeder_timing_mm must be a finite"),
    ({"ppm": 60.0, "upstream_nip_mm": 0.0}, "upstream_nip_mm must be > 0"),
    ({"ppm": 60.0, "feeder_lateral_dist": "gauss"}, "feeder_lateral_dist must be one of"),
    ({"ppm": 60.0, "feeder_lateral_dist": "unifrom"}, "did you mean 'uniform'"),
    ({"ppm": 60.0, "upstream_mm": 100.0}, "did you mean 'upstream_nip_mm'"),
])
def test_bad_train_parameters_name_themselves(kw, text):
    with pytest.raises(ConfigError, match=text):
        train_params(**kw)


def test_a_pitch_shorter_than_the_sheet_is_refused():
    with pytest.raises(ConfigError, match="overlap.*ppm < 101"):
        TrainSchedule(train_params(ppm=102.0), L, V)


def test_feeder_draws_follow_their_laws():
    """Sample moments over 4,000 sheets against the laws' own (normal: mean, sigma;
    uniform on mean +- h: within the bounds, std h / sqrt 3).  4,000 draws put the
    sample mean within 4 sigma / sqrt(4000) = 0.063 sigma and the std within ~5 %."""
    p = TrainParams(ppm=60.0, feeder_lateral_mm=0.5, feeder_lateral_mean_mm=0.2,
                    feeder_skew_dist="uniform", feeder_skew_deg=0.3, feeder_skew_mean_deg=-0.1,
                    feeder_timing_mm=0.1)
    d = [feeder_draw(p, 7, k) for k in range(4000)]
    lat = np.array([x["y0_mm"] for x in d])
    skew = np.array([x["phi0_deg"] for x in d])
    tim = np.array([x["timing_error_mm"] for x in d])
    assert abs(lat.mean() - 0.2) < 0.063 * 0.5 and abs(lat.std() / 0.5 - 1) < 0.05
    assert skew.min() >= -0.4 and skew.max() <= 0.2
    assert abs(skew.std() - 0.3 / math.sqrt(3)) < 0.05 * 0.3 / math.sqrt(3)
    assert abs(tim.mean()) < 0.063 * 0.1 and abs(tim.std() / 0.1 - 1) < 0.05
    # the three errors are drawn apart: no correlation beyond sampling (|r| < 4/sqrt(n))
    assert abs(np.corrcoef(lat, tim)[0, 1]) < 4 / math.sqrt(4000)


def test_a_sheets_seeds_depend_on_the_seed_and_its_index_only():
    p = TrainParams(ppm=60.0)
    assert feeder_draw(p, 3, 17) == feeder_draw(p, 3, 17)
    assert feeder_draw(p, 3, 17) != feeder_draw(p, 3, 18)
    assert feeder_draw(p, 3, 17) != feeder_draw(p, 4, 17)
    seeds = {sheet_seeds(0, k)[1] for k in range(1000)}
    assert len(seeds) == 1000 and all(0 <= s < 2**63 for s in seeds)
    # the pitch is no part of a sheet's draws
    assert feeder_draw(p, 3, 17) == feeder_draw(p.with_pitch(gap_mm=5.0), 3, 17)


def _cols(ready, next_timing, own):
    n = len(ready)
    return {"sheet": np.arange(n), "ready_time_s": np.array(ready, float),
            "next_feeder_timing_mm": np.array(next_timing, float),
            "own_failure": np.array(own, dtype=object)}


def test_the_ready_state_rule_by_hand():
    """Pitch 330 mm at 500 mm/s: the nips have (330 - 280 - e_next) / 500 s to get ready,
    0.1 s on time.  Sheet 1 needs 0.5 s: sheet 2 is late (its own timing failure gives
    way to the cause); sheet 2's nips are ready in 0.08 s to spare, so sheet 3 is not late;
    sheet 3 never gets ready (its run failed): sheet 4 is late.  A margin of exactly 0 is
    in time (sheet 5 -> 6).  The first sheet meets ready nips."""
    s = TrainSchedule(train_params(gap_mm=33.0), L, V)
    cols = _cols(ready=[0.01, 0.5, 0.02, math.inf, 0.0, 0.096, 0.0],
                 next_timing=[0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0],
                 own=["", "", "timing", "engine", "not_registered", "", ""])
    out = apply_schedule(cols, s)
    # sheet 5's next sheet is 2 mm early: (330 - 280 - 2) / 500 = 0.096 s, its ready time
    np.testing.assert_allclose(out["ready_available_s"],
                               [0.1, 0.1, 0.1, 0.1, 0.1, 0.096, 0.1], atol=1e-15)
    np.testing.assert_allclose(out["ready_margin_s"][:3], [0.09, -0.4, 0.08], atol=1e-15)
    assert out["ready_margin_s"][3] == -math.inf and out["ready_margin_s"][5] == 0.0
    assert out["late"].tolist() == [False, False, True, False, True, False, False]
    assert out["failure"].tolist() == ["", "", "late", "engine", "late", "", ""]
    assert out["within_spec"].tolist() == [True, True, False, False, False, True, True]
    assert failure_counts(out["failure"]) == {"late": 2, "invalid": 0, "engine": 1,
                                              "not_registered": 0, "timing": 0}
    np.testing.assert_allclose(out["lead_due_s"], np.arange(7) * 330 / 500, atol=1e-15)


def test_a_shorter_pitch_only_adds_late_sheets():
    """The same sheets at 60 ppm and at 100 ppm: the late set grows, nothing else moves."""
    rng = np.random.default_rng(1)
    cols = _cols(rng.uniform(0, 0.06, 200), rng.normal(0, 0.2, 200),
                 rng.choice(["", "", "", "timing"], 200))
    a = apply_schedule(cols, TrainSchedule(train_params(ppm=60.0), L, V))
    b = apply_schedule(cols, TrainSchedule(train_params(ppm=100.0), L, V))
    assert not a["late"].any() and b["late"].sum() > 0
    assert np.all(b["late"] >= a["late"])
    same = ~b["late"]
    assert (a["failure"][same] == b["failure"][same]).all()


def test_a_config_sets_the_train_in_its_own_table(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text("ppm = 70\nk_y = 40.0\n[train]\nupstream_nip_mm = 120.0\n"
                 "[gains]\nq_y = 400.0\n")
    train, base = load_train_config(p)
    assert train == {"upstream_nip_mm": 120.0, "ppm": 70}
    assert base == {"k_y": 40.0, "q_y": 400.0}
    p.write_text("[train]\nupstream_nip = 120.0\n")
    with pytest.raises(ConfigError, match="did you mean 'upstream_nip_mm'"):
        load_train_config(p)
    p.write_text("kx = 1.0\n")
    with pytest.raises(ConfigError, match="unknown parameter 'kx'"):
        load_train_config(p)
