"""``sheetsteer train``: its options and its handler (thin: parse, call the library, print).

``sheetsteer train --sheets N --ppm P`` runs one train (:func:`sheetsteer.studies.train.
run_train`); ``sheetsteer train --max-ppm LO:HI`` the throughput study
(:func:`sheetsteer.studies.throughput.throughput_study`).  :func:`register` adds the
command to the ``sheetsteer`` parser; the command line calls ``args.run(args)``.

Bad input is one line on stderr and exit 2, before anything is written; Ctrl-C is one
line and exit 130, the finished chunks kept for ``--resume``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from sheetsteer.cli.animate import (
    animate_after,
    animate_option,
    check_animate,
    parse_sheets,
    train_track,
)
from sheetsteer.cli.exits import EXIT_INTERRUPTED, EXIT_OK
from sheetsteer.cli.outputs import check_out_dir
from sheetsteer.cli.params import scenario_params
from sheetsteer.cli.parser import (
    config_options,
    finite,
    loop_options,
    quiet_options,
    reference_options,
    sensing_options,
)
from sheetsteer.scenario import ConfigError

#: the scenario parameters a sheet's window sets itself (refused in a train's base)
PER_SHEET = ("x0_mm", "y0_mm", "phi0_deg", "x_target_mm", "y_target_mm", "phi_target_deg",
             "t_end_s", "sensor_seed")
#: default sheets: a train's, and a throughput study's per speed
DEFAULT_TRAIN_SHEETS, DEFAULT_STUDY_SHEETS = 1000, 3000


def register(sub) -> argparse.ArgumentParser:
    """Add ``train`` to the subparsers ``sub``; its ``run`` default is :func:`cmd_train`."""
    from sheetsteer.studies.train_path import DISTRIBUTIONS

    t = sub.add_parser(
        "train", parents=[
            config_options("TOML file: any scenario parameter, and the train's in a [train] "
                           "table (the flags win over it)"),
            reference_options(), loop_options(" (each sheet; a train runs on the compiled "
                                              "sampled loop, 2000 Hz when not given)"),
            sensing_options(), quiet_options(),
            animate_option("sheets 0..2 of the train (simulated again)")],
        help="a train of sheets through the nips, or the highest ppm within spec",
        description="Run a train of sheets at a pitch (--ppm or --gap-mm), each registered "
        "on the fly between the feeder and the transfer nip, and write sheets.parquet, "
        "summary.json and figures to --out; or, with --max-ppm LO:HI, find the highest "
        "pages per minute whose yield within spec is >= 99.9 % at each --process-speed "
        "(throughput.json, throughput.png).")
    t.add_argument("--sheets", type=int, metavar="N",
                   help=f"sheets in the train (default {DEFAULT_TRAIN_SHEETS}; with --max-ppm "
                   f"per speed, default {DEFAULT_STUDY_SHEETS})")
    t.add_argument("--ppm", type=finite, metavar="P",
                   help="pages per minute: the pitch is 60 v / P")
    t.add_argument("--gap-mm", type=finite, metavar="MM",
                   help="the gap between sheets [mm] (instead of --ppm)")
    t.add_argument("--max-ppm", metavar="LO:HI",
                   help="the throughput study: the highest whole ppm in LO..HI with yield "
                   ">= 99.9 %% within spec")
    t.add_argument("--process-speed", default=None, metavar="MM_S[,MM_S...]",
                   help="process speed [mm/s] (default: the config's process_speed_mm_s, "
                   "else 500); with --max-ppm several, e.g. 420,500,600, one curve each")
    t.add_argument("--seed", type=int, default=0, metavar="S",
                   help="the train's seed: sheet k's draws and noise come from [S, k]")
    t.add_argument("--upstream-nip", type=finite, metavar="MM",
                   help="feeder nip's distance upstream of the steerable nips (default 150)")
    t.add_argument("--transfer-nip", type=finite, metavar="MM",
                   help="transfer nip's distance downstream (default 280)")
    for flag, unit, default in (("--feeder-lateral", "MM", 0.3), ("--feeder-skew", "DEG", 0.15),
                                ("--feeder-timing", "MM", 0.15)):
        t.add_argument(flag, type=finite, metavar=unit,
                       help=f"spread of the feeder's {flag[9:]} error: its standard deviation "
                       f"(normal) or half-width (uniform) (default {default})")
    t.add_argument("--feeder-law", choices=DISTRIBUTIONS, default=None,
                   help="law of all three feeder errors (default normal; each can be set in "
                   "--config's [train] table)")
    t.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default ./train-out, with --max-ppm ./throughput-out)")
    t.add_argument("--workers", type=int, metavar="K",
                   help="local worker processes (default: all cores; 0 or 1: in this process)")
    t.add_argument("--chunk-size", type=int, default=None, metavar="C",
                   help="sheets per task (default 50)")
    t.add_argument("--scheduler", metavar="ADDR", help="address of a running Dask scheduler")
    t.add_argument("--resume", action="store_true",
                   help="keep the chunks of sheets an interrupted run already wrote")
    t.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    t.set_defaults(run=cmd_train)
    return t


def _speeds(text: str) -> list[float]:
    try:
        speeds = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--process-speed must be MM_S or MM_S,MM_S,..., got {text!r}"
                          ) from None
    for v in speeds:
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"--process-speed must be a finite speed > 0 mm/s (each of a "
                              f"list), got {text!r}")
    return speeds


def _check_int(flag: str, v: int | None, lo: int, hi: int | None = None) -> None:
    if v is None:
        return
    if v < lo or (hi is not None and v > hi):
        bound = f">= {lo}" if hi is None else f"{lo}..{hi}"
        raise ConfigError(f"{flag} must be an integer {bound}, got {v}")


def train_inputs(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """(train parameters, scenario base) from the flags and ``--config`` (flags win)."""
    from sheetsteer.studies.train_path import load_train_config

    train: dict[str, Any] = {}
    base: dict[str, Any] = {}
    if args.config:
        train, base = load_train_config(args.config)
    for key in PER_SHEET:
        if key in base:
            raise ConfigError(f"{key} is set for each sheet by the train (its feeder errors, "
                              "the path and --seed): remove it from --config")
    for flag, key in (("upstream_nip", "upstream_nip_mm"), ("transfer_nip", "transfer_nip_mm"),
                      ("feeder_lateral", "feeder_lateral_mm"), ("feeder_skew", "feeder_skew_deg"),
                      ("feeder_timing", "feeder_timing_mm")):
        v = getattr(args, flag)
        if v is not None:
            train[key] = v
    if args.feeder_law is not None:
        for name in ("lateral", "skew", "timing"):
            train[f"feeder_{name}_dist"] = args.feeder_law
    if args.ppm is not None or args.gap_mm is not None:  # the flags win over the config's
        train.pop("ppm", None)
        train.pop("gap_mm", None)
    if args.ppm is not None and args.gap_mm is not None:
        raise ConfigError("give the pitch by --ppm or by --gap-mm, not both")
    if args.ppm is not None:
        train["ppm"] = args.ppm
    if args.gap_mm is not None:
        train["gap_mm"] = args.gap_mm
    # the scenario's own flags through the CLI's one map (the config was read above with
    # its [train] table; the speeds are the train's own list)
    flags = argparse.Namespace(**{**vars(args), "config": None, "process_speed": None})
    base = scenario_params(flags, base=base)
    base.setdefault("control_rate_hz", 2000.0)
    return train, base


def cmd_train(args: argparse.Namespace) -> int:
    """Run ``sheetsteer train``; returns the exit code (ConfigError propagates: exit 2)."""
    from sheetsteer.studies.train_path import train_params
    from sheetsteer.studies.train_sheets import DEFAULT_CHUNK_SIZE, MAX_SHEETS

    _check_int("--seed", args.seed, 0)
    _check_int("--sheets", args.sheets, 1, MAX_SHEETS)
    _check_int("--workers", args.workers, 0)
    _check_int("--chunk-size", args.chunk_size, 1)
    train_kw, base = train_inputs(args)
    config_speed = base.pop("process_speed_mm_s", 500.0)
    speeds = _speeds(args.process_speed) if args.process_speed is not None else [config_speed]
    chunk = DEFAULT_CHUNK_SIZE if args.chunk_size is None else args.chunk_size
    if args.max_ppm is not None:
        if args.animate is not None:
            raise ConfigError("--animate draws one train: not with --max-ppm")
        if "ppm" in train_kw or "gap_mm" in train_kw:
            raise ConfigError("--max-ppm finds the pitch: give no --ppm or --gap-mm with it (nor "
                              "ppm or gap_mm in --config)")
        return _study(args, speeds, train_kw, base, chunk)
    if len(speeds) > 1:
        raise ConfigError("a train runs at one --process-speed; several are for --max-ppm")
    if "ppm" not in train_kw and "gap_mm" not in train_kw:
        raise ConfigError("give the pitch: --ppm P (pages per minute) or --gap-mm MM "
                          "(or --max-ppm LO:HI to find the highest ppm)")
    from sheetsteer.studies.train import run_train
    from sheetsteer.studies.train_sheets import check_train, train_base
    from sheetsteer.studies.train_summary import summary_rows
    from sheetsteer.ui.console import RunsProgress, key_value_table, print_table

    base["process_speed_mm_s"] = speeds[0]
    train = train_params(**train_kw)
    check_train(train_base(base), train)  # every input is checked before anything is written
    out = check_out_dir(args.out or "train-out")
    check_animate(args)
    n = DEFAULT_TRAIN_SHEETS if args.sheets is None else args.sheets
    progress = RunsProgress("train", enabled=not args.quiet)
    parts = out / "sheets.parquet.parts"
    try:
        res = run_train(n, train=train, base=base, seed=args.seed, out_dir=out,
                        workers=args.workers, chunk_size=chunk, scheduler=args.scheduler,
                        resume=args.resume, progress=progress, figures=not args.no_figures)
    except KeyboardInterrupt:
        progress.close()
        return _interrupted(parts, "rerun with --resume to go on from there")
    progress.close()
    sch = res.schedule
    print(f"sheetsteer train: {n} sheets at {speeds[0]:g} mm/s, {sch.ppm:.4g} ppm (pitch "
          f"{sch.pitch_mm:.1f} mm, gap {sch.gap_mm:.1f} mm), steering window "
          f"{sch.path.window_mm:g} mm, seed {args.seed}")
    print_table(key_value_table(summary_rows(res.summary)))
    figs = "" if args.no_figures else ", errors.png, histograms.png, ready_margins.png"
    print(f"  wrote {out}/sheets.parquet, summary.json{figs}")
    _run_line(res.run)
    if args.animate is not None:
        animate_after(args, lambda check: train_track(train, base, args.seed,
                                                      parse_sheets(None, n), args, check),
                      f"the train's files are in {out}")
    return EXIT_OK


def _run_line(run) -> None:
    if run.chunks_skipped:
        print(f"  resumed: {run.chunks_skipped} chunk(s) kept, {run.chunks_run} run now")
    if run.chunks_run:
        print(f"  compile/cache load {run.compile_s:.2f} s, worker start-up "
              f"{run.startup_s:.2f} s; {run.sheets_per_s:.1f} sheets/s")
    else:
        print("  every sheet was on disk already: none run now")


def _interrupted(parts_dirs, what: str) -> int:
    dirs = [parts_dirs] if isinstance(parts_dirs, Path) else list(parts_dirs)
    kept = sum(len(list(d.glob("chunk-*.parquet"))) for d in dirs if d.is_dir())
    if kept:
        msg = f"{kept} chunk(s) of sheets are kept; {what}"
    else:
        msg = "no chunk of sheets finished; nothing was written"
    sys.stderr.write(f"sheetsteer: interrupted: {msg}\n")
    return EXIT_INTERRUPTED


def _study(args, speeds, train_kw, base, chunk) -> int:
    from sheetsteer.studies.throughput import (
        DEFAULT_SHEETS,
        parse_ppm_range,
        throughput_study,
    )
    from sheetsteer.studies.train_path import train_params
    from sheetsteer.studies.train_sheets import check_train, train_base
    from sheetsteer.ui.console import RunsProgress, columns_table, print_table

    lo, hi = parse_ppm_range(args.max_ppm)
    train = train_params(ppm=float(lo), **train_kw)
    for v in speeds:  # every speed checked before any sheet runs
        check_train(train_base({**base, "process_speed_mm_s": v}), train, pitch=False)
    out = check_out_dir(args.out or "throughput-out")
    n = DEFAULT_SHEETS if args.sheets is None else args.sheets
    progress = RunsProgress("speed", enabled=not args.quiet)

    def on_speed(text: str) -> None:
        progress.label = text

    try:
        res = throughput_study(speeds, (lo, hi), train=train, base=base, n=n, seed=args.seed,
                               out_dir=out, workers=args.workers, chunk_size=chunk,
                               scheduler=args.scheduler, resume=args.resume,
                               progress=progress, on_speed=on_speed,
                               figures=not args.no_figures)
    except KeyboardInterrupt:
        progress.close()
        return _interrupted([out / f"speed-{v:g}" / "sheets.parquet.parts" for v in speeds],
                            "the speeds finished keep their tables: rerun with --resume")
    progress.close()
    print(f"sheetsteer train --max-ppm {lo}:{hi}: {n} sheets per speed, seed {args.seed}, "
          f"target yield {res['target_yield']:.1%}")
    rows = []
    for e in res["speeds"]:
        best = e["max_ppm"]
        at = next((r for r in e["levels"] if r["ppm"] == best), None)
        rows.append([f"{e['process_speed_mm_s']:g}", "none" if best is None else str(best),
                     "n/a" if at is None else f"{at['yield']:.4%}",
                     "none" if e["max_ppm_lower_bound"] is None
                     else str(e["max_ppm_lower_bound"]),
                     f"{e['zero_gap_ppm']:.1f}", "yes" if e["monotone"] else "NO",
                     e["limited_by"]])
    print_table(columns_table([("speed [mm/s]", "right"), ("max ppm", "right"),
                               ("yield there", "right"), ("max ppm (95 % bound)", "right"),
                               ("zero-gap ppm", "right"), ("monotone", "left"),
                               ("limited by", "left")], rows))
    figs = "" if args.no_figures else ", throughput.png"
    print(f"  wrote {out}/throughput.json{figs} and speed-*/sheets.parquet")
    return EXIT_OK


__all__ = ["cmd_train", "register"]
