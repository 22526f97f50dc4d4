"""``sheetsteer sweep``: N maneuvers (Monte Carlo or a cases CSV) into a metrics table.

``--out DIR`` gets ``sweep.parquet`` (or ``sweep.csv``), ``capture.png`` and
``final_errors.png``; an interrupted sweep keeps its chunks in
``DIR/sweep.parquet.parts`` for ``--resume``.  The old ``--out X.parquet`` (or
``X.csv``) still writes that table with ``X_capture.png`` and
``X_final_errors.png`` beside it.
"""

from __future__ import annotations

import argparse
import sys

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_BAD_INPUT, EXIT_OK, Interrupted
from sheetsteer.cli.outputs import made_folders, out_target
from sheetsteer.cli.params import scenario_params
from sheetsteer.scenario import TIMING_ERROR_KEY, ConfigError

#: the range flags of the box of initial errors: argparse dest -> (flag, parameter, help)
BOX_FLAGS = {
    "x0_range": ("--x0", "x0_mm", "range of x0_mm [mm] (default -20:20, not on the fly)"),
    "y0_range": ("--y0", "y0_mm", "range of y0_mm [mm] (default -10:10, on the fly -5:5)"),
    "phi0_range": ("--phi0", "phi0_deg", "range of phi0_deg [deg] (default -5:5, on the fly "
                   "-2:2)"),
    "timing_error_range": ("--timing-error", TIMING_ERROR_KEY,
                           "on the fly: range of the timing error [mm] (default -0.5:0.5)"),
}
#: the plots written beside the table
PLOTS = ("capture.png", "final_errors.png")


def register(sub) -> None:
    """Add ``sweep`` to the subcommands ``sub``."""
    w = sub.add_parser(
        "sweep", help="run N maneuvers (Monte Carlo) and write a metrics table",
        description="Run N maneuvers with initial errors (and any parameter) drawn from "
        "ranges, or taken from a CSV of cases, on all local cores or a Dask cluster. Writes a "
        "per-run metrics table (Parquet or CSV), a capture map and error histograms.",
        parents=[P.runs_options(None, "number of runs",
                                "keep the chunks an interrupted sweep already wrote"),
                 P.config_options("parameters shared by every run (the flags win over it)"),
                 P.reference_options("what the automaton tracks (default: the config's, else "
                                     "paper); optimal plans each run's maneuver and gives "
                                     "each row its optimality"),
                 P.loop_options(each_run=" for every run, on the compiled loop"),
                 P.sensing_options(),
                 P.out_options("sweep", "writes sweep.parquet (or sweep.csv), capture.png "
                               "and final_errors.png",
                               old="--out FILE.parquet or FILE.csv writes that table, with "
                               "FILE_capture.png and FILE_final_errors.png beside it, as "
                               "before"),
                 P.quiet_options()])
    box = w.add_argument_group("box of initial errors")
    for dest, (flag, _, text) in BOX_FLAGS.items():
        box.add_argument(flag, dest=dest, metavar="LO:HI", help=text)
    w.add_argument("--process-speed", type=P.finite, metavar="MM_S",
                   help="on-the-fly registration at this speed (e.g. 500), set up as "
                   "`simulate --process-speed` does; the box is then --y0, --phi0, "
                   "--timing-error")
    w.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI",
                   help="also vary any parameter, e.g. --vary r_mm=9.8:10.2 (repeatable)")
    w.add_argument("--sampling", choices=("uniform", "lhs"), default="uniform",
                   help="uniform: each run its own draws (default); lhs: a Latin hypercube "
                   "over all runs")
    w.add_argument("--cases", metavar="FILE.csv", help="take the cases from a CSV instead")
    w.add_argument("--format", choices=("parquet", "csv"), default=None,
                   help="table format (default: parquet, or from an old --out FILE's suffix)")
    w.add_argument("--optimality", action="store_true",
                   help="also plan the optimum of each paper-reference run, for the rows' "
                   "t_optimal_s / optimality (about 0.1-0.3 s a run)")
    w.add_argument("--chunk-size", type=P.integer, default=None, metavar="C",
                   help="runs per task (default 50, about 0.35 s of work)")
    w.add_argument("--scheduler", metavar="ADDR", help="address of a running Dask scheduler")
    w.add_argument("--no-plots", action="store_true", help="skip the capture map and histograms")
    w.set_defaults(run=run)


