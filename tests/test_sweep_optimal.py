"""Sweeps on the optimal reference: each row carries its distance to optimal (issue 9, item 4).

Facts checked, and their tolerances:

* a row's ``t_optimal_s`` is the optimum of its own maneuver, planned here
  independently from the initial guess (``plan``): 1e-6 relative, the
  planner's tolerance (the row's plan was found the same way, in the sweep's
  process);
* ``optimality`` = t_converged / t_optimal_s, to rounding (1e-12), and equal to
  the full result's summary (the same engine, recorded): the same rule, so 1e-12;
* the paper case's optimum is the issue's T* = 0.10 s (3 %);
* the summary's p50 / p95 over a hand-made table, a miss counting as inf.
"""

from __future__ import annotations

import math

import pyarrow as pa
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.planning import plan
from sheetsteer.result import METRIC_COLUMNS
from sheetsteer.simulate import run_metrics
from sheetsteer.studies.sweep import run_case, sweep
from sheetsteer.studies.sweep_summary import format_summary, summarize

OPTIMAL = {"t_end_s": 0.5, "reference": "optimal"}


@pytest.fixture(scope="module")
def optimal_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "optimal.parquet"
    return sweep(3, seed=1, base=OPTIMAL, out=out, workers=0)


def test_rows_carry_the_distance_to_their_own_optimum(optimal_sweep):
    for col in ("t_optimal_s", "travel_optimal_mm", "optimality"):
        assert col in METRIC_COLUMNS and col in optimal_sweep.table.column_names
    rows = optimal_sweep.table.to_pylist()
    for row in rows:
        sc = paper_scenario(x0_mm=row["x0_mm"], y0_mm=row["y0_mm"], phi0_deg=row["phi0_deg"],
                            **OPTIMAL)
        cold = plan(sc, skew_limit_deg=max(4.0, abs(row["phi0_deg"])))
        assert row["t_optimal_s"] == pytest.approx(cold.T_s, rel=1e-6)
        assert row["converged"]
        assert row["optimality"] == pytest.approx(row["t_converged_s"] / row["t_optimal_s"],
                                                  rel=1e-12)
        assert 1.0 < row["optimality"] < 2.0  # no run beats its optimum; the box's p95 is < 2
        assert row["travel_optimal_mm"] is None  # rest to rest: a null
        s = simulate(sc).summary()
        assert row["optimality"] == pytest.approx(s["optimality"], rel=1e-12)


def test_sweep_summary_reports_the_optimality(optimal_sweep):
    o = optimal_sweep.summary["optimality"]
    ratios = sorted(optimal_sweep.table.column("optimality").to_pylist())
    assert o["n"] == 3 and o["p50"] == ratios[1] and o["max"] == ratios[2] == o["p95"]
    assert "optimality p50 / p95 / max" in format_summary(optimal_sweep.summary)


def test_summary_counts_a_miss_as_infinitely_far():
    n = 5
    cols = {c: [0.0] * n for c in ("t_converged_s", "max_abs_steering_deg", "switch_count")}
    table = pa.table({
        "status": ["ok"] * n, "converged": [True, True, True, False, True], **cols,
        "t_optimal_s": [0.1, 0.1, 0.1, 0.1, None],  # the last run was not planned
        "optimality": [1.2, 1.1, 1.4, None, None]})
    o = summarize(table)["optimality"]
    # over the 4 planned runs 1.1, 1.2, 1.4, inf: the median's "higher" rank is 1.4
    assert o["n"] == 4 and o["p50"] == 1.4 and o["p95"] == math.inf == o["max"]
    table = table.set_column(table.column_names.index("t_optimal_s"), "t_optimal_s",
                             pa.array([None] * n, pa.float64()))
    assert "optimality" not in summarize(table)


def test_paper_reference_plans_only_when_asked():
    sc = paper_scenario(t_end_s=5.0)
    m = run_metrics(sc)
    assert m.t_optimal_s is None and m.optimality is None and m.converged
    m = run_metrics(sc, optimality=True)
    assert m.t_optimal_s == pytest.approx(0.10, rel=0.03)  # the T*
    assert m.optimality == pytest.approx(m.t_converged_s / m.t_optimal_s, rel=1e-12)
    assert m.optimality > 30  # the sinusoid: about 4 s against 0.1 s


def test_sampled_loop_rows_carry_the_optimality():
    row = run_case({**OPTIMAL, "control_rate_hz": 2000.0, "sensor_noise": True},
                   {"x0_mm": -10.0, "y0_mm": 10.0, "phi0_deg": 4.0}, 0)
    assert row["engine"] == "sampled-fast" and row["converged"]
    assert row["t_optimal_s"] == pytest.approx(0.1007, rel=1e-3)
    assert 1.0 < row["optimality"] <= 2.0  # the target on the 2 kHz noisy loop


def test_an_infeasible_plan_is_a_row_not_a_crash():
    row = run_case({"t_end_s": 0.05, "reference": "optimal"}, {"x0_mm": -10.0}, 0)
    assert row["status"] == "infeasible" and not row["converged"]
    assert "time budget" in row["message"]
    assert row["optimality"] is None


def test_cli_sweep_reference_and_optimality_flags(tmp_path, capsys):
    import pyarrow.csv as pacsv

    from sheetsteer.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text('t_end_s = 0.5\nreference = "paper"\n')
    out = tmp_path / "s.csv"
    # the flag wins over the config; a CSV table keeps the new columns
    assert main(["sweep", "--n", "2", "--seed", "1", "--config", str(cfg), "--reference",
                 "optimal", "--workers", "0", "--out", str(out), "--no-plots", "--quiet"]) == 0
    t = pacsv.read_csv(out).to_pylist()
    assert all(r["converged"] and 1.0 < r["optimality"] < 2.0 for r in t)
    assert "optimality p50" in capsys.readouterr().out
    cfg.write_text("t_end_s = 5.0\n")
    assert main(["sweep", "--n", "1", "--seed", "1", "--config", str(cfg), "--optimality",
                 "--workers", "0", "--out", str(out), "--no-plots", "--quiet"]) == 0
    (row,) = pacsv.read_csv(out).to_pylist()
    assert row["t_optimal_s"] > 0 and row["optimality"] > 10  # the paper's sinusoid
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--n", "1", "--reference", "best", "--out", str(out)])
    assert exc.value.code == 2


def test_optimal_table_is_identical_across_chunk_sizes(optimal_sweep, tmp_path):
    again = sweep(3, seed=1, base=OPTIMAL, out=tmp_path / "b.parquet", workers=0, chunk_size=1)
    assert again.table.equals(optimal_sweep.table)
    paper = sweep(2, seed=1, base={"t_end_s": 5.0}, out=tmp_path / "p.parquet", workers=0)
    assert paper.table.column("optimality").null_count == 2  # not planned: nulls
    assert paper.table.equals(sweep(2, seed=1, base={"t_end_s": 5.0}, chunk_size=1,
                                    out=tmp_path / "q.parquet", workers=0).table)
