"""A plan as the hybrid controller's reference (issue 9, item 2), and how H tracks it.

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
tests check: from rest, through q3, q1 and q2, within 1e-9 mm until the first
reversal and 1e-5 mm over the plan).

How the automaton meets a plan
------------------------------
The paper's automaton was built for a 1.6 s sinusoid.  A time-optimal plan is
short and sharp: the paper case lasts T* = 0.1007 s, the actuators sit at
their limits, each wheel reverses once at the acceleration limit, the two
reversals 3.5 ms apart, and the steering swings at its rate limit.  What
changes (each in :mod:`sheetsteer.nips.automaton`, under ``REF_KIND``):

* **The dwell, not the hysteresis band, sets q2.**  At 3400 rad/s^2 (the
  tracked plan's 0.85 of the limit) a wheel crosses the 0.5 rad/s band in
  0.3 ms and is past 1 rad/s 0.3 ms after its zero, so q2 -> q1 waits for
  the 1 ms dwell: each q2 visit lasts exactly 1 ms and ends with the wheel at
  about 3 rad/s.  (On the sinusoid the wheels spend about 0.09 s in the band.)
  y and phi are not controlled for that millisecond; the plan's feedforward
  keeps them on it, and q1's gains remove what is left (below).
* **q2 cannot hold the steering.**  A plan reverses one wheel at a time, and
  delta = r (sin(phi1) theta1_dot - sin(phi2) theta2_dot) = 0 then forces
  the *other* nip's steering through zero at that instant.  With the steering
  held, delta = 0 pins theta_rev / theta_other = sin(phi_other) / sin(phi_rev),
  about 0.03 at the switch: the reversing wheel can then only follow the other
  one down, and q2 would not end.  So on a plan q2 moves the steering along
  the plan's (its rate, plus ``plan_steer_servo`` on the angle) and solves
  (x, delta) for the wheel accelerations through E2, which is E1's block on
  them (:func:`~sheetsteer.control.singular_speed.singular_speed_steered_kernel`).
* **The moving steering can make E2 singular** mid-reversal (when the plan's
  steering sum passes through zero): a new edge q2 -> q3 fires when the
  conditioning has halved from q1 -> q2's threshold.  It cannot fire on the
  paper's reference, where q2 holds the steering.
* **Reversals closer than a dwell.**  Some plans reverse both wheels within a
  millisecond.  q1, once entered, cannot leave before its dwell, and its
  domain (both wheels above 0.25 rad/s) would be left with no edge enabled.
  On a plan, q3 -> q1 and q2 -> q1 also ask that the plan's wheels one dwell
  ahead turn the way the wheels turn now.
* **The start.**  A plan steers from t = 0 at the rate limit and may start by
  turning the sheet (wheels in opposite directions), which the paper's q3
  (zero steering, Kanayama on the longitudinal reference) cannot follow.  On
  a plan, q3 applies the plan's own inputs with servos onto its wheel speeds
  (``wheel_servo``) and steering (``plan_steer_servo``): exact on the plan.
* **The final stop.**  Both wheels reach zero together at T with the steering
  reaching zero.  After ``t_stop`` (halfway from the last reversal to T) a
  slow wheel is the stop, not a reversal: q1 -> q3 (the steering reset to 0,
  0.07 deg), q3 stops the wheels along the plan, and the hand-over to q4
  waits until T + 5 / wheel_servo (2.5 ms), so that q4's slow approach servo
  does not carry residual wheel speed 20-40 um past the target.
* **A missed end.**  After T nothing in q3 can turn the sheet; from
  ``PLAN_FALLBACK_S`` after the wait above, the hand-over to q4 no longer
  asks for the lateral and skew tolerances, and q4 turns the sheet on the
  spot (:func:`sheetsteer.nips.automaton.alignment_error`).  A lateral error
  left at T stays: q4 moves y only through travel.
* **Gains scale with the plan.**  q1/q2's 10 rad/s pair is fine on a 1.6 s
  sinusoid; on a 0.1 s plan the start and the 1 ms q2 visits leave errors of
  tens of um that would still be there at T, and q3/q4 can correct neither y
  nor phi.  ``plan_gain_scale`` = 20 puts the pair at 200 rad/s (w_n T* = 20).
* **Limits.**  The continuous engines apply none.  The sampled loop does,
  and a plan at the limits leaves the feedback nothing: every correction
  saturates and the sheet falls behind for good: tracking the optimum itself,
  the paper case's 2 kHz noisy loop spends 0.33 s saturated (summed over the
  four actuators) and never converges.  The tracked plan is planned under
  ``plan_limit_fraction`` = 0.85 of every limit (T = 0.1129 s against
  T* = 0.1007 s; optimality is still measured against the full-limit
  optimum): 12-14 ms saturated, converged at 1.16-1.22 T* over 5 seeds.
  (0.9 gives 1.11 T* there with 26-29 ms saturated; 0.85 keeps more margin
  for the rest of the box.)
* **Sampling.**  At 2 kHz a wheel at 3400 rad/s^2 changes by 1.7 rad/s per
  sample, more than the 0.5 rad/s band, so a sample often never sees the
  wheel in the band: q1 then takes the reversal itself (E1 is well
  conditioned at the >= 0.5 rad/s it does see), and the paper case's sampled
  run visits q2 once instead of twice.
"""

from __future__ import annotations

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
    head = np.array([n_knots, dt, ts[-1], plan.process_speed_mm_s, 0.0], dtype=float)
    packed = np.concatenate([head, rows.ravel()])
    packed[tab.T_STOP] = tab.table_stop_time(packed, 0)
    return packed


def plan_start_error(plan: Plan, x0: tuple[float, float, float]) -> float:
    """Largest |start pose - plan start| [mm or rad]: a table is for its own start."""
    p0 = plan.pose_nodes[:, 0]
    return float(max(abs(p0[0] - x0[0]), abs(p0[1] - x0[1]), abs(p0[2] - x0[2])))


__all__ = ["plan_start_error", "reference_table", "resimulate"]
