"""Read a sweep table: a summary dict, a text table, the capture map and error histograms."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def _col(table, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def summarize(table) -> dict:
    """Yield and distributions of a sweep's metrics table (a pyarrow.Table)."""
    n = table.num_rows
    status = _col(table, "status")
    conv = _col(table, "converged").astype(bool)
    tc = _col(table, "t_converged_s").astype(float)
    steer = _col(table, "max_abs_steering_deg").astype(float)
    sw = _col(table, "switch_count").astype(float)

    def pct(v, q):
        v = v[np.isfinite(v)]
        return float(np.percentile(v, q)) if len(v) else math.nan

    counts = {s: int((status == s).sum()) for s in sorted(set(status.tolist()))}
    out = {
        "n_runs": n,
        "status_counts": counts,
        "converged": int(conv.sum()),
        "yield": float(conv.mean()) if n else math.nan,
        "t_converged_s": {"p50": pct(tc, 50), "p95": pct(tc, 95), "max": pct(tc, 100)},
        "max_abs_steering_deg": {"p50": pct(steer, 50), "max": pct(steer, 100)},
        "switch_count": {"p50": pct(sw, 50), "max": pct(sw, 100)},
    }
    ratios = optimality_ratios(table)
    if ratios is not None:
        out["optimality"] = ratios
    est = estimation_figures(table)
    if est is not None:
        out["estimation"] = est
    faults = fault_figures(table)
    if faults is not None:
        out["faults"] = faults
    return out


def fault_figures(table) -> dict | None:
    """Sensing "edges": how many runs had an edge sensor isolated by the fault monitor
    (``runs_isolated``) and how many had samples it read as a nip slip
    (``runs_slip_seen``); None when no run reports them (sensing "ideal")."""
    if "edge_isolations" not in table.column_names:
        return None
    iso = table.column("edge_isolations").to_pylist()
    slip = table.column("nip_slip_samples").to_pylist()
    if all(v is None for v in iso):
        return None
    return {"runs_isolated": sum(1 for v in iso if v), "runs_slip_seen": sum(1 for v in slip
                                                                              if v)}


def estimation_figures(table) -> dict | None:
    """Sensing "edges": the runs' estimation errors (p50, p95, max over the runs that
    report them), or None when no run does (sensing "ideal")."""
    if "estimation_rms_y_mm" not in table.column_names:
        return None
    out = {}
    for name in ("estimation_rms_y_mm", "estimation_max_y_mm", "estimation_rms_phi_deg",
                 "blind_s"):
        v = _col(table, name).astype(float)
        v = v[np.isfinite(v)]
        if not len(v):
            return None
        out[name] = {"p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
                     "max": float(v.max())}
    return out


def optimality_ratios(table) -> dict | None:
    """The distance to optimal over the runs whose optimum is known, or None if none is.

    A run that did not converge counts as infinitely far (as in
    benchmarks/bench_optimal.py), so the median and p95 are over every run
    with a yardstick: p50 and p95 (the nearest observed rank at or above,
    ``method="higher"``), the max, and ``n`` (runs with a yardstick).
    """
    names = table.column_names
    if "t_optimal_s" not in names:
        return None
    best = _col(table, "t_optimal_s").astype(float)
    known = np.isfinite(best) & (best > 0)
    if not known.any():
        return None
    ratio = _col(table, "optimality").astype(float)[known]
    conv = _col(table, "converged").astype(bool)[known]
    r = np.where(conv & np.isfinite(ratio), ratio, np.inf)
    return {"n": int(known.sum()), "p50": float(np.percentile(r, 50, method="higher")),
            "p95": float(np.percentile(r, 95, method="higher")), "max": float(r.max()),
            "t_optimal_s_p50": float(np.median(best[known]))}


