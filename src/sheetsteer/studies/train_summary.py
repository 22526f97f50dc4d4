"""A train's figures: summary.json's numbers, the yield's confidence bound, the plots.

They read a sheet table with its schedule's columns (:func:`sheetsteer.studies.train_sheets.
apply_schedule`) and nothing else.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sheetsteer.studies.train_sheets import FAILURES, failure_counts

#: the quantile of |error| the summary gives: 99.73 %, the share of a normal law within
#: 3 sigma; of the magnitude, so a bias is in it
QUANTILE = 0.9973
#: the one-sided confidence of the yield's lower bound
CONFIDENCE = 0.95
#: the errors at the transfer nip: (summary name, column, factor to the summary's unit, unit)
ERRORS = (("timing_error", "timing_error_mm", 1e3, "um"),
          ("lateral_error", "lateral_error_mm", 1e3, "um"),
          ("skew_error", "skew_error_deg", 1.0, "deg"))


def yield_lower_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """Clopper-Pearson one-sided lower confidence bound on a yield of k in n.

    The p with P(X >= k | n, p) = 1 - confidence, i.e. the (1 - confidence) quantile of
    Beta(k, n - k + 1); 0 for k = 0.  For k = n it is (1 - confidence)^(1/n): 3,000 sheets
    all within spec give 0.999002 at 95 %.
    """
    if not 0 <= k <= n or n < 1:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k = {k}, n = {n}")
    if k == 0:
        return 0.0
    from scipy.special import betaincinv  # Beta's quantile (scipy.stats' beta.ppf is it)

    return float(betaincinv(k, n - k + 1, 1.0 - confidence))


def _stats(v: np.ndarray, scale: float) -> dict[str, float | None]:
    v = v[np.isfinite(v)] * scale
    if len(v) == 0:
        return {"p9973": None, "mean": None, "std": None}
    return {"p9973": float(np.quantile(np.abs(v), QUANTILE)), "mean": float(v.mean()),
            "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0}


def _percentiles(v: np.ndarray, qs=(50, 99)) -> dict[str, float | None]:
    v = v[np.isfinite(v)]
    out: dict[str, float | None] = {f"p{q}": (float(np.percentile(v, q)) if len(v) else None)
                                    for q in qs}
    out["max"] = float(v.max()) if len(v) else None
    return out


def spec_ratio(cols: dict[str, np.ndarray], pos_tol_mm: float, phi_tol_deg: float
               ) -> np.ndarray:
    """Per sheet, the largest of |error| / its limit (1 at the spec's edge; NaN: no run)."""
    return np.max(np.column_stack([np.abs(cols["lateral_error_mm"]) / pos_tol_mm,
                                   np.abs(cols["timing_error_mm"]) / pos_tol_mm,
                                   np.abs(cols["skew_error_deg"]) / phi_tol_deg]), axis=1)


def summarize_train(cols: dict[str, np.ndarray], pos_tol_mm: float, phi_tol_deg: float
                    ) -> dict[str, Any]:
    """summary.json's figures of a sheet table with its schedule's columns.

    ``yield`` is the fraction of sheets within spec; each error's ``_p9973`` is the
    99.73 % quantile of its magnitude (numpy's linear interpolation), ``_mean`` and
    ``_std`` its mean and standard deviation, over the sheets whose run gave one (late
    sheets included: they ran); ``worst_sheet`` the sheet with the largest
    :func:`spec_ratio`.  Under the on-board reference, ``onboard``: the sheets
    ``planned``, the ``fallbacks`` to the paper's reference and their
    ``fallback_reasons`` (the planner's statuses, :mod:`sheetsteer.studies.train_sheets`).
    """
    n = len(cols["sheet"])
    ok = np.asarray(cols["within_spec"], bool)
    k = int(ok.sum())
    out: dict[str, Any] = {
        "sheets": n, "within_spec": k, "yield": k / n,
        "yield_lower_bound": yield_lower_bound(k, n),
        "yield_lower_bound_method": f"Clopper-Pearson, one-sided {CONFIDENCE:.0%}",
        "failures": failure_counts(cols["failure"]),
    }
    for name, col, scale, unit in ERRORS:
        st = _stats(np.asarray(cols[col], float), scale)
        out.update({f"{name}_{key}_{unit}": v for key, v in st.items()})
    out["errors_over_sheets"] = int(np.isfinite(np.asarray(cols["lateral_error_mm"],
                                                           float)).sum())
    out["correction_distance_mm"] = _percentiles(np.asarray(cols["correction_distance_mm"],
                                                            float))
    out["ready_time_s"] = _percentiles(np.asarray(cols["ready_time_s"], float))
    margin = np.asarray(cols["ready_margin_s"], float)
    out["ready_margin_s"] = {"min": float(margin.min()) if n else None,
                             "p1": float(np.percentile(margin, 1)) if n else None}
    est = np.asarray(cols["estimation_error_y_mm"], float)
    if np.isfinite(est).any():
        out["estimation_error_p9973"] = {
            "x_um": _stats(np.asarray(cols["estimation_error_x_mm"], float), 1e3)["p9973"],
            "y_um": _stats(est, 1e3)["p9973"],
            "phi_deg": _stats(np.asarray(cols["estimation_error_phi_deg"], float), 1.0)["p9973"]}
    ratio = spec_ratio(cols, pos_tol_mm, phi_tol_deg)
    out["worst_sheet"] = None
    if np.isfinite(ratio).any():
        w = int(np.nanargmax(ratio))
        out["worst_sheet"] = {
            "sheet": int(cols["sheet"][w]), "failure": str(cols["failure"][w]),
            "spec_ratio": float(ratio[w]),
            "lateral_error_um": float(cols["lateral_error_mm"][w] * 1e3),
            "skew_error_deg": float(cols["skew_error_deg"][w]),
            "timing_error_um": float(cols["timing_error_mm"][w] * 1e3),
            "feeder_lateral_mm": float(cols["feeder_lateral_mm"][w]),
            "feeder_skew_deg": float(cols["feeder_skew_deg"][w]),
            "feeder_timing_mm": float(cols["feeder_timing_mm"][w])}
    ran = [str(v) for v in cols.get("onboard_status", ()) if v]  # "" or null: not on board
    if ran:
        by = {r: ran.count(r) for r in sorted(set(ran))}
        planned = by.pop("planned", 0)
        out["onboard"] = {"planned": planned, "fallbacks": sum(by.values()),
                          "fallback_reasons": by}
    bad = [i for i in range(n) if cols["failure"][i] in ("invalid", "engine")]
    if bad:
        out["first_run_failure"] = {"sheet": int(cols["sheet"][bad[0]]),
                                    "message": str(cols["message"][bad[0]])}
    return out


def summary_rows(s: dict[str, Any]) -> list[tuple[str, str]]:
    """The lines the command prints: (label, value)."""
    def num(v, fmt):
        return "n/a" if v is None else format(v, fmt)

    fails = ", ".join(f"{r} {s['failures'][r]}" for r in FAILURES if s["failures"][r]) or "none"
    rows = [("sheets", f"{s['sheets']}"),
            ("yield", f"{s['yield']:.2%} within spec ({s['within_spec']} sheets; "
                      f"{s['yield_lower_bound_method']} lower bound "
                      f"{s['yield_lower_bound']:.4%})"),
            ("failures", fails)]
    for name, _, _, unit in ERRORS:
        rows.append((name.replace("_", " "),
                     f"p99.73 |e| {num(s[f'{name}_p9973_{unit}'], '.3g')} {unit}, mean "
                     f"{num(s[f'{name}_mean_{unit}'], '+.3g')}, std "
                     f"{num(s[f'{name}_std_{unit}'], '.3g')}"))
    cd = s["correction_distance_mm"]
    rows.append(("correction distance", f"p50 {num(cd['p50'], '.1f')} mm, p99 "
                 f"{num(cd['p99'], '.1f')} mm, max {num(cd['max'], '.1f')} mm"))
    rt, rm = s["ready_time_s"], s["ready_margin_s"]
    rows.append(("ready", f"time p99 {num(None if rt['p99'] is None else rt['p99'] * 1e3, '.1f')}"
                 f" ms, max {num(None if rt['max'] is None else rt['max'] * 1e3, '.1f')} ms; "
                 f"least margin {num(None if rm['min'] is None else rm['min'] * 1e3, '.1f')} ms"))
    if "estimation_error_p9973" in s:
        e = s["estimation_error_p9973"]
        rows.append(("estimation at transfer", f"p99.73 |e| x {num(e['x_um'], '.3g')} um, y "
                     f"{num(e['y_um'], '.3g')} um, phi {num(e['phi_deg'], '.3g')} deg"))
    if "onboard" in s:
        ob = s["onboard"]
        why = ", ".join(f"{r} {c}" for r, c in ob["fallback_reasons"].items())
        rows.append(("on-board plans", f"{ob['planned']} planned, {ob['fallbacks']} on the "
                     f"paper's reference{f' ({why})' if why else ''}"))
    w = s["worst_sheet"]
    if w is not None:
        rows.append(("worst sheet", f"#{w['sheet']} ({w['failure'] or 'within spec'}): "
                     f"lateral {w['lateral_error_um']:+.1f} um, skew "
                     f"{w['skew_error_deg']:+.4f} deg, timing {w['timing_error_um']:+.1f} um"))
    return rows


# --- figures --------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_errors(cols: dict[str, np.ndarray], pos_tol_mm: float, phi_tol_deg: float, path: Path
                ) -> None:
    """The three errors at the transfer nip against the sheet index, the spec as bands."""
    from sheetsteer.plots import save_figure

    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    sheet = cols["sheet"]
    ok = np.asarray(cols["within_spec"], bool)
    for ax, (name, col, scale, unit) in zip(axes, ERRORS, strict=True):
        v = np.asarray(cols[col], float) * scale
        tol = (pos_tol_mm * 1e3) if unit == "um" else phi_tol_deg
        ax.axhspan(-tol, tol, color="C2", alpha=0.12, lw=0, label="spec")
        ax.plot(sheet[ok], v[ok], ".", ms=2, color="C0", label="within spec")
        if (~ok).any():
            ax.plot(sheet[~ok], v[~ok], ".", ms=3, color="C3", label="failed")
        ax.set_ylabel(f"{name.replace('_', ' ')} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right", ncol=3)
    axes[-1].set_xlabel("sheet")
    axes[0].set_title("Errors at the transfer nip")
    fig.tight_layout()
    save_figure(fig, path)


