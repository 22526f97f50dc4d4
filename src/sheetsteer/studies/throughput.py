"""Throughput: the highest pages per minute at which a train's yield stays within spec.

For each process speed, one train of N sheets (3,000 by default) runs on the compiled
sampled loop (:func:`sheetsteer.studies.train_sheets.run_sheets`: locally or on Dask,
with ``resume``).  Its sheets do not depend on the pitch: the steering window is set by
the nips and the sheet, and every sheet starts from the ready state, so the pitch acts
only through the time the nips have to get ready before the next lead edge.  Every
whole pages-per-minute level in LO..HI is therefore read off the same sheets, exactly
(:func:`~sheetsteer.studies.train_sheets.apply_schedule`): the same seeds at every level,
1 ppm resolution, no bisection.

The yield is monotone in ppm by construction: a higher ppm shortens the pitch, so every
sheet's time to get ready shrinks and the set of late sheets can only grow, while the
other failures do not depend on the pitch.  The study checks it on the levels it reads
(``monotone``).  A level at which the sheets would overlap (ppm >= 60 v / L) is not
feasible and has no yield.

``max_ppm`` is the highest level whose yield is >= ``target_yield`` (99.9 %), and
``max_ppm_lower_bound`` the highest whose Clopper-Pearson one-sided 95 % lower bound on the
yield is (:func:`~sheetsteer.studies.train_summary.yield_lower_bound`): with 3,000 sheets
that needs every sheet within spec (0.999002).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sheetsteer.scenario import ConfigError
from sheetsteer.studies.train_path import TrainParams, TrainSchedule, most_ppm
from sheetsteer.studies.train_sheets import (
    DEFAULT_CHUNK_SIZE,
    SHEETS_FILE,
    apply_schedule,
    check_train,
    failure_counts,
    run_sheets,
    table_columns,
    train_base,
)
from sheetsteer.studies.train_summary import CONFIDENCE, finite_or_none, yield_lower_bound

#: the yield a level must reach
TARGET_YIELD = 0.999
#: default sheets per speed: 99.9 % means something only over thousands
DEFAULT_SHEETS = 3000
#: most levels one study reads (each is one pass over the sheet table)
MAX_LEVELS = 10_000
#: the study's files in its folder
THROUGHPUT_FILE, THROUGHPUT_PLOT = "throughput.json", "throughput.png"


def parse_ppm_range(text: str) -> tuple[int, int]:
    """'LO:HI' -> the whole ppm levels (lo, hi) it spans, with a one-line error.

    Raises
    ------
    ConfigError
        Not two numbers, not finite, LO <= 0, LO > HI, no whole number between them or
        more than :data:`MAX_LEVELS` levels.
    """
    try:
        lo_s, hi_s = text.split(":")
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise ConfigError(f"--max-ppm must be LO:HI (pages per minute), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi < lo:
        raise ConfigError(f"--max-ppm must be LO:HI with 0 < LO <= HI, got {text!r}")
    a, b = math.ceil(lo), math.floor(hi)
    if a > b:
        raise ConfigError(f"--max-ppm {text}: no whole number of pages per minute in it")
    if b - a + 1 > MAX_LEVELS:
        raise ConfigError(f"--max-ppm {text}: {b - a + 1} levels, more than {MAX_LEVELS}")
    return a, b


def levels_of(cols: dict[str, np.ndarray], train: TrainParams, sheet_length_mm: float,
              speed_mm_s: float, ppms, target_yield: float = TARGET_YIELD
              ) -> list[dict[str, Any]]:
    """The yield of one speed's sheets at each ppm level (a row per level)."""
    n = len(cols["sheet"])
    rows = []
    for ppm in ppms:
        row: dict[str, Any] = {"ppm": int(ppm)}
        if ppm >= most_ppm(sheet_length_mm, speed_mm_s):
            row.update(feasible=False, pitch_mm=60.0 * speed_mm_s / ppm, yield_=None,
                       yield_lower_bound=None, within_spec=None, failures=None)
            rows.append(row)
            continue
        schedule = TrainSchedule(train.with_pitch(ppm=float(ppm)), sheet_length_mm,
                                 speed_mm_s)
        s = apply_schedule(cols, schedule)
        k = int(np.count_nonzero(s["within_spec"]))
        row.update(feasible=True, pitch_mm=schedule.pitch_mm, gap_mm=schedule.gap_mm,
                   within_spec=k, yield_=k / n, yield_lower_bound=yield_lower_bound(k, n),
                   failures=failure_counts(s["failure"]),
                   ready_margin_min_s=float(np.min(s["ready_margin_s"])))
        rows.append(row)
    for r in rows:
        r["yield"] = r.pop("yield_")
        r["meets_target"] = bool(r["feasible"] and r["yield"] >= target_yield)
    return rows


