"""Edge sensors of a real paper path: line sensors that read where the sheet's edges cross them.

The sheet is the rectangle of :mod:`sheetsteer.scenario` (length L along its own
u axis, width W along v), centred on its reference point (x, y) and turned by
phi (the frame of :mod:`sheetsteer.model.state`).  Three line sensors (contact
image sensors or LED/photodiode arrays) watch two of its edges:

* two **side-edge sensors**, lines along y at x = ``side_sensor_x1_mm`` and
  ``side_sensor_x2_mm`` (-100 and +100 mm), across the sheet's lower side edge
  v = -W/2 (nominally y = -105 mm for A4).  Each reads the world y of that
  edge's crossing of its line;
* one **lead-edge sensor**, a line along x at y = ``lead_sensor_y_mm``, near
  the nominal lead edge u = +L/2, reading the world x of its crossing.

The crossings are derived in :func:`sheetsteer.model.symbolic.side_edge_crossing`
and :func:`~sheetsteer.model.symbolic.lead_edge_crossing` (and printed into
:mod:`sheetsteer.model._generated`):

    Y = y + tan(phi) (x_s - x) - (W/2) / cos(phi)      (side edge at the line x = x_s)
    X = x + (L/2) / cos(phi) - tan(phi) (y_s - y)      (lead edge at the line y = y_s)

**Reading rules.**  A sensor reads only while the crossing lies on the sheet
(the edge reaches its line) and inside its field of view.  Otherwise it gives
**no reading**: the value is NaN *and* its valid flag is 0.  A reading of 0.0
with the flag 1 is a real edge at 0 mm; code must test the flag, never the value.
Each sensor scans at its line rate; the reading of a control sample is the
mean of the scans taken since the previous sample (each with its noise, then
quantized to the pixel pitch), with its age ``tau`` (sample time minus the
mean scan time) and the number of scans it averages.

A sensor with no edge in view still tells whether its view is all sheet or all
background (:func:`edge_view`): the acquisition bounds the pose with it.

**Faults** (one sensor, over a window): ``blocked`` (no reading), ``stuck``
(repeats its last reading), ``biased`` (adds ``edge_fault_bias_um``); and the
**blackout** of every sheet sensor, ``sheet_sensor_blackout_at_s`` for
``sheet_sensor_blackout_for_s``.

The kernels are plain-float ``@jitable`` functions: the Python sampled loop runs
them as Python, a compiled loop can compile the same source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sheetsteer.jit import jitable
from sheetsteer.model import _generated as gen
from sheetsteer.model.ranges import check_fields
from sheetsteer.sensing.encoders import ENCODER_SPEEDS

SENSINGS = ("ideal", "edges")
FAULTS = ("none", "blocked", "stuck", "biased")
#: the sensors, in their fixed order (the index of ``edge_fault_sensor`` is this + 1)
SENSOR_NAMES = ("side1", "side2", "lead")
N_EDGE = 3
SIDE, LEAD = 0, 1  # sensor kinds


@dataclass(frozen=True)
class SensingParams:
    """What the controller sees: the full state (``ideal``) or edge sensors and an observer.

    Parameters
    ----------
    sensing : {"ideal", "edges"}
        ``ideal`` (default, today's loop): the controller reads the whole state
        through :class:`~sheetsteer.sensing.measurement.SensorParams`' noise and
        quantization.  ``edges``: it reads the estimates of the observer
        (:mod:`sheetsteer.estimation.observer`) fed by the edge sensors below and the
        wheel and steering encoders.  Sampled-data loop only.
    side_sensor_x1_mm, side_sensor_x2_mm : float
        World x of the two side-edge sensor lines [mm]; -100 and +100: a 200 mm
        baseline for the skew (1 um of reading difference is 0.3 mdeg), and
        inside an A4 sheet's 297 mm length, so both see the edge at rest.
    side_sensor_y_mm : float
        Centre of their field of view [mm]; -105, the nominal lower side edge of
        an A4 sheet (210 mm wide) centred on the nips.
    side_fov_mm : float
        Field of view of each side-edge sensor [mm]; 40, a short CIS module
        (+-20 mm of lateral error and skew lever arm).
    lead_sensor_offset_mm : float
        Centre of the lead-edge sensor's field of view [mm], downstream of the
        nominal lead edge at the start (x_target + L/2); 0.  Relative, so that
        the lead edge is in view at the start both at rest and on the fly.
    lead_sensor_y_mm : float
        World y of the lead-edge sensor line [mm]; 0, the centre line, where the
        skew moves the crossing least (dX/dphi = 0 at phi = 0, y = y_s).
    lead_fov_mm : float
        Its field of view [mm]; 60: the core box's +-20 mm of x error plus the
        rest-to-rest stroke (raised to 20/sin 60 deg = 23 mm) and the skew's
        share stay in view.
    edge_pixel_um : float
        Pixel pitch of every line sensor [um]; 10 (a 2540 dpi CIS).  A reading
        is the centre of the pixel the edge falls on.
    edge_noise_um : float
        Gaussian noise of one scan's edge position before quantization [um]; 5,
        half a pixel (illumination, paper fibres and dust).  It dithers the
        pixel quantization, so averaged scans resolve below the pitch.  Drawn
        only with ``sensor_noise``.
    edge_line_rate_hz : float
        Scans per second of each sensor [Hz]; 5000, a common CIS line rate.
    edge_fault_sensor : int
        The faulty sensor: 0 none, 1 side1, 2 side2, 3 lead.
    edge_fault : {"none", "blocked", "stuck", "biased"}
        What it does from ``edge_fault_at_s`` for ``edge_fault_for_s``.
    edge_fault_at_s, edge_fault_for_s : float
        The fault window [s].
    edge_fault_bias_um : float
        The bias of a ``biased`` sensor [um]; 50.
    sheet_sensor_blackout_at_s, sheet_sensor_blackout_for_s : float
        Every sheet (edge) sensor gives no reading from the first for the second
        [s]; 0 s long by default (no blackout).
    encoder_speed : {"counts", "window", "edge_timing"}
        What the wheel encoders' interface hands the filter
        (:mod:`sheetsteer.sensing.encoders`): the counts (default; the filter makes
        the speed), a count difference over ``speed_window_s`` (the mean speed
        over the window, half a window late), or the time between the last two
        count edges (the mean speed between them, with its age; no reading
        without a new edge).  The speed modes give no counts.
    encoder_timer_mhz : float
        Clock of the capture timer that latches the count edges for
        ``edge_timing`` [MHz]; 100, a microcontroller's timer (at 20 rad/s and
        65536 counts/rev an edge period is 4.8 us: 480 ticks).
    encoder_timeout_s : float
        The capture timer's timeout for ``edge_timing`` [s]: a pair of edges
        further apart gives no reading, and no edge for this long is the
        standstill bound |mean speed| <= q/W (q = 2 pi / counts per rev).  0
        (default): chosen from that quantum, the shortest whole number of control
        periods, and at least ``speed_window_s``, with q/W at most a fifth of the
        at-rest limit ``final_speed_tol_rad_s``
        (:func:`~sheetsteer.sensing.encoders.timing_timeout_samples`: 96 periods,
        48 ms, at 65,536 counts, 2 kHz and 0.01 rad/s).  A timeout whose quantum
        exceeds the limit cannot tell a wheel creeping below one edge per timeout
        from one at rest (the 5 ms ``speed_window_s``: 0.019 rad/s).  A positive
        value is rounded up to whole control periods.
    """

    sensing: str = "ideal"
    side_sensor_x1_mm: float = -100.0
    side_sensor_x2_mm: float = 100.0
    side_sensor_y_mm: float = -105.0
    side_fov_mm: float = 40.0
    lead_sensor_offset_mm: float = 0.0
    lead_sensor_y_mm: float = 0.0
    lead_fov_mm: float = 60.0
    edge_pixel_um: float = 10.0
    edge_noise_um: float = 5.0
    edge_line_rate_hz: float = 5000.0
    edge_fault_sensor: int = 0
    edge_fault: str = "none"
    edge_fault_at_s: float = 0.0
    edge_fault_for_s: float = 0.0
    edge_fault_bias_um: float = 50.0
    sheet_sensor_blackout_at_s: float = 0.0
    sheet_sensor_blackout_for_s: float = 0.0
    encoder_speed: str = "counts"
    encoder_timer_mhz: float = 100.0
    encoder_timeout_s: float = 0.0

    def __post_init__(self) -> None:
        if self.sensing not in SENSINGS:
            raise ValueError(f"sensing must be one of {SENSINGS}, got {self.sensing!r}")
        if self.encoder_speed not in ENCODER_SPEEDS:
            raise ValueError(f"encoder_speed must be one of {ENCODER_SPEEDS}, got "
                             f"{self.encoder_speed!r}")
        if self.edge_fault not in FAULTS:
            raise ValueError(f"edge_fault must be one of {FAULTS}, got {self.edge_fault!r}")
        check_fields(self)
        if self.side_sensor_x1_mm == self.side_sensor_x2_mm:
            raise ValueError("side_sensor_x2_mm must differ from side_sensor_x1_mm (two lines "
                             f"at x = {self.side_sensor_x1_mm:g} mm see no skew)")
        if 1e-3 * self.edge_pixel_um > min(self.side_fov_mm, self.lead_fov_mm):
            raise ValueError(f"edge_pixel_um = {self.edge_pixel_um:g} is wider than a field "
                             "of view")


# --- the table the kernels read --------------------------------------------------------
class EdgeTable(NamedTuple):
    """The edge sensors as the kernels read them (mm, s; :func:`pack_sensing`).

    The first six fields hold one entry per sensor, in :data:`SENSOR_NAMES` order
    (``table.line[i]``: sensor i's); the rest hold one value for all three.
    """

    kind: tuple[float, float, float]  # SIDE or LEAD
    line: tuple[float, float, float]  # the line's world coordinate (x of a side line) [mm]
    centre: tuple[float, float, float]  # the centre of its view along the line [mm]
    half_fov: tuple[float, float, float]  # half its view [mm]
    half: tuple[float, float, float]  # the edge's half-dimension (h_half of the crossing) [mm]
    along: tuple[float, float, float]  # the half-dimension along the edge [mm]
    pitch: float  # pixel pitch [mm]
    sigma: float  # one scan's noise [mm] (0 without noise)
    rate: float  # line rate [Hz]
    fault_sensor: float  # the faulty sensor's index (-1: none)
    fault_kind: float  # the index of its fault in FAULTS
    fault_at: float  # the fault window's start [s]
    fault_for: float  # and length [s]
    bias: float  # a biased sensor's bias [mm]
    black_at: float  # the blackout's start [s]
    black_for: float  # and length [s]


class EdgeReadings(NamedTuple):
    """One control sample's edge readings (:func:`edge_readings`), one entry per sensor.

    ``value`` is NaN and ``valid`` 0 where a sensor gave no reading; ``held`` is the
    simulated sensors' memory (the last reading before a ``stuck`` fault), not a reading.
    """

    value: np.ndarray  # the mean of the scans [mm]
    valid: np.ndarray  # 1.0 where a reading came, else 0.0
    tau: np.ndarray  # its age: the sample time less the scans' mean time [s]
    nscan: np.ndarray  # the scans it averages
    held: np.ndarray  # the last valid reading [mm] (NaN: none yet)


def new_readings() -> EdgeReadings:
    """Readings of no sensor yet (zeros; ``held`` NaN)."""
    return EdgeReadings(np.zeros(N_EDGE), np.zeros(N_EDGE), np.zeros(N_EDGE),
                        np.zeros(N_EDGE), np.full(N_EDGE, np.nan))


def lead_sensor_x_mm(p: SensingParams, sheet_length_mm: float, x_target_mm: float) -> float:
    """World x of the centre of the lead-edge sensor's view [mm]."""
    return x_target_mm + sheet_length_mm / 2 + p.lead_sensor_offset_mm


def pack_sensing(p: SensingParams, sheet_length_mm: float, sheet_width_mm: float,
                 x_target_mm: float, noise: bool) -> EdgeTable:
    """The table the edge kernels read (mm, s; ``noise`` False: no scan noise)."""
    half_l, half_w = sheet_length_mm / 2, sheet_width_mm / 2
    rows = ((SIDE, p.side_sensor_x1_mm, p.side_sensor_y_mm, p.side_fov_mm / 2, half_w, half_l),
            (SIDE, p.side_sensor_x2_mm, p.side_sensor_y_mm, p.side_fov_mm / 2, half_w, half_l),
            (LEAD, p.lead_sensor_y_mm, lead_sensor_x_mm(p, sheet_length_mm, x_target_mm),
             p.lead_fov_mm / 2, half_l, half_w))
    per = tuple(tuple(float(r[c]) for r in rows) for c in range(6))
    return EdgeTable(*per, pitch=1e-3 * p.edge_pixel_um,
                     sigma=1e-3 * p.edge_noise_um if noise else 0.0,
                     rate=float(p.edge_line_rate_hz),
                     fault_sensor=float(p.edge_fault_sensor - 1),  # -1: none
                     fault_kind=float(FAULTS.index(p.edge_fault)),
                     fault_at=float(p.edge_fault_at_s), fault_for=float(p.edge_fault_for_s),
                     bias=1e-3 * p.edge_fault_bias_um,
                     black_at=float(p.sheet_sensor_blackout_at_s),
                     black_for=float(p.sheet_sensor_blackout_for_s))


def max_scans(p: SensingParams, period_s: float) -> int:
    """Most scans one sensor can take in one control period (the noise draws per sample)."""
    return int(math.floor(p.edge_line_rate_hz * period_s + 1e-9)) + 1


def edge_noise_draws(p: SensingParams, seed: int, n_samples: int, period_s: float,
                     noise: bool) -> np.ndarray:
    """Standard normals of the scans, (n_samples, N_EDGE, max_scans), seeded apart from
    the state noise (``SeedSequence((seed, 11))``); zeros without noise."""
    shape = (n_samples, N_EDGE, max_scans(p, period_s))
    if not noise:
        return np.zeros(shape)
    rng = np.random.default_rng(np.random.SeedSequence((seed, 11)))
    return rng.standard_normal(shape)


# --- the kernels --------------------------------------------------------------------------
@jitable(refcount=False)
def edge_crossing(ep, i, x, y, phi):
    """(value, along) of sensor i's edge crossing at pose (x, y, phi) (the derived geometry)."""
    if ep.kind[i] == SIDE:
        c = gen.side_edge_crossing(x, y, phi, ep.line[i], ep.half[i])
    else:
        c = gen.lead_edge_crossing(x, y, phi, ep.line[i], ep.half[i])
    return c[0], c[1]


@jitable(refcount=False)
def edge_jacobian(ep, i, x, y, phi):
    """d(value)/d(x, y, phi) of sensor i at the pose (the derived Jacobian)."""
    if ep.kind[i] == SIDE:
        return gen.side_edge_jacobian(x, y, phi, ep.line[i], ep.half[i])
    return gen.lead_edge_jacobian(x, y, phi, ep.line[i], ep.half[i])


@jitable(refcount=False)
def predicted_reading(ep, i, x, y, phi, tw, tau):
    """(reading, Jacobian) sensor i is predicted to give of the pose (x, y, phi) that moves
    with the twist ``tw``, for a reading ``tau`` [s] old: the crossing at the pose less its
    travel over the reading's age, to first order (every observer's edge prediction)."""
    jac = edge_jacobian(ep, i, x, y, phi)
    pred, _ = edge_crossing(ep, i, x, y, phi)
    pred -= tau * (jac[0] * tw[0] + jac[1] * tw[1] + jac[2] * tw[2])
    return pred, jac


@jitable(refcount=False)
def reading_variance(jac, p, rv):
    """J P J^T + rv: the variance of a reading of variance ``rv`` predicted from a pose of
    covariance ``p`` (its 3 x 3 pose block) through the Jacobian ``jac``."""
    s_var = rv
    for a in range(3):
        for c in range(3):
            s_var += jac[a] * p[a, c] * jac[c]
    return s_var


@jitable(refcount=False)
def edge_visible(ep, i, x, y, phi):
    """Sensor i sees the edge at this pose: the crossing is on the sheet and in its view."""
    value, along = edge_crossing(ep, i, x, y, phi)
    return (abs(along) <= ep.along[i]
            and abs(value - ep.centre[i]) <= ep.half_fov[i])


@jitable(refcount=False)
def pixel_reading(ep, i, v):
    """The centre of the pixel an edge at v falls on (pixels from the start of the view)."""
    q = ep.pitch
    lo = ep.centre[i] - ep.half_fov[i]
    return lo + q * (math.floor((v - lo) / q) + 0.5)


@jitable(refcount=False)
def blackout_on(ep, t):
    """Every sheet sensor is blacked out at time t."""
    return ep.black_for > 0.0 and ep.black_at <= t < ep.black_at + ep.black_for


@jitable(refcount=False)
def fault_on(ep, t):
    """The faulty sensor's fault window contains t."""
    return ep.fault_for > 0.0 and ep.fault_at <= t < ep.fault_at + ep.fault_for


@jitable(refcount=False)
def edge_view(ep, i, t, x, y, phi):
    """What sensor i sees at time t when no edge lies in its view: 1 the view is all
    sheet, -1 all background, 0 unknown (blacked out, or its fault window).

    A line sensor without an edge still tells covered from clear (all pixels dark or
    all bright).  The sheet lies above its lower side edge (y > Y) and behind its lead
    edge (x < X); a line the sheet does not reach is clear.
    """
    if blackout_on(ep, t) or (fault_on(ep, t) and int(ep.fault_sensor) == i):
        return 0.0
    value, along = edge_crossing(ep, i, x, y, phi)
    if abs(along) > ep.along[i]:
        return -1.0
    below = value < ep.centre[i]  # the edge lies below the view's centre
    if ep.kind[i] == SIDE:
        return 1.0 if below else -1.0
    return -1.0 if below else 1.0


@jitable(refcount=False)
def edge_readings(k, t_prev, t, x_prev, x_now, noise_k, ep, rd):
    """The edge readings of control sample k at time t, into ``rd`` (:class:`EdgeReadings`).

    The scans of each sensor since the previous sample (``t_prev``; none before
    t = 0) see the pose interpolated linearly between ``x_prev`` and ``x_now``
    (plant states at t_prev and t); each scan adds its noise (``noise_k[i, m]``)
    and is quantized to the pixel pitch; the reading is their mean.  No scan in
    view: ``rd.value[i]`` = NaN, ``rd.valid[i]`` = 0.  ``rd.held[i]`` keeps the last
    reading for the stuck fault.
    """
    val, valid, tau, nscan, held = rd.value, rd.valid, rd.tau, rd.nscan, rd.held
    rate = ep.rate
    m_hi = math.floor(t * rate + 1e-9)
    m_lo = m_hi if k == 0 else math.floor(t_prev * rate + 1e-9) + 1
    span = t - t_prev
    black = blackout_on(ep, t)
    faulty = fault_on(ep, t)
    for i in range(N_EDGE):
        total, t_sum, n = 0.0, 0.0, 0
        for m in range(int(m_lo), int(m_hi) + 1):
            if n >= noise_k.shape[1]:
                break
            ts = m / rate
            a = 1.0 if k == 0 or span <= 0.0 else (ts - t_prev) / span
            xi = x_prev[0] + a * (x_now[0] - x_prev[0])
            yi = x_prev[1] + a * (x_now[1] - x_prev[1])
            pi = x_prev[2] + a * (x_now[2] - x_prev[2])
            if not edge_visible(ep, i, xi, yi, pi):
                continue
            v, _ = edge_crossing(ep, i, xi, yi, pi)
            total += pixel_reading(ep, i, v + ep.sigma * noise_k[i, n])
            t_sum += ts
            n += 1
        if n > 0:
            val[i] = total / n
            tau[i] = t - t_sum / n
            valid[i] = 1.0
            nscan[i] = n
        else:
            val[i] = math.nan
            tau[i] = 0.0
            valid[i] = 0.0
            nscan[i] = 0
        if faulty and int(ep.fault_sensor) == i:
            kind = int(ep.fault_kind)
            if kind == 1:  # blocked
                val[i], valid[i], nscan[i] = math.nan, 0.0, 0
            elif kind == 2:  # stuck: its last reading before the fault, again and again
                if math.isnan(held[i]):
                    val[i], valid[i], nscan[i] = math.nan, 0.0, 0
                else:
                    val[i], valid[i], tau[i], nscan[i] = held[i], 1.0, 0.0, 1
            elif kind == 3 and valid[i] > 0.0:  # biased
                val[i] += ep.bias
        elif valid[i] > 0.0:
            held[i] = val[i]
        if black:
            val[i], valid[i], nscan[i] = math.nan, 0.0, 0


# --- the layout check ---------------------------------------------------------------------
class LayoutError(ValueError):
    """A sensor layout that cannot observe the sheet's pose at the start."""


def check_layout(ep, x0_mm: float, y0_mm: float, phi0_rad: float,
                 travel_mm: float = 1.0) -> None:
    """Refuse a layout whose readings at the start cannot determine (x, y, phi).

    The sensors that see an edge at the initial pose are stacked, with their
    derived Jacobians at that pose and at the pose moved ``travel_mm`` along x
    (the first millimetre of the maneuver: the odometry knows how far the sheet
    went, and under one side sensor the reading's drift with x is the skew).
    The pose is observable when the stack has rank 3.
    """
    rows, seen = [], []
    for i in range(N_EDGE):
        if edge_visible(ep, i, x0_mm, y0_mm, phi0_rad):
            seen.append(SENSOR_NAMES[i])
            for dx in (0.0, travel_mm):
                rows.append(edge_jacobian(ep, i, x0_mm + dx, y0_mm, phi0_rad))
    if rows:
        jac = np.array(rows) * np.array([1.0, 1.0, 1e-3])  # phi in mrad: comparable columns
        sv = np.linalg.svd(jac, compute_uv=False)
        rank = int(np.sum(sv > 1e-6 * sv[0]))
    else:
        rank = 0
    if rank >= 3:
        return
    out = []
    for i in range(N_EDGE):
        if SENSOR_NAMES[i] in seen:
            continue
        v, along = edge_crossing(ep, i, x0_mm, y0_mm, phi0_rad)
        where = ("off the sheet" if abs(along) > ep.along[i] else
                 f"crossing at {v:.2f} mm, view {ep.centre[i] - ep.half_fov[i]:.2f}.."
                 f"{ep.centre[i] + ep.half_fov[i]:.2f} mm")
        out.append(f"{SENSOR_NAMES[i]} ({where})")
    need = ("the lead edge (x) and at least one side edge (y, phi) must be in view"
            if "lead" not in seen or not any(n.startswith("side") for n in seen)
            else "the edges in view do not fix (x, y, phi)")
    raise LayoutError(
        f"sensing = 'edges' cannot observe the pose at the start (x0_mm, y0_mm, phi0_deg) = "
        f"({x0_mm:g}, {y0_mm:g}, {math.degrees(phi0_rad):g}): {need}; in view: "
        f"{', '.join(seen) or 'none'}; out of view: {', '.join(out)} (move the sensors: "
        "side_sensor_y_mm, lead_sensor_offset_mm, or widen side_fov_mm, lead_fov_mm)")
