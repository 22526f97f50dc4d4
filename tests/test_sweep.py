"""Sweeps: seeded cases, bit-identical tables, resume after a kill, Dask with a lost worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import cloudpickle
import numpy as np
import pyarrow.parquet as pq
import pytest

from sheetsteer.studies.sweep import (
    ChunkTask,
    make_cases,
    read_cases_csv,
    run_chunk,
    sweep,
)

BASE = {"t_end_s": 8.0}  # the box converges by 4.8 s; 8 s keeps the tests quick


def test_uniform_cases_depend_only_on_seed_and_run_index():
    a = make_cases(10, 42, {"x0_mm": (-20, 20), "y0_mm": (-10, 10)})
    b = make_cases(4, 42, {"x0_mm": (-20, 20), "y0_mm": (-10, 10)})
    assert np.array_equal(a["x0_mm"][:4], b["x0_mm"]) and np.array_equal(a["y0_mm"][:4],
                                                                          b["y0_mm"])
    c = make_cases(10, 43, {"x0_mm": (-20, 20), "y0_mm": (-10, 10)})
    assert not np.array_equal(a["x0_mm"], c["x0_mm"])
    assert a["x0_mm"].min() >= -20 and a["x0_mm"].max() <= 20


def test_latin_hypercube_is_stratified():
    n = 16
    cases = make_cases(n, 1, {"y0_mm": (0.0, 16.0), "phi0_deg": (0.0, 16.0)}, sampling="lhs")
    for k in ("y0_mm", "phi0_deg"):
        bins = np.floor(cases[k]).astype(int)
        assert sorted(bins.tolist()) == list(range(n))  # one sample per stratum


def test_bad_sweep_inputs_name_themselves(tmp_path):
    from sheetsteer import ConfigError

    with pytest.raises(ConfigError, match="n must be"):
        make_cases(0, 1, {"x0_mm": (0, 1)})
    with pytest.raises(ConfigError, match="bogus"):
        make_cases(3, 1, {"bogus": (0, 1)})
    with pytest.raises(ConfigError, match="sampling"):
        make_cases(3, 1, {"x0_mm": (0, 1)}, sampling="sobol")
    with pytest.raises(ConfigError, match="chunk_size"):
        sweep(3, out=tmp_path / "a.parquet", chunk_size=0, workers=0)
    assert not list(tmp_path.iterdir())  # nothing written


def test_tasks_survive_a_cloudpickle_round_trip(tmp_path):
    fn = cloudpickle.loads(cloudpickle.dumps(run_chunk))
    assert fn is run_chunk  # importable: pickled by reference
    cases = make_cases(2, 5, {"x0_mm": (-5, 5)})
    task = ChunkTask(0, cases, dict(BASE), str(tmp_path), 5)
    back = cloudpickle.loads(cloudpickle.dumps(task))
    rep = fn(back)
    assert rep.n_runs == 2 and pq.read_table(rep.path).num_rows == 2


def test_one_bad_case_does_not_abort_the_sweep(tmp_path):
    csv = tmp_path / "cases.csv"
    csv.write_text("x0_mm,y0_mm\n-10,5\n500,0\n3,-2\n")
    res = sweep(cases_csv=csv, base=BASE, out=tmp_path / "t.parquet", workers=0)
    status = res.table.column("status").to_pylist()
    assert status == ["ok", "invalid", "ok"]
    msg = res.table.column("message").to_pylist()[1]
    assert "x0_mm" in msg and "off the" in msg


def test_cases_csv_errors(tmp_path):
    from sheetsteer import ConfigError

    bad = tmp_path / "b.csv"
    bad.write_text("x0_mm,nonsense\n1,2\n")
    with pytest.raises(ConfigError, match="nonsense"):
        read_cases_csv(bad)
    with pytest.raises(ConfigError, match="not found"):
        read_cases_csv(tmp_path / "missing.csv")
    # a misspelt column gets the parameter it was meant to be, as a config key does
    for header, meant in (("x0_mm,y0_m", "y0_mm"), ("run_idd,x0_mm", "run_id"),
                          ("x0_mm,timing_eror_mm", "timing_error_mm")):
        bad.write_text(header + "\n1,2\n")
        with pytest.raises(ConfigError) as info:
            read_cases_csv(bad)
        assert str(info.value).endswith(f"(did you mean {meant!r}?)"), info.value
        assert "\n" not in str(info.value)
    bad.write_text("x0_mm,zzzzzzzz\n1,2\n")  # nothing close: no guess
    with pytest.raises(ConfigError) as info:
        read_cases_csv(bad)
    assert "did you mean" not in str(info.value)


@pytest.mark.parametrize("text,needle", [
    # found by tests/test_fuzz_config.py: pyarrow's KeyError ('Field "run_id" exists 2
    # times in schema') came through as a traceback
    ("run_id,run_id\n", "column 'run_id' appears twice"),
    ("y0_mm,phi0_deg,y0_mm\n1,2,3\n", "column 'y0_mm' appears twice"),
    # found by the same: pyarrow quotes the row it cannot read, a quoted line break and
    # all, so the message ran over two lines
    ('aligned_phi_deg,x0_mm\n",0\n0,0\n', "is not a valid CSV"),
    # found by the same (a RuntimeWarning of the int64 cast): run_id inf, 1e300 or -1 was
    # taken, and a sampled sweep's sensor seed then died in a traceback
    ("run_id,y0_mm\ninf,1\n", "run_id in"),
    ("run_id,y0_mm\n1e300,1\n", "integers >= 0, got 1e+300"),
    ("run_id,y0_mm\n-1,1\n", "integers >= 0, got -1"),
    ("run_id,y0_mm\n,1\n", "got nan"),
])
def test_a_cases_csv_the_fuzzer_broke_is_one_line(tmp_path, text, needle):
    from sheetsteer import ConfigError

    bad = tmp_path / "b.csv"
    bad.write_text(text)
    with pytest.raises(ConfigError) as info:
        read_cases_csv(bad)
    assert needle in str(info.value) and "\n" not in str(info.value), info.value


def test_an_unknown_sweep_range_gets_a_suggestion():
    from sheetsteer import ConfigError

    with pytest.raises(ConfigError, match=r"'phi0_dg'.*\(did you mean 'phi0_deg'\?\)$"):
        make_cases(3, 1, {"phi0_dg": (0, 1)})


@pytest.fixture(scope="module")
def reference_table(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref.parquet"
    return sweep(60, seed=11, base=BASE, out=out, workers=0, chunk_size=60).table


def test_table_is_bit_identical_across_chunk_sizes(reference_table, tmp_path):
    t = sweep(60, seed=11, base=BASE, out=tmp_path / "c7.parquet", workers=0,
              chunk_size=7).table
    assert t.equals(reference_table)
    assert t.num_rows == 60 and t.column("run_id").to_pylist() == list(range(60))
    assert set(t.column_names) >= {
        "run_id", "x0_mm", "y0_mm", "phi0_deg", "status", "converged", "t_converged_s",
        "final_x_mm", "final_y_mm", "final_phi_deg", "max_abs_steering_deg",
        "max_abs_delta_mm_s", "switch_count"}
    assert all(t.column("converged").to_pylist())


def test_table_is_bit_identical_with_two_local_workers(reference_table, tmp_path):
    res = sweep(60, seed=11, base=BASE, out=tmp_path / "w2.parquet", workers=2, chunk_size=9)
    assert res.workers == 2
    assert res.table.equals(reference_table)


def test_resume_after_a_kill_skips_written_chunks(reference_table, tmp_path):
    out = tmp_path / "k.parquet"
    parts = tmp_path / "k.parquet.parts"
    cmd = [sys.executable, "-m", "sheetsteer.cli", "sweep", "--n", "60", "--seed", "11",
           "--out", str(out), "--workers", "0", "--chunk-size", "6", "--quiet", "--no-plots",
           "--config", str(_base_toml(tmp_path))]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("chunk-*.parquet"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = len(list(parts.glob("chunk-*.parquet")))
    assert 3 <= written < 10, written
    assert not out.exists()
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"resumed: {written} chunk(s) kept" in done.stdout or "resumed:" in done.stdout
    assert done.stdout.strip().splitlines()[-1].endswith("runs/s")
    t = pq.read_table(out)
    assert t.num_rows == 60 and len(set(t.column("run_id").to_pylist())) == 60
    assert t.equals(reference_table)


def _base_toml(tmp_path):
    p = tmp_path / "base.toml"
    p.write_text("t_end_s = 8.0\n")
    return p


def test_resume_refuses_a_different_sweep(tmp_path):
    from sheetsteer import ConfigError

    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"
    parts.mkdir()
    (parts / "manifest.json").write_text('{"other": 1}')
    with pytest.raises(ConfigError, match="different sweep"):
        sweep(5, seed=1, base=BASE, out=out, workers=0, resume=True)


@pytest.mark.slow
def test_dask_local_cluster_survives_a_killed_worker(reference_table, tmp_path):
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        out = tmp_path / "d.parquet"
        parts = tmp_path / "d.parquet.parts"
        result = {}

        def go():
            result["res"] = sweep(60, seed=11, base=BASE, out=out,
                                  scheduler=cluster.scheduler_address, chunk_size=3)

        th = threading.Thread(target=go)
        th.start()
        deadline = time.time() + 120
        while time.time() < deadline and len(list(parts.glob("chunk-*.parquet"))) < 2:
            time.sleep(0.05)
        with Client(cluster.scheduler_address) as client:
            pids = client.run(os.getpid)
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)  # the nanny restarts it; its tasks are redone
        th.join(timeout=300)
        assert not th.is_alive()
        res = result["res"]
        assert res.table.num_rows == 60
        assert res.table.equals(reference_table)


def test_cli_sweep_bad_input_is_one_line(tmp_path):
    for argv, needle in ((["--n", "0"], "n must be"), (["--n", "5", "--x0", "a:b"], "--x0"),
                         (["--n", "5", "--vary", "bogus=1:2"], "bogus"),
                         (["--n", "5", "--chunk-size", "0"], "chunk_size"),
                         (["--n", "5", "--y0", "3:1"], "--y0")):
        out = tmp_path / "never.parquet"
        proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "sweep", *argv,
                               "--out", str(out), "--workers", "0", "--quiet"],
                              capture_output=True, text=True)
        assert proc.returncode == 2, (argv, proc.stderr)
        err = proc.stderr.strip()
        assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1
        assert not out.exists() and not (tmp_path / "never.parquet.parts").exists()


# --- on the fly from the command line ------------------------------------------------------
def test_cli_on_the_fly_sweep_converges_where_simulate_does(tmp_path):
    """`sweep --process-speed 500` sets up each run as `simulate --process-speed` does, over
    the on-the-fly box (y0, phi0, timing error), and reports converged as simulate does."""
    from sheetsteer import on_the_fly_scenario, simulate
    from sheetsteer.cli import main
    from sheetsteer.studies.sweep import ON_THE_FLY_RANGES

    out = tmp_path / "otf.parquet"
    assert main(["sweep", "--process-speed", "500", "--n", "6", "--seed", "3", "--workers", "0",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    t = pq.read_table(out)
    assert "x0_mm" not in t.column_names  # not the rest-to-rest box
    assert set(ON_THE_FLY_RANGES) <= set(t.column_names)
    for name, (lo, hi) in ON_THE_FLY_RANGES.items():
        assert all(lo <= v <= hi for v in t.column(name).to_pylist())
    assert t.column("engine").to_pylist() == ["fast"] * 6
    for row in t.to_pylist():
        sc = on_the_fly_scenario(500.0, timing_error_mm=row["timing_error_mm"],
                                 y0_mm=row["y0_mm"], phi0_deg=row["phi0_deg"])
        s = simulate(sc).summary()
        assert s["converged"] is True  # the cases simulate converges on...
        assert row["converged"] is True, row  # ...converge in the sweep too
        assert row["t_converged_s"] == pytest.approx(s["t_converged_s"], abs=2e-3)


def test_cli_on_the_fly_sweep_takes_ranges_with_a_minus(tmp_path):
    from sheetsteer.cli import main

    out = tmp_path / "otf2.parquet"
    assert main(["sweep", "--process-speed", "500", "--n", "3", "--y0", "-5:-4",
                 "--phi0", "-2:-1", "--timing-error", "-0.5:-0.4", "--workers", "0",
                 "--out", str(out), "--no-plots", "--quiet"]) == 0
    t = pq.read_table(out)
    assert all(-0.5 <= v <= -0.4 for v in t.column("timing_error_mm").to_pylist())
    assert all(t.column("converged").to_pylist())


@pytest.mark.parametrize("extra", [[], ["--process-speed", "500"]])
def test_vary_t_end_is_not_fixed_by_the_default(tmp_path, extra):
    """The sweep's default t_end_s is a default: sweeping it is not 'fixed in base'."""
    from sheetsteer.cli import main

    out = tmp_path / "te.parquet"
    lo, hi = (0.45, 0.5) if extra else (6.0, 7.0)
    assert main(["sweep", "--n", "3", "--vary", f"t_end_s={lo}:{hi}", *extra,
                 "--workers", "0", "--out", str(out), "--no-plots", "--quiet"]) == 0
    t = pq.read_table(out)
    assert all(lo <= v <= hi for v in t.column("t_end_s").to_pylist())
    assert t.column("status").to_pylist() == ["ok"] * 3


