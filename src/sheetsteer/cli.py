"""Command line: ``sheetsteer simulate``.  Thin: parse, call the library, format."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sheetsteer.deps import MissingDependency
from sheetsteer.estimation.luenberger import OBSERVER_KINDS
from sheetsteer.model.actuators import MIN_RATE_HZ
from sheetsteer.scenario import MAX_OUTPUT_ROWS, ConfigError, load_config, paper_scenario

EXIT_OK, EXIT_BAD_INPUT, EXIT_RUN_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, as a shell reports a tool stopped by a closed pipe


class Interrupted(Exception):
    """Ctrl-C: the one line to print (what was kept, what to do)."""


def _finite(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        return v
    return parse


def _check_int(flag: str, value: int | None, lo: int, hi: int | None = None,
               why: str = "") -> None:
    """A one-line ConfigError naming ``flag`` unless lo <= value (<= hi)."""
    if value is None:
        return
    if value < lo:
        raise ConfigError(f"{flag} must be an integer >= {lo}{why}, got {value}")
    if hi is not None and value > hi:
        raise ConfigError(f"{flag} must be <= {hi:g}{why}, got {value}")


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


class _Parser(argparse.ArgumentParser):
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


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sheetsteer", description="Paper-sheet control by steerable nips "
                "with a four-mode hybrid automaton.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser(
        "simulate", help="simulate one maneuver (default: the paper's §5)",
        description="Simulate one maneuver from rest at (x0, y0, phi0) to rest at the target "
        "and write summary.json, trajectory.csv and the figures fig5-fig8 to --out. "
        "Every parameter can be set in a TOML --config file (see README, Parameters).")
    s.add_argument("--x0", type=_finite("--x0"), metavar="MM", help="initial x error [mm]")
    s.add_argument("--y0", type=_finite("--y0"), metavar="MM", help="initial y error [mm]")
    s.add_argument("--phi0", type=_finite("--phi0"), metavar="DEG", help="initial skew [deg]")
    s.add_argument("--t-end", type=_finite("--t-end"), metavar="S", help="simulated time [s]")
    s.add_argument("--config", metavar="FILE.toml", help="TOML file setting any parameter")
    s.add_argument("--out", default="sheetsteer-out", metavar="DIR",
                   help="output folder (default ./sheetsteer-out)")
    s.add_argument("--rate", type=_finite("--rate"), nargs="?", const=2000.0, metavar="HZ",
                   help="sampled-data control at HZ (default 2000 when given without a value)")
    s.add_argument("--plant", choices=("rigid", "compliant"), default=None,
                   help="contact model (compliant: creep law, sampled-data only)")
    s.add_argument("--noise", action="store_true",
                   help="the documented default sensor noise (sampled-data only)")
    s.add_argument("--sensing", choices=("ideal", "edges"), default=None,
                   help="what the controller reads: the noisy state (ideal, default) or the "
                   "estimates of an observer fed by edge sensors and encoders (edges; "
                   "sampled-data only)")
    s.add_argument("--observer", choices=OBSERVER_KINDS, default=None,
                   help="with --sensing edges: the observer's kind, the extended Kalman filter "
                   "(ekf, default) or the extended Luenberger observer (luenberger)")
    s.add_argument("--encoder-speed", choices=("counts", "window", "edge_timing"),
                   default=None, help="with --sensing edges: what the wheel encoders hand the "
                   "filter: their counts (default), a speed counted over speed_window_s, or "
                   "timed between count edges (a speed wants the filter's default "
                   "obs_accel_sigma_rad_s2 = 1)")
    s.add_argument("--target", metavar="X_MM,Y_MM,PHI_DEG", help="target pose (default 0,0,0)")
    s.add_argument("--process-speed", type=_finite("--process-speed"), metavar="MM_S",
                   help="on-the-fly registration: the sheet arrives at this speed (e.g. 500); "
                   "--y0/--phi0 are its errors, --timing-error its lead on the schedule")
    s.add_argument("--timing-error", type=_finite("--timing-error"), metavar="MM",
                   help="on the fly: initial timing error [mm] (default 0)")
    s.add_argument("--engine", choices=("fast", "reference"), default="fast",
                   help="fast: numba-compiled loop (default); reference: the Python simulator")
    s.add_argument("--reference", choices=("paper", "optimal", "onboard"), default=None,
                   help="what the automaton tracks: the paper's sinusoid (default) or the "
                   "time-optimal plan under the actuator limits")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    pl = sub.add_parser(
        "plan", help="plan the time-optimal maneuver and write it as CSV",
        description="Plan the time-optimal (on the fly: minimum-travel) maneuver of a "
        "scenario under its actuator limits (CasADi/IPOPT) and write the plan on its fine "
        "grid as CSV. Scenario options as for simulate.")
    for flag, metavar, text in (("--x0", "MM", "initial x error [mm]"),
                                ("--y0", "MM", "initial y error [mm]"),
                                ("--phi0", "DEG", "initial skew [deg]"),
                                ("--t-end", "S", "longest maneuver accepted [s]"),
                                ("--process-speed", "MM_S", "on the fly at this speed"),
                                ("--timing-error", "MM", "on the fly: initial timing error")):
        pl.add_argument(flag, type=_finite(flag), metavar=metavar, help=text)
    pl.add_argument("--target", metavar="X_MM,Y_MM,PHI_DEG", help="target pose (default 0,0,0)")
    pl.add_argument("--config", metavar="FILE.toml", help="TOML file setting any parameter")
    pl.add_argument("--out", default="plan.csv", metavar="FILE.csv",
                    help="the plan's CSV (default ./plan.csv)")
    pl.add_argument("--quiet", action="store_true", help="print nothing but errors")
    w = sub.add_parser(
        "sweep", help="run N maneuvers (Monte Carlo) and write a metrics table",
        description="Run N maneuvers with initial errors (and any parameter) drawn from "
        "ranges, or taken from a CSV of cases, on all local cores or a Dask cluster. Writes a "
        "per-run metrics table (Parquet or CSV), a capture map and error histograms.")
    w.add_argument("--n", type=int, metavar="N", help="number of runs")
    w.add_argument("--seed", type=int, default=0, metavar="S", help="root seed (default 0)")
    w.add_argument("--out", default="sweep.parquet", metavar="FILE",
                   help="metrics table (default sweep.parquet)")
    w.add_argument("--format", choices=("parquet", "csv"), default=None,
                   help="table format (default: from the file name, else parquet)")
    for flag, name, unit, box in (("--x0", "x0_mm", "mm", "-20:20, not on the fly"),
                                  ("--y0", "y0_mm", "mm", "-10:10, on the fly -5:5"),
                                  ("--phi0", "phi0_deg", "deg", "-5:5, on the fly -2:2")):
        w.add_argument(flag, metavar="LO:HI", help=f"range of {name} [{unit}] (default {box})")
    w.add_argument("--process-speed", type=_finite("--process-speed"), metavar="MM_S",
                   help="on-the-fly registration at this speed (e.g. 500), set up as "
                   "`simulate --process-speed` does; the box is then --y0, --phi0, "
                   "--timing-error")
    w.add_argument("--timing-error", metavar="LO:HI",
                   help="on the fly: range of the timing error [mm] (default -0.5:0.5)")
    w.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI",
                   help="also vary any parameter, e.g. --vary r_mm=9.8:10.2 (repeatable)")
    w.add_argument("--sampling", choices=("uniform", "lhs"), default="uniform",
                   help="how the ranges are sampled: independent uniform draws, or a Latin "
                   "hypercube (lhs; each range cut in N strata, one draw per stratum)")
    w.add_argument("--cases", metavar="FILE.csv", help="take the cases from a CSV instead")
    w.add_argument("--config", metavar="FILE.toml", help="parameters shared by every run")
    w.add_argument("--rate", type=_finite("--rate"), nargs="?", const=2000.0, metavar="HZ",
                   help="every run sampled-data at HZ, on the compiled loop (default 2000 "
                   "when given without a value), as `simulate --rate`")
    w.add_argument("--plant", choices=("rigid", "compliant"), default=None,
                   help="contact model (compliant: creep law, sampled-data only)")
    w.add_argument("--noise", action="store_true",
                   help="the documented default sensor noise, each run its own seed "
                   "(sampled-data only)")
    w.add_argument("--sensing", choices=("ideal", "edges"), default=None,
                   help="what the controller reads (edges: the observer on edge sensors and "
                   "encoders; sampled-data only)")
    w.add_argument("--observer", choices=OBSERVER_KINDS, default=None,
                   help="with --sensing edges: the observer's kind (ekf, default, or "
                   "luenberger)")
    w.add_argument("--reference", choices=("paper", "optimal", "onboard"), default=None,
                   help="what the automaton tracks (default: the config's, else paper); "
                   "optimal plans each run's maneuver and gives each row its optimality")
    w.add_argument("--optimality", action="store_true",
                   help="also plan the optimum of each paper-reference run, for the rows' "
                   "t_optimal_s / optimality (about 0.1-0.3 s a run)")
    w.add_argument("--workers", type=int, metavar="K",
                   help="local worker processes, forked from this one on Linux (default: all "
                   "cores; 0 or 1: in this process)")
    w.add_argument("--chunk-size", type=int, default=None, metavar="C",
                   help="runs per task (default 50, about 0.35 s of work)")
    w.add_argument("--scheduler", metavar="ADDR", help="address of a running Dask scheduler")
    w.add_argument("--resume", action="store_true",
                   help="keep the chunks an interrupted sweep already wrote")
    w.add_argument("--no-plots", action="store_true", help="skip the capture map and histograms")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    rb = sub.add_parser(
        "robustness", help="yield against noise, slip stiffness, limits and rate",
        description="For each factor level, sweep the same seeded box of initial errors on "
        "the realistic loop (2 kHz, noise, compliant nips) and report the yield.")
    rb.add_argument("--n", type=int, default=10, metavar="N", help="runs per level (10)")
    rb.add_argument("--seed", type=int, default=0, metavar="S",
                    help="root seed of the box sample and the sensor noise, the same at "
                    "every level (default 0)")
    rb.add_argument("--factor", action="append", default=[], metavar="NAME=V1,V2,...",
                    help="a factor and its levels (repeatable; default: noise, lateral "
                    "creep, steering rate limit, control rate; under --sensing edges: pixel "
                    "pitch, edge noise, line rate, encoder counts)")
    rb.add_argument("--config", metavar="FILE.toml", help="changes to the realistic base")
    rb.add_argument("--sensing", choices=("ideal", "edges"), default=None,
                    help="what the controller reads (edges: the observer on edge sensors and "
                    "encoders; its default factors are then pixel pitch, edge noise, line "
                    "rate and encoder counts, and each row adds the estimation errors)")
    rb.add_argument("--observer", choices=OBSERVER_KINDS, default=None,
                    help="with --sensing edges: the observer's kind (ekf, default, or "
                    "luenberger)")
    rb.add_argument("--out", default="robustness", metavar="DIR",
                    help="folder for yield.json, yield.csv and the yield figures "
                    "(default robustness)")
    rb.add_argument("--workers", type=int, metavar="K",
                    help="local worker processes (default: all cores; 0 or 1: in this process)")
    rb.add_argument("--resume", action="store_true",
                    help="keep the levels (and the chunks of runs) an interrupted study of the "
                    "same levels, runs and seed already wrote")
    rb.add_argument("--quiet", action="store_true", help="no progress bar")
    ex = sub.add_parser("export", help="the controller for a rig: C99 sources (export c DIR), "
                        "FMUs (export fmu)")
    kinds = ex.add_subparsers(dest="export_kind", required=True, parser_class=_Parser,
                              metavar="KIND")
    ec = kinds.add_parser(
        "c", help="write the sampled controller as a self-contained C99 library, with replay.c",
        description="Write the sampled controller of a scenario (the automaton, the four laws, "
        "the references, the parameters with this scenario's values as defaults) as C99 "
        "sources into DIR, with replay.c, a program that replays a samples.csv. Build: "
        "cc -std=c99 -O2 DIR/*.c -lm -o replay")
    ec.add_argument("dir", metavar="DIR", help="folder to write the sources to")
    _export_scenario_options(ec)
    ec.add_argument("--quiet", action="store_true", help="print nothing but errors")
    ef = kinds.add_parser(
        "fmu", help="write an FMI 3.0 co-simulation FMU of the controller, the plant or the loop",
        description="Build an FMI 3.0 co-simulation FMU (C sources and a binary for this "
        "platform, built with the system compiler) of the sampled controller (measurements in, "
        "commands and mode out), the rigid plant with its actuators and sensors (commands in, "
        "measurements out) or the closed loop of `simulate --rate`. Needs FMPy's FMI headers "
        "(pip install 'sheetsteer[fmu]').")
    ef.add_argument("--kind", required=True, choices=("controller", "plant", "closed-loop"),
                    help="what the FMU holds")
    ef.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU to write")
    _export_scenario_options(ef)
    ef.add_argument("--rate", type=_finite("--rate"), metavar="HZ",
                    help="control rate [Hz] (default: the config's control_rate_hz, else 2000)")
    ef.add_argument("--quiet", action="store_true", help="print nothing but errors")
    d = sub.add_parser(
        "describe", help="print the hybrid automaton (modes, edges, guards, priorities)",
        description="Print the hybrid automaton: its modes, edges, guards, resets, "
        "priorities and dwell, as text or as Graphviz DOT (render it with "
        "`dot -Tsvg`).")
    d.add_argument("--format", choices=("text", "dot"), default="text",
                   help="text (default) or dot (Graphviz)")
    d.add_argument("--out", metavar="FILE", help="write to FILE (atomically) instead of "
                   "standard output")
    d.add_argument("--config", metavar="FILE.toml", help="TOML file setting any parameter "
                   "(the dwell shown is min_dwell_s)")
    sub.add_parser("warmup", help="compile the fast engine and fill numba's cache")
    return p


def _export_scenario_options(parser: argparse.ArgumentParser) -> None:
    """The scenario options of ``simulate`` an export takes, so that its references match."""
    for flag, metavar, text in (("--x0", "MM", "initial x error [mm]"),
                                ("--y0", "MM", "initial y error [mm]"),
                                ("--phi0", "DEG", "initial skew [deg]"),
                                ("--t-end", "S", "simulated time [s] (the plan's horizon)"),
                                ("--process-speed", "MM_S", "on-the-fly registration at this "
                                 "process speed [mm/s]"),
                                ("--timing-error", "MM", "on the fly: initial timing error [mm]")):
        parser.add_argument(flag, type=_finite(flag), metavar=metavar, help=text)
    parser.add_argument("--target", metavar="X_MM,Y_MM,PHI_DEG",
                        help="target pose (default 0,0,0)")
    parser.add_argument("--config", metavar="FILE.toml", help="TOML file setting any parameter")
    parser.add_argument("--reference", choices=("paper", "optimal", "onboard"), default=None,
                        help="what the controller tracks (default paper)")


def _scenario_from_args(args: argparse.Namespace):
    overrides: dict[str, Any] = {}
    if args.config:
        overrides.update(load_config(args.config))
    for flag, key in (("x0", "x0_mm"), ("y0", "y0_mm"), ("phi0", "phi0_deg"),
                      ("t_end", "t_end_s"), ("rate", "control_rate_hz")):
        v = getattr(args, flag, None)
        if v is not None:
            overrides[key] = v
    if getattr(args, "reference", None):
        overrides["reference"] = args.reference
    if getattr(args, "noise", False):
        overrides["sensor_noise"] = True
    if getattr(args, "plant", None):
        overrides["plant"] = args.plant
    if getattr(args, "sensing", None):
        overrides["sensing"] = args.sensing
    if getattr(args, "encoder_speed", None):
        overrides["encoder_speed"] = args.encoder_speed
    if getattr(args, "observer", None):
        overrides["observer"] = args.observer
    if getattr(args, "target", None):
        parts = args.target.split(",")
        try:
            xt, yt, pt = (float(v) for v in parts)
        except ValueError:
            raise ConfigError(f"--target must be X_MM,Y_MM,PHI_DEG, got {args.target!r}") from None
        overrides.update(x_target_mm=xt, y_target_mm=yt, phi_target_deg=pt)
    speed = getattr(args, "process_speed", None)
    if speed is not None:
        from sheetsteer.scenario import on_the_fly_scenario

        if speed <= 0:
            raise ConfigError(f"--process-speed must be > 0, got {speed:g}")
        overrides.pop("process_speed_mm_s", None)  # the flag wins over the config
        return on_the_fly_scenario(speed, timing_error_mm=args.timing_error or 0.0,
                                   **overrides)
    if getattr(args, "timing_error", None) is not None:
        raise ConfigError("--timing-error needs --process-speed (on-the-fly registration)")
    return paper_scenario(**overrides)


def summary_table(s: dict[str, Any]):
    """The short table printed after a run (a rich table)."""
    from rich.text import Text

    from sheetsteer.ui.console import key_value_table

    f = s["final"]
    tc = s["t_converged_s"]
    seq = " ".join(m["mode"] for m in s["modes"])
    if len(seq) > 60:
        seq = seq[:57] + "..."
    converged = Text.assemble(("yes", "green") if s["converged"] else ("NO", "bold red"),
                              f" at t = {tc:.3f} s" if tc is not None else "")
    rows = [
        ("converged", converged),
        *((("optimality", f"{s['optimality']:.2f} x optimal ({s['reference']} reference; "
            + (f"T* = {s['t_optimal_s']:.4f} s)" if s.get("t_optimal_s") is not None
               else f"minimum travel {s['travel_optimal_mm']:.1f} mm)")),)
          if s.get("optimality") is not None else ()),
        ("final x, y", f"{f['x_mm']:+.2e} mm, {f['y_mm']:+.2e} mm"),
        ("final phi", f"{f['phi_deg']:+.2e} deg"),
        ("final wheel speeds", f"{f['theta1_dot_rad_s']:+.1e}, {f['theta2_dot_rad_s']:+.1e} rad/s"),
        ("final steering", f"{f['phi1_deg']:+.1e}, {f['phi2_deg']:+.1e} deg"),
        ("switches", f"{s['switch_count']}   ({seq})"),
        ("max |steering|", f"{s['max_abs_steering_deg']:.2f} deg"),
        ("max |delta|", f"{s['max_abs_delta_mm_s']:.2e} mm/s"),
        *((("correction distance", f"{s['correction_distance_mm']} mm"),
           ("timing error", f"{s['timing_error_mm']:+.2e} mm")) if "timing_error_mm" in s else ()),
        ("steering jump q1->q4", "n/a (no q1->q4 switch)"
         if s["steering_jump_q1_q4_deg"] is None else f"{s['steering_jump_q1_q4_deg']:.4f} deg"),
        *((("estimation rms x, y", f"{1e3 * s['estimation_rms_x_mm']:.2f} um, "
            f"{1e3 * s['estimation_rms_y_mm']:.2f} um "
            f"(max y {1e3 * s['estimation_max_y_mm']:.2f} um)"),
           ("estimation rms phi", f"{s['estimation_rms_phi_deg']:.2e} deg"),
           ("blind", f"{s['blind_s']:.4f} s without any sheet reading"))
          if "estimation_rms_y_mm" in s else ()),
        *((("slip estimate error", f"{s['rms_slip_estimate_error_mm_s']:.3f} mm/s rms, "
            f"{s['max_slip_estimate_error_mm_s']:.3f} mm/s max"),)
          if "max_slip_estimate_error_mm_s" in s else ()),
        ("termination", s["termination"]),
    ]
    return key_value_table(rows)


def format_summary(s: dict[str, Any]) -> str:
    """The short table printed after a run, as plain text."""
    from sheetsteer.ui.console import render_plain

    return render_plain(summary_table(s))


@contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a Ctrl-C until the block (a few renames) is done, then raise it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda *_: caught.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


def _missing_dirs(folder: Path) -> list[Path]:
    """The folders that creating ``folder`` would create, innermost first."""
    out = []
    while not folder.exists():
        out.append(folder)
        folder = folder.parent
    return out


def write_outputs(out: Path, files: dict[str, Any], remove: tuple[str, ...] = ()) -> None:
    """Write a run's files to ``out`` all at once, or not at all.

    ``files`` maps a name to a writer ``f(path)``.  Everything is written into
    a staging folder inside ``out`` first and then renamed into place with
    Ctrl-C held, so an interruption or an error leaves ``out`` as it was (and
    removes any folder made for it).  ``remove`` names stale files to delete.
    """
    made = _missing_dirs(out)
    committed = False
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".sheetsteer-partial-", dir=out))
        try:
            for name, write in files.items():
                write(stage / name)
            with _sigint_held():
                for name in files:
                    os.replace(stage / name, out / name)
                for name in remove:
                    (out / name).unlink(missing_ok=True)
                committed = True
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    finally:
        if not committed:
            for d in made:
                try:
                    d.rmdir()
                except OSError:
                    break


def check_out_dir(text: str, what: str = "--out") -> Path:
    """Validate --out before any work: it must be (or be creatable as) a writable folder."""
    if not text.strip():
        raise ConfigError(f"{what} must name a folder, got an empty string")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{what} {out} exists and is not a folder")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{what} {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {out}: {parent} is not writable")
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    from sheetsteer.plots import FIGURE_FILES, figures, save_figure
    from sheetsteer.simulate import simulate
    from sheetsteer.ui.console import ProgressBar, print_table
    from sheetsteer.ui.interrupt import CtrlC

    sc = _scenario_from_args(args)  # every input is validated before anything is written
    out = check_out_dir(args.out)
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
        # figures of an earlier run would no longer match: --no-figures removes them
        # files of an earlier run would no longer match: a continuous run removes samples.csv
        stale = (FIGURE_FILES if args.no_figures else ()) + (
            ("samples.csv",) if res.samples is None else ())
        write_outputs(out, files, remove=tuple(stale))
    except KeyboardInterrupt:
        raise Interrupted(f"{out} is left as it was; run it again to simulate") from None
    except OSError as exc:
        raise ConfigError(f"cannot write to --out {out}: {exc.strerror or exc}") from None
    print(f"sheetsteer simulate: x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, "
          f"phi0 = {sc.phi0_deg:g} deg -> target "
          f"({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g})")
    print_table(summary_table(summary))
    note = (" (includes loading the compiled engine from numba's cache, or compiling it on "
            "the first run after an install: `sheetsteer warmup` compiles it ahead)"
            if summary.get("wall_time_includes_compile")
            else "")
    print(f"  engine {res.engine}, run time {res.wall_time_s:.3f} s{note}")
    print(f"  wrote {out}/summary.json, trajectory.csv"
          + ("" if res.samples is None else ", samples.csv")
          + ("" if args.no_figures else ", fig5-fig8 PNGs"))
    if not res.success:
        sys.stderr.write(f"sheetsteer: run stopped early: {res.message}\n")
        return EXIT_RUN_FAILED
    if not summary["converged"]:
        print(f"  not within the final limits by t = {sc.t_end_s:g} s: "
              + not_converged_hint(sc))
    return EXIT_OK


#: the filter's acceleration noise [rad/s^2/sqrt(Hz)] that speed readings want, its default
#: (README, "Sensing": a reading lagging by half its window tells the filter the speed only
#: to sqrt(q_a W/3), 0.8 rad/s at 20)
SPEED_READING_ACCEL_SIGMA = 1.0


def not_converged_hint(sc) -> str:
    """What to try when a run ends outside the final limits (one clause)."""
    enc, q_a = sc.sensing.encoder_speed, sc.observer.obs_accel_sigma_rad_s2
    if sc.sensing.sensing == "edges" and enc != "counts" and q_a > SPEED_READING_ACCEL_SIGMA:
        return (f"with encoder_speed = {enc!r} the filter wants obs_accel_sigma_rad_s2 = "
                f"{SPEED_READING_ACCEL_SIGMA:g}, its default (it is {q_a:g} in this run's "
                "config): see README, Sensing")
    return "a larger error may need a longer --t-end"


def cmd_export(args: argparse.Namespace) -> int:
    from sheetsteer.export import c as export_c
    from sheetsteer.problem import Problem

    if args.export_kind == "fmu":
        return cmd_export_fmu(args)
    sc = _scenario_from_args(args)  # every input is validated before anything is written
    out = check_out_dir(args.dir, "DIR")
    texts = export_c.sources(Problem.from_scenario(sc))
    try:
        write_outputs(out, {name: (lambda p, t=text: p.write_text(t))
                            for name, text in texts.items()})
    except KeyboardInterrupt:
        raise Interrupted(f"{out} is left as it was; run it again to export") from None
    except OSError as exc:
        raise ConfigError(f"cannot write to {out}: {exc.strerror or exc}") from None
    if not args.quiet:
        print(f"sheetsteer export c: wrote {', '.join(texts)} to {out}")
        print(f"  build the replay program: cc -std=c99 -O2 {out}/*.c -lm -o replay")
    return EXIT_OK


def _refuse_fmu_rate(args: argparse.Namespace) -> None:
    """When the rate alone broke the scenario (more control periods than a run holds), say
    so as the FMU's --rate and its range, not as the trajectory rows an FMU never records."""
    rate = args.rate if args.rate is not None else load_config(args.config)["control_rate_hz"]
    try:  # the same inputs at simulate --rate's default
        sc = _scenario_from_args(argparse.Namespace(**{**vars(args), "rate": 2000.0}))
    except ConfigError:
        return  # something else is wrong: its own message
    if not isinstance(rate, (int, float)) or not rate * sc.t_end_s > MAX_OUTPUT_ROWS:
        return
    raise ConfigError(
        f"--rate (control_rate_hz) must be in {MIN_RATE_HZ:g} .. "
        f"{MAX_OUTPUT_ROWS / sc.t_end_s:g} Hz for "
        f"t_end_s = {sc.t_end_s:g} s, got {rate:g}: the FMU steps once per control period "
        f"and its default experiment runs 0 .. t_end_s, at most {MAX_OUTPUT_ROWS:.0e} steps "
        "(as one run of simulate --rate)") from None


