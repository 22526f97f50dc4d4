"""The compiled hybrid loop of the fast engine (see :mod:`sheetsteer.engines.fast`).

The loop is :func:`run`; its building blocks are compiled into it from
:mod:`~sheetsteer.engines._fast_flow` (flows, guards, resets, dense output),
:mod:`~sheetsteer.engines._fast_rows` (rows and their running metrics) and
:mod:`~sheetsteer.engines._fast_tail` (the exact tail).  It takes and returns the
named structures of :mod:`sheetsteer.engines.kernel_io`.

Importing this module creates numba dispatchers but compiles nothing; the
first call compiles, or loads numba's on-disk cache.  The cache is dropped
when any source it was built from changes (numba itself only watches this
file): see :mod:`sheetsteer.jit`.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.engines._fast_flow import (
    all_finite,
    best_edge,
    dense,
    dense_into,
    domain,
    guard_eff,
    reset,
    rhs_into,
    rms,
)
from sheetsteer.engines._fast_rows import box_scratch, record_box_rows, record_row, tail_settled
from sheetsteer.engines._fast_tail import TINY, expm, tail_is_linear
from sheetsteer.engines.kernel_io import (
    N_RUNNING,
    FastCounts,
    KernelOut,
    Running,
    Status,
    row_metrics,
)
from sheetsteer.jit import Jit, drop_stale_cache

#: the sources the compiled code is built from (relative to the package)
SOURCES = ("engines/_fast_kernel.py", "engines/_fast_flow.py", "engines/_fast_rows.py",
           "engines/_fast_tail.py", "engines/kernel_io.py", "nips/automaton.py",
           "nips/compiled.py", "nips/spec.py", "model/_generated.py", "model/numeric.py",
           "model/state.py", "control/feedback_linearization.py", "control/singular_speed.py",
           "control/kanayama.py", "control/hold.py", "control/precision.py",
           "control/references.py", "control/plan_reference.py", "model/ranges.py")


drop_stale_cache("_fast_kernel", SOURCES)
njit = Jit()


@njit
def run(job, edges, step, events, rows, jumps):
    """One run of the automaton from ``job.x0`` to ``job.t_end`` (:mod:`sheetsteer.engines.fast`).

    Parameters: a :class:`~.kernel_io.RunSpec`, the :class:`~.kernel_io.Edges`, the
    :class:`~.kernel_io.StepControl`, the :class:`~.kernel_io.EventConstants`, and where
    the rows and jumps go (:class:`~.kernel_io.RowBuffers`, :class:`~.kernel_io.JumpBuffers`).
    Returns a :class:`~.kernel_io.KernelOut` with the :class:`~.kernel_io.FastCounts`.
    """
    x0, mode0, t_end, p, spec = job.x0, job.mode0, job.t_end, job.p, job.spec
    e_src, e_dst, e_gid, e_rid = edges.source, edges.target, edges.guard, edges.reset
    e_prio, e_dwell = edges.priority, edges.min_dwell
    rtol, atol, max_steps, sample_dt = step.rtol, step.atol, step.max_steps, step.sample_dt
    A, B, C, E, Pd = step.A, step.B, step.C, step.E, step.P
    exact_tail = step.exact_tail
    max_jumps, zeno_max, zeno_window = events.max_jumps, events.zeno_max, events.zeno_window
    n_sub, xtol, gtol = events.n_sub, events.xtol, events.gtol
    record = rows.record
    jt, je, jxm, jxp = jumps.t, jumps.edge, jumps.x_minus, jumps.x_plus
    t0 = 0.0
    n = x0.shape[0]
    n_edges = e_src.shape[0]
    x = x0.copy()
    t = t0
    mode = mode0
    j = 0
    t_entry = t0
    status = Status.END_OF_TIME
    n_steps = 0
    n_rhs = 0
    time_in = np.zeros(4)
    steps_in = np.zeros(4)
    n_rej = 0
    n_exact = 0
    n_tail_rows = 0
    t_exact = -1.0
    state = np.zeros(N_RUNNING)
    state[Running.T_CONVERGED] = t0
    cands = np.empty(n_edges, np.int64)
    K = np.empty((7, n))
    Q = np.empty((n, 4))
    g_prev = np.empty(n_edges + 1)
    g_next = np.empty(n_edges + 1)
    offs = np.zeros(n_edges + 1)
    ytmp = np.empty(n)
    kst = np.empty(n)
    box = box_scratch(n)
    xs_buf = np.empty(n)
    xq_buf = np.empty(n)
    y_new = np.empty(n)
    f = np.empty(n)
    f1 = np.empty(n)
    M = np.zeros((n + 1, n + 1))
    zc = np.empty(n + 1)
    zn = np.empty(n + 1)
    record_row(t, j, mode, x, p, spec, state, rows)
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
                status = Status.FLOW_ERROR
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
                        test = tail_is_linear(mode, t, x, f, t_end, p, rtol, atol, M)
                        ok, ET, growth, worst = test.ok, test.E, test.growth, test.worst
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
                                    record_row(ts, j, mode, xs_buf, p, spec, state, rows)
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
                                                state[Running.N_ROWS] += 1.0
                                                kk += 1
                                                ts = kk * sample_dt
                                    zc[:] = zn
                            for i in range(n):
                                y_new[i] = x[i] + ET[i, n]
                            x = y_new.copy()
                            time_in[mode] += t_end - t_entry
                            t = t_end
                            record_row(t, j, mode, x, p, spec, state, rows)
                            break
                # -- one accepted DOPRI5 step
                rejected = False
                while True:
                    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
                    if h_abs < min_step:
                        status = Status.SOLVER_FAILURE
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
                        status = Status.FLOW_ERROR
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
                if status != Status.END_OF_TIME:
                    break
                n_steps += 1
                steps_in[mode] += 1.0
                if not all_finite(y_new):
                    status = Status.NAN_STATE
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
                    if n_s > 0 and record_box_rows(kk * sample_dt, n_s, kk, x, Q, h, ta,
                                                   sample_dt, p, spec, state, box):
                        kk += n_s
                while kk * sample_dt < t_stop:
                    ts = kk * sample_dt
                    if ts > ta:
                        dense_into(xs_buf, x, Q, h, (ts - ta) / h)
                        record_row(ts, j, mode, xs_buf, p, spec, state, rows)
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
                            status = Status.LEFT_DOMAIN
                    time_in[mode] += hit_t - t_entry
                    t, x = hit_t, x_ev
                    record_row(t, j, mode, x, p, spec, state, rows)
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
                        record_row(t, j, mode, x, p, spec, state, rows)
                        seg_done = True
            if status != Status.END_OF_TIME or not event_found:
                break
        # ---- jump on edge `fire` at t_ev
        if j >= max_jumps:
            status = Status.MAX_JUMPS
            break
        jt[j] = t_ev
        je[j] = fire
        jxm[j, :] = x
        x = reset(e_rid[fire], t_ev, x, p)
        jxp[j, :] = x
        if not np.all(np.isfinite(x)):
            status = Status.NAN_STATE
            break
        j += 1
        mode = e_dst[fire]
        t_entry = t_ev
        record_row(t_ev, j, mode, x, p, spec, state, rows)
        # Zeno: more than zeno_max jumps within zeno_window
        if j > zeno_max and t_ev - jt[j - 1 - zeno_max] <= zeno_window:
            status = Status.ZENO
            break
    counts = FastCounts(n_steps, n_rhs, int(steps_in[0]), int(steps_in[1]), int(steps_in[2]),
                        int(steps_in[3]), n_rej, n_exact, t_exact, n_tail_rows)
    return KernelOut(x, mode, t, row_metrics(state, time_in, j, status), counts)


#: whether the kernels above use numba's on-disk cache (False: compiled in memory)
CACHE_ENABLED = njit.cache_enabled
