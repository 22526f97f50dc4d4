"""The on-board planner's run-time part: a plan library interpolated, then shot onto the target.

Everything here is a plain-float ``@jitable`` kernel over flat arrays, so that
numba runs it in Python and :mod:`sheetsteer.export.ctranslate` can print it
as C.  The library (built offline by :mod:`sheetsteer.planning.library`) holds
the tracked plan (:func:`sheetsteer.planning.cache.plan_of`) of every node of a
rectilinear grid of start poses, each as its held inputs in *normalized time*
s = t / T.  From a start pose the kernel

1. finds the grid cell and the trilinear weights of its 8 nodes
   (outside the box, or a cell with a node that has no plan: a fallback
   status);
2. blends the 8 normalized input sequences with those weights;
3. **shoots**: the blend of neighbouring optimal plans does not end exactly
   at the target (a lateral miss of up to ~1 mm on a coarse grid), so the
   point at which the library is interpolated, q, is moved by a Newton
   iteration (finite-difference Jacobian once, then Broyden updates) until
   the blended inputs, integrated from the *true* start pose, end on the
   target (1e-7 mm, 1e-9 rad).  At a node the blend is the node's own plan
   and the iteration only takes up the collocation's own end error.  Rest to
   rest, where the blend breaks the nips' compatibility (delta = 0: the two
   nips' lateral surface speeds agree; every node's plan meets it, a blend of
   plans whose wheel reversals fall at other times does not), the shooting is
   run a second time on the blend made compatible (:func:`make_compatible`),
   and that plan is taken unless it is more than ``COMPATIBLE_T_RATIO`` times
   slower (in effect always: see there);
4. times the path: T is the least time that keeps the wheel speeds,
   accelerations and steering rates within the tracked limits (the planner's
   ``plan_limit_fraction`` of each).  Rest to rest the kinematics are
   driftless, so the integrated path does not depend on T and the shooting
   integrates at T = 1; on the fly the fitted T enters the shooting;
5. checks the result against the full actuator limits and the sheet staying
   under the nips, and writes the reference table of
   :mod:`sheetsteer.control.plan_reference` (the layout the automaton reads),
   knots from the same fixed-step RK4 integration.

Normalized inputs.  Rest to rest a plan run c times slower is the same path
(wheel speeds / c, accelerations / c^2, steering rates / c), so the library
stores U = (theta1_ddot T^2, theta2_ddot T^2, phi1_dot T, phi2_dot T), which
is the same for every time scaling of one path, and near the trivial node
(start = target: U = 0) the blend shrinks the path and T with it, as the
optimum does.  On the fly the same U: the time-optimal plans there are
bang-bang at the limits with T ~ sqrt(error) near the fold of the box (a
start aligned at the nips), the blend of U is linear in the weights, the
displacement it gives about quadratic, so the shooting's weights, and with
them T, follow the square root.

Library layout (``lib``, float64): :class:`LibField` header entries, then per
node (index ((i0 * n1) + i1) * n2 + i2) ``NODE_HEAD + 4 N`` numbers: ok (1: the
node has a plan), T [s], then U interval-major (U[k, c] at ``4 k + c``).
Units: mm, rad, s; the start pose axes are offsets from the target.
"""

from __future__ import annotations

import math
from enum import IntEnum

from sheetsteer.control import plan_reference as tab
from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen

#: version of the library layout (a header entry; a loaded library must match)
LIBRARY_VERSION = 3


class LibField(IntEnum):
    """Header entries of the packed plan library."""

    VERSION = 0  #: :data:`LIBRARY_VERSION`
    N = 1  #: plan intervals per node
    M = 2  #: integration steps (and table knots) per interval
    N0 = 3  #: nodes along the x offset
    N1 = 4  #: nodes along the y offset
    N2 = 5  #: nodes along the skew offset
    LO0 = 6  #: first node's x offset [mm]
    LO1 = 7  #: first node's y offset [mm]
    LO2 = 8  #: first node's skew offset [rad]
    STEP0 = 9  #: node spacing in x [mm]
    STEP1 = 10  #: node spacing in y [mm]
    STEP2 = 11  #: node spacing in skew [rad]
    X_TARGET = 12  #: target x at t = 0 of the schedule [mm]
    Y_TARGET = 13  #: target y [mm]
    PHI_TARGET = 14  #: target skew [rad]
    SPEED = 15  #: process speed [mm/s] (0: rest to rest)
    R = 16  #: wheel radius [mm]
    B = 17  #: half nip spacing [mm]
    WHEEL_SPEED = 18  #: tracked wheel speed limit [rad/s] (the planner's fraction)
    WHEEL_ACCEL = 19  #: tracked wheel acceleration limit [rad/s^2]
    STEER = 20  #: tracked steering limit [rad]
    STEER_RATE = 21  #: tracked steering rate limit [rad/s]
    WHEEL_SPEED_MAX = 22  #: the actuator's wheel speed limit [rad/s]
    WHEEL_ACCEL_MAX = 23  #: the actuator's wheel acceleration limit [rad/s^2]
    STEER_MAX = 24  #: the actuator's steering limit [rad]
    STEER_RATE_MAX = 25  #: the actuator's steering rate limit [rad/s]
    HALF_LENGTH = 26  #: half sheet length less the nip margin [mm]
    HALF_WIDTH = 27  #: half sheet width less the nip margin [mm]
    SHEAR = 28  #: the second axis is the y offset plus SHEAR times the skew offset [mm/rad]


#: header length of the library (room for growth)
LIB_HEADER = 32
#: numbers before a node's inputs: ok, T
NODE_HEAD = 2


class OnboardStatus(IntEnum):
    """What the on-board planner did; anything but PLANNED means the paper's reference."""

    PLANNED = 0  #: a plan, feasible, ending on the target
    OUTSIDE_BOX = 1  #: the start lies outside the library's box
    NO_NODE_PLAN = 2  #: a node of the start's cell has no plan (the planner found none)
    NO_CONVERGENCE = 3  #: the shooting did not reach the target
    LIMITS = 4  #: the plan would exceed an actuator limit
    OFF_SHEET = 5  #: the plan would carry a nip off the sheet
    #: the plan would end after the scenario's time budget t_end_s (set by
    #: :func:`sheetsteer.planning.onboard.plan_onboard`; the C controller has no budget)
    WINDOW = 6

#: the statuses as the kernel returns them (floats)
_PLANNED = float(OnboardStatus.PLANNED)
_OUTSIDE_BOX = float(OnboardStatus.OUTSIDE_BOX)
_NO_NODE_PLAN = float(OnboardStatus.NO_NODE_PLAN)
_NO_CONVERGENCE = float(OnboardStatus.NO_CONVERGENCE)
_LIMITS = float(OnboardStatus.LIMITS)
_OFF_SHEET = float(OnboardStatus.OFF_SHEET)

#: Newton/Broyden iterations of the shooting, at most
MAX_SHOTS = 12
#: the shooting's tolerance on the end pose [mm] and skew [rad]
END_TOL_MM = 1e-7
END_TOL_RAD = 1e-9
#: how far beyond the box (in node spacings) the shooting may move the interpolation point:
#: a start on the box's edge may need the blend of a point just outside it to reach the target
#: (at 0.5, a core-box start near the corner (-20, 10, -5) needed 0.57 and fell back; the
#: plan found is checked like any other: on the target, within the limits, on the sheet)
EXTRAPOLATE_MAX = 1.0
#: finite-difference step of the shooting's Jacobian, in node spacings
FD_STEP = 1e-4
#: slack on the actuator limits' test (rounding of the time fit)
LIMIT_SLACK = 1e-9


def table_size(n_intervals: int, per_interval: int) -> int:
    """Length of the reference table the kernel writes for this grid."""
    return tab.HEADER + (n_intervals * per_interval + 1) * tab.N_COLS


@jitable(refcount=False)
def node_offset(lib, i0, i1, i2):
    """Start of node (i0, i1, i2)'s record in ``lib``."""
    n = int(lib[LibField.N])
    n1 = int(lib[LibField.N1])
    n2 = int(lib[LibField.N2])
    return LIB_HEADER + ((i0 * n1 + i1) * n2 + i2) * (NODE_HEAD + 4 * n)


@jitable(refcount=False)
def _axis(lib, v, ax):
    """(cell index, fraction) of v on axis ax, and its distance outside the box in node
    spacings (0 inside).  Outside, the cell is the edge one and the fraction leaves [0, 1]
    (a linear extrapolation, which only the shooting's iterates use)."""
    n = int(lib[LibField.N0 + ax])
    lo = lib[LibField.LO0 + ax]
    step = lib[LibField.STEP0 + ax]
    u = (v - lo) / step
    out = 0.0
    if u < 0.0:
        out = -u
    if u > n - 1.0:
        out = u - (n - 1.0)
    i = int(math.floor(u))
    if i > n - 2:
        i = n - 2
    if i < 0:
        i = 0
    return i, u - i, out


@jitable(refcount=False)
def blend(lib, q0, q1, q2, out):
    """Trilinear blend of the library at offsets (q0 [mm], q1 [mm], q2 [rad]) into ``out``.

    The grid's second axis is q1 + SHEAR q2 (:class:`LibField`).  Outside the box the
    edge cell is extrapolated linearly (see :func:`_axis`).

    ``out`` (4 N) receives the blended normalized inputs.  Returns (T blended
    [s], distance outside the box in node spacings (0 inside), 1.0 if every
    node of the cell has a plan else 0.0).
    """
    n = int(lib[LibField.N])
    i0, f0, o0 = _axis(lib, q0, 0)
    i1, f1, o1 = _axis(lib, q1 + lib[LibField.SHEAR] * q2, 1)
    i2, f2, o2 = _axis(lib, q2, 2)
    for j in range(4 * n):
        out[j] = 0.0
    t_blend = 0.0
    ok = 1.0
    for a in range(2):
        for bb in range(2):
            for d in range(2):
                w = (f0 if a == 1 else 1.0 - f0) * (f1 if bb == 1 else 1.0 - f1) \
                    * (f2 if d == 1 else 1.0 - f2)
                base = node_offset(lib, i0 + a, i1 + bb, i2 + d)
                if lib[base] < 0.5:
                    ok = 0.0
                if w != 0.0:
                    t_blend += w * lib[base + 1]
                    for j in range(4 * n):
                        out[j] += w * lib[base + NODE_HEAD + j]
    return t_blend, max(o0, max(o1, o2)), ok


@jitable(refcount=False)
def _inputs(lib, U, k, T):
    """Interval k's held inputs [rad/s^2, rad/s^2, rad/s, rad/s] from the normalized U."""
    tt = T * T
    return U[4 * k] / tt, U[4 * k + 1] / tt, U[4 * k + 2] / T, U[4 * k + 3] / T


@jitable(refcount=False)
def shoot(lib, U, T, x0, y0, phi0, table, store):
    """Integrate the held inputs U over [0, T] from the pose (x0, y0, phi0), at rest or at speed.

    Fixed-step RK4, ``M`` steps per interval; the wheel speeds and steering
    angles are linear in time under a held input (exact).  With ``store`` the
    state at every step (the table's knots) is written into ``table``'s rows:
    x, y, phi in their value columns, the steering angles and wheel speeds in
    theirs.  Returns the end pose (x, y, phi).

    The twist takes the steering angles' cosines and sines
    (``sheet_twist_trig``).  Over an interval each angle grows by the same half
    step at every RK4 half step, so they are those of the interval's start,
    turned by the half step's rotation (cosine and sine once per interval and
    nip): four cosine-sine pairs per interval where the twist's own trig took
    eight per RK4 step (74 % of a shot's time).  The rotations' rounding stays
    at a few 1e-16 over the ``2 M`` half steps; the angles themselves, stored
    in the table, are accumulated as before.
    """
    n = int(lib[LibField.N])
    m = int(lib[LibField.M])
    r = lib[LibField.R]
    b = lib[LibField.B]
    h = T / n
    dt = h / m
    x = x0
    y = y0
    f = phi0
    w1 = lib[LibField.SPEED] / r
    w2 = w1
    s1 = 0.0
    s2 = 0.0
    if store:
        _store_knot(table, 0, x, y, f, w1, w2, s1, s2)
    for k in range(n):
        a1, a2, r1, r2 = _inputs(lib, U, k, T)
        c1 = math.cos(s1)  # the angles' cosines and sines at the step's start
        n1 = math.sin(s1)
        c2 = math.cos(s2)
        n2 = math.sin(s2)
        hc1 = math.cos(0.5 * dt * r1)  # the half step's rotation
        hn1 = math.sin(0.5 * dt * r1)
        hc2 = math.cos(0.5 * dt * r2)
        hn2 = math.sin(0.5 * dt * r2)
        for j in range(m):
            hw1 = w1 + 0.5 * dt * a1
            hw2 = w2 + 0.5 * dt * a2
            ew1 = w1 + dt * a1
            ew2 = w2 + dt * a2
            es1 = s1 + dt * r1
            es2 = s2 + dt * r2
            mc1 = c1 * hc1 - n1 * hn1  # at the midpoint
            mn1 = n1 * hc1 + c1 * hn1
            mc2 = c2 * hc2 - n2 * hn2
            mn2 = n2 * hc2 + c2 * hn2
            ec1 = mc1 * hc1 - mn1 * hn1  # at the step's end
            en1 = mn1 * hc1 + mc1 * hn1
            ec2 = mc2 * hc2 - mn2 * hn2
            en2 = mn2 * hc2 + mc2 * hn2
            k1x, k1y, k1f = gen.sheet_twist_trig(x, y, w1, w2, c1, n1, c2, n2, r, b)
            k2x, k2y, k2f = gen.sheet_twist_trig(x + 0.5 * dt * k1x, y + 0.5 * dt * k1y,
                                                 hw1, hw2, mc1, mn1, mc2, mn2, r, b)
            k3x, k3y, k3f = gen.sheet_twist_trig(x + 0.5 * dt * k2x, y + 0.5 * dt * k2y,
                                                 hw1, hw2, mc1, mn1, mc2, mn2, r, b)
            k4x, k4y, k4f = gen.sheet_twist_trig(x + dt * k3x, y + dt * k3y,
                                                 ew1, ew2, ec1, en1, ec2, en2, r, b)
            x += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y += dt / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            f += dt / 6.0 * (k1f + 2.0 * k2f + 2.0 * k3f + k4f)
            w1 = ew1
            w2 = ew2
            s1 = es1
            s2 = es2
            c1 = ec1
            n1 = en1
            c2 = ec2
            n2 = en2
            if store:
                _store_knot(table, k * m + j + 1, x, y, f, w1, w2, s1, s2)
    return x, y, f


@jitable(refcount=False)
def _store_knot(table, i, x, y, f, w1, w2, s1, s2):
    row = tab.HEADER + i * tab.N_COLS
    table[row + tab.COL_X] = x
    table[row + tab.COL_Y] = y
    table[row + tab.COL_PHI] = f
    table[row + tab.COL_STEER] = s1
    table[row + tab.COL_STEER + 2] = s2
    table[row + tab.COL_WHEEL] = w1
    table[row + tab.COL_WHEEL + 2] = w2


#: Newton steps of :func:`make_compatible`'s projection at each interval boundary
COMPATIBLE_STEPS = 3
#: how much cheaper a wheel move is than a steering move of the same relative size
#: (:func:`make_compatible`): the time fit grows as the square root of an acceleration's
#: excess over its limit, and linearly with a steering rate's
COMPATIBLE_WHEEL_WEIGHT = 2.0
#: the compatibility error |delta| [mm/s] a plan may keep (:func:`make_compatible`)
COMPATIBLE_BAND_MM_S = 1.0
#: the compatible plan is taken when its duration is at most this times the blend's.  In
#: effect always: over the core box (bench_onboard.py, 208 poses) a limit of 1.2 left 17 runs
#: that never converge, 1.5 left 14 and none left 6 (the incompatible blends' plan-end misses
#: cost more than the compatible plans' longer T; measured when only the steering moved, whose
#: plans were up to 9.9 times IPOPT's T, 2.0 since the wheels move too); the constant is the
#: knob to weigh them
COMPATIBLE_T_RATIO = 1e3


@jitable(refcount=False)
def _compat_error(W1, W2, S1, S2):
    return W1 * math.sin(S1) - W2 * math.sin(S2)


@jitable(refcount=False)
def compat_excess(lib, U, T):
    """Largest |W1 sin S1 - W2 sin S2| over the interval boundaries less the band [-].

    W, S: the normalized wheel speeds and the steering angles of U; the band is
    ``COMPATIBLE_BAND_MM_S`` at duration T [s] (:func:`make_compatible`).  <= 0: the plan is
    compatible to the band.
    """
    n = int(lib[LibField.N])
    band = COMPATIBLE_BAND_MM_S * T / lib[LibField.R]
    W1 = 0.0
    W2 = 0.0
    S1 = 0.0
    S2 = 0.0
    worst = 0.0
    for k in range(n):
        W1 += U[4 * k] / n
        W2 += U[4 * k + 1] / n
        S1 += U[4 * k + 2] / n
        S2 += U[4 * k + 3] / n
        worst = max(worst, abs(_compat_error(W1, W2, S1, S2)))
    return worst - band


@jitable(refcount=False)
def make_compatible(lib, U, T):
    """Rest to rest: the blend moved onto the nips' compatibility, in place.

    The sheet is rigid, so the two nips' lateral surface speeds must agree:
    delta = r (theta1_dot sin phi1 - theta2_dot sin phi2) = 0 (the model's
    ``constraint_error``).  Every node's plan meets it; a blend of them does not (up to
    10 mm/s over the core box): at a wheel's reversal the other nip's steering must pass
    through zero, or the other wheel reverse at the same instant, and in a blend the
    reversals and the zero crossings fall apart, so the pose path asks for a lateral
    speed from a wheel at rest, which q1 follows only with its steering saturated (the
    plan-end misses of tens of um).

    At each interval boundary the normalized wheel speeds and steering angles
    (W1, W2, S1, S2) are moved by Gauss-Newton steps of least weighted norm onto
    |W1 sin S1 - W2 sin S2| <= the band (``COMPATIBLE_BAND_MM_S`` at the duration ``T``
    [s]; rest to rest W scales with 1/T for both wheels alike, so the condition does not
    depend on T otherwise), and the held inputs (wheel accelerations, steering rates) are
    rebuilt from the moved values; the ends (at rest, straight) are kept.  The weights
    make a move cost what it adds to the inputs relative to their tracked limits: a
    steering move dS changes the adjacent steering rates by dS N against the limit
    rmax T, a wheel move dW the accelerations by dW N against amax T^2.  So near a
    wheel's reversal (W small: moving the steering would need a spike in its rate) the
    wheels move, aligning the two reversals, and where the steering is near zero it
    moves.  (Moving the steering alone, as before, stretched some core plans 2.4-9.9 times
    by their rate spikes at the reversals.)  The moved inputs may still be faster than the
    blend's, so the time fit may grow (:func:`onboard_plan` weighs that).  On the fly
    (the wheels' speed v/r + W/T depends on T) nothing is done.
    """
    if lib[LibField.SPEED] > 0.0:
        return
    n = int(lib[LibField.N])
    band = COMPATIBLE_BAND_MM_S * T / lib[LibField.R]
    ws = lib[LibField.STEER_RATE] * T / n  # a steering move's scale (its rate at the limit)
    ww = COMPATIBLE_WHEEL_WEIGHT * lib[LibField.WHEEL_ACCEL] * T * T / n  # a wheel move's
    ws2 = ws * ws
    ww2 = ww * ww
    W1 = 0.0
    W2 = 0.0
    S1 = 0.0
    S2 = 0.0
    P1 = 0.0
    P2 = 0.0
    Q1 = 0.0
    Q2 = 0.0
    for k in range(n):
        W1 += U[4 * k] / n
        W2 += U[4 * k + 1] / n
        S1 += U[4 * k + 2] / n
        S2 += U[4 * k + 3] / n
        c1 = S1
        c2 = S2
        v1 = W1
        v2 = W2
        if k < n - 1:
            for _ in range(COMPATIBLE_STEPS):
                g = _compat_error(v1, v2, c1, c2)
                g = g - min(max(g, -band), band)
                if g == 0.0:  # within the band: this and every further step moves nothing
                    break
                g1 = v1 * math.cos(c1)
                g2 = -v2 * math.cos(c2)
                h1 = math.sin(c1)
                h2 = -math.sin(c2)
                nn = ws2 * (g1 * g1 + g2 * g2) + ww2 * (h1 * h1 + h2 * h2)
                if nn > 0.0:
                    c1 -= g * ws2 * g1 / nn
                    c2 -= g * ws2 * g2 / nn
                    v1 -= g * ww2 * h1 / nn
                    v2 -= g * ww2 * h2 / nn
        U[4 * k] = (v1 - Q1) * n
        U[4 * k + 1] = (v2 - Q2) * n
        U[4 * k + 2] = (c1 - P1) * n
        U[4 * k + 3] = (c2 - P2) * n
        P1 = c1
        P2 = c2
        Q1 = v1
        Q2 = v2


@jitable(refcount=False)
def _residual(lib, U, q0, q1, q2, x0, y0, phi0, table, compat):
    """End-pose miss of the library blended at (q0, q1, q2), integrated from the start.

    With ``compat`` > 0.5 the blend is made compatible first (:func:`make_compatible`).

    Returns (miss in x [mm], y [mm], skew [rad] times b [mm], T [s], distance outside
    the box, cell ok).  Rest to rest the path is integrated at T = 1 (its end pose
    does not depend on T); on the fly at the fitted T (:func:`time_fit`), and x is compared with the
    schedule's x_T + v T.
    """
    t_blend, out, ok = blend(lib, q0, q1, q2, U)
    if compat > 0.5:
        make_compatible(lib, U, t_blend)
    speed = lib[LibField.SPEED]
    T = 1.0
    if speed > 0.0:
        T, _ = time_fit(lib, U)
    x, y, f = shoot(lib, U, T, x0, y0, phi0, table, False)
    b = lib[LibField.B]
    return (x - (lib[LibField.X_TARGET] + speed * T), y - lib[LibField.Y_TARGET],
            (f - lib[LibField.PHI_TARGET]) * b, T, out, ok)


@jitable(refcount=False)
def _solve3(j, r0, r1, r2):
    """x with J x = r for the row-major 3 x 3 ``j`` (Cramer's rule); (0, 0, 0, 0) if singular."""
    c00 = j[4] * j[8] - j[5] * j[7]
    c01 = j[5] * j[6] - j[3] * j[8]
    c02 = j[3] * j[7] - j[4] * j[6]
    det = j[0] * c00 + j[1] * c01 + j[2] * c02
    if det == 0.0 or not math.isfinite(det):
        return 0.0, 0.0, 0.0, 0.0
    a0 = (r0 * c00 + r1 * (j[2] * j[7] - j[1] * j[8]) + r2 * (j[1] * j[5] - j[2] * j[4])) / det
    a1 = (r0 * c01 + r1 * (j[0] * j[8] - j[2] * j[6]) + r2 * (j[2] * j[3] - j[0] * j[5])) / det
    a2 = (r0 * c02 + r1 * (j[1] * j[6] - j[0] * j[7]) + r2 * (j[0] * j[4] - j[1] * j[3])) / det
    return a0, a1, a2, 1.0


@jitable(refcount=False)
def _small(lib, e0, e1, e2):
    b = lib[LibField.B]
    return abs(e0) <= END_TOL_MM and abs(e1) <= END_TOL_MM and abs(e2) <= END_TOL_RAD * b


@jitable(refcount=False)
def _speed_time(W, w0, wmax):
    """Least T with |w0 + W / T| <= wmax (w0 = v / r < wmax, the wheels' speed at the ends)."""
    if W > 0.0:
        return W / (wmax - w0)
    return -W / (wmax + w0)


@jitable(refcount=False)
def time_fit(lib, U):
    """The least T [s] at which the normalized inputs U meet the tracked limits.

    Wheel speed theta_dot = v / r + W / T (W the running sum of U / N, at the nodes
    where it peaks), acceleration U / T^2, steering rate U / T.  Returns (T,
    largest |steering| [rad]: the path's, whatever T).
    """
    n = int(lib[LibField.N])
    w0 = lib[LibField.SPEED] / lib[LibField.R]
    wmax = lib[LibField.WHEEL_SPEED]
    amax = lib[LibField.WHEEL_ACCEL]
    rmax = lib[LibField.STEER_RATE]
    W1 = 0.0
    W2 = 0.0
    S1 = 0.0
    S2 = 0.0
    T = 0.0
    steer = 0.0
    for k in range(n):
        T = max(T, math.sqrt(max(abs(U[4 * k]), abs(U[4 * k + 1])) / amax))
        T = max(T, max(abs(U[4 * k + 2]), abs(U[4 * k + 3])) / rmax)
        W1 += U[4 * k] / n
        W2 += U[4 * k + 1] / n
        S1 += U[4 * k + 2] / n
        S2 += U[4 * k + 3] / n
        T = max(T, max(_speed_time(W1, w0, wmax), _speed_time(W2, w0, wmax)))
        steer = max(steer, max(abs(S1), abs(S2)))
    return T, steer


@jitable(refcount=False)
def _q1_accel(x, y, f, w1, w2, s1, s2, u0, u1, u2, u3, r, b):
    """(x'', y'', phi'') = (C1 + E1 u)[:3] of eq. (35) under the held input u."""
    c = gen.drift_q1(x, y, f, w1, w2, s1, s2, r, b)
    e = gen.decoupling_q1(x, y, f, w1, w2, s1, s2, r, b)
    return (c[0] + e[0] * u0 + e[1] * u1 + e[2] * u2 + e[3] * u3,
            c[1] + e[4] * u0 + e[5] * u1 + e[6] * u2 + e[7] * u3,
            c[2] + e[8] * u0 + e[9] * u1 + e[10] * u2 + e[11] * u3)


@jitable(refcount=False)
def _put3(table, at, a, b, c):
    """An output's slope and both one-sided curvatures, at ``at`` .. ``at + 2``."""
    table[at] = a
    table[at + 1] = b
    table[at + 2] = c