def cmd_export_fmu(args: argparse.Namespace) -> int:
    from sheetsteer.export import fmu
    from sheetsteer.problem import Problem

    if args.rate is not None and args.rate <= 0:
        raise ConfigError(f"--rate must be > 0, got {args.rate:g}")
    if args.rate is None and "control_rate_hz" not in (load_config(args.config)
                                                        if args.config else {}):
        args.rate = 2000.0  # the FMUs are sampled: simulate --rate's default
    try:
        sc = _scenario_from_args(args)  # every input is validated before anything is written
    except ConfigError:
        _refuse_fmu_rate(args)
        raise
    out = Path(args.out)
    if out.suffix.lower() != ".fmu":
        raise ConfigError(f"--out must name a .fmu file, got {args.out!r}")
    out = check_out_file(args.out)  # a file name, its folder not a file
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: the folder {out.parent} does not exist")
    try:
        pb = Problem.from_scenario(sc)
        fmu.write_fmu(pb, args.kind, out)
    except fmu.FmuError as exc:
        raise ConfigError(str(exc)) from None
    except KeyboardInterrupt:
        raise Interrupted(f"{out} is left as it was; run it again to export") from None
    except OSError as exc:
        raise ConfigError(f"cannot write --out {out}: {exc.strerror or exc}") from None
    if not args.quiet:
        print(f"sheetsteer export fmu: wrote {out} (FMI 3.0 co-simulation, {args.kind}, "
              f"{fmu.platform_tuple()}, {sc.sampled.control_rate_hz:g} Hz)")
    return EXIT_OK


