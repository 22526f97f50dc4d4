"""The compiled hybrid loop of the fast engine (see :mod:`sheetsteer.engines.fast`).

Importing this module creates numba dispatchers but compiles nothing; the
first call compiles, or loads numba's on-disk cache.  The cache is dropped
when any source it was built from changes (numba itself only watches this
file): see :mod:`sheetsteer.jit`.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import Jit, drop_stale_cache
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
from sheetsteer.nips.spec import SPEED, spec_margin, within_spec, within_spec_box

N_METRICS = 20  # the names are fast.METRIC_NAMES
#: the sources the compiled code is built from (relative to the package)
SOURCES = ("engines/_fast_kernel.py", "nips/automaton.py", "nips/compiled.py", "nips/spec.py",
           "model/_generated.py", "model/numeric.py", "model/state.py",
           "control/feedback_linearization.py", "control/singular_speed.py",
           "control/kanayama.py", "control/hold.py", "control/references.py",
           "control/plan_reference.py")


drop_stale_cache("_fast_kernel", SOURCES)
njit = Jit()


if FLOWS != (flow_q1, flow_q2, flow_q3, flow_q4):
    raise ImportError("nips.automaton.FLOWS changed: update _fast_kernel.rhs_into")


@njit(_nrt=False)
def rhs_into(mode, t, x, p, out):
    """out = FLOWS[mode](t, x, p) (law, then the rigid plant), allocating nothing.

    A law that raises (a singular decoupling matrix) gives NaN: the step that
    evaluated it ends the run with FLOW_ERROR (status 6).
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


@njit
def rhs(mode, t, x, p):
    """FLOWS[mode](t, x, p) as a new array (see rhs_into)."""
    out = np.empty(x.shape[0])
    rhs_into(mode, t, x, p, out)
    return out


@njit(_nrt=False)
def all_finite(v):
    """Whether every entry of v is finite (np.all(np.isfinite(v)) without a temporary)."""
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@njit(_nrt=False)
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

@njit(_nrt=False)
def guard_eff(k, t, x, p, e_gid, e_dwell, t_entry, gtol):
    g = guard(e_gid[k], t, x, p, gtol)
    if e_dwell[k] > 0.0:
        g = min(g, t - (t_entry + e_dwell[k]))
    return g

@njit
def reset(rid, t, x, p):
    if rid == 0:
        return x.copy()
    return reset_zero_steering(t, x, p)

@njit(_nrt=False)
def domain(mode, t, x, p):
    if mode == 0:
        return domain_q1(t, x, p)
    return np.inf

@njit(_nrt=False)
def dense_into(out, y_old, Q, h, theta):
    """out = y(t_old + theta h) = y_old + h Q [theta, theta^2, theta^3, theta^4]."""
    for i in range(y_old.shape[0]):
        acc = 0.0
        pw = theta
        for k in range(4):
            acc += Q[i, k] * pw
            pw *= theta
        out[i] = y_old[i] + h * acc

@njit
def dense(y_old, Q, h, theta):
    out = np.empty(y_old.shape[0])
    dense_into(out, y_old, Q, h, theta)
    return out

@njit(_nrt=False)
def rms(v):
    s = 0.0
    for i in range(v.shape[0]):
        s += v[i] * v[i]
    return math.sqrt(s / v.shape[0])

@njit(_nrt=False)
def observe(t, j, mode, x, p, spec, state, record, o_t, o_j, o_m, o_x):
    # state = [n_rows, t_conv, pending_bad, max_steer, max_delta]
    n = int(state[0])
    if record:
        if n < o_t.shape[0]:
            o_t[n] = t
            o_j[n] = j
            o_m[n] = mode
            for i in range(x.shape[0]):
                o_x[n, i] = x[i]
    state[0] = n + 1
    if within_spec(t, x, spec):
        if state[2] > 0.5:
            state[1] = t
            state[2] = 0.0
    else:
        state[2] = 1.0
    st = max(abs(x[S.PHI1]), abs(x[S.PHI2]))
    if st > state[3]:
        state[3] = st
    d = abs(gen.constraint_error(x[S.X], x[S.Y], x[S.PHI], x[S.THETA1_DOT],
                                 x[S.THETA2_DOT], x[S.PHI1], x[S.PHI2], p[0], p[1])[0])
    if d > state[4]:
        state[4] = d

@njit(_nrt=False)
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


