"""Trains of sheets: N sheets at a pitch, each registered on the fly before the transfer nip.

* The path and the train's parameters: :mod:`sheetsteer.studies.train_path`
  (:class:`TrainParams`, :class:`TrainSchedule`);
* the nips' return to the ready state between sheets: :mod:`sheetsteer.studies.train_ready`;
* the sheets, run in chunks on the sweep's executors: :mod:`sheetsteer.studies.train_sheets`;
* summary.json and the figures: :mod:`sheetsteer.studies.train_summary`;
* the highest pages per minute within spec: :mod:`sheetsteer.studies.throughput`.

:func:`run_train` runs one train and writes its folder: ``sheets.parquet`` (one row per
sheet), ``summary.json`` and the figures.

Examples
--------
>>> from sheetsteer.studies.train import run_train, train_params
>>> res = run_train(20, train=train_params(ppm=80),
...                 base={"process_speed_mm_s": 500.0, "control_rate_hz": 2000.0},
...                 out_dir="train-out")                              # doctest: +SKIP
>>> res.summary["yield"]                                              # doctest: +SKIP
1.0
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sheetsteer.studies.train_path import TrainParams, TrainSchedule, train_params
from sheetsteer.studies.train_sheets import (
    DEFAULT_CHUNK_SIZE,
    SHEETS_FILE,
    TrainRun,
    apply_schedule,
    check_train,
    nominal_scenario,
    run_sheets,
    table_columns,
    train_base,
)
from sheetsteer.studies.train_summary import (
    FIGURE_FILES,
    finite_or_none,
    summarize_train,
    train_figures,
)

#: the summary's file in the output folder
SUMMARY_FILE = "summary.json"
#: the ready phase, as the summary states it
READY_PHASE = ("the actuators' own return after the nips open (q3's wheel and steering "
               "servos through the actuator limits and lags; not an automaton mode), "
               "see sheetsteer.studies.train_ready")


@dataclass
class TrainResult:
    """A finished train: its columns (with the pitch's), summary and how it ran."""

    columns: dict
    summary: dict
    schedule: TrainSchedule
    run: TrainRun
    out_dir: Path


def scheduled_table(table, cols: dict):
    """The sheet table with the schedule's columns (:data:`SCHEDULE_COLUMNS`) appended."""
    import pyarrow as pa

    from sheetsteer.studies.train_sheets import SCHEDULE_COLUMNS

    out = table.select([n for n in table.column_names if n not in SCHEDULE_COLUMNS])
    for name in SCHEDULE_COLUMNS:
        v = cols[name]
        out = out.append_column(name, pa.array(list(v), pa.string()) if name == "failure"
                                else pa.array(v))
    return out


def run_train(n: int, *, train: TrainParams, base: dict[str, Any] | None = None,
              seed: int = 0, out_dir: str | Path = "train", workers: int | None = None,
              chunk_size: int = DEFAULT_CHUNK_SIZE, scheduler: str | None = None,
              resume: bool = False, progress: Callable[[int, int, float], None] | None = None,
              figures: bool = True) -> TrainResult:
    """Run a train of ``n`` sheets and write ``out_dir``.

    Parameters
    ----------
    n : int
        Sheets.
    train : TrainParams
        The path, the pitch (``ppm`` or ``gap_mm``) and the feeder's errors.
    base : dict, optional
        Flat scenario parameters every sheet shares, with ``process_speed_mm_s``; the
        train's spec limits (0.05 mm, 0.05 deg) and the precision law
        (``fly_law = "precision"``) unless given.
    seed : int
        The train's seed: sheet k's draws and noise come from ``SeedSequence([seed, k])``.
    out_dir : path
        Receives ``sheets.parquet``, ``summary.json`` and :data:`FIGURE_FILES` (unless
        ``figures`` is False); the chunks go to ``sheets.parquet.parts/`` meanwhile.
    workers, chunk_size, scheduler, resume, progress
        As for :func:`sheetsteer.studies.sweep.sweep`.

    Returns
    -------
    TrainResult

    Raises
    ------
    ConfigError
        Bad input, before anything is written.
    """
    base = train_base(base)
    schedule = check_train(base, train)
    out_dir = Path(out_dir)
    run = run_sheets(n, train=train, base=base, seed=seed, out=out_dir / SHEETS_FILE,
                     workers=workers, chunk_size=chunk_size, scheduler=scheduler,
                     resume=resume, progress=progress)
    cols = table_columns(run.table)
    cols.update(apply_schedule(cols, schedule))
    spec = nominal_scenario(base, schedule.path).spec
    summary = summarize_train(cols, spec.final_pos_tol_mm, spec.final_phi_tol_deg)
    summary.update(
        spec={"final_pos_tol_mm": spec.final_pos_tol_mm,
              "final_phi_tol_deg": spec.final_phi_tol_deg},
        schedule=schedule.flat(), train=train.flat(), seed=seed, base=base,
        ready_phase=READY_PHASE,
        run={"wall_s": run.wall_s, "sheets_per_s": run.sheets_per_s,
             "compile_s": run.compile_s, "startup_s": run.startup_s,
             "library_s": run.library_s, "library": run.library,
             "workers": run.workers, "chunks_run": run.chunks_run,
             "chunks_skipped": run.chunks_skipped})
    from sheetsteer.files import write_text_atomic
    from sheetsteer.studies.chunks import write_table
    from sheetsteer.studies.train_sheets import _manifest

    # the same manifest: --resume finds the sheets whole, whatever the pitch
    write_table(scheduled_table(run.table, cols), out_dir / SHEETS_FILE, "parquet",
                 _manifest(n, base, train, seed, chunk_size))
    if figures:
        train_figures(cols, spec.final_pos_tol_mm, spec.final_phi_tol_deg, out_dir)
    write_text_atomic(out_dir / SUMMARY_FILE,
                      json.dumps(finite_or_none(summary), indent=1, default=str) + "\n")
    return TrainResult(cols, summary, schedule, run, out_dir)


__all__ = ["FIGURE_FILES", "SUMMARY_FILE", "TrainParams", "TrainResult", "TrainSchedule",
           "run_train", "train_params"]
