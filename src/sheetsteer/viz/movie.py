"""The frames drawn by Matplotlib and written by its animation writers, atomically.

:func:`write_movie` draws a :class:`~sheetsteer.viz.track.Track` with a
:class:`matplotlib.animation.FuncAnimation`: above, the paper path seen from above
(the sheets, the steerable nips' wheels at their steering angles, the feeder and
transfer nips, the edge sensors and their readings, the observer's estimate); below, the
steering angles against time with the mode shaded and a cursor at the frame's time.
``.gif`` is written by :class:`~matplotlib.animation.PillowWriter`, ``.mp4`` by
:class:`~matplotlib.animation.FFMpegWriter` (which needs the ``ffmpeg`` program).

The movie is written to a temporary file beside the target and renamed onto it once
whole: an error or a Ctrl-C (a ``KeyboardInterrupt`` from ``check``) leaves no file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from sheetsteer.deps import MissingDependency  # noqa: E402
from sheetsteer.plots import MODE_COLOURS  # noqa: E402
from sheetsteer.scenario import ConfigError  # noqa: E402
from sheetsteer.viz.frames import check_playback, frame_at, frame_times  # noqa: E402
from sheetsteer.viz.track import Track  # noqa: E402

#: the movie formats: suffix -> Matplotlib writer name
MOVIE_SUFFIXES = {".gif": "pillow", ".mp4": "ffmpeg"}
#: a few words per mode, for the frame's caption
MODE_WORDS = {"q1": "feedback linearization", "q2": "singular wheel speed",
              "q3": "start (Kanayama)", "q4": "final approach (Kanayama)", "q5": "hold"}
#: what the nips do between a train's sheets, for the caption
NIP_WORDS = {"open": "nips open: returning to the ready state", "ready": "nips ready"}
#: a train's sheet's stage, under its number
STAGE_WORDS = {"feeder": "held by the feeder", "steered": "steered",
               "transfer": "held by the transfer nip"}
SHEET_FILL, SHEET_EDGE = "#f3efe2", "#8a7a4a"
READ_COLOUR, NO_READ_COLOUR = "#1f4e9c", "#999999"


def check_movie_path(path: str | Path) -> Path:
    """The movie's path, its suffix checked (``.gif`` or ``.mp4``, any case).

    Raises
    ------
    ConfigError
        Any other suffix (the message names ``--out`` and the formats).
    MissingDependency
        ``.mp4`` without the ``ffmpeg`` program on the PATH.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise ConfigError(f"--out must name a .gif or .mp4 file, got {str(path)!r}")
    if suffix == ".mp4" and not animation.FFMpegWriter.isAvailable():
        raise MissingDependency("an .mp4 animation needs the ffmpeg program, which is not on "
                                "the PATH: install ffmpeg (e.g. apt-get install ffmpeg), or "
                                "write a .gif")
    return path


def _writer(path: Path, fps: float):
    if path.suffix.lower() == ".gif":
        return animation.PillowWriter(fps=fps)
    return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


def _view(track: Track) -> tuple[tuple[float, float], tuple[float, float]]:
    """The axes' limits [mm]: every sheet in its window, the nips and the sensors."""
    sc = track.scenario
    L, W = sc.sheet_length_mm, sc.sheet_width_mm
    xs, ys = [0.0], [sc.mechanism.b_mm, -sc.mechanism.b_mm]
    from sheetsteer.viz.frames import sheet_corners

    for span in track.spans:
        for k in np.unique(np.linspace(0, len(span.t) - 1, 25).astype(int)):
            c = sheet_corners(*span.pose[k], L, W)
            xs += list(c[:, 0])
            ys += list(c[:, 1])
    for d in (track.transfer_nip_mm, None if track.upstream_nip_mm is None
              else -track.upstream_nip_mm):
        if d is not None:
            xs.append(d)
    if track.edges:
        for s in frame_at(track, track.spans[0].t_start).sensors:
            xs += list(s.view[:, 0])
            ys += list(s.view[:, 1])
    return (min(xs) - 25.0, max(xs) + 25.0), (min(ys) - 18.0, max(ys) + 30.0)


