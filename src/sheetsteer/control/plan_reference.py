"""A tabulated reference: a planned maneuver as numbers the control kernels can read.

The kernels (:mod:`sheetsteer.nips.automaton`) are plain-float functions on one
packed parameter vector, and they sit below the planner in the layout, so a
plan (:mod:`sheetsteer.planning`) reaches them as a table appended to that
vector.  This module owns the table's layout and its evaluation.

Layout (``p[base:]``)::

    n_knots, dt, t_end, speed, t_stop, then n_knots rows of N_COLS numbers

on a uniform time grid t_k = k dt, k = 0 .. n_knots - 1 (t_end = (n - 1) dt).
A row holds, for each output f in (x, y, phi): f, f', f''(t_k-), f''(t_k+);
then phi1, phi1'(t_k+), phi2, phi2'(t_k+) (steering angles and their rates,
the latter right-continuous); then theta1_dot, theta1_ddot(t_k+),
theta2_dot, theta2_ddot(t_k+) (wheel speeds and accelerations, likewise).

The second derivatives carry both one-sided limits because a plan's inputs
are held over its intervals (zero-order hold), so x'' = C1 + E1 u jumps where
u does.  The plan's nodes lie on the grid, so each cell [t_k, t_k+1] is
smooth; it is interpolated by the quintic Hermite polynomial through
(f, f', f''(t_k+)) and (f, f', f''(t_k+1-)): exact in value, slope and
curvature at the knots, O(dt^6) between them, and its derivatives are the
derivatives of the interpolated value (a consistent reference for a
feedback-linearizing law).  The steering and the wheel speeds are linear in a
cell (their rates are held), so their interpolation is exact.

``t_stop`` is halfway between the plan's last wheel reversal and its end
(inf on the fly, where nothing stops): a wheel slowing down after it is the
sheet coming to rest, not a reversal (see the guards of
:mod:`sheetsteer.nips.automaton`).

Before 0 the first knot is held; after t_end the last one is held at rest
(``speed`` = 0), and on the fly the sheet moves on at ``speed`` along x.
"""

from __future__ import annotations

import math

from sheetsteer.jit import jitable
from sheetsteer.model.state import S

#: header entries before the rows: n_knots, dt, t_end, speed, t_stop
HEADER = 5
#: header index of t_stop: from then on a slow wheel is the final stop, not a reversal
T_STOP = 4
#: numbers per knot
N_COLS = 20
#: column of f in a row, for the outputs x, y, phi (f, f', f''-, f''+ follow)
COL_X, COL_Y, COL_PHI = 0, 4, 8
#: steering columns: phi1, phi1_dot(+), phi2, phi2_dot(+)
COL_STEER = 12
#: wheel columns: theta1_dot, theta1_ddot(+), theta2_dot, theta2_ddot(+)
COL_WHEEL = 16


@jitable
def _hermite5(s, h, f0, d0, a0, f1, d1, a1):
    """Quintic Hermite on [0, h] at s in [0, 1]: value, first and second derivative.

    f, d, a: value, slope and curvature at the two ends (in real time units).
    """
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    h2 = h * h
    # basis values
    H0 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5
    H1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5
    H2 = 0.5 * (s2 - 3.0 * s3 + 3.0 * s4 - s5)
    H3 = 0.5 * (s3 - 2.0 * s4 + s5)
    H4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5
    H5 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5
    # their first derivatives in s
    D0 = -30.0 * s2 + 60.0 * s3 - 30.0 * s4
    D1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4
    D2 = 0.5 * (2.0 * s - 9.0 * s2 + 12.0 * s3 - 5.0 * s4)
    D3 = 0.5 * (3.0 * s2 - 8.0 * s3 + 5.0 * s4)
    D4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4
    D5 = 30.0 * s2 - 60.0 * s3 + 30.0 * s4
    # second derivatives in s
    A0 = -60.0 * s + 180.0 * s2 - 120.0 * s3
    A1 = -36.0 * s + 96.0 * s2 - 60.0 * s3
    A2 = 0.5 * (2.0 - 18.0 * s + 36.0 * s2 - 20.0 * s3)
    A3 = 0.5 * (6.0 * s - 24.0 * s2 + 20.0 * s3)
    A4 = -24.0 * s + 84.0 * s2 - 60.0 * s3
    A5 = -A0
    d0h, d1h, a0h, a1h = d0 * h, d1 * h, a0 * h2, a1 * h2
    val = H0 * f0 + H1 * d0h + H2 * a0h + H5 * f1 + H4 * d1h + H3 * a1h
    der = (D0 * f0 + D1 * d0h + D2 * a0h + D5 * f1 + D4 * d1h + D3 * a1h) / h
    acc = (A0 * f0 + A1 * d0h + A2 * a0h + A5 * f1 + A4 * d1h + A3 * a1h) / h2
    return val, der, acc


