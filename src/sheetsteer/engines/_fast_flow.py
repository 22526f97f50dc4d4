"""The continuous loop's building blocks: the flows, guards, resets and dense output.

Compiled into :func:`sheetsteer.engines._fast_kernel.run` (``@jitable``: numba compiles
them from this source wherever a compiled caller needs them, and their code lands in
the loop's own cache).
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.numeric import plant_rates_into
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import (
    FLOWS,
    domain_q1,
    flow_q1,
    flow_q2,
    flow_q3,
    flow_q4,
    guard_wheels_slow,
    lateral_wait,
    reset_zero_steering,
)
from sheetsteer.nips.compiled import guard_of_index, law_of_index

if FLOWS != (flow_q1, flow_q2, flow_q3, flow_q4):
    raise ImportError("nips.automaton.FLOWS changed: update _fast_flow.rhs_into")


@jitable(refcount=False)
def rhs_into(mode, t, x, p, out):
    """out = FLOWS[mode](t, x, p) (law, then the rigid plant), allocating nothing.

    A law that raises (a singular decoupling matrix) gives NaN: the step that
    evaluated it ends the run with ``Status.FLOW_ERROR``.
    """
    # flow_qk is plant_flow_kernel(x, law_qk(t, x, p), r, b); this is the same, into out
    try:
        u = law_of_index(mode, t, x, p)
    except Exception:
        for i in range(out.shape[0]):
            out[i] = np.nan
        return
    tw = gen.sheet_twist(x[S.X], x[S.Y], x[S.PHI], x[S.THETA1_DOT], x[S.THETA2_DOT],
                         x[S.PHI1], x[S.PHI2], p[0], p[1])
    plant_rates_into(x, u, tw, out)


@jitable(refcount=False)
def all_finite(v):
    """Whether every entry of v is finite (np.all(np.isfinite(v)) without a temporary)."""
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@jitable(refcount=False)
def guard(gid, t, x, p, gtol):
    """GUARDS[gid](t, x, p) where it may be > -gtol; elsewhere a value in [guard, -gtol).

    Where a cheap upper bound of the guard is below -gtol the guard is too, and
    the engine only compares guards with 0 and +-gtol: so the bound stands in
    (guard_aligned <= 1 - lateral_wait, the slow-wheel guards <= guard_wheels_slow).
    """
    if gid == 0:
        ub = 1.0 - lateral_wait(t, p)
        if ub < -gtol:
            return ub
    elif gid == 2 or gid == 3:
        ub = guard_wheels_slow(t, x, p)
        if ub < -gtol:
            return ub
    return guard_of_index(gid, t, x, p)

@jitable(refcount=False)
def guard_eff(k, t, x, p, e_gid, e_dwell, t_entry, gtol):
    """Edge k's guard (:func:`guard`), held below zero until its minimum dwell has passed."""
    g = guard(e_gid[k], t, x, p, gtol)
    if e_dwell[k] > 0.0:
        g = min(g, t - (t_entry + e_dwell[k]))
    return g

@jitable
def reset(rid, t, x, p):
    """RESETS[rid](t, x, p) as a new array (0: the identity)."""
    if rid == 0:
        return x.copy()
    return reset_zero_steering(t, x, p)

@jitable(refcount=False)
def domain(mode, t, x, p):
    """The mode's domain function (>= 0 inside); only q1 has one."""
    if mode == 0:
        return domain_q1(t, x, p)
    return np.inf

@jitable(refcount=False)
def dense_into(out, y_old, Q, h, theta):
    """out = y(t_old + theta h) = y_old + h Q [theta, theta^2, theta^3, theta^4]."""
    for i in range(y_old.shape[0]):
        acc = 0.0
        pw = theta
        for k in range(4):
            acc += Q[i, k] * pw
            pw *= theta
        out[i] = y_old[i] + h * acc

@jitable
def dense(y_old, Q, h, theta):
    """:func:`dense_into` as a new array."""
    out = np.empty(y_old.shape[0])
    dense_into(out, y_old, Q, h, theta)
    return out

@jitable(refcount=False)
def rms(v):
    """Root mean square of v."""
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i] * v[i]
    return math.sqrt(s / v.shape[0])

@jitable(refcount=False)
def dense_box(lo, hi, y_old, Q, h):
    """[lo, hi] holding every dense output of the step, y(t_old + theta h), theta in [0, 1].

    theta, theta^2 .. theta^4 each lie in [0, 1], so each component lies within
    y_old + h [sum of its negative Q terms, sum of its positive ones]; widened by
    1e-12 of its magnitude for the rounding of the evaluated outputs.
    """
    for i in range(y_old.shape[0]):
        neg = 0.0
        pos = 0.0
        for k in range(4):
            v = h * Q[i, k]
            if v < 0.0:
                neg += v
            else:
                pos += v
        pad = 1e-12 * (abs(y_old[i]) + pos - neg) + 1e-300
        lo[i] = y_old[i] + neg - pad
        hi[i] = y_old[i] + pos + pad


@jitable(refcount=False)
def best_edge(cands, n_c, e_prio):
    """The candidate edge of lowest priority number (the first of equals); -1 for none."""
    best = -1
    for c in range(n_c):
        k = cands[c]
        if best < 0 or e_prio[k] < e_prio[best]:
            best = k
    return best
