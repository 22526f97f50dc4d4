"""Monte Carlo sweeps: N maneuvers, in chunks, on forked local workers or a Dask cluster.

* Cases come from ranges (uniform or Latin hypercube) over the initial errors
  and any parameter, or from a CSV of cases.  Run ``i``'s random draws come
  from ``SeedSequence(seed).spawn``'s i-th child, and so does its sensor seed
  (:func:`run_sensor_seed`, a column of sampled-data tables), so a table is
  bit-identical for the same seed whatever the worker count or chunk size.
* Each chunk of runs is one task (:func:`run_chunk`, importable, picklable). It
  writes its rows to ``<out>.parts/chunk-NNNNNN.parquet`` atomically (a
  temporary file, then a rename); ``resume=True`` skips chunks already on disk.
* Only metrics are kept: a 100,000-run sweep never holds a trajectory.
* One failing run never aborts the sweep: its row has a ``status`` and a
  ``message``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sheetsteer.files import atomic_path, write_text_atomic
from sheetsteer.result import METRIC_COLUMNS
from sheetsteer.scenario import (
    TIMING_ERROR_KEY,
    ConfigError,
    did_you_mean,
    flat_keys,
    scenario_from_params,
)
from sheetsteer.studies.chunks import (
    assemble,
    chunk_ok,
    chunk_path,
    finished_table,
    remove_parts,
    write_table,
)
from sheetsteer.studies.executors import fork_available, gc_frozen, run_on_dask, run_on_fork_pool
from sheetsteer.ui.interrupt import CtrlC

#: default box of initial errors (the core issue's): name -> (lo, hi)
DEFAULT_RANGES = {"x0_mm": (-20.0, 20.0), "y0_mm": (-10.0, 10.0), "phi0_deg": (-5.0, 5.0)}
#: default box on the fly (process_speed_mm_s > 0): lateral, skew and timing errors, the
#: box whose 8 corners the on-the-fly tests register at 500 mm/s (tests/test_on_the_fly.py)
ON_THE_FLY_RANGES = {"y0_mm": (-5.0, 5.0), "phi0_deg": (-2.0, 2.0),
                     TIMING_ERROR_KEY: (-0.5, 0.5)}
#: most runs one sweep may hold: the driver keeps the whole metrics table in memory
#: (about 0.2 kB a run in Arrow) to summarize and plot it; 1e6 runs is ~0.2 GB, and
#: over an hour of work at the measured 255 runs/s on two cores
MAX_RUNS = 1_000_000
#: default runs per task: ~50 x 7 ms = 0.35 s of work, inside the 0.1-1 s a task should take
DEFAULT_CHUNK_SIZE = 50
#: default simulated time per run [s]: the core issue's box limit
DEFAULT_T_END_S = 15.0
SAMPLINGS = ("uniform", "lhs")

# --- cases ------------------------------------------------------------------------------
def parse_range(name: str, text: str) -> tuple[float, float]:
    """'LO:HI' -> (lo, hi), with an error naming ``name``."""
    try:
        lo_s, hi_s = text.split(":")
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        raise ConfigError(f"{name} must be LO:HI, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
        raise ConfigError(f"{name} must be finite with LO <= HI, got {text!r}")
    return lo, hi


def make_cases(n: int, seed: int, ranges: dict[str, tuple[float, float]],
               sampling: str = "uniform") -> dict[str, np.ndarray]:
    """Columns run_id and one per ranged parameter, n rows.

    ``uniform``: run i draws its values, in the order of ``ranges``, from
    ``default_rng(SeedSequence(seed).spawn(n)[i])`` (computed directly as the
    child with spawn key (i,), so it does not depend on n).  ``lhs``: a Latin
    hypercube over all n runs from the root seed.
    """
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ConfigError(f"n must be an integer >= 1, got {n!r}")
    if n > MAX_RUNS:
        raise ConfigError(f"n = {n} is more than the {MAX_RUNS:.0e} runs one sweep may hold "
                          "(its table is kept in memory): split it into sweeps with other seeds")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if sampling not in SAMPLINGS:
        raise ConfigError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
    keys = case_keys()
    for name in ranges:
        if name not in keys:
            raise ConfigError(f"unknown parameter {name!r} in the sweep ranges"
                              f"{did_you_mean(name, keys)}")
    names = list(ranges)
    lo = np.array([ranges[k][0] for k in names], float)
    hi = np.array([ranges[k][1] for k in names], float)
    root = np.random.SeedSequence(seed)
    if sampling == "uniform":
        u = np.empty((n, len(names)))
        for i in range(n):
            child = np.random.SeedSequence(root.entropy, spawn_key=(i,))
            u[i] = np.random.default_rng(child).random(len(names))
    else:
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=max(len(names), 1), seed=np.random.default_rng(root)).random(n)
        u = u[:, :len(names)]
    cases = {"run_id": np.arange(n, dtype=np.int64)}
    for k, name in enumerate(names):
        cases[name] = lo[k] + (hi[k] - lo[k]) * u[:, k]
    return cases


def read_cases_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Cases from a CSV: one column per parameter (flat names), optional run_id."""
    import pyarrow.csv as pacsv

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"cases file not found: {p}")
    try:
        table = pacsv.read_csv(p)
    except Exception as exc:  # pyarrow raises ArrowInvalid and friends
        # one line: pyarrow quotes the row it could not read, line breaks and all
        why = str(exc).replace("\r", "\\r").replace("\n", "\\n")
        raise ConfigError(f"cases file {p} is not a valid CSV: "
                          f"{why if len(why) <= 200 else why[:197] + '...'}") from None
    keys = case_keys()
    seen: set[str] = set()
    for name in table.column_names:
        if name in seen:
            raise ConfigError(f"column {name!r} appears twice in cases file {p}")
        seen.add(name)
    cols = {}
    for name in table.column_names:
        if name != "run_id" and name not in keys:
            raise ConfigError(f"unknown parameter column {name!r} in cases file {p}"
                              f"{did_you_mean(name, sorted({*keys, 'run_id'}))}")
        try:
            cols[name] = np.asarray(table.column(name).to_numpy(zero_copy_only=False), float)
        except (ValueError, TypeError):
            raise ConfigError(f"column {name!r} of {p} is not numeric") from None
    n = table.num_rows
    if n == 0:
        raise ConfigError(f"cases file {p} has no rows")
    if n > MAX_RUNS:
        raise ConfigError(f"cases file {p} has {n} rows, more than the {MAX_RUNS:.0e} runs one "
                          "sweep may hold: split it")
    rid = cols.pop("run_id", np.arange(n, dtype=float))
    # a run's id keys its sensor seed (a SeedSequence spawn key): an integer >= 0 that
    # int64 holds; NaN, inf and 1e300 would be cast to garbage, a negative id refused late
    ok = np.isfinite(rid) & (rid >= 0) & (rid < 2.0**63) & (rid == np.floor(rid))
    if not ok.all():
        raise ConfigError(f"run_id in {p} must be integers >= 0, got {rid[~ok][0]:g}")
    if len(np.unique(rid)) != n:
        raise ConfigError(f"run_id in {p} must be unique integers")
    return {"run_id": rid.astype(np.int64), **cols}


