"""The throughput study: its ppm levels, the yield's bound, max_ppm on hand-made sheets,
and each level equal to a train run at that ppm on the same sheets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.scenario import ConfigError
from sheetsteer.studies.throughput import (
    levels_of,
    parse_ppm_range,
    speed_result,
    throughput_study,
)
from sheetsteer.studies.train import run_train
from sheetsteer.studies.train_path import train_params
from sheetsteer.studies.train_summary import yield_lower_bound


@pytest.mark.parametrize("text, want", [("20:80", (20, 80)), ("20.5:80.9", (21, 80)),
                                        ("60:60", (60, 60))])
def test_ppm_ranges(text, want):
    assert parse_ppm_range(text) == want


@pytest.mark.parametrize("text", ["80:20", "0:10", "-5:10", "a:b", "20", "1:inf", "20.2:20.8",
                                  "1:20000"])
def test_bad_ppm_ranges_are_refused(text):
    with pytest.raises(ConfigError, match="--max-ppm"):
        parse_ppm_range(text)


def test_the_lower_bound_is_clopper_pearsons():
    """Against scipy's exact binomial interval (two-sided 90 % = one-sided 95 %) and the
    closed form (1 - 0.95)^(1/n) for n of n."""
    from scipy.stats import binomtest

    for k, n in ((2997, 3000), (2999, 3000), (10, 40), (1, 5)):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.90, method="exact")
        assert yield_lower_bound(k, n) == pytest.approx(ci.low, rel=1e-9)
    assert yield_lower_bound(3000, 3000) == pytest.approx(0.05 ** (1 / 3000), rel=1e-12)
    assert yield_lower_bound(3000, 3000) > 0.999 > yield_lower_bound(2999, 3000)
    assert yield_lower_bound(0, 10) == 0.0


def test_max_ppm_on_hand_made_sheets():
    """1,000 sheets at 500 mm/s, all within spec on their own, each ready 36 ms after the
    nips open but sheet 500 at 45 ms, none early or late: the nips have
    (60 * 500 / ppm - 280) / 500 s.  That is 46.1 ms at 99 ppm (every sheet in time), 40 ms
    at 100 (sheet 501 late: 999 of 1,000, 99.9 %, still the target), 34.1 ms at 101 (every
    sheet after the first late); at 102 ppm the sheets would overlap (60 * 500 / 297 =
    101.01)."""
    n = 1000
    ready = np.full(n, 0.036)
    ready[500] = 0.045
    cols = {"sheet": np.arange(n), "ready_time_s": ready,
            "next_feeder_timing_mm": np.zeros(n), "own_failure": np.full(n, "", dtype=object)}
    rows = levels_of(cols, train_params(ppm=60.0), 297.0, 500.0, range(97, 103))
    by = {r["ppm"]: r for r in rows}
    assert by[98]["yield"] == by[99]["yield"] == 1.0 and by[100]["yield"] == 0.999
    assert by[100]["failures"]["late"] == 1 and by[101]["failures"]["late"] == n - 1
    assert by[101]["feasible"] and not by[102]["feasible"] and by[102]["yield"] is None
    assert by[99]["ready_margin_min_s"] == pytest.approx((30000 / 99 - 280) / 500 - 0.045)
    e = speed_result(rows, cols, 500.0, 297.0)
    assert e["max_ppm"] == 100 and e["monotone"]
    assert e["max_ppm_lower_bound"] is None  # 1,000 sheets cannot bound 99.9 % at 95 %
    assert e["limited_by"] == "late sheets (the nips' ready time)"
    cols["own_failure"][:2] = "timing"  # 99.8 % on their own: no level reaches the target
    e = speed_result(levels_of(cols, train_params(ppm=60.0), 297.0, 500.0, range(97, 103)),
                     cols, 500.0, 297.0)
    assert e["max_ppm"] is None and "own failures" in e["limited_by"]


def test_each_level_is_the_train_at_that_ppm(tmp_path):
    """The study's yield and failures at 95 ppm equal a 95 ppm train's on the same seed."""
    # today's law: its sheets may end steered, so the slow servo makes some late at 95 ppm
    base = {"control_rate_hz": 2000.0, "sensor_noise": True, "steer_servo": 10.0,
            "fly_law": "paper"}
    train = train_params(ppm=60.0, feeder_lateral_dist="uniform", feeder_lateral_mm=2.0)
    r = throughput_study([500.0], (90, 101), train=train, base=base, n=30, seed=4,
                         out_dir=tmp_path / "tp", workers=0, figures=False)
    e = r["speeds"][0]
    lv = {x["ppm"]: x for x in e["levels"]}
    t = run_train(30, train=train.with_pitch(ppm=95.0),
                  base={**base, "process_speed_mm_s": 500.0}, seed=4,
                  out_dir=tmp_path / "t", workers=0, figures=False)
    assert lv[95]["yield"] == t.summary["yield"]
    assert lv[95]["failures"] == t.summary["failures"]
    assert lv[95]["failures"]["late"] > 0  # the level is one where the pitch matters
    assert e["monotone"] and math.isfinite(e["ready_time_max_s"])
    assert [x["yield"] for x in e["levels"]] == sorted((x["yield"] for x in e["levels"]),
                                                       reverse=True)
