"""Wheel-speed readings of the encoders, and how the filter predicts them.

What the encoder interface hands the controller (``encoder_speed``, under
``sensing = "edges"``):

* ``"counts"``: the counts themselves (the wheel angle to the centre of its
  count); the filter makes the speed.  No speed reading.
* ``"window"``: a count difference over a window, z = (c(t) - c(t - W)) q / W,
  with q = 2 pi / counts_per_rev and c the count.  The window is a whole number
  of control periods, n = speed_window_s / T (the counts are latched at the
  samples; the scenario refuses another window).  It is the *mean* speed over [t - W, t]: under a
  constant acceleration, the speed at t - W/2, half a window late.
* ``"edge_timing"``: q / (the time between the last two count edges), the mean
  speed between those edges (the speed at their midpoint under a constant
  acceleration), with its age.  A sample with no new edge since the previous
  one gives **no reading** (at standstill, none at all), as does a pair of edges
  further apart than the capture timer's timeout (``encoder_timeout_s``; by default
  from the quantum, :func:`timing_timeout_samples`) or of
  opposite directions (a reversal).  The edge times are the capture timer's,
  quantized to its clock (``encoder_timer_mhz``).  No edge for a whole timeout
  is still a fact, though not a reading: the angle stayed inside one count, so
  the mean speed over the timeout lies within +-q/W.  The interface flags it
  (standstill; the controller's raw view reads 0), and the filter takes it as
  the mean speed 0 over [t - W, t] with the variance of that uniform bound,
  (q/W)^2 / 3.  Before the timeout, from a fifth of it after the last edge
  (:data:`STANDSTILL_FRACTION`: by default once q / (t - te) is within the at-rest
  limit), a sample without a new edge hands the **bound since the last edge**: the
  angle entered its count at te on the boundary the edge crossed, so the mean speed
  over [te, t] lies in [0, q / (t - te)) (going up; its mirror going down), handed as
  its midpoint with the uniform's variance (q / (t - te))^2 / 12 and both flags (a
  reading, and no edge).  The extended Kalman filter weighs it by that variance; the
  Luenberger observer's fixed gains cannot, and skip it.  Without it the compliant
  filter's wheel speeds went unobserved between an edge and the timeout (48 ms at
  65,536 counts), where the edge readings see only the sum of the wheels' speed and
  the creep states.

In both speed modes the interface hands the speed only, not the counts: the
filter does not read the wheel angle.

**The filter's model of a speed reading.**  Any reading here is the mean speed
over an interval [t1, t2] at or before the sample time t.  With the wheel
acceleration a(s) the filter believes (its own prediction, period by period:
the clamped command, and the stops), the mean is exactly

    z = theta_dot(t) - (1/(t2 - t1)) int_{t1}^{t2} int_s^t a(r) dr ds,

linear in the state (H = 1 on theta_dot), with a known offset the filter
integrates piece by piece over its history of per-period accelerations
(:func:`speed_offset`).  Its variance: the quantization (two counts for the
window, two timer ticks for the edge timing), plus what the filter's own
acceleration noise (density q_a) leaves between the reading and theta_dot(t),
q_a ((t2 - t1)/3 + (t - t2)) (the correlation with the prior is left out:
conservative).

The kernels are plain-float ``@jitable`` functions on arrays the caller owns:
``enc`` (:data:`N_ENC`), the readings and the per-wheel memory, and ``ehist``
(``(n_hist, 5)``, a ring of rows ``[t_k, c1 q, c2 q, a1, a2]`` per sample k: the
latched counts and the filter's accelerations over (t_{k-1}, t_k]).
"""

from __future__ import annotations

import math

from sheetsteer.jit import jitable
from sheetsteer.model.state import S

ENCODER_SPEEDS = ("counts", "window", "edge_timing")
COUNTS, WINDOW, EDGE_TIMING = 0, 1, 2

#: per-wheel slots of ``enc`` (after the four angle readings): the reading, its flag,
#: the interval it averages, the quantization variance, the last reading (held), the
#: last edge's time and count boundary, whether there was one, the wheel's angle
#: and speed at t = 0 (the counts before the run extrapolate from them), and the
#: edge timing's standstill flag (no edge for a whole timeout)
(W_Z, W_VALID, W_T1, W_T2, W_RQ, W_HELD, W_TE, W_LEVEL, W_HAS, W_TH0, W_THD0,
 W_STOP) = range(12)
W_PER = 12
W_BASE = 4
N_ENC = W_BASE + 2 * W_PER
#: columns of ``ehist``
H_T, H_C1, H_C2, H_A1, H_A2 = range(5)
N_HIST_COLS = 5


def window_samples(speed_window_s: float, period_s: float) -> int:
    """The window in control periods: max(1, round(W / T))."""
    return max(1, int(round(speed_window_s / period_s)))


def history_rows(speed_window_s: float, period_s: float) -> int:
    """Rows of ``ehist``: the window's samples, plus what an edge pair may span."""
    return window_samples(speed_window_s, period_s) + 3


