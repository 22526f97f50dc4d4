"""Fault isolation of the edge sensors: each sensor checked against the odometry over time.

Three edge sensors give three readings for the pose's three coordinates, so a sample's
readings are always consistent with *some* pose: a stuck or biased sensor has no
instantaneous redundancy, and the observer follows it.  The odometry gives redundancy
over time: what each sensor's edge did since a while ago is known from the wheels
alone, and a stuck sensor reads a constant while the odometry says its edge moved.

**The differential test.**  The monitor keeps its own odometry pose o: synchronized
with the estimate when the observer first holds the pose (the acquisition's hand-over),
then moved only by the prediction's motion each period (the world rigid motion
T = x-(k) x+(k-1)^-1 of SE(2), which the wheels fix whatever the pose: module doc of
:mod:`sheetsteer.estimation.acquisition`), never by an edge reading.  Per sensor it holds an
anchor: a reading z_a (variance R_a) and its crossing h_a = h_i(o) predicted at o then.
Each later reading z (variance R) gives

    d = (z - z_a) - (h_i(o) - h_i(o_a)),
    var d = R + R_a + (J_x^2 + J_y^2) q_pos dt + J_phi^2 q_phi dt,

with J the derived Jacobian of the crossing and q the observer's own random-walk
densities of the pose (the slip the odometry leaves out) over the dt since the anchor.
On the compliant plant o moves by the rigid kinematics and the filter's modelled creep
(its contact model at the encoders' wheel speeds and steering), not by its creep states
(set by the edge readings: a stuck sensor drags them, and o would follow); what the model
leaves out is the odometry's error: a 1-sigma c0 (``obs_fault_creep_mm_s``, 0.1 mm/s, the
default contact's whole steady creep) as a velocity held over dt, var d += (J_x^2 + J_y^2)
c0^2 dt^2 + J_phi^2 (c0/b)^2 dt^2. Under a healthy sensor and an odometry as good as the
observer's model says, d^2 / var d is chi-square with one degree of freedom. It does not
involve the estimate (only through J, at o) nor the other sensors, so the sensor that
fails it is the faulty one. The anchor moves to the newest reading once it is ``window``
old (the odometry's drift grows with dt, a stuck sensor's d with the travel), and after a
failed test.

**Isolation.**  d^2 / var d above the chi-square quantile of the false-alarm
probability ``alarm`` per test isolates the sensor: the observer takes no more
readings from it (neither the filter nor an acquisition, whose batch drops it), so
the pose direction only it observed is dead-reckoned and its covariance grows with
the prediction's Q.  Never a third: with two sensors isolated, a failing test of the last
one says the odometry is off (a slip the creep allowance does not cover), and only moves
its anchor (three coordinates on the odometry alone would be worse).  (Allowing only one,
the single-fault assumption, did worse on the paper scenario with side 2 stuck on the
compliant plant: a slip then drives re-acquisitions on two sensors, which cannot fix
the pose at rest.)  With 3 sensors at 2000 tests per second, alarm = 1e-9 gives at
most one false alarm per 1.7e5 s of running (union bound).  A stricter test comes on
the observer's own suspicion: when its gate has rejected ``obs_reacquire_samples``
readings of one sensor in a row (until now a re-acquisition, which trusted the stuck
reading again), the sensor's last d is tested at ``suspect`` (1e-3); failing, it is
isolated in place of the re-acquisition; passing (the sensor agrees with the
odometry: the filter is what is wrong), or while a slip settles (below), the
re-acquisition starts as before.

**A stuck reading.**  The differential test restarts every window or two, and its variance
grows with the creep's allowance (c0 dt)^2, so at an edge speed v its statistic levels off
near (v / c)^2: a sensor stuck while its edge moves at 1-2 mm/s passes it (side 1 stuck from
0.52 s on the compliant plant: 0.57 s to isolate).  A stuck sensor repeats its reading bit
for bit, which a healthy one cannot do while its edge moves by more than a pixel (each scan
is quantized to the pitch).  So each sensor also keeps its repeat run: the raw reading, the
time it first came and the odometry's crossing then.  The odometry's travel since then,
less a pixel and the readings' ages, is tested against the noise's difference and the
odometry's error over the whole run (:func:`repeated`) at the suspect quantile; failing, it
counts as a failing test (the slip rules below apply), and where the differential passed,
the track before the fault is the run's first reading, the last the sensor took.

**A slip is not a sensor.**  A nip losing its grip moves the sheet off the odometry, so
every sensor whose coordinate the slip moves fails together, where a faulty sensor fails
alone.  A sample where one test fails while another sensor's is beyond ``suspect``, or
where one fails within ``window`` of another's isolation (each edge crosses its
threshold in its own time), is read as a slip: no sensor is isolated (the isolation of
that window is revoked), every anchor moves on, and the sample is counted
(:data:`M_SLIPS`).  The slip then **settles** for a window (:func:`settling`): a test
failing alone less than ``window`` after the last sample two sensors saw is the same
slip's (its end: the grip comes back and the sheet's motion changes again, which one
sensor may see well before the other), read as a slip too, and the gate's suspicion
isolates nothing meanwhile, nor within a window of another sensor's isolation.  (Without
the settling, 9 of 200 runs of the robustness study's slip levels isolated a side sensor
0-8 ms after a sample read as the slip, each through the suspicion, 5 also through a test
failing alone; in one both side sensors, whose tracks before the "fault", which the slip
moved, kept them out to the end.)  A slip seen by one
sensor alone (a pure x slip, the lead's) cannot be told from its fault, and a fault that
starts while a slip settles is isolated up to a window later.

**Readings at the sample time.**  Every reading is brought to the sample time along the
estimate's twist before a test (z + tau J tw, :func:`at_sample`): over the anchor's
window the readings' ages cancel, over the long spans below they do not.  An anchor due
to move on does not move to a reading beyond ``suspect`` (a step just under the alarm
would become the reference) for up to another window.

**Realignment.**  On an isolation the estimate goes back onto the sensor's track before
the fault (the anchor its failing test used, carried by the odometry): the least move of
the pose, in the weights of the Luenberger observer's W, that puts the sensor's crossing
back on it (:func:`realign`), so that what the faulty readings dragged in before the test
found them does not stay in the dead-reckoned direction.

**Rejoining.**  An isolated sensor is still tested; once its readings have passed the
differential test since an anchor at least ``rejoin`` seconds old, *and* either the
odometry moved its edge so far that a stuck reading would have failed that test by
twice its threshold or its reading changed (a stuck sensor repeats one value), *and* it
is back on its track before the fault (:func:`back_on_track`: nearer the track than the
step it failed by, which a bias within the gate is not), *and* the observer's gate (its
innovation against the dead-reckoned estimate, whose covariance has grown honestly), it
takes part again.

The kernels are plain-float ``@jitable`` functions on the array the caller owns (the
observer's ``stats`` from :data:`FM_BASE` on: :data:`N_FM` floats).
"""

