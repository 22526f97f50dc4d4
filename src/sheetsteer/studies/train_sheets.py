"""The sheets of a train: each registered on the fly on its own, run on the sweep's executors.

Each sheet is simulated on its own, from the ready state, over its steering window
(:mod:`sheetsteer.studies.train_path`) on the compiled sampled loop: its feeder errors
are the on-the-fly run's initial errors, its sensor noise has its own seed.  After the
window the nips open and return to the ready state (:mod:`sheetsteer.studies.train_ready`).

What a sheet's run gives does not depend on the pitch: the window is set by the nips
and the sheet, and every sheet starts ready.  The pitch enters only through the time
the nips have to get ready before the next lead edge, so the per-sheet table holds the
ready *time* and the next sheet's timing error, and :func:`apply_schedule` turns them,
for a given pitch, into each sheet's ready margin, the ``late`` failures and the yield.
The train (:func:`run_train`) does that for its one pitch, the throughput study
(:mod:`sheetsteer.studies.throughput`) for every pages-per-minute level on the same sheets.

The sheets run in chunks on the sweep's executors (forked local workers or Dask, see
:mod:`sheetsteer.studies.sweep`): each chunk's rows are written atomically to
``<out>/sheets.parquet.parts/``, which ``resume`` keeps; the table is bit-identical
whatever the worker count or chunk size (each sheet's draws and noise come from its own
seeds, :func:`~sheetsteer.studies.train_path.sheet_seeds`).

Failure reasons (the ``failure`` column; "" for a sheet within spec):

* ``late``: the nips were not ready when its lead edge arrived (its predecessor's ready
  margin < 0, or its predecessor never got ready: its run failed);
* ``invalid``: its feeder errors make no valid run (e.g. a skew beyond the edge sensors'
  view); ``engine``: its run stopped early (the termination cause in ``message``);
* ``not_registered``: lateral or skew error beyond the spec at the transfer nip;
* ``timing``: registered, but the timing error is beyond the spec.

The on-board reference (``reference = "onboard"``, the planner the rig runs,
:mod:`sheetsteer.planning.onboard`).  Each sheet's window differs from the nominal
sheet's only in its target x (x0 - e, e its feeder timing error) and its time budget
(W + e) / v, which its plan does not depend on
(:meth:`sheetsteer.planning.library.Library.check`).  So a train loads (or builds, once)
ONE plan library, from its :func:`nominal_scenario` (:func:`train_library`, in the main
process before any chunk), ships it with every chunk (:class:`TrainChunk`: one pickle per
chunk, not per sheet) and plans each sheet from it; the plan ends on the sheet's own
target, or the sheet falls back to the paper's reference with the planner's status
(the ``onboard_status`` column: ``planned``, ``outside_box``, ``no_node_plan``,
``no_convergence``, ``limits``, ``off_sheet``, or ``window``, a plan longer than the
sheet's own window; "" under another reference).  A fallback is no failure by itself:
the sheet is read at the transfer nip as any other.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sheetsteer.files import atomic_path
from sheetsteer.model.state import S
from sheetsteer.scenario import ConfigError, Scenario, on_the_fly_scenario
from sheetsteer.studies.train_path import (
    TRAIN_SPEC,
    SheetPath,
    TrainParams,
    TrainSchedule,
    feeder_draw,
    sheet_seeds,
)

#: failure reasons, in the order they are counted
FAILURES = ("late", "invalid", "engine", "not_registered", "timing")
#: default sheets per task: ~50 x 15 ms (compliant, edges) ~ 0.75 s of work
DEFAULT_CHUNK_SIZE = 50
#: most sheets one train may hold (its table is kept in memory, as a sweep's)
MAX_SHEETS = 1_000_000
#: the table's file in the output folder
SHEETS_FILE = "sheets.parquet"

#: the per-sheet table written by the chunks: name -> Arrow type name
SHEET_COLUMNS = {
    "sheet": "int64", "sensor_seed": "int64",
    "feeder_lateral_mm": "float64", "feeder_skew_deg": "float64",
    "feeder_timing_mm": "float64", "next_feeder_timing_mm": "float64",
    "steering_s": "float64",
    "lateral_error_mm": "float64", "skew_error_deg": "float64", "timing_error_mm": "float64",
    "correction_distance_mm": "float64", "ready_time_s": "float64",
    "steer1_at_transfer_deg": "float64", "steer2_at_transfer_deg": "float64",
    "max_abs_steering_deg": "float64", "max_slip_mm": "float64",
    "estimation_error_x_mm": "float64", "estimation_error_y_mm": "float64",
    "estimation_error_phi_deg": "float64",
    "status": "string", "own_failure": "string", "message": "string",
    "onboard_status": "string", "onboard_T_s": "float64",
}
#: the columns :func:`apply_schedule` adds for one pitch
SCHEDULE_COLUMNS = ("lead_due_s", "ready_available_s", "ready_margin_s", "late", "failure",
                    "within_spec")


# --- one sheet ----------------------------------------------------------------------------
def window_scenario(base: dict[str, Any], path: SheetPath, draw: dict[str, float],
                    sensor_seed: int | None = None) -> Scenario:
    """The on-the-fly scenario of one sheet's steering window.

    ``base`` holds the flat parameters every sheet shares (with ``process_speed_mm_s``);
    ``draw`` the sheet's feeder errors (:func:`~sheetsteer.studies.train_path.feeder_draw`).
    The run starts when the feeder lets the sheet go, at its pose then, and ends at its
    scheduled arrival at the transfer nip.

    Raises
    ------
    ConfigError
        A base or a draw that makes no valid scenario (the message names the parameter).
    """
    e = draw["timing_error_mm"]
    x0, y0, phi0 = path.window_start((-path.sheet_length_mm / 2, draw["y0_mm"],
                                      math.radians(draw["phi0_deg"])))
    params = {k: v for k, v in base.items() if k != "process_speed_mm_s"}
    params.update(x0_mm=x0, x_target_mm=x0 - e, y0_mm=y0, phi0_deg=math.degrees(phi0),
                  y_target_mm=0.0, phi_target_deg=0.0, t_end_s=path.steering_s(e))
    if sensor_seed is not None:
        params["sensor_seed"] = sensor_seed
    return on_the_fly_scenario(path.process_speed_mm_s, **params)


def nominal_scenario(base: dict[str, Any], path: SheetPath) -> Scenario:
    """The window scenario of a sheet without feeder errors (no sensor seed of its own)."""
    return window_scenario(base, path, {"y0_mm": 0.0, "phi0_deg": 0.0, "timing_error_mm": 0.0})


def run_window(sc: Scenario, onboard_library: Any = None):
    """The one engine call of a sheet: its window on the compiled sampled loop.

    ``onboard_library``: under ``reference = "onboard"``, the train's plan library
    (:func:`train_library`); default :func:`sheetsteer.planning.library.load`'s for the
    sheet's own scenario (a library per sheet: what a train must not do).

    Returns ``(ready_state, x_end, run)``: the state it started from (the ready
    state), the plant state at the transfer, and the loop's
    :class:`~sheetsteer.engines.contract.EngineRun` (``termination``, ``message``,
    ``figures``: ``timing_error_mm``, ``correction_distance_mm``; ``rows``, ``extras``,
    ``estimates``), and the :class:`~sheetsteer.planning.onboard.OnboardResult` (None
    unless ``reference = "onboard"``).
    """
    from sheetsteer.engines import compiled_loop
    from sheetsteer.problem import Problem

    pb = Problem.from_scenario(sc, onboard_library=onboard_library)
    run = compiled_loop.run(pb, record=False)
    return pb.x0, np.asarray(run.x_end, dtype=float), run, pb.onboard


def train_library(base: dict[str, Any], path: SheetPath, workers: int | None = None):
    """The plan library of a train at one process speed, or None unless
    ``reference = "onboard"``.

    Loaded (memory, then ``SHEETSTEER_PLAN_CACHE``), or built once, for the train's
    :func:`nominal_scenario`, on ``workers`` processes (default: all cores); every sheet
    is planned from it (module docstring).
    """
    if base.get("reference") != "onboard":
        return None
    from sheetsteer.planning import library

    n = max(1, workers if workers is not None else os.cpu_count() or 1)
    return library.load(nominal_scenario(base, path), workers=n)


def sheet_row(base: dict[str, Any], train: TrainParams, sheet_length_mm: float, seed: int,
              k: int, onboard_library: Any = None) -> dict[str, Any]:
    """Sheet k's row of the table (:data:`SHEET_COLUMNS`); never raises for a bad sheet.

    ``onboard_library``: the train's plan library under ``reference = "onboard"``
    (:func:`train_library`).
    """
    from sheetsteer.hybrid import TerminationCause
    from sheetsteer.nips.spec import registered
    from sheetsteer.studies.train_ready import ready_time_s

    path = SheetPath.of(train, sheet_length_mm, float(base["process_speed_mm_s"]))
    draw = feeder_draw(train, seed, k)
    _, sensor_seed = sheet_seeds(seed, k)
    row: dict[str, Any] = dict.fromkeys(SHEET_COLUMNS, None)
    row.update(sheet=k, sensor_seed=sensor_seed, feeder_lateral_mm=draw["y0_mm"],
               feeder_skew_deg=draw["phi0_deg"], feeder_timing_mm=draw["timing_error_mm"],
               next_feeder_timing_mm=feeder_draw(train, seed, k + 1)["timing_error_mm"],
               steering_s=path.steering_s(draw["timing_error_mm"]),
               ready_time_s=math.inf, status="invalid", message="", onboard_status="")
    try:
        sc = window_scenario(base, path, draw, sensor_seed)
    except ConfigError as exc:
        row.update(own_failure="invalid", message=str(exc))
        return row
    ready_state, x_end, run, onboard = run_window(sc, onboard_library)
    if onboard is not None:
        row.update(onboard_status=onboard.status.name.lower(),
                   onboard_T_s=onboard.T_s if onboard.planned else None)
    status = run.termination
    row["status"] = "ok" if status is TerminationCause.END_OF_TIME else status.value
    row.update(lateral_error_mm=float(x_end[S.Y]), skew_error_deg=math.degrees(x_end[S.PHI]),
               timing_error_mm=float(run.figures["timing_error_mm"]),
               correction_distance_mm=run.figures["correction_distance_mm"],
               steer1_at_transfer_deg=math.degrees(x_end[S.PHI1]),
               steer2_at_transfer_deg=math.degrees(x_end[S.PHI2]),
               max_abs_steering_deg=math.degrees(run.rows.max_abs_steer_rad),
               max_slip_mm=float(run.extras.get("max_slip_mm", 0.0)))
    est = run.estimates
    if est is not None and len(est["t"]):
        err = np.asarray(est["estimate"])[-1, :3] - np.asarray(est["truth"])[-1]
        row.update(estimation_error_x_mm=float(err[0]), estimation_error_y_mm=float(err[1]),
                   estimation_error_phi_deg=math.degrees(err[2]))
    if row["status"] != "ok":
        row.update(own_failure="engine", message=run.message)
        return row
    row["ready_time_s"] = ready_time_s(sc, x_end, ready_state)
    from sheetsteer.problem import spec_of

    if not registered(x_end, spec_of(sc)):
        row["own_failure"] = "not_registered"
    elif abs(row["timing_error_mm"]) > sc.spec.final_pos_tol_mm:
        row["own_failure"] = "timing"
    else:
        row["own_failure"] = ""
    return row


# --- chunks -------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainChunk:
    """One task: sheets [start, stop) of a train and where their rows go (picklable)."""

    chunk_id: int
    start: int
    stop: int
    base: dict
    train: TrainParams
    sheet_length_mm: float
    seed: int
    parts_dir: str
    #: the train's plan library (reference "onboard", :func:`train_library`), else None:
    #: pickled with the chunk, once for all its sheets
    onboard_library: Any = None


def sheet_schema():
    """The Arrow schema of :data:`SHEET_COLUMNS`."""
    import pyarrow as pa

    return pa.schema([pa.field(k, getattr(pa, t)()) for k, t in SHEET_COLUMNS.items()])


def run_train_chunk(task: TrainChunk, check: Callable[[], None] | None = None):
    """Run a chunk of sheets and write its rows atomically; the executors' task function.

    ``check`` (optional) is called before each sheet, e.g. :meth:`CtrlC.check`.
    Returns the sweep's :class:`~sheetsteer.studies.sweep.ChunkReport`.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from sheetsteer.studies.chunks import chunk_path
    from sheetsteer.studies.sweep import ChunkReport

    t0 = time.perf_counter()
    rows = []
    for k in range(task.start, task.stop):
        if check is not None:
            check()
        rows.append(sheet_row(task.base, task.train, task.sheet_length_mm, task.seed, k,
                              task.onboard_library))
    path = chunk_path(task.parts_dir, task.chunk_id)
    with atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_pylist(rows, schema=sheet_schema()), tmp)
    return ChunkReport(task.chunk_id, len(rows), time.perf_counter() - t0, str(path))