#: the edge timing's standstill bound q/W chosen by default, as a fraction of the at-rest
#: limit (:func:`timing_timeout_samples`)
STANDSTILL_FRACTION = 0.2


def timing_timeout_samples(counts_per_rev: int, speed_window_s: float, timeout_s: float,
                           period_s: float, rest_tol_rad_s: float) -> int:
    """The ``edge_timing`` capture timer's timeout in control periods of ``period_s`` [s].

    ``timeout_s`` > 0: that timeout, rounded up to whole periods.  0: chosen from the
    standstill quantum q/W (q = 2 pi / ``counts_per_rev`` [rad]): the fewest periods n,
    and at least ``speed_window_s``'s (:func:`window_samples`), with
    q / (n T) <= :data:`STANDSTILL_FRACTION` x ``rest_tol_rad_s`` [rad/s], so that a wheel
    the standstill bound calls still is well within the at-rest limit (65,536 counts,
    2 kHz, 0.01 rad/s: n = 96, q/W = 0.0020 rad/s, against 0.019 rad/s at the 5 ms
    window).  Always >= 1.
    """
    if timeout_s > 0.0:
        return max(1, int(math.ceil(timeout_s / period_s - 1e-9)))
    q = 2.0 * math.pi / counts_per_rev
    need = int(math.ceil(q / (STANDSTILL_FRACTION * rest_tol_rad_s * period_s) - 1e-9))
    return max(window_samples(speed_window_s, period_s), need, 1)