from __future__ import annotations

from sheetsteer.estimation.acquisition import compose, inverse
from sheetsteer.jit import jitable
from sheetsteer.sensing.edge_sensors import (
    N_EDGE,
    edge_crossing,
    edge_jacobian,
    predicted_reading,
    reading_variance,
)

#: per sensor: isolated (1/0), time isolated [s], isolations, time of the first [s],
#: anchor reading [mm], its variance [mm^2], its time [s], its predicted crossing at o [mm],
#: anchor held (1/0), the last test's d^2 / var d; the anchor before the isolating test
#: (reading, variance, time, crossing: the track before the fault) and the failing d [mm];
#: the repeat run (the raw reading repeated bit for bit, the time it first came (0: none),
#: the crossing at o then [mm], that reading brought to its sample time [mm])
(F_ISO, F_ISO_T, F_ISO_N, F_FIRST, F_AZ, F_AR, F_AT, F_AH, F_OK, F_NIS,
 F_PZ, F_PR, F_PT, F_PH, F_STEP, F_RZ, F_RT, F_RH, F_RS) = range(19)
F_PER = 19
#: the use flags of the sample's readings (valid and not isolated), the odometry pose o,
#: the estimate's pose before the prediction, o synchronized (1/0)
M_USE = N_EDGE * F_PER
M_O = M_USE + N_EDGE
M_PREV = M_O + 3
M_SYNC = M_PREV + 3
#: the compliant plant's creep twist, kept every window (a ring of N_SNAP, the time of the
#: last, the ring's next slot)
N_SNAP = 4
M_SNAP = M_SYNC + 1
M_SNAP_T = M_SNAP + 3 * N_SNAP
M_SNAP_I = M_SNAP_T + 1
#: the samples read as a nip slip (the odometry off, not a sensor), the time of the first,
#: the time of the last seen by two sensors (the slip's settling runs a window from it)
M_SLIPS = M_SNAP_I + 1
M_SLIP_T = M_SLIPS + 1
M_SLIP_LAST = M_SLIP_T + 1
N_FM = M_SLIP_LAST + 1
#: where the monitor's block starts in the observer's stats (its 4 counters and the
#: per-sensor rejection runs come first)
FM_BASE = 4 + N_EDGE


