"""``sheetsteer animate`` and ``--animate FILE``: a run or a train as a GIF or an MP4.

``sheetsteer animate RUN_DIR`` animates what ``simulate --out RUN_DIR`` wrote, or sheets
of what ``train --out RUN_DIR`` ran (``--sheets A:B``, simulated again); ``sheetsteer
animate`` with simulate's scenario options and no RUN_DIR simulates that run first.
``simulate --animate FILE`` and ``train --animate FILE`` write one beside their outputs.
The library's side is :mod:`sheetsteer.viz`.

Bad input (a suffix other than .gif or .mp4, --fps <= 0, a missing folder) is one line
and exit 2 before any work; an .mp4 without ffmpeg is one line and exit 3; Ctrl-C stops
between frames and leaves no file (exit 130).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sheetsteer.cli import parser as P
from sheetsteer.cli.exits import EXIT_OK, Interrupted
from sheetsteer.cli.params import FLAG_PARAMS
from sheetsteer.scenario import ConfigError

#: playback defaults: frames per second, the movie's length when --speed is not given [s]
#: (the whole run in that time: at most 201 frames at 20 fps), dpi
DEFAULT_FPS, DEFAULT_MOVIE_S, DEFAULT_DPI = 20.0, 10.0, 80.0
#: the sheets of a train shown unless --sheets says
DEFAULT_TRAIN_SHEETS = (0, 3)


def playback_options():
    """``--fps``, ``--speed``, ``--frames``, ``--dpi`` (a parent parser)."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("playback")
    g.add_argument("--fps", type=P.finite, default=DEFAULT_FPS, metavar="F",
                   help=f"frames per second of the movie (default {DEFAULT_FPS:g})")
    g.add_argument("--speed", type=P.finite, default=None, metavar="K",
                   help="playback speed: simulated seconds per second of movie, e.g. 0.1 for "
                   f"ten times slower than real time (default: the whole run in "
                   f"{DEFAULT_MOVIE_S:g} s of movie)")
    g.add_argument("--frames", type=P.integer, default=None, metavar="N",
                   help="keep only the first N frames (default: the whole run)")
    g.add_argument("--dpi", type=P.finite, default=DEFAULT_DPI, metavar="D",
                   help=f"resolution of the 8 x 5.4 inch frame (default {DEFAULT_DPI:g})")
    return p


def animate_option(what: str):
    """``--animate FILE`` and the playback options, for ``simulate`` and ``train``."""
    p = argparse.ArgumentParser(add_help=False, parents=[playback_options()])
    p.add_argument("--animate", metavar="FILE.gif|FILE.mp4", default=None,
                   help=f"also write {what} as an animation (.mp4 needs ffmpeg; see "
                   "`sheetsteer animate --help`)")
    return p


def register(sub) -> None:
    """Add ``animate`` to the subcommands ``sub``."""
    a = sub.add_parser(
        "animate", help="a run or a train of sheets as a GIF or MP4",
        description="Draw a run as a movie: the sheet's outline moving through the nips, the "
        "wheels at their steering angles (and a trace of them), the edge sensors and their "
        "readings (sensing edges), the feeder and transfer nips (on the fly), the time and "
        "the mode. RUN_DIR is what `simulate --out` wrote, or what `train --out` wrote "
        "(its --sheets simulated again); without RUN_DIR the scenario options below are "
        "simulated first.",
        parents=[P.pose_options(), P.config_options(), P.reference_options(),
                 P.loop_options(), P.sensing_options(), playback_options(),
                 P.quiet_options()])
    a.add_argument("run_dir", nargs="?", metavar="RUN_DIR",
                   help="a folder that `sheetsteer simulate --out` or `train --out` wrote")
    a.add_argument("--out", default="animation.gif", metavar="FILE.gif|FILE.mp4",
                   help="the movie (default ./animation.gif); .mp4 needs ffmpeg")
    a.add_argument("--sheets", metavar="A:B", default=None,
                   help="a train's RUN_DIR: its sheets A..B-1 (default "
                   f"{DEFAULT_TRAIN_SHEETS[0]}:{DEFAULT_TRAIN_SHEETS[1]})")
    a.add_argument("--upstream-nip", type=P.finite, metavar="MM", default=None,
                   help="on the fly, a single run: where the feeder nip is drawn (default "
                   "150 mm upstream, a train's)")
    a.add_argument("--transfer-nip", type=P.finite, metavar="MM", default=None,
                   help="on the fly, a single run: where the transfer nip is drawn (default "
                   "280 mm downstream)")
    a.set_defaults(run=run)