@njit(_nrt=False)
def observe_box(ts0, n_s, x, Q, h, ta, sample_dt, k0, p, spec, state, lo, hi, best, worst):
    """The n_s rows at ts0 = k0 dt, (k0 + 1) dt... of a step, without rows to record.

    Where the step's box (:func:`dense_box`) decides the spec for all of them
    and keeps the steering below its largest so far, only the constraint error
    is evaluated per row (from the dense output of the four components it
    reads, the same numbers :func:`dense_into` gives); returns False when the
    rows need :func:`observe` one by one.  The metrics are those of observe.
    """
    dense_box(lo, hi, x, Q, h)
    st = max(max(abs(lo[S.PHI1]), abs(hi[S.PHI1])), max(abs(lo[S.PHI2]), abs(hi[S.PHI2])))
    if st > state[3]:
        return False
    inside = within_spec_box(ts0, lo, hi, spec, best, worst)
    if inside == 0:
        return False
    state[0] += n_s
    if inside > 0:
        if state[2] > 0.5:
            state[1] = ts0
            state[2] = 0.0
    else:
        state[2] = 1.0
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
        if d > state[4]:
            state[4] = d
    return True


@njit(_nrt=False)
def best_edge(cands, n_c, e_prio):
    best = -1
    for c in range(n_c):
        k = cands[c]
        if best < 0 or e_prio[k] < e_prio[best]:
            best = k
    return best

@njit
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


