"""The geometry of one frame: plain numbers, no drawing.

:func:`frame_at` reads a :class:`~sheetsteer.viz.track.Track` at one time of its clock:

* each sheet's outline (its four corners) at its pose then: within its window the
  simulated pose (linear between the trajectory's rows; a jump's later row wins), its
  stage ``steered``; a train's sheet before its window moves rigidly with the feeder
  (``feeder``), after it with the transfer nip (``transfer``)
  (:func:`~sheetsteer.studies.train_path.rigid_phase`);
* the two steerable nips' wheels, short segments through (0, +b) and (0, -b) along their
  rolling direction (cos phi_i, sin phi_i), and what the nips do: ``steering`` a sheet,
  ``open`` (a train's nips after the transfer, returning to the ready state, drawn at the
  angles they opened at), ``ready``;
* the automaton's mode, and under ``sensing = "edges"`` each line sensor's field of view,
  where the sheet's edge crosses its line (the derived crossing,
  :func:`~sheetsteer.sensing.edge_sensors.edge_crossing`, at the drawn pose) and
  whether the sensor gave a reading on the control sample then (the run's own record);
  and the observer's pose estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.scenario import ConfigError
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    SENSOR_NAMES,
    SIDE,
    edge_crossing,
    pack_sensing,
)
from sheetsteer.viz.track import SheetSpan, Track

#: half the length of a wheel's drawn segment [mm]
WHEEL_HALF_MM = 14.0
#: most frames one animation may have (a guard against a typo in --fps or --speed)
MAX_FRAMES = 20_000


def sheet_corners(x: float, y: float, phi: float, length_mm: float,
                  width_mm: float) -> np.ndarray:
    """The four corners (4, 2) [mm] of a sheet whose centre is at (x, y), turned by phi [rad].

    In the sheet's own frame (u along its length, v across) the corners are
    (-L/2, -W/2), (L/2, -W/2), (L/2, W/2), (-L/2, W/2): tail-right, lead-right, lead-left,
    tail-left, in that order.

    >>> sheet_corners(0.0, 0.0, 0.0, 2.0, 1.0).tolist()
    [[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]]
    """
    half = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * (
        length_mm / 2, width_mm / 2)
    c, s = math.cos(phi), math.sin(phi)
    return half @ np.array([[c, s], [-s, c]]) + (x, y)


def wheel_segment(centre_y_mm: float, steer_rad: float,
                  half_mm: float = WHEEL_HALF_MM) -> np.ndarray:
    """The endpoints (2, 2) [mm] of a wheel at (0, centre_y) rolling along its steering angle."""
    d = half_mm * np.array([math.cos(steer_rad), math.sin(steer_rad)])
    return np.array([[0.0, centre_y_mm] - d, [0.0, centre_y_mm] + d])


@dataclass(frozen=True)
class SensorView:
    """One line sensor in a frame: its view, the edge's crossing, and its reading's flag."""

    name: str
    view: np.ndarray  # (2, 2): the ends of its field of view [mm]
    crossing: np.ndarray | None  # (2,): where the sheet's edge crosses its line [mm]; None
    value_mm: float  # the crossing along its line (y of a side sensor, x of the lead) [mm]
    read: bool  # the sensor gave a reading on the control sample of this frame


@dataclass(frozen=True)
class Frame:
    """What one frame shows (see the module doc)."""

    t_s: float
    sheets: tuple[np.ndarray | None, ...]  # each span's corners (4, 2) [mm], None: not shown
    poses: tuple[np.ndarray | None, ...]  # each span's (x, y, phi) [mm, mm, rad], or None
    stages: tuple[str | None, ...]  # each span's: "feeder", "steered", "transfer" or None
    wheels: np.ndarray  # (2, 2, 2): nip 1's and nip 2's segment
    steer_rad: np.ndarray  # (2,)
    nips: str  # "steering", "open" or "ready"
    mode: str | None  # the automaton's mode while steering, else None
    sheet: int | None  # the sheet under the steerable nips (a train's index)
    sensors: tuple[SensorView, ...]  # () unless sensing = "edges"
    estimate: np.ndarray | None  # (4, 2): the estimated pose's outline, or None


def _row(t: np.ndarray, tq: float) -> int:
    """The last row at or before tq (the later row of a jump at tq), clipped to the rows."""
    return int(np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 1))


def interpolate(t: np.ndarray, values: np.ndarray, tq: float) -> np.ndarray:
    """``values`` at tq: linear between the rows around it; a jump's later row wins."""
    k = _row(t, tq)
    if tq <= t[k] or k + 1 >= len(t) or t[k + 1] <= t[k]:
        return np.array(values[k], dtype=float)
    w = (tq - t[k]) / (t[k + 1] - t[k])
    return (1.0 - w) * values[k] + w * values[k + 1]


