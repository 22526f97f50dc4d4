"""What an animation shows: each sheet's simulated window on one clock, and the paper path.

A :class:`Track` holds one :class:`SheetSpan` per sheet: the sheet's pose, the nips'
steering angles and the automaton's mode over its run (its steering window), and under
``sensing = "edges"`` which edge sensor read on each control sample and the observer's
pose estimate.  It is built from

* a run in memory, :func:`track_of_result` (``simulate --animate``);
* the folder ``sheetsteer simulate --out DIR`` wrote, :func:`track_of_folder`
  (``summary.json``'s parameters, ``trajectory.csv``, ``samples.csv``);
* sheets of a train, :func:`track_of_train`: each sheet's window simulated again with the
  train's own functions (:func:`~sheetsteer.studies.train_sheets.window_scenario` and the
  compiled sampled loop), so its draws and noise are the train's (the per-sheet seeds).

Units: mm, rad and s, as in the library; the files' degrees are converted on reading.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from sheetsteer.model.state import S
from sheetsteer.scenario import ConfigError, Scenario, paper_scenario
from sheetsteer.sensing.edge_sensors import SENSOR_NAMES

#: the files of a ``simulate --out`` folder an animation reads
SUMMARY_FILE, TRAJECTORY_FILE, SAMPLES_FILE = "summary.json", "trajectory.csv", "samples.csv"
#: the table of a ``train --out`` folder (its summary.json holds the train's parameters)
TRAIN_TABLE = "sheets.parquet"


def _default_nips() -> tuple[float, float]:
    """The feeder and transfer nips' default distances [mm] (:class:`TrainParams`')."""
    from sheetsteer.studies.train_path import TrainParams

    d = {f.name: f.default for f in fields(TrainParams)}
    return float(d["upstream_nip_mm"]), float(d["transfer_nip_mm"])


@dataclass(frozen=True)
class SheetSpan:
    """One sheet's simulated window, its times on the track's clock.

    Parameters
    ----------
    scenario : Scenario
        The sheet's scenario: its size, the nips' geometry, the edge sensors.
    t : ndarray (n,)
        Times of the trajectory's rows on the track's clock [s], non-decreasing (a jump
        repeats a time).
    pose : ndarray (n, 3)
        The sheet's reference point x, y [mm] and skew phi [rad] (:class:`~sheetsteer.
        model.state.S`).
    steer : ndarray (n, 2)
        The steering angles phi1, phi2 of nips 1 and 2 [rad].
    mode : ndarray (n,)
        The automaton's mode on each row, "q1".."q5".
    sample_t : ndarray (m,), optional
        Control samples' times on the track's clock [s] (``sensing = "edges"``).
    seen : ndarray (m, 3) of bool, optional
        Which edge sensor gave a reading on each sample (:data:`SENSOR_NAMES` order).
    estimate : ndarray (m, 3), optional
        The observer's pose estimate x, y [mm], phi [rad] on each sample.
    sheet : int, optional
        The sheet's index in its train.
    ready_s : float, optional
        When the nips are ready again after this window, on the track's clock [s]
        (a train; ``inf``: never within the return's horizon).
    speed_mm_s : float
        The process speed: a train's sheet moves rigidly at it before its window (held by
        the feeder) and after it (by the transfer nip) [mm/s]; 0 draws it only in its window.
    """

    scenario: Scenario
    t: np.ndarray
    pose: np.ndarray
    steer: np.ndarray
    mode: np.ndarray
    sample_t: np.ndarray | None = None
    seen: np.ndarray | None = None
    estimate: np.ndarray | None = None
    sheet: int | None = None
    ready_s: float | None = None
    speed_mm_s: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.t)
        if n == 0:
            raise ConfigError("an animation needs a trajectory with at least one row")
        if self.pose.shape != (n, 3) or self.steer.shape != (n, 2) or len(self.mode) != n:
            raise ValueError("t, pose (n, 3), steer (n, 2) and mode (n,) must have one row "
                             "per time")
        if np.any(np.diff(self.t) < 0) or not np.all(np.isfinite(self.t)):
            raise ConfigError("the trajectory's times must be finite and non-decreasing")

    @property
    def t_start(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])


@dataclass(frozen=True)
class Track:
    """Everything an animation shows, on one clock.

    Parameters
    ----------
    spans : tuple of SheetSpan
        The sheets, in the order of their windows (which do not overlap).
    upstream_nip_mm, transfer_nip_mm : float, optional
        The feeder nip's distance upstream and the transfer nip's downstream of the
        steerable nips [mm]; None: not drawn (a maneuver from rest).
    title : str
        A line naming what runs.
    t0_s, t1_s : float, optional
        The clock's span shown; the spans' first and last times by default.
    """

    spans: tuple[SheetSpan, ...]
    upstream_nip_mm: float | None = None
    transfer_nip_mm: float | None = None
    title: str = ""
    t0_s: float | None = None
    t1_s: float | None = None

    def __post_init__(self) -> None:
        if not self.spans:
            raise ConfigError("an animation needs at least one sheet")

    @property
    def start_s(self) -> float:
        return self.spans[0].t_start if self.t0_s is None else self.t0_s

    @property
    def end_s(self) -> float:
        return self.spans[-1].t_end if self.t1_s is None else self.t1_s

    @property
    def scenario(self) -> Scenario:
        """The first sheet's scenario (every sheet of a track shares its geometry)."""
        return self.spans[0].scenario

    @property
    def edges(self) -> bool:
        """The controller reads edge sensors (``sensing = "edges"``)."""
        return self.scenario.sensing.sensing == "edges"


def _on_the_fly_nips(sc: Scenario, upstream_nip_mm, transfer_nip_mm):
    if sc.reference.process_speed_mm_s <= 0:
        return None, None
    up, tr = _default_nips()
    return (up if upstream_nip_mm is None else float(upstream_nip_mm),
            tr if transfer_nip_mm is None else float(transfer_nip_mm))


def run_title(sc: Scenario) -> str:
    """One line naming a single run: its start and (on the fly) its speed."""
    v = sc.reference.process_speed_mm_s
    head = (f"on the fly at {v:g} mm/s" if v > 0 else
            f"from rest at x0 = {sc.x0_mm:g} mm")
    rate = sc.sampled.control_rate_hz
    loop = f"{rate:g} Hz, {sc.contact.plant} plant" if rate > 0 else "continuous time"
    return (f"{head}, y0 = {sc.y0_mm:g} mm, φ0 = {sc.phi0_deg:g}°; {loop}, sensing "
            f"{sc.sensing.sensing}")


def _span(sc: Scenario, t, x, mode, estimates: dict | None, *, offset: float = 0.0,
          **kw: Any) -> SheetSpan:
    x = np.asarray(x, dtype=float)
    sample_t = seen = est = None
    if estimates is not None and len(estimates["t"]):
        sample_t = np.asarray(estimates["t"], dtype=float) + offset
        seen = np.asarray(estimates["seen"], dtype=bool)
        est = np.asarray(estimates["estimate"], dtype=float)[:, :3]
    return SheetSpan(sc, np.asarray(t, dtype=float) + offset, x[:, [S.X, S.Y, S.PHI]],
                     x[:, [S.PHI1, S.PHI2]], np.asarray(mode), sample_t, seen, est, **kw)


def track_of_result(res, *, upstream_nip_mm: float | None = None,
                    transfer_nip_mm: float | None = None) -> Track:
    """The track of one run in memory (a :class:`~sheetsteer.result.SheetResult`).

    On the fly the feeder and transfer nips are drawn at ``upstream_nip_mm`` and
    ``transfer_nip_mm`` (a train's defaults, 150 and 280 mm, unless given); a maneuver
    from rest draws neither.
    """
    sc = res.scenario
    up, tr = _on_the_fly_nips(sc, upstream_nip_mm, transfer_nip_mm)
    return Track((_span(sc, res.t, res.x, res.mode, res.estimates),), up, tr, run_title(sc))


# --- a simulate --out folder ----------------------------------------------------------------
def _read_csv(path: Path) -> dict[str, list[str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ConfigError(f"{path} is empty")
    head, body = rows[0], rows[1:]
    cols: dict[str, list[str]] = {h: [] for h in head}
    for k, r in enumerate(body, start=2):
        if len(r) != len(head):
            raise ConfigError(f"{path}, line {k}: {len(r)} values for {len(head)} columns")
        for h, v in zip(head, r, strict=True):
            cols[h].append(v)
    return cols


def _floats(cols: dict[str, list[str]], name: str, path: Path) -> np.ndarray:
    if name not in cols:
        raise ConfigError(f"{path} has no column {name!r}: not a file sheetsteer simulate wrote")
    try:
        return np.array(cols[name], dtype=float)
    except ValueError:
        raise ConfigError(f"{path}: column {name!r} holds a value that is not a number"
                          ) from None


def is_train_folder(folder: Path) -> bool:
    """``folder`` holds a train's output (``sheetsteer train --out``)."""
    return (folder / TRAIN_TABLE).exists() and (folder / SUMMARY_FILE).exists()


def read_summary(folder: Path) -> dict[str, Any]:
    """The folder's summary.json (ConfigError: missing, or not JSON)."""
    path = folder / SUMMARY_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{folder} has no {SUMMARY_FILE}: not a folder that sheetsteer "
                          "simulate --out or train --out wrote") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from None


def track_of_folder(folder: str | Path, *, upstream_nip_mm: float | None = None,
                    transfer_nip_mm: float | None = None) -> Track:
    """The track of the run ``sheetsteer simulate --out folder`` wrote.

    It reads the scenario from ``summary.json``'s ``params``, the pose, steering and mode
    from ``trajectory.csv``, and under ``sensing = "edges"`` the readings' flags and the
    estimates from ``samples.csv``.

    Raises
    ------
    ConfigError
        A folder that does not exist, lacks those files, or holds a broken one (the
        message names the file).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"RUN_DIR {folder} is not a folder"
                          + ("" if folder.exists() else " (it does not exist)"))
    summary = read_summary(folder)
    params = summary.get("params")
    if not isinstance(params, dict):
        raise ConfigError(f"{folder / SUMMARY_FILE} has no params: not a summary that "
                          "sheetsteer simulate wrote")
    sc = paper_scenario(**params)
    tpath = folder / TRAJECTORY_FILE
    if not tpath.exists():
        raise ConfigError(f"{folder} has no {TRAJECTORY_FILE}: not a folder that sheetsteer "
                          "simulate --out wrote")
    cols = _read_csv(tpath)
    t = _floats(cols, "t_s", tpath)
    x = np.zeros((len(t), len(S)))
    for name, ix, scale in (("x_mm", S.X, 1.0), ("y_mm", S.Y, 1.0),
                            ("phi_deg", S.PHI, math.radians(1.0)),
                            ("phi1_deg", S.PHI1, math.radians(1.0)),
                            ("phi2_deg", S.PHI2, math.radians(1.0))):
        x[:, ix] = _floats(cols, name, tpath) * scale
    if "mode" not in cols:
        raise ConfigError(f"{tpath} has no column 'mode'")
    estimates = None
    spath = folder / SAMPLES_FILE
    if sc.sensing.sensing == "edges" and spath.exists():
        s = _read_csv(spath)
        flags = [f"read_{n}" for n in SENSOR_NAMES]
        if all(f in s for f in flags):
            est = np.column_stack([_floats(s, "est_x_mm", spath), _floats(s, "est_y_mm", spath),
                                   np.radians(_floats(s, "est_phi_deg", spath))])
            estimates = {"t": _floats(s, "t_s", spath), "estimate": est,
                         "seen": np.column_stack([_floats(s, f, spath) > 0.5 for f in flags])}
    up, tr = _on_the_fly_nips(sc, upstream_nip_mm, transfer_nip_mm)
    try:
        span = _span(sc, t, x, np.array(cols["mode"]), estimates)
    except ConfigError as exc:
        raise ConfigError(f"{tpath}: {exc}") from None
    return Track((span,), up, tr, run_title(sc))


# --- a train ----------------------------------------------------------------------------------
def track_of_train(train, base: dict[str, Any], seed: int, sheets: range,
                   progress: Callable[[int], None] | None = None) -> Track:
    """The track of sheets ``sheets`` of a train, each window simulated again.

    Parameters
    ----------
    train : TrainParams
        The path, the pitch and the feeder's errors.
    base : dict
        Flat scenario parameters every sheet shares, with ``process_speed_mm_s`` (the
        train's spec limits added unless given, as :func:`~sheetsteer.studies.train.
        run_train` does).
    seed : int
        The train's seed; sheet k's draws and noise are the train's sheet k's.
    sheets : range
        The sheets shown, consecutive (step 1), from sheet ``sheets.start`` >= 0.
    progress : callable, optional
        Called with the number of sheets simulated so far.

    Returns
    -------
    Track
        On the train's clock: sheet k's lead edge is due at the steerable nips at
        ``k p / v`` (p the pitch).  The track starts when the first sheet's lead edge
        is due at the feeder nip and ends when the last sheet's tail has left the
        transfer nip or the nips are ready, whichever is later.

    Raises
    ------
    ConfigError
        A bad train or base (the message names the parameter), an empty range, or a sheet
        whose feeder errors make no valid run.
    """
    from sheetsteer.simulate import simulate
    from sheetsteer.studies.train_path import feeder_draw, sheet_seeds
    from sheetsteer.studies.train_ready import ready_time_s
    from sheetsteer.studies.train_sheets import (
        check_train,
        train_base,
        train_library,
        window_scenario,
    )

    if len(sheets) == 0 or sheets.step != 1 or sheets.start < 0:
        raise ConfigError(f"--sheets must be a range of sheets A:B with 0 <= A < B, got "
                          f"{sheets.start}:{sheets.stop}")
    base = train_base(base)
    schedule = check_train(base, train)
    path = schedule.path
    v = path.process_speed_mm_s
    lib = train_library(base, path)  # reference "onboard": the train's one library
    spans = []
    for n, k in enumerate(sheets, start=1):
        draw = feeder_draw(train, seed, k)
        e = draw["timing_error_mm"]
        try:
            sc = window_scenario(base, path, draw, sheet_seeds(seed, k)[1])
        except ConfigError as exc:
            raise ConfigError(f"sheet {k}: {exc}") from None
        res = simulate(sc, engine="fast", onboard_library=lib)
        offset = float(schedule.lead_due_s(k) + path.release_s(e))
        ready = ready_time_s(sc, res.x[-1], res.x[0])
        spans.append(_span(sc, res.t, res.x, res.mode, res.estimates, offset=offset, sheet=k,
                           ready_s=offset + float(res.t[-1]) + ready, speed_mm_s=v))
        if progress is not None:
            progress(n)
    L = path.sheet_length_mm
    t0 = float(schedule.lead_due_s(sheets.start)) - path.upstream_nip_mm / v
    tail_out = float(schedule.lead_due_s(sheets.stop - 1)) + (path.transfer_nip_mm + L) / v
    ready_last = spans[-1].ready_s
    t1 = max(tail_out, ready_last if math.isfinite(ready_last) else tail_out)
    title = (f"train at {v:g} mm/s, {schedule.ppm:.4g} ppm (gap {schedule.gap_mm:.0f} mm), "
             f"sheets {sheets.start}..{sheets.stop - 1}, seed {seed}, sensing "
             f"{spans[0].scenario.sensing.sensing}")
    return Track(tuple(spans), path.upstream_nip_mm, path.transfer_nip_mm, title, t0, t1)


def train_of_folder(folder: Path) -> tuple[Any, dict[str, Any], int, int]:
    """(TrainParams, base, seed, sheets) of the train ``sheetsteer train --out folder`` ran."""
    from sheetsteer.studies.train_path import train_params

    summary = read_summary(folder)
    try:
        train = train_params(**summary["train"])
        return train, dict(summary["base"]), int(summary["seed"]), int(summary["sheets"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{folder / SUMMARY_FILE} is not a train's summary ({exc})") from None


__all__ = ["SheetSpan", "Track", "is_train_folder", "read_summary", "run_title",
           "track_of_folder", "track_of_result", "track_of_train", "train_of_folder"]