def parse_sheets(text: str | None, n_sheets: int | None = None) -> range:
    """``A:B`` -> range(A, B) of a train's sheets (ConfigError naming ``--sheets``)."""
    if text is None:
        a, b = DEFAULT_TRAIN_SHEETS
        return range(a, b if n_sheets is None else min(b, n_sheets))
    try:
        a_text, b_text = text.split(":")
        a, b = int(a_text), int(b_text)
    except ValueError:
        raise ConfigError(f"--sheets must be A:B (sheets A..B-1), got {text!r}") from None
    if not 0 <= a < b:
        raise ConfigError(f"--sheets A:B needs 0 <= A < B, got {text!r}")
    if n_sheets is not None and b > n_sheets:
        raise ConfigError(f"--sheets {text}: the train has sheets 0..{n_sheets - 1}")
    return range(a, b)


def movie_target(text: str) -> Path:
    """The movie's path, checked before any work: its suffix, its folder (and ffmpeg)."""
    from sheetsteer.cli.outputs import check_out_file
    from sheetsteer.viz.movie import check_movie_path

    if not text.strip():
        raise ConfigError("--out must name a .gif or .mp4 file, got an empty string")
    check_movie_path(text)
    return check_out_file(text)


def playback_speed(track, args: argparse.Namespace) -> float:
    """``--speed``, or its default: ``track``'s whole clock in :data:`DEFAULT_MOVIE_S`."""
    speed = getattr(args, "speed", None)
    if speed is not None:
        return speed
    duration = track.end_s - track.start_s
    return duration / DEFAULT_MOVIE_S if duration > 0 else 1.0


def write(track, out: Path, args: argparse.Namespace, check) -> tuple[int, float]:
    """Write ``track`` to ``out`` with the playback options, a progress bar, atomically.

    Returns the number of frames written and the playback speed.
    """
    from sheetsteer.cli.outputs import made_folders
    from sheetsteer.ui.console import ProgressBar
    from sheetsteer.viz.frames import frame_times
    from sheetsteer.viz.movie import write_movie

    fps, frames, dpi = (getattr(args, k, d) for k, d in (
        ("fps", DEFAULT_FPS), ("frames", None), ("dpi", DEFAULT_DPI)))
    speed = playback_speed(track, args)
    n = len(frame_times(track, fps, speed, frames))
    try:
        with made_folders(out.parent), ProgressBar("animate", n, "frames",
                                                   enabled=not args.quiet,
                                                   number=".0f") as bar:
            out.parent.mkdir(parents=True, exist_ok=True)
            return write_movie(track, out, fps=fps, speed=speed, frames=frames, dpi=dpi,
                               progress=lambda i, _n: bar.update(i), check=check), speed
    except OSError as exc:
        raise ConfigError(f"cannot write --out {out}: {exc.strerror or exc}") from None


def _scenario_given(args: argparse.Namespace) -> list[str]:
    flags = [flag for dest, (flag, _) in FLAG_PARAMS.items() if getattr(args, dest, None)
             is not None]
    return flags + [f for f, d in (("--config", "config"), ("--target", "target"))
                    if getattr(args, d, None)]