def span_pose(span: SheetSpan, tq: float) -> np.ndarray | None:
    """The sheet's pose (x, y, phi) at tq, or None when it is not shown then.

    Within its window: the simulated pose.  Outside it a sheet with a process speed moves
    rigidly at it (the feeder before, the transfer nip after); one without is not shown.
    """
    from sheetsteer.studies.train_path import rigid_phase

    if span.t_start <= tq <= span.t_end:
        return interpolate(span.t, span.pose, tq)
    if span.speed_mm_s <= 0:
        return None
    k, t_ref = (0, span.t_start) if tq < span.t_start else (-1, span.t_end)
    return np.array(rigid_phase(tuple(span.pose[k]), span.speed_mm_s, tq - t_ref))


def _sensors(span: SheetSpan, pose: np.ndarray, tq: float) -> tuple[SensorView, ...]:
    sc = span.scenario
    ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm, sc.x_target_mm, False)
    read = np.zeros(N_EDGE, bool)
    if span.sample_t is not None and tq >= span.sample_t[0]:
        read = span.seen[_row(span.sample_t, tq)]
    out = []
    for i in range(N_EDGE):
        line, centre, half = ep.line[i], ep.centre[i], ep.half_fov[i]
        side = ep.kind[i] == SIDE
        view = (np.array([[line, centre - half], [line, centre + half]]) if side
                else np.array([[centre - half, line], [centre + half, line]]))
        value, along = edge_crossing(ep, i, float(pose[0]), float(pose[1]), float(pose[2]))
        on_sheet = abs(along) <= ep.along[i]
        point = (np.array([line, value]) if side else np.array([value, line])) if on_sheet \
            else None
        out.append(SensorView(SENSOR_NAMES[i], view, point, float(value), bool(read[i])))
    return tuple(out)


def frame_at(track: Track, tq: float) -> Frame:
    """The frame of ``track`` at time ``tq`` of its clock [s] (see the module doc)."""
    sc = track.scenario
    L, W, b = sc.sheet_length_mm, sc.sheet_width_mm, sc.mechanism.b_mm
    poses = [span_pose(span, tq) for span in track.spans]
    sheets = [None if p is None else sheet_corners(*p, L, W) for p in poses]
    stages = [None if p is None else "feeder" if tq < s.t_start else
              "transfer" if tq > s.t_end else "steered"
              for s, p in zip(track.spans, poses, strict=True)]
    active = next((s for s in track.spans if s.t_start <= tq <= s.t_end), None)
    mode = sheet = estimate = None
    sensors: tuple[SensorView, ...] = ()
    if active is not None:
        steer, nips = interpolate(active.t, active.steer, tq), "steering"
        mode, sheet = str(active.mode[_row(active.t, tq)]), active.sheet
        if track.edges:
            sensors = _sensors(active, interpolate(active.t, active.pose, tq), tq)
            if active.estimate is not None and tq >= active.sample_t[0]:
                estimate = sheet_corners(*active.estimate[_row(active.sample_t, tq)], L, W)
    else:
        before = [s for s in track.spans if s.t_end < tq]
        last = before[-1] if before else None
        if last is not None and last.ready_s is not None and tq < last.ready_s:
            steer, nips = np.array(last.steer[-1], dtype=float), "open"
        else:
            steer, nips = np.zeros(2), "ready"
    wheels = np.array([wheel_segment(b, steer[0]), wheel_segment(-b, steer[1])])
    return Frame(float(tq), tuple(sheets), tuple(poses), tuple(stages), wheels, steer, nips,
                 mode, sheet, sensors, estimate)


def check_playback(fps: float, speed: float, frames: int | None = None,
                   dpi: float = 80.0) -> None:
    """Check the playback options before any work.

    Raises
    ------
    ConfigError
        ``fps`` or ``speed`` not a finite number > 0, ``frames`` < 1, ``dpi`` outside
        10..600 (the message names the option).
    """
    for name, v in (("--fps", fps), ("--speed", speed)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
    if frames is not None and frames < 1:
        raise ConfigError(f"--frames must be an integer >= 1, got {frames}")
    if not (isinstance(dpi, (int, float)) and math.isfinite(dpi) and 10 <= dpi <= 600):
        raise ConfigError(f"--dpi must be a number in 10..600, got {dpi!r}")


def frame_times(track: Track, fps: float, speed: float,
                frames: int | None = None) -> np.ndarray:
    """The clock's time of each frame [s]: the track played at ``speed`` times real time.

    Frame i shows ``start + i speed / fps``, from the track's start to its end; ``frames``
    keeps only the first that many.

    Raises
    ------
    ConfigError
        ``fps`` or ``speed`` not a finite number > 0, ``frames`` < 1, or more than
        :data:`MAX_FRAMES` frames (the message names the option and the count).
    """
    check_playback(fps, speed, frames)
    dt = speed / fps
    n = int(math.floor((track.end_s - track.start_s) / dt + 1e-9)) + 1
    if frames is not None:
        n = min(n, frames)
    if n > MAX_FRAMES:
        raise ConfigError(f"{n} frames at --fps {fps:g} and --speed {speed:g} is more than "
                          f"{MAX_FRAMES}: raise --speed, lower --fps, or set --frames")
    return track.start_s + dt * np.arange(n)


__all__ = ["MAX_FRAMES", "WHEEL_HALF_MM", "Frame", "SensorView", "check_playback", "frame_at",
           "frame_times",
           "interpolate", "sheet_corners", "span_pose", "wheel_segment"]