def sweep_ranges(base: dict[str, Any], box: dict[str, tuple[float, float]] | None = None,
                 vary: dict[str, tuple[float, float]] | None = None
                 ) -> dict[str, tuple[float, float]]:
    """The ranges of a sweep: its box of initial errors, changed, and further parameters.

    Parameters
    ----------
    base : dict
        The flat parameters every run shares; a ``process_speed_mm_s`` > 0 (or one in
        ``vary``) makes the sweep on the fly, whose default box is
        :data:`ON_THE_FLY_RANGES`, else :data:`DEFAULT_RANGES`.
    box : dict name -> (lo, hi), optional
        Ranges that replace the default box's (``x0_mm``, ``y0_mm``, ``phi0_deg``,
        ``timing_error_mm``).
    vary : dict name -> (lo, hi), optional
        Any further parameters to vary.

    Returns
    -------
    dict name -> (lo, hi)
        In the order the runs draw them: the box, then ``vary``.

    Raises
    ------
    ConfigError
        ``x0_mm`` on the fly (the start follows the schedule: vary ``timing_error_mm``),
        ``timing_error_mm`` not on the fly, or a swept process speed that reaches 0.
    """
    box, vary = dict(box or {}), dict(vary or {})
    if "process_speed_mm_s" in vary and vary["process_speed_mm_s"][0] <= 0:
        raise ConfigError("process_speed_mm_s: an on-the-fly sweep needs LO > 0, got "
                          f"{vary['process_speed_mm_s'][0]:g}")
    on_the_fly = is_on_the_fly(base) or "process_speed_mm_s" in vary
    given = {**box, **vary}
    if on_the_fly and "x0_mm" in given:
        raise ConfigError(f"x0_mm does not apply on the fly (x follows the schedule): vary "
                          f"the sheet's lead on it, {TIMING_ERROR_KEY}")
    if not on_the_fly and TIMING_ERROR_KEY in given:
        raise ConfigError(f"{TIMING_ERROR_KEY} needs process_speed_mm_s > 0 (on-the-fly "
                          "registration)")
    return {**(ON_THE_FLY_RANGES if on_the_fly else DEFAULT_RANGES), **given}


