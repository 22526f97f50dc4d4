"""``sheetsteer robustness``: the yield against each factor's levels on the realistic loop."""

from __future__ import annotations

import argparse

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_OK, Interrupted
from sheetsteer.cli.outputs import check_out_dir
from sheetsteer.cli.params import scenario_params


def register(sub) -> None:
    """Add ``robustness`` to the subcommands ``sub``."""
    rb = sub.add_parser(
        "robustness", help="yield against noise, slip stiffness, limits and rate",
        description="For each factor level, sweep the same seeded box of initial errors on "
        "the realistic loop (2 kHz, noise, compliant nips) and report the yield.",
        parents=[P.runs_options(10, "runs per level (default 10)",
                                "keep the levels (and the chunks of runs) an interrupted study "
                                "of the same levels, runs and seed already wrote"),
                 P.config_options("changes to the realistic base (the flags win over it)"),
                 P.sensing_options(),
                 P.out_options("robustness", "writes yield.json, yield.csv, yield.png and "
                               "one table per level"),
                 P.quiet_options()])
    rb.add_argument("--factor", action="append", default=[], metavar="NAME=V1,V2,...",
                    help="a factor and its levels (repeatable; default: noise, lateral "
                    "creep, steering rate limit, control rate; under --sensing edges: pixel "
                    "pitch, edge noise, line rate, encoder counts)")
    rb.add_argument("--extend", type=P.finite, metavar="S",
                    help="check each verdict on longer runs: run every level again to S "
                    "seconds (beyond the base's t_end_s) on the same cases and noise, and "
                    "report the converged runs whose verdict and time held (stable) and "
                    "those that moved")
    rb.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the study into --out and print its yield table."""
    from sheetsteer.cli.report import robustness_lines
    from sheetsteer.cli.sweep import _check_int
    from sheetsteer.scenario import ConfigError
    from sheetsteer.studies.robustness import parse_factor, robustness_study, yield_table
    from sheetsteer.studies.sweep import MAX_RUNS
    from sheetsteer.ui.console import RunsProgress, print_table

    factors = dict(parse_factor(f) for f in args.factor) or None
    base = scenario_params(args)  # on the study's realistic base, which it adds below
    _check_int("--n", args.n, 1, MAX_RUNS, why=" (runs per level)")
    _check_int("--seed", args.seed, 0, why=" (a SeedSequence entropy)")
    out = check_out_dir(args.out)
    progress = RunsProgress("level", enabled=not args.quiet)

    def on_level(text: str) -> None:
        progress.label = text  # the next level's bar says which level it is

    try:
        res = robustness_study(factors, n=args.n, seed=args.seed, base=base, out_dir=out,
                               workers=args.workers, progress=progress, resume=args.resume,
                               on_level=on_level, extend_s=args.extend)
    except ConfigError as exc:  # the API names its argument; here it is the flag
        text = str(exc)
        if text.startswith("extend_s "):
            raise ConfigError("--extend" + text[len("extend_s"):]) from None
        raise
    except KeyboardInterrupt:
        progress.close()
        raise Interrupted(f"the levels finished so far have their tables in {out} and "
                          "yield.json was not written: rerun with --resume to go on from "
                          "there") from None
    head, tail = robustness_lines(res, args.n, args.seed, out)
    print(head)
    print_table(yield_table(res["rows"]))
    print(tail)
    return EXIT_OK