def test_a_t_end_the_user_fixed_is_still_both_swept_and_fixed(tmp_path):
    from sheetsteer import ConfigError

    with pytest.raises(ConfigError, match="both swept and fixed"):
        sweep(3, ranges={"t_end_s": (5.0, 6.0)}, base={"t_end_s": 8.0},
              out=tmp_path / "x.parquet", workers=0)


def test_library_on_the_fly_sweep_uses_the_on_the_fly_box(tmp_path):
    res = sweep(2, seed=1, base={"process_speed_mm_s": 500.0}, out=tmp_path / "l.parquet",
                workers=0)
    assert {"y0_mm", "phi0_deg", "timing_error_mm"} <= set(res.table.column_names)
    assert all(res.table.column("converged").to_pylist())


# --- Ctrl-C ----------------------------------------------------------------------------------
def _interrupt_after_chunks(cmd, parts, n_chunks, new_session=False):
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=new_session)
    deadline = time.time() + 180
    while time.time() < deadline and len(list(parts.glob("chunk-*.parquet"))) < n_chunks:
        time.sleep(0.05)
    if new_session:  # as a terminal does: the whole foreground group, workers too
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


def test_ctrl_c_keeps_the_chunks_and_says_resume(reference_table, tmp_path):
    """Ctrl-C halfway through `sweep --out DIR`: exit 130, one line naming the chunks kept
    in DIR; --resume finishes the same table, with the plots, into DIR."""
    folder = tmp_path / "c"
    parts = folder / "sweep.parquet.parts"
    cmd = [sys.executable, "-m", "sheetsteer.cli", "sweep", "--n", "60", "--seed", "11",
           "--out", str(folder), "--workers", "0", "--chunk-size", "3", "--quiet",
           "--config", str(_base_toml(tmp_path))]
    rc, _, err = _interrupt_after_chunks(cmd, parts, 2)
    assert rc == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and "--resume" in lines[0], err
    assert str(parts) in lines[0]
    assert [p.name for p in folder.iterdir()] == ["sweep.parquet.parts"]  # no table, no plot
    assert sorted(p.name for p in parts.iterdir() if not p.name.startswith("chunk-")) == [
        "manifest.json"]  # no half-written chunk
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["capture.png", "final_errors.png",
                                                        "sweep.parquet"]
    assert pq.read_table(folder / "sweep.parquet").equals(reference_table)


@pytest.mark.slow
def test_ctrl_c_on_local_workers_is_one_line(tmp_path):
    out = tmp_path / "d.parquet"
    parts = tmp_path / "d.parquet.parts"
    cmd = [sys.executable, "-m", "sheetsteer.cli", "sweep", "--n", "400", "--out", str(out),
           "--workers", "2", "--chunk-size", "10", "--quiet", "--no-plots"]
    rc, _, err = _interrupt_after_chunks(cmd, parts, 2, new_session=True)
    assert rc == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--resume" in lines[0] and "Traceback" not in err, err
    assert not out.exists()


def test_a_failure_before_any_chunk_leaves_nothing(tmp_path):
    from sheetsteer import ConfigError

    out = tmp_path / "s.parquet"
    with pytest.raises(ConfigError, match="scheduler"):
        sweep(3, base=BASE, out=out, scheduler="tcp://127.0.0.1:9")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("address", ["nonsense", "", "foo://x:1", "tcp://:abc"])
def test_a_scheduler_that_is_no_address_is_one_line_and_nothing_written(tmp_path, address):
    # Dask raises ValueError (not OSError) for an address without a port or with an unknown
    # scheme; that was a traceback with exit 1 instead of exit 2 naming --scheduler
    out = tmp_path / "sw"
    r = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "sweep", "--n", "2",
                        "--scheduler", address, "--no-plots", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0] and repr(address) in lines[0], lines
    assert not out.exists()