def case_keys() -> set[str]:
    """The names a case may set: every flat parameter, and the on-the-fly timing error."""
    return {*flat_keys(), TIMING_ERROR_KEY}


def is_on_the_fly(params: dict[str, Any]) -> bool:
    """Whether flat parameters ask for on-the-fly registration (process speed > 0)."""
    v = params.get("process_speed_mm_s", 0.0)
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0


# --- one run ----------------------------------------------------------------------------
def run_sensor_seed(seed: int, run_id: int, base_sensor_seed: int = 0) -> int:
    """The sensor seed of run ``run_id`` of a sweep with root seed ``seed``.

    ``SeedSequence((seed, base_sensor_seed), spawn_key=(run_id,))`` drawn down to a
    63-bit integer: every run meets its own noise, the same whatever the worker
    count or chunking, and a ``sensor_seed`` in the sweep's base parameters
    still changes it.  The pool differs from the one the cases are drawn from
    (:func:`make_cases`), so a run's noise is independent of its initial errors.
    Passing the returned seed to ``simulate`` (``sensor_seed``) repeats the run.
    """
    ss = np.random.SeedSequence([int(seed), int(base_sensor_seed)], spawn_key=(int(run_id),))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


@functools.cache
def _integer_parameters() -> frozenset[str]:
    """The flat parameters that take an integer (the encoder counts, the delay, ...)."""
    from sheetsteer.scenario import paper_scenario

    return frozenset(k for k, v in paper_scenario().flat().items()
                     if isinstance(v, int) and not isinstance(v, bool))


def as_parameter(name: str, v: Any) -> Any:
    """A swept value as its parameter takes it: a case table holds floats, so an integral
    float of an integer parameter (``encoder_counts_per_rev``, ``delay_samples``) becomes
    an int; a non-integral one stays, for the scenario to refuse with the parameter's name,
    and so does one beyond 2**63, which no count takes (its message then shows 1e+300, not
    the 301 digits of int(1e300))."""
    if (name in _integer_parameters() and isinstance(v, float) and abs(v) < 2.0**63
            and v == math.floor(v)):
        return int(v)
    return v