@jitable(refcount=False)
def before_prediction(fm, xh):
    """Keep the estimate's pose before the period's prediction."""
    fm[M_PREV], fm[M_PREV + 1], fm[M_PREV + 2] = xh[0], xh[1], xh[2]


@jitable(refcount=False)
def after_prediction(fm, xh, cx, cy, cphi):
    """Move o by the prediction's world motion T = x- x+^-1 (once synchronized), without
    the creep's share (cx, cy, cphi): the displacement the filter's creep twist added over
    the period (a state the edge readings set, which a stuck sensor drags along)."""
    if fm[M_SYNC] <= 0.0:
        return
    ix, iy, iphi = inverse(fm[M_PREV], fm[M_PREV + 1], fm[M_PREV + 2])
    tx, ty, tphi = compose(xh[0] - cx, xh[1] - cy, xh[2] - cphi, ix, iy, iphi)
    fm[M_O], fm[M_O + 1], fm[M_O + 2] = compose(tx, ty, tphi, fm[M_O], fm[M_O + 1],
                                                fm[M_O + 2])


@jitable(refcount=False)
def synchronize(fm, xh):
    """Start the odometry at the estimate (the observer holds the pose): anchors dropped."""
    fm[M_O], fm[M_O + 1], fm[M_O + 2] = xh[0], xh[1], xh[2]
    fm[M_SYNC] = 1.0
    for i in range(N_EDGE):
        fm[i * F_PER + F_OK] = 0.0


@jitable(refcount=False)
def isolate(fm, i, t):
    """Sensor i is isolated from t on: the anchor of its last test is kept as the track
    before the fault, and that test's d (``F_STEP``) as the step it failed by."""
    o = i * F_PER
    if fm[o + F_ISO] > 0.0:
        return
    if fm[o + F_ISO_N] == 0.0:
        fm[o + F_FIRST] = t
    fm[o + F_ISO] = 1.0
    fm[o + F_ISO_N] += 1.0
    fm[o + F_PZ], fm[o + F_PR] = fm[o + F_AZ], fm[o + F_AR]
    fm[o + F_PT], fm[o + F_PH] = fm[o + F_AT], fm[o + F_AH]


@jitable(refcount=False)
def back_on_track(fm, ep, i, z):
    """An isolated sensor's reading z against its track before the fault
    (:func:`isolate`): d' = (z - z_pre) - (h_i(o) - h_pre), the same statistic as
    :func:`differential` over the longer span.  Back on track when d' is nearer 0 than the
    step D the sensor failed by, |d'| < |D| / 2: the likelihood-ratio test between "the
    fault is over" (d' ~ 0) and "it persists" (d' ~ D, a bias; a stuck sensor's d' grows
    further with the travel), whatever their common variance.  A bias that passes the
    gate of the dead-reckoned estimate (its sigma grows with the time out) keeps failing
    here: this is the test over time that finds it.  Without a step (0: isolated on
    the gate's suspicion against a fresh anchor) it does not object."""
    o = i * F_PER
    if fm[o + F_STEP] == 0.0:
        return True
    ox, oy, ophi = fm[M_O], fm[M_O + 1], fm[M_O + 2]
    h, _ = edge_crossing(ep, i, ox, oy, ophi)
    dp = (z - fm[o + F_PZ]) - (h - fm[o + F_PH])
    return abs(dp) < 0.5 * abs(fm[o + F_STEP])