class _Picture:
    """The figure and its artists; :meth:`draw` sets them to one frame."""

    def __init__(self, track: Track, dpi: float) -> None:
        self.track = track
        sc = track.scenario
        self.fig = plt.figure(figsize=(8.0, 5.4), dpi=dpi)
        gs = self.fig.add_gridspec(2, 1, height_ratios=[3.4, 1.0], hspace=0.32,
                                   left=0.08, right=0.98, top=0.87, bottom=0.09)
        ax = self.ax = self.fig.add_subplot(gs[0])
        xlim, ylim = _view(track)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [mm] (process direction)", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.25)
        self.fig.suptitle(track.title, fontsize=8.5, y=0.995)
        W = sc.sheet_width_mm
        ax.axvline(0.0, color="0.7", lw=0.8, ls=":", zorder=0)
        for d, name, colour in ((None if track.upstream_nip_mm is None
                                 else -track.upstream_nip_mm, "feeder nip", "0.35"),
                                (track.transfer_nip_mm, "transfer nip", "#c0392b")):
            if d is None:
                continue
            ax.plot([d, d], [-W / 2 - 10, W / 2 + 10], color=colour, lw=3.0, zorder=4,
                    solid_capstyle="butt")
            ax.text(d, W / 2 + 13, name, ha="center", va="bottom", fontsize=7, color=colour)
        self.sheets = [ax.add_patch(Polygon(np.zeros((4, 2)), closed=True, fc=SHEET_FILL,
                                            ec=SHEET_EDGE, lw=1.2, zorder=2, visible=False))
                       for _ in track.spans]
        self.labels = [ax.text(0, 0, "", ha="center", va="center", fontsize=7, color="0.45",
                               zorder=3, visible=False, clip_on=True) for _ in track.spans]
        self.estimate = ax.add_patch(Polygon(np.zeros((4, 2)), closed=True, fill=False,
                                             ec=READ_COLOUR, lw=0.9, ls="--", zorder=3,
                                             visible=False, label="observer's estimate"))
        b = sc.mechanism.b_mm
        ax.plot([0, 0], [b, -b], "o", color="k", ms=2.5, zorder=6)
        self.wheels = [ax.plot([], [], color="k", lw=5.0, solid_capstyle="butt", zorder=5)[0]
                       for _ in range(2)]
        self.sensor_views, self.sensor_marks = [], []
        if track.edges:
            for i in range(3):
                self.sensor_views.append(ax.plot([], [], color="#c0392b", lw=4.0, alpha=0.55,
                                                 solid_capstyle="butt", zorder=3,
                                                 label="edge sensors" if i == 0 else None)[0])
                self.sensor_marks.append(ax.plot([], [], "o", ms=5, zorder=7)[0])
        self.caption = self.fig.text(0.08, 0.945, "", va="top", ha="left", fontsize=8,
                                     family="monospace")
        self.readout = self.fig.text(0.98, 0.945, "", va="top", ha="right", fontsize=7,
                                     family="monospace")
        self.trace = self.fig.add_subplot(gs[1])
        self._trace()

    def _trace(self) -> None:
        """The steering angles against time, the modes shaded, and the cursor."""
        tr = self.trace
        for span in self.track.spans:
            t, mode = span.t, span.mode
            edges = np.flatnonzero(mode[1:] != mode[:-1]) + 1
            for a, b in zip(np.r_[0, edges], np.r_[edges, len(t)], strict=True):
                tr.axvspan(t[a], t[min(b, len(t) - 1)], color=MODE_COLOURS.get(str(mode[a]),
                                                                                "#eee"),
                           lw=0, zorder=0)
            for i, ls in ((0, "-"), (1, "--")):
                tr.plot(t, np.degrees(span.steer[:, i]), ls, lw=1.0, color=f"C{i}",
                        label=f"φ{i + 1} (nip {i + 1})" if span is self.track.spans[0] else None)
        tr.set_xlim(self.track.start_s, self.track.end_s)
        tr.set_xlabel("t [s]", fontsize=8)
        tr.set_ylabel("steering [deg]", fontsize=8)
        tr.tick_params(labelsize=7)
        tr.grid(alpha=0.25)
        tr.legend(fontsize=6.5, loc="upper right", ncol=2)
        self.cursor = tr.axvline(self.track.start_s, color="k", lw=1.0)

    def draw(self, t: float) -> None:
        """Set every artist to the frame at ``t`` [s]."""
        f = frame_at(self.track, t)
        for span, patch, label, corners, stage in zip(self.track.spans, self.sheets,
                                                      self.labels, f.sheets, f.stages,
                                                      strict=True):
            patch.set_visible(corners is not None)
            label.set_visible(corners is not None and span.sheet is not None)
            if corners is not None:
                patch.set_xy(corners)
                label.set_position(corners.mean(axis=0))
                label.set_text(f"sheet {span.sheet}\n{STAGE_WORDS[stage]}")
        colour = {"steering": "k", "open": "0.6", "ready": "0.3"}[f.nips]
        for line, seg in zip(self.wheels, f.wheels, strict=True):
            line.set_data(seg[:, 0], seg[:, 1])
            line.set_color(colour)
        self.estimate.set_visible(f.estimate is not None)
        if f.estimate is not None:
            self.estimate.set_xy(f.estimate)
        what = (f"{f.mode} {MODE_WORDS.get(f.mode, '')}" if f.mode is not None
                else NIP_WORDS[f.nips])
        sheet = "" if f.sheet is None else f"   sheet {f.sheet}"
        self.caption.set_text(f"t = {t:7.4f} s   {what}{sheet}\n"
                              f"φ1 = {math.degrees(f.steer_rad[0]):+6.2f}°  "
                              f"φ2 = {math.degrees(f.steer_rad[1]):+6.2f}°")
        lines = []
        for k, s in enumerate(f.sensors):
            self.sensor_views[k].set_data(s.view[:, 0], s.view[:, 1])
            mark = self.sensor_marks[k]
            if s.crossing is None:
                mark.set_data([], [])
            else:
                mark.set_data([s.crossing[0]], [s.crossing[1]])
                mark.set_color(READ_COLOUR if s.read else NO_READ_COLOUR)
                mark.set_markerfacecolor(READ_COLOUR if s.read else "none")
            axis = "x" if s.name == "lead" else "y"
            lines.append(f"{s.name:5s} {axis} = {s.value_mm:8.2f} mm  read" if s.read
                         else f"{s.name:5s} no reading")
        if self.track.edges and not f.sensors:
            for k in range(3):
                self.sensor_marks[k].set_data([], [])
            lines = ["edge sensors: no sheet steered"]
        self.readout.set_text("\n".join(lines))
        self.readout.set_visible(bool(lines))
        self.cursor.set_xdata([t, t])