def summary_table(s: dict):
    """:func:`summarize`'s dict as a rich table (name, value)."""
    from sheetsteer.ui.console import key_value_table

    tc, st, sw = s["t_converged_s"], s["max_abs_steering_deg"], s["switch_count"]
    return key_value_table([
        ("runs", f"{s['n_runs']}  (" + ", ".join(f"{k}: {v}" for k, v in
                                                  s["status_counts"].items()) + ")"),
        ("converged (yield)", f"{s['converged']}  ({100 * s['yield']:.2f} %)"),
        ("t_converged p50 / p95 / max", f"{tc['p50']:.3f} / {tc['p95']:.3f} / {tc['max']:.3f} s"),
        ("max |steering| p50 / max", f"{st['p50']:.2f} / {st['max']:.2f} deg"),
        ("switches p50 / max", f"{sw['p50']:.0f} / {sw['max']:.0f}"),
        *([("optimality p50 / p95 / max", "{p50:.3f} / {p95:.3f} / {max:.3f} x T*  ({n} runs "
            "planned; a miss counts as inf)".format(**s["optimality"]))]
          if "optimality" in s else []),
        *([(f"{label} p50 / p95 / max",
            " / ".join(f"{f * s['estimation'][k][q]:.{d}f}" for q in ("p50", "p95", "max"))
            + f" {unit}")
           for label, k, f, d, unit in (
               ("estimation RMS y", "estimation_rms_y_mm", 1e3, 2, "um"),
               ("estimation max y", "estimation_max_y_mm", 1e3, 2, "um"),
               ("estimation RMS phi", "estimation_rms_phi_deg", 1e3, 3, "mdeg"),
               ("blind time", "blind_s", 1e3, 1, "ms"))]
          if "estimation" in s else []),
    ])


def format_summary(s: dict) -> str:
    """A short plain-text table of :func:`summarize`'s dict."""
    from sheetsteer.ui.console import render_plain

    return render_plain(summary_table(s))


def plot_capture_map(table, path: Path) -> None:
    """Converged or not over y0 x phi0, coloured by convergence time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sheetsteer.result import METRIC_COLUMNS

    # the case parameters: the columns before the metrics (a cases file may hold one only,
    # then the map is that parameter against the convergence time; with none, the run id)
    params = [n for n in table.column_names
              if n not in METRIC_COLUMNS and n not in ("run_id", "sensor_seed")] or ["run_id"]
    xname = "y0_mm" if "y0_mm" in params else params[0]
    rest = [n for n in params if n != xname]
    yname = "phi0_deg" if "phi0_deg" in rest else rest[0] if rest else "t_converged_s"
    conv = _col(table, "converged").astype(bool)
    tc = _col(table, "t_converged_s").astype(float)
    x, y = _col(table, xname).astype(float), _col(table, yname).astype(float)
    if yname == "t_converged_s":
        y = np.where(conv, y, 0.0)  # an unconverged run has no time: drawn on the axis
    fig, ax = plt.subplots(figsize=(7, 5))
    sc = ax.scatter(x[conv], y[conv], c=tc[conv], s=10, cmap="viridis", label="converged")
    if (~conv).any():
        ax.scatter(x[~conv], y[~conv], marker="x", c="red", s=25, label="not converged")
    fig.colorbar(sc, ax=ax, label="t_converged [s]")
    ax.set_xlabel(f"{xname} [{'mm' if xname.endswith('_mm') else xname.rsplit('_', 1)[-1]}]")
    ax.set_ylabel(f"{yname} [{'deg' if yname.endswith('_deg') else yname.rsplit('_', 1)[-1]}]"
                  if yname != "t_converged_s" else "t_converged [s] (0: not converged)")
    ax.set_title(f"Capture map: {int(conv.sum())}/{len(conv)} converged")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    from sheetsteer.plots import save_figure

    save_figure(fig, Path(path))


def plot_final_errors(table, path: Path) -> None:
    """Histograms of the final x, y, phi errors (log10 of their magnitudes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, (name, unit) in zip(axes, (("final_x_mm", "mm"), ("final_y_mm", "mm"),
                                       ("final_phi_deg", "deg")), strict=True):
        v = np.abs(_col(table, name).astype(float))
        v = v[np.isfinite(v)]
        ax.hist(np.log10(np.maximum(v, 1e-16)), bins=40, color="C0")
        ax.axvline(-2, color="r", ls="--", lw=1, label="spec 0.01")
        ax.set_xlabel(f"log10 |{name}| [{unit}]")
        ax.set_ylabel("runs")
        ax.legend(fontsize=8)
    fig.suptitle("Final errors of the sweep")
    fig.tight_layout()
    from sheetsteer.plots import save_figure

    save_figure(fig, Path(path))
