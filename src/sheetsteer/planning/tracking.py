"""A plan as the hybrid controller's reference: its table for the control kernels.

:func:`reference_table` turns a :class:`~sheetsteer.planning.result.Plan` into
the numbers :mod:`sheetsteer.control.plan_reference` evaluates inside the
flows and laws (the layout is documented there).  The table is an *exactly
feasible* trajectory of the model, not the collocation polynomial: the plan's
held inputs are integrated through the generated plant (scipy DOP853,
rtol = atol = 1e-12) from the plan's start state, interval by interval, and
sampled ``fine_per_interval`` times per interval.  At each knot the
reference's velocities are the model's twist at the integrated state, and its
accelerations C1 + E1 u (eq. 35) under the inputs held on either side, so the
reference, its first and its second derivatives are those of one trajectory
the rigid plant can follow with the plan's own inputs.  A feedback-linearizing
law that starts on it stays on it, with zero feedback (the designed fact the
tests check).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from sheetsteer.control import plan_reference as tab
from sheetsteer.model import _generated as gen
from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.state import S
from sheetsteer.planning.result import Plan


def _outputs(xs: np.ndarray, u: np.ndarray, r: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], r, b)
    vel = np.array(gen.sheet_twist(*args))
    c1 = np.array(gen.drift_q1(*args))
    e1 = np.array(gen.decoupling_q1(*args)).reshape(4, 4)
    return vel, (c1 + e1 @ u)[:3]


def resimulate(plan: Plan, per_interval: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The plan's held inputs integrated from its start state.

    Returns ``(t, states)``: the knots (``per_interval`` per plan interval, and
    T) and the 9-state at each of them.
    """
    m = plan.fine_per_interval if per_interval is None else per_interval
    n = plan.n_intervals
    xs = plan.state_at(0.0)
    if n == 0:
        return np.zeros(1), xs[None, :]
    h = plan.h_s
    ts = [0.0]
    out = [xs.copy()]
    r, b = plan.r_mm, plan.b_mm
    local = np.linspace(0.0, h, m + 1)
    for k in range(n):
        u = plan.inputs[:, k].copy()
        sol = solve_ivp(lambda t, x, u=u: plant_flow_kernel(x, u, r, b), (0.0, h), xs,
                        method="DOP853", rtol=1e-12, atol=1e-12, t_eval=local)
        if not sol.success:  # pragma: no cover - a smooth, bounded ODE over 2 ms
            raise RuntimeError(f"re-simulating the plan failed: {sol.message}")
        for j in range(1, m + 1):
            ts.append(k * h + local[j])
            out.append(sol.y[:, j].copy())
        xs = sol.y[:, -1].copy()
    return np.array(ts), np.array(out)


def reference_table(plan: Plan, per_interval: int | None = None) -> np.ndarray:
    """The packed table of :mod:`sheetsteer.control.plan_reference` for ``plan``."""
    m = plan.fine_per_interval if per_interval is None else per_interval
    ts, states = resimulate(plan, m)
    n_knots = len(ts)
    rows = np.zeros((n_knots, tab.N_COLS))
    r, b = plan.r_mm, plan.b_mm
    n_int = plan.n_intervals
    zero = np.zeros(4)
    for i, xs in enumerate(states):
        k_right = min(i // m, n_int - 1) if n_int else 0
        k_left = (i - 1) // m if i > 0 else 0
        u_right = plan.inputs[:, k_right] if n_int and i < n_knots - 1 else zero
        u_left = plan.inputs[:, k_left] if n_int and i > 0 else zero
        vel, acc_l = _outputs(xs, u_left, r, b)
        _, acc_r = _outputs(xs, u_right, r, b)
        for col, ix, j in ((tab.COL_X, S.X, 0), (tab.COL_Y, S.Y, 1), (tab.COL_PHI, S.PHI, 2)):
            rows[i, col:col + 4] = (xs[ix], vel[j], acc_l[j], acc_r[j])
        rows[i, tab.COL_STEER:tab.COL_STEER + 4] = (xs[S.PHI1], u_right[2], xs[S.PHI2],
                                                    u_right[3])
        rows[i, tab.COL_WHEEL:tab.COL_WHEEL + 4] = (xs[S.THETA1_DOT], u_right[0],
                                                    xs[S.THETA2_DOT], u_right[1])
    dt = plan.h_s / m if n_int else 0.0
    head = np.array([n_knots, dt, ts[-1], plan.process_speed_mm_s,
                     stop_time(ts, states, plan.process_speed_mm_s)], dtype=float)
    return np.concatenate([head, rows.ravel()])


def stop_time(ts: np.ndarray, states: np.ndarray, speed: float) -> float:
    """Halfway between the last wheel reversal and the end (inf on the fly; see the layout)."""
    if speed > 0.0 or len(ts) < 2:
        return math.inf
    t_rev = 0.0
    for ix in (S.THETA1_DOT, S.THETA2_DOT):
        w = states[:-1, ix]
        flips = np.flatnonzero(np.sign(w[1:]) * np.sign(w[:-1]) < 0)
        if flips.size:
            t_rev = max(t_rev, float(ts[flips[-1] + 1]))
    return 0.5 * (t_rev + float(ts[-1]))


def plan_start_error(plan: Plan, x0: tuple[float, float, float]) -> float:
    """Largest |start pose - plan start| [mm or rad]: a table is for its own start."""
    p0 = plan.pose_nodes[:, 0]
    return float(max(abs(p0[0] - x0[0]), abs(p0[1] - x0[1]), abs(p0[2] - x0[2])))


__all__ = ["plan_start_error", "reference_table", "resimulate"]