def plot_histograms(cols: dict[str, np.ndarray], pos_tol_mm: float, phi_tol_deg: float,
                    path: Path) -> None:
    """Histograms of the three errors at the transfer nip, the spec's limits marked."""
    from sheetsteer.plots import save_figure

    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, (name, col, scale, unit) in zip(axes, ERRORS, strict=True):
        v = np.asarray(cols[col], float) * scale
        v = v[np.isfinite(v)]
        tol = (pos_tol_mm * 1e3) if unit == "um" else phi_tol_deg
        if len(v):  # bins across the spec and the data alike, so both show to scale
            lo, hi = min(v.min(), -tol), max(v.max(), tol)
            ax.hist(v, bins=np.linspace(lo, hi, 61), color="C0")
        for s in (-tol, tol):
            ax.axvline(s, color="C3", ls="--", lw=1, label="spec" if s > 0 else None)
        ax.set_xlabel(f"{name.replace('_', ' ')} [{unit}]")
        ax.set_ylabel("sheets")
        ax.legend(fontsize=8)
    fig.suptitle("Errors at the transfer nip against the spec")
    fig.tight_layout()
    save_figure(fig, path)


def plot_ready_margins(cols: dict[str, np.ndarray], path: Path) -> None:
    """Each sheet's ready margin (time to spare before the next lead edge) and ready time."""
    from sheetsteer.plots import save_figure

    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    sheet = cols["sheet"]
    margin = np.asarray(cols["ready_margin_s"], float) * 1e3
    ready = np.asarray(cols["ready_time_s"], float) * 1e3
    avail = np.asarray(cols["ready_available_s"], float) * 1e3
    ax.plot(sheet, avail, "-", lw=1, color="0.5", label="time until the next lead edge")
    ax.plot(sheet, np.where(np.isfinite(ready), ready, np.nan), ".", ms=2, color="C1",
            label="ready time")
    neg = margin < 0
    ax.plot(sheet[~neg], margin[~neg], ".", ms=2, color="C0", label="ready margin")
    if neg.any():
        shown = np.where(np.isfinite(margin[neg]), margin[neg], np.nan)
        ax.plot(sheet[neg], shown, "x", ms=4, color="C3", label="not ready in time")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("sheet")
    ax.set_ylabel("[ms]")
    ax.set_title("Ready margins: the nips' return after the transfer nip takes each sheet")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


#: the figures a train writes
FIGURE_FILES = ("errors.png", "histograms.png", "ready_margins.png")


def train_figures(cols, pos_tol_mm: float, phi_tol_deg: float, out_dir: Path) -> list[Path]:
    """Write :data:`FIGURE_FILES` into ``out_dir`` (each atomically); their paths."""
    out_dir = Path(out_dir)
    plot_errors(cols, pos_tol_mm, phi_tol_deg, out_dir / FIGURE_FILES[0])
    plot_histograms(cols, pos_tol_mm, phi_tol_deg, out_dir / FIGURE_FILES[1])
    plot_ready_margins(cols, out_dir / FIGURE_FILES[2])
    return [out_dir / f for f in FIGURE_FILES]


def finite_or_none(obj):
    """``obj`` with every non-finite float as None (JSON has no inf or NaN)."""
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


__all__ = ["CONFIDENCE", "FIGURE_FILES", "QUANTILE", "finite_or_none", "spec_ratio",
           "summarize_train", "summary_rows", "train_figures", "yield_lower_bound"]