@jitable(refcount=False)
def _hermite(t0, t1, y0, y1, d0, d1, s):
    """The cubic Hermite interpolant of (y0, d0) at t0 and (y1, d1) at t1, at s
    (exact for the wheel angle under a constant acceleration over the period)."""
    h = t1 - t0
    u = (s - t0) / h
    u2 = u * u
    u3 = u2 * u
    return ((2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * h * d0
            + (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * h * d1)


@jitable(refcount=False)
def _crossing(t0, t1, y0, y1, d0, d1, level, up, lo, hi):
    """The first time in (lo, hi] where the interpolant crosses the count boundary
    ``level`` (bisection): where the angle reaches it going up (``up``), or falls below it
    going down, as the count changes (floor(angle / q)).  ``lo`` is before the edge,
    ``hi`` after it."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        y = _hermite(t0, t1, y0, y1, d0, d1, mid)
        crossed = y >= level if up else y < level
        if crossed:
            hi = mid
        else:
            lo = mid
    return hi


@jitable(refcount=False)
def _timer(te, f_hz):
    """An edge time as the capture timer latches it (its clock's tick)."""
    return math.floor(te * f_hz) / f_hz


@jitable(refcount=False)
def speed_readings(k, t_prev, t, x_prev, x, op_mode, n_win, period, f_timer, q, enc, ehist):
    """The wheel-speed readings of sample k (time t) from the true states at t_prev and t.

    Writes each wheel's slots of ``enc`` (reading, flag, interval, quantization
    variance) and the latched counts into row k of ``ehist``; ``op_mode`` is
    :data:`WINDOW` or :data:`EDGE_TIMING` (:data:`COUNTS`: nothing to do).  The
    window is ``n_win`` periods of ``period``, which is also the capture timer's
    timeout; ``f_timer`` is its clock [Hz] and ``q`` the angle of one count.
    """
    nh = ehist.shape[0]
    row = k % nh
    ehist[row, H_T] = t
    for w in range(2):
        o = W_BASE + w * W_PER
        ith = S.THETA1 + w
        ithd = S.THETA1_DOT + w
        if k == 0:
            enc[o + W_TH0] = x[ith]
            enc[o + W_THD0] = x[ithd]
        c_now = math.floor(x[ith] / q)
        ehist[row, H_C1 + w] = q * c_now
        enc[o + W_Z] = math.nan
        enc[o + W_VALID] = 0.0
        if op_mode == WINDOW:
            if k >= n_win:
                r0 = (k - n_win) % nh
                t1, c1q = ehist[r0, H_T], ehist[r0, H_C1 + w]
            else:  # before the run: the wheel at its initial speed
                t1 = (k - n_win) * period
                c1q = q * math.floor((enc[o + W_TH0] + enc[o + W_THD0] * t1) / q)
            span = t - t1
            enc[o + W_Z] = (q * c_now - c1q) / span
            enc[o + W_VALID] = 1.0
            enc[o + W_T1], enc[o + W_T2] = t1, t
            enc[o + W_RQ] = 2.0 * (q / span) ** 2 / 12.0
        elif op_mode == EDGE_TIMING and k > 0:
            c_prev = math.floor(x_prev[ith] / q)
            enc[o + W_STOP] = 0.0
            if c_now == c_prev:  # no new edge since the last sample: no reading
                quiet = (t - enc[o + W_TE] >= n_win * period if enc[o + W_HAS] > 0.0
                         else k >= n_win)
                if quiet:  # no edge for a whole timeout: the wheel is (nearly) still
                    enc[o + W_STOP] = 1.0
                    enc[o + W_HELD] = 0.0
                    enc[o + W_T1], enc[o + W_T2] = t - n_win * period, t
                    enc[o + W_RQ] = (q / (n_win * period)) ** 2 / 3.0
                elif enc[o + W_HAS] > 0.0:  # since the last edge the angle stayed in its
                    # count: from its boundary, on the side the edge went, so the mean
                    # speed over [te, t] lies in [0, q / (t - te)) (or its mirror)
                    a0 = _timer(enc[o + W_TE], f_timer)
                    span = t - a0
                    if span >= STANDSTILL_FRACTION * n_win * period:
                        half = 0.5 * q / span
                        enc[o + W_Z] = half if enc[o + W_LEVEL] == c_now else -half
                        enc[o + W_RQ] = (q / span) ** 2 / 12.0
                        enc[o + W_VALID] = 1.0
                        enc[o + W_STOP] = 1.0  # a bound: both flags
                        enc[o + W_T1], enc[o + W_T2] = a0, t
                        enc[o + W_HELD] = enc[o + W_Z]
                continue
            up = c_now > c_prev
            lvl1 = c_now if up else c_now + 1.0  # the boundary of the last edge
            y0, y1, d0, d1 = x_prev[ith], x[ith], x_prev[ithd], x[ithd]
            te1 = _crossing(t_prev, t, y0, y1, d0, d1, q * lvl1, up, t_prev, t)
            lvl0 = lvl1 - 1.0 if up else lvl1 + 1.0
            have0 = False
            te0 = 0.0
            if (up and lvl0 > c_prev) or (not up and lvl0 <= c_prev):
                # in this period too
                te0 = _crossing(t_prev, t, y0, y1, d0, d1, q * lvl0, up, t_prev, te1)
                have0 = True
            elif enc[o + W_HAS] > 0.0 and enc[o + W_LEVEL] == lvl0:
                te0 = enc[o + W_TE]  # the last edge of an earlier period, same way
                have0 = True
            enc[o + W_TE], enc[o + W_LEVEL], enc[o + W_HAS] = te1, lvl1, 1.0
            if not have0:
                continue  # a reversal, or the first edge
            a0, a1 = _timer(te0, f_timer), _timer(te1, f_timer)
            if a1 - a0 > n_win * period or a1 <= a0:
                continue  # the capture timer's timeout (or one tick: no period)
            z = (q if up else -q) / (a1 - a0)
            enc[o + W_Z] = z
            enc[o + W_VALID] = 1.0
            enc[o + W_T1], enc[o + W_T2] = a0, a1
            enc[o + W_RQ] = (z * z / q) ** 2 * 2.0 / (12.0 * f_timer * f_timer)
        if enc[o + W_VALID] > 0.0:
            enc[o + W_HELD] = enc[o + W_Z]


@jitable(refcount=False)
def record_acceleration(ehist, k, a1, a2):
    """The filter's wheel accelerations over (t_{k-1}, t_k] into row k of ``ehist``."""
    row = k % ehist.shape[0]
    ehist[row, H_A1] = a1
    ehist[row, H_A2] = a2


@jitable(refcount=False)
def speed_offset(ehist, k, w, t, t1, t2):
    """theta_dot(t) minus the mean speed over [t1, t2] under the accelerations of
    ``ehist`` (wheel w), exactly for accelerations constant over each period:
    (1/(t2 - t1)) int_{t1}^{t2} int_s^t a.  NaN when [t1, t] reaches past the ring;
    before t = 0 the acceleration is 0 (the wheel held its initial speed)."""
    nh = ehist.shape[0]
    total = 0.0
    for back in range(nh):
        j = k - back
        if j <= 0:
            return total / (t2 - t1)
        p1 = ehist[j % nh, H_T]
        if p1 <= t1:
            return total / (t2 - t1)
        if back == nh - 1:
            break
        p0 = ehist[(j - 1) % nh, H_T]
        a = ehist[j % nh, H_A1 + w]
        # int over s in [t1, t2] of |(max(s, p0), p1]|: p1 - p0 below p0, p1 - s within
        part = (p1 - p0) * max(0.0, min(t2, p0) - t1)
        lo, hi = max(t1, p0), min(t2, p1)
        if hi > lo:
            part += 0.5 * ((p1 - lo) ** 2 - (p1 - hi) ** 2)
        total += a * part
    return math.nan


@jitable(refcount=False)
def speed_prediction(xh, ehist, k, w, t, t1, t2):
    """The filter's prediction of a mean-speed reading over [t1, t2] of wheel w."""
    return xh[S.THETA1_DOT + w] - speed_offset(ehist, k, w, t, t1, t2)


@jitable(refcount=False)
def speed_variance(rq, q_acc, t, t1, t2):
    """A speed reading's variance: its quantization, and the filter's acceleration noise
    between the reading and theta_dot(t), q_a ((t2 - t1)/3 + (t - t2))."""
    return rq + q_acc * ((t2 - t1) / 3.0 + (t - t2))