def speed_result(rows: list[dict], cols: dict[str, np.ndarray], speed: float,
                 sheet_length_mm: float, target_yield: float = TARGET_YIELD) -> dict:
    """One speed's curve: ``max_ppm`` and the rest of :func:`throughput_study`'s entry."""
    feasible = [r for r in rows if r["feasible"]]
    yields = [r["yield"] for r in feasible]
    ok = [r["ppm"] for r in feasible if r["yield"] >= target_yield]
    ok_lb = [r["ppm"] for r in feasible if r["yield_lower_bound"] >= target_yield]
    own = np.asarray(cols["own_failure"], dtype=object)
    out = {"process_speed_mm_s": speed, "sheets": len(cols["sheet"]),
           "max_ppm": max(ok) if ok else None,
           "max_ppm_lower_bound": max(ok_lb) if ok_lb else None,
           "zero_gap_ppm": most_ppm(sheet_length_mm, speed),
           "monotone": bool(all(a >= b for a, b in zip(yields, yields[1:], strict=False))),
           "yield_without_late": float(np.mean(own == "")),
           "ready_time_max_s": float(np.max(cols["ready_time_s"])),
           "levels": rows}
    if out["max_ppm"] is not None:
        above = [r for r in rows if r["ppm"] == out["max_ppm"] + 1]
        out["limited_by"] = ("the levels' range" if not above else
                             "sheet overlap (zero gap)" if not above[0]["feasible"] else
                             "late sheets (the nips' ready time)")
    else:
        out["limited_by"] = ("the sheets' own failures (yield without late sheets "
                             f"{out['yield_without_late']:.4%} < {target_yield:.1%})"
                             if out["yield_without_late"] < target_yield else
                             "late sheets at every level")
    return out


