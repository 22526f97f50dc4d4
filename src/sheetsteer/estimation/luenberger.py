"""An extended Luenberger observer: the second observer kind of ``sensing = "edges"``.

``observer = "luenberger"`` (:class:`~sheetsteer.estimation.params.ObserverParams`) runs
this in place of the extended Kalman filter's updates; everything else of the tick
(:func:`~sheetsteer.estimation.observer.observer_tick`) is shared: the readings, the
acquisition, the gate and the re-acquisition.  The group that wrote the paper observed
this mechanism with an extended Luenberger observer (Ergueta et al., IFAC 2008); the
design here is derived for the sensors of :mod:`sheetsteer.sensing.edge_sensors`.

**Prediction** is the filter's: odometry through the nonholonomic kinematics (the
generated twist, eqs. (17)-(19)) under the held, clamped command, by RK4 over the
period (:func:`~sheetsteer.estimation.ekf.ekf_predict`, not a copy).

**Corrections** are x+ = x- + L (z - h(x-)), with the same h and the same derived
Jacobians H as the filter's (an edge reading predicted at its age tau as
h(x) - tau H x_dot), and gains L *designed* by pole placement, never propagated:

* *Wheel counts.*  Per wheel the error of (theta, theta_dot) is a double integrator
  (the command is known): e+ = (I - l c) A e with A = [[1, T], [0, 1]], c = [1, 0].
  Its characteristic polynomial is z^2 - (2 - l1 - l2 T) z + (1 - l1); eigenvalues
  p1, p2 give l1 = 1 - p1 p2, l2 = (1 - p1)(1 - p2) / T (:func:`pole_pair_gains`); the
  wheels have both at exp(-w T), w = ``luen_wheel_rad_s``.
* *Steering encoders, speed readings.*  A scalar random walk: l = 1 - exp(-w T)
  (:func:`first_order_gain`), w = ``luen_steer_rad_s`` and ``luen_wheel_rad_s``.
* *Edge readings.*  The m readings of a sample that pass the gate, stacked, have the
  pose Jacobian H (m x 3).  The pose correction is G diag(a) nu with
  G = W H^T (H W H^T)^-1, W = diag(1, 1, 1/l^2) (l = ``luen_skew_length_mm``: a skew
  of 1/l rad weighs as 1 mm of position), so that H G = I: each reading's own
  coordinate s_i = H_i e of the pose error goes to (1 - a_i) s_i, an eigenvalue
  p_i = exp(-w D_i) with w = ``luen_pose_rad_s`` and D_i = n_scans / line rate, the
  time its scans cover (the interval between readings on average, at any line rate).
  Over t the observed coordinates decay as exp(-w t) whatever the rates; what no
  sensor sees (x while the lead edge is out of view, phi under one side sensor at
  rest) keeps its dead-reckoned value (eigenvalue 1), and G moves no state along the
  observed directions' W-orthogonal complement.  On the compliant plant the creep twist
  c (the filter's slip states, pose_dot = twist + c) is corrected along the same G: per
  observed coordinate (s, H c) is the double integrator above, so c gets
  G diag(b) nu with a_i = 1 - p_i q_i, b_i = (1 - p_i)(1 - q_i) / D_i: eigenvalues p_i
  and q_i = exp(-w_c D_i), w_c = ``luen_creep_rad_s``, slower (10/s against 200/s), as
  the creep's estimate differentiates the readings' noise.

The gains depend on the estimate only through H, the derived Jacobian at x-: that is
the *extended* observer (its linearization moves along the estimate, its poles stay
where they were placed).

**Sigma, honestly.**  The observer's error covariance is carried along for the report,
the ``+-2 sigma`` band and the gate, never to set a gain: the prediction's
F P F^T + Q (the filter's noise model, shared), and after each correction the Joseph
form P+ = (I - L H) P (I - L H)^T + L R L^T, the covariance of the designed gains
under that model (not the least one, which the Kalman filter's is).  With every sheet
sensor blind the pose dead-reckons and P grows with Q.

**Acquisition** before the pose is fixed is shared: the batch solve of
:mod:`sheetsteer.estimation.acquisition`, while only the encoders are corrected here.

The kernels are plain-float ``@jitable`` functions on arrays the caller owns.
"""

from __future__ import annotations

import math

from sheetsteer.estimation.ekf import innovation_variance
from sheetsteer.estimation.params import (
    N_REJECTED,
    N_USED,
    NIS_SUM,
    OBSERVER_KINDS,  # noqa: F401 (where the CLI reads it)
    REJECT_RUN,
)
from sheetsteer.jit import jitable
from sheetsteer.model.numeric import spd_solve3
from sheetsteer.model.state import N_STATE, S
from sheetsteer.sensing.edge_sensors import N_EDGE, predicted_reading, reading_variance
from sheetsteer.sensing.encoders import COUNTS


