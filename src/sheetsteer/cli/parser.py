"""The argument parser's parts: the shared scenario flags as parent parsers, the types.

:func:`sheetsteer.cli.build_parser` puts the commands together from them.  The flags
that set a scenario parameter are declared once, in the parent parsers below,
and mapped to parameters in one place, :mod:`sheetsteer.cli.params`.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from typing import Any

from sheetsteer.cli.exits import EXIT_BAD_INPUT
from sheetsteer.model.actuators import DEFAULT_RATE_HZ

#: what the controller may read and the observer kinds (sheetsteer.estimation.luenberger's
#: OBSERVER_KINDS, which a test keeps equal: the parser imports nothing heavy)
SENSING_CHOICES = ("ideal", "edges")
OBSERVER_CHOICES = ("ekf", "luenberger")
ENCODER_SPEED_CHOICES = ("counts", "window", "edge_timing")
PLANT_CHOICES = ("rigid", "compliant")
REFERENCE_CHOICES = ("paper", "optimal", "onboard")
#: the on-the-fly laws (sheetsteer.control.gains.FLY_LAWS, which a test keeps equal)
FLY_LAW_CHOICES = ("paper", "precision")


def finite(text: str) -> float:
    """An argparse type: a finite float (the flag is named by argparse's message)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def integer(text: str) -> int:
    """An argparse type: an integer, written as one (``1e3`` and ``2.0`` are refused)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


# --- values that start with a minus --------------------------------------------------------
#: a value that starts with a minus: a negative number, range or tuple (-20:20, -8,3,-2.5,
#: -1e3, -.5, -inf), never an option name
_NEGATIVE_VALUE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _value_options(parser: argparse.ArgumentParser) -> dict[str, Any]:
    """Option strings of ``parser`` that take a value -> their nargs."""
    return {o: a.nargs for a in parser._actions for o in a.option_strings if a.nargs != 0}


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def _chosen_subcommand(parser: argparse.ArgumentParser,
                       ns: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost (sub)parser that ``ns`` went through (``sheetsteer export c``'s)."""
    while True:
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction) and getattr(ns, a.dest, None) in a.choices:
                parser = a.choices[getattr(ns, a.dest)]
                break
        else:
            return parser


def attach_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """Rewrite ``--opt -VALUE`` to ``--opt=-VALUE`` for every option that takes a value.

    argparse reads a token that starts with '-' as an option unless it is a plain
    negative number, so ``--x0 -20:20`` or ``--target -8,3,-2.5`` would fail with
    "expected one argument".  The options that take a value are read from the
    parser itself (each subcommand's own, from its name on), abbreviations
    included, so this holds for every option, present and future.
    """
    out: list[str] = []
    opts, subs = _value_options(parser), _subcommands(parser)
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out += argv[i:]
            break
        if tok in subs:  # the subcommand: its options from here on
            parser = subs[tok]
            opts, subs = _value_options(parser), _subcommands(parser)
        elif tok.startswith("-") and "=" not in tok and i + 1 < len(argv):
            name = tok if tok in opts else None
            if name is None and parser.allow_abbrev and tok.startswith("--"):
                hits = [o for o in opts if o.startswith(tok)]
                name = hits[0] if len(hits) == 1 else None
            if name is not None and _NEGATIVE_VALUE.match(argv[i + 1]):
                out.append(f"{tok}={argv[i + 1]}")
                i += 2
                continue
        out.append(tok)
        i += 1
    return out


class Parser(argparse.ArgumentParser):
    """argparse with negative values attached, and errors as one line (exit 2)."""

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        return super().parse_known_args(attach_negative_values(self, args), namespace)

    def parse_args(self, args=None, namespace=None):
        ns, extras = self.parse_known_args(args, namespace)
        if extras:  # said by the subcommand that was given them, so it names its own --help
            _chosen_subcommand(self, ns).error(f"unrecognized arguments: {' '.join(extras)}")
        return ns

    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        sys.stderr.write(f"sheetsteer: error: {message} (see: {self.prog} --help)\n")
        sys.exit(EXIT_BAD_INPUT)


# --- the parent parsers: every shared flag, declared once -----------------------------------
def _parent() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(add_help=False)


def config_options(text: str = "TOML file setting any parameter (the flags win over it)"):
    """``--config FILE.toml``."""
    p = _parent()
    p.add_argument("--config", metavar="FILE.toml", help=text)
    return p


def pose_options(t_end: str = "simulated time [s]"):
    """One maneuver's start, target, time and on-the-fly registration."""
    p = _parent()
    g = p.add_argument_group("maneuver")
    g.add_argument("--x0", type=finite, metavar="MM", help="initial x error [mm]")
    g.add_argument("--y0", type=finite, metavar="MM", help="initial y error [mm]")
    g.add_argument("--phi0", type=finite, metavar="DEG", help="initial skew [deg]")
    g.add_argument("--t-end", type=finite, metavar="S", help=t_end)
    g.add_argument("--target", metavar="X_MM,Y_MM,PHI_DEG", help="target pose (default 0,0,0)")
    g.add_argument("--process-speed", type=finite, metavar="MM_S",
                   help="on-the-fly registration: the sheet arrives at this speed [mm/s] "
                   "(e.g. 500); --y0/--phi0 are its errors, --timing-error its lead on the "
                   "schedule")
    g.add_argument("--timing-error", type=finite, metavar="MM",
                   help="on the fly: initial timing error [mm] (default 0)")
    return p


