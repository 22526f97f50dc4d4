"""One control sample of ``sensing = "edges"``: the readings, the observer, the acquisition.

:func:`observer_tick` runs once per control period T on the arrays of an
:class:`~sheetsteer.estimation.params.ObserverArrays` and the packed parameters
(:class:`~sheetsteer.estimation.params.PackedObserver`):

1. the prediction over the period (:func:`~sheetsteer.estimation.ekf.ekf_predict`, shared by
   both observer kinds);
2. the sample's readings from the true plant states at the period's ends: the edge
   sensors (:func:`~sheetsteer.sensing.edge_sensors.edge_readings`), the wheel and
   steering encoders (:func:`encoder_readings`, and the speed readings of
   :mod:`sheetsteer.sensing.encoders`);
3. the edge-fault monitor (:mod:`sheetsteer.estimation.edge_faults`), which decides which
   edge readings the observer takes;
4. the corrections: by the acquisition while the pose is not yet fixed, then by the
   extended Kalman filter (:mod:`sheetsteer.estimation.ekf`) or the extended Luenberger
   observer (:mod:`sheetsteer.estimation.luenberger`).

**Acquisition.**  From the first sample until the readings fix the pose, the
edge readings do not go through the linearized update: the pose and its
covariance come from a batch Gauss-Newton solve over every reading so far in the
odometry frame, re-linearized each time, with a sensor that sees no edge bounding
its crossing to one end of its view (:mod:`sheetsteer.estimation.acquisition`).  The
filter takes over when the batch's sigmas are within ``obs_acquire_handover_mm``
and ``obs_acquire_handover_deg`` (with three sensors in view: at the first
sample).  Ten rejected readings of one sensor in a row start an acquisition again.

**Encoder speeds.**  The wheel encoders hand the filter their counts
(``encoder_speed = "counts"``, the default), or a speed instead: counted over a window,
or timed between count edges (:mod:`sheetsteer.sensing.encoders`).  A speed reading is
the mean speed over an interval that ends at or before the sample, so it lags (half its
window for a windowed speed: 2.5 ms for 5 ms, which, fed straight to the controller,
destabilises the 2000/s q3 servo).  The filter predicts each reading at its age from the
accelerations it predicted period by period (:func:`speed_updates`), so its own speed has
no such lag.

The kernels are plain-float ``@jitable`` functions on arrays the caller owns.
"""

from __future__ import annotations

import math

from sheetsteer.estimation import acquisition, edge_faults, luenberger
from sheetsteer.estimation.acquisition import (
    A_DPHI,
    A_DX,
    A_DY,
    A_ON,
    A_QPHI,
    A_QPOS,
    A_T,
    A_VIEW,
)
from sheetsteer.estimation.edge_faults import FM_BASE, M_USE
from sheetsteer.estimation.ekf import (
    creep_row,
    ekf_correct,
    ekf_predict,
    filter_twist,
    scalar_update,
)
from sheetsteer.estimation.params import (
    C_PHI,
    C_X,
    C_Y,
    LUENBERGER,
    N_REACQUIRED,
    N_USED,
    REJECT_RUN,
)
from sheetsteer.estimation.raw import count_angle
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import N_EDGE, EdgeReadings, edge_readings, edge_view
from sheetsteer.sensing.encoders import (
    COUNTS,
    H_T,
    W_BASE,
    W_HELD,
    W_PER,
    W_RQ,
    W_STOP,
    W_T1,
    W_T2,
    W_VALID,
    W_Z,
    record_acceleration,
    speed_prediction,
    speed_readings,
    speed_variance,
)
from sheetsteer.sensing.measurement import quantize


@jitable(refcount=False)
def encoder_readings(x, noise_k, op, out):
    """What the encoders give at the true state x: the wheel angles at the centre of
    their count, and the steering angles (noise ``noise_k[5:7]``, then quantized)."""
    q = op.q_theta
    out[0] = count_angle(math.floor(x[S.THETA1] / q), q)
    out[1] = count_angle(math.floor(x[S.THETA2] / q), q)
    out[2] = quantize(x[S.PHI1] + op.s_steer * noise_k[5], op.q_steer_enc)
    out[3] = quantize(x[S.PHI2] + op.s_steer * noise_k[6], op.q_steer_enc)


