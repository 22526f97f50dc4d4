"""The targets of issue 11 (sensing as on a real paper path), measured in one run.

Run:  python benchmarks/bench_sensing.py [--quick] [--json FILE]
          [--encoder-speed counts|window|edge_timing] [--accel-sigma A] [--raw-speed]
          [--fly-only] [--set KEY=VALUE ...] [--observer ekf|luenberger]
      python benchmarks/bench_sensing.py --speed [--baseline REF] [--rounds N]

All runs: ``sensing = "edges"`` (two side-edge line sensors, one lead-edge sensor, the
wheel and steering encoders, the extended Kalman filter of sheetsteer.estimation.observer),
2 kHz, the default noise, on the compiled sampled loop.  Figures, not assertions:

(1) estimation error on the paper scenario and the core box (8 corners of |x0| <= 20 mm,
    |y0| <= 10 mm, |phi0| <= 5 deg, and 4 seeded inner points): RMS and max of y,
    RMS of phi (targets <= 5 um, <= 20 um, <= 0.005 deg); also from the first sample
    whose sigmas are within the acquisition's hand-over bounds (the pose fixed);
(2) every box case ends within 0.05 mm and 0.05 deg of the target within 15 s, on the
    rigid and the compliant plant (q3 stable: no nan-state, no zeno);
(3) a 50 ms blackout of every sheet sensor in mid-q1 (t = 0.3 s) on the paper scenario,
    rigid and compliant: survived, and the run still converges;
(4) on the fly at 500 mm/s with 5 mm / 2 deg of error (8 corners with +-0.5 mm of timing
    error): registration to 0.05 mm / 0.05 deg within 300 mm of travel.

``--encoder-speed window`` (or ``edge_timing``) makes the wheel encoders hand the filter a
speed instead of their counts (sheetsteer.sensing.encoders), ``--accel-sigma`` sets the
filter's ``obs_accel_sigma_rad_s2``, and ``--raw-speed`` feeds the speed reading straight
to the controller (``obs_raw_speed``).  The rows then also give the peak wheel speed in
q3 (the 2000/s servo's overshoot) and the RMS error of the wheel speed the controller read.
``--observer luenberger`` runs the extended Luenberger observer
(sheetsteer.estimation.luenberger) in place of the filter (``--figures``: its estimation
figure is sensing_estimation_luenberger.png).
``--speed [--baseline REF]`` times instead the compiled loop under ``sensing = "edges"``
(the paper scenario 15 s on either plant, one compliant on-the-fly run), best of 3 wall
and CPU, each tree in its own process, alternately (``--rounds``), beside the git revision
REF in a temporary worktree, as ratios.  ``--set`` overrides any scenario parameter in
every run (e.g. ``drag_n=0.3 obs_drag_ratio=0.6667``: the plant's drag off the filter's
model; ``lead_fov_mm=120``: a longer lead view), and ``--fly-only`` runs section (4) alone.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import time

import numpy as np

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
SPEC = dict(final_pos_tol_mm=0.05, final_phi_tol_deg=0.05, final_steer_tol_deg=0.05)


def box_points(quick: bool):
    corners = list(itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)))
    if quick:
        return corners[:2]
    rng = np.random.default_rng(44)
    inner = [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, 4),
                                                rng.uniform(-10, 10, 4),
                                                rng.uniform(-5, 5, 4)])]
    return corners + inner


def final_ok(res) -> tuple[bool, float, float]:
    """Within 0.05 mm / 0.05 deg at the end (on the fly: y, phi and the timing error)."""
    s = res.summary()
    f = s["final"]
    sc = res.scenario
    ex = (abs(s["timing_error_mm"]) if "timing_error_mm" in s else abs(f["x_mm"] - sc.x_target_mm))
    ey = max(ex, abs(f["y_mm"] - sc.y_target_mm))
    ep = abs(f["phi_deg"] - sc.phi_target_deg)
    return res.success and ey <= 0.05 and ep <= 0.05, ey, ep


def speed_figures(res) -> tuple[float, float]:
    """Peak |wheel speed| in q3 [rad/s], and the RMS error of the wheel speeds the
    controller read (the samples' measured values) against the truth [rad/s]."""
    from sheetsteer.model.state import MEASURED, S

    q3 = np.array([str(getattr(m, "value", m)) == "q3" for m in res.mode])
    peak = float(np.abs(res.x[q3][:, [S.THETA1_DOT, S.THETA2_DOT]]).max()) if q3.any() else 0.0
    smp = res.samples
    if smp is None or len(smp) == 0:
        return peak, float("nan")
    x = res.x[np.searchsorted(res.t, smp[:, 0], side="right") - 1]
    cols = [2 + list(MEASURED).index(S.THETA1_DOT), 2 + list(MEASURED).index(S.THETA2_DOT)]
    err = smp[:, cols] - x[:, [S.THETA1_DOT, S.THETA2_DOT]]
    return peak, float(np.sqrt(np.mean(err ** 2)))
def after_fix(res):
    """From the first sample whose recorded sigmas are within the acquisition's hand-over
    bounds (the pose fixed by the readings): its time [s], RMS and max y error [um]."""
    op = res.scenario.observer
    r = res.estimates
    sig = r["sigma"]
    fixed = ((sig[:, 0] <= op.obs_acquire_handover_mm) & (sig[:, 1] <= op.obs_acquire_handover_mm)
             & (sig[:, 2] <= math.radians(op.obs_acquire_handover_deg)))
    if not fixed.any():
        return None, None, None
    k = int(np.argmax(fixed))
    ey = r["estimate"][k:, 1] - r["truth"][k:, 1]
    return float(r["t"][k]), 1e3 * float(np.sqrt(np.mean(ey ** 2))), 1e3 * float(np.abs(ey).max())


def row(name, res):
    s = res.summary()
    ok, ey, ep = final_ok(res)
    peak, speed_err = speed_figures(res)
    t_fix, rms_fix, max_fix = after_fix(res)
    return {"case": name, "plant": s["plant"], "termination": s["termination"],
            "ends_within_0.05": bool(ok), "final_pos_err_mm": ey, "final_phi_err_deg": ep,
            "t_converged_s": s["t_converged_s"],
            "est_rms_x_um": 1e3 * s["estimation_rms_x_mm"],
            "est_rms_y_um": 1e3 * s["estimation_rms_y_mm"],
            "est_max_y_um": 1e3 * s["estimation_max_y_mm"],
            "est_rms_phi_deg": s["estimation_rms_phi_deg"],
            "blind_s": s["blind_s"], "rejected": s["edge_readings_rejected"],
            "correction_distance_mm": s.get("correction_distance_mm"),
            "final_x_est_err_um": 1e3 * float(res.estimates["estimate"][-1, 0]
                                              - res.estimates["truth"][-1, 0]),
            "t_fixed_s": t_fix, "rms_y_after_fix_um": rms_fix, "max_y_after_fix_um": max_fix,
            "q3_peak_speed_rad_s": peak, "read_speed_rms_err_rad_s": speed_err,
            "max_slip_est_err_mm_s": s.get("max_slip_estimate_error_mm_s"),
            "rms_slip_est_err_mm_s": s.get("rms_slip_estimate_error_mm_s"),
            "wall_s": res.wall_time_s}


def figures(folder: str) -> int:
    """docs/images/sensing_layout.png and sensing_estimation.png."""
    from pathlib import Path

    from sheetsteer.plots import plot_estimation, plot_sensor_layout, save_figure

    out = Path(folder)
    sc = paper_scenario(**EDGES)
    ekf = EDGES.get("observer", "ekf") == "ekf"
    if ekf:  # the layout does not depend on the observer
        save_figure(plot_sensor_layout(sc), out / "sensing_layout.png")
    res = simulate(paper_scenario(t_end_s=1.0, sheet_sensor_blackout_at_s=0.3,
                                  sheet_sensor_blackout_for_s=0.05, **EDGES))
    name = "sensing_estimation.png" if ekf else f"sensing_estimation_{EDGES['observer']}.png"
    save_figure(plot_estimation(res), out / name)
    print(f"wrote {out / 'sensing_layout.png' if ekf else ''} {out / name}")
    return 0


SPEED_CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from timing import best_of, cpu_best_of
from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
E = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
cases = {"paper, compliant, 15 s": paper_scenario(t_end_s=15.0, plant="compliant", **E),
         "on the fly, compliant": on_the_fly_scenario(500.0, timing_error_mm=0.5,
                                                      plant="compliant", **E),
         "paper, rigid, 15 s": paper_scenario(t_end_s=15.0, **E)}
for sc in cases.values():
    simulate(sc)  # compile or load the cache
print(json.dumps({k: [best_of(lambda: simulate(sc), 3), cpu_best_of(lambda: simulate(sc), 3)]
                  for k, sc in cases.items()}))
"""


def speed(baseline: str | None, rounds: int) -> int:
    """The ``--speed`` figures (module doc): this tree and the baseline, side by side."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from timing import load, machine

    here = Path(__file__).resolve().parent
    print(f"{machine()}; {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"this": here.parent / "src"}
        if baseline:
            wt = Path(tmp) / "baseline"
            subprocess.run(["git", "-C", str(here.parent), "worktree", "add", "--detach",
                            str(wt), baseline], check=True, capture_output=True)
            trees["base"] = wt / "src"
        try:
            got = {k: [] for k in trees}
            for _ in range(rounds):  # alternate, so both trees see the same load
                for k, src in trees.items():
                    out = subprocess.run([sys.executable, "-c", SPEED_CHILD, str(here)],
                                         env={**os.environ, "PYTHONPATH": str(src)},
                                         check=True, capture_output=True, text=True)
                    got[k].append(json.loads(out.stdout.splitlines()[-1]))
        finally:
            if baseline:
                subprocess.run(["git", "-C", str(here.parent), "worktree", "remove", "--force",
                                str(wt)], capture_output=True)
    best = {k: {c: [min(r[c][i] for r in v) for i in (0, 1)] for c in v[0]}
            for k, v in got.items()}
    for c in best["this"]:
        line = f"{c}: this {1e3 * best['this'][c][0]:.0f} ms wall, " \
               f"{1e3 * best['this'][c][1]:.0f} ms cpu"
        if "base" in best:
            b = best["base"][c]
            line += (f"; {baseline} {1e3 * b[0]:.0f} ms wall, {1e3 * b[1]:.0f} ms cpu; "
                     f"this/base {best['this'][c][0] / b[0]:.2f}x wall, "
                     f"{best['this'][c][1] / b[1]:.2f}x cpu")
        print(line)
    print(load())
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two box corners only")
    ap.add_argument("--json", help="write the rows as JSON here")
    ap.add_argument("--figures", metavar="DIR", help="only draw the sensor layout and the "
                    "paper scenario's estimation figure into DIR, and exit")
    ap.add_argument("--encoder-speed", default="counts",
                    choices=("counts", "window", "edge_timing"),
                    help="what the wheel encoders hand the filter (default counts)")
    ap.add_argument("--accel-sigma", type=float, default=None,
                    help="the filter's obs_accel_sigma_rad_s2 (default: the parameter's)")
    ap.add_argument("--raw-speed", action="store_true",
                    help="the controller reads the speed reading itself (obs_raw_speed)")
    ap.add_argument("--observer", default="ekf", choices=("ekf", "luenberger"),
                    help="the observer's kind (default ekf, the extended Kalman filter)")
    ap.add_argument("--fly-only", action="store_true", help="section (4) only")
    ap.add_argument("--speed", action="store_true", help="time the compiled loop under "
                    "edges instead (module doc)")
    ap.add_argument("--baseline", metavar="REF", help="with --speed: the git revision to "
                    "time beside this tree")
    ap.add_argument("--rounds", type=int, default=3, help="with --speed: alternations "
                    "(default 3)")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                    help="scenario parameters for every run (numbers)")
    args = ap.parse_args()
    EDGES["observer"] = args.observer
    if args.figures:
        return figures(args.figures)
    if args.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.speed:
        return speed(args.baseline, args.rounds)
    for item in args.set:
        key, sep, value = item.partition("=")
        try:
            EDGES[key] = float(value) if sep else ap.error(f"--set {item!r}: KEY=VALUE")
        except ValueError:
            ap.error(f"--set {item!r}: the value must be a number")
    if args.set:
        from sheetsteer.scenario import ConfigError

        try:  # refuse an unknown key or a bad value before any run
            paper_scenario(**EDGES)
        except (ConfigError, ValueError) as exc:
            ap.error(f"--set: {exc}")
    EDGES["encoder_speed"] = args.encoder_speed
    if args.accel_sigma is not None:
        EDGES["obs_accel_sigma_rad_s2"] = args.accel_sigma
    if args.raw_speed:
        EDGES["obs_raw_speed"] = True
    print(f"observer = {args.observer}, encoder_speed = {args.encoder_speed}, "
          f"obs_accel_sigma_rad_s2 = {EDGES.get('obs_accel_sigma_rad_s2', 'default')}, "
          f"obs_raw_speed = {args.raw_speed}")
    rows = []
    t0 = time.perf_counter()
    simulate(paper_scenario(t_end_s=0.01, **EDGES))  # compile or load the cache
    print(f"warm-up (compile or cache load): {time.perf_counter() - t0:.1f} s")
    for plant in ("rigid", "compliant"):
        if not args.fly_only:
            rows.append(row("paper", simulate(paper_scenario(t_end_s=15.0, plant=plant,
                                                             **SPEC, **EDGES))))
            for x0, y0, p0 in box_points(args.quick):
                rows.append(row(f"box ({x0:+.1f}, {y0:+.1f}, {p0:+.2f})", simulate(
                    paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=15.0,
                                   plant=plant, **SPEC, **EDGES))))
            rows.append(row("blackout 50 ms at 0.3 s", simulate(paper_scenario(
                t_end_s=15.0, plant=plant, sheet_sensor_blackout_at_s=0.3,
                sheet_sensor_blackout_for_s=0.05, **SPEC, **EDGES))))
        fly = [(5.0, 2.0, 0.5)] if args.quick else list(itertools.product(
            (-5.0, 5.0), (-2.0, 2.0), (-0.5, 0.5)))
        for y0, p0, te in fly:
            rows.append(row(f"fly 500 ({y0:+g}, {p0:+g}, {te:+g})", simulate(
                on_the_fly_scenario(500.0, timing_error_mm=te, y0_mm=y0, phi0_deg=p0,
                                    plant=plant, **SPEC, **EDGES))))
    hdr = ("case", "plant", "ok", "pos err um", "phi err mdeg", "rms y um", "max y um",
           "rms phi mdeg", "rms x um", "blind s", "corr mm", "fixed at s",
           "rms/max y after um", "q3 peak rad/s", "read speed err rad/s",
           "slip est err rms/max mm/s")
    print(" | ".join(hdr))
    for r in rows:
        cd = r["correction_distance_mm"]
        print(" | ".join([r["case"], r["plant"], "yes" if r["ends_within_0.05"] else
                          f"NO ({r['termination']})",
                          f"{1e3 * r['final_pos_err_mm']:.2f}",
                          f"{1e3 * r['final_phi_err_deg']:.2f}", f"{r['est_rms_y_um']:.2f}",
                          f"{r['est_max_y_um']:.2f}", f"{1e3 * r['est_rms_phi_deg']:.3f}",
                          f"{r['est_rms_x_um']:.2f}", f"{r['blind_s']:.3f}",
                          "-" if cd is None else f"{cd:.1f}",
                          "-" if r["t_fixed_s"] is None else f"{r['t_fixed_s']:.4f}",
                          "-" if r["t_fixed_s"] is None else
                          f"{r['rms_y_after_fix_um']:.2f}/{r['max_y_after_fix_um']:.2f}",
                          f"{r['q3_peak_speed_rad_s']:.3f}",
                          f"{r['read_speed_rms_err_rad_s']:.4f}",
                          "-" if r["max_slip_est_err_mm_s"] is None else
                          f"{r['rms_slip_est_err_mm_s']:.3f}/{r['max_slip_est_err_mm_s']:.3f}"]))
    est = [r for r in rows if r["case"] == "paper" or r["case"].startswith("box")]
    print("\ntargets (defaults, 2 kHz, with noise):")
    for plant in ("rigid", "compliant"):
        e = [r for r in est if r["plant"] == plant]
        if e:  # sections (1)-(3) ran
            worst = (max(r["est_rms_y_um"] for r in e), max(r["est_max_y_um"] for r in e),
                     max(r["est_rms_phi_deg"] for r in e))
            print(f"  [{plant}] (1) estimation, paper + box: rms y <= {worst[0]:.2f} um "
                  f"(target 5), max y <= {worst[1]:.2f} um (target 20), rms phi <= "
                  f"{worst[2]:.4f} deg (target 0.005)")
            fx = [r for r in e if r["t_fixed_s"] is not None]
            print(f"  [{plant}]     from the pose fixed (acquisition's hand-over bounds, at "
                  f"<= {max(r['t_fixed_s'] for r in fx):.4f} s; {len(fx)}/{len(e)} fixed): "
                  f"rms y <= {max(r['rms_y_after_fix_um'] for r in fx):.2f} um, "
                  f"max y <= {max(r['max_y_after_fix_um'] for r in fx):.2f} um")
            b = [r for r in rows if r["plant"] == plant and r["case"].startswith("box")]
            print(f"  [{plant}] (2) box cases within 0.05 mm / 0.05 deg at 15 s: "
                  f"{sum(r['ends_within_0.05'] for r in b)}/{len(b)}; q3 peak wheel speed "
                  f"<= {max(r['q3_peak_speed_rad_s'] for r in b):.3f} rad/s; the speed the "
                  f"controller read: <= {max(r['read_speed_rms_err_rad_s'] for r in b):.4f} "
                  "rad/s RMS off the truth")
            if plant == "compliant":
                sl = [r for r in rows if r["plant"] == plant and r["max_slip_est_err_mm_s"]
                      is not None and (r["case"] == "paper" or r["case"].startswith("box"))
                      and r["termination"] == "end-of-time"]
                if sl:
                    print(f"  [{plant}] slip estimate error, paper + box runs that ran to the end: "
                          f"RMS <= {max(r['rms_slip_est_err_mm_s'] for r in sl):.3f} mm/s, max <= "
                          f"{max(r['max_slip_est_err_mm_s'] for r in sl):.3f} mm/s")
            bo = [r for r in rows if r["plant"] == plant and r["case"].startswith("blackout")]
            print(f"  [{plant}] (3) 50 ms blackout mid-q1: "
                  + ", ".join(f"{r['termination']}, within 0.05: {r['ends_within_0.05']}, "
                              f"blind {r['blind_s']:.3f} s" for r in bo))
        fl = [r for r in rows if r["plant"] == plant and r["case"].startswith("fly")]
        cds = [r["correction_distance_mm"] for r in fl]
        worst = "never" if any(c is None for c in cds) else f"{max(cds):.1f} mm"
        print(f"  [{plant}] (4) on the fly 500 mm/s: registered in {worst} of travel "
              f"(target 300), {sum(c is not None and c <= 300 for c in cds)}/{len(cds)}; "
              f"ends within 0.05 (y, phi, timing error): "
              f"{sum(r['ends_within_0.05'] for r in fl)}/{len(fl)}, x estimate at the end "
              f"{min(r['final_x_est_err_um'] for r in fl):+.1f}.."
              f"{max(r['final_x_est_err_um'] for r in fl):+.1f} um, worst timing or y "
              f"error {1e3 * max(r['final_pos_err_mm'] for r in fl):.1f} um")
    print(f"\nload average {os.getloadavg()[0]:.1f}; total {time.perf_counter() - t0:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=lambda v: None if v is None or (
                isinstance(v, float) and math.isnan(v)) else v)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