# --- sensor seeds of sampled-data sweeps ------------------------------------------------------
NOISY = {"control_rate_hz": 2000.0, "sensor_noise": True, "t_end_s": 0.3}


def test_each_sampled_run_meets_its_own_noise_whatever_the_chunking_and_workers(tmp_path):
    """The bug: every run used the base sensor seed, so equal cases gave equal rows."""
    from sheetsteer.scenario import scenario_from_params
    from sheetsteer.simulate import run_metrics
    from sheetsteer.studies.sweep import run_sensor_seed

    csv = tmp_path / "same.csv"
    csv.write_text("x0_mm,y0_mm\n" + "5,-3\n" * 4)
    a = sweep(cases_csv=csv, seed=7, base=NOISY, out=tmp_path / "a.parquet", workers=0,
              chunk_size=4).table
    b = sweep(cases_csv=csv, seed=7, base=NOISY, out=tmp_path / "b.parquet", workers=0,
              chunk_size=1).table
    w2 = sweep(cases_csv=csv, seed=7, base=NOISY, out=tmp_path / "w.parquet", workers=2,
               chunk_size=1)
    assert w2.workers == 2  # forked local workers
    for t in (b, w2.table):  # chunking and workers change nothing (repr: NaN == NaN)
        assert repr(t.to_pylist()) == repr(a.to_pylist())
    seeds = a.column("sensor_seed").to_pylist()
    assert seeds == [run_sensor_seed(7, i) for i in range(4)] and len(set(seeds)) == 4
    assert all(0 <= s < 2**63 for s in seeds)
    # four runs of one case with their own noise end at four different poses (the noise on
    # x is 1 um per sample; the same draws would give the same float, bit for bit)
    assert len(set(a.column("final_y_mm").to_pylist())) == 4
    # and each row is the run simulate gives with its seed
    row = a.slice(2, 1).to_pylist()[0]
    m = run_metrics(scenario_from_params({**NOISY, "x0_mm": 5.0, "y0_mm": -3.0,
                                          "sensor_seed": seeds[2]}))
    assert m.final_y_mm == row["final_y_mm"] and m.final_phi_deg == row["final_phi_deg"]
    # another sweep seed, or a base sensor seed, moves every run's noise
    c = sweep(cases_csv=csv, seed=8, base=NOISY, out=tmp_path / "c.parquet", workers=0).table
    d = sweep(cases_csv=csv, seed=7, base={**NOISY, "sensor_seed": 1},
              out=tmp_path / "d.parquet", workers=0).table
    for t in (c, d):
        assert not set(t.column("sensor_seed").to_pylist()) & set(seeds)