@jitable(refcount=False)
def correct(ob, rd, ep, op, edges, dt, e):
    """The sample's corrections by the observer's kind (``op.kind``) on the arrays ``ob``
    (:class:`~sheetsteer.estimation.params.ObserverArrays`) with the edge readings ``rd``
    (the ones the observer takes: ``rd.valid``): :func:`~sheetsteer.estimation.ekf.ekf_correct`,
    or the extended Luenberger observer's designed gains
    (:func:`~sheetsteer.estimation.luenberger.encoder_correct`, then
    :func:`~sheetsteer.estimation.luenberger.edge_correct`; the prediction's work block
    serves as work space but for its last row, the period's modelled creep,
    :func:`~sheetsteer.estimation.ekf.held_creep`, ``e``).  ``edges`` False: the encoders
    only (while acquiring); ``dt`` [s] is the period the encoders were read over."""
    w = ob.w
    if op.kind != LUENBERGER:
        ekf_correct(ob.xh, ob.p, ob.enc, rd, ep, op, ob.ph, ob.hrow, ob.stats, e, edges)
        return
    luenberger.encoder_correct(ob.xh, ob.p, ob.enc, op, dt, ob.hrow, w[0], ob.ph)
    if edges:
        luenberger.edge_correct(ob.xh, ob.p, rd, ep, filter_twist(ob.xh, op.r, op.b, e), op,
                                ob.stats, w)


@jitable(refcount=False)
def acquire_tick(t, ob, rd, ep, op, e):
    """One sample of the acquisition (:mod:`sheetsteer.estimation.acquisition`) on the
    arrays ``ob`` with the edge readings ``rd`` it takes.

    The odometry pose is the (predicted) estimate with the current D taken out,
    o = xh * D^-1; each edge reading that came joins the batch at o moved back by its
    age; the batch (its readings de-weighted by the pose's random walk,
    ``obs_pose_sigma_mm_s`` and ``obs_phi_sigma_deg_s``, over their age) is re-solved
    and the estimate's pose and its covariance become the batch's (uncorrelated with
    the wheel states, which the encoders keep).  Once the
    batch's sigmas are within the hand-over bounds the filter takes over.  ``ob.wv`` and
    ``ob.wm`` are work space.  The odometry is the filter's prediction, with
    the modelled creep ``e`` and the creep states where held (the compliant plant).
    """
    xh, p, acq, stats = ob.xh, ob.p, ob.acq, ob.stats
    r, b = op.r, op.b
    ix, iy, iphi = acquisition.inverse(acq[A_DX], acq[A_DY], acq[A_DPHI])
    ox, oy, ophi = acquisition.compose(xh[S.X], xh[S.Y], xh[S.PHI], ix, iy, iphi)
    tw = gen.sheet_twist(ox, oy, ophi, xh[S.THETA1_DOT], xh[S.THETA2_DOT], xh[S.PHI1],
                         xh[S.PHI2], r, b)
    if xh.shape[0] > N_STATE:
        tw = (tw[0] + e[0] + xh[C_X], tw[1] + e[1] + xh[C_Y], tw[2] + e[2] + xh[C_PHI])
    along = ep.along[0]  # the side sensors' half-length along their edge: L/2
    acq[A_T], acq[A_QPOS], acq[A_QPHI] = t, op.q_pos, op.q_phi
    for i in range(N_EDGE):
        if rd.valid[i] <= 0.0:
            continue
        tau = rd.tau[i]
        acquisition.push(acq, ob.abuf, i, rd.value[i], rd.nscan[i] / op.r_edge_scan,
                         ox - tau * tw[0], oy - tau * tw[1], ophi - tau * tw[2], t - tau,
                         op.bin, along)
        stats[N_USED] += 1.0
    acquisition.set_bounds(acq, ep, rd.valid, ox, oy, ophi, 2.0 / op.r_edge_scan)
    wv, wm = ob.wv, ob.wm
    nmat, cov = wm[0:3, 0:3], wm[3:6, 3:6]
    g, step, pose = wv[0:3], wv[3:6], wv[6:9]
    acquisition.solve(acq, ob.abuf, ep, int(op.iterations), nmat, g, step)
    acquisition.pose_and_covariance(acq, ox, oy, ophi, pose, cov)
    xh[S.X], xh[S.Y], xh[S.PHI] = pose[0], pose[1], pose[2]
    for i in range(3):
        for j in range(p.shape[0]):  # the wheels' and the creep's
            p[i, j] = 0.0
            p[j, i] = 0.0
    for i in range(3):
        for j in range(3):
            p[i, j] = cov[i, j]
    hand = op.handover_pos ** 2
    if cov[0, 0] <= hand and cov[1, 1] <= hand and cov[2, 2] <= op.handover_phi ** 2:
        acq[A_ON] = 0.0
        for i in range(N_EDGE):
            stats[REJECT_RUN + i] = 0.0


