"""Acquisition of the sheet's pose: a batch Gauss-Newton solve over the first readings.

At some starts one side edge lies outside its sensor's view: one side reading and
the lead reading give two equations for (x, y, phi), and the pose becomes observable
only as the sheet moves (under one side sensor, the drift of its reading with x is
the skew).  An extended Kalman filter linearized millimetres and degrees off then
becomes confident before the pose is observable and locks onto a wrong one.  The
acquisition instead re-solves the pose from *every* reading so far, each time.

**The odometry frame.**  The sheet's motion over a period is fixed by the wheels
alone: the contact equations v_sheet(P_k) = r theta_k_dot i_k
(:func:`sheetsteer.model.symbolic.sheet_twist`) hold at the nips' world points P_k,
so their least-squares twist is one world velocity field whatever the pose.  A
period's motion is therefore a world rigid motion T, the same for the true sheet
and for a dead-reckoned ("odometry") pose o:  true(t) = T true(t'),
o(t) = T o(t').  Hence D = o^-1 true is constant, and every reading taken at the
odometry pose o_j is a reading of the pose o_j * D (SE(2) product: D is the true
sheet frame seen from the odometry's sheet frame).  The batch solves for the three
numbers of D:

    min_D  D^T P_D^-1 D + sum_j w_j (z_j - h_ij(o_j * D))^2

(P_D the prior, w_j = 1/R_j), by Gauss-Newton re-linearized at every iterate, with
the derived edge crossings and Jacobians (:mod:`sheetsteer.sensing.edge_sensors`).
Its covariance is the inverse of the normal matrix N = P_D^-1 + sum_j w_j J_j J_j^T.
On the compliant plant the odometry is the filter's prediction with its creep model
(:func:`sheetsteer.estimation.ekf.model_creep`), so only that model's error breaks the
constancy of D (at a drag 50 % off, 0.05 mm/s: 0.1 um per mm of travel at 500 mm/s);
acquisition lasts millimetres.

**The window.**  Readings of one sensor whose odometry poses lie within
``bin_mm`` of each other are merged (weighted mean of value and pose, weights
summed): the side crossing is linear in x at fixed phi and nearly so in the rest,
so the merged entry predicts the mean reading to second order in the bin, and at
rest the buffer does not grow.  A full buffer merges into each sensor's last entry.

The kernels are plain-float ``@jitable`` functions on arrays the caller owns, run
as Python by the reference loop and compiled by the fast one.
"""

from __future__ import annotations

import math

from sheetsteer.jit import jitable
from sheetsteer.model.numeric import spd_solve3
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    SIDE,
    edge_crossing,
    edge_jacobian,
)

#: one entry of the buffer: sensor, merged value [mm], weight [1/mm^2], odometry pose,
#: mean time [s]
B_SENSOR, B_Z, B_W, B_OX, B_OY, B_OPHI, B_T = range(7)
N_BUF_COLS = 7
#: entries the buffer holds (readings of one sensor within a bin are one entry)
ACQ_CAPACITY = 1024
#: the acquisition's state vector: acquiring (1/0), entries, D (3), the prior
#: variances of D (3), the sample's odometry pose (3), the last entry of each sensor
#: (-1: none), each sensor's bound (NaN: none), its weight, what each sensor without a
#: reading sees (1 all sheet, -1 all background, 0 unknown), N^-1 (3 x 3, row-major)
#: (the head also holds the sample's time [s] and the pose's random-walk densities of
#: the filter, q_pos [mm^2/s] and q_phi [rad^2/s])
(A_ON, A_N, A_DX, A_DY, A_DPHI, A_PX, A_PY, A_PPHI, A_OX, A_OY, A_OPHI, A_T, A_QPOS,
 A_QPHI) = range(14)
A_LAST = 14
A_BOUND = A_LAST + N_EDGE
A_BOUND_W = A_BOUND + N_EDGE
A_VIEW = A_BOUND_W + N_EDGE
A_COV = A_VIEW + N_EDGE
N_ACQ = A_COV + 9
#: a bound applies only where the sensor's line crosses the sheet this far inside its
#: end [mm] (near the end, "no reading" may mean "off the sheet")
BOUND_MARGIN_MM = 2.0