def warmup(onboard_library: Any = None) -> float:
    """Load (or compile) the compiled sampled loop, the ready phase and, given a plan
    library, the on-board planner; seconds taken."""
    from sheetsteer.studies.sweep import _worker_warmup
    from sheetsteer.studies.train_ready import compiled_return

    t0 = time.perf_counter()
    _worker_warmup(sampled=True)
    compiled_return()(np.zeros(13), 0.0, 0.0, 1.0, 1.0, (1.0,) * 6, 1e-3, 1, 1, 1.0, 1.0)
    if onboard_library is not None:
        from sheetsteer.planning.onboard import sheet_kernel
        from sheetsteer.planning.onboard_kernel import LibField, table_size

        lib = onboard_library.packed
        n, m = int(lib[LibField.N]), int(lib[LibField.M])
        # a start far outside the box: the planner's load, not a plan
        sheet_kernel()(lib, lib[LibField.X_TARGET], 1e9, 0.0, 0.0, np.zeros(4 * n), np.zeros(9),
                       np.zeros(table_size(n, m)))
    return time.perf_counter() - t0


# --- the schedule ---------------------------------------------------------------------------
def apply_schedule(cols: dict[str, np.ndarray], schedule: TrainSchedule
                   ) -> dict[str, np.ndarray]:
    """The columns of one pitch (:data:`SCHEDULE_COLUMNS`) from a sheet table's columns.

    ``cols`` holds (at least) ``sheet``, ``ready_time_s``, ``next_feeder_timing_mm`` and
    ``own_failure``, in sheet order from sheet 0.  Sheet k's ready margin is the time
    from the nips opening on it to sheet k+1's lead edge, less its ready time; sheet k+1
    is ``late`` when that margin is < 0 (or the ready time is ``inf``).  The first sheet
    of a train meets ready nips.
    """
    sheet = np.asarray(cols["sheet"])
    if not np.array_equal(sheet, np.arange(len(sheet))):
        raise ValueError("the sheet table must hold sheets 0..N-1 in order")
    available = np.asarray(schedule.ready_available_s(np.asarray(cols["next_feeder_timing_mm"],
                                                                 float)))
    ready = np.asarray(cols["ready_time_s"], float)
    margin = available - ready
    late = np.zeros(len(sheet), bool)
    late[1:] = ~(margin[:-1] >= 0.0)
    own = np.asarray(cols["own_failure"], dtype=object)
    failure = np.where(late, "late", own).astype(object)
    return {"lead_due_s": np.asarray(schedule.lead_due_s(sheet), float),
            "ready_available_s": available, "ready_margin_s": margin, "late": late,
            "failure": failure, "within_spec": failure == ""}