@jitable(refcount=False)
def observer_tick(k, t_prev, t, x_prev, x, u_held, edge_noise_k, state_noise_k, ep, op, ap,
                  ob):
    """One control sample of ``sensing = "edges"`` (module doc) on the arrays ``ob``
    (:class:`~sheetsteer.estimation.params.ObserverArrays`): the sample's readings
    (:func:`sample_readings`), then the observer's update on them (:func:`observe`).

    Predict over (t_prev, t] [s] under the held command ``u_held`` (not at k = 0), make
    the sample's readings from the true plant states ``x_prev`` and ``x`` at t_prev and t
    (with the standard normals ``edge_noise_k``, (N_EDGE, scans), and ``state_noise_k``,
    the sample's row of :func:`~sheetsteer.sensing.measurement.noise_draws`) into
    ``ob.readings`` and ``ob.enc``, and correct with them: by the acquisition
    (:func:`acquire_tick`, from k = 0 until the pose is observable), then by the
    observer.  The estimate is left in ``ob.xh``.  ``ep`` is the
    :class:`~sheetsteer.sensing.edge_sensors.EdgeTable`, ``op`` the
    :class:`~sheetsteer.estimation.params.PackedObserver`, ``ap`` the packed actuators
    (:func:`~sheetsteer.model.actuators.pack_actuators`)."""
    sample_readings(k, t_prev, t, x_prev, x, edge_noise_k, state_noise_k, ep, op, ob)
    observe(k, t_prev, t, u_held, ep, op, ap, ob)


@jitable(refcount=False)
def sample_readings(k, t_prev, t, x_prev, x, edge_noise_k, state_noise_k, ep, op, ob):
    """The raw readings of sample k at time t [s] from the true plant states ``x_prev``
    and ``x`` at t_prev and t: what a rig's sensors hand the observer.  The edge readings
    into ``ob.readings`` (:func:`~sheetsteer.sensing.edge_sensors.edge_readings`), what
    each edge sensor's view shows (covered or clear,
    :func:`~sheetsteer.sensing.edge_sensors.edge_view`) into ``ob.acq[A_VIEW:]``, the
    encoders into ``ob.enc`` (:func:`encoder_readings`; the speed readings of
    :func:`~sheetsteer.sensing.encoders.speed_readings` under a speed mode, which also
    latch the counts into ``ob.ehist``).  Nothing here reads the estimate."""
    enc = ob.enc
    mode = int(op.enc_mode)
    if mode != COUNTS:
        speed_readings(k, t_prev, t, x_prev, x, mode, int(op.window_n), op.period,
                       op.timer_hz, op.q_theta, enc, ob.ehist)
    edge_readings(k, t_prev, t, x_prev, x, edge_noise_k, ep, ob.readings)
    for i in range(N_EDGE):
        ob.acq[A_VIEW + i] = edge_view(ep, i, t, x[S.X], x[S.Y], x[S.PHI])
    encoder_readings(x, state_noise_k, op, enc)