def cmd_describe(args: argparse.Namespace) -> int:
    from sheetsteer.nips.automaton import build_automaton
    from sheetsteer.problem import MODE0

    sc = _scenario_from_args(args)
    out = None if args.out is None else check_out_file(args.out)
    aut = build_automaton(sc.switching)
    if args.format == "dot":
        text = aut.to_dot(init=MODE0)
    else:
        text = aut.describe(init=f"{MODE0.value} with the sheet at rest at (x0, y0, phi0), "
                            "wheels still, steering zero") + "\n"
    if out is None:
        sys.stdout.write(text)
        return EXIT_OK
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        from sheetsteer.files import write_text_atomic

        write_text_atomic(out, text)
    except OSError as exc:
        raise ConfigError(f"cannot write --out {out}: {exc.strerror or exc}") from None
    return EXIT_OK


def cmd_warmup(args: argparse.Namespace) -> int:
    from sheetsteer.engines import fast

    seconds = fast.warmup()
    where = os.environ.get("NUMBA_CACHE_DIR") or "numba's default (__pycache__ or user cache)"
    state = f"cached in {where}" if fast.CACHE_ENABLED else "in memory only (no writable cache)"
    print(f"fast engine ready in {seconds:.2f} s (compile or cache load), {state}")
    return EXIT_OK


