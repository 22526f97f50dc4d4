"""Robustness study: yield against noise, slip stiffness, limits and control rate.

For each factor and each of its levels, a sweep of the same seeded box of
initial errors runs on the realistic loop (sampled data, sensor noise,
compliant nips by default), with that one factor changed from the base.  The
yield is the fraction of runs that end within spec (0.05 mm, 0.05 deg at rest
by default: the realistic-plant limits).

With ``sensing = "edges"`` the controller runs on the observer's estimates
(edge sensors and encoders, issue 11), and the default factors are the sensing
hardware's (:data:`SENSING_FACTORS`): pixel pitch, edge noise, line rate and
wheel-encoder resolution; each level's row also gives the estimation errors.
Every run of a level draws its noise from its own seed (the sweep's
per-run sensor seeds), the same seed at every level of every factor, so the
rows do not depend on the worker count and the levels are compared on the
same noise.

A factor may also be a choice rather than a number: an observer kind
(``observer=ekf,luenberger``), a fault kind (``edge_fault=none,stuck,biased``), or any
parameter whose values are names (:data:`CHOICE_FACTORS`).  A nip slip is the numeric
factor ``slip_fault_wheel=0,1,2`` (0: none; the nip and when it loses its grip from the
base's ``slip_fault_at_s`` and ``slip_fault_for_s``, e.g. a ``--config`` file): the fault
monitor reads it as a slip, not a sensor fault (:mod:`sheetsteer.estimation.edge_faults`).

``extend_s`` checks that each verdict is stable: every level's box runs again, on the
same cases and noise, to ``extend_s``, and the row counts the runs converged at
``t_end_s`` that are converged at ``extend_s`` with the same ``t_converged_s``
(``stable``) and those whose verdict or time moved (``moved``).  A run converged
only in its last samples (the wheels dithering about the at-rest limit, issue 19)
moves; with the hold (q5, :mod:`sheetsteer.control.hold`) none should.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from sheetsteer.files import write_text_atomic
from sheetsteer.scenario import ConfigError, did_you_mean, flat_keys, paper_scenario

#: the realistic base every level changes one factor of
REALISTIC_BASE = {"control_rate_hz": 2000.0, "sensor_noise": True, "plant": "compliant",
                  "t_end_s": 12.0, "final_pos_tol_mm": 0.05, "final_phi_tol_deg": 0.05,
                  "final_steer_tol_deg": 0.05}
#: default factors and levels (units of the parameter names)
DEFAULT_FACTORS = {
    "sigma_pos_um": [1.0, 5.0, 20.0],
    "creep_lat_n_per_mm_s": [0.1, 0.3, 1.0],
    "steer_rate_limit_deg_s": [150.0, 600.0],
    "control_rate_hz": [1200.0, 2000.0],
}
#: the default factors under ``sensing = "edges"``: the sensing hardware a paper-path
#: engineer chooses, each from the default (first the better or equal) to a cheaper part
SENSING_FACTORS = {
    # pixel pitch of the line sensors [um]: 10 (the default, a 2540 dpi CIS), then the
    # 1200, 600 and 300 dpi contact image sensors of office scanners (21.2, 42.3, 84.7 um):
    # the pitch is the price of the part, and 300 dpi is the cheapest that is sold
    "edge_pixel_um": [10.0, 21.2, 42.3, 84.7],
    # one scan's edge noise [um]: clean optics on a clean cut edge (2), the default (5),
    # dust on the glass or a fibrous, deckled edge (20), a curled or fluttering edge
    # lifting out of focus (50, half the position spec)
    "edge_noise_um": [2.0, 5.0, 20.0, 50.0],
    # line rate [Hz]: a fast CIS (10 kHz), the default 5 kHz, the 2 kHz control rate itself
    # (one scan a sample, nothing to average), and 1 kHz, below it (every other sample
    # has no reading: a slow, cheap sensor or one scanning at full resolution)
    "edge_line_rate_hz": [10000.0, 5000.0, 2000.0, 1000.0],
    # wheel-encoder counts per revolution: 65536 (the default, 16-bit absolute), 16384 and
    # 4096 (14- and 12-bit magnetic encoders), 1024 (a 256-line incremental encoder read in
    # quadrature, the cheap motor-mounted kind); the filter reads the counts
    "encoder_counts_per_rev": [65536, 16384, 4096, 1024],
}
#: the parameters a factor may take by name, and their levels (anything else is a number)
CHOICE_FACTORS = {
    "observer": ("ekf", "luenberger"),
    "edge_fault": ("none", "blocked", "stuck", "biased"),
    "encoder_speed": ("counts", "window", "edge_timing"),
    "plant": ("rigid", "compliant"),
}
#: the summary's estimation figures a sensing-edges row adds (p95 and max over its runs)
ESTIMATION_COLUMNS = ("estimation_rms_y_mm_p95", "estimation_max_y_mm_max",
                      "estimation_rms_phi_deg_p95", "blind_s_max")
#: under sensing "edges", each row's fault-monitor counts: the runs with an edge sensor
#: isolated, and the runs with samples read as a nip slip (sweep_summary.fault_figures)
FAULT_COLUMNS = ("runs_isolated", "runs_slip_seen")


def parse_factor(text: str) -> tuple[str, list[float] | list[str]]:
    """'NAME=V1,V2,...' -> (name, [v1, v2, ...]), with errors naming the factor.

    The levels are numbers, or for a parameter of :data:`CHOICE_FACTORS` its names
    (``observer=ekf,luenberger``), each checked against the parameter's choices.
    """
    if "=" not in text:
        raise ConfigError(f"--factor must be NAME=V1,V2,..., got {text!r}")
    name, vals = text.split("=", 1)
    name = name.strip()
    if name not in flat_keys():
        raise ConfigError(f"unknown parameter {name!r} in --factor"
                          f"{did_you_mean(name, flat_keys())}")
    words = [v.strip() for v in vals.split(",") if v.strip()]
    if name in CHOICE_FACTORS:
        bad = [w for w in words if w not in CHOICE_FACTORS[name]]
        if bad:
            raise ConfigError(f"--factor {name}: {bad[0]!r} is not one of "
                              f"{', '.join(CHOICE_FACTORS[name])}")
        levels: list = words
    else:
        try:
            levels = [float(v) for v in words]
        except ValueError:
            raise ConfigError(f"--factor {name}: levels must be numbers, got {vals!r}") from None
    if not levels:
        raise ConfigError(f"--factor {name}: give at least one level")
    if len(set(levels)) != len(levels):
        raise ConfigError(f"--factor {name}: a level is given twice in {vals!r}")
    return name, levels


def level_text(v: float | int | str) -> str:
    """A level as written in file names and tables: a name or an int in full, a float as
    ``%g``."""
    return v if isinstance(v, str) else str(v) if isinstance(v, int) else f"{v:g}"


def verdict_stability(short: dict, long: dict) -> dict:
    """How the verdicts of one box at two end times compare (two sweep tables as dicts of
    columns, the same cases and noise): ``stable``, the runs converged in ``short`` that
    are converged in ``long`` with the same ``t_converged_s`` (to 1e-9 s), ``moved``
    those that are not, and ``moved_run_ids`` (the first 20)."""
    if list(short["run_id"]) != list(long["run_id"]):
        raise ValueError("verdict_stability needs the same runs at both end times")
    moved, stable = [], 0
    for rid, ca, cb, ta, tb in zip(short["run_id"], short["converged"], long["converged"],
                                   short["t_converged_s"], long["t_converged_s"], strict=True):
        if not ca:
            continue
        if cb and abs(float(ta) - float(tb)) <= 1e-9:
            stable += 1
        else:
            moved.append(int(rid))
    return {"stable": stable, "moved": len(moved), "moved_run_ids": moved[:20]}


def robustness_study(factors: dict[str, list[float]] | None = None, *, n: int = 10,
                     seed: int = 0, base: dict[str, Any] | None = None,
                     out_dir: str | Path = "robustness", workers: int | None = None,
                     progress=None, sensing: str | None = None,
                     chunk_size: int | None = None, resume: bool = False,
                     on_level=None, extend_s: float | None = None) -> dict:
    """Run the study; writes ``yield.json``, ``yield.csv``, ``yield.png`` and per-level tables.

    ``sensing`` (``"ideal"`` or ``"edges"``, default: the base's) sets what the controller
    reads; under ``"edges"`` the default factors are :data:`SENSING_FACTORS` and each row
    adds :data:`ESTIMATION_COLUMNS`.  ``chunk_size``: runs per task of each level's sweep.
    ``resume``: keep what an interrupted study of the same levels, runs and seed wrote (the
    levels that finished, and the chunks of the one cut short; see ``sweep``'s).
    ``on_level(text)``, if given, is told each level before it runs, e.g.
    ``"level 2/10: sigma_pos_um=5"`` (a progress display's label).
    ``extend_s`` (> the base's ``t_end_s``): run every level again to that end time and
    add ``stable``, ``moved`` and ``moved_run_ids`` to its row (:func:`verdict_stability`).
    """
    from sheetsteer.studies.sweep import (
        DEFAULT_CHUNK_SIZE,
        DEFAULT_RANGES,
        ON_THE_FLY_RANGES,
        as_parameter,
        is_on_the_fly,
        sweep,
    )

    base = {**REALISTIC_BASE, **(base or {})}
    if sensing is not None:
        base["sensing"] = sensing
    edges = base.get("sensing") == "edges"
    if factors is None:
        factors = SENSING_FACTORS if edges else DEFAULT_FACTORS
    factors = {name: [as_parameter(name, v) for v in levels]
               for name, levels in factors.items()}
    box = ON_THE_FLY_RANGES if is_on_the_fly(base) else DEFAULT_RANGES
    for name in factors:
        if name in box:  # sweep() would say "both swept and fixed in base"
            raise ConfigError(f"factor {name!r}: every level sweeps {', '.join(box)} over "
                              "the box of initial errors already; choose another factor")
    for name, levels in factors.items():  # validate every level before any run
        for v in levels:
            paper_scenario(**{**base, name: v})
    if extend_s is not None:
        t_end = paper_scenario(**base).t_end_s
        if not (isinstance(extend_s, (int, float)) and not isinstance(extend_s, bool)
                and math.isfinite(extend_s) and extend_s > t_end):
            raise ConfigError(f"extend_s must be a time beyond t_end_s = {t_end:g} "
                              f"s, got {extend_s!r}")
        for name, levels in factors.items():
            for v in levels:
                paper_scenario(**{**base, name: v, "t_end_s": float(extend_s)})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    n_levels = sum(len(levels) for levels in factors.values())
    for name, levels in factors.items():
        for v in levels:
            label = f"level {len(rows) + 1}/{n_levels}: {name}={level_text(v)}"
            if on_level is not None:
                on_level(label)
            res = sweep(n, seed=seed, base={**base, name: v},
                        out=out / f"{name}={level_text(v)}.parquet", workers=workers,
                        progress=progress, resume=resume,
                        chunk_size=DEFAULT_CHUNK_SIZE if chunk_size is None else chunk_size)
            s = res.summary
            row = {"factor": name, "level": v, "n_runs": s["n_runs"],
                   "runs_failed": s["n_runs"] - s["status_counts"].get("ok", 0),
                   "converged": s["converged"], "yield": s["yield"],
                   "t_converged_p95_s": s["t_converged_s"]["p95"],
                   "max_abs_steering_deg": s["max_abs_steering_deg"]["max"]}
            if edges:
                e = s.get("estimation")
                for col in ESTIMATION_COLUMNS:
                    key, q = col.rsplit("_", 1)
                    row[col] = None if e is None else e[key][q]
                f = s.get("faults") or {}
                for col in FAULT_COLUMNS:  # a slip level: isolated as a sensor fault?
                    row[col] = f.get(col)
            if extend_s is not None:
                if on_level is not None:
                    on_level(f"{label}, to {float(extend_s):g} s")
                longer = sweep(n, seed=seed, base={**base, name: v, "t_end_s": float(extend_s)},
                               out=out / f"{name}={level_text(v)}-extended.parquet",
                               workers=workers, progress=progress, resume=resume,
                               chunk_size=DEFAULT_CHUNK_SIZE if chunk_size is None
                               else chunk_size)
                row.update(verdict_stability(res.table.to_pydict(), longer.table.to_pydict()))
            rows.append(row)
    result = {"base": base, "n_per_level": n, "seed": seed, "rows": rows}
    if extend_s is not None:
        result["extend_s"] = float(extend_s)
    write_text_atomic(out / "yield.json", json.dumps(result, indent=1))
    cols = ["factor", "level", "n_runs", "runs_failed", "converged", "yield", "t_converged_p95_s",
            "max_abs_steering_deg", *((*ESTIMATION_COLUMNS, *FAULT_COLUMNS) if edges else ()),
            *(("stable", "moved") if extend_s is not None else ())]
    lines = [",".join(cols)]
    lines += [",".join(_csv_cell(c, r[c]) for c in cols) for r in rows]
    write_text_atomic(out / "yield.csv", "\n".join(lines) + "\n")
    plot_yield(rows, out / "yield.png")
    return result


def _csv_cell(col: str, v) -> str:
    if v is None:
        return ""
    if col in ("factor", "n_runs", "runs_failed", "converged", "stable", "moved",
               *FAULT_COLUMNS):
        return str(v)
    if col == "level":
        return level_text(v)
    return {"yield": f"{v:.4f}", "t_converged_p95_s": f"{v:.3f}",
            "max_abs_steering_deg": f"{v:.2f}"}.get(col, f"{v:.6g}")


def yield_table(rows: list[dict]):
    """The yield table as a rich table (with the estimation errors under sensing edges)."""
    from sheetsteer.ui.console import columns_table

    edges = bool(rows) and "estimation_rms_y_mm_p95" in rows[0]

    def um(v, f=1e3, d=2):
        return "-" if v is None else f"{f * v:.{d}f}"

    head = [("factor", "left"), ("level", "right"), ("yield", "right"), ("failed", "right"),
            ("t95 [s]", "right"), ("steer [deg]", "right")]
    if edges:
        head += [("est y RMS p95 [um]", "right"), ("est y max [um]", "right"),
                 ("est phi RMS p95 [mdeg]", "right"), ("isolated", "right"),
                 ("slip seen", "right")]
    extended = bool(rows) and "stable" in rows[0]
    if extended:  # the verdicts checked on longer runs (robustness_study's extend_s)
        head += [("stable", "right"), ("moved", "right")]
    body = []
    for r in rows:
        line = [r["factor"], level_text(r["level"]), f"{100 * r['yield']:.1f}%",
                str(r["runs_failed"]), f"{r['t_converged_p95_s']:.3f}",
                f"{r['max_abs_steering_deg']:.2f}"]
        if edges:
            line += [um(r["estimation_rms_y_mm_p95"]), um(r["estimation_max_y_mm_max"]),
                     um(r["estimation_rms_phi_deg_p95"], d=3),
                     *("-" if r.get(c) is None else str(r[c]) for c in FAULT_COLUMNS)]
        if extended:
            line += [f"{r['stable']}/{r['converged']}", str(r["moved"])]
        body.append(line)
    return columns_table(head, body)


def format_table(rows: list[dict]) -> str:
    """The yield table as plain text."""
    from sheetsteer.ui.console import render_plain

    return render_plain(yield_table(rows))


def plot_yield(rows: list[dict], path: Path) -> None:
    """Yield against each factor's level, one panel per factor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    names = list(dict.fromkeys(r["factor"] for r in rows))
    edges = bool(rows) and "estimation_rms_y_mm_p95" in rows[0]
    n_rows = 2 if edges else 1
    fig, axes = plt.subplots(n_rows, len(names), figsize=(3.6 * len(names), 3.4 * n_rows),
                             squeeze=False)
    for k, name in enumerate(names):
        sel = [r for r in rows if r["factor"] == name]
        named = any(isinstance(r["level"], str) for r in sel)  # choices: in the given order
        if not named:
            sel.sort(key=lambda r: r["level"])
        lv = [r["level"] for r in sel]
        ax = axes[0, k]
        ax.plot(lv, [100 * r["yield"] for r in sel], "o-", label="within spec")
        if any(r.get("runs_failed") for r in sel):  # runs that ended early (a named cause)
            ax.plot(lv, [100 * r["runs_failed"] / max(r["n_runs"], 1) for r in sel], "x--",
                    color="C3", label="ended early")
            ax.legend(fontsize=8)
        ax.set_ylabel("runs [%]")
        ax.set_ylim(-5, 105)
        if edges:  # the estimation error behind the yield, over the level's runs
            ax = axes[1, k]
            for col, label in (("estimation_rms_y_mm_p95", "y RMS p95"),
                               ("estimation_max_y_mm_max", "y max")):
                ax.plot(lv, [float("nan") if r[col] is None else 1e3 * r[col] for r in sel],
                        "o-", label=label)
            ax.set_yscale("log")
            ax.set_ylabel("estimation error [um]")
            ax.legend(fontsize=8)
        for ax in axes[:, k]:
            if not named and min(lv) > 0 and max(lv) >= 8 * min(lv):  # over decades: log
                ax.set_xscale("log")
                ax.set_xticks(lv, [level_text(v) for v in lv])
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(name)
            ax.grid(alpha=0.3)
    fig.suptitle("Robustness: fraction of maneuvers within spec"
                 + (" (controller on the edge-sensor estimates)" if edges else ""))
    fig.tight_layout()
    from sheetsteer.plots import save_figure

    save_figure(fig, Path(path))
