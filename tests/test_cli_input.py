"""What a user types: minus signs, bad and extreme values, settings the actuators rule out."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys

import pytest

from sheetsteer import ConfigError, on_the_fly_scenario, paper_scenario
from sheetsteer.cli import build_parser, main
from sheetsteer.cli.parser import _subcommands, _value_options, attach_negative_values
from sheetsteer.scenario import MAX_OUTPUT_ROWS


# --- minus signs ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv,attr,want", [
    (["sweep", "--n", "100", "--x0", "-20:20", "--y0", "-10:10", "--phi0", "-5:5"],
     "x0_range", "-20:20"),
    (["sweep", "--n", "100", "--x0", "-20:20", "--y0", "-10:10", "--phi0", "-5:5"],
     "phi0_range", "-5:5"),
    (["sweep", "--x0=-20:20"], "x0_range", "-20:20"),
    (["sweep", "--n", "3", "--vary", "y0_mm=-3:3", "--vary", "r_mm=-1:1"], "vary",
     ["y0_mm=-3:3", "r_mm=-1:1"]),
    (["sweep", "--process-speed", "500", "--timing-error", "-0.5:0.5"], "timing_error_range",
     "-0.5:0.5"),
    (["simulate", "--target", "-8,3,-2.5"], "target", "-8,3,-2.5"),
    (["simulate", "--x0", "-10"], "x0", -10.0),
    (["simulate", "--x0", "-1e1"], "x0", -10.0),  # not argparse's idea of a negative number
    (["simulate", "--y0", "-.5"], "y0", -0.5),
    (["simulate", "--rate", "-5"], "rate", -5.0),  # an optional value
    (["simulate", "--proc", "-5"], "process_speed", -5.0),  # an abbreviation
    (["robustness", "--factor", "x0_mm=-5,5", "--n", "2"], "factor", ["x0_mm=-5,5"]),
    (["export", "c", "ctl", "--x0", "-10"], "x0", -10.0),
    (["export", "c", "ctl", "--target", "-8,3,-2.5"], "target", "-8,3,-2.5"),
])
def test_values_may_start_with_a_minus(argv, attr, want):
    assert getattr(build_parser().parse_args(argv), attr) == want


def test_every_value_option_takes_a_negative_value():
    """The rule comes from the parser: no option of any subcommand is left out."""
    parser = build_parser()

    def walk(p, path=()):  # every subcommand, nested ones (export c) included
        for name, sub in _subcommands(p).items():
            yield (*path, name), sub
            yield from walk(sub, (*path, name))

    for path, sub in walk(parser):
        opts = _value_options(sub)
        assert opts or path[-1] in ("describe", "warmup") or _subcommands(sub), path
        for opt in opts:
            assert attach_negative_values(parser, [*path, opt, "-7:7"]) == [*path,
                                                                           f"{opt}=-7:7"]
    # not touched: options without a value, values without a minus, option-like tokens
    keep = ["simulate", "--quiet", "-5", "--x0", "3", "--y0", "--phi0", "--", "--x0", "-1"]
    assert attach_negative_values(parser, keep) == keep


def test_negative_ranges_reach_the_sweep(tmp_path, capsys):
    out = tmp_path / "neg.parquet"
    assert main(["sweep", "--n", "4", "--x0", "-20:-19", "--y0", "-10:-9", "--phi0", "-5:-4",
                 "--workers", "0", "--out", str(out), "--no-plots", "--quiet"]) == 0
    import pyarrow.parquet as pq

    t = pq.read_table(out)
    for col, (lo, hi) in (("x0_mm", (-20, -19)), ("y0_mm", (-10, -9)), ("phi0_deg", (-5, -4))):
        v = t.column(col).to_pylist()
        assert all(lo <= x <= hi for x in v), (col, v)


def test_negative_target_reaches_the_run(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["simulate", "--target", "-8,3,-2.5", "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    import json

    p = json.loads((out / "summary.json").read_text())["params"]
    assert (p["x_target_mm"], p["y_target_mm"], p["phi_target_deg"]) == (-8.0, 3.0, -2.5)


# --- bad and extreme values: one line, exit 2, nothing written -----------------------------
def run_bad(argv, tmp_path, capsys):
    """Run the CLI in-process; returns (exit code, stderr lines); checks nothing was written."""
    before = set(tmp_path.iterdir())
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert set(tmp_path.iterdir()) == before, "something was written"
    return rc, err


SIMULATE_BAD = [
    (["--t-end", "1e9"], "t_end_s"),
    (["--t-end", "0"], "t_end_s"),
    (["--t-end", "-1"], "t_end_s"),
    (["--t-end", "nan"], "--t-end"),
    (["--t-end", "2000"], "t_end_s"),  # just past the row budget at 1 ms
    (["--x0", "1e308"], "x0_mm"),
    (["--x0", "-1e308"], "x0_mm"),
    (["--y0", "1e-320"], None),  # tiny but fine: must run (checked below)
    (["--process-speed", "-500"], "--process-speed"),
    (["--process-speed", "0"], "--process-speed"),
    (["--process-speed", "1e9"], "process_speed_mm_s"),
    # the tiny speed made t_end_s (260 mm of travel / v) long: the message names the speed
    (["--process-speed", "1e-300"], "process_speed_mm_s = 1e-300 (use process_speed_mm_s >= 0.26"),
    (["--process-speed", "0.3", "--rate"], "process_speed_mm_s >= 0.52"),
    (["--target", "1,2"], "--target"),
    (["--target", "a,b,c"], "--target"),
    (["--target", "nan,0,0"], "x_target_mm"),
    (["--rate", "1e12"], "control_rate_hz"),
    (["--rate=-5"], "control_rate_hz"),
    (["--rate", "50"], "control_rate_hz"),
    (["--timing-error", "0.5"], "--timing-error"),
    (["--noise"], "sensor_noise"),
]


@pytest.mark.parametrize("argv,needle", [b for b in SIMULATE_BAD if b[1]])
def test_simulate_refuses_bad_values_in_one_line(argv, needle, tmp_path, capsys):
    out = tmp_path / "never"
    rc, err = run_bad(["simulate", *argv, "--out", str(out), "--quiet", "--no-figures"],
                      tmp_path, capsys)
    assert rc == 2 and len(err) == 1 and needle in err[0], (rc, err)


SWEEP_BAD = [
    (["--n", "5", "--seed", "-1"], "--seed"),
    (["--n", "0"], "n must be"),
    (["--n", "-5"], "--n"),
    (["--n", str(10**12)], "--n"),
    (["--n", "abc"], "--n"),
    (["--n", "5", "--chunk-size", "0"], "chunk_size"),
    (["--n", "5", "--chunk-size", "-3"], "chunk_size"),
    (["--n", "5", "--workers", "-1"], "workers"),
    (["--n", "5", "--workers", "100000"], "workers"),
    (["--n", "5", "--process-speed", "-500"], "--process-speed"),
    (["--n", "5", "--process-speed", "1500"], "process_speed_mm_s"),
    (["--n", "5", "--timing-error", "-1:1"], "--timing-error"),
    (["--n", "5", "--process-speed", "500", "--x0", "-1:1"], "x0_mm does not apply on the fly"),
    (["--n", "5", "--vary", "timing_error_mm=-1:1"], "--timing-error"),
    (["--n", "5", "--vary", "process_speed_mm_s=0:500"], "process_speed_mm_s"),
    (["--n", "5", "--x0", "-1:nan"], "--x0"),
    (["--n", "5", "--config", "MISSING.toml"], "not found"),
    (["--n", "5", "--vary", "t_end_s=1e9:2e9"], None),  # a range is checked per run
    (["--n", "5", "--out", ""], "--out"),
]


@pytest.mark.parametrize("argv,needle", [b for b in SWEEP_BAD if b[1]])
def test_sweep_refuses_bad_values_in_one_line(argv, needle, tmp_path, capsys):
    argv = [str(tmp_path / a) if a == "MISSING.toml" else a for a in argv]
    extra = ["--quiet", "--no-plots"] + ([] if "--workers" in argv else ["--workers", "0"])
    if "--out" not in argv:
        extra += ["--out", str(tmp_path / "never.parquet")]
    rc, err = run_bad(["sweep", *argv, *extra], tmp_path, capsys)
    assert rc == 2 and len(err) == 1 and needle in err[0], (rc, err)


def test_a_huge_t_end_range_gives_invalid_rows_not_a_crash(tmp_path, capsys):
    out = tmp_path / "t.parquet"
    # the table is complete (every row says why); the exit code says no run was valid
    assert main(["sweep", "--n", "3", "--vary", "t_end_s=1e9:2e9", "--workers", "0",
                 "--out", str(out), "--no-plots", "--quiet"]) == 2
    import pyarrow.parquet as pq

    t = pq.read_table(out)
    assert t.column("status").to_pylist() == ["invalid"] * 3
    assert all("t_end_s" in m for m in t.column("message").to_pylist())
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "every run was invalid" in err[0] and "t_end_s" in err[0]


@pytest.mark.parametrize("cell, code", [("3", 0), ("1e400", 2), ("nan", 2)])
def test_a_cases_file_of_one_column_gets_its_capture_map(cell, code, tmp_path, capsys):
    """One parameter column: the capture map drew the table's third column (the engine's
    name) and died with a traceback (exit 1), also on a good file. Now the map is that
    parameter against t_converged, and the exit code is the contract's: 0, or 2 with the
    one line that every run was invalid (the table whole, its row saying why)."""
    (tmp_path / "c.csv").write_text(f"x0_mm\n{cell}\n")
    out = tmp_path / "s" / "sweep.parquet"
    assert main(["sweep", "--cases", str(tmp_path / "c.csv"), "--workers", "0", "--out",
                 str(out), "--quiet"]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert not [ln for ln in err if "Traceback" in ln]
    assert code == 0 or (len(err) == 1 and "every run was invalid" in err[0]
                         and "x0_mm must be a finite number" in err[0]), err
    names = sorted(p.name for p in out.parent.iterdir())
    assert len(names) == 3 and "sweep.parquet" in names, names
    assert [n for n in names if "capture" in n and n.endswith(".png")], names


def test_plan_with_a_time_budget_below_the_shortest_horizon_is_one_line(capsys):
    assert main(["plan", "--t-end", "1e-7", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t_end_s = 1e-07 s" in err[0]


@pytest.mark.parametrize("argv,needle", [(["--n", "0"], "--n"), (["--seed", "-1"], "--seed"),
                                         (["--out", ""], "--out"),
                                         (["--n", str(10**9)], "--n")])
def test_robustness_refuses_bad_values_in_one_line(argv, needle, tmp_path, capsys):
    rc, err = run_bad(["robustness", "--out", str(tmp_path / "never"), *argv, "--quiet"],
                      tmp_path, capsys)
    assert rc == 2 and len(err) == 1 and needle in err[0], (rc, err)


def test_a_tiny_value_is_not_an_error(tmp_path, capsys):
    assert main(["simulate", "--y0", "1e-320", "--t-end", "0.05", "--out", str(tmp_path / "o"),
                 "--quiet", "--no-figures"]) == 0


def test_the_row_budget_is_the_limit_of_t_end():
    """t_end_s is refused exactly beyond MAX_OUTPUT_ROWS samples, and the message's bound
    is one that passes."""
    dt = paper_scenario().solver.sample_dt_s
    paper_scenario(t_end_s=MAX_OUTPUT_ROWS * dt)
    with pytest.raises(ConfigError, match="t_end_s") as exc:
        paper_scenario(t_end_s=1e9)
    bound = float(re.search(r"t_end_s <= ([0-9.e+]+) s", str(exc.value)).group(1))
    paper_scenario(t_end_s=bound)
    with pytest.raises(ConfigError, match="sample_dt_s"):
        paper_scenario(sample_dt_s=1e-9)  # the same budget, through the output step
    with pytest.raises(ConfigError, match="control_rate_hz"):
        paper_scenario(control_rate_hz=2e5)  # one row per control period: 2e6 rows in 10 s
    paper_scenario(control_rate_hz=1e5)


def test_a_huge_t_end_is_refused_in_the_library_too():
    """Not only the CLI: simulate() never gets to allocate the rows."""
    from sheetsteer import simulate

    with pytest.raises(ConfigError, match="t_end_s"):
        simulate(paper_scenario(t_end_s=1e9))


# --- settings the actuator limits rule out -------------------------------------------------
def _suggested(message: str, name: str) -> float:
    return float(re.search(rf"{name} (?:to )?[<>]= ([0-9.e+-]+)", message).group(1))


REST_TO_REST_REFUSED = [
    (dict(period_s=1e-6), ["period_s", "wheel_speed_limit_rad_s"], "period_s"),
    (dict(period_s=0.08), ["period_s", "wheel_accel_limit_rad_s2"], "period_s"),
    (dict(period_s=0.2, amplitude_mm=50.0), ["amplitude_mm", "wheel_speed_limit_rad_s"],
     "period_s"),
    (dict(x0_mm=-20.0, period_s=0.1), ["x0_mm", "wheel_speed_limit_rad_s"], "period_s"),
    (dict(wheel_speed_limit_rad_s=3.0), ["wheel_speed_limit_rad_s"], "period_s"),
    (dict(wheel_accel_limit_rad_s2=10.0), ["wheel_accel_limit_rad_s2"], "period_s"),
    (dict(r_mm=0.3), ["r_mm", "wheel_speed_limit_rad_s"], "period_s"),
]


@pytest.mark.parametrize("kw,names,fix", REST_TO_REST_REFUSED)
def test_a_reference_beyond_the_actuators_is_refused(kw, names, fix):
    with pytest.raises(ConfigError) as exc:
        paper_scenario(**kw)
    msg = str(exc.value)
    assert all(n in msg for n in names), msg
    # the message says what to do, and doing it is accepted
    paper_scenario(**{**kw, fix: _suggested(msg, fix) * 1.001})


ON_THE_FLY_REFUSED = [
    (1500.0, {}, ["process_speed_mm_s", "wheel_speed_limit_rad_s"], "process_speed_mm_s"),
    (900.0, dict(timing_error_mm=-5.0, y0_mm=0.0, phi0_deg=0.0),
     ["process_speed_mm_s", "timing correction", "wheel_speed_limit_rad_s"],
     "process_speed_mm_s"),
    (999.0, dict(timing_error_mm=1.06, y0_mm=0.0, phi0_deg=0.0),
     ["min_travel_mm", "wheel_accel_limit_rad_s2"], "min_travel_mm"),
]


@pytest.mark.parametrize("v,kw,names,fix", ON_THE_FLY_REFUSED)
def test_an_on_the_fly_reference_beyond_the_actuators_is_refused(v, kw, names, fix):
    with pytest.raises(ConfigError) as exc:
        on_the_fly_scenario(v, **kw)
    msg = str(exc.value)
    assert all(n in msg for n in names), msg
    if fix == "process_speed_mm_s":
        on_the_fly_scenario(_suggested(msg, fix) * 0.999, **kw)
    else:
        on_the_fly_scenario(v, **{**kw, fix: _suggested(msg, fix) * 1.001})


def test_defaults_the_paper_and_the_sweep_boxes_are_accepted():
    from sheetsteer.studies.robustness import REALISTIC_BASE

    paper_scenario()
    paper_scenario(**REALISTIC_BASE)
    for x, y, p in itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)):
        paper_scenario(x0_mm=x, y0_mm=y, phi0_deg=p, t_end_s=15.0)
    for y, p, dt in itertools.product((-5.0, 5.0), (-2.0, 2.0), (-0.5, 0.5)):
        on_the_fly_scenario(500.0, timing_error_mm=dt, y0_mm=y, phi0_deg=p)


def _sampled_peaks(ref, t_end, n=200_001):
    speed = accel = 0.0
    for k in range(n):
        v = ref.at(t_end * k / (n - 1))
        speed, accel = max(speed, abs(v[1])), max(accel, abs(v[2]))
    return speed, accel


@pytest.mark.parametrize("sc", [
    paper_scenario(), paper_scenario(x0_mm=20.0), paper_scenario(x0_mm=3.0, period_s=0.7),
    paper_scenario(x0_mm=0.0), on_the_fly_scenario(500.0, timing_error_mm=0.5),
    on_the_fly_scenario(700.0, timing_error_mm=-0.8, y0_mm=0.0, phi0_deg=0.0),
], ids=["paper", "x0=+20", "x0=3,T=0.7", "x0=0", "fly+0.5", "fly-0.8"])
def test_peak_demand_is_the_largest_value_the_reference_takes(sc):
    """peak_demand evaluates the reference where its extremes are: a dense sampling of the
    same reference over a period (or over the correction travel) finds no larger value."""
    ref = sc.reference_trajectory()
    speed, accel = ref.peak_demand()
    t_end = ref.travel / ref.speed if ref.speed > 0 else 2 * math.pi / ref.omega
    s_speed, s_accel = _sampled_peaks(ref, t_end)
    assert s_speed <= speed * (1 + 1e-12) and s_speed >= speed * (1 - 1e-8)
    assert s_accel <= accel * (1 + 1e-12) and s_accel >= accel * (1 - 1e-8)


def test_cli_names_the_impossible_parameter(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[reference]\nperiod_s = 1e-6\n")
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", "simulate", "--config",
                           str(cfg), "--out", str(out), "--quiet"], capture_output=True,
                          text=True)
    err = proc.stderr.strip()
    assert proc.returncode == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "period_s" in err and "wheel_speed_limit_rad_s" in err and not out.exists()


def test_noise_without_sampled_control_is_refused():
    """Noise acts only in the sampled-data loop: asked for without it, it would be ignored."""
    with pytest.raises(ConfigError, match="sensor_noise.*control_rate_hz"):
        paper_scenario(sensor_noise=True)
    paper_scenario(sensor_noise=True, control_rate_hz=2000.0)


def test_sweep_takes_the_sampled_loop_flags_of_simulate(tmp_path, capsys):
    """`sweep --rate --noise --plant compliant`, as `simulate` takes them: sampled runs on the
    compiled loop, the compliant plant creeps (slip > 0; the rigid plant has none), and
    each run meets its own sensor noise (its own seed column)."""
    import pyarrow.parquet as pq

    tables = {}
    for plant in ("rigid", "compliant"):
        out = tmp_path / f"{plant}.parquet"
        assert main(["sweep", "--n", "3", "--rate", "--noise", f"--plant={plant}",
                     "--vary", "t_end_s=0.2:0.2", "--workers", "0", "--out", str(out),
                     "--no-plots", "--quiet"]) == 0
        tables[plant] = pq.read_table(out).to_pydict()
    for t in tables.values():
        assert set(t["engine"]) == {"sampled-fast"}
        assert len(set(t["sensor_seed"])) == 3
    assert all(s > 1e-6 for s in tables["compliant"]["max_slip_mm"])  # mm of creep
    assert all(s == 0.0 for s in tables["rigid"]["max_slip_mm"])
    assert main(["sweep", "--n", "3", "--rate=-5", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "--rate must be > 0" in capsys.readouterr().err
    assert not (tmp_path / "x.parquet").exists()


def test_a_speed_reading_on_the_counts_tuning_is_hinted_not_t_end(tmp_path, capsys):
    """--encoder-speed window with obs_accel_sigma_rad_s2 = 20 (the default until it was
    measured worse than 1) ends the paper run at t = 9.998 s instead of 4.27 s, and at 15 s
    not at all: 'a longer --t-end' was the wrong advice; the README's is the default, 1."""
    from sheetsteer.cli.report import not_converged_hint

    edges = dict(control_rate_hz=2000.0, sensing="edges")
    assert "--t-end" in not_converged_hint(paper_scenario())
    assert "--t-end" in not_converged_hint(paper_scenario(**edges))  # counts: tuned
    hint = not_converged_hint(paper_scenario(**edges, encoder_speed="window",
                                             obs_accel_sigma_rad_s2=20.0))
    assert "obs_accel_sigma_rad_s2 = 1" in hint and "it is 20" in hint
    tuned = paper_scenario(**edges, encoder_speed="window")  # the default, 1
    assert "--t-end" in not_converged_hint(tuned)
    cfg = tmp_path / "q20.toml"
    cfg.write_text("[observer]\nobs_accel_sigma_rad_s2 = 20.0\n")
    assert main(["simulate", "--rate", "--sensing", "edges", "--encoder-speed", "edge_timing",
                 "--t-end", "0.05", "--out", str(tmp_path / "o"), "--quiet",
                 "--no-figures", "--config", str(cfg)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "encoder_speed = 'edge_timing'" in out[-1] and "obs_accel_sigma_rad_s2" in out[-1]


# --- a stranger's pass: where the messages pointed the wrong way -----------------------------
@pytest.mark.parametrize("argv,needle", [
    # unrecognized arguments name the subcommand's --help, not the top level's
    (["export", "c", "DIR", "--seed", "3"],  # export c takes --rate, --noise, --plant now
     "unrecognized arguments: --seed 3 (see: sheetsteer export c --help)"),
    (["simulate", "--bogus"], "unrecognized arguments: --bogus (see: sheetsteer simulate --help)"),
    (["sweep", "--n", "2", "extra"], "(see: sheetsteer sweep --help)"),
    # a file where a folder is needed: said so, not "File exists"
    (["plan", "--out", "AFILE/x.csv"], "--out AFILE/x.csv: AFILE is a file, not a folder"),
    (["describe", "--out", "AFILE/x.dot"], "--out AFILE/x.dot: AFILE is a file, not a folder"),
    (["sweep", "--n", "2", "--out", "AFILE/x.parquet"], "AFILE is a file, not a folder"),
    # an empty --out: not "--out . is a folder", and not silently standard output
    (["plan", "--out", ""], "--out must name a folder, got an empty string"),
    (["describe", "--out", ""], "--out must name a file, got an empty string"),
    # a config that is no regular file is not "not found"
    (["simulate", "--config", "/dev/null"], "config file /dev/null is not a regular file"),
])
def test_messages_point_the_right_way(argv, needle, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "AFILE").write_text("a file\n")
    rc, err = run_bad(argv, tmp_path, capsys)
    assert rc == 2 and len(err) == 1 and needle in err[0], (rc, err)


@pytest.mark.parametrize("text,needle", [
    ("[mechanism]\nr_m = 12\n", "c.toml (did you mean 'r_mm'?)"),
    ("[gains]\nk_xx = 1\n", "(did you mean 'k_x'?)"),
])
def test_an_unknown_key_in_a_table_gets_a_suggestion_from_that_table(text, needle, tmp_path):
    from sheetsteer import load_config

    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(tmp_path / "c.toml")
    assert needle in str(exc.value)


def _leaf_parsers(parser, name="sheetsteer"):
    subs = _subcommands(parser)
    if not subs:
        yield name, parser
    for k, sub in subs.items():
        yield from _leaf_parsers(sub, f"{name} {k}")


def test_every_command_and_option_has_a_help_text():
    """The CLI reference page is generated from the parser (sphinx-argparse): what it shows
    of an option is its help text, so none may be missing."""
    import argparse

    def walk(p, name="sheetsteer"):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for choice in a._choices_actions:  # the one-line help of each subcommand
                    assert choice.help, f"{name} {choice.dest} has no help"
                for k, sub in a.choices.items():
                    assert sub.description or k == "warmup", f"{name} {k}: no description"
                    yield from walk(sub, f"{name} {k}")
        yield name, p

    n = 0
    for name, parser in walk(build_parser()):
        for a in parser._actions:
            if a.option_strings or a.dest not in ("command", "export_kind"):
                assert a.help and a.help.strip() and a.help is not argparse.SUPPRESS, (
                    name, a.option_strings or a.dest)
                n += 1
    assert n > 100  # every option of every command was seen (simulate alone has 25)


#: a command line in the README: a fenced block's line (or an inline code span) that starts
#: with "sheetsteer ", with its indented continuation lines
_SYNOPSIS = re.compile(r"^(?:\$ )?(sheetsteer [^\n]*(?:\n[ \t]+[^\n]*)*)", re.MULTILINE)


def readme_command_lines(text: str) -> list[str]:
    """Every ``sheetsteer ...`` command line of a Markdown text: in fenced code blocks
    (each with its indented continuation lines) and in inline code spans."""
    lines = []
    for block in re.findall(r"```[^\n]*\n(.*?)```", text, re.DOTALL):
        lines += _SYNOPSIS.findall(block)
    prose = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
    lines += re.findall(r"`(sheetsteer [^`]*)`", prose)
    return lines


def unknown_options(text: str, parser) -> list[tuple[str, str]]:
    """(command, option) for every option a command line of ``text`` names that its command
    does not have (options after a ``#`` comment are prose, and are not read)."""
    bad = []
    for line in readme_command_lines(text):
        words = " ".join(part.split("#", 1)[0] for part in line.splitlines()).split()
        p, name = parser, "sheetsteer"
        for w in words[1:]:
            subs = _subcommands(p)
            if w not in subs:
                break
            p, name = subs[w], f"{name} {w}"
        known = {o for a in p._actions for o in a.option_strings}
        for opt in re.findall(r"(?<![\w-])--[a-z][\w-]*", " ".join(words)):
            if opt not in known:
                bad.append((name, opt))
    return bad


def test_the_readme_names_only_options_that_exist():
    """The README's command tour (and every `sheetsteer ...` it quotes) names only options
    its command has: a renamed or removed option cannot linger in the front page."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    lines = readme_command_lines(readme)
    named = {line.split()[1] for line in lines if len(line.split()) > 1}
    assert named >= set(_subcommands(build_parser())), "a command missing from the README"
    assert unknown_options(readme, build_parser()) == []


def test_the_readme_check_has_teeth():
    text = ("Run\n\n```text\nsheetsteer sweep --n N --x0 LO:HI\n    --bogus 3  # --not-read\n"
            "sheetsteer export c --out DIR --kind plant\n```\n\nand `sheetsteer plan --nope`.")
    assert unknown_options(text, build_parser()) == [
        ("sheetsteer sweep", "--bogus"), ("sheetsteer export c", "--kind"),
        ("sheetsteer plan", "--nope")]


# --- Ctrl-C while the package loads -----------------------------------------------------------
class _InterruptImport:
    """A finder that raises KeyboardInterrupt when asked for one module."""

    def __init__(self, name: str):
        self.name = name

    def find_spec(self, name, path=None, target=None):
        if name == self.name:
            raise KeyboardInterrupt
        return None


def _console_entry():
    from importlib.metadata import entry_points

    (ep,) = entry_points(group="console_scripts", name="sheetsteer")
    return ep


def test_ctrl_c_while_the_cli_loads_is_one_line_and_exit_130(monkeypatch, capsys):
    """The console command's entry catches a Ctrl-C raised by the import of the package
    (NumPy, numba: the first ~0.4 s of any command), as cli.main does later."""
    from sheetsteer import cli

    entry = _console_entry().load()  # what the installed `sheetsteer` script calls
    assert "sheetsteer" not in _console_entry().module.split(".")  # loads no sheetsteer
    monkeypatch.delitem(sys.modules, "sheetsteer.cli")
    monkeypatch.setattr(sys, "meta_path", [_InterruptImport("sheetsteer.cli"), *sys.meta_path])
    assert entry() == cli.EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "sheetsteer: interrupted\n"


#: a child's preamble: a real SIGINT, sent by the process to itself when the import of
#: ``sheetsteer.scenario`` begins (timing-independent).  Python's own Ctrl-C handler is
#: put back first: a child started from a background job (``cmd &`` in a script) inherits
#: SIGINT ignored, and the signal would then never arrive
SIGINT_DURING_IMPORT = (
    "import os, signal, sys\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "class F:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == 'sheetsteer.scenario':\n"
    "            os.kill(os.getpid(), signal.SIGINT)\n"
    "sys.meta_path.insert(0, F())\n"
)


def test_a_real_sigint_during_the_import_is_one_line_and_exit_130():
    """A real SIGINT, sent by the process to itself while ``sheetsteer.scenario`` is being
    imported (timing-independent), through the console entry: exit 130, no traceback."""
    code = (
        SIGINT_DURING_IMPORT +
        "from importlib.metadata import entry_points\n"
        "(ep,) = entry_points(group='console_scripts', name='sheetsteer')\n"
        "sys.argv = ['sheetsteer', 'describe']\n"
        "sys.exit(ep.load()())\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "sheetsteer: interrupted\n"
    assert proc.stdout == ""


def test_ctrl_c_during_a_library_import_stays_a_keyboardinterrupt():
    """``import sheetsteer`` in a library user's program is not turned into an exit."""
    code = (
        SIGINT_DURING_IMPORT +
        "try:\n"
        "    import sheetsteer\n"
        "except KeyboardInterrupt:\n"
        "    print('caught')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout == "caught\n", proc.stderr
