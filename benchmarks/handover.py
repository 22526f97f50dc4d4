"""The q4 hand-over: overshoot after q4 entry, wheel-speed change around the switch, final y.

Run: python benchmarks/handover.py [--engine fast|reference] [--box] [--n 50] [--seed 2026]
Without --box: the paper scenario (and its sampled 2 kHz noisy variant).  With --box: the
core box of tests/test_simulate.py (corners, x0 = 0 cases, n random), summarized.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from sheetsteer import paper_scenario, simulate
from sheetsteer.model.state import S


def handover_metrics(res) -> dict:
    """Figures of the hand-over to q4 of one run (NaN when q4 is never entered)."""
    sc = res.scenario
    xt, yt = sc.x_target_mm, sc.y_target_mm
    q4 = np.flatnonzero(res.mode == "q4")
    s = res.summary()
    out = dict.fromkeys(("t_q4", "excursion", "ex_entry", "xdot_entry", "overshoot",
                         "max_ex_after", "dwheel_10ms", "final_y"), np.nan)
    out["t_conv"] = s["t_converged_s"]
    out["jump"] = s["steering_jump_q1_q4_deg"]
    if q4.size == 0:
        return out
    k4 = q4[0]
    t4 = res.t[k4]
    out["t_q4"] = float(t4)
    ex = res.x[:, S.X] - xt
    xd = res.derived["x_dot"] if "x_dot" in res.derived else np.gradient(res.x[:, S.X], res.t)
    after = res.t >= t4
    e0 = ex[k4]
    # overshoot: the largest excursion beyond the target, on the far side from the entry
    side = np.sign(e0) if e0 != 0 else 1.0
    out["overshoot"] = float(max(0.0, np.max(-side * ex[after])))
    out["max_ex_after"] = float(np.max(np.abs(ex[after])))
    out["excursion"] = float(out["max_ex_after"] - abs(ex[k4]))  # growth of |x - x_T| in q4
    out["ex_entry"] = float(e0)
    out["xdot_entry"] = float(xd[k4])
    # largest change of a wheel speed between two samples at most 10 ms apart, near t4
    win = np.flatnonzero((res.t >= t4 - 0.02) & (res.t <= t4 + 0.02))
    best = 0.0
    th = res.x[:, [S.THETA1_DOT, S.THETA2_DOT]]
    for a in win:
        sel = win[(res.t[win] >= res.t[a]) & (res.t[win] <= res.t[a] + 0.010 + 1e-12)]
        best = max(best, float(np.max(np.abs(th[sel] - th[a]))))
    out["dwheel_10ms"] = best
    out["final_y"] = float(res.x[-1, S.Y] - yt)
    return out


def fmt(m: dict) -> str:
    return (f"t_q4={m['t_q4']:.3f} s  e_x(entry)={m['ex_entry']:+.3f} mm  "
            f"x_dot(entry)={m['xdot_entry']:+.2f} mm/s  "
            f"overshoot past x_T={m['overshoot']:.4f} mm  excursion={m['excursion']:.4f} mm  "
            f"dwheel(10ms)={m['dwheel_10ms']:.3f} rad/s  final|y|={abs(m['final_y']):.2e} mm  "
            f"t_conv={m['t_conv']}  jump={m['jump']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--engine", choices=("fast", "reference"), default="fast")
    ap.add_argument("--box", action="store_true")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    if not args.box:
        res = simulate(paper_scenario(), engine=args.engine)
        print("paper  ", fmt(handover_metrics(res)))
        res = simulate(paper_scenario(control_rate_hz=2000, sensor_noise=True))
        print("sampled", fmt(handover_metrics(res)))
        return
    rng = np.random.default_rng(args.seed)
    cases = list(itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)))
    cases += [(0.0, 10.0, 5.0), (0.0, -10.0, -5.0), (0.0, 5.0, -3.0), (0.0, 0.0, 0.0)]
    cases += [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, args.n),
                                                 rng.uniform(-10, 10, args.n),
                                                 rng.uniform(-5, 5, args.n)])]
    rows = []
    for x0, y0, p0 in cases:
        res = simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, t_end_s=15.0),
                       engine=args.engine)
        m = handover_metrics(res)
        m["converged"] = res.summary()["converged"]
        rows.append(m)
        print(f"x0={x0:+7.2f} y0={y0:+7.2f} phi0={p0:+6.2f} conv={m['converged']!s:5} ", fmt(m),
              flush=True)
    def col(k):
        return np.array([np.nan if r[k] is None else r[k] for r in rows], dtype=float)
    tc = col("t_conv")
    print(f"\n{len(rows)} maneuvers ({args.engine}): converged {sum(r['converged'] for r in rows)}"
          f"/{len(rows)}; max overshoot past x_T {np.nanmax(col('overshoot')):.4f} mm; "
          f"max excursion {np.nanmax(col('excursion')):.4f} mm; "
          f"max |x_dot| at entry {np.nanmax(np.abs(col('xdot_entry'))):.2f} mm/s; "
          f"max dwheel(10ms) {np.nanmax(col('dwheel_10ms')):.3f} rad/s; "
          f"max final |y| {np.nanmax(np.abs(col('final_y'))):.2e} mm; "
          f"t_conv max {np.nanmax(tc):.3f} s median {np.nanmedian(tc):.3f} s; "
          f"max jump {np.nanmax(col('jump')):.4f} deg")


if __name__ == "__main__":
    main()