@jitable(refcount=False)
def at_sample(fm, ep, i, z, tau, tw):
    """Reading z of sensor i, ``tau`` [s] old, brought to the sample time along the twist
    ``tw``: z + tau J_i(o) tw (the reading's age, which a long span between an anchor and
    a reading no longer cancels; a stuck reading, of age 0, stays what it is)."""
    jac = edge_jacobian(ep, i, fm[M_O], fm[M_O + 1], fm[M_O + 2])
    return z + tau * (jac[0] * tw[0] + jac[1] * tw[1] + jac[2] * tw[2])


@jitable(refcount=False)
def differential(fm, ep, i, z, rv, t, q_pos, q_phi, q_c, q_cphi):
    """(d, var d, dh) of reading z (variance rv) of sensor i at time t against its anchor
    (module doc; dh = h_i(o) - h_a, the edge's travel by the odometry); var d = -1 without
    an anchor."""
    o = i * F_PER
    if fm[o + F_OK] <= 0.0:
        return 0.0, -1.0, 0.0
    ox, oy, ophi = fm[M_O], fm[M_O + 1], fm[M_O + 2]
    h, _ = edge_crossing(ep, i, ox, oy, ophi)
    jac = edge_jacobian(ep, i, ox, oy, ophi)
    dt = t - fm[o + F_AT]
    jp = jac[0] * jac[0] + jac[1] * jac[1]
    jf = jac[2] * jac[2]
    var = rv + fm[o + F_AR] + (jp * q_pos + jf * q_phi) * dt + (jp * q_c + jf * q_cphi) * dt * dt
    dh = h - fm[o + F_AH]
    return (z - fm[o + F_AZ]) - dh, var, dh


@jitable(refcount=False)
def anchor(fm, ep, i, z, rv, t):
    """Sensor i's anchor becomes reading z (variance rv) at time t, at the current o."""
    o = i * F_PER
    h, _ = edge_crossing(ep, i, fm[M_O], fm[M_O + 1], fm[M_O + 2])
    fm[o + F_AZ], fm[o + F_AR], fm[o + F_AT], fm[o + F_AH] = z, rv, t, h
    fm[o + F_OK] = 1.0


