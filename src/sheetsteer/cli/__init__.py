"""The ``sheetsteer`` command line.  Thin: parse, call the library, format.

* :mod:`~sheetsteer.cli.parser`: :func:`build_parser`, the shared flags as parent parsers;
* :mod:`~sheetsteer.cli.params`: the one place where flags become scenario parameters;
* :mod:`~sheetsteer.cli.outputs`: ``--out DIR``, checked first, written whole;
* :mod:`~sheetsteer.cli.report`: the tables and lines the commands print;
* one module per command (family): ``simulate``, ``plan``, ``sweep``, ``robustness``,
  ``export`` (c, fmu), ``describe`` (and ``warmup``), ``train``, ``animate``.

Exit codes: 0 done, 2 bad input (one line on stderr, nothing written), 3 a run stopped
early (its files written) or a package it needs is missing, 130 Ctrl-C, 141 a closed pipe.
"""

from __future__ import annotations

import argparse
import os
import sys

from sheetsteer.cli import animate, describe, export, plan, robustness, simulate, sweep, train
from sheetsteer.cli.exits import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_RUN_FAILED,
    Interrupted,
)
from sheetsteer.cli.parser import Parser
from sheetsteer.deps import MissingDependency
from sheetsteer.scenario import ConfigError

__all__ = ["EXIT_BAD_INPUT", "EXIT_BROKEN_PIPE", "EXIT_INTERRUPTED", "EXIT_OK",
           "EXIT_RUN_FAILED", "Interrupted", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``sheetsteer`` parser: every command, every option, every help text.

    Building it has no side effect (nothing is read, written or compiled), so a
    documentation tool may call it: sphinx-argparse's ``:module: sheetsteer.cli``,
    ``:func: build_parser``, ``:prog: sheetsteer``.  Each (sub)command's ``run``
    default is the function that carries it out.

    Returns
    -------
    argparse.ArgumentParser
        Its ``parse_args`` attaches negative values (``--x0 -20:20``) and reports a
        bad command line in one line with exit code 2 (``SystemExit``).
    """
    p = Parser(prog="sheetsteer", description="Paper-sheet control by steerable nips "
               "with a four-mode hybrid automaton.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser,
                           metavar="COMMAND")
    for module in (simulate, plan, sweep, robustness, export, describe, train, animate):
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``sheetsteer`` on ``argv`` (default ``sys.argv[1:]``) and return its exit code.

    A bad command line exits through argparse (``SystemExit(2)``, one line); a bad value
    found later returns 2 with one line on stderr.  Notes a command left (an old spelling
    it still read) are printed to stderr, one line each, once it has done its work (not
    after an exit 2, which stays one line).
    """
    try:
        args = build_parser().parse_args(argv)
        code = args.run(args)
    except ConfigError as exc:
        sys.stderr.write(f"sheetsteer: error: {exc}\n")
        return EXIT_BAD_INPUT
    except MissingDependency as exc:  # an optional package the command needs
        sys.stderr.write(f"sheetsteer: error: {exc}\n")
        return EXIT_RUN_FAILED
    except Interrupted as exc:
        sys.stderr.write(f"sheetsteer: interrupted: {exc}\n")
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        sys.stderr.write("sheetsteer: interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`sheetsteer describe | head`): quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return EXIT_BROKEN_PIPE
    for text in (getattr(args, "notes", None) or ()) if code != EXIT_BAD_INPUT else ():
        sys.stderr.write(f"sheetsteer: note: {text}\n")
    return code
