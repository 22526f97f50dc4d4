"""``sheetsteer simulate``: one maneuver, its summary, trajectory and figures."""

from __future__ import annotations

import argparse
import json
import sys

from sheetsteer.cli import parser as P
from sheetsteer.cli.animate import animate_after, animate_option, check_animate
from sheetsteer.cli.exits import EXIT_OK, EXIT_RUN_FAILED, Interrupted
from sheetsteer.cli.outputs import check_out_dir, write_outputs
from sheetsteer.cli.params import scenario_from_args
from sheetsteer.scenario import ConfigError


def register(sub) -> None:
    """Add ``simulate`` to the subcommands ``sub``."""
    s = sub.add_parser(
        "simulate", help="simulate one maneuver (default: the paper's §5)",
        description="Simulate one maneuver from rest at (x0, y0, phi0) to rest at the target "
        "and write summary.json, trajectory.csv and the figures fig5-fig8 to --out. "
        "Every parameter can be set in a TOML --config file (see README, Parameters).",
        parents=[P.pose_options(), P.config_options(), P.reference_options(),
                 P.loop_options(), P.sensing_options(),
                 P.out_options("sheetsteer-out", "summary.json, trajectory.csv, samples.csv "
                               "(sampled-data runs) and the figures"),
                 P.quiet_options(), animate_option("the run")])
    s.add_argument("--engine", choices=("fast", "reference"), default="fast",
                   help="fast: numba-compiled loop (default); reference: the Python simulator")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the maneuver, write its files to --out whole, print its summary."""
    from sheetsteer.cli.report import (
        not_converged_hint,
        simulate_head,
        simulate_tail,
        summary_table,
    )
    from sheetsteer.plots import FIGURE_FILES, figures, save_figure
    from sheetsteer.simulate import simulate
    from sheetsteer.ui.console import ProgressBar, print_table
    from sheetsteer.ui.interrupt import CtrlC

    sc = scenario_from_args(args)  # every input is validated before anything is written
    out = check_out_dir(args.out)
    check_animate(args)
    try:
        # Ctrl-C stops the run between solver steps (or after a fast-engine run, which
        # MAX_OUTPUT_ROWS keeps to about a second), never inside the compiled kernel
        with CtrlC() as ctrl_c, ProgressBar("simulate", sc.t_end_s, "s",
                                            enabled=not args.quiet, number=".2f") as bar:
            def tick(t: float) -> None:
                ctrl_c.check()
                bar.update(t)

            res = simulate(sc, engine=args.engine, progress=tick)
            ctrl_c.check()
        summary = res.summary()
        files = {"summary.json": lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"),
                 "trajectory.csv": lambda p: p.write_text(res.to_csv())}
        if res.samples is not None:
            files["samples.csv"] = lambda p: p.write_text(res.samples_csv())
        if not args.no_figures:
            for name, fig in figures(res).items():
                files[name] = lambda p, fig=fig: save_figure(fig, p)
        # files of an earlier run would no longer match: --no-figures removes its figures,
        # a continuous run its samples.csv
        stale = (FIGURE_FILES if args.no_figures else ()) + (
            ("samples.csv",) if res.samples is None else ())
        write_outputs(out, files, remove=tuple(stale))
    except KeyboardInterrupt:
        raise Interrupted(f"{out} is left as it was; run it again to simulate") from None
    except OSError as exc:
        raise ConfigError(f"cannot write to --out {out}: {exc.strerror or exc}") from None
    print(simulate_head(sc))
    print_table(summary_table(summary))
    print("\n".join(simulate_tail(res, summary, out, not args.no_figures)))
    if args.animate is not None:
        from sheetsteer.viz.track import track_of_result

        animate_after(args, lambda check: track_of_result(res), f"the run's files are in {out}")
    if not res.success:
        sys.stderr.write(f"sheetsteer: run stopped early: {res.message}\n")
        return EXIT_RUN_FAILED
    if not summary["converged"]:
        print(f"  not within the final limits by t = {sc.t_end_s:g} s: "
              + not_converged_hint(sc))
    return EXIT_OK