def run(args: argparse.Namespace) -> int:
    """``sheetsteer animate``: build the track (read, or simulate), then write the movie."""
    from sheetsteer.ui.interrupt import CtrlC
    from sheetsteer.viz.frames import check_playback

    check_playback(args.fps, 1.0 if args.speed is None else args.speed, args.frames, args.dpi)
    out = movie_target(args.out)
    if args.run_dir is not None:
        given = _scenario_given(args)
        if given:
            raise ConfigError(f"give RUN_DIR or the scenario options ({', '.join(given)}), "
                              "not both: RUN_DIR's run is animated as it was")
    try:
        with CtrlC() as ctrl_c:
            track = build_track(args, ctrl_c.check)
            n, speed = write(track, out, args, ctrl_c.check)
    except KeyboardInterrupt:
        raise Interrupted(f"no animation was written ({out} is left as it was)") from None
    print(f"sheetsteer animate: wrote {out} ({n} frames at {args.fps:g} fps, "
          f"{speed:.3g}x real time)")
    return EXIT_OK


def build_track(args: argparse.Namespace, check):
    """The track the command line describes: RUN_DIR's run or train, or a new run."""
    from sheetsteer.viz import track as T

    nips = {"upstream_nip_mm": args.upstream_nip, "transfer_nip_mm": args.transfer_nip}
    if args.run_dir is not None:
        folder = Path(args.run_dir)
        if T.is_train_folder(folder):
            if any(v is not None for v in nips.values()):
                raise ConfigError("--upstream-nip/--transfer-nip are a train's own: RUN_DIR's "
                                  "summary.json holds them")
            train, base, seed, n_sheets = T.train_of_folder(folder)
            return train_track(train, base, seed, parse_sheets(args.sheets, n_sheets), args,
                               check)
        if args.sheets is not None:
            raise ConfigError(f"--sheets is for a train's RUN_DIR; {folder} holds no "
                              f"{T.TRAIN_TABLE}")
        return T.track_of_folder(folder, **nips)
    if args.sheets is not None:
        raise ConfigError("--sheets needs a train's RUN_DIR (what `sheetsteer train --out` "
                          "wrote)")
    from sheetsteer.cli.params import scenario_from_args
    from sheetsteer.simulate import simulate
    from sheetsteer.ui.console import ProgressBar

    sc = scenario_from_args(args)
    with ProgressBar("simulate", sc.t_end_s, "s", enabled=not args.quiet,
                     number=".2f") as bar:
        def tick(t: float) -> None:
            check()
            bar.update(t)

        res = simulate(sc, progress=tick)
    check()
    return T.track_of_result(res, **nips)


def train_track(train, base, seed, sheets: range, args, check):
    """Sheets ``sheets`` of a train, simulated again, with a progress bar."""
    from sheetsteer.ui.console import ProgressBar
    from sheetsteer.viz.track import track_of_train

    with ProgressBar("sheets", len(sheets), "sheets", enabled=not args.quiet,
                     number=".0f") as bar:
        def tick(done: int) -> None:
            check()
            bar.update(done)

        return track_of_train(train, base, seed, sheets, progress=tick)


def animate_after(args: argparse.Namespace, track_of, kept: str) -> None:
    """``--animate FILE`` of simulate or train: write the movie of ``track_of()``.

    ``kept`` says what is on disk already should Ctrl-C stop the movie.
    """
    from sheetsteer.ui.interrupt import CtrlC

    out = Path(args.animate)
    try:
        with CtrlC() as ctrl_c:
            n, speed = write(track_of(ctrl_c.check), out, args, ctrl_c.check)
    except KeyboardInterrupt:
        raise Interrupted(f"{kept}; no animation was written") from None
    print(f"  wrote {out} ({n} frames at {args.fps:g} fps, {speed:.3g}x real time)")


def check_animate(args: argparse.Namespace) -> None:
    """Validate ``--animate FILE`` and the playback options before any work."""
    if getattr(args, "animate", None) is not None:
        from sheetsteer.viz.frames import check_playback

        check_playback(args.fps, 1.0 if args.speed is None else args.speed, args.frames,
                       args.dpi)
        movie_target(args.animate)


__all__ = ["animate_after", "animate_option", "build_track", "check_animate", "parse_sheets",
           "playback_options", "register", "run"]