def check_out_file(text: str) -> Path:
    """Validate a table's --out before any work: a file name in a writable folder."""
    if not text.strip():
        raise ConfigError("--out must name a file, got an empty string")
    out = Path(text)
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name")
    if out.parent.exists() and not out.parent.is_dir():
        raise ConfigError(f"--out {out}: {out.parent} is a file, not a folder")
    check_out_dir(str(out.parent), f"--out {out}: the folder")
    return out


def cmd_sweep(args: argparse.Namespace) -> int:
    from sheetsteer.scenario import TIMING_ERROR_KEY
    from sheetsteer.studies.sweep import (
        DEFAULT_CHUNK_SIZE,
        DEFAULT_RANGES,
        MAX_RUNS,
        ON_THE_FLY_RANGES,
        is_on_the_fly,
        parse_range,
        sweep,
    )
    from sheetsteer.studies.sweep_summary import (
        plot_capture_map,
        plot_final_errors,
        summary_table,
    )
    from sheetsteer.ui.console import RunsProgress, print_table

    _check_int("--seed", args.seed, 0, why=" (a SeedSequence entropy)")
    _check_int("--n", args.n, 1, MAX_RUNS, why=" (runs in one sweep)")
    vary = {}
    for item in args.vary:
        if "=" not in item:
            raise ConfigError(f"--vary must be NAME=LO:HI, got {item!r}")
        name, text = item.split("=", 1)
        vary[name.strip()] = parse_range(f"--vary {name.strip()}", text)
    base = load_config(args.config) if args.config else {}
    speed = args.process_speed
    if speed is not None:
        if speed <= 0:
            raise ConfigError(f"--process-speed must be > 0 mm/s, got {speed:g}")
        base["process_speed_mm_s"] = speed  # the flag wins over the config
    if args.reference is not None:
        base["reference"] = args.reference  # the flag wins over the config
    if args.rate is not None:
        if args.rate <= 0:
            raise ConfigError(f"--rate must be > 0 Hz, got {args.rate:g}")
        base["control_rate_hz"] = args.rate
    for key, value in (("plant", args.plant), ("sensing", args.sensing),
                       ("observer", args.observer),
                       ("sensor_noise", True if args.noise else None)):
        if value is not None:
            base[key] = value
    if "process_speed_mm_s" in vary and vary["process_speed_mm_s"][0] <= 0:
        raise ConfigError("--vary process_speed_mm_s: an on-the-fly sweep needs LO > 0")
    on_the_fly = is_on_the_fly(base) or "process_speed_mm_s" in vary
    if args.timing_error is not None and not on_the_fly:
        raise ConfigError("--timing-error needs --process-speed (on-the-fly registration)")
    if on_the_fly and args.x0 is not None:
        raise ConfigError("--x0 does not apply on the fly (x follows the schedule): vary the "
                          "sheet's lead on it with --timing-error LO:HI")
    ranges = dict(ON_THE_FLY_RANGES if on_the_fly else DEFAULT_RANGES)
    for flag, name in (("x0", "x0_mm"), ("y0", "y0_mm"), ("phi0", "phi0_deg"),
                       ("timing_error", TIMING_ERROR_KEY)):
        text = getattr(args, flag)
        if text is not None:
            ranges[name] = parse_range(f"--{flag.replace('_', '-')}", text)
    ranges.update(vary)
    if args.cases is None and args.n is None:
        raise ConfigError("--n is required (or give --cases FILE.csv)")
    out = check_out_file(args.out)
    fmt = args.format or ("csv" if out.suffix.lower() == ".csv" else "parquet")
    parts = out.with_name(out.name + ".parts")
    progress = RunsProgress("sweep", enabled=not args.quiet)
    try:
        res = sweep(args.n, seed=args.seed, ranges=ranges, sampling=args.sampling,
                    cases_csv=args.cases, base=base, out=out, fmt=fmt, workers=args.workers,
                    chunk_size=DEFAULT_CHUNK_SIZE if args.chunk_size is None
                    else args.chunk_size, scheduler=args.scheduler, resume=args.resume,
                    progress=progress, optimality=True if args.optimality else None)
    except KeyboardInterrupt:
        progress.close()
        kept = len(list(parts.glob("chunk-*.parquet"))) if parts.is_dir() else 0
        if kept:
            raise Interrupted(f"{kept} chunk(s) of runs are kept in {parts}; rerun with "
                              "--resume to go on from there") from None
        raise Interrupted(f"no run finished; {out} was not written") from None
    mode = f", on the fly at {speed:g} mm/s" if speed is not None else ""
    print(f"sheetsteer sweep: {res.n_runs} runs{mode}, seed {args.seed}, "
          f"{res.workers or 'in-process'} worker(s), table {res.path}")
    print_table(summary_table(res.summary))
    if not args.no_plots:
        stem = out.with_suffix("")
        try:
            plot_capture_map(res.table, Path(f"{stem}_capture.png"))
            plot_final_errors(res.table, Path(f"{stem}_final_errors.png"))
        except KeyboardInterrupt:
            again = ("rerun with --resume to make them without running the sweep again"
                     if fmt == "parquet" else "rerun to make them (a CSV table cannot be "
                     "resumed: its runs run again)")
            raise Interrupted(f"the table {res.path} is complete; the plots were cut short: "
                              f"{again}") from None
        print(f"  plots: {stem}_capture.png, {stem}_final_errors.png")
    if res.chunks_skipped:
        print(f"  resumed: {res.chunks_skipped} chunk(s) kept, {res.chunks_run} run now")
    if res.chunks_run:
        print(f"  compile/cache load {res.compile_s:.2f} s, worker start-up "
              f"{res.startup_s:.2f} s (both excluded below)")
        print(f"{res.runs_per_s:.1f} runs/s")
    else:
        print("  every run was on disk already: none run now")
    status = res.table.column("status").to_pylist()
    if status and all(st in ("invalid", "infeasible") for st in status):
        first = res.table.column("message").to_pylist()[0]
        print(f"sheetsteer sweep: error: every run was {status[0]}; the first: {first}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def cmd_robustness(args: argparse.Namespace) -> int:
    from sheetsteer.studies.robustness import parse_factor, robustness_study, yield_table
    from sheetsteer.studies.sweep import MAX_RUNS
    from sheetsteer.ui.console import RunsProgress, print_table

    factors = dict(parse_factor(f) for f in args.factor) or None
    base = load_config(args.config) if args.config else {}
    if args.observer is not None:
        base["observer"] = args.observer  # the flag wins over the config
    _check_int("--n", args.n, 1, MAX_RUNS, why=" (runs per level)")
    _check_int("--seed", args.seed, 0, why=" (a SeedSequence entropy)")
    check_out_dir(args.out)
    progress = RunsProgress("level", enabled=not args.quiet)

    def on_level(text: str) -> None:
        progress.label = text  # the next level's bar says which level it is

    try:
        res = robustness_study(factors, n=args.n, seed=args.seed, base=base, out_dir=args.out,
                               workers=args.workers, progress=progress, sensing=args.sensing,
                               resume=args.resume, on_level=on_level)
    except KeyboardInterrupt:
        progress.close()
        raise Interrupted(f"the levels finished so far have their tables in {args.out} and "
                          "yield.json was not written: rerun with --resume to go on from "
                          "there") from None
    on = " on edge-sensor estimates" if res["base"].get("sensing") == "edges" else ""
    print(f"sheetsteer robustness: {args.n} runs per level{on}, seed {args.seed}")
    print_table(yield_table(res["rows"]))
    print(f"  wrote {args.out}/yield.json, yield.csv, yield.png and one table per level")
    return EXIT_OK


def cmd_plan(args: argparse.Namespace) -> int:
    from sheetsteer.problem import plan_of

    sc = _scenario_from_args(args)
    out = check_out_file(args.out)  # before the solve: a file name in a writable folder
    p = plan_of(sc)  # PlanInfeasible is a ConfigError: one line, exit 2
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        from sheetsteer.files import write_text_atomic

        write_text_atomic(out, p.to_csv())
    except OSError as exc:
        raise ConfigError(f"cannot write --out {out}: {exc.strerror or exc}") from None
    if not args.quiet:
        s = p.summary()
        what = (f"travel {p.travel_mm:.3f} mm at {p.process_speed_mm_s:g} mm/s, "
                if p.process_speed_mm_s > 0 else "")
        print(f"sheetsteer plan: ({sc.x0_mm:g}, {sc.y0_mm:g}, {sc.phi0_deg:g} deg) -> "
              f"({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g} deg): "
              f"T = {p.T_s:.4f} s, {what}max |steering| {s['max_abs_steering_deg']:.2f} deg, "
              f"solve {p.solve_time_s:.3f} s ({p.iterations} iterations)")
        print(f"  wrote {out} ({len(p.t)} rows)")
    return EXIT_OK


COMMANDS = {"simulate": cmd_simulate, "describe": cmd_describe, "warmup": cmd_warmup,
            "sweep": cmd_sweep, "robustness": cmd_robustness, "plan": cmd_plan,
            "export": cmd_export}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        sys.stderr.write(f"sheetsteer: error: {exc}\n")
        return EXIT_BAD_INPUT
    except MissingDependency as exc:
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