def run_case(base: dict[str, Any], overrides: dict[str, float],
             sensor_seed: int | None = None, optimality: bool | None = None) -> dict:
    """Simulate one case and return its metrics row (never raises for a bad case).

    Continuous cases run on the fast engine without a trajectory, sampled-data
    cases on the compiled sampled loop ("sampled-fast"); the row's ``engine``
    says which ran.  With ``process_speed_mm_s`` > 0 the case is on the fly
    (:func:`sheetsteer.scenario.scenario_from_params`).  ``sensor_seed``, if
    given, overrides the base's (a sweep passes :func:`run_sensor_seed`).
    ``optimality``: see :func:`sheetsteer.simulate.run_metrics` (default: on for
    the optimal reference); a maneuver the planner finds infeasible gets status
    ``"infeasible"`` and the planner's message.
    """
    from sheetsteer.result import RunMetrics
    from sheetsteer.simulate import run_metrics

    params = {**base, **{k: as_parameter(k, v) for k, v in overrides.items()}}
    if sensor_seed is not None:
        params["sensor_seed"] = sensor_seed
    try:
        sc = scenario_from_params(params)
    except ConfigError as exc:
        return RunMetrics.failed("none", "invalid", str(exc)).row()
    try:
        return run_metrics(sc, optimality=optimality).row()
    except ConfigError as exc:
        if not _is_plan_infeasible(exc):
            raise
        return RunMetrics.failed("none", "infeasible", str(exc)).row()


def _is_plan_infeasible(exc: BaseException) -> bool:
    """Whether ``exc`` is the planner's PlanInfeasible.

    Only a run that planned can raise it, and planning imports the planner; a
    sweep of the paper's reference never imports it (CasADi and SymPy: about
    1 s in each worker).
    """
    optimal = sys.modules.get("sheetsteer.planning.optimal")
    return optimal is not None and isinstance(exc, optimal.PlanInfeasible)


# --- chunks -----------------------------------------------------------------------------
@dataclass(frozen=True)
class ChunkTask:
    """One task: a slice of the case table and where its rows go."""

    chunk_id: int
    cases: dict  # column -> ndarray, this chunk's rows only
    base: dict  # flat parameter overrides shared by every run
    parts_dir: str
    seed: int
    optimality: bool | None = None  # the distance to optimal in each row (run_metrics)
    sensor_seeds: bool = False  # sampled-data runs: each its own sensor seed (a column)


@dataclass(frozen=True)
class ChunkReport:
    """What a finished task returns (small: the rows are on disk)."""

    chunk_id: int
    n_runs: int
    seconds: float
    path: str


def run_chunk(task: ChunkTask, check: Callable[[], None] | None = None) -> ChunkReport:
    """Run a chunk and write its rows atomically; the Dask task function.

    ``check`` (optional) is called before each run, e.g. :meth:`CtrlC.check`.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    t0 = time.perf_counter()
    names = [k for k in task.cases if k != "run_id"]
    swept_seed = "sensor_seed" in names
    rows = []
    for i, rid in enumerate(task.cases["run_id"]):
        if check is not None:
            check()
        overrides = {k: float(task.cases[k][i]) for k in names}
        row = {"run_id": int(rid), **overrides}
        seed = None
        if swept_seed:  # a seed column of a cases file: taken as given, an integer
            v = overrides["sensor_seed"]
            seed = int(v) if v == math.floor(v) else v
        elif task.sensor_seeds:
            seed = run_sensor_seed(task.seed, int(rid), task.base.get("sensor_seed", 0))
            row["sensor_seed"] = seed
        row.update(run_case(task.base, overrides, seed, task.optimality))
        rows.append(row)
    extra = ["sensor_seed"] if task.sensor_seeds and not swept_seed else []
    table = pa.Table.from_pylist(rows, schema=_schema(names, extra))
    path = chunk_path(task.parts_dir, task.chunk_id)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return ChunkReport(task.chunk_id, len(rows), time.perf_counter() - t0, str(path))


def _schema(param_names: list[str], int_names: list[str] = ()):
    import pyarrow as pa

    fields = [pa.field("run_id", pa.int64())]
    fields += [pa.field(k, pa.float64()) for k in param_names]
    fields += [pa.field(k, pa.int64()) for k in int_names]
    types = {"engine": pa.string(), "status": pa.string(), "message": pa.string(),
             "converged": pa.bool_(), "switch_count": pa.int64(), "singular_samples": pa.int64(),
             "edge_isolations": pa.int64(), "nip_slip_samples": pa.int64()}
    fields += [pa.field(k, types.get(k, pa.float64())) for k in METRIC_COLUMNS]
    return pa.schema(fields)


def _worker_warmup(sampled: bool = False, plans: bool = False) -> float:
    """Load (or compile) the engine the runs need: the compiled sampled loop or the fast one.

    ``plans``: the runs plan (the optimal reference, or ``optimality``), so also build
    the planner's NLP (about 1 s, once per process) before the first chunk.
    """
    if plans:
        from sheetsteer.planning.transcription import transcription

        transcription(60)
    if sampled:
        from sheetsteer.engines import compiled_loop

        return compiled_loop.warmup()
    from sheetsteer.engines import fast

    return fast.warmup()


def _plans(base: dict, optimality: bool | None) -> bool:
    """Whether a sweep's runs plan: the optimal reference, or the distance to optimal asked."""
    return bool(optimality) or (optimality is None and base.get("reference") == "optimal")