def test_a_continuous_sweep_has_no_sensor_seed_column(reference_table):
    assert "sensor_seed" not in reference_table.column_names


# --- sensing "edges" --------------------------------------------------------------------------
EDGES = {**NOISY, "sensing": "edges", "t_end_s": 0.5}


def test_sweep_on_estimates_rows_carry_the_estimation_keys(tmp_path):
    """``sweep --sensing edges``: each row has the summary's estimation figures, equal to the
    run simulate gives with the row's sensor seed; the table does not depend on the worker
    count or the chunking; the summary reports them; an ideal sweep leaves them null."""
    from sheetsteer.cli import main
    from sheetsteer.result import ESTIMATION_KEYS
    from sheetsteer.scenario import scenario_from_params
    from sheetsteer.simulate import simulate

    a = sweep(4, seed=5, base=EDGES, out=tmp_path / "a.parquet", workers=0)
    w2 = sweep(4, seed=5, base=EDGES, out=tmp_path / "w.parquet", workers=2, chunk_size=1)
    assert w2.workers == 2
    assert repr(w2.table.to_pylist()) == repr(a.table.to_pylist())
    rows = a.table.to_pylist()
    assert all(r["status"] == "ok" and r["engine"] == "sampled-fast" for r in rows)
    r = rows[1]
    params = {k: r[k] for k in ("x0_mm", "y0_mm", "phi0_deg")}
    s = simulate(scenario_from_params({**EDGES, **params,
                                       "sensor_seed": r["sensor_seed"]})).summary()
    for k in ESTIMATION_KEYS:
        assert r[k] == s[k]
    assert 0.0 < r["estimation_rms_y_mm"] <= r["estimation_max_y_mm"]
    est = a.summary["estimation"]["estimation_rms_y_mm"]
    assert est["max"] == max(x["estimation_rms_y_mm"] for x in rows)
    ideal = sweep(2, seed=5, base=NOISY, out=tmp_path / "i.parquet", workers=0)
    assert all(x[k] is None for x in ideal.table.to_pylist() for k in ESTIMATION_KEYS)
    assert "estimation" not in ideal.summary
    assert main(["sweep", "--n", "2", "--rate", "--noise", "--sensing", "edges", "--vary",
                 "t_end_s=0.2:0.2", "--out", str(tmp_path / "c.parquet"), "--workers", "0",
                 "--quiet", "--no-plots"]) == 0
    t = pq.read_table(tmp_path / "c.parquet")
    assert all(x["estimation_rms_y_mm"] > 0 for x in t.to_pylist())