@jitable(refcount=False)
def repeated(fm, ep, i, z, zs, t, dt, tw, q_pos, q_phi, q_c, q_cphi):
    """The repeat test of sensor i's raw reading z (``zs`` brought to the sample time:
    :func:`at_sample`, kept as the track if the run turns out stuck) at time t (``dt`` [s]
    after the last sample, ``tw`` the estimate's twist): returns (d^2 / var, d) of a
    reading repeated bit for bit since the run began while the odometry moved its edge by
    dh, with d = |dh| - (pitch + dt |J tw|) (0, 0 with no run or no excess). A reading is
    the mean of scans quantized to the pitch p, each within p/2 of its edge plus noise: two
    equal readings put their edges within p of each other, plus the noise's difference
    (variance 2 sigma^2, one scan's, the most), plus the readings' ages (at most dt apart,
    the edge moving at J tw), and the odometry's error over the run (the variance of
    :func:`differential` over its span). A repeat with d^2 / var beyond the *suspect*
    quantile is a stuck sensor (:func:`monitor`): a healthy reading does not repeat bit for
    bit while its edge moves by more than a pixel, so only the odometry's error is left to
    test, at the strictness the gate's suspicion uses. Unlike the differential test the run
    does not restart every window: the evidence keeps growing while the reading stays and
    the edge moves. (The differential alone missed side 1 stuck from 0.52 s on the
    compliant plant for 0.57 s: its anchor moves on every one or two windows, and its
    variance grows with the creep's allowance c0^2 dt^2, so at an edge speed v its d^2 /
    var saturates near (v / c)^2: 28.5 at 0.6 s against the alarm's 37.3; this test over
    the whole run reached 33.9, beyond the suspect's 10.8 by 0.5395 s.)"""
    o = i * F_PER
    ox, oy, ophi = fm[M_O], fm[M_O + 1], fm[M_O + 2]
    if fm[o + F_RT] <= 0.0 or z != fm[o + F_RZ]:
        h, _ = edge_crossing(ep, i, ox, oy, ophi)
        fm[o + F_RZ], fm[o + F_RT], fm[o + F_RH], fm[o + F_RS] = z, t, h, zs
        return 0.0, 0.0
    h, _ = edge_crossing(ep, i, ox, oy, ophi)
    jac = edge_jacobian(ep, i, ox, oy, ophi)
    span = t - fm[o + F_RT]
    jp = jac[0] * jac[0] + jac[1] * jac[1]
    jf = jac[2] * jac[2]
    var = (2.0 * ep.sigma * ep.sigma + (jp * q_pos + jf * q_phi) * span
           + (jp * q_c + jf * q_cphi) * span * span)
    dh = h - fm[o + F_RH]
    d = abs(dh) - ep.pitch - dt * abs(jac[0] * tw[0] + jac[1] * tw[1] + jac[2] * tw[2])
    if d <= 0.0 or var <= 0.0:
        return 0.0, 0.0
    return d * d / var, -dh


