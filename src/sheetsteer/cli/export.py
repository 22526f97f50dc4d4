"""``sheetsteer export c`` (C99 sources and replay.c) and ``export fmu`` (FMI 3.0 FMUs).

``export c --out DIR`` writes the sources into DIR; the old ``export c DIR`` (a
positional folder) still does, with a note.  ``export fmu --out FILE.fmu`` names
the one archive it writes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_OK, Interrupted
from sheetsteer.cli.outputs import check_out_dir, check_out_file, note, write_outputs
from sheetsteer.cli.params import scenario_params
from sheetsteer.scenario import MAX_OUTPUT_ROWS, ConfigError, scenario_from_params


def _scenario_parents() -> list:
    """The scenario options of ``simulate`` an export takes, so that its references match."""
    return [P.pose_options(t_end="simulated time [s] (the plan's horizon)"), P.config_options(),
            P.reference_options("what the controller tracks (default paper)")]


def register(sub) -> None:
    """Add ``export`` and its kinds ``c`` and ``fmu`` to the subcommands ``sub``."""
    ex = sub.add_parser("export", help="the controller for a rig: C99 sources (export c), "
                        "FMUs (export fmu)",
                        description="Export the sampled controller for a rig: as C99 sources "
                        "(export c) or as FMI 3.0 co-simulation FMUs (export fmu).")
    kinds = ex.add_subparsers(dest="export_kind", required=True, parser_class=P.Parser,
                              metavar="KIND")
    ec = kinds.add_parser(
        "c", help="write the sampled controller as a self-contained C99 library, with replay.c",
        description="Write the sampled controller of a scenario (the automaton, the four laws, "
        "the references, the parameters with this scenario's values as defaults) as C99 "
        "sources into --out DIR, with replay.c, a program that replays a samples.csv. Build: "
        "cc -std=c99 -O2 DIR/*.c -lm -o replay",
        parents=[*_scenario_parents(), P.export_loop_options(), P.sensing_options(),
                 P.out_options(None, "the folder to write the sources to"),
                 P.quiet_options("print nothing but errors")])
    ec.add_argument("dir", nargs="?", metavar="DIR",
                    help="the folder, as the old spelling `export c DIR` gave it (use --out)")
    ec.add_argument("--rate", type=P.finite, metavar="HZ",
                    help="control rate [Hz] of the observer under --sensing edges (default: "
                    f"the config's control_rate_hz, else {P.DEFAULT_RATE_HZ:g} under --sensing "
                    "edges, --noise or --plant compliant); the controller itself takes the "
                    "sample time at each step")
    ec.set_defaults(run=run_c)
    ef = kinds.add_parser(
        "fmu", help="write an FMI 3.0 co-simulation FMU of the controller, the plant or the loop",
        description="Build an FMI 3.0 co-simulation FMU (C sources and a binary for this "
        "platform, built with the system compiler) of the sampled controller (measurements in, "
        "commands and mode out), the rigid plant with its actuators and sensors (commands in, "
        "measurements out) or the closed loop of `simulate --rate`. Needs FMPy's FMI headers "
        "(pip install 'sheetsteer[fmu]').",
        parents=[*_scenario_parents(), P.export_loop_options(), P.sensing_options(),
                 P.quiet_options("print nothing but errors")])
    ef.add_argument("--kind", required=True, choices=("controller", "plant", "closed-loop",
                                                      "controller-sensors"),
                    help="what the FMU holds")
    ef.add_argument("--out", required=True, metavar="FILE.fmu",
                    help="the FMU to write: one archive, in a folder that exists")
    ef.add_argument("--rate", type=P.finite, metavar="HZ",
                    help="control rate [Hz] (default: the config's control_rate_hz, else 2000)")
    ef.set_defaults(run=run_fmu)


def _c_folder(args: argparse.Namespace) -> str:
    """--out DIR, or the old positional DIR (with a note); not two different folders."""
    if args.dir is None:
        if args.out is None:
            raise ConfigError("export c needs --out DIR, the folder to write the sources to")
        return args.out
    if args.out is not None and Path(args.out) != Path(args.dir):
        raise ConfigError(f"export c: two folders, DIR {args.dir!r} and --out {args.out!r}: "
                          "give --out DIR only")
    note(args, f"`export c DIR` is `export c --out {args.dir}` now (--out is the folder of "
         "every command); the old spelling keeps working")
    return args.dir


def export_params(args: argparse.Namespace, sampled: bool = False) -> dict:
    """The flat parameters of an export's command line (--config read once, then the
    flags), with simulate --rate's default (DEFAULT_RATE_HZ) where neither --rate nor the
    config sets ``control_rate_hz`` and the export is sampled: an FMU always
    (``sampled``), the C under --sensing edges, --noise or --plant compliant (the
    controller alone takes the sample time at each step)."""
    params = scenario_params(args)
    sampled = (sampled or params.get("sensing") == "edges" or bool(params.get("sensor_noise"))
               or params.get("plant") == "compliant")
    if sampled and "control_rate_hz" not in params:
        params["control_rate_hz"] = P.DEFAULT_RATE_HZ
    return params


def run_c(args: argparse.Namespace) -> int:
    """Write the C sources of the scenario's controller into the folder, all or nothing."""
    from sheetsteer.export import c as export_c
    from sheetsteer.problem import Problem

    folder = _c_folder(args)
    # every input is validated before anything is written
    sc = scenario_from_params(export_params(args))
    out = check_out_dir(folder, "--out" if args.dir is None else "DIR")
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


def _refuse_fmu_rate(params: dict) -> None:
    """When the rate alone broke the scenario (more control periods than a run holds), say
    so as the FMU's --rate and its range, not as the trajectory rows an FMU never records."""
    from sheetsteer.model.ranges import MIN_RATE_HZ

    rate = params["control_rate_hz"]
    try:  # the same inputs at simulate --rate's default
        sc = scenario_from_params({**params, "control_rate_hz": P.DEFAULT_RATE_HZ})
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


def run_fmu(args: argparse.Namespace) -> int:
    """Build the FMU of the scenario and write it (its folder must exist)."""
    from sheetsteer.export import fmu
    from sheetsteer.problem import Problem

    params = export_params(args, sampled=True)  # a flag's own range is refused here
    try:
        sc = scenario_from_params(params)  # every input is validated before anything is written
    except ConfigError:
        _refuse_fmu_rate(params)
        raise
    if args.kind == "controller-sensors" and not fmu.is_edges(sc):
        raise ConfigError("--kind controller-sensors steps on raw edge-sensor and encoder "
                          "readings: it needs --sensing edges (or sensing = \"edges\" in "
                          "--config), the observer and automaton the readings come from")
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