def test_a_cases_table_sets_an_integer_parameter(tmp_path):
    """A case table holds floats: an integral value of an integer parameter (the encoder
    counts) is passed as an int, a fractional one is refused naming the parameter."""
    from sheetsteer.studies.sweep import as_parameter

    assert as_parameter("encoder_counts_per_rev", 4096.0) == 4096
    assert isinstance(as_parameter("encoder_counts_per_rev", 4096.0), int)
    assert as_parameter("edge_pixel_um", 10.0) == 10.0
    assert isinstance(as_parameter("edge_pixel_um", 10.0), float)
    csv = tmp_path / "enc.csv"
    csv.write_text("encoder_counts_per_rev\n4096\n1024.5\n")
    rows = sweep(cases_csv=csv, base={**NOISY, "t_end_s": 0.05}, out=tmp_path / "e.parquet",
                 workers=0).table.to_pylist()
    assert rows[0]["status"] == "ok"
    assert rows[1]["status"] == "invalid" and "encoder_counts_per_rev" in rows[1]["message"]


# --- resume: the seed, and a sweep that finished ----------------------------------------------
def _stop_after_first_chunk(done, total, elapsed):
    raise KeyboardInterrupt  # as a Ctrl-C between chunks would


def test_resume_refuses_chunks_of_another_seed(tmp_path):
    """A cases file's cases do not depend on the seed, but each sampled run's noise does:
    chunks of seed 0 must not be finished with seed 1 (the manifest had no seed)."""
    from sheetsteer import ConfigError

    cases = tmp_path / "cases.csv"
    cases.write_text("x0_mm,y0_mm,phi0_deg\n-5,2,1\n4,-3,-1\n1,1,0.5\n-2,0,2\n")
    out = tmp_path / "s.parquet"
    kw = dict(cases_csv=cases, base=NOISY, out=out, workers=0, chunk_size=2)
    with pytest.raises(KeyboardInterrupt):
        sweep(seed=0, progress=_stop_after_first_chunk, **kw)
    assert len(list((tmp_path / "s.parquet.parts").glob("chunk-*.parquet"))) == 1
    with pytest.raises(ConfigError, match="different sweep.*seed"):
        sweep(seed=1, resume=True, **kw)
    res = sweep(seed=0, resume=True, **kw)
    assert (res.chunks_skipped, res.chunks_run) == (1, 1)
    fresh = sweep(seed=0, **{**kw, "out": tmp_path / "fresh.parquet"}).table
    # the runs stop before they converge (t_end 0.3 s): NaN != NaN, so compare as text
    assert res.table.schema == fresh.schema
    assert repr(res.table.to_pylist()) == repr(fresh.to_pylist())


