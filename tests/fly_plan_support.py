"""A small on-the-fly plan library and a start inside it, for the tests of on-board
planning on the fly under edge sensing (tests/test_export_observer_replay.py,
tests/test_sheet_start.py, tests/test_train_onboard.py)."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from sheetsteer import on_the_fly_scenario
from sheetsteer.control import plan_reference as tab
from sheetsteer.model import _generated as gen

#: what the edge-sensing tests run at
EDGES = dict(control_rate_hz=2000.0, sensing="edges", sensor_noise=True)
#: the start: sheared lateral offset 1 mm at 0.7 deg, timing +0.2 mm (inside the box)
PHI0_DEG = 0.7
Y0_MM = 1.0 - 130.0 * math.radians(PHI0_DEG)
TIMING_MM = 0.2


def build_fly_library(folder):
    """2 x 2 x 2 nodes (timing +-0.5 mm, sheared lateral offset 0 .. 2.4 mm, skew 0.5 .. 1
    deg) at 500 mm/s, as tests/test_onboard.py builds it (CasADi, a few seconds)."""
    from sheetsteer.planning import library

    sc = on_the_fly_scenario(500.0)
    box = library.Box((-0.5, 0.5), (0.0, 2.4), (0.5, 1.0), (2, 2, 2),
                      shear_mm_per_rad=-sc.x_target_mm)
    return library.build(sc, box, folder=folder, progress=None)


def fly_onboard(**kw):
    """On the fly at 500 mm/s under edge sensing with noise, planned on board, 0.2 s."""
    return on_the_fly_scenario(500.0, timing_error_mm=TIMING_MM, y0_mm=Y0_MM,
                               phi0_deg=PHI0_DEG, reference="onboard",
                               **{**EDGES, "t_end_s": 0.2, **kw})


def integrate_table(rows, T, x0, y0, phi0, r, b):
    """The sheet's pose after T [s] from (x0, y0, phi0) under a plan table's wheel speeds
    and steering (its rows, :mod:`sheetsteer.control.plan_reference`; linear in a cell, as
    the held inputs make them), by SciPy's RK45: independent of the planner's RK4."""
    t = np.linspace(0.0, T, len(rows))
    cols = [tab.COL_WHEEL, tab.COL_WHEEL + 2, tab.COL_STEER, tab.COL_STEER + 2]

    def f(tt, z):
        w1, w2, s1, s2 = (np.interp(tt, t, rows[:, c]) for c in cols)
        return gen.sheet_twist(z[0], z[1], z[2], w1, w2, s1, s2, r, b)

    sol = solve_ivp(f, (0.0, T), [x0, y0, phi0], rtol=1e-11, atol=1e-11, max_step=T / 600)
    return sol.y[:, -1]