@njit
def tail_is_linear(mode, t, x, f0, t_end, p, rtol, atol, M):
    """Whether the rest of the run is the exact solution of the linearization at (t, x).

    Fills M = [[J, f0], [0, 0]] (J by central differences), so that
    z(tau) = exp(M tau) e_n gives x(t + tau) - x of the affine model
    x' = f0 + J (x - x(t)).  The model is accepted when, at the model's
    states at tau = T/2^k (k = 12 .. 0, T = t_end - t), the true right-hand side
    differs from the model's by r with T |r_i| G <= atol + rtol |x_i| in every
    component (G: the largest |exp(J tau)| met): the whole rest of the run then
    commits less error than one step's tolerance.  Returns (ok, exp(M T), G,
    the largest of those ratios met).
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
        return False, M, 0.0, np.inf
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
    return ok, E, growth, worst


#: values below this [state units] in the exact tail are set to zero (no subnormal arithmetic)
TINY = 1e-250


@njit
def tail_settled(ts, xs, bound, p, spec, state):
    """Whether no later sample can change the run's metrics, every state component
    moving by at most ``bound`` from ``xs`` until the end (see :func:`run`)."""
    if spec[SPEED] > 0.0:
        return False  # on the fly the timing error moves with t
    good = within_spec(ts, xs, spec)
    m = spec_margin(ts, xs, spec)
    if (good and not m > bound) or (not good and not m < -bound):
        return False
    a1 = min(abs(xs[S.PHI1]) + bound, 0.5 * math.pi)
    a2 = min(abs(xs[S.PHI2]) + bound, 0.5 * math.pi)
    if max(a1, a2) > state[3]:
        return False
    # delta = r (theta1_dot sin phi1 - theta2_dot sin phi2): the largest |delta| in the box
    # is at the corner with the two terms of equal sign and both magnitudes largest
    d = gen.constraint_error(0.0, 0.0, 0.0, abs(xs[S.THETA1_DOT]) + bound,
                             -(abs(xs[S.THETA2_DOT]) + bound), a1, a2, p[0], p[1])[0]
    return abs(d) <= state[4]


@njit
def run(x0, mode0, t0, t_end, p, e_src, e_dst, e_gid, e_rid, e_prio, e_dwell,
        rtol, atol, max_steps, sample_dt, max_jumps, zeno_max, zeno_window, n_sub, xtol,
        gtol, A, B, C, E, Pd, spec, record, o_t, o_j, o_m, o_x, jt, je, jxm, jxp,
        exact_tail):
    n = x0.shape[0]
    n_edges = e_src.shape[0]
    x = x0.copy()
    t = t0
    mode = mode0
    j = 0
    t_entry = t0
    status = 0
    n_steps = 0
    n_rhs = 0
    time_in = np.zeros(4)
    steps_in = np.zeros(4)
    n_rej = 0
    n_exact = 0
    n_tail_rows = 0
    t_exact = -1.0
    state = np.zeros(5)
    state[1] = t0
    cands = np.empty(n_edges, np.int64)
    K = np.empty((7, n))
    Q = np.empty((n, 4))
    g_prev = np.empty(n_edges + 1)
    g_next = np.empty(n_edges + 1)
    offs = np.zeros(n_edges + 1)
    ytmp = np.empty(n)
    kst = np.empty(n)
    box_lo = np.empty(n)
    box_hi = np.empty(n)
    box_b = np.empty(n)
    box_w = np.empty(n)
    xs_buf = np.empty(n)
    xq_buf = np.empty(n)
    y_new = np.empty(n)
    f = np.empty(n)
    f1 = np.empty(n)
    M = np.zeros((n + 1, n + 1))
    zc = np.empty(n + 1)
    zn = np.empty(n + 1)
    observe(t, j, mode, x, p, spec, state, record, o_t, o_j, o_m, o_x)
    while True:
        # ---- start of a segment: edges enabled right now fire (jump-first)
        n_c = 0
        n_out = 0
        for k in range(n_edges):
            if e_src[k] == mode:
                n_out += 1
                if guard_eff(k, t, x, p, e_gid, e_dwell, t_entry, gtol) > gtol:
                    cands[n_c] = k
                    n_c += 1
        # a mode with no edge out and no domain: nothing to watch but the samples
        watch = n_out > 0 or mode == 0
        fire = best_edge(cands, n_c, e_prio)
        t_ev = t
        if fire < 0:
            # ---- flow this mode until an event or the end
            for k in range(n_edges):
                offs[k] = 0.0
                if e_src[k] == mode:
                    h0 = guard_eff(k, t, x, p, e_gid, e_dwell, t_entry, gtol)
                    if 0.0 < h0 <= gtol:
                        offs[k] = gtol
            max_step = max_steps[mode]
            rhs_into(mode, t, x, p, f)
            n_rhs += 1
            if not all_finite(f):
                status = 6
                break
            # initial step (Hairer/scipy's rule)
            scale = atol + np.abs(x) * rtol
            d0 = rms(x / scale)
            d1 = rms(f / scale)
            h_abs = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
            h_abs = min(h_abs, max_step, t_end - t)
            if h_abs <= 0.0:
                h_abs = 1e-12
            y1 = x + h_abs * f
            rhs_into(mode, t + h_abs, y1, p, f1)
            n_rhs += 1
            d2 = rms((f1 - f) / scale) / h_abs
            if d1 <= 1e-15 and d2 <= 1e-15:
                h1 = max(1e-6, h_abs * 1e-3)
            else:
                h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
            h_abs = min(100.0 * h_abs, h1, max_step)
            event_found = False
            seg_done = False
            # the exact tail is tried at the start, then when the scaled rate has fallen
            tail_next = np.inf
            while not seg_done:
                if exact_tail and not watch and t < t_end:
                    fs = 0.0
                    for i in range(n):
                        fs = max(fs, abs(f[i]) / (atol + rtol * abs(x[i])))
                    if fs <= tail_next:
                        ok, ET, growth, worst = tail_is_linear(mode, t, x, f, t_end, p, rtol,
                                                               atol, M)
                        # the model's error is quadratic in the motion left, which scales
                        # with the rate: try again when the rate has fallen by 2 sqrt(worst)
                        tail_next = fs / max(2.0, 2.0 * math.sqrt(worst))
                        n_rhs += 2 * n + 13
                        n_exact += 1
                        if ok:
                            # ---- the rest of the run: x(t + tau) = x + exp(M tau) e_n
                            t_exact = t
                            kk = math.floor(t / sample_dt) + 1
                            ts = kk * sample_dt
                            while ts <= t:
                                kk += 1
                                ts = kk * sample_dt
                            if ts < t_end:
                                E1 = expm(M * (ts - t))
                                Es = expm(M * sample_dt)
                                for i in range(n + 1):
                                    zc[i] = E1[i, n]
                                n_obs = 0
                                while ts < t_end:
                                    for i in range(n):
                                        xs_buf[i] = x[i] + zc[i]
                                    observe(ts, j, mode, xs_buf, p, spec, state, record,
                                            o_t, o_j, o_m, o_x)
                                    n_obs += 1
                                    n_tail_rows += 1
                                    for i in range(n + 1):
                                        acc = 0.0
                                        for r in range(n + 1):
                                            acc += Es[i, r] * zc[r]
                                        zn[i] = acc if abs(acc) > TINY else 0.0
                                    kk += 1
                                    ts = kk * sample_dt
                                    if not record and n_obs % 16 == 0:
                                        # every component moves by at most
                                        # (t_end - ts) G |x'| from here (2x margin)
                                        wmax = 0.0
                                        for i in range(n):
                                            acc = 0.0
                                            for r in range(n + 1):
                                                acc += M[i, r] * zc[r]
                                            wmax = max(wmax, abs(acc))
                                        if tail_settled(ts - sample_dt, xs_buf,
                                                        2.0 * (t_end - ts + sample_dt) * growth
                                                        * wmax,
                                                        p, spec, state):
                                            while ts < t_end:  # the rows still count
                                                state[0] += 1.0
                                                kk += 1
                                                ts = kk * sample_dt
                                    zc[:] = zn
                            for i in range(n):
                                y_new[i] = x[i] + ET[i, n]
                            x = y_new.copy()
                            time_in[mode] += t_end - t_entry
                            t = t_end
                            observe(t, j, mode, x, p, spec, state, record, o_t, o_j, o_m,
                                    o_x)
                            break
                # -- one accepted DOPRI5 step
                rejected = False
                while True:
                    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
                    if h_abs < min_step:
                        status = 5
                        break
                    t_new = min(t + h_abs, t_end)
                    h = t_new - t
                    for i in range(n):
                        K[0, i] = f[i]
                    for s in range(1, 6):
                        for i in range(n):
                            acc = 0.0
                            for r in range(s):
                                acc += A[s, r] * K[r, i]
                            ytmp[i] = x[i] + h * acc
                        rhs_into(mode, t + C[s] * h, ytmp, p, kst)
                        for i in range(n):
                            K[s, i] = kst[i]
                    for i in range(n):
                        acc = 0.0
                        for r in range(6):
                            acc += B[r] * K[r, i]
                        y_new[i] = x[i] + h * acc
                    rhs_into(mode, t_new, y_new, p, kst)
                    for i in range(n):
                        K[6, i] = kst[i]
                    n_rhs += 6
                    en = 0.0
                    for i in range(n):
                        acc = 0.0
                        for r in range(7):
                            acc += E[r] * K[r, i]
                        sc_i = atol + max(abs(x[i]), abs(y_new[i])) * rtol
                        en += (h * acc / sc_i) ** 2
                    en = math.sqrt(en / n)
                    if en != en:  # NaN: a law failed inside this step
                        status = 6
                        break
                    if en < 1.0:
                        if en == 0.0:
                            factor = 10.0
                        else:
                            factor = min(10.0, 0.9 * en ** (-0.2))
                        if rejected:
                            factor = min(1.0, factor)
                        h_next = min(h * factor, max_step)
                        break
                    h_abs = h * max(0.2, 0.9 * en ** (-0.2))
                    rejected = True
                    n_rej += 1
                if status != 0:
                    break
                n_steps += 1
                steps_in[mode] += 1.0
                if not all_finite(y_new):
                    status = 3
                    break
                for i in range(n):
                    for k in range(4):
                        acc_q = 0.0
                        for r in range(7):
                            acc_q += K[r, i] * Pd[r, k]
                        Q[i, k] = acc_q
                # -- guard scan: ta, interior points, tb
                ta, tb = t, t_new
                hit_t = np.inf
                n_c = 0
                dom_hit = False
                for k in range(n_edges + 1):
                    g_prev[k] = -np.inf
                for q in range(n_sub + 2 if watch else 0):
                    th = q / (n_sub + 1.0)
                    tq = ta + th * h
                    if q == 0:
                        xq_buf[:] = x
                    elif q == n_sub + 1:
                        xq_buf[:] = y_new
                    else:
                        dense_into(xq_buf, x, Q, h, th)
                    for k in range(n_edges):
                        if e_src[k] == mode:
                            g_next[k] = guard_eff(k, tq, xq_buf, p, e_gid, e_dwell,
                                                  t_entry, gtol) - offs[k]
                    g_next[n_edges] = -domain(mode, tq, xq_buf, p)
                    if q > 0:
                        t_lo = ta + (q - 1) / (n_sub + 1.0) * h
                        for k in range(n_edges + 1):
                            is_edge = k < n_edges
                            if is_edge and e_src[k] != mode:
                                continue
                            if g_prev[k] <= 0.0 < g_next[k]:
                                lo, hi = t_lo, tq
                                while hi - lo > xtol:
                                    mid = 0.5 * (lo + hi)
                                    dense_into(xs_buf, x, Q, h, (mid - ta) / h)
                                    if is_edge:
                                        gm = guard_eff(k, mid, xs_buf, p, e_gid, e_dwell,
                                                       t_entry, gtol) - offs[k]
                                    else:
                                        gm = -domain(mode, mid, xs_buf, p)
                                    if gm > 0.0:
                                        hi = mid
                                    else:
                                        lo = mid
                                if hi < hit_t - 10.0 * xtol:
                                    hit_t = hi
                                    n_c = 0
                                    dom_hit = False
                                if hi <= hit_t + 10.0 * xtol:
                                    if is_edge:
                                        cands[n_c] = k
                                        n_c += 1
                                    else:
                                        dom_hit = True
                    for k in range(n_edges + 1):
                        g_prev[k] = g_next[k]
                    if hit_t < np.inf:
                        break
                # -- samples on the grid inside (ta, min(tb, hit)), then the end row
                t_stop = min(tb, hit_t)
                kk = math.floor(ta / sample_dt) + 1
                if not record:
                    # a sweep's run: the step's rows at once where its box decides them
                    while kk * sample_dt < t_stop and not kk * sample_dt > ta:
                        kk += 1
                    n_s = 0
                    while (kk + n_s) * sample_dt < t_stop:
                        n_s += 1
                    if n_s > 0 and observe_box(kk * sample_dt, n_s, x, Q, h, ta, sample_dt,
                                               kk, p, spec, state, box_lo, box_hi, box_b,
                                               box_w):
                        kk += n_s
                while kk * sample_dt < t_stop:
                    ts = kk * sample_dt
                    if ts > ta:
                        dense_into(xs_buf, x, Q, h, (ts - ta) / h)
                        observe(ts, j, mode, xs_buf, p, spec, state, record, o_t, o_j, o_m, o_x)
                    kk += 1
                if hit_t < np.inf:
                    x_ev = dense(x, Q, h, (hit_t - ta) / h)
                    fire = best_edge(cands, n_c, e_prio)
                    if fire < 0 and dom_hit:
                        for k in range(n_edges):
                            if e_src[k] == mode and guard_eff(
                                    k, hit_t, x_ev, p, e_gid, e_dwell, t_entry, gtol) >= -gtol:
                                cands[n_c] = k
                                n_c += 1
                        fire = best_edge(cands, n_c, e_prio)
                        if fire < 0:
                            status = 4
                    time_in[mode] += hit_t - t_entry
                    t, x = hit_t, x_ev
                    observe(t, j, mode, x, p, spec, state, record, o_t, o_j, o_m, o_x)
                    t_ev = t
                    event_found = True
                    seg_done = True
                else:
                    t = tb
                    for i in range(n):
                        f[i] = K[6, i]
                        x[i] = y_new[i]
                    h_abs = h_next
                    if t >= t_end:
                        time_in[mode] += t - t_entry
                        observe(t, j, mode, x, p, spec, state, record, o_t, o_j, o_m, o_x)
                        seg_done = True
            if status != 0 or not event_found:
                break
        # ---- jump on edge `fire` at t_ev
        if j >= max_jumps:
            status = 1
            break
        jt[j] = t_ev
        je[j] = fire
        jxm[j, :] = x
        x = reset(e_rid[fire], t_ev, x, p)
        jxp[j, :] = x
        if not np.all(np.isfinite(x)):
            status = 3
            break
        j += 1
        mode = e_dst[fire]
        t_entry = t_ev
        observe(t_ev, j, mode, x, p, spec, state, record, o_t, o_j, o_m, o_x)
        # Zeno: more than zeno_max jumps within zeno_window
        if j > zeno_max and t_ev - jt[j - 1 - zeno_max] <= zeno_window:
            status = 2
            break
    metrics = np.empty(N_METRICS)
    metrics[0] = state[1] if state[2] < 0.5 else -1.0
    metrics[1] = state[3]
    metrics[2] = state[4]
    metrics[3:7] = time_in
    metrics[7] = state[0]
    metrics[8] = j
    metrics[9] = status
    metrics[10] = n_steps
    metrics[11] = n_rhs
    metrics[12:16] = steps_in
    metrics[16] = n_rej
    metrics[17] = n_exact
    metrics[18] = t_exact
    metrics[19] = n_tail_rows
    return x, mode, t, metrics


#: whether the kernels above use numba's on-disk cache (False: compiled in memory)
CACHE_ENABLED = njit.cache_enabled