def test_resume_of_a_finished_sweep_runs_nothing(tmp_path):
    """After a sweep that finished (its chunks removed, e.g. its plots cut short by Ctrl-C),
    --resume takes its table as it is; another seed, or a CSV table, runs again."""
    out = tmp_path / "f.parquet"
    first = sweep(6, seed=3, base=BASE, out=out, workers=0, chunk_size=4)
    assert not (tmp_path / "f.parquet.parts").exists()
    calls = []
    again = sweep(6, seed=3, base=BASE, out=out, workers=0, chunk_size=4, resume=True,
                  progress=lambda *a: calls.append(a))
    assert calls == [] and again.chunks_run == 0 and again.chunks_skipped == 2
    assert again.table.equals(first.table) and again.summary == first.summary
    other = sweep(6, seed=4, base=BASE, out=out, workers=0, chunk_size=4, resume=True)
    assert other.chunks_run == 2 and not other.table.equals(first.table)
    csv = tmp_path / "f.csv"
    sweep(6, seed=3, base=BASE, out=csv, fmt="csv", workers=0, chunk_size=4)
    assert sweep(6, seed=3, base=BASE, out=csv, fmt="csv", workers=0, chunk_size=4,
                 resume=True).chunks_run == 2


def test_cli_resume_of_a_finished_sweep_says_none_ran(tmp_path, capsys):
    from sheetsteer.cli import main

    argv = ["sweep", "--n", "4", "--seed", "2", "--out", str(tmp_path / "c.parquet"),
            "--workers", "0", "--quiet", "--no-plots", "--config", str(_base_toml(tmp_path))]
    assert main(argv) == 0
    assert capsys.readouterr().out.strip().endswith("runs/s")
    assert main(argv + ["--resume"]) == 0
    out = capsys.readouterr().out
    assert "every run was on disk already: none run now" in out and "inf" not in out
