"""The compiled sampled-data loop's kernel (see :mod:`sheetsteer.engines.compiled_loop`).

It is the Python loop of :func:`sheetsteer.engines.python_loop.run`
tick for tick, on the same kernels compiled from the same source: the
sensors, actuators and their stops (:mod:`sheetsteer.sensing.measurement`,
:mod:`sheetsteer.model.actuators`), the
rigid plant (eqs. 17-19, :func:`~sheetsteer.model.actuators.rigid_twist`), the
compliant force balance (:func:`~sheetsteer.model.compliance.contact_step`),
the guards and control laws of :mod:`sheetsteer.nips.automaton` and the spec
rule of :mod:`sheetsteer.nips.spec`.  What is written here is only the loop:
the controller's discrete state on samples (the :class:`~sheetsteer.hybrid.Controller`
rules: dwell, priority, at most ``max_chain`` edges per sample, a failing law
holds the last command), the zero-order hold, RK4 through the period, the
rows and the running metrics.

Importing this module creates numba dispatchers but compiles nothing; the
cache is dropped when any source changes (:mod:`sheetsteer.jit`).
"""

from __future__ import annotations

import math

import numpy as np
from numba.core import cgutils
from numba.core import config as numba_config
from numba.extending import intrinsic

from sheetsteer.control.references import RP_SPEED
from sheetsteer.engines.kernel_io import (
    N_RUNNING,
    KernelOut,
    LoopFigures,
    Running,
    Status,
    row_metrics,
)
from sheetsteer.engines.sensing import SOURCES as OBSERVER_SOURCES
from sheetsteer.engines.sensing import sense_and_estimate
from sheetsteer.jit import Jit, drop_stale_cache
from sheetsteer.model import _generated as gen
from sheetsteer.model.actuators import (
    actuator_rates,
    add_saturated,
    apply_stops,
    plant_rates_into,
    rigid_twist_memo,
    steering_trig,
)
from sheetsteer.model.compliance import BALANCE_FAIL_RATIO, N_WARM, W_STEER, contact_step
from sheetsteer.model.state import MEASURED, N_STATE, S
from sheetsteer.nips.automaton import P
from sheetsteer.nips.begin import awaits_hand_over, begin_sheet, plan_at_begin
from sheetsteer.nips.board import (
    BP_SHEET_LENGTH,
    BP_SHEET_WIDTH,
    N_POSE,
    pose_plausible,
    safe_wheel_speed,
    wait_command,
)
from sheetsteer.nips.compiled import guard_of_index, law_of_index
from sheetsteer.nips.spec import registered, within_spec
from sheetsteer.sensing.measurement import N_NOISE, P_DELAY, P_NOISE, measure_kernel

#: the sources the compiled loop is built from (relative to the package)
SOURCES = ("engines/_compiled_loop_kernel.py", "engines/kernel_io.py", "nips/automaton.py",
           "nips/begin.py", "nips/compiled.py", "nips/spec.py", "planning/onboard_kernel.py",
           "nips/board.py", "model/ranges.py",
           "model/_generated.py", "model/numeric.py", "model/state.py", "model/actuators.py",
           "sensing/measurement.py",
           "model/compliance.py", "control/feedback_linearization.py",
           "control/singular_speed.py", "control/kanayama.py", "control/hold.py",
           "control/precision.py", "control/references.py", "control/plan_reference.py",
           *OBSERVER_SOURCES)

drop_stale_cache("_compiled_loop_kernel", SOURCES)
njit = Jit()
CACHE_ENABLED = njit.cache_enabled