def throughput_study(speeds: list[float], ppm_range: tuple[int, int], *, train: TrainParams,
                     base: dict[str, Any] | None = None, n: int = DEFAULT_SHEETS,
                     seed: int = 0, out_dir: str | Path = "throughput",
                     workers: int | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
                     scheduler: str | None = None, resume: bool = False,
                     progress: Callable[[int, int, float], None] | None = None,
                     on_speed: Callable[[str], None] | None = None,
                     target_yield: float = TARGET_YIELD, figures: bool = True) -> dict:
    """Find the highest ppm with yield >= ``target_yield`` at each process speed.

    Parameters
    ----------
    speeds : list of float
        Process speeds [mm/s], one curve each.
    ppm_range : (int, int)
        The whole ppm levels LO..HI to read (:func:`parse_ppm_range`).
    train : TrainParams
        The path and the feeder; its pitch is replaced by each level's.
    base, n, seed, workers, chunk_size, scheduler, resume, progress
        As for :func:`sheetsteer.studies.train_sheets.run_sheets`; ``base`` without the
        process speed (each speed sets its own).
    on_speed : callable(str), optional
        Told each speed before its sheets run, e.g. ``"speed 2/3: 500 mm/s"``.

    Returns
    -------
    dict
        What ``throughput.json`` holds: per speed ``max_ppm``, ``max_ppm_lower_bound``,
        ``monotone``, ``limited_by`` and the levels (yield, its lower bound, failures).

    Raises
    ------
    ConfigError
        Bad input (every speed is checked before any sheet runs).
    """
    if not speeds:
        raise ConfigError("give at least one process speed")
    lo, hi = ppm_range
    if not 0 < lo <= hi:
        raise ConfigError(f"the ppm levels must be 0 < LO <= HI, got {lo}:{hi}")
    if not 0 < target_yield <= 1:
        raise ConfigError(f"target_yield must be in (0, 1], got {target_yield!r}")
    base = train_base({k: v for k, v in (base or {}).items() if k != "process_speed_mm_s"})
    train = train.with_pitch(ppm=float(lo))  # no sheet's run depends on the pitch
    paths = {}
    for v in speeds:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ConfigError(f"process speeds must be > 0 mm/s, got {v!r}")
        paths[v] = check_train({**base, "process_speed_mm_s": float(v)}, train, pitch=False)
    if len(set(speeds)) != len(speeds):
        raise ConfigError("the process speeds must differ")
    for v, path in paths.items():
        if lo >= most_ppm(path.sheet_length_mm, v):
            raise ConfigError(
                f"--max-ppm {lo}:{hi}: at {v:g} mm/s the {path.sheet_length_mm:g} mm sheets "
                f"overlap from {most_ppm(path.sheet_length_mm, v):.4g} ppm on: give a LO "
                "below that")
    out_dir = Path(out_dir)
    result = {"target_yield": target_yield, "ppm_range": [lo, hi], "seed": seed,
              "sheets_per_speed": n,
              "yield_lower_bound_method": f"Clopper-Pearson, one-sided {CONFIDENCE:.0%}",
              "method": "every whole ppm in the range read off the same sheets (the pitch "
                        "acts only through the ready margins)",
              "train": {k: v for k, v in train.flat().items() if k not in ("ppm", "gap_mm")},
              "base": base, "speeds": []}
    for i, v in enumerate(speeds):
        if on_speed is not None:
            on_speed(f"speed {i + 1}/{len(speeds)}: {v:g} mm/s")
        path = paths[v]
        run = run_sheets(n, train=train, base={**base, "process_speed_mm_s": float(v)},
                         seed=seed, out=out_dir / f"speed-{v:g}" / SHEETS_FILE,
                         workers=workers, chunk_size=chunk_size, scheduler=scheduler,
                         resume=resume, progress=progress)
        cols = table_columns(run.table)
        rows = levels_of(cols, train, path.sheet_length_mm, float(v), range(lo, hi + 1),
                         target_yield)
        entry = speed_result(rows, cols, float(v), path.sheet_length_mm, target_yield)
        entry["run"] = {"wall_s": run.wall_s, "sheets_per_s": run.sheets_per_s,
                        "chunks_run": run.chunks_run, "chunks_skipped": run.chunks_skipped}
        result["speeds"].append(entry)
    result["max_ppm"] = {f"{e['process_speed_mm_s']:g}": e["max_ppm"] for e in result["speeds"]}
    from sheetsteer.files import write_text_atomic

    if figures:
        plot_throughput(result, out_dir / THROUGHPUT_PLOT)
    write_text_atomic(out_dir / THROUGHPUT_FILE,
                      json.dumps(finite_or_none(result), indent=1, default=str) + "\n")
    return result


def plot_throughput(result: dict, path: Path) -> None:
    """Yield against ppm, one curve per speed, with its lower bound and the target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sheetsteer.plots import save_figure

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i, e in enumerate(result["speeds"]):
        lv = [r for r in e["levels"] if r["feasible"]]
        if not lv:
            continue
        x = [r["ppm"] for r in lv]
        colour = f"C{i}"
        mx = "none" if e["max_ppm"] is None else f"{e['max_ppm']}"
        ax.plot(x, [100 * r["yield"] for r in lv], "-", color=colour,
                label=f"{e['process_speed_mm_s']:g} mm/s (max ppm {mx})")
        ax.plot(x, [100 * r["yield_lower_bound"] for r in lv], ":", color=colour, lw=1)
    ax.axhline(100 * result["target_yield"], color="k", ls="--", lw=1,
               label=f"target {result['target_yield']:.1%}")
    ax.set_xlabel("pages per minute")
    ax.set_ylabel("yield within spec [%]")
    ax.set_title("Throughput: yield against pages per minute "
                 f"({result['sheets_per_speed']} sheets per speed; dotted: "
                 f"{result['yield_lower_bound_method']} lower bound)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    save_figure(fig, path)


__all__ = ["DEFAULT_SHEETS", "TARGET_YIELD", "THROUGHPUT_FILE", "THROUGHPUT_PLOT", "levels_of",
           "parse_ppm_range", "speed_result", "throughput_study"]