def frame_figure(track: Track, t: float, dpi: float = 80.0):
    """One frame of the movie as a Matplotlib figure: ``track`` at time ``t`` [s] of its clock.

    The figure is the one :func:`write_movie` draws each frame on; the caller closes it.
    """
    pic = _Picture(track, dpi)
    pic.draw(float(t))
    return pic.fig


def _partial_path(path: Path) -> Path:
    """A temporary name beside ``path`` with its suffix (the writers read the format there)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")


def write_movie(track: Track, path: str | Path, *, fps: float = 20.0, speed: float = 0.1,
                frames: int | None = None, dpi: float = 80.0,
                progress: Callable[[int, int], None] | None = None,
                check: Callable[[], None] | None = None) -> int:
    """Draw ``track`` and write it to ``path`` (``.gif`` or ``.mp4``); returns the frames.

    Parameters
    ----------
    track : Track
    path : path
        The movie; its folder must exist.  Written to a temporary file beside it and
        renamed onto it once whole.
    fps : float
        Frames per second of the movie (> 0).
    speed : float
        Playback speed: simulated seconds per second of movie (0.1: ten times slower
        than real time).
    frames : int, optional
        Keep only the first that many frames (:func:`~sheetsteer.viz.frames.frame_times`).
    dpi : float
        Dots per inch of the 8 x 5.4 inch figure (80: 640 x 432 pixels).
    progress : callable, optional
        ``progress(done, total)`` after each frame.
    check : callable, optional
        Called before each frame is drawn; a ``KeyboardInterrupt`` it raises (e.g.
        :meth:`sheetsteer.ui.interrupt.CtrlC.check`) stops the writing, leaving no file.

    Raises
    ------
    ConfigError
        A bad suffix, ``fps``, ``speed``, ``frames`` or ``dpi`` (the message names it).
    MissingDependency
        An ``.mp4`` without ``ffmpeg``.
    """
    path = check_movie_path(path)
    check_playback(fps, speed, frames, dpi)
    times = frame_times(track, fps, speed, frames)
    pic = _Picture(track, dpi)
    tmp = _partial_path(path)

    def update(t: float):
        if check is not None:
            check()
        pic.draw(float(t))
        return ()

    # FuncAnimation redraws the canvas after each frame for a screen (draw_idle), and the
    # writer draws it again to grab it: on this off-screen figure the first is wasted work
    pic.fig.canvas.draw_idle = lambda *a, **k: None
    try:
        anim = animation.FuncAnimation(pic.fig, update, frames=times, init_func=lambda: (),
                                       blit=False, repeat=False, cache_frame_data=False)
        anim.save(tmp, writer=_writer(path, fps), dpi=dpi,
                  progress_callback=None if progress is None
                  else (lambda i, n: progress(i + 1, len(times))))
        os.replace(tmp, path)
    finally:
        plt.close(pic.fig)
        tmp.unlink(missing_ok=True)
    return len(times)


__all__ = ["MODE_WORDS", "MOVIE_SUFFIXES", "check_movie_path", "check_playback",
           "frame_figure", "write_movie"]