@jitable(refcount=False)
def monitor(fm, ep, rd, t, dt, xh, p, tw, op, compliant):
    """One sample at time t [s], ``dt`` [s] after the last: test every reading of ``rd``
    (:class:`~sheetsteer.sensing.edge_sensors.EdgeReadings`) that came against its anchor,
    isolate a sensor that fails alone, read two failing together as a nip slip (the
    odometry off: module doc), and one failing alone while a slip settles as the same slip,
    let an isolated one back after ``op.f_rejoin`` [s] of
    consistent readings, and set the use flags ``fm[M_USE:]`` (a valid reading of a sensor
    not isolated).  ``tw`` is the twist the estimate moves with (a reading's age), ``xh``,
    ``p`` the estimate before this sample's edge corrections.  ``op``
    (:class:`~sheetsteer.estimation.params.PackedObserver`) gives the test: its threshold
    ``f_alarm``, the slip's ``f_suspect``, the anchor's age ``f_window`` [s], the pose's
    random walk ``q_pos``, ``q_phi``, the creep the odometry leaves out ``f_creep``
    (``compliant`` only), the reading variance ``r_edge_scan`` and the gate.  Disabled
    (``op.f_on`` 0) or before the odometry is synchronized, the flags are the valid flags.
    Returns the sensors isolated at this sample (bit i: sensor i)."""
    ev, evalid, enscan = rd.value, rd.valid, rd.nscan
    r_scan, gate, q_pos, q_phi = op.r_edge_scan, op.gate, op.q_pos, op.q_phi
    # the creep's variance as a velocity (c0^2, (c0/b)^2; 0 on the rigid plant)
    q_c = op.f_creep if compliant else 0.0
    q_cphi = op.f_creep / op.b ** 2 if compliant else 0.0
    alarm, window, rejoin, enabled = op.f_alarm, op.f_window, op.f_rejoin, op.f_on > 0.0
    new = 0
    others = 0  # sensors isolated before this sample: never all three
    for i in range(N_EDGE):
        if fm[i * F_PER + F_ISO] > 0.0:
            others += 1
    # first the tests of the sensors in use: one failing alone is that sensor's fault;
    # failing with another beyond the suspect threshold, the odometry's (a slip)
    failing = 0
    doubtful = 0
    for i in range(N_EDGE):
        o = i * F_PER
        if fm[o + F_ISO] > 0.0:
            fm[o + F_ISO_T] += dt
        if not enabled or fm[M_SYNC] <= 0.0 or evalid[i] <= 0.0 or fm[o + F_ISO] > 0.0:
            fm[o + F_RT] = 0.0  # no repeat run across a gap, an isolation, a hand-over
            continue
        d, var, _ = differential(fm, ep, i, at_sample(fm, ep, i, ev[i], rd.tau[i], tw),
                                 r_scan / enscan[i], t, q_pos, q_phi, q_c, q_cphi)
        if var > 0.0:
            fm[o + F_NIS] = d * d / var
            fm[o + F_STEP] = d
        nr, dr = repeated(fm, ep, i, ev[i], at_sample(fm, ep, i, ev[i], rd.tau[i], tw), t, dt,
                          tw, q_pos, q_phi, q_c, q_cphi)
        # a repeat bit for bit is itself the stuck sensor's mark: its odometry's share is
        # tested at the suspect level (on the alarm's scale, as a failing test)
        nr *= alarm / op.f_suspect
        if nr > alarm and not (var > 0.0 and fm[o + F_NIS] > alarm):
            # stuck, where the differential passes: the track before the fault is the run's
            # first reading (the last the sensor took, at its sample time), at the
            # odometry's crossing then (failing both, the differential's anchor stays)
            fm[o + F_NIS], fm[o + F_STEP] = nr, dr
            fm[o + F_AZ], fm[o + F_AR] = fm[o + F_RS], r_scan
            fm[o + F_AT], fm[o + F_AH], fm[o + F_OK] = fm[o + F_RT], fm[o + F_RH], 1.0
        if var > 0.0 or nr > alarm:
            if fm[o + F_NIS] > alarm:
                failing += 1
            if fm[o + F_NIS] > op.f_suspect:
                doubtful += 1
    # a sensor isolated less than a window ago with another failing now: the same slip
    # seen a sample apart (each edge crosses its threshold in its own time)
    recent = 0
    for i in range(N_EDGE):
        if fm[i * F_PER + F_ISO] > 0.0 and fm[i * F_PER + F_ISO_T] <= window:
            recent += 1
    # seen by two sensors: the slip (it starts the settling); failing alone within a window
    # of that: the same slip still (its end, when the grip comes back), isolating nothing
    both = failing >= 1 and (doubtful >= 2 or recent >= 1)
    slip = both or (failing >= 1 and settling(fm, t, window))
    if both:
        fm[M_SLIP_LAST] = t
    if slip:
        for i in range(N_EDGE):  # the isolation was the slip's: revoked
            o = i * F_PER
            if fm[o + F_ISO] > 0.0 and fm[o + F_ISO_T] <= window:
                fm[o + F_ISO] = 0.0
                fm[o + F_ISO_N] -= 1.0
                if fm[o + F_ISO_N] <= 0.0:
                    fm[o + F_ISO_T] = 0.0
                fm[o + F_OK] = 0.0
                others -= 1
        if fm[M_SLIPS] == 0.0:
            fm[M_SLIP_T] = t
        fm[M_SLIPS] += 1.0
    for i in range(N_EDGE):
        o = i * F_PER
        use = 1.0 if evalid[i] > 0.0 else 0.0
        if not enabled or fm[M_SYNC] <= 0.0:
            fm[M_USE + i] = use
            continue
        if use <= 0.0:
            if fm[o + F_OK] > 0.0 and fm[o + F_ISO] <= 0.0 and t - fm[o + F_AT] > window:
                fm[o + F_OK] = 0.0  # too long without a reading: start afresh
            fm[M_USE + i] = 0.0
            continue
        z, rv = at_sample(fm, ep, i, ev[i], rd.tau[i], tw), r_scan / enscan[i]
        if fm[o + F_ISO] <= 0.0:
            failed = fm[o + F_NIS] > alarm
            if failed and not slip and others + (1 if new else 0) < 2:
                isolate(fm, i, t)
                new |= 1 << i
            # the anchor moves on at its window's age, but not to a doubtful reading (a
            # step just under the threshold would become the track), for up to a window
            age = t - fm[o + F_AT]
            due = age >= window and (fm[o + F_NIS] <= op.f_suspect or age >= 2.0 * window)
            if fm[o + F_OK] <= 0.0 or failed or slip or due:
                anchor(fm, ep, i, z, rv, t)
            fm[M_USE + i] = 0.0 if fm[o + F_ISO] > 0.0 else 1.0
            continue
        d, var, dh = differential(fm, ep, i, z, rv, t, q_pos, q_phi, q_c, q_cphi)
        nis = d * d / var if var > 0.0 else -1.0
        fm[o + F_NIS] = nis
        if fm[o + F_OK] <= 0.0 or nis > alarm:
            anchor(fm, ep, i, z, rv, t)  # isolated: the evidence runs from the anchor on
        elif t - fm[o + F_AT] >= rejoin and nis >= 0.0:
            # consistent since the anchor, over an edge travel that a stuck sensor would
            # have failed by twice the threshold or with a reading that changed (a stuck
            # one repeats itself), back on its track before the fault (a bias is not),
            # and within the gate of the estimate
            ok = dh * dh >= 4.0 * alarm * var or z != fm[o + F_AZ]
            if ok:
                ok = back_on_track(fm, ep, i, z)
            if ok and gate > 0.0:
                pred, jac = predicted_reading(ep, i, xh[0], xh[1], xh[2], tw, rd.tau[i])
                ok = (ev[i] - pred) ** 2 <= gate * gate * reading_variance(jac, p, rv)
            if ok:
                fm[o + F_ISO] = 0.0
                anchor(fm, ep, i, z, rv, t)
        fm[M_USE + i] = 0.0 if fm[o + F_ISO] > 0.0 else 1.0
    return new