@jitable(refcount=False)
def _fill_derivatives(lib, U, T, table):
    """The table's header and its slope, curvature and rate columns, from the stored knots.

    As :func:`sheetsteer.planning.tracking.reference_table`: velocities the
    model's twist at the knot, accelerations C1 + E1 u under the inputs held on
    either side, the steering and wheel rates right-continuous.  Returns the
    largest ratio of an input or wheel speed to its actuator limit, and 1.0 if
    both nips stay under the sheet at every knot (else 0.0).
    """
    n = int(lib[LibField.N])
    m = int(lib[LibField.M])
    r = lib[LibField.R]
    b = lib[LibField.B]
    half_l = lib[LibField.HALF_LENGTH]
    half_w = lib[LibField.HALF_WIDTH]
    n_knots = n * m + 1
    worst = 0.0
    on_sheet = 1.0
    for i in range(n_knots):
        row = tab.HEADER + i * tab.N_COLS
        x = table[row + tab.COL_X]
        y = table[row + tab.COL_Y]
        f = table[row + tab.COL_PHI]
        s1 = table[row + tab.COL_STEER]
        s2 = table[row + tab.COL_STEER + 2]
        w1 = table[row + tab.COL_WHEEL]
        w2 = table[row + tab.COL_WHEEL + 2]
        k_right = min(int(i / m), n - 1)  # i, m >= 0: truncation is the floor
        k_left = int((i - 1) / m) if i > 0 else 0
        ur0, ur1, ur2, ur3 = _inputs(lib, U, k_right, T)
        ul0, ul1, ul2, ul3 = _inputs(lib, U, k_left, T)
        if i == n_knots - 1:
            ur0, ur1, ur2, ur3 = 0.0, 0.0, 0.0, 0.0
        if i == 0:
            ul0, ul1, ul2, ul3 = 0.0, 0.0, 0.0, 0.0
        vx, vy, vf = gen.sheet_twist(x, y, f, w1, w2, s1, s2, r, b)
        lx, ly, lf = _q1_accel(x, y, f, w1, w2, s1, s2, ul0, ul1, ul2, ul3, r, b)
        rx, ry, rf = _q1_accel(x, y, f, w1, w2, s1, s2, ur0, ur1, ur2, ur3, r, b)
        _put3(table, row + tab.COL_X + 1, vx, lx, rx)
        _put3(table, row + tab.COL_Y + 1, vy, ly, ry)
        _put3(table, row + tab.COL_PHI + 1, vf, lf, rf)
        table[row + tab.COL_STEER + 1] = ur2
        table[row + tab.COL_STEER + 3] = ur3
        table[row + tab.COL_WHEEL + 1] = ur0
        table[row + tab.COL_WHEEL + 3] = ur1
        worst = max(worst, max(abs(w1), abs(w2)) / lib[LibField.WHEEL_SPEED_MAX])
        worst = max(worst, max(abs(s1), abs(s2)) / lib[LibField.STEER_MAX])
        worst = max(worst, max(abs(ur0), abs(ur1)) / lib[LibField.WHEEL_ACCEL_MAX])
        worst = max(worst, max(abs(ur2), abs(ur3)) / lib[LibField.STEER_RATE_MAX])
        c = math.cos(f)
        s = math.sin(f)
        for side in range(2):
            py = b if side == 0 else -b
            us = -c * x + s * (py - y)
            vs = s * x + c * (py - y)
            if abs(us) > half_l or abs(vs) > half_w:
                on_sheet = 0.0
    table[0] = n_knots
    table[1] = T / n / m
    table[2] = T
    table[3] = lib[LibField.SPEED]
    table[tab.T_STOP] = tab.table_stop_time(table, 0)
    return worst, on_sheet


@jitable(refcount=False)
def _shooting(lib, q0, q1, q2, x0, y0, phi0, U, jac, table, compat):
    """The shooting from the interpolation point (q0, q1, q2) (module doc, step 3).

    Returns (status, q0, q1, q2, shots): PLANNED when the blend at the returned point,
    made compatible when ``compat`` > 0.5 (:func:`make_compatible`), ends on the target;
    U then holds its inputs.
    """
    s0 = lib[LibField.STEP0]
    s1 = lib[LibField.STEP1]
    s2 = lib[LibField.STEP2]
    e0, e1, e2, T, out, ok = _residual(lib, U, q0, q1, q2, x0, y0, phi0, table, compat)
    shots = 1.0
    if ok < 0.5:
        return _NO_NODE_PLAN, q0, q1, q2, shots
    done = _small(lib, e0, e1, e2)
    status = _PLANNED
    if not done:  # the Jacobian in node spacings, by forward differences
        for a in range(3):
            d0 = FD_STEP * s0 if a == 0 else 0.0
            d1 = FD_STEP * s1 if a == 1 else 0.0
            d2 = FD_STEP * s2 if a == 2 else 0.0
            g0, g1, g2, _, _, _ = _residual(lib, U, q0 + d0, q1 + d1, q2 + d2, x0, y0, phi0,
                                            table, compat)
            shots += 1.0
            jac[a] = (g0 - e0) / FD_STEP
            jac[3 + a] = (g1 - e1) / FD_STEP
            jac[6 + a] = (g2 - e2) / FD_STEP
    for _ in range(MAX_SHOTS):
        if not done and status == _PLANNED:
            a0, a1, a2, regular = _solve3(jac, -e0, -e1, -e2)
            if regular < 0.5:
                status = _NO_CONVERGENCE
            else:
                q0 += a0 * s0
                q1 += a1 * s1
                q2 += a2 * s2
                g0, g1, g2, T, out, ok = _residual(lib, U, q0, q1, q2, x0, y0, phi0, table, compat)
                shots += 1.0
                if ok < 0.5:
                    status = _NO_NODE_PLAN
                elif out > EXTRAPOLATE_MAX:
                    status = _NO_CONVERGENCE
                else:  # Broyden's update of the Jacobian along the step taken
                    nrm = a0 * a0 + a1 * a1 + a2 * a2
                    d0 = g0 - e0 - (jac[0] * a0 + jac[1] * a1 + jac[2] * a2)
                    d1 = g1 - e1 - (jac[3] * a0 + jac[4] * a1 + jac[5] * a2)
                    d2 = g2 - e2 - (jac[6] * a0 + jac[7] * a1 + jac[8] * a2)
                    if nrm > 0.0:
                        jac[0] += d0 * a0 / nrm
                        jac[1] += d0 * a1 / nrm
                        jac[2] += d0 * a2 / nrm
                        jac[3] += d1 * a0 / nrm
                        jac[4] += d1 * a1 / nrm
                        jac[5] += d1 * a2 / nrm
                        jac[6] += d2 * a0 / nrm
                        jac[7] += d2 * a1 / nrm
                        jac[8] += d2 * a2 / nrm
                    e0, e1, e2 = g0, g1, g2
                    done = _small(lib, e0, e1, e2)
    if status == _PLANNED and not done:
        status = _NO_CONVERGENCE
    return status, q0, q1, q2, shots


