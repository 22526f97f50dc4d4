"""The extended Kalman filter of the sheet and the wheels: its prediction and its updates.

The filter estimates the whole plant state of :mod:`sheetsteer.model.state`
(x, y, phi, both wheel angles, both wheel speeds, both steering angles), so
that its estimate is exactly what the controller reads under ``sensing = "ideal"``.
Once per control period T (:func:`~sheetsteer.estimation.observer.observer_tick` runs
these in order):

1. **Prediction** by odometry (:func:`ekf_predict`): the held command (clamped to the
   actuator limits the controller knows) drives the wheel speeds and steering; the pose
   follows the nonholonomic kinematics eqs. (17)-(19) (the generated
   :func:`~sheetsteer.model._generated.sheet_twist`), integrated by RK4 over T; on the
   compliant plant plus the creep of the plant's contact model (:func:`model_creep`)
   and the filter's creep states.
   The covariance goes through F = I + T A(x), with A the Jacobian of the plant
   flow; its pose rows are the generated
   :func:`~sheetsteer.model._generated.twist_jacobian`, derived symbolically in
   :func:`sheetsteer.model.symbolic.twist_jacobian`.  The process noise Q is white
   noise on the wheel accelerations, the steering rates and the pose rates (the
   slip and the lags the model leaves out), times T.
2. **Updates** (:func:`ekf_correct`), one scalar reading at a time (no matrix inverse):
   the wheel encoder counts (the angle, to the centre of its count; variance q^2/12), the
   steering encoders, and every edge reading that came (its valid flag set),
   with the derived Jacobians of the edge crossings
   (:mod:`sheetsteer.sensing.edge_sensors`).  An edge reading is ``tau`` old (its
   scans' mean age): the filter predicts it as h(x) - tau H x_dot.  A reading
   whose innovation lies beyond ``obs_gate_sigma`` standard deviations is
   rejected (a biased or stuck sensor).
3. While no edge reading comes, the pose is dead-reckoned and its covariance
   grows with Q: the filter never pretends to see.

The prediction and the creep model serve the extended Luenberger observer too
(:mod:`sheetsteer.estimation.luenberger`).  ``op`` is the
:class:`~sheetsteer.estimation.params.PackedObserver`.

The kernels are plain-float ``@jitable`` functions on arrays the caller owns.
"""

from __future__ import annotations

import numpy as np

from sheetsteer.estimation.params import (
    C_PHI,
    C_X,
    C_Y,
    N_REJECTED,
    N_USED,
    NIS_SUM,
    REJECT_RUN,
)
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model import compliance
from sheetsteer.model.actuators import apply_stops, clamp_command
from sheetsteer.model.numeric import plant_rates_into
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import N_EDGE, predicted_reading
from sheetsteer.sensing.encoders import COUNTS


@jitable(refcount=False)
def creep_row(w):
    """The row of the work block ``w`` (:func:`~sheetsteer.estimation.params.work_rows`)
    whose first three entries hold the modelled creep twist e (:func:`held_creep`)."""
    return w.shape[0] - 1


@jitable
def held_creep(w):
    """The modelled creep twist e (3) of the period, in the last row of the work block
    (:func:`~sheetsteer.estimation.params.work_rows`): set by :func:`ekf_predict`, read by
    the corrections, and the next period's warm start.  The kernels, which borrow their
    arrays (``refcount=False``: :mod:`sheetsteer.jit`) and so return none, take the same
    view in place, ``w[creep_row(w), 0:3]``."""
    return w[creep_row(w), 0:3]


@jitable(refcount=False)
def model_creep(xs, op, e, tw, s):
    """The creep twist the filter's contact model gives at xs, into ``e`` (3): the
    compliant plant's force balance (:func:`~sheetsteer.model.compliance.compliant_solve`,
    the plant's own equations, with the nominal contact of ``op``) minus the rigid twist
    (eqs. 17-19).  In steady motion it is the drag's creep, -D / (2 c_long) along the
    motion; while the nips steer, the lateral creep of their mismatch.  ``e`` on entry is
    the warm start (the last period's); a balance that does not converge leaves it, and
    without a contact model (``pack_observer`` without ``contact``) it stays as it is
    (zero: the creep states then carry the whole creep).  ``tw`` (3) and ``s`` (4) are
    work space."""
    if not op.c_long > 0.0:
        return
    r, b = op.r, op.b
    rig = gen.sheet_twist(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                          xs[S.PHI1], xs[S.PHI2], r, b)
    for i in range(3):
        tw[i] = rig[i] + e[i]
    ratio = compliance.compliant_solve(xs, r, b, op.c_long, op.c_lat, op.c_lim,
                                       op.c_lim, op.drag, op.rot, tw, s)
    if ratio <= compliance.BALANCE_FAIL_RATIO:  # False for NaN
        for i in range(3):
            e[i] = tw[i] - rig[i]