def failure_counts(failure: np.ndarray) -> dict[str, int]:
    """Sheets per failure reason (:data:`FAILURES`, every reason listed)."""
    failure = np.asarray(failure, dtype=object)
    return {r: int(np.count_nonzero(failure == r)) for r in FAILURES}


# --- a train --------------------------------------------------------------------------------
@dataclass
class TrainRun:
    """The sheets of a train, run: their table and how it ran.

    ``table`` holds :data:`SHEET_COLUMNS` (no pitch in it).  ``wall_s`` counts the sheets
    only; ``compile_s`` the compiled loop's load, ``startup_s`` the workers' start;
    ``library_s`` the plan library's load or build (reference "onboard", else 0) and
    ``library`` its hash (else None).
    """

    table: Any  # pyarrow.Table
    path: Path
    n_sheets: int
    wall_s: float
    compile_s: float
    workers: int
    chunks_run: int
    chunks_skipped: int
    startup_s: float = 0.0
    extra: dict = field(default_factory=dict)
    library_s: float = 0.0
    library: str | None = None

    @property
    def sheets_per_s(self) -> float:
        done = self.n_sheets * self.chunks_run / max(self.chunks_run + self.chunks_skipped, 1)
        return done / self.wall_s if self.wall_s > 0 else math.inf


