"""What the commands print: the run summary table, the hints, each command's report lines.

Tables are rich tables (:mod:`sheetsteer.ui.console` draws them styled on a terminal and
as plain text elsewhere); the report lines are plain strings, one per line.
"""

from __future__ import annotations

from typing import Any


def summary_table(s: dict[str, Any]):
    """The short table printed after a run (a rich table) of ``SimulationResult.summary()``."""
    from rich.text import Text

    from sheetsteer.ui.console import key_value_table

    f = s["final"]
    tc = s["t_converged_s"]
    seq = " ".join(m["mode"] for m in s["modes"])
    if len(seq) > 60:
        seq = seq[:57] + "..."
    converged = Text.assemble(("yes", "green") if s["converged"] else ("NO", "bold red"),
                              f" at t = {tc:.3f} s" if tc is not None else "")
    rows = [
        ("converged", converged),
        *((("optimality", f"{s['optimality']:.2f} x optimal ({s['reference']} reference; "
            + (f"T* = {s['t_optimal_s']:.4f} s)" if s.get("t_optimal_s") is not None
               else f"minimum travel {s['travel_optimal_mm']:.1f} mm)")),)
          if s.get("optimality") is not None else ()),
        ("final x, y", f"{f['x_mm']:+.2e} mm, {f['y_mm']:+.2e} mm"),
        ("final phi", f"{f['phi_deg']:+.2e} deg"),
        ("final wheel speeds", f"{f['theta1_dot_rad_s']:+.1e}, {f['theta2_dot_rad_s']:+.1e} rad/s"),
        ("final steering", f"{f['phi1_deg']:+.1e}, {f['phi2_deg']:+.1e} deg"),
        ("switches", f"{s['switch_count']}   ({seq})"),
        ("max |steering|", f"{s['max_abs_steering_deg']:.2f} deg"),
        ("max |delta|", f"{s['max_abs_delta_mm_s']:.2e} mm/s"),
        *((("correction distance", f"{s['correction_distance_mm']} mm"),
           ("timing error", f"{s['timing_error_mm']:+.2e} mm")) if "timing_error_mm" in s else ()),
        ("steering jump q1->q4", "n/a (no q1->q4 switch)"
         if s["steering_jump_q1_q4_deg"] is None else f"{s['steering_jump_q1_q4_deg']:.4f} deg"),
        *((("estimation rms x, y", f"{1e3 * s['estimation_rms_x_mm']:.2f} um, "
            f"{1e3 * s['estimation_rms_y_mm']:.2f} um "
            f"(max y {1e3 * s['estimation_max_y_mm']:.2f} um)"),
           ("estimation rms phi", f"{s['estimation_rms_phi_deg']:.2e} deg"),
           ("blind", f"{s['blind_s']:.4f} s without any sheet reading"))
          if "estimation_rms_y_mm" in s else ()),
        *((("slip estimate error", f"{s['rms_slip_estimate_error_mm_s']:.3f} mm/s rms, "
            f"{s['max_slip_estimate_error_mm_s']:.3f} mm/s max"),)
          if "max_slip_estimate_error_mm_s" in s else ()),
        ("termination", s["termination"]),
    ]
    return key_value_table(rows)


def format_summary(s: dict[str, Any]) -> str:
    """The short table printed after a run, as plain text."""
    from sheetsteer.ui.console import render_plain

    return render_plain(summary_table(s))


#: the filter's acceleration noise [rad/s^2/sqrt(Hz)] that speed readings want, its default
#: (README, "Sensing": a reading lagging by half its window tells the filter the speed only
#: to sqrt(q_a W/3), 0.8 rad/s at 20)
SPEED_READING_ACCEL_SIGMA = 1.0


def not_converged_hint(sc) -> str:
    """What to try when a run ends outside the final limits (one clause)."""
    enc, q_a = sc.sensing.encoder_speed, sc.observer.obs_accel_sigma_rad_s2
    if sc.sensing.sensing == "edges" and enc != "counts" and q_a > SPEED_READING_ACCEL_SIGMA:
        return (f"with encoder_speed = {enc!r} the filter wants obs_accel_sigma_rad_s2 = "
                f"{SPEED_READING_ACCEL_SIGMA:g}, its default (it is {q_a:g} in this run's "
                "config): see README, Sensing")
    return "a larger error may need a longer --t-end"


def simulate_head(sc) -> str:
    """The line before a run's table: where it starts and where it goes."""
    return (f"sheetsteer simulate: x0 = {sc.x0_mm:g} mm, y0 = {sc.y0_mm:g} mm, "
            f"phi0 = {sc.phi0_deg:g} deg -> target "
            f"({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g})")


def simulate_tail(res, summary: dict, out, figures: bool) -> list[str]:
    """The lines after a run's table: engine and time, the files written."""
    note = (" (includes loading the compiled engine from numba's cache, or compiling it on "
            "the first run after an install: `sheetsteer warmup` compiles it ahead)"
            if summary.get("wall_time_includes_compile") else "")
    return [f"  engine {res.engine}, run time {res.wall_time_s:.3f} s{note}",
            f"  wrote {out}/summary.json, trajectory.csv"
            + ("" if res.samples is None else ", samples.csv")
            + (", fig5-fig8 PNGs" if figures else "")]


def plan_lines(sc, p, out) -> list[str]:
    """What ``sheetsteer plan`` says of a plan it wrote."""
    s = p.summary()
    what = (f"travel {p.travel_mm:.3f} mm at {p.process_speed_mm_s:g} mm/s, "
            if p.process_speed_mm_s > 0 else "")
    return [f"sheetsteer plan: ({sc.x0_mm:g}, {sc.y0_mm:g}, {sc.phi0_deg:g} deg) -> "
            f"({sc.x_target_mm:g}, {sc.y_target_mm:g}, {sc.phi_target_deg:g} deg): "
            f"T = {p.T_s:.4f} s, {what}max |steering| {s['max_abs_steering_deg']:.2f} deg, "
            f"solve {p.solve_time_s:.3f} s ({p.iterations} iterations)",
            f"  wrote {out} ({len(p.t)} rows)"]


def sweep_head(res, seed: int, speed: float | None) -> str:
    """The line before a sweep's table."""
    mode = f", on the fly at {speed:g} mm/s" if speed else ""
    return (f"sheetsteer sweep: {res.n_runs} runs{mode}, seed {seed}, "
            f"{res.workers or 'in-process'} worker(s), table {res.path}")


def sweep_tail(res, plots: tuple | None) -> list[str]:
    """The lines after a sweep's table: its plots, what was resumed, the throughput."""
    lines = []
    if plots:
        lines.append(f"  plots: {', '.join(str(p) for p in plots)}")
    if res.chunks_skipped:
        lines.append(f"  resumed: {res.chunks_skipped} chunk(s) kept, {res.chunks_run} run now")
    if res.chunks_run:
        lines += [f"  compile/cache load {res.compile_s:.2f} s, worker start-up "
                  f"{res.startup_s:.2f} s (both excluded below)",
                  f"{res.runs_per_s:.1f} runs/s"]
    else:
        lines.append("  every run was on disk already: none run now")
    return lines


def robustness_lines(res: dict, n: int, seed: int, out) -> tuple[str, str]:
    """The line before a robustness study's yield table and the one after it."""
    on = " on edge-sensor estimates" if res["base"].get("sensing") == "edges" else ""
    return (f"sheetsteer robustness: {n} runs per level{on}, seed {seed}",
            f"  wrote {out}/yield.json, yield.csv, yield.png and one table per level")