def reference_options(text: str = "what the automaton tracks: the paper's sinusoid "
                      "(default), the time-optimal plan under the actuator limits (optimal), "
                      "or the on-board planner's plan from its library (onboard)"):
    """``--reference paper|optimal|onboard`` and ``--fly-law paper|precision``."""
    p = _parent()
    p.add_argument("--reference", choices=REFERENCE_CHOICES, default=None, help=text)
    p.add_argument("--fly-law", choices=FLY_LAW_CHOICES, default=None,
                   help="on the fly: today's law (paper) or the precision law, with faster "
                   "gains and the creep feedforward (precision); default paper, for a train "
                   "precision (fly_law)")
    return p


def loop_options(each_run: str = ""):
    """The sampled-data loop: ``--rate [HZ]``, ``--plant``, ``--noise``."""
    p = _parent()
    g = p.add_argument_group("sampled-data loop")
    g.add_argument("--rate", type=finite, nargs="?", const=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"sampled-data control at HZ{each_run} (default "
                   f"{DEFAULT_RATE_HZ:g} when given without a value)")
    g.add_argument("--plant", choices=PLANT_CHOICES, default=None,
                   help="contact model (compliant: creep law, sampled-data only)")
    g.add_argument("--noise", action="store_true", default=None,
                   help="the documented default sensor noise (sampled-data only"
                   + (", each run its own seed)" if each_run else ")"))
    return p


def export_loop_options():
    """An export's ``--plant`` and ``--noise``: the run the exported controller is for.

    They change what is exported: under ``--sensing edges`` the observer's noise model and
    (compliant) its creep states; on the fly with the precision law the creep feedforward
    (``fly_creep_mm_s``); in an FMU the plant's ``sensor_noise`` default.
    """
    p = _parent()
    g = p.add_argument_group("the run the controller is for (as simulate's)")
    g.add_argument("--plant", choices=PLANT_CHOICES, default=None,
                   help="contact model (compliant: the observer's creep states under "
                   "--sensing edges, the precision law's creep feedforward fly_creep_mm_s)")
    g.add_argument("--noise", action="store_true", default=None,
                   help="the documented default sensor noise (the observer's noise model "
                   "under --sensing edges; an FMU plant's sensor_noise)")
    return p


def sensing_options():
    """What the controller reads: ``--sensing``, ``--observer``, ``--encoder-speed``."""
    p = _parent()
    g = p.add_argument_group("sensing")
    g.add_argument("--sensing", choices=SENSING_CHOICES, default=None,
                   help="what the controller reads: the noisy state (ideal, default) or the "
                   "estimates of an observer fed by edge sensors and encoders (edges; "
                   "sampled-data only)")
    g.add_argument("--observer", choices=OBSERVER_CHOICES, default=None,
                   help="with --sensing edges: the observer's kind, the extended Kalman filter "
                   "(ekf, default) or the extended Luenberger observer (luenberger)")
    g.add_argument("--encoder-speed", choices=ENCODER_SPEED_CHOICES, default=None,
                   help="with --sensing edges: what the wheel encoders hand the filter: their "
                   "counts (default), a speed counted over speed_window_s, or timed between "
                   "count edges (a speed wants the filter's default obs_accel_sigma_rad_s2 = 1)")
    return p


def quiet_options(text: str = "no progress bar"):
    """``--quiet``."""
    p = _parent()
    p.add_argument("--quiet", action="store_true", help=text)
    return p


def out_options(default: str | None, writes: str, old: str = ""):
    """``--out DIR``: every command writes into a folder (``old``: the file it once named)."""
    p = _parent()
    where = f" (default ./{default})" if default else ""
    p.add_argument("--out", default=default, metavar="DIR",
                   help=f"output folder{where}: {writes}" + (f"; {old}" if old else ""))
    return p


def runs_options(n_default: int | None, n_help: str, resume: str):
    """A study of many runs: ``--n``, ``--seed``, ``--workers``, ``--resume``."""
    p = _parent()
    g = p.add_argument_group("runs")
    g.add_argument("--n", type=integer, default=n_default, metavar="N", help=n_help)
    g.add_argument("--seed", type=integer, default=0, metavar="S",
                   help="root seed of the runs' SeedSequence: their draws and sensor noise "
                   "(default 0)")
    g.add_argument("--workers", type=integer, metavar="K",
                   help="local worker processes, forked from this one on Linux (default: all "
                   "cores; 0 or 1: in this process)")
    g.add_argument("--resume", action="store_true", help=resume)
    return p