@jitable(refcount=False)
def realign(fm, ep, i, xh, ell):
    """Sensor i was isolated just now: what its faulty readings dragged into the estimate
    before the test found them goes back out.  Its track before the fault predicts its
    crossing now, z_pre + (h_i(o) - h_pre) (:func:`isolate`); the estimate's crossing
    h_i(xh) is off it by Delta, and the pose ``xh[0:3]`` moves by -Delta along
    W J^T / (J W J^T) (J the crossing's Jacobian at xh, W = diag(1, 1, 1/ell^2), ``ell``
    [mm] the length that weighs a skew as a position: the Luenberger observer's), the least
    move that puts its crossing back on the track.  The other sensors, still in use,
    correct what it moves along their own coordinates."""
    o = i * F_PER
    if fm[o + F_PT] <= 0.0:
        return
    h_o, _ = edge_crossing(ep, i, fm[M_O], fm[M_O + 1], fm[M_O + 2])
    track = fm[o + F_PZ] + (h_o - fm[o + F_PH])
    h_x, _ = edge_crossing(ep, i, xh[0], xh[1], xh[2])
    jac = edge_jacobian(ep, i, xh[0], xh[1], xh[2])
    w = 1.0 / (ell * ell)
    s = jac[0] * jac[0] + jac[1] * jac[1] + w * jac[2] * jac[2]
    if s <= 0.0:
        return
    delta = (h_x - track) / s
    xh[0] -= delta * jac[0]
    xh[1] -= delta * jac[1]
    xh[2] -= delta * w * jac[2]


@jitable(refcount=False)
def any_isolated(fm):
    """Some sensor is isolated."""
    for i in range(N_EDGE):
        if fm[i * F_PER + F_ISO] > 0.0:
            return True
    return False


@jitable(refcount=False)
def isolated(fm, i):
    """Sensor i is isolated."""
    return fm[i * F_PER + F_ISO] > 0.0


@jitable(refcount=False)
def settling(fm, t, window):
    """A slip was seen by two sensors less than ``window`` [s] before t: its end (the grip
    back, the sheet's motion changing again) may still fail one sensor's test alone."""
    return fm[M_SLIPS] > 0.0 and t - fm[M_SLIP_LAST] <= window