def _is_sampled(base: dict, cases: dict) -> bool:
    """Whether a sweep's runs are sampled-data runs (they run on the compiled sampled loop)."""
    rate = cases.get("control_rate_hz", base.get("control_rate_hz", 0.0))
    return bool(np.any(np.asarray(rate, float) > 0))


# --- the sweep ----------------------------------------------------------------------------
@dataclass
class SweepResult:
    """A finished sweep: the table and how it ran.

    ``wall_s`` counts the runs only: from the first task submitted to the last
    chunk written.  ``compile_s`` (numba compile or cache load in this process)
    and ``startup_s`` (forking the workers, or a Dask cluster's start and each worker
    loading the cache) are apart.
    """

    table: Any  # pyarrow.Table
    path: Path
    n_runs: int
    wall_s: float
    compile_s: float
    workers: int
    chunks_run: int
    chunks_skipped: int
    summary: dict = field(default_factory=dict)
    startup_s: float = 0.0  # worker start (and warm-up on Dask), not counted in wall_s

    @property
    def runs_per_s(self) -> float:
        """Throughput of the runs done in this call (compile excluded)."""
        done = self.n_runs * self.chunks_run / max(self.chunks_run + self.chunks_skipped, 1)
        return done / self.wall_s if self.wall_s > 0 else math.inf


def _manifest(cases: dict, base: dict, chunk_size: int, seed: int = 0) -> dict:
    """What makes two sweeps the same: their cases, parameters, chunking and seed.

    The seed counts beyond the cases it drew: it also seeds each sampled run's
    noise (:func:`run_sensor_seed`), and a cases file's cases do not depend on it.
    """
    h = hashlib.sha256()
    for k in sorted(cases):
        h.update(k.encode())
        h.update(np.ascontiguousarray(cases[k]).tobytes())
    from importlib.metadata import version

    return {"cases_sha256": h.hexdigest(), "base": base, "chunk_size": chunk_size,
            "seed": seed, "n_runs": int(len(cases["run_id"])), "version": version("sheetsteer")}