@jitable(refcount=False)
def filter_twist(xs, r, b, e):
    """The sheet twist the filter believes: the generated rigid twist (eqs. 17-19), plus,
    where the filter holds the creep (the compliant plant), the modelled creep ``e``
    (:func:`model_creep`, held over the period) and the creep states."""
    tw = gen.sheet_twist(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                         xs[S.PHI1], xs[S.PHI2], r, b)
    if xs.shape[0] > N_STATE:
        return (tw[0] + e[0] + xs[C_X], tw[1] + e[1] + xs[C_Y], tw[2] + e[2] + xs[C_PHI])
    return (tw[0], tw[1], tw[2])


@jitable(refcount=False)
def flow_into(xs, u, r, b, e, dx):
    """The filter's flow f(x) + B u (plain floats) into dx: the rigid plant's (the generated
    twist), the pose moved on by the modelled creep ``e`` and the creep states, which
    themselves stay (a random walk)."""
    plant_rates_into(xs, u, filter_twist(xs, r, b, e), dx)
    for i in range(N_STATE, xs.shape[0]):
        dx[i] = 0.0


@jitable
def slip_estimate(xs, op):
    """The slip velocities (s_A, s_B) [mm/s] the filter's state implies: s_k = J_k tw - w_k
    with the plant's contact Jacobian and wheel surface velocities (the generated
    ``contact_jacobian``, ``wheel_surface_velocity``: the compliant plant's definition,
    :mod:`sheetsteer.model.compliance`) and the filter's twist (rigid + modelled creep at
    xs + creep states)."""
    r, b = op.r, op.b
    args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
            xs[S.PHI2], r, b)
    J = gen.contact_jacobian(*args)
    w = gen.wheel_surface_velocity(*args)
    e = np.zeros(3)
    if xs.shape[0] > N_STATE:
        model_creep(xs, op, e, np.empty(3), np.empty(4))
    tw = filter_twist(xs, r, b, e)
    out = np.empty(4)
    for i in range(4):
        out[i] = J[3 * i] * tw[0] + J[3 * i + 1] * tw[1] + J[3 * i + 2] * tw[2] - w[i]
    return out


@jitable(refcount=False)
def flow_jacobian_into(xs, r, b, a):
    """A = d(f + B u)/dx into ``a``: the generated twist Jacobian, the wheel chain, and the
    creep twist's identity into the pose rows (compliant plant)."""
    nf = xs.shape[0]
    for i in range(nf):
        for j in range(nf):
            a[i, j] = 0.0
    for i in range(N_STATE, nf):
        a[i - N_STATE, i] = 1.0
    jt = gen.twist_jacobian(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                            xs[S.PHI1], xs[S.PHI2], r, b)
    cols = (S.X, S.Y, S.PHI, S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2)
    for i in range(3):
        for c in range(7):
            a[i, cols[c]] = jt[7 * i + c]
    a[S.THETA1, S.THETA1_DOT] = 1.0
    a[S.THETA2, S.THETA2_DOT] = 1.0