@jitable(refcount=False)
def first_order_gain(omega, dt):
    """The gain l of x+ = x- + l (z - x-) putting the error's eigenvalue 1 - l at
    exp(-omega dt) (a scalar random walk read every dt [s]; omega [1/s])."""
    return 1.0 - math.exp(-omega * dt)


@jitable(refcount=False)
def pole_pair_gains(omega1, omega2, dt):
    """(l1, l2) placing the eigenvalues of (I - l c) A, A = [[1, dt], [0, 1]], c = [1, 0],
    at p1 = exp(-omega1 dt) and p2 = exp(-omega2 dt): the characteristic polynomial
    z^2 - (2 - l1 - l2 dt) z + (1 - l1) is (z - p1)(z - p2) for l1 = 1 - p1 p2,
    l2 = (1 - p1)(1 - p2) / dt (module doc)."""
    p1, p2 = math.exp(-omega1 * dt), math.exp(-omega2 * dt)
    return 1.0 - p1 * p2, (1.0 - p1) * (1.0 - p2) / dt


@jitable(refcount=False)
def double_pole_gains(omega, dt):
    """:func:`pole_pair_gains` with both eigenvalues at exp(-omega dt)."""
    return pole_pair_gains(omega, omega, dt)


@jitable(refcount=False)
def gain_update(xh, p, hrow, lvec, innov, rvar, ph):
    """One scalar reading with a designed gain ``lvec``: xh += l innov, and the Joseph form
    P <- (I - l h) P (I - l h)^T + rvar l l^T (``hrow`` h, ``ph`` work space)."""
    n = xh.shape[0]
    c = innovation_variance(p, hrow, rvar, ph)  # ph = P h^T
    for i in range(n):
        xh[i] += lvec[i] * innov
    # symmetric term by term: P stays exactly symmetric; an entry whose row and column
    # both have l = 0 takes a zero (its row only where l has its nonzeros)
    for i in range(n):
        for j in range(n):
            if lvec[i] != 0.0 or lvec[j] != 0.0:
                p[i, j] += c * lvec[i] * lvec[j] - lvec[i] * ph[j] - ph[i] * lvec[j]


@jitable(refcount=False)
def encoder_correct(xh, p, enc, op, dt, hrow, lvec, ph):
    """The encoders' readings ``enc[0:4]`` (wheel angles, when the interface hands the
    counts; steering angles) read over ``dt`` [s], with the gains of
    :func:`double_pole_gains` (``op.l_wheel``) and :func:`first_order_gain`
    (``op.l_steer``); ``hrow``, ``lvec`` and ``ph`` are work space."""
    counts = op.enc_mode == COUNTS
    w_wheel, w_steer, r_theta, r_steer = op.l_wheel, op.l_steer, op.r_theta, op.r_steer
    n = xh.shape[0]
    for i in range(n):
        hrow[i] = 0.0
        lvec[i] = 0.0
    l1, l2 = double_pole_gains(w_wheel, dt)
    ls = first_order_gain(w_steer, dt)
    for m in range(4):
        if m < 2 and not counts:
            continue  # the interface hands a speed, not the counts
        if m < 2:
            ix = S.THETA1 + m
            lvec[ix], lvec[S.THETA1_DOT + m] = l1, l2
            rv = r_theta
        else:
            ix = S.PHI1 + m - 2
            lvec[ix] = ls
            rv = r_steer
        hrow[ix] = 1.0
        gain_update(xh, p, hrow, lvec, enc[m] - xh[ix], rv, ph)
        hrow[ix] = 0.0
        lvec[ix] = 0.0
        if m < 2:
            lvec[S.THETA1_DOT + m] = 0.0