def sweep(n: int | None = None, *, seed: int = 0, ranges: dict | None = None,
          sampling: str = "uniform", cases_csv: str | Path | None = None,
          base: dict | None = None, out: str | Path = "sweep.parquet", fmt: str = "parquet",
          workers: int | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
          scheduler: str | None = None, resume: bool = False,
          progress: Callable[[int, int, float], None] | None = None,
          optimality: bool | None = None) -> SweepResult:
    """Run N maneuvers and write their metrics table.

    Parameters
    ----------
    n : int
        Number of runs (ignored with ``cases_csv``).
    seed : int
        Root seed of the :class:`numpy.random.SeedSequence`.
    ranges : dict name -> (lo, hi)
        Parameters to vary (flat names, their units); default the core box
        ``x0_mm`` +-20, ``y0_mm`` +-10, ``phi0_deg`` +-5, or on the fly
        (``process_speed_mm_s`` > 0 in ``base``) ``y0_mm`` +-5, ``phi0_deg`` +-2
        and ``timing_error_mm`` +-0.5.
    sampling : {"uniform", "lhs"}
    cases_csv : path, optional
        Take the cases from this CSV instead of ranges.
    base : dict, optional
        Flat parameter overrides for every run.  ``t_end_s`` defaults to 15 s
        rest to rest (unless swept); on the fly each run's ``t_end_s`` follows
        from its process speed, as in :func:`sheetsteer.on_the_fly_scenario`.
    out : path
        The table (Parquet, or CSV with ``fmt="csv"``); chunks go to ``<out>.parts/``.
    workers : int, optional
        Local worker processes, at most the machine's cores (default: all
        cores, at most one per chunk); 0 or 1 runs in this process.  On Linux
        the workers are forked from this process (they start at once, with the
        compiled engines loaded); elsewhere they form a Dask LocalCluster.
    chunk_size : int
        Runs per task (default 50, about 0.35 s of work).
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler; overrides ``workers``.
    resume : bool
        Keep chunks already written by an interrupted sweep of the same cases.
    progress : callable(done_runs, total_runs, elapsed_s), optional
    optimality : bool, optional
        Give each row the distance to optimal (``t_optimal_s`` or
        ``travel_optimal_mm``, and ``optimality``).  Default: on when ``base``
        sets ``reference = "optimal"`` (each run plans its maneuver anyway);
        on the paper's reference it plans the optimum of each run (about
        0.1-0.3 s each), so it is off unless asked.
    """
    if fmt not in ("parquet", "csv"):
        raise ConfigError(f"fmt must be 'parquet' or 'csv', got {fmt!r}")
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ConfigError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ConfigError(f"workers must be an integer >= 0, got {workers!r}")
    cores = os.cpu_count() or 1
    if workers is not None and workers > cores and scheduler is None:
        raise ConfigError(f"workers = {workers} is more than this machine's {cores} cores: each "
                          f"run is CPU-bound, so use workers <= {cores} (or a Dask scheduler)")
    base = dict(base or {})
    if cases_csv is not None:
        cases = read_cases_csv(cases_csv)
    else:
        if n is None:
            raise ConfigError("n is required unless cases_csv is given")
        if ranges is None:
            ranges = ON_THE_FLY_RANGES if is_on_the_fly(base) else DEFAULT_RANGES
        cases = make_cases(n, seed, dict(ranges), sampling)
    for name in cases:
        if name != "run_id" and name in base:
            raise ConfigError(f"parameter {name!r} is both swept and fixed in base")
    # the default simulated time is only a default: not when swept, nor on the fly, where
    # each run's t_end_s follows from its process speed
    if not ({"t_end_s", "process_speed_mm_s"} & set(cases) or is_on_the_fly(base)):
        base = {"t_end_s": DEFAULT_T_END_S, **base}
    scenario_from_params(base)  # validate the shared part now
    out = Path(out)
    if out.exists() and out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name")
    parts = out.with_name(out.name + ".parts")
    if optimality is not None and not isinstance(optimality, bool):
        raise ConfigError(f"optimality must be True, False or None, got {optimality!r}")
    manifest = _manifest(cases, base, chunk_size, seed)
    manifest["optimality"] = optimality
    man_path = parts / "manifest.json"
    if resume and not parts.exists() and fmt == "parquet":
        done = finished_table(out, manifest)
        if done is not None:  # this very sweep ran to the end before: nothing to run
            from sheetsteer.studies.sweep_summary import summarize

            n_chunks = math.ceil(done.num_rows / chunk_size)
            return SweepResult(done, out, done.num_rows, 0.0, 0.0, 0, 0, n_chunks,
                               summarize(done))
    if parts.exists() and resume:
        old = json.loads(man_path.read_text()) if man_path.exists() else None
        if old != manifest:
            raise ConfigError(f"--resume: {parts} holds chunks of a different sweep "
                              "(cases, parameters, seed or chunk size differ); remove it to "
                              "start over")
    elif parts.exists():
        shutil.rmtree(parts)
    try:
        parts.mkdir(parents=True, exist_ok=True)
        write_text_atomic(man_path, json.dumps(manifest, indent=1))
    except OSError as exc:  # e.g. a folder that takes no new entries (/proc, read-only)
        raise ConfigError(f"--out: cannot write the sweep's chunks beside {out} "
                          f"({exc.strerror or exc})") from None
    try:
        return _run_sweep(cases, base, seed, chunk_size, parts, out, fmt, workers, scheduler,
                          resume, progress, optimality, manifest)
    except BaseException:
        if not any(parts.glob("chunk-*.parquet")):  # nothing to resume: leave nothing
            remove_parts(parts)
        raise