@jitable(refcount=False)
def onboard_plan(lib, x0, y0, phi0, U, jac, table):
    """Plan the maneuver from the start pose (x0 [mm], y0 [mm], phi0 [rad]) on board.

    Parameters
    ----------
    lib : float array
        The packed library (module docstring).
    x0, y0, phi0 : float
        The start pose (measured or estimated) [mm, mm, rad].
    U : float array (4 N)
        Work: receives the plan's normalized inputs.
    jac : float array (9)
        Work: the shooting's Jacobian.
    table : float array (:func:`table_size`)
        Receives the reference table of :mod:`sheetsteer.control.plan_reference`
        (valid only when the status is PLANNED).

    Returns
    -------
    status : float
        An :class:`OnboardStatus` value.
    T : float
        The plan's duration [s] (0 unless PLANNED).
    worst : float
        Largest ratio of an input, wheel speed or steering angle to its actuator
        limit (<= 1 when PLANNED; 0 where nothing was planned).
    shots : float
        Residual evaluations of the shooting (each an integration).
    """
    xt = lib[LibField.X_TARGET]
    yt = lib[LibField.Y_TARGET]
    pt = lib[LibField.PHI_TARGET]
    q0 = x0 - xt
    q1 = y0 - yt
    q2 = phi0 - pt
    _, _, out0 = _axis(lib, q0, 0)
    _, _, out1 = _axis(lib, q1 + lib[LibField.SHEAR] * q2, 1)
    _, _, out2 = _axis(lib, q2, 2)
    if max(out0, max(out1, out2)) > 1e-9:
        return _OUTSIDE_BOX, 0.0, 0.0, 0.0
    status, a0, a1, a2, shots = _shooting(lib, q0, q1, q2, x0, y0, phi0, U, jac, table, 0.0)
    if status != _PLANNED:
        return status, 0.0, 0.0, shots
    T, _ = time_fit(lib, U)
    if lib[LibField.SPEED] <= 0.0 and T > 0.0 and compat_excess(lib, U, T) > 0.0:
        # the blend breaks the nips' compatibility: its compatible variant, if not much slower
        st_c, _, _, _, shots_c = _shooting(lib, q0, q1, q2, x0, y0, phi0, U, jac, table,
                                              1.0)
        shots += shots_c
        use = 0.0
        if st_c == _PLANNED:
            T_c, _ = time_fit(lib, U)
            if T_c <= COMPATIBLE_T_RATIO * T:
                use = 1.0
        if use < 0.5:  # back to the blend as it was (U from its final point)
            _residual(lib, U, a0, a1, a2, x0, y0, phi0, table, 0.0)
            shots += 1.0
    T, steer = time_fit(lib, U)
    if steer > lib[LibField.STEER_MAX] * (1.0 + LIMIT_SLACK):
        return _LIMITS, 0.0, steer / lib[LibField.STEER_MAX], shots
    if not T > 0.0:  # the start is the target: one knot (plan_reference's trivial table)
        shoot(lib, U, 1.0, x0, y0, phi0, table, True)
        table[0] = 1.0
        table[1] = 0.0
        table[2] = 0.0
        table[3] = lib[LibField.SPEED]
        table[tab.T_STOP] = math.inf if lib[LibField.SPEED] > 0.0 else 0.0
        return status, 0.0, 0.0, shots
    shoot(lib, U, T, x0, y0, phi0, table, True)
    worst, on_sheet = _fill_derivatives(lib, U, T, table)
    if worst > 1.0 + LIMIT_SLACK:
        return _LIMITS, 0.0, worst, shots
    if on_sheet < 0.5:
        return _OFF_SHEET, 0.0, worst, shots
    return status, T, worst, shots
