"""Registration under the causal begin (issue 18 item 1): on the fly, and at the box corners.

Run: python benchmarks/begin_registration.py [--n 200] [--seed 1] [--fly-law precision]
                                            [--reference onboard]
     python benchmarks/begin_registration.py --corners

On the fly (500 mm/s, 2 kHz, noise, edge sensing): a seeded sample of starts (|y0| <= 5 mm,
|phi0| <= 2 deg, timing +-0.5 mm); each sheet waits for the acquisition's hand-over at
process speed and begins there (:mod:`sheetsteer.nips.begin`).  Prints one line per start
and the count within spec with the worst final errors (timing, lateral, skew), the
latest t_converged and the correction distance (the travel until lateral and skew are
within spec for good: median, worst); with ``--reference onboard`` (the on-board
planner, its library loaded or built once: ``SHEETSTEER_PLAN_CACHE``) also each sheet's
plan status and the count of sheets that tracked a plan.  ``--corners``: at rest under
edge sensing, the 8 core-box corners (four of them with a side edge outside its sensor's
view).  Nothing here is a test
assertion; ``tests/test_sheet_start.py`` holds the checks.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate

EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)


def fly(n: int, seed: int, fly_law: str | None, reference: str | None = None) -> None:
    rng = np.random.default_rng(seed)
    extra = {} if fly_law is None else {"fly_law": fly_law}
    if reference is not None:
        extra["reference"] = reference
    rows, planned = [], 0
    for i in range(n):
        y0, phi0, e = rng.uniform(-1, 1, 3) * (5.0, 2.0, 0.5)
        sc = on_the_fly_scenario(500.0, timing_error_mm=float(e), y0_mm=float(y0),
                                 phi0_deg=float(phi0), **EDGES, **extra)
        s = simulate(sc).summary()
        f = s["final"]
        corr = s.get("correction_distance_mm")
        rows.append((s["converged"], s["t_converged_s"], s["timing_error_mm"], f["y_mm"],
                     f["phi_deg"], np.nan if corr is None else corr))
        plan = ""
        if "onboard_status" in s:
            planned += s["onboard_status"] == "planned"
            plan = f" plan={s['onboard_status']} T={s['onboard_T_s']} " \
                   f"view={s.get('onboard_view')}"
        print(f"{i:3d} y0={y0:+.3f} phi0={phi0:+.3f} e={e:+.3f} within={s['converged']} "
              f"t_conv={s['t_converged_s']} timing={1e3 * s['timing_error_mm']:+.2f}um "
              f"y={1e3 * f['y_mm']:+.2f}um phi={f['phi_deg']:+.5f}deg corr={corr}mm{plan}",
              flush=True)
    a = np.array([r[2:] for r in rows], dtype=float)
    corr = a[:, 3]
    t_conv = [r[1] for r in rows if r[1] is not None]
    print(f"within spec: {sum(bool(r[0]) for r in rows)} / {n}; worst |timing| "
          f"{1e3 * np.abs(a[:, 0]).max():.2f} um, |y| {1e3 * np.abs(a[:, 1]).max():.2f} um, "
          f"|phi| {np.abs(a[:, 2]).max():.5f} deg; latest t_converged "
          f"{max(t_conv) if t_conv else float('nan'):.3f} s; correction distance median "
          f"{np.nanmedian(corr):.1f} mm, worst {np.nanmax(corr):.1f} mm, "
          f"{int(np.isnan(corr).sum())} never registered"
          + (f"; planned {planned} / {n}" if reference == "onboard" else ""))


def corners() -> None:
    for x0, y0, p0 in itertools.product((-20.0, 20.0), (-10.0, 10.0), (-5.0, 5.0)):
        sc = paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=p0, **EDGES)
        s = simulate(sc).summary()
        f = s["final"]
        print(f"({x0:+.0f}, {y0:+.0f}, {p0:+.0f} deg) within={s['converged']} "
              f"t_conv={s['t_converged_s']} final x={1e3 * f['x_mm']:+.2f}um "
              f"y={1e3 * f['y_mm']:+.2f}um phi={f['phi_deg']:+.5f}deg", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="on-the-fly starts")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fly-law", choices=("paper", "precision"), default=None,
                    help="the on-the-fly law (default: the scenario's, paper)")
    ap.add_argument("--reference", choices=("paper", "onboard"), default=None,
                    help="the reference (default: the scenario's, paper)")
    ap.add_argument("--corners", action="store_true", help="the at-rest box corners instead")
    a = ap.parse_args()
    if a.corners:
        corners()
    else:
        fly(a.n, a.seed, a.fly_law, a.reference)


if __name__ == "__main__":
    main()