@jitable(refcount=False)
def compose(ax, ay, aphi, bx, by, bphi):
    """The SE(2) product a * b of poses (x, y, phi): b expressed in a's frame, in the world."""
    c, s = math.cos(aphi), math.sin(aphi)
    return ax + c * bx - s * by, ay + s * bx + c * by, aphi + bphi


@jitable(refcount=False)
def inverse(ax, ay, aphi):
    """The SE(2) inverse a^-1 (a * a^-1 = identity)."""
    c, s = math.cos(aphi), math.sin(aphi)
    return -(c * ax + s * ay), -(-s * ax + c * ay), -aphi


@jitable(refcount=False)
def start(acq, px, py, pphi):
    """Start (or restart) an acquisition: empty buffer, D = 0, prior variances of D (the
    sample's view states are kept)."""
    for i in range(N_ACQ):
        if not A_VIEW <= i < A_VIEW + N_EDGE:
            acq[i] = 0.0
    acq[A_ON] = 1.0
    acq[A_PX], acq[A_PY], acq[A_PPHI] = px, py, pphi
    for i in range(N_EDGE):
        acq[A_LAST + i] = -1.0
        acq[A_BOUND + i] = math.nan
    acq[A_COV], acq[A_COV + 4], acq[A_COV + 8] = px, py, pphi


@jitable(refcount=False)
def push(acq, buf, i, z, w, ox, oy, ophi, t, bin_mm, along_mm):
    """Add a reading of sensor i (value z, weight w = 1/R) taken at odometry pose o, time t.

    Merged into the sensor's last entry when the poses lie within ``bin_mm``
    (|dx| + |dy| + ``along_mm`` |dphi|: ``along_mm`` the lever arm that turns a
    skew into a displacement), or when the buffer is full.
    """
    last = int(acq[A_LAST + i])
    n = int(acq[A_N])
    if last >= 0:
        d = (abs(ox - buf[last, B_OX]) + abs(oy - buf[last, B_OY])
             + along_mm * abs(ophi - buf[last, B_OPHI]))
        if d <= bin_mm or n >= buf.shape[0]:
            w0 = buf[last, B_W]
            wt = w0 + w
            a = w / wt
            buf[last, B_Z] += a * (z - buf[last, B_Z])
            buf[last, B_OX] += a * (ox - buf[last, B_OX])
            buf[last, B_OY] += a * (oy - buf[last, B_OY])
            buf[last, B_OPHI] += a * (ophi - buf[last, B_OPHI])
            buf[last, B_T] += a * (t - buf[last, B_T])
            buf[last, B_W] = wt
            return
    if n >= buf.shape[0]:
        return  # full, and this sensor has no entry yet: nothing to merge into
    buf[n, B_SENSOR] = i
    buf[n, B_Z] = z
    buf[n, B_W] = w
    buf[n, B_OX], buf[n, B_OY], buf[n, B_OPHI] = ox, oy, ophi
    buf[n, B_T] = t
    acq[A_LAST + i] = n
    acq[A_N] = n + 1


@jitable(refcount=False)
def drop_sensor(acq, buf, i):
    """Remove every entry of sensor i from the buffer (a sensor found faulty), keeping the
    others in order."""
    n = int(acq[A_N])
    m = 0
    for e in range(n):
        if int(buf[e, B_SENSOR]) == i:
            continue
        if m != e:
            for c in range(N_BUF_COLS):
                buf[m, c] = buf[e, c]
        m += 1
    acq[A_N] = m
    for j in range(N_EDGE):
        acq[A_LAST + j] = -1.0
    for e in range(m):
        acq[A_LAST + int(buf[e, B_SENSOR])] = e
    acq[A_BOUND + i] = math.nan