@jitable(refcount=False)
def observe(k, t_prev, t, u_held, ep, op, ap, ob):
    """The observer's update of sample k at time t [s] on the readings already in ``ob``
    (:func:`sample_readings`, or a rig's: ``ob.readings``, ``ob.enc``, the views in
    ``ob.acq[A_VIEW:]``): the prediction over (t_prev, t] under ``u_held``, the fault
    monitor, the acquisition or the observer's corrections (:func:`observer_tick`)."""
    xh, p, w, stats, acq = ob.xh, ob.p, ob.w, ob.stats, ob.acq
    rd = ob.readings
    a1 = a2 = 0.0
    fm = stats[FM_BASE:]  # the sensor fault monitor (estimation.edge_faults)
    use = fm[M_USE:M_USE + N_EDGE]  # the readings the observer takes
    taken = EdgeReadings(rd.value, use, rd.tau, rd.nscan, rd.held)
    faults = op.f_on > 0.0
    dt = t - t_prev if k > 0 and t > t_prev else op.period
    if k > 0:
        v1, v2 = xh[S.THETA1_DOT], xh[S.THETA2_DOT]
        edge_faults.before_prediction(fm, xh)
        ekf_predict(xh, p, u_held, t - t_prev, ap, op, w)
        h = t - t_prev
        if xh.shape[0] > N_STATE:  # o moves without the creep states' share (the modelled
            # creep, the contact model's at the encoders' wheel speeds, stays)
            edge_faults.after_prediction(fm, xh, h * xh[C_X], h * xh[C_Y], h * xh[C_PHI])
        else:
            edge_faults.after_prediction(fm, xh, 0.0, 0.0, 0.0)
        a1 = (xh[S.THETA1_DOT] - v1) / (t - t_prev)  # the acceleration the filter believes
        a2 = (xh[S.THETA2_DOT] - v2) / (t - t_prev)
    mode = int(op.enc_mode)
    if mode != COUNTS:
        record_acceleration(ob.ehist, k, a1, a2)
        ob.ehist[k % ob.ehist.shape[0], H_T] = t  # the sample's time (as speed_readings)
    compliant = xh.shape[0] > N_STATE
    e = w[creep_row(w), 0:3]  # held_creep(w): the modelled creep of this period (zero when
    # rigid)
    new = edge_faults.monitor(fm, ep, rd, t, dt, xh, p, filter_twist(xh, op.r, op.b, e), op,
                              compliant)
    for i in range(N_EDGE):  # a sensor isolated now: its drag on the pose goes back out
        if new & (1 << i) and acq[A_ON] <= 0.0:
            edge_faults.realign(fm, ep, i, xh, op.l_skew)
    for i in range(N_EDGE):  # covered or clear, where no edge is read (an isolated sensor:
        # unknown)
        if rd.valid[i] > 0.0 or edge_faults.isolated(fm, i):
            acq[A_VIEW + i] = 0.0
    if mode != COUNTS:  # linear in the state: their place among the updates is immaterial
        speed_updates(ob, k, t, op, dt)
    if k == 0:
        acquisition.start(acq, p[S.X, S.X], p[S.Y, S.Y], p[S.PHI, S.PHI])
    if compliant:  # while a sensor is out the others cannot tell the creep along its
        # direction from the pose: the creep states are held at zero (the contact model's
        # creep stays, and stops with the sheet) and, in the filter, taken as known, so no
        # innovation goes into them nor, by their correlations, along the unseen direction
        if edge_faults.any_isolated(fm):
            edge_faults.hold_no_creep(xh, N_STATE)
            if op.kind != LUENBERGER:  # the filter's gains read it (the designed ones not)
                edge_faults.freeze_creep(p, N_STATE)
        else:
            edge_faults.keep_creep(fm, xh, N_STATE, t, op.f_window)
    if acq[A_ON] > 0.0:
        for i in range(N_EDGE):  # a sensor isolated now leaves the batch
            if new & (1 << i):
                acquisition.drop_sensor(acq, ob.abuf, i)
        correct(ob, taken, ep, op, False, dt, e)
        acquire_tick(t, ob, taken, ep, op, e)
        if acq[A_ON] <= 0.0 and fm[edge_faults.M_SYNC] <= 0.0:
            edge_faults.synchronize(fm, xh)  # the first hand-over: the odometry starts
        return
    correct(ob, taken, ep, op, True, dt, e)
    worst = 0.0
    iw = 0
    for i in range(N_EDGE):
        if stats[REJECT_RUN + i] > worst:
            worst, iw = stats[REJECT_RUN + i], i
    if worst >= op.reacquire:
        if edge_faults.suspected(fm, iw, t, op.f_suspect, faults, op.f_window):
            stats[REJECT_RUN + iw] = 0.0  # the sensor is at fault, not the filter: it is isolated
            edge_faults.realign(fm, ep, iw, xh, op.l_skew)
            if compliant:
                edge_faults.restore_creep(fm, xh, N_STATE)
            return
        # locked onto a wrong pose: acquire it again from here
        # x keeps its own variance while the lead edge is unseen: the side edges do not
        # observe it, and a wide x would wander off with the side readings
        px = op.p0_pos if use[N_EDGE - 1] > 0.0 else p[S.X, S.X]
        acquisition.start(acq, px, op.p0_pos, op.p0_phi)
        acquire_tick(t, ob, taken, ep, op, e)
        for i in range(N_EDGE):
            stats[REJECT_RUN + i] = 0.0
        stats[N_REACQUIRED] += 1.0


