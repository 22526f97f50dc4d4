"""``sheetsteer describe`` (the automaton, as text or DOT) and ``sheetsteer warmup``."""

from __future__ import annotations

import argparse
import os
import sys

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_OK
from sheetsteer.cli.outputs import check_out_file, write_text_file
from sheetsteer.cli.params import scenario_from_args


def register(sub) -> None:
    """Add ``describe`` and ``warmup`` to the subcommands ``sub``."""
    d = sub.add_parser(
        "describe", help="print the hybrid automaton (modes, edges, guards, priorities)",
        description="Print the hybrid automaton: its modes, edges, guards, resets, "
        "priorities and dwell, as text or as Graphviz DOT (render it with "
        "`dot -Tsvg`).",
        parents=[P.config_options("TOML file setting any parameter (the dwell shown is "
                                  "min_dwell_s)")])
    d.add_argument("--format", choices=("text", "dot"), default="text",
                   help="text (default) or dot (Graphviz)")
    d.add_argument("--out", metavar="FILE", help="write to FILE (atomically) instead of "
                   "standard output: one file, not a folder, like a shell's redirection")
    d.set_defaults(run=run_describe)
    w = sub.add_parser("warmup", help="compile the fast engine and fill numba's cache",
                       description="Compile the fast engine (or load it from numba's "
                       "cache) and say where the cache is.")
    w.set_defaults(run=run_warmup)


def run_describe(args: argparse.Namespace) -> int:
    """Print (or write) the automaton of the scenario's switching parameters."""
    from sheetsteer.nips.automaton import build_automaton
    from sheetsteer.problem import MODE0

    sc = scenario_from_args(args)
    out = None if args.out is None else check_out_file(args.out)
    aut = build_automaton(sc.switching)
    if args.format == "dot":
        text = aut.to_dot(init=MODE0)
    else:
        text = aut.describe(init=f"{MODE0.value} with the sheet at rest at (x0, y0, phi0), "
                            "wheels still, steering zero") + "\n"
    if out is None:
        sys.stdout.write(text)
    else:
        write_text_file(out, text)
    return EXIT_OK


def run_warmup(args: argparse.Namespace) -> int:
    """Compile (or load) the fast engine and report the time and the cache."""
    from sheetsteer.engines import fast

    seconds = fast.warmup()
    where = os.environ.get("NUMBA_CACHE_DIR") or "numba's default (__pycache__ or user cache)"
    state = f"cached in {where}" if fast.CACHE_ENABLED else "in memory only (no writable cache)"
    print(f"fast engine ready in {seconds:.2f} s (compile or cache load), {state}")
    return EXIT_OK
