"""The fast (numba) engine against the reference engine, caching, and the CLI flag."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.model.state import S


def assert_engines_agree(sc):
    """Final positions within 1 um, skew within 1e-4 deg, switch times within 1e-4 s,
    the same mode sequence (the fast-engine issue's tolerances)."""
    ref = simulate(sc, engine="reference")
    fast = simulate(sc, engine="fast")
    assert fast.engine == "fast" and ref.engine == "reference"
    assert [m for m, _, _ in fast.mode_intervals()] == [m for m, _, _ in ref.mode_intervals()]
    assert [j.edge for j in fast.hybrid.jumps] == [j.edge for j in ref.hybrid.jumps]
    for a, b in zip(fast.hybrid.jumps, ref.hybrid.jumps, strict=True):
        assert abs(a.t - b.t) <= 1e-4
    xf, xr = fast.x[-1], ref.x[-1]
    assert abs(xf[S.X] - xr[S.X]) <= 1e-3 and abs(xf[S.Y] - xr[S.Y]) <= 1e-3
    assert abs(math.degrees(xf[S.PHI] - xr[S.PHI])) <= 1e-4
    sf, sr = fast.summary(), ref.summary()
    assert sf["converged"] == sr["converged"]
    assert abs(sf["max_abs_steering_deg"] - sr["max_abs_steering_deg"]) <= 1e-3
    return fast, ref


def test_paper_scenario_engines_agree():
    fast, _ = assert_engines_agree(paper_scenario())
    assert fast.summary()["converged"]


def _sample(n, seed):
    rng = np.random.default_rng(seed)
    return [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-10, 10, n),
                                               rng.uniform(-5, 5, n)])]


@pytest.mark.parametrize("x0,y0,phi0", _sample(6, 7) + [(20.0, -10.0, 5.0), (0.0, 0.0, 0.0)])
def test_box_sample_engines_agree(x0, y0, phi0):
    assert_engines_agree(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, t_end_s=15.0))


@pytest.mark.slow
@pytest.mark.parametrize("x0,y0,phi0", _sample(24, 99))
def test_box_sample_engines_agree_more(x0, y0, phi0):
    assert_engines_agree(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, t_end_s=15.0))


def test_fast_engine_stops_like_reference_on_max_jumps():
    sc = paper_scenario(max_jumps=3)
    fast = simulate(sc, engine="fast")
    ref = simulate(sc, engine="reference")
    assert fast.termination is ref.termination
    assert len(fast.hybrid.jumps) == len(ref.hybrid.jumps) == 3


def test_unknown_engine_is_rejected():
    from sheetsteer import ConfigError

    with pytest.raises(ConfigError, match="engine"):
        simulate(paper_scenario(), engine="turbo")


def _run(code, env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=600)


WARM = ("from sheetsteer.engines import fast; s = fast.warmup(); "
        "print('CACHE', fast.CACHE_ENABLED)")


def test_import_does_not_compile():
    proc = _run("import sheetsteer, sheetsteer.engines.fast as f; print(f._KERNEL is None)", {})
    assert proc.returncode == 0 and proc.stdout.strip() == "True", proc.stderr


def test_cache_honours_numba_cache_dir(tmp_path):
    cache = tmp_path / "numba-cache"
    proc = _run(WARM, {"NUMBA_CACHE_DIR": str(cache)})
    assert proc.returncode == 0, proc.stderr
    assert "CACHE True" in proc.stdout
    assert any(p.suffix in (".nbi", ".nbc") for p in cache.rglob("*"))


def test_unwritable_cache_falls_back_to_memory(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    # a cache folder below a regular file cannot be created, even by root
    proc = _run(WARM, {"NUMBA_CACHE_DIR": str(blocker / "cache")})
    assert proc.returncode == 0, proc.stderr
    assert "CACHE False" in proc.stdout


def test_cli_engine_flag_and_warmup(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--engine",
                           "reference", "--t-end", "0.3", "--out", str(out), "--quiet",
                           "--no-figures"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "engine reference" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "warmup"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "fast engine ready" in proc.stdout


def test_exact_tail_of_q4_matches_the_integrated_run():
    """q4's final hold by the exact solution of its linearization (issue 8, item 3).

    The rows it writes and the final state agree with the same run integrated by
    DOPRI5 to the end (plumbing), and with the reference engine's own integration
    (scipy's RK45 simulator) at the same sample times; the metrics are unchanged.
    """
    from sheetsteer.engines import fast
    from sheetsteer.problem import Problem

    sc = paper_scenario(t_end_s=15.0)  # a box run's length
    pb = Problem.from_scenario(sc)
    run1 = fast.run(pb, record=True, exact_tail=True)
    run0 = fast.run(pb, record=True, exact_tail=False)
    sol1, sol0 = run1.solution, run0.solution
    m1 = {**run1.rows._asdict(), **run1.figures}
    m0 = {**run0.rows._asdict(), **run0.figures}
    t_tail = m1["t_exact_tail"]
    assert 3.0 < t_tail < 10.0 and m1["n_steps"] < m0["n_steps"] - 100
    assert m0["t_exact_tail"] == -1.0
    np.testing.assert_array_equal(sol1.t, sol0.t)
    tail = sol1.t > t_tail
    assert tail.sum() > 9000  # the rows of the last 9 s come from the exact tail
    for k, tol in ((S.X, 1e-7), (S.Y, 1e-7), (S.PHI, 1e-9), (S.THETA1_DOT, 1e-7),
                   (S.THETA2_DOT, 1e-7), (S.PHI1, 1e-12), (S.PHI2, 1e-12)):
        assert np.abs(sol1.x[tail, k] - sol0.x[tail, k]).max() <= tol, k
    ref = simulate(sc, engine="reference")
    common, i1, i2 = np.intersect1d(np.round(sol1.t[tail], 9), np.round(ref.t, 9),
                                    return_indices=True)
    assert len(common) > 9000
    xf, xr = sol1.x[tail][i1], ref.x[i2]
    assert np.abs(xf[:, S.X] - xr[:, S.X]).max() <= 1e-6
    assert np.abs(xf[:, S.Y] - xr[:, S.Y]).max() <= 1e-6
    assert np.degrees(np.abs(xf[:, S.PHI] - xr[:, S.PHI])).max() <= 1e-6
    for key in ("t_converged", "max_abs_steer_rad", "max_abs_delta", "n_rows", "n_jumps"):
        assert m1[key] == pytest.approx(m0[key], rel=1e-9, abs=1e-12), key
    # the sweep's path (no rows) stops looking at samples once none can change a metric
    run2 = fast.run(pb, record=False)
    assert run2.solution is None
    m2 = {**run2.rows._asdict(), **run2.figures}
    assert 0 < m2["n_tail_rows"] < 2000
    for key in ("t_converged", "max_abs_steer_rad", "max_abs_delta", "n_rows"):
        assert m2[key] == pytest.approx(m0[key], rel=1e-9, abs=1e-12), key
    np.testing.assert_allclose(run2.x_end, run0.x_end, rtol=0, atol=1e-7)