@jitable(refcount=False)
def suspected(fm, i, t, threshold, enabled, window):
    """The observer's gate rejected sensor i's readings many times in a row: is its last
    differential test beyond ``threshold`` (then isolate it, True; not while two sensors
    are isolated)?  Not while a slip settles (:func:`settling`) nor within ``window`` [s]
    of another sensor's isolation (the monitor reads two failing a window apart as a
    slip): the odometry is what is off, and the filter re-acquires."""
    if not enabled or fm[M_SYNC] <= 0.0:
        return False
    if settling(fm, t, window):
        return False
    others = 0
    for j in range(N_EDGE):
        if fm[j * F_PER + F_ISO] > 0.0:
            others += 1
            if fm[j * F_PER + F_ISO_T] <= window:
                return False
    if others >= 2:
        return False
    o = i * F_PER
    for j in range(N_EDGE):  # another sensor off the odometry too: a slip, not sensor i
        if j != i and fm[j * F_PER + F_ISO] <= 0.0 and fm[j * F_PER + F_NIS] > threshold:
            return False
    if fm[o + F_NIS] > threshold:
        isolate(fm, i, t)
        fm[M_USE + i] = 0.0
        return True
    return False


@jitable(refcount=False)
def keep_creep(fm, xh, c0, t, window):
    """Every ``window`` [s], keep the creep twist (``xh[c0:c0 + 3]``) in the ring."""
    if t - fm[M_SNAP_T] < window and fm[M_SNAP_T] > 0.0:
        return
    j = int(fm[M_SNAP_I])
    if fm[M_SNAP_T] <= 0.0:  # the first: the whole ring
        for m in range(N_SNAP):
            for c in range(3):
                fm[M_SNAP + 3 * m + c] = xh[c0 + c]
    for c in range(3):
        fm[M_SNAP + 3 * j + c] = xh[c0 + c]
    fm[M_SNAP_T] = t
    fm[M_SNAP_I] = (j + 1) % N_SNAP


@jitable(refcount=False)
def restore_creep(fm, xh, c0):
    """A sensor was found faulty: the creep twist goes back to the oldest kept, 3 to 4
    windows old (the readings of the faulty sensor dragged it while the fault went unseen)."""
    j = int(fm[M_SNAP_I])  # the next slot is the oldest
    for c in range(3):
        xh[c0 + c] = fm[M_SNAP + 3 * j + c]


@jitable(refcount=False)
def hold_no_creep(xh, c0):
    """While a sensor is out the creep twist ``xh[c0:c0 + 3]`` on top of the contact
    model's is zero: the model's creep (``ekf.model_creep``) follows the motion, and stops
    with it; a residual held from before the fault would be dead-reckoned at rest too."""
    for c in range(3):
        xh[c0 + c] = 0.0


@jitable(refcount=False)
def freeze_creep(p, c0):
    """The creep twist is held (:func:`hold_no_creep`) while a sensor is out: the filter's
    covariance takes it as known, its rows and columns ``p[c0:c0 + 3]`` zero, so that no
    reading's innovation is put into it, nor, through its correlations, into the pose."""
    n = p.shape[0]
    for c in range(c0, c0 + 3):
        for m in range(n):
            p[c, m] = 0.0
            p[m, c] = 0.0


def isolation_summary(fm, names) -> dict:
    """The summary's isolation figures: the sensors isolated at some time, and per sensor
    the time isolated [s], the isolations and the time of the first [s]; the samples the
    monitor read as a nip slip and the time of the first [s] (None: none)."""
    out_names, t_iso, n_iso, first = [], {}, {}, {}
    for i, name in enumerate(names):
        o = i * F_PER
        n = int(fm[o + F_ISO_N])
        if n > 0:
            out_names.append(name)
            t_iso[name] = float(fm[o + F_ISO_T])
            n_iso[name] = n
            first[name] = float(fm[o + F_FIRST])
    return {"edge_sensors_isolated": out_names, "edge_isolated_s": t_iso,
            "edge_isolations": n_iso, "edge_first_isolated_at_s": first,
            "nip_slip_samples": int(fm[M_SLIPS]),
            "nip_slip_first_at_s": float(fm[M_SLIP_T]) if fm[M_SLIPS] > 0 else None}