#: the on-the-fly law of a train unless given (``fly_law``, :mod:`sheetsteer.control.precision`):
#: the precision law, which meets issue 20's item-4 targets where today's ("paper") misses
#: them, at 420, 500 and 600 mm/s, with and without a 5 ms lag (docs/benchmarks.md)
TRAIN_FLY_LAW = "precision"


def train_base(base: dict[str, Any] | None) -> dict[str, Any]:
    """The flat parameters every sheet shares: the train's spec limits and its on-the-fly
    law (:data:`TRAIN_FLY_LAW`) unless given."""
    return {**TRAIN_SPEC, "fly_law": TRAIN_FLY_LAW, **(base or {})}


def check_train(base: dict[str, Any], train: TrainParams, *, pitch: bool = True
                ) -> SheetPath | TrainSchedule:
    """Validate a train before any work: its path (and pitch) and its nominal sheet.

    Returns the :class:`TrainSchedule` (``pitch``) or the :class:`SheetPath` of the train.

    Raises
    ------
    ConfigError
        A bad parameter (the message names it): the path's or the pitch's (see
        :class:`SheetPath`, :class:`TrainSchedule`), no process speed, a continuous-time
        loop (``control_rate_hz`` = 0: a train runs on the compiled sampled loop), or a
        base that makes no valid window for a sheet without feeder errors.
    """
    from dataclasses import fields as dc_fields

    if "process_speed_mm_s" not in base:
        raise ConfigError("a train needs process_speed_mm_s > 0 (e.g. --process-speed 500)")
    L = base.get("sheet_length_mm",
                 next(f.default for f in dc_fields(Scenario) if f.name == "sheet_length_mm"))
    path = SheetPath.of(train, L, base["process_speed_mm_s"])
    out = TrainSchedule(train, L, path.process_speed_mm_s) if pitch else path
    sc = nominal_scenario(base, path)
    if sc.sampled.control_rate_hz <= 0:
        raise ConfigError("a train runs on the compiled sampled loop: set control_rate_hz > 0 "
                          "(e.g. --rate 2000)")
    return out