@jitable(refcount=False)
def set_bounds(acq, ep, evalid, ox, oy, ophi, w):
    """Negative information of this sample, at its odometry pose o: a sensor that gives
    no reading but sees its view all sheet or all background (``acq[A_VIEW + i]``,
    :func:`~sheetsteer.sensing.edge_sensors.edge_view`) has the edge beyond one end of
    its view.  A side edge with the view all sheet lies below the view, all background
    above it (or the line is off the sheet); the lead edge the other way round.  Where
    the line crosses the sheet at the current solution (``BOUND_MARGIN_MM`` inside its
    end), the crossing is bounded to that end (weight ``w``); :func:`solve` applies the
    bound where its solution violates it."""
    acq[A_OX], acq[A_OY], acq[A_OPHI] = ox, oy, ophi
    px, py, pphi = compose(ox, oy, ophi, acq[A_DX], acq[A_DY], acq[A_DPHI])
    for i in range(N_EDGE):
        acq[A_BOUND + i] = math.nan
        view = acq[A_VIEW + i]
        if evalid[i] > 0.0 or view == 0.0:
            continue
        h, along = edge_crossing(ep, i, px, py, pphi)
        if abs(along) > ep.along[i] - BOUND_MARGIN_MM:
            continue
        below = (view > 0.0) == (ep.kind[i] == SIDE)
        acq[A_BOUND + i] = ep.centre[i] + (-1.0 if below else 1.0) * ep.half_fov[i]
        acq[A_BOUND_W + i] = w


@jitable(refcount=False)
def solve3(a, g, out):
    """out = a^-1 g for a symmetric positive definite 3 x 3 ``a``
    (:func:`~sheetsteer.model.numeric.spd_solve3`); False if not positive definite."""
    x0, x1, x2 = spd_solve3(a[0, 0], a[1, 0], a[2, 0], a[1, 1], a[2, 1], a[2, 2], g[0], g[1],
                            g[2])
    if not x0 == x0:
        return False
    out[0], out[1], out[2] = x0, x1, x2
    return True


@jitable(refcount=False)
def _add_row(acq, ep, i, ox, oy, ophi, z, w, age, nmat, g):
    """One reading z (weight w) of sensor i at odometry pose o, ``age`` [s] old, into N
    and g.  Its variance 1/w grows by the filter's random walk of the pose over its age,
    (J_x^2 + J_y^2) q_pos age + J_phi^2 q_phi age: D drifts as the filter's model says
    the pose does (creep, slip), so old readings weigh less."""
    dx, dy, dphi = acq[A_DX], acq[A_DY], acq[A_DPHI]
    px, py, pphi = compose(ox, oy, ophi, dx, dy, dphi)
    h, _ = edge_crossing(ep, i, px, py, pphi)
    res = z - h
    jh = edge_jacobian(ep, i, px, py, pphi)
    c, s = math.cos(ophi), math.sin(ophi)
    # d(o * D)/dD = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    j0 = jh[0] * c + jh[1] * s
    j1 = -jh[0] * s + jh[1] * c
    j2 = jh[2]
    if age > 0.0:
        w = 1.0 / (1.0 / w + ((j0 * j0 + j1 * j1) * acq[A_QPOS] + j2 * j2 * acq[A_QPHI]) * age)
    g[0] += w * j0 * res
    g[1] += w * j1 * res
    g[2] += w * j2 * res
    nmat[0, 0] += w * j0 * j0
    nmat[0, 1] += w * j0 * j1
    nmat[0, 2] += w * j0 * j2
    nmat[1, 1] += w * j1 * j1
    nmat[1, 2] += w * j1 * j2
    nmat[2, 2] += w * j2 * j2