@jitable(refcount=False)
def ekf_predict(xh, p, u_cmd, h, ap, op, w):
    """Prediction over h [s] under the held command ``u_cmd`` (in place on xh, p).

    ``w`` is a (:func:`work_rows` (n), n) work block (n the filter's size; its last row
    keeps the modelled creep across periods, :func:`held_creep`).  The mean: RK4 of the
    rigid plant (with, where held, the modelled creep at the period's start,
    :func:`model_creep`, and the creep states) under the command clamped as the
    actuators clamp it, then the hard stops; the covariance: F P F^T + Q with
    F = I + h A(xh).
    """
    nf = xh.shape[0]
    r, b = op.r, op.b
    u = w[0, :4]
    clamp_command(u_cmd, ap, u)
    k1, k2, k3, k4, xs = w[1], w[2], w[3], w[4], w[5]
    e = w[creep_row(w), 0:3]  # held_creep(w)
    if nf > N_STATE:  # the creep over the period (k1 is work space until RK4 fills it)
        model_creep(xh, op, e, k1[0:3], k1[3:7])
    a = w[6:6 + nf]
    fp = w[6 + nf:6 + 2 * nf]
    flow_jacobian_into(xh, r, b, a)  # A at the start of the period
    flow_into(xh, u, r, b, e, k1)
    for i in range(nf):
        xs[i] = xh[i] + 0.5 * h * k1[i]
    flow_into(xs, u, r, b, e, k2)
    for i in range(nf):
        xs[i] = xh[i] + 0.5 * h * k2[i]
    flow_into(xs, u, r, b, e, k3)
    for i in range(nf):
        xs[i] = xh[i] + h * k3[i]
    flow_into(xs, u, r, b, e, k4)
    for i in range(nf):
        xh[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    apply_stops(xh, ap)
    # F P F^T with F = I + h A:  FP = P + h A P, then (FP) F^T = FP + h FP A^T, each sum
    # over m in order, skipping the zeros of A (most of it: only the pose and wheel-angle
    # rows have any), which add nothing
    for i in range(nf):
        for j in range(nf):
            fp[i, j] = p[i, j]
        for m in range(nf):
            if a[i, m] != 0.0:
                c = h * a[i, m]
                for j in range(nf):
                    fp[i, j] += c * p[m, j]
    for i in range(nf):
        for j in range(nf):
            p[i, j] = fp[i, j]
    for j in range(nf):
        for m in range(nf):
            if a[j, m] != 0.0:
                for i in range(nf):
                    p[i, j] += h * fp[i, m] * a[j, m]
    p[S.X, S.X] += op.q_pos * h
    p[S.Y, S.Y] += op.q_pos * h
    p[S.PHI, S.PHI] += op.q_phi * h
    p[S.THETA1_DOT, S.THETA1_DOT] += op.q_acc * h
    p[S.THETA2_DOT, S.THETA2_DOT] += op.q_acc * h
    p[S.PHI1, S.PHI1] += op.q_steer * h
    p[S.PHI2, S.PHI2] += op.q_steer * h
    if nf > N_STATE:
        p[C_X, C_X] += op.q_creep * h
        p[C_Y, C_Y] += op.q_creep * h
        p[C_PHI, C_PHI] += op.q_creep_phi * h


@jitable(refcount=False)
def innovation_variance(p, hrow, rvar, ph):
    """A scalar reading's innovation variance h P h^T + ``rvar`` (``hrow`` h), with P h^T
    into ``ph``.  The sums skip the columns outside h's nonzero span (one column for an
    encoder, three for an edge), whose terms are zeros."""
    n = ph.shape[0]
    lo = n
    hi = 0
    for j in range(n):
        if hrow[j] != 0.0:
            if j < lo:
                lo = j
            hi = j + 1
    for i in range(n):
        s = 0.0
        for j in range(lo, hi):
            s += p[i, j] * hrow[j]
        ph[i] = s
    s_var = rvar
    for i in range(lo, hi):
        s_var += hrow[i] * ph[i]
    return s_var


@jitable(refcount=False)
def scalar_update(xh, p, hrow, innov, rvar, gate, ph):
    """One scalar reading: innovation ``innov``, H row ``hrow`` (9), variance ``rvar``.

    Returns the innovation's normalized square (NIS), or -1 when the gate rejects
    it (``gate`` > 0 and NIS > gate^2).  ``ph`` is a 9-vector of work space.  P leaves
    exactly symmetric: each pair (i, j), (j, i) takes the mean of its two updated
    entries (against the rounding of the prediction's, which is not symmetric term by
    term), one division per pair.
    """
    s_var = innovation_variance(p, hrow, rvar, ph)  # ph = P H^T
    nis = innov * innov / s_var
    if gate > 0.0 and nis > gate * gate:
        return -1.0
    n = xh.shape[0]
    for i in range(n):
        xh[i] += ph[i] / s_var * innov
    for i in range(n):
        p[i, i] -= ph[i] * ph[i] / s_var
        for j in range(i + 1, n):
            d = ph[i] * ph[j] / s_var
            m = 0.5 * ((p[i, j] - d) + (p[j, i] - d))
            p[i, j] = m
            p[j, i] = m
    return nis


@jitable(refcount=False)
def ekf_correct(xh, p, enc, rd, ep, op, ph, hrow, stats, e, edges=True):
    """All of one sample's readings, in order: the encoders ``enc[0:4]``, then the edge
    readings of ``rd`` (:class:`~sheetsteer.sensing.edge_sensors.EdgeReadings`) whose flag
    ``rd.valid`` is set, each gated at ``op.gate`` (``edges`` False: the encoders only,
    while acquiring).  ``stats``: see :data:`~sheetsteer.estimation.params.N_STATS`; ``e``
    the modelled creep of the period (:func:`model_creep`)."""
    for i in range(xh.shape[0]):
        hrow[i] = 0.0
    idx = (S.THETA1, S.THETA2, S.PHI1, S.PHI2)
    for m in range(4):
        if m < 2 and op.enc_mode != COUNTS:
            continue  # the interface hands a speed, not the counts
        ix = idx[m]
        hrow[ix] = 1.0
        rv = op.r_theta if m < 2 else op.r_steer
        scalar_update(xh, p, hrow, enc[m] - xh[ix], rv, 0.0, ph)
        hrow[ix] = 0.0
    if not edges:
        return
    r, b = op.r, op.b
    tw = filter_twist(xh, r, b, e)
    for i in range(N_EDGE):
        if rd.valid[i] <= 0.0:
            continue
        pred, jac = predicted_reading(ep, i, xh[S.X], xh[S.Y], xh[S.PHI], tw, rd.tau[i])
        hrow[S.X], hrow[S.Y], hrow[S.PHI] = jac[0], jac[1], jac[2]
        nis = scalar_update(xh, p, hrow, rd.value[i] - pred, op.r_edge_scan / rd.nscan[i],
                            op.gate, ph)
        if nis < 0.0:
            stats[N_REJECTED] += 1.0
            stats[REJECT_RUN + i] += 1.0
        else:
            stats[N_USED] += 1.0
            stats[NIS_SUM] += nis
            stats[REJECT_RUN + i] = 0.0
    hrow[S.X], hrow[S.Y], hrow[S.PHI] = 0.0, 0.0, 0.0