@jitable(refcount=False)
def speed_updates(ob, k, t, op, dt):
    """The wheel-speed readings that came (and the edge timing's standstill bound), each
    predicted over the interval it averages
    (:func:`~sheetsteer.sensing.encoders.speed_prediction`); at k = 0 a wheel without a
    reading holds the filter's speed for the controller's raw view.  The extended
    Luenberger observer corrects with the gain
    :func:`~sheetsteer.estimation.luenberger.first_order_gain` of ``luen_wheel_rad_s`` over
    ``dt`` [s] (the first row of ``ob.w``: work space)."""
    xh, p, enc, hrow, ph = ob.xh, ob.p, ob.enc, ob.hrow, ob.ph
    lvec = ob.w[0]
    for i in range(xh.shape[0]):
        hrow[i] = 0.0
    for wh in range(2):
        o = W_BASE + wh * W_PER
        ix = S.THETA1_DOT + wh
        bound = enc[o + W_VALID] > 0.0 and enc[o + W_STOP] > 0.0  # since the last edge
        if bound and op.kind == LUENBERGER:
            continue  # fixed gains cannot weigh a bound by its variance
        if enc[o + W_VALID] > 0.0 or enc[o + W_STOP] > 0.0:
            t1, t2 = enc[o + W_T1], enc[o + W_T2]
            pred = speed_prediction(xh, ob.ehist, k, wh, t, t1, t2)
            z = enc[o + W_Z] if enc[o + W_VALID] > 0.0 else 0.0  # standstill: within +-q/W
            if math.isfinite(pred):
                hrow[ix] = 1.0
                rv = speed_variance(enc[o + W_RQ], op.q_acc, t, t1, t2)
                if op.kind == LUENBERGER:
                    for i in range(xh.shape[0]):
                        lvec[i] = 0.0
                    lvec[ix] = luenberger.first_order_gain(op.l_wheel, dt)
                    luenberger.gain_update(xh, p, hrow, lvec, z - pred, rv, ph)
                else:
                    scalar_update(xh, p, hrow, z - pred, rv, 0.0, ph)
                hrow[ix] = 0.0
        elif k == 0:
            enc[o + W_HELD] = xh[ix]


@jitable(refcount=False)
def controller_view(xh, enc, op, y):
    """What the controller reads: the estimate, with the encoders' last speed readings in
    place of the filter's wheel speeds under ``obs_raw_speed``."""
    for i in range(N_STATE):  # the plant state (not the creep twist)
        y[i] = xh[i]
    if op.raw_speed > 0.0:
        y[S.THETA1_DOT] = enc[W_BASE + W_HELD]
        y[S.THETA2_DOT] = enc[W_BASE + W_PER + W_HELD]