@intrinsic
def borrow(typingctx, arr):
    """A view of ``arr`` without its reference count (NULL meminfo).

    Every array passed to a call that LLVM does not inline costs an atomic
    increment and decrement of its reference count; at five calls per control
    period and a dozen arrays per call they were over half of the loop's time.
    A borrowed view skips them.  Only for arrays that ``run`` itself keeps
    alive for as long as the view is used.
    """
    def codegen(context, builder, signature, args):
        view = context.make_array(signature.args[0])(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()
    return arr(arr), codegen


if numba_config.DISABLE_JIT:  # NUMBA_DISABLE_JIT=1 (debugging): the loop runs as Python
    def borrow(arr):  # noqa: F811 - an intrinsic cannot run uncompiled; the array itself
        return arr


@njit
def law(mode, t, y, p, out):
    """The mode's command into ``out``; False when the law raised (a singular matrix)."""
    try:
        v = law_of_index(mode, t, y, p)
        for i in range(4):
            out[i] = v[i]
        return True
    except Exception:
        return False


@njit(inline="always")
def stage(t, z, u_cmd, ap, cp, compliant, r, b, warm, s_buf, u_buf, dua, out, fail):
    """d/dt of (plant state, actual input) under the held command, into ``out``."""
    actuator_rates(z, u_cmd, ap, u_buf, dua)
    # z itself stands for the plant state: the kernels read its first N_STATE entries
    if compliant:
        ratio = contact_step(t, z, r, b, cp, warm, s_buf)
        if not ratio <= fail[1] and not math.isnan(fail[1]):
            fail[1] = ratio
        plant_rates_into(z, u_buf, warm, out)
    else:
        # the rigid plant uses only the steering trig memory of the warm block
        plant_rates_into(z, u_buf, rigid_twist_memo(z, r, b, warm[W_STEER:]), out)
    for k in range(4):
        out[N_STATE + k] = dua[k]


@njit(inline="always")
def record_row(t, j, mode, x, p, spec, obs, rows, trig):
    """One row: written to ``rows`` (a :class:`~.kernel_io.RowBuffers`) if it records,
    and folded into the running metrics ``obs`` (the slots of :class:`~.kernel_io.Running`;
    ``trig``: the stages' :func:`~sheetsteer.model.actuators.steering_trig` memory)."""
    n = int(obs[Running.N_ROWS])
    if rows.record and n < rows.t.shape[0]:
        rows.t[n] = t
        rows.j[n] = j
        rows.mode[n] = mode
        for i in range(N_STATE):
            rows.x[n, i] = x[i]
    if n == 0:
        obs[Running.SPAN_T], obs[Running.SPAN_J], obs[Running.SPAN_MODE] = t, j, mode
    elif j != obs[Running.SPAN_J]:
        obs[Running.TIME_Q1 + int(obs[Running.SPAN_MODE])] += (obs[Running.LAST_T]
                                                               - obs[Running.SPAN_T])
        obs[Running.SPAN_T], obs[Running.SPAN_J], obs[Running.SPAN_MODE] = t, j, mode
    obs[Running.LAST_T] = t
    obs[Running.N_ROWS] = n + 1
    if within_spec(t, x, spec):
        if obs[Running.PENDING_BAD] > 0.5 or n == 0:
            obs[Running.T_CONVERGED] = t
            obs[Running.PENDING_BAD] = 0.0
    else:
        obs[Running.PENDING_BAD] = 1.0
    if registered(x, spec):
        if obs[Running.PENDING_UNREGISTERED] > 0.5 or n == 0:
            obs[Running.T_REGISTERED] = t
            obs[Running.PENDING_UNREGISTERED] = 0.0
    else:
        obs[Running.PENDING_UNREGISTERED] = 1.0
    st = max(abs(x[S.PHI1]), abs(x[S.PHI2]))
    if st > obs[Running.MAX_STEER]:
        obs[Running.MAX_STEER] = st
    c1, s1, c2, s2 = steering_trig(x, trig)  # the period's first stage meets these angles
    d = abs(gen.constraint_error_trig(x[S.X], x[S.Y], x[S.THETA1_DOT], x[S.THETA2_DOT], c1, s1,
                                      c2, s2, p[0], p[1])[0])
    if d > obs[Running.MAX_DELTA]:
        obs[Running.MAX_DELTA] = d


@njit(inline="always")
def record_sample(o_s, k, t, mode, y, u):
    """Row k of the samples: t, mode, the measured values (MEASURED), the command."""
    o_s[k, 0] = t
    o_s[k, 1] = mode
    for i in range(len(MEASURED)):
        o_s[k, 2 + i] = y[MEASURED[i]]
    for i in range(4):
        o_s[k, 2 + len(MEASURED) + i] = u[i]


@njit
def wait_sample(t, dt, y, u, p, bp, held, t_good, view):
    """A sample before the sheet has begun: the board's wait
    (:func:`~sheetsteer.nips.board.wait_command`) on the controller's view ``y`` into
    the command ``u`` (out of line: it runs only until the begin)."""
    for i in range(len(MEASURED)):
        view[i] = y[MEASURED[i]]
    w = wait_command(t, dt, view, u, p, bp, held, t_good)
    u[0], u[1], u[2], u[3] = w[0], w[1], w[2], w[3]


@njit
def begin_plan(p, rp, x0, y0, phi0, elapsed, plan):
    """Plan the sheet at its begin into ``p`` (:func:`~sheetsteer.nips.begin.plan_at_begin`
    with a :class:`~.kernel_io.SheetPlan`; out of line: it runs once).  The Python loop
    calls it too, so that both loops plan with the same compiled kernel."""
    return plan_at_begin(p, rp, x0, y0, phi0, elapsed, plan.on, plan.lib, plan.fixed,
                         plan.budget, plan.U, plan.jac, plan.table, plan.out)


@njit
def draw_noise(rng, out):
    """One sample's N_NOISE standard normals from ``rng`` into ``out`` (noise_draws' row)."""
    for i in range(N_NOISE):
        out[i] = rng.standard_normal()


@njit
def work_size(delay_samples):
    """Length of the work block ``run`` needs."""
    return 10 * (N_STATE + 4) + 64 + N_WARM + (delay_samples + 1) * N_STATE


@njit
def run(job, edges, loop, hw, rng, rows, jumps, work, samples, ob, plan):
    """The loop, from ``job.x0`` to ``job.t_end`` (:mod:`sheetsteer.engines.compiled_loop`).

    Parameters: a :class:`~.kernel_io.RunSpec`, the :class:`~.kernel_io.Edges`, the
    :class:`~.kernel_io.LoopControl` and :class:`~.kernel_io.LoopHardware`, the sensors'
    noise generator ``rng``, where the rows and jumps go (:class:`~.kernel_io.RowBuffers`,
    :class:`~.kernel_io.JumpBuffers`), the work block (:func:`work_size`), the samples
    (one row per control period, :func:`record_sample`) and ``ob``: with
    ``hw.edge_sensing`` the controller reads the observer's estimate
    (:func:`~sheetsteer.engines.sensing.sense_and_estimate` on ``ob``, an
    :class:`~sheetsteer.engines.sensing.ObserverRun`, which it also records) and
    ``plan``, a :class:`~.kernel_io.SheetPlan`.
    The sheet begins at the first sample whose view (the measurement, or the observer's
    estimate) is a plausible pose, under edge sensing on the fly once the acquisition has
    handed over (:mod:`sheetsteer.nips.begin`; the board's wait before):
    :func:`~sheetsteer.nips.begin.begin_sheet` writes its reference into ``job.p`` (the
    run's own copy), as the C library's begin does, after the sheet's on-board plan from
    that view (:func:`begin_plan`, with ``plan.on``; else it only records the begin).
    Returns a :class:`~.kernel_io.KernelOut` with the :class:`~.kernel_io.LoopFigures`.
    """
    x0, mode0, t_end, p, spec = job.x0, job.mode0, job.t_end, job.p, job.spec
    e_src, e_dst, e_gid = edges.source, edges.target, edges.guard
    e_prio, e_dwell = edges.priority, edges.min_dwell
    period, n_ticks, n_sub = loop.period, loop.n_ticks, loop.n_sub
    max_chain, max_jumps = loop.max_chain, loop.max_jumps
    ap, sp, cp, compliant = hw.actuators, hw.sensors, hw.contact, hw.compliant
    edge_sensing = hw.edge_sensing
    record = rows.record
    jt, je, jx = jumps.t, jumps.edge, jumps.x_minus
    n = N_STATE
    n_edges = e_src.shape[0]
    r, b = p[0], p[1]
    # every work array lives in ``work``, which the caller owns (so it outlives every
    # borrowed view: a block allocated here would be freed after its last named use)
    if work.shape[0] < work_size(int(sp[P_DELAY])):
        raise ValueError("work block too small")
    wk = borrow(work)
    wk[:] = 0.0
    m4 = n + 4
    z, zs, k1 = wk[0:m4], wk[m4:2 * m4], wk[2 * m4:3 * m4]
    k2, k3, k4 = wk[3 * m4:4 * m4], wk[4 * m4:5 * m4], wk[5 * m4:6 * m4]
    o = 6 * m4
    y, x, frozen = wk[o:o + n], wk[o + n:o + 2 * n], wk[o + 2 * n:o + 3 * n]
    o = 10 * m4
    u_buf, dua, s_buf = wk[o:o + 4], wk[o + 4:o + 8], wk[o + 8:o + 12]
    u, u_try, sat = wk[o + 12:o + 16], wk[o + 16:o + 20], wk[o + 20:o + 24]
    fail = wk[o + 27:o + 29]  # [unused, worst balance ratio]
    fstate = wk[o + 29:o + 30]
    slip = wk[o + 30:o + 32]
    obs = wk[o + 32:o + 32 + N_RUNNING]
    nz = wk[o + 32 + N_RUNNING:o + 32 + N_RUNNING + N_NOISE]  # this sample's noise draws
    warm = wk[o + 64:o + 64 + N_WARM]  # the force balance's warm-start memory
    trig = warm[W_STEER:]  # its steering sin/cos memory (the rigid plant's too)
    hist = wk[o + 64 + N_WARM:].reshape((int(sp[P_DELAY]) + 1, n))
    warm[:] = np.nan
    z[:n] = x0
    p_b, spec_b = borrow(p), borrow(spec)
    noisy = sp[P_NOISE] > 0.0
    o_s = borrow(samples)
    max_slip_speed = 0.0
    singular = 0
    chain = np.empty(max_chain + 1, np.int64)
    status = Status.END_OF_TIME
    mode = mode0
    t_entry = 0.0
    j = 0
    n_j = 0
    t = 0.0
    t_fail = math.nan
    zeno_edge = -1
    sa = sb = 0.0
    acq = ob.arrays.acq
    # before the sheet begins: the board's wait (its screened view and the safe command)
    bp = job.bp
    held = np.zeros(len(MEASURED))
    t_good = np.zeros(len(MEASURED))
    view = np.zeros(len(MEASURED))
    held[N_POSE] = held[N_POSE + 1] = safe_wheel_speed(job.rp[RP_SPEED], r)
    begun = False
    t_begin = 0.0
    t_last = 0.0
    for k in range(n_ticks + 1):
        t = min(k * period, t_end)
        for i in range(n):
            x[i] = z[i]
        if noisy:  # drawn here, in noise_draws' order: no (n_ticks, 7) block per run
            draw_noise(rng, nz)
        if edge_sensing:  # the controller reads the observer's estimate
            sense_and_estimate(k, t, x, u, nz, ap, ob, y)
        else:
            measure_kernel(k, t, x, nz, sp, hist, frozen, fstate, y)
        # the sheet begins from the controller's view of its start, as a board's does,
        # on its own time (under edge sensing once the acquisition has fixed the pose;
        # until then the board's wait: nips.begin)
        if (not begun and not (edge_sensing and awaits_hand_over(acq, job.rp[RP_SPEED]))
                and pose_plausible(y[S.X], y[S.Y], y[S.PHI], p_b[P.B], bp[BP_SHEET_LENGTH],
                                   bp[BP_SHEET_WIDTH]) > 0.5):
            begin_plan(p_b, job.rp, y[S.X], y[S.Y], y[S.PHI], t, plan)
            begin_sheet(p_b, job.rp, y[S.X], y[S.Y], y[S.PHI], t)
            begun = True
            t_begin = t
        if not begun:
            wait_sample(t, t - t_last, y, u, p_b, bp, held, t_good, view)
            t_last = t
        else:
            ts = t - t_begin  # the sheet's own time
            # -- the controller on the sample: edges in order, lowest priority number wins
            n_c = 0
            m = mode
            for _it in range(max_chain + 1):
                best = -1
                for e in range(n_edges):
                    if e_src[e] != m or ts - t_entry < e_dwell[e]:
                        continue
                    if (guard_of_index(e_gid[e], ts, y, p_b) >= 0.0
                            and (best < 0 or e_prio[e] < e_prio[best])):
                        best = e
                if best < 0:
                    break
                chain[n_c] = best
                n_c += 1
                m = e_dst[best]
                t_entry = ts
            if n_c == max_chain + 1:  # Zeno: the row before the chain ends the run
                record_row(t, j, mode, x, p_b, spec_b, obs, rows, trig)
                status = Status.ZENO
                zeno_edge = chain[n_c - 1]
                break
            for c in range(n_c):
                e = chain[c]
                record_row(t, j, e_src[e], x, p_b, spec_b, obs, rows, trig)
                j += 1
                jt[n_j] = t
                je[n_j] = e
                for i in range(n):
                    jx[n_j, i] = x[i]
                n_j += 1
            mode = m
            if law(mode, ts, y, p_b, u_try):
                ok = True
                for i in range(4):
                    if not math.isfinite(u_try[i]):
                        ok = False
                if ok:
                    for i in range(4):
                        u[i] = u_try[i]
                else:
                    singular += 1
            else:
                singular += 1  # a singular matrix: hold the last command for this sample
        if record:
            record_sample(o_s, k, t, mode, y, u)
        record_row(t, j, mode, x, p_b, spec_b, obs, rows, trig)
        if n_j > max_jumps:
            status = Status.MAX_JUMPS
            break
        if k == n_ticks:
            break
        h = min(period, t_end - t)
        add_saturated(u, x, ap, h, sat)
        hs = h / n_sub
        for i_sub in range(n_sub):
            ti = t + i_sub * hs
            stage(ti, z, u, ap, cp, compliant, r, b, warm, s_buf, u_buf, dua, k1, fail)
            if i_sub == 0:  # the force balance at the sample itself: its slip
                sa = math.hypot(s_buf[0], s_buf[1])
                sb = math.hypot(s_buf[2], s_buf[3])
            for i in range(n + 4):
                zs[i] = z[i] + 0.5 * hs * k1[i]
            stage(ti + 0.5 * hs, zs, u, ap, cp, compliant, r, b, warm, s_buf, u_buf, dua, k2,
                  fail)
            for i in range(n + 4):
                zs[i] = z[i] + 0.5 * hs * k2[i]
            stage(ti + 0.5 * hs, zs, u, ap, cp, compliant, r, b, warm, s_buf, u_buf, dua, k3,
                  fail)
            for i in range(n + 4):
                zs[i] = z[i] + hs * k3[i]
            stage(ti + hs, zs, u, ap, cp, compliant, r, b, warm, s_buf, u_buf, dua, k4, fail)
            for i in range(n + 4):
                z[i] = z[i] + (hs / 6.0) * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            apply_stops(z, ap)
        if compliant:  # slip at the contacts, sampled each period
            slip[0] += sa * h
            slip[1] += sb * h
            max_slip_speed = max(max_slip_speed, max(sa, sb))
        if compliant and not fail[1] <= BALANCE_FAIL_RATIO:
            status = Status.SOLVER_FAILURE
            t_fail = t
            break
        finite = True
        for i in range(n + 4):
            if not math.isfinite(z[i]):
                finite = False
        if not finite:
            status = Status.NAN_STATE
            t_fail = t + h
            break
    # close the last hybrid-time interval
    obs[Running.TIME_Q1 + int(obs[Running.SPAN_MODE])] += (obs[Running.LAST_T]
                                                           - obs[Running.SPAN_T])
    t_reg = obs[Running.T_REGISTERED] if obs[Running.PENDING_UNREGISTERED] < 0.5 else -1.0
    figures = LoopFigures(singular, sat[0], sat[1], sat[2], sat[3], slip[0], slip[1],
                          max_slip_speed, t_reg, fail[1], t_fail, zeno_edge)
    return KernelOut(x.copy(), mode, obs[Running.LAST_T],
                     row_metrics(obs, obs[Running.TIME_Q1:], n_j, status), figures)
