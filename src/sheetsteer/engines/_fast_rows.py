"""The continuous loop's rows: recording them, and the running metrics they feed.

A row is (t, j, mode, x): one at every sample time ``k sample_dt`` and at each jump
(before and after).  ``state`` holds the running metrics of the rows so far, in the
slots of :class:`~sheetsteer.engines.kernel_io.Running` (this loop uses the first five).

Compiled into the loop (``@jitable``), as :mod:`sheetsteer.engines._fast_flow` is.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sheetsteer.engines._fast_flow import dense_box
from sheetsteer.engines.kernel_io import Running
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.state import S
from sheetsteer.nips.spec import SPEED, spec_margin, within_spec, within_spec_box


class BoxScratch(NamedTuple):
    """Work arrays of :func:`record_box_rows` (each N_STATE long): the step's box and
    the spec rule's corners."""

    lo: np.ndarray
    hi: np.ndarray
    best: np.ndarray
    worst: np.ndarray


@jitable
def box_scratch(n):
    """Fresh work arrays for :func:`record_box_rows` (also inside the compiled loop)."""
    return BoxScratch(np.empty(n), np.empty(n), np.empty(n), np.empty(n))


@jitable(refcount=False)
def record_row(t, j, mode, x, p, spec, state, rows):
    """One row (t, j, mode, x): written to ``rows`` (a :class:`RowBuffers`) if it records,
    and folded into the running metrics ``state`` (module doc)."""
    n = int(state[Running.N_ROWS])
    if rows.record:
        if n < rows.t.shape[0]:
            rows.t[n] = t
            rows.j[n] = j
            rows.mode[n] = mode
            for i in range(x.shape[0]):
                rows.x[n, i] = x[i]
    state[Running.N_ROWS] = n + 1
    if within_spec(t, x, spec):
        if state[Running.PENDING_BAD] > 0.5:
            state[Running.T_CONVERGED] = t
            state[Running.PENDING_BAD] = 0.0
    else:
        state[Running.PENDING_BAD] = 1.0
    st = max(abs(x[S.PHI1]), abs(x[S.PHI2]))
    if st > state[Running.MAX_STEER]:
        state[Running.MAX_STEER] = st
    d = abs(gen.constraint_error(x[S.X], x[S.Y], x[S.PHI], x[S.THETA1_DOT],
                                 x[S.THETA2_DOT], x[S.PHI1], x[S.PHI2], p[0], p[1])[0])
    if d > state[Running.MAX_DELTA]:
        state[Running.MAX_DELTA] = d

@jitable(refcount=False)
def record_box_rows(ts0, n_s, k0, x, Q, h, ta, sample_dt, p, spec, state, box):
    """The n_s rows at ts0 = k0 dt, (k0 + 1) dt... of a step, without rows to record.

    Where the step's box (:func:`~sheetsteer.engines._fast_flow.dense_box`, into
    the :class:`BoxScratch` ``box``) decides the spec for all of them and keeps the
    steering below its largest so far, only the constraint error is evaluated per row
    (from the dense output of the four components it reads, the same numbers
    :func:`~sheetsteer.engines._fast_flow.dense_into` gives); returns False when the
    rows need :func:`record_row` one by one.  The metrics are those of record_row.
    """
    lo, hi = box.lo, box.hi
    dense_box(lo, hi, x, Q, h)
    st = max(max(abs(lo[S.PHI1]), abs(hi[S.PHI1])), max(abs(lo[S.PHI2]), abs(hi[S.PHI2])))
    if st > state[Running.MAX_STEER]:
        return False
    inside = within_spec_box(ts0, lo, hi, spec, box.best, box.worst)
    if inside == 0:
        return False
    state[Running.N_ROWS] += n_s
    if inside > 0:
        if state[Running.PENDING_BAD] > 0.5:
            state[Running.T_CONVERGED] = ts0
            state[Running.PENDING_BAD] = 0.0
    else:
        state[Running.PENDING_BAD] = 1.0
    for q in range(n_s):
        theta = ((k0 + q) * sample_dt - ta) / h
        w1 = 0.0
        w2 = 0.0
        s1 = 0.0
        s2 = 0.0
        for m in range(4):
            if m == 0:
                i = S.THETA1_DOT
            elif m == 1:
                i = S.THETA2_DOT
            elif m == 2:
                i = S.PHI1
            else:
                i = S.PHI2
            acc = 0.0
            pw = theta
            for k in range(4):
                acc += Q[i, k] * pw
                pw *= theta
            v = x[i] + h * acc
            if m == 0:
                w1 = v
            elif m == 1:
                w2 = v
            elif m == 2:
                s1 = v
            else:
                s2 = v
        d = abs(gen.constraint_error(0.0, 0.0, 0.0, w1, w2, s1, s2, p[0], p[1])[0])
        if d > state[Running.MAX_DELTA]:
            state[Running.MAX_DELTA] = d
    return True


@jitable
def tail_settled(ts, xs, bound, p, spec, state):
    """Whether no later sample can change the run's metrics, every state component
    moving by at most ``bound`` from ``xs`` until the end
    (see :func:`sheetsteer.engines._fast_kernel.run`)."""
    if spec[SPEED] > 0.0:
        return False  # on the fly the timing error moves with t
    good = within_spec(ts, xs, spec)
    m = spec_margin(ts, xs, spec)
    if (good and not m > bound) or (not good and not m < -bound):
        return False
    a1 = min(abs(xs[S.PHI1]) + bound, 0.5 * math.pi)
    a2 = min(abs(xs[S.PHI2]) + bound, 0.5 * math.pi)
    if max(a1, a2) > state[Running.MAX_STEER]:
        return False
    # delta = r (theta1_dot sin phi1 - theta2_dot sin phi2): the largest |delta| in the box
    # is at the corner with the two terms of equal sign and both magnitudes largest
    d = gen.constraint_error(0.0, 0.0, 0.0, abs(xs[S.THETA1_DOT]) + bound,
                             -(abs(xs[S.THETA2_DOT]) + bound), a1, a2, p[0], p[1])[0]
    return abs(d) <= state[Running.MAX_DELTA]