def _manifest(n: int, base: dict, train: TrainParams, seed: int, chunk_size: int) -> dict:
    """What makes two runs of sheets the same.  The pitch is not in it: no row depends on it."""
    from importlib.metadata import version

    tp = {k: v for k, v in train.flat().items() if k not in ("ppm", "gap_mm")}
    return {"n_runs": n, "base": base, "train": tp, "seed": seed, "chunk_size": chunk_size,
            "version": version("sheetsteer")}


def run_sheets(n: int, *, train: TrainParams, base: dict[str, Any], seed: int = 0,
               out: str | Path, workers: int | None = None,
               chunk_size: int = DEFAULT_CHUNK_SIZE, scheduler: str | None = None,
               resume: bool = False,
               progress: Callable[[int, int, float], None] | None = None) -> TrainRun:
    """Run sheets 0..n-1 of a train and write their table to ``out`` (Parquet).

    Parameters
    ----------
    n : int
        Sheets, 1..:data:`MAX_SHEETS`.
    train : TrainParams
    base : dict
        Flat scenario parameters every sheet shares, with ``process_speed_mm_s``
        (:func:`train_base` adds the train's spec limits).
    seed : int
        The train's seed (>= 0): sheet k's draws and noise come from ``[seed, k]``.
    out : path
        The table; its chunks go to ``<out>.parts/`` until it is whole.
    workers, chunk_size, scheduler, resume, progress
        As for :func:`sheetsteer.studies.sweep.sweep`.

    Raises
    ------
    ConfigError
        Bad input, before anything is written; ``resume`` over chunks of other sheets.
    """
    from sheetsteer.studies import chunks

    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_SHEETS:
        raise ConfigError(f"the number of sheets must be an integer 1..{MAX_SHEETS}, got {n!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise ConfigError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    cores = os.cpu_count() or 1
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ConfigError(f"workers must be an integer >= 0, got {workers!r}")
    if workers is not None and workers > cores and scheduler is None:
        raise ConfigError(f"workers = {workers} is more than this machine's {cores} cores "
                          "(or give a Dask scheduler)")
    path = check_train(base, train, pitch=False)
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    manifest = _manifest(n, base, train, seed, chunk_size)
    done = chunks.finished_table(out, manifest) if resume else None
    if done is not None:
        return TrainRun(done, out, n, 0.0, 0.0, 0, 0, math.ceil(n / chunk_size))
    man_path = parts / "manifest.json"
    if parts.exists() and resume:
        old = json.loads(man_path.read_text()) if man_path.exists() else None
        if old != manifest:
            raise ConfigError(f"--resume: {parts} holds chunks of a different train (sheets, "
                              "parameters, seed or chunk size differ); remove it to start over")
    elif parts.exists():
        shutil.rmtree(parts)
    try:
        parts.mkdir(parents=True, exist_ok=True)
        from sheetsteer.files import write_text_atomic

        write_text_atomic(man_path, json.dumps(manifest, indent=1))
    except OSError as exc:
        raise ConfigError(f"cannot write the train's chunks in {parts} "
                          f"({exc.strerror or exc})") from None
    try:
        return _run(n, path, base, train, seed, chunk_size, parts, out, workers, scheduler,
                    resume, progress, manifest)
    except BaseException:
        if not any(parts.glob("chunk-*.parquet")):
            chunks.remove_parts(parts)
        raise


def _run(n, path, base, train, seed, chunk_size, parts, out, workers, scheduler, resume,
         progress, manifest) -> TrainRun:
    from sheetsteer.studies import chunks, executors
    from sheetsteer.studies import sweep as sw
    from sheetsteer.ui.interrupt import CtrlC

    n_chunks = math.ceil(n / chunk_size)
    todo, skipped = [], 0
    for c in range(n_chunks):
        a, b = c * chunk_size, min((c + 1) * chunk_size, n)
        if resume and chunks.chunk_ok(chunks.chunk_path(parts, c), b - a):
            skipped += 1
            continue
        todo.append((c, a, b))
    t_l = time.perf_counter()
    # once per train, before any chunk (a build on the train's local workers)
    lib = train_library(base, path, None if scheduler else workers) if todo else None
    library_s = time.perf_counter() - t_l
    tasks = [TrainChunk(c, a, b, base, train, path.sheet_length_mm, seed, str(parts), lib)
             for c, a, b in todo]
    t_c = time.perf_counter()
    warmup(lib)  # fills numba's caches before any worker starts (forked workers inherit it)
    compile_s = time.perf_counter() - t_c
    done = n - sum(t.stop - t.start for t in tasks)
    n_workers, wall, startup_s = 0, 0.0, 0.0
    n_local = min(workers if workers is not None else os.cpu_count() or 1, len(tasks))
    if tasks:
        if scheduler is None and n_local <= 1:
            t0 = time.perf_counter()
            with CtrlC() as ctrl_c:
                for task in tasks:
                    done += run_train_chunk(task, check=ctrl_c.check).n_runs
                    if progress:
                        progress(done, n, time.perf_counter() - t0)
                ctrl_c.check()  # a Ctrl-C during the last run is not lost
            wall = time.perf_counter() - t0
        elif scheduler is None and executors.fork_available():
            n_workers, wall, startup_s = executors.run_on_fork_pool(tasks, n_local, n, done,
                                                                    progress, run_train_chunk)
        else:
            n_workers, wall, startup_s = executors.run_on_dask(
                tasks, workers, scheduler, n, done, progress, run_train_chunk,
                sw._worker_warmup, (True, False))
    table = chunks.assemble(parts, n_chunks, n)
    chunks.write_table(table, out, "parquet", manifest)
    chunks.remove_parts(parts)
    return TrainRun(table, out, n, wall, compile_s, n_workers, len(tasks), skipped,
                    startup_s, library_s=library_s, library=None if lib is None else lib.hash)


def table_columns(table) -> dict[str, np.ndarray]:
    """A sheet table's columns as numpy arrays (strings as objects, nulls as NaN)."""
    out = {}
    for name in table.column_names:
        col = table.column(name)
        if col.type == "string":
            out[name] = np.array(col.to_pylist(), dtype=object)
        elif col.type == "bool":
            out[name] = np.array(col.to_pylist(), dtype=bool)
        else:
            out[name] = col.to_numpy(zero_copy_only=False).astype(
                np.int64 if str(col.type) == "int64" else float)
    return out


__all__ = ["DEFAULT_CHUNK_SIZE", "FAILURES", "MAX_SHEETS", "SCHEDULE_COLUMNS", "SHEETS_FILE",
           "SHEET_COLUMNS", "TrainChunk", "TrainRun", "apply_schedule", "check_train",
           "failure_counts", "nominal_scenario", "run_sheets", "run_train_chunk", "run_window",
           "sheet_row", "table_columns", "train_base", "train_library", "window_scenario"]