@jitable(refcount=False)
def edge_correct(xh, p, rd, ep, tw, op, stats, w):
    """The sample's edge readings ``rd`` (:class:`~sheetsteer.sensing.edge_sensors.EdgeReadings`),
    jointly, with the designed gains of the module doc.

    Each valid reading is gated first on its innovation's variance h P h^T + r
    (``op.gate`` > 0; :data:`~sheetsteer.estimation.params.N_STATS` counters as the
    filter's); the ones that pass correct the pose (and the creep twist, where held)
    together.  ``tw`` is the twist the estimate moves with (the age correction), ``w``
    a (6 + 2 n, n) work block.  From ``op``
    (:class:`~sheetsteer.estimation.params.PackedObserver`): one scan's variance
    ``r_edge_scan`` [mm^2], the pose's and the creep's rates ``l_pose`` and ``l_creep``
    [1/s], the skew's length in W ``l_skew`` [mm].
    """
    r_scan, gate, omega, omega_c, ell = op.r_edge_scan, op.gate, op.l_pose, op.l_creep, op.l_skew
    ev, evalid, etau, enscan = rd.value, rd.valid, rd.tau, rd.nscan
    nf = xh.shape[0]
    hm = w[1:4, 0:3]  # H, one row per sensor (zero where unused)
    nu, aa, bb = w[4, 0:3], w[4, 3:6], w[4, 6:9]
    rr = w[5, 0:3]
    lm, lh = w[6:6 + nf, 0:3], w[6:6 + nf, 3:6]  # L and L H (pose columns)
    mp = w[6 + nf:6 + 2 * nf]
    used = 0
    for i in range(N_EDGE):
        nu[i] = aa[i] = bb[i] = rr[i] = 0.0
        hm[i, 0] = hm[i, 1] = hm[i, 2] = 0.0
        if evalid[i] <= 0.0:
            continue
        pred, jac = predicted_reading(ep, i, xh[S.X], xh[S.Y], xh[S.PHI], tw, etau[i])
        innov = ev[i] - pred
        rv = r_scan / enscan[i]
        s_var = reading_variance(jac, p, rv)
        nis = innov * innov / s_var
        if gate > 0.0 and nis > gate * gate:
            stats[N_REJECTED] += 1.0
            stats[REJECT_RUN + i] += 1.0
            continue
        stats[N_USED] += 1.0
        stats[NIS_SUM] += nis
        stats[REJECT_RUN + i] = 0.0
        hm[i, 0], hm[i, 1], hm[i, 2] = jac[0], jac[1], jac[2]
        dt = enscan[i] / ep.rate  # the time the reading's scans cover
        pz = math.exp(-omega * dt)
        nu[i], rr[i] = innov, rv
        if nf > N_STATE:  # with the creep twist: eigenvalues at pz and qz
            qz = math.exp(-omega_c * dt)
            aa[i], bb[i] = 1.0 - pz * qz, (1.0 - pz) * (1.0 - qz) / dt
        else:
            aa[i] = 1.0 - pz
        used += 1
    if used == 0:
        return
    wphi = 1.0 / (ell * ell)
    # S = H W H^T (an unused row: 1 on its diagonal, so that one solve serves every m)
    s_m = w[5, 3:9]  # upper triangle s00 s01 s02 s11 s12 s22
    q = 0
    for i in range(3):
        for j in range(i, 3):
            if aa[i] == 0.0 or aa[j] == 0.0:
                s_m[q] = 1.0 if i == j else 0.0
            else:
                s_m[q] = hm[i, 0] * hm[j, 0] + hm[i, 1] * hm[j, 1] + wphi * hm[i, 2] * hm[j, 2]
            q += 1
    for i in range(nf):
        for j in range(3):
            lm[i, j] = 0.0
    for j in range(3):
        if aa[j] == 0.0:
            continue
        e0, e1, e2 = (1.0 if j == 0 else 0.0), (1.0 if j == 1 else 0.0), (1.0 if j == 2 else 0.0)
        c0, c1, c2 = spd_solve3(s_m[0], s_m[1], s_m[2], s_m[3], s_m[4], s_m[5], e0, e1, e2)
        if not math.isfinite(c0 + c1 + c2):
            return  # readings that do not fix independent coordinates: no correction
        g0 = hm[0, 0] * c0 + hm[1, 0] * c1 + hm[2, 0] * c2  # W H^T S^-1 e_j
        g1 = hm[0, 1] * c0 + hm[1, 1] * c1 + hm[2, 1] * c2
        g2 = wphi * (hm[0, 2] * c0 + hm[1, 2] * c1 + hm[2, 2] * c2)
        lm[S.X, j], lm[S.Y, j], lm[S.PHI, j] = aa[j] * g0, aa[j] * g1, aa[j] * g2
        if nf > N_STATE:
            lm[N_STATE, j], lm[N_STATE + 1, j] = bb[j] * g0, bb[j] * g1
            lm[N_STATE + 2, j] = bb[j] * g2
    for i in range(nf):  # the mean, and L H (its non-zero columns: the pose's)
        xh[i] += lm[i, 0] * nu[0] + lm[i, 1] * nu[1] + lm[i, 2] * nu[2]
        for c in range(3):
            lh[i, c] = lm[i, 0] * hm[0, c] + lm[i, 1] * hm[1, c] + lm[i, 2] * hm[2, c]
    # Joseph form: M P M^T + L R L^T with M = I - L H
    for i in range(nf):
        for j in range(nf):
            mp[i, j] = p[i, j] - (lh[i, 0] * p[0, j] + lh[i, 1] * p[1, j] + lh[i, 2] * p[2, j])
    for i in range(nf):
        for j in range(nf):
            v = mp[i, j] - (mp[i, 0] * lh[j, 0] + mp[i, 1] * lh[j, 1] + mp[i, 2] * lh[j, 2])
            for c in range(3):
                v += rr[c] * lm[i, c] * lm[j, c]
            p[i, j] = v
    for i in range(nf):  # keep P symmetric against rounding
        for j in range(i + 1, nf):
            m = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = m
            p[j, i] = m
