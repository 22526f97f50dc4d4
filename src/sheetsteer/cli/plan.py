"""``sheetsteer plan``: the time-optimal maneuver of a scenario, as CSV."""

from __future__ import annotations

import argparse

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_OK
from sheetsteer.cli.outputs import out_target, write_text_file
from sheetsteer.cli.params import scenario_from_args

#: the plan's file in --out DIR
PLAN_FILE = "plan.csv"


def register(sub) -> None:
    """Add ``plan`` to the subcommands ``sub``."""
    pl = sub.add_parser(
        "plan", help="plan the time-optimal maneuver and write it as CSV",
        description="Plan the time-optimal (on the fly: minimum-travel) maneuver of a "
        "scenario under its actuator limits (CasADi/IPOPT) and write the plan on its fine "
        "grid as CSV. Scenario options as for simulate.",
        parents=[P.pose_options(t_end="longest maneuver accepted [s]"), P.config_options(),
                 P.out_options("plan", f"writes {PLAN_FILE}",
                               old="--out FILE.csv writes that file, as before"),
                 P.quiet_options("print nothing but errors")])
    pl.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Plan, then write the plan's CSV atomically."""
    from sheetsteer.cli.report import plan_lines
    from sheetsteer.problem import plan_of

    sc = scenario_from_args(args)
    out = out_target(args, PLAN_FILE, (".csv",)).file  # before the solve
    p = plan_of(sc)  # PlanInfeasible is a ConfigError: one line, exit 2
    write_text_file(out, p.to_csv())
    if not args.quiet:
        print("\n".join(plan_lines(sc, p, out)))
    return EXIT_OK