def _run_sweep(cases, base, seed, chunk_size, parts, out, fmt, workers, scheduler, resume,
               progress, optimality=None, manifest=None) -> SweepResult:
    """The chunks of a prepared sweep: run those not on disk, then assemble the table."""
    n_runs = len(cases["run_id"])
    n_chunks = math.ceil(n_runs / chunk_size)
    tasks, skipped = [], 0
    sampled = _is_sampled(base, cases)
    for c in range(n_chunks):
        sl = slice(c * chunk_size, min((c + 1) * chunk_size, n_runs))
        if resume and chunk_ok(chunk_path(parts, c), sl.stop - sl.start):
            skipped += 1
            continue
        tasks.append(ChunkTask(c, {k: v[sl] for k, v in cases.items()}, base, str(parts), seed,
                               optimality, sensor_seeds=sampled))

    t_c = time.perf_counter()
    plans = _plans(base, optimality)
    _worker_warmup(sampled, plans)  # fills numba's disk cache before any worker starts
    compile_s = time.perf_counter() - t_c
    done_runs = n_runs - sum(len(t.cases["run_id"]) for t in tasks)  # from skipped chunks
    n_workers, wall, startup_s = 0, 0.0, 0.0
    n_local = min(workers if workers is not None else os.cpu_count() or 1, len(tasks))
    if tasks:
        if scheduler is None and n_local <= 1:  # one task or one worker: no pool to start
            t0 = time.perf_counter()
            with CtrlC() as ctrl_c, gc_frozen():  # a Ctrl-C stops between runs
                for task in tasks:
                    rep = run_chunk(task, check=ctrl_c.check)
                    done_runs += rep.n_runs
                    if progress:
                        progress(done_runs, n_runs, time.perf_counter() - t0)
                ctrl_c.check()  # a Ctrl-C during the last run is not lost
            wall = time.perf_counter() - t0
        elif scheduler is None and fork_available():
            n_workers, wall, startup_s = run_on_fork_pool(tasks, n_local, n_runs, done_runs,
                                                          progress, run_chunk)
        else:
            n_workers, wall, startup_s = run_on_dask(tasks, workers, scheduler, n_runs,
                                                     done_runs, progress, run_chunk,
                                                     _worker_warmup, (sampled, plans))
    table = assemble(parts, n_chunks, n_runs)
    write_table(table, out, fmt, manifest)
    remove_parts(parts)
    from sheetsteer.studies.sweep_summary import summarize

    return SweepResult(table, out, n_runs, wall, compile_s, n_workers, len(tasks), skipped,
                       summarize(table), startup_s)


def text_progress(stream=None) -> Callable[[int, int, float], None]:
    """A progress bar with runs/s and ETA on a terminal, a line per ~10 % otherwise.

    See :class:`sheetsteer.ui.console.RunsProgress` (call ``close()`` on it
    when a sweep is cut short).
    """
    from sheetsteer.ui.console import RunsProgress

    return RunsProgress("sweep", stream=stream)