@jitable(refcount=False)
def normal_equations(acq, buf, ep, nmat, g, with_bounds=True):
    """The normal matrix N and the gradient g of the batch at the current D (with the
    sample's bounds, or without: the information of the readings alone)."""
    dx, dy, dphi = acq[A_DX], acq[A_DY], acq[A_DPHI]
    for r in range(3):
        for c in range(3):
            nmat[r, c] = 0.0
    nmat[0, 0] = 1.0 / acq[A_PX]
    nmat[1, 1] = 1.0 / acq[A_PY]
    nmat[2, 2] = 1.0 / acq[A_PPHI]
    g[0] = -dx / acq[A_PX]
    g[1] = -dy / acq[A_PY]
    g[2] = -dphi / acq[A_PPHI]
    for e in range(int(acq[A_N])):
        _add_row(acq, ep, int(buf[e, B_SENSOR]), buf[e, B_OX], buf[e, B_OY], buf[e, B_OPHI],
                 buf[e, B_Z], buf[e, B_W], acq[A_T] - buf[e, B_T], nmat, g)
    if with_bounds:  # the active bounds, as readings at the bound
        for i in range(N_EDGE):
            zb = acq[A_BOUND + i]
            if not math.isnan(zb):
                _add_row(acq, ep, i, acq[A_OX], acq[A_OY], acq[A_OPHI], zb,
                         acq[A_BOUND_W + i], 0.0, nmat, g)
    nmat[1, 0], nmat[2, 0], nmat[2, 1] = nmat[0, 1], nmat[0, 2], nmat[1, 2]


@jitable(refcount=False)
def _gauss_newton(acq, buf, ep, iterations, nmat, g, step, with_bounds):
    """Gauss-Newton on D from its current value, ``iterations`` times at most (stops when
    a step is below 1e-9 mm and 1e-12 rad).  False if N is not positive definite."""
    for _it in range(iterations):
        normal_equations(acq, buf, ep, nmat, g, with_bounds)
        if not solve3(nmat, g, step):
            return False
        acq[A_DX] += step[0]
        acq[A_DY] += step[1]
        acq[A_DPHI] += step[2]
        if abs(step[0]) + abs(step[1]) < 1e-9 and abs(step[2]) < 1e-12:
            break
    return True


@jitable(refcount=False)
def solve(acq, buf, ep, iterations, nmat, g, step):
    """The batch solution D, then N^-1 of the readings at it into acq[A_COV:] (without
    the bounds, which are no measurement).

    First without the bounds; a bound that solution violates (its crossing inside the
    view) becomes active, an equality at the end of the view, and D is solved again
    with the active ones (an active set fixed within the sample: a hinge re-decided at
    every iterate would flip).  ``nmat`` (3 x 3), ``g``, ``step`` (3) are work space.
    False if N is not positive definite (never with a positive prior)."""
    if not _gauss_newton(acq, buf, ep, iterations, nmat, g, step, False):
        return False
    px, py, pphi = compose(acq[A_OX], acq[A_OY], acq[A_OPHI], acq[A_DX], acq[A_DY],
                           acq[A_DPHI])
    active = False
    for i in range(N_EDGE):
        zb = acq[A_BOUND + i]
        if math.isnan(zb):
            continue
        h, _ = edge_crossing(ep, i, px, py, pphi)
        if abs(h - ep.centre[i]) < ep.half_fov[i]:
            active = True
        else:
            acq[A_BOUND + i] = math.nan
    if active and not _gauss_newton(acq, buf, ep, iterations, nmat, g, step, True):
        return False
    normal_equations(acq, buf, ep, nmat, g, False)
    for c in range(3):
        for r in range(3):
            g[r] = 1.0 if r == c else 0.0
        if not solve3(nmat, g, step):
            return False
        for r in range(3):
            acq[A_COV + 3 * r + c] = step[r]
    return True


@jitable(refcount=False)
def pose_and_covariance(acq, ox, oy, ophi, pose, cov):
    """The pose o * D and its covariance G N^-1 G^T (G = d(o * D)/dD) into ``pose`` (3) and
    ``cov`` (3 x 3)."""
    pose[0], pose[1], pose[2] = compose(ox, oy, ophi, acq[A_DX], acq[A_DY], acq[A_DPHI])
    c, s = math.cos(ophi), math.sin(ophi)
    gm = ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    for r in range(3):
        for q in range(3):
            v = 0.0
            for a in range(3):
                for b in range(3):
                    v += gm[r][a] * acq[A_COV + 3 * a + b] * gm[q][b]
            cov[r, q] = v