@jitable(refcount=False)
def _cell(t, p, base):
    """(row offset of the cell's left knot, local s in [0, 1], dt, extra time past t_end)."""
    n = int(p[base])
    dt = p[base + 1]
    t_end = p[base + 2]
    if t < 0.0 or n < 2:
        return base + HEADER, 0.0, dt, 0.0
    if t >= t_end:
        return base + HEADER + (n - 2) * N_COLS, 1.0, dt, t - t_end
    k = int(t / dt)
    if k > n - 2:
        k = n - 2
    return base + HEADER + k * N_COLS, (t - k * dt) / dt, dt, 0.0


@jitable(refcount=False)
def _output(p, row, s, dt, col):
    """Value, slope, curvature of output ``col`` in the cell starting at ``row``."""
    a = row + col
    b = a + N_COLS
    # left end: f''(t_k+) (column 3); right end: f''(t_k+1-) (column 2)
    return _hermite5(s, dt, p[a], p[a + 1], p[a + 3], p[b], p[b + 1], p[b + 2])


@jitable(refcount=False)
def tabulated_reference_at(t, p, base):
    """(x, x', x'', y, y', y'', phi, phi', phi'') of the tabulated reference at t."""
    n = int(p[base])
    speed = p[base + 3]
    row, s, dt, extra = _cell(t, p, base)
    if n < 2:  # a single knot: the start is the target (nothing to do)
        r0 = base + HEADER
        return (p[r0 + COL_X] + speed * max(t, 0.0), speed, 0.0, p[r0 + COL_Y], 0.0, 0.0,
                p[r0 + COL_PHI], 0.0, 0.0)
    if extra > 0.0 or s >= 1.0:  # past the end: the last knot, moving on at speed
        last = row + N_COLS
        return (p[last + COL_X] + speed * extra, speed, 0.0, p[last + COL_Y], 0.0, 0.0,
                p[last + COL_PHI], 0.0, 0.0)
    if t < 0.0:
        return (p[row + COL_X], p[row + COL_X + 1], 0.0, p[row + COL_Y], p[row + COL_Y + 1],
                0.0, p[row + COL_PHI], p[row + COL_PHI + 1], 0.0)
    x, xd, xdd = _output(p, row, s, dt, COL_X)
    y, yd, ydd = _output(p, row, s, dt, COL_Y)
    f, fd, fdd = _output(p, row, s, dt, COL_PHI)
    return x, xd, xdd, y, yd, ydd, f, fd, fdd


@jitable(refcount=False)
def tabulated_reference_held(t, h, p, base):
    """:func:`tabulated_reference_at` with each second derivative averaged over [t, t + h].

    (x, x', xbar'', y, y', ybar'', phi, phi', phibar'') with
    fbar'' = (f'(t + h) - f'(t)) / h, the integral of f'' over the coming sample
    period ``h`` [s] (exact: f' is continuous, also across a knot where f'' jumps
    and across the plan's end).  A command held over [t, t + h] that gives the
    output this acceleration brings its rate onto the plan's at t + h, where f''(t)
    held (the point sample) misses it by the integral of f'' - f''(t): the zero-order
    hold's exact feedforward for the integrator chain.  ``h`` <= 0 (a continuous
    loop): the values at t.
    """
    r = tabulated_reference_at(t, p, base)
    if not h > 0.0:
        return r
    e = tabulated_reference_at(t + h, p, base)
    return (r[0], r[1], (e[1] - r[1]) / h, r[3], r[4], (e[4] - r[4]) / h,
            r[6], r[7], (e[7] - r[7]) / h)


@jitable(refcount=False)
def tabulated_steering_at(t, p, base):
    """(phi1, phi1_dot, phi2, phi2_dot) of the tabulated plan at t (zero rates outside it)."""
    return _linear_pair(t, p, base, COL_STEER)


@jitable(refcount=False)
def tabulated_wheels_at(t, p, base):
    """(theta1_dot, theta1_ddot, theta2_dot, theta2_ddot) of the plan at t (likewise)."""
    return _linear_pair(t, p, base, COL_WHEEL)


@jitable(refcount=False)
def tabulated_steering_held(t, h, p, base):
    """(phi1, phi1bar_dot, phi2, phi2bar_dot): the steering at t, its rates averaged over
    [t, t + h] (h [s] <= 0: at t; see :func:`tabulated_reference_held`)."""
    return _held_pair(t, h, p, base, COL_STEER)


@jitable(refcount=False)
def tabulated_wheels_held(t, h, p, base):
    """(theta1_dot, theta1bar_ddot, theta2_dot, theta2bar_ddot): likewise for the wheels."""
    return _held_pair(t, h, p, base, COL_WHEEL)


