"""Robustness study: yield against noise, slip stiffness, limits and control rate.

For each factor and each of its levels, a sweep of the same seeded box of
initial errors runs on the realistic loop (sampled data, sensor noise,
compliant nips by default), with that one factor changed from the base.  The
yield is the fraction of runs that end within spec (0.05 mm, 0.05 deg at rest
by default: the realistic-plant limits).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sheetsteer.files import write_text_atomic
from sheetsteer.scenario import ConfigError, flat_keys, paper_scenario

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


def parse_factor(text: str) -> tuple[str, list[float]]:
    """'NAME=V1,V2,...' -> (name, [v1, v2, ...]), with errors naming the factor."""
    if "=" not in text:
        raise ConfigError(f"--factor must be NAME=V1,V2,..., got {text!r}")
    name, vals = text.split("=", 1)
    name = name.strip()
    if name not in flat_keys():
        raise ConfigError(f"unknown parameter {name!r} in --factor")
    try:
        levels = [float(v) for v in vals.split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--factor {name}: levels must be numbers, got {vals!r}") from None
    if not levels:
        raise ConfigError(f"--factor {name}: give at least one level")
    return name, levels


def robustness_study(factors: dict[str, list[float]] | None = None, *, n: int = 10,
                     seed: int = 0, base: dict[str, Any] | None = None,
                     out_dir: str | Path = "robustness", workers: int | None = None,
                     progress=None) -> dict:
    """Run the study; writes ``yield.json``, ``yield.csv``, ``yield.png`` and per-level tables."""
    from sheetsteer.studies.sweep import sweep

    factors = dict(DEFAULT_FACTORS if factors is None else factors)
    base = {**REALISTIC_BASE, **(base or {})}
    for name, levels in factors.items():  # validate every level before any run
        for v in levels:
            paper_scenario(**{**base, name: v})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, levels in factors.items():
        for v in levels:
            res = sweep(n, seed=seed, base={**base, name: v},
                        out=out / f"{name}={v:g}.parquet", workers=workers, progress=progress)
            s = res.summary
            rows.append({"factor": name, "level": v, "n_runs": s["n_runs"],
                         "converged": s["converged"], "yield": s["yield"],
                         "t_converged_p95_s": s["t_converged_s"]["p95"],
                         "max_abs_steering_deg": s["max_abs_steering_deg"]["max"]})
    result = {"base": base, "n_per_level": n, "seed": seed, "rows": rows}
    write_text_atomic(out / "yield.json", json.dumps(result, indent=1))
    lines = ["factor,level,n_runs,converged,yield,t_converged_p95_s,max_abs_steering_deg"]
    lines += [f"{r['factor']},{r['level']:g},{r['n_runs']},{r['converged']},{r['yield']:.4f},"
              f"{r['t_converged_p95_s']:.3f},{r['max_abs_steering_deg']:.2f}" for r in rows]
    write_text_atomic(out / "yield.csv", "\n".join(lines) + "\n")
    plot_yield(rows, out / "yield.png")
    return result


def yield_table(rows: list[dict]):
    """The yield table as a rich table."""
    from sheetsteer.studies.console import columns_table

    return columns_table(
        [("factor", "left"), ("level", "right"), ("yield", "right"), ("t95 [s]", "right"),
         ("steer [deg]", "right")],
        [[r["factor"], f"{r['level']:g}", f"{100 * r['yield']:.1f}%",
          f"{r['t_converged_p95_s']:.3f}", f"{r['max_abs_steering_deg']:.2f}"] for r in rows])


def format_table(rows: list[dict]) -> str:
    """The yield table as plain text."""
    from sheetsteer.studies.console import render_plain

    return render_plain(yield_table(rows))


def plot_yield(rows: list[dict], path: Path) -> None:
    """Yield against each factor's level, one panel per factor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["factor"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.4), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        sel = [r for r in rows if r["factor"] == name]
        ax.plot([r["level"] for r in sel], [100 * r["yield"] for r in sel], "o-")
        ax.set_xlabel(name)
        ax.set_ylabel("yield [%]")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    fig.suptitle("Robustness: fraction of maneuvers within spec")
    fig.tight_layout()
    from sheetsteer.plots import save_figure

    save_figure(fig, Path(path))
