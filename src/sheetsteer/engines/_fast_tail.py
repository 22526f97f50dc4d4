"""The exact tail: the rest of a run in a final mode as its linearization's exact solution.

With M = [[J, f0], [0, 0]] (J by central differences at (t, x)), the affine model
x' = f0 + J (x - x(t)) has x(t + tau) = x + (exp(M tau) e_n)[:n]; :func:`tail_is_linear`
accepts it where the whole rest of the run commits less error than one integrator step
may (see :mod:`sheetsteer.engines.fast`).  Compiled into the loop (``@jitable``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sheetsteer.engines._fast_flow import rhs_into
from sheetsteer.jit import jitable


class TailTest(NamedTuple):
    """What :func:`tail_is_linear` found."""

    ok: bool  #: the linear model holds to the end
    E: np.ndarray  #: exp(M T), T the time left
    growth: float  #: G, the largest |exp(J tau)| met
    worst: float  #: the largest T |r_i| G / (atol + rtol |x_i|) met


@jitable
def expm(A):
    """exp(A) by scaling and squaring with a Taylor series (to rounding; small n only)."""
    n = A.shape[0]
    norm = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(A[i, j])
        norm = max(norm, c)
    sq = 0
    while norm > 0.25:
        norm *= 0.5
        sq += 1
    As = A * (0.5 ** sq)
    out = np.eye(n)
    term = np.eye(n)
    for k in range(1, 30):
        term = (term @ As) / k
        out += term
        if np.max(np.abs(term)) <= 1e-20 * np.max(np.abs(out)):
            break
    for _ in range(sq):
        out = out @ out
    return out


@jitable
def tail_is_linear(mode, t, x, f0, t_end, p, rtol, atol, M):
    """Whether the rest of the run is the exact solution of the linearization at (t, x).

    Fills M = [[J, f0], [0, 0]] (J by central differences), so that
    z(tau) = exp(M tau) e_n gives x(t + tau) - x of the affine model
    x' = f0 + J (x - x(t)).  The model is accepted when, at the model's
    states at tau = T/2^k (k = 12 .. 0, T = t_end - t), the true right-hand side
    differs from the model's by r with T |r_i| G <= atol + rtol |x_i| in every
    component (G: the largest |exp(J tau)| met): the whole rest of the run then
    commits less error than one step's tolerance.  Returns a :class:`TailTest`.
    """
    n = x.shape[0]
    xp = x.copy()
    fp = np.empty(n)
    fm = np.empty(n)
    for j in range(n):
        hj = 1e-6 * max(1.0, abs(x[j]))
        xp[j] = x[j] + hj
        rhs_into(mode, t, xp, p, fp)
        xp[j] = x[j] - hj
        rhs_into(mode, t, xp, p, fm)
        xp[j] = x[j]
        for i in range(n):
            M[i, j] = (fp[i] - fm[i]) / (2.0 * hj)
    for i in range(n):
        M[i, n] = f0[i]
        M[n, i] = 0.0
    M[n, n] = 0.0
    if not np.all(np.isfinite(M)):
        return TailTest(False, M, 0.0, np.inf)
    T = t_end - t
    n_pts = 12
    E = expm(M * (T * 0.5 ** n_pts))
    growth = 1.0
    ok = True
    worst = 0.0  # the largest T |r_i| G / (atol + rtol |x_i|) met
    for k in range(n_pts + 1):
        tau = T * 0.5 ** (n_pts - k)
        for i in range(n):
            g = 0.0
            for jj in range(n):
                g += abs(E[i, jj])
            growth = max(growth, g)
        for i in range(n):
            xp[i] = x[i] + E[i, n]
        rhs_into(mode, t + tau, xp, p, fp)
        for i in range(n):
            model = f0[i]
            for jj in range(n):
                model += M[i, jj] * E[jj, n]
            ratio = abs(fp[i] - model) * T * growth / (atol + rtol * abs(x[i]))
            if not ratio <= 1.0:
                ok = False
            worst = max(worst, ratio)
        if not ok:
            break
        if k < n_pts:
            E = E @ E
    return TailTest(ok, E, growth, worst)


#: values below this [state units] in the exact tail are set to zero (no subnormal arithmetic)
TINY = 1e-250