@jitable(refcount=False)
def _held_pair(t, h, p, base, col):
    """:func:`_linear_pair` with the rates averaged over [t, t + h]: the change of each
    value over the period / h (the values are continuous, their rates held in a cell)."""
    v1, r1, v2, r2 = _linear_pair(t, p, base, col)
    if not h > 0.0:
        return v1, r1, v2, r2
    e1, q1, e2, q2 = _linear_pair(t + h, p, base, col)
    return v1, (e1 - v1) / h, v2, (e2 - v2) / h


@jitable(refcount=False)
def tabulated_delta_held(t, h, p, base, r):
    """(delta, deltabar_dot): the plan's compatibility error at t [mm/s] and its rate
    averaged over [t, t + h] [mm/s^2] (h [s] <= 0: its rate at t).

    delta = r (theta1_dot sin phi1 - theta2_dot sin phi2) on the plan's wheel speeds and
    steering (the model's ``constraint_error``; ``r`` the wheel radius [mm]): 0 on a plan
    that keeps the nips compatible, up to the on-board planner's band on its blends.
    """
    w1, a1, w2, a2 = tabulated_wheels_at(t, p, base)
    s1, r1, s2, r2 = tabulated_steering_at(t, p, base)
    d = r * (w1 * math.sin(s1) - w2 * math.sin(s2))
    if not h > 0.0:
        return d, r * (a1 * math.sin(s1) + w1 * math.cos(s1) * r1
                       - a2 * math.sin(s2) - w2 * math.cos(s2) * r2)
    e1, b1, e2, b2 = tabulated_wheels_at(t + h, p, base)
    c1, q1, c2, q2 = tabulated_steering_at(t + h, p, base)
    return d, (r * (e1 * math.sin(c1) - e2 * math.sin(c2)) - d) / h


@jitable(refcount=False)
def plan_servo_law(t, xs, p, base, wheel_servo, steer_servo, h):
    """The plan's own inputs, with servos onto its wheel speeds and steering angles.

    u = (theta_i_ddot_plan + k_w (theta_i_dot_plan - theta_i_dot),
    phi_i_dot_plan + k_s (phi_i_plan - phi_i)): on the plan's trajectory this
    is exactly the plan's input, so a sheet on the plan stays on it; off it,
    the actuator states are pulled onto the plan's (the pose is not fed back).
    It is q3's law on a plan: at the start and the final stop, where q1's E1
    is singular (wheels at rest) and where the plan may be turning and
    steering already, which q3's zero-steering Kanayama law cannot follow.
    ``h`` [s]: the control period, over which the plan's rates are averaged
    (:func:`tabulated_wheels_held`; 0: the rates at t).
    """
    w1, a1, w2, a2 = tabulated_wheels_held(t, h, p, base)
    s1, r1, s2, r2 = tabulated_steering_held(t, h, p, base)
    return (a1 + wheel_servo * (w1 - xs[S.THETA1_DOT]), a2 + wheel_servo * (w2 - xs[S.THETA2_DOT]),
            r1 + steer_servo * (s1 - xs[S.PHI1]), r2 + steer_servo * (s2 - xs[S.PHI2]))


@jitable(refcount=False)
def _linear_pair(t, p, base, col):
    """Two linear-in-a-cell columns (value, held rate) at t: the pair at col, col + 2."""
    n = int(p[base])
    row, s, dt, extra = _cell(t, p, base)
    c = row + col
    if n < 2 or extra > 0.0 or s >= 1.0:
        last = c + (N_COLS if n >= 2 else 0)
        return p[last], 0.0, p[last + 2], 0.0
    if t < 0.0:
        return p[c], 0.0, p[c + 2], 0.0
    tau = s * dt
    return p[c] + tau * p[c + 1], p[c + 1], p[c + 2] + tau * p[c + 3], p[c + 3]


@jitable(refcount=False)
def table_stop_time(p, base):
    """``t_stop`` of the table at ``p[base:]`` from its wheel columns (its rows written).

    Halfway between the last wheel reversal (the first knot after a strict sign
    change of a wheel speed, over the knots before the last) and t_end; inf on
    the fly (``speed`` > 0) or for a single knot.
    """
    n = int(p[base])
    if p[base + 3] > 0.0 or n < 2:
        return math.inf
    dt = p[base + 1]
    t_rev = 0.0
    for col in (COL_WHEEL, COL_WHEEL + 2):
        for k in range(n - 2):
            a = p[base + HEADER + k * N_COLS + col]
            c = p[base + HEADER + (k + 1) * N_COLS + col]
            if (a > 0.0 and c < 0.0) or (a < 0.0 and c > 0.0):
                t_rev = max(t_rev, (k + 1) * dt)
    return 0.5 * (t_rev + p[base + 2])