def _check_int(flag: str, value: int | None, lo: int, hi: int | None = None,
               why: str = "") -> None:
    """A one-line ConfigError naming ``flag`` unless lo <= value (<= hi)."""
    if value is None:
        return
    if value < lo:
        raise ConfigError(f"{flag} must be an integer >= {lo}{why}, got {value}")
    if hi is not None and value > hi:
        raise ConfigError(f"{flag} must be <= {hi:g}{why}, got {value}")


def run(args: argparse.Namespace) -> int:
    """Run the sweep into --out, print its summary, plot it."""
    from sheetsteer.cli.report import sweep_head, sweep_tail
    from sheetsteer.studies.sweep import (
        DEFAULT_CHUNK_SIZE,
        MAX_RUNS,
        parse_range,
        sweep,
        sweep_ranges,
    )
    from sheetsteer.studies.sweep_summary import plot_capture_map, plot_final_errors, summary_table
    from sheetsteer.ui.console import RunsProgress, print_table

    _check_int("--seed", args.seed, 0, why=" (a SeedSequence entropy)")
    _check_int("--n", args.n, 1, MAX_RUNS, why=" (runs in one sweep)")
    vary = {}
    for item in args.vary:
        if "=" not in item:
            raise ConfigError(f"--vary must be NAME=LO:HI, got {item!r}")
        name, text = item.split("=", 1)
        vary[name.strip()] = parse_range(f"--vary {name.strip()}", text)
    box = {key: parse_range(flag, getattr(args, dest))
           for dest, (flag, key, _) in BOX_FLAGS.items() if getattr(args, dest) is not None}
    base = scenario_params(args, swept=(*box, *vary))
    ranges = sweep_ranges(base, box, vary)
    if args.cases is None and args.n is None:
        raise ConfigError("--n is required (or give --cases FILE.csv)")
    target = out_target(args, "sweep.parquet" if args.format != "csv" else "sweep.csv",
                        (".parquet", ".csv"))
    out = target.file
    fmt = args.format or ("csv" if out.suffix.lower() == ".csv" else "parquet")
    parts = out.with_name(out.name + ".parts")
    progress = RunsProgress("sweep", enabled=not args.quiet)
    try:
        with made_folders(target.folder):
            res = sweep(args.n, seed=args.seed, ranges=ranges, sampling=args.sampling,
                        cases_csv=args.cases, base=base, out=out, fmt=fmt,
                        workers=args.workers, chunk_size=DEFAULT_CHUNK_SIZE
                        if args.chunk_size is None else args.chunk_size,
                        scheduler=args.scheduler, resume=args.resume, progress=progress,
                        optimality=True if args.optimality else None)
    except KeyboardInterrupt:
        progress.close()
        kept = len(list(parts.glob("chunk-*.parquet"))) if parts.is_dir() else 0
        if kept:
            raise Interrupted(f"{kept} chunk(s) of runs are kept in {parts}; rerun with "
                              "--resume to go on from there") from None
        raise Interrupted(f"no run finished; {out} was not written") from None
    print(sweep_head(res, args.seed, base.get("process_speed_mm_s")))
    print_table(summary_table(res.summary))
    plots = None
    if not args.no_plots:
        plots = tuple(target.beside(name) for name in PLOTS)
        try:
            plot_capture_map(res.table, plots[0])
            plot_final_errors(res.table, plots[1])
        except KeyboardInterrupt:
            again = ("rerun with --resume to make them without running the sweep again"
                     if fmt == "parquet" else "rerun to make them (a CSV table cannot be "
                     "resumed: its runs run again)")
            raise Interrupted(f"the table {res.path} is complete; the plots were cut short: "
                              f"{again}") from None
    print("\n".join(sweep_tail(res, plots)))
    status = res.table.column("status").to_pylist()
    if status and all(st in ("invalid", "infeasible") for st in status):
        first = res.table.column("message").to_pylist()[0]
        print(f"sheetsteer sweep: error: every run was {status[0]}; the first: {first}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK
