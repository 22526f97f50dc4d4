"""The raw readings of one control sample under ``sensing = "edges"``, as one flat vector.

What a rig's sensors hand the observer each sample, in the order of :data:`RAW_COLUMNS`
(``samples.csv``'s ``raw_*`` columns, the C library's ``sheetsteer_readings``):

* per edge sensor (side1, side2, lead): the edge's position along its line [mm] (NaN
  when none), its valid flag (1/0), its age (the sample time less its scans' mean time,
  [s]), the scans it averages, and what the sensor's view shows when it reads no edge
  (1 all sheet, -1 all background, 0 unknown);
* the two wheel encoders' counts c (the wheel angle lies in [c q, (c + 1) q), q =
  2 pi / counts_per_rev), and the two steering encoders' angles [rad];
* under a speed interface (``encoder_speed`` ``window`` or ``edge_timing``), per wheel:
  the speed reading [rad/s], its flag, the interval [t1, t2] [s] it averages, its
  quantization variance [rad^2/s^2], the standstill flag (no count edge for a whole
  timeout; with the reading's flag: the bound since the last edge) and the last reading
  the interface holds [rad/s]
  (:mod:`sheetsteer.sensing.encoders`).

:func:`pack_raw` reads them from an observer's arrays after a sample
(:func:`~sheetsteer.estimation.observer.sample_readings` wrote them), :func:`unpack_raw`
puts them back where the observer's update
(:func:`~sheetsteer.estimation.observer.observe`) reads them: a replay of the recorded
vector gives the observer exactly the sample's readings.  A view recorded after the
update is 0 where the reading was valid or the sensor isolated, which the update sets
anyway.  Both are ``@jitable`` kernels (the C library's step on raw readings runs the
translated :func:`unpack_raw`).
"""

from __future__ import annotations

import math

from sheetsteer.estimation.acquisition import A_VIEW
from sheetsteer.jit import jitable
from sheetsteer.sensing.edge_sensors import N_EDGE, SENSOR_NAMES
from sheetsteer.sensing.encoders import (
    W_BASE,
    W_HELD,
    W_PER,
    W_RQ,
    W_STOP,
    W_T1,
    W_T2,
    W_VALID,
    W_Z,
)

#: per edge sensor: value, flag, age, scans, view
R_VALUE, R_VALID, R_AGE, R_SCANS, R_VIEW = range(5)
R_EDGE_PER = 5
#: the wheel counts, then the steering angles
R_COUNT = N_EDGE * R_EDGE_PER
R_STEER = R_COUNT + 2
#: per wheel's speed reading: value, flag, t1, t2, variance, standstill, held
R_SPEED = R_STEER + 2
R_Z, R_SVALID, R_T1, R_T2, R_VAR, R_STOP, R_HELD = range(7)
R_SPEED_PER = 7
N_RAW = R_SPEED + 2 * R_SPEED_PER

RAW_COLUMNS = (
    *(f"raw_{s}_{c}" for s in SENSOR_NAMES for c in ("mm", "valid", "age_s", "scans", "view")),
    "raw_wheel1_count", "raw_wheel2_count", "raw_steer1_rad", "raw_steer2_rad",
    *(f"raw_speed{w}_{c}" for w in (1, 2)
      for c in ("rad_s", "valid", "t1_s", "t2_s", "var", "stop", "held_rad_s")),
)


@jitable(refcount=False)
def count_angle(count, q):
    """The wheel angle an encoder count c stands for: the centre of the count, q (c + 1/2)
    [rad] (q: one count's angle)."""
    return q * (count + 0.5)


@jitable(refcount=False)
def pack_raw(ob, op, out):
    """The sample's raw readings in ``ob`` (an
    :class:`~sheetsteer.estimation.params.ObserverArrays`) into ``out`` (:data:`N_RAW`);
    ``op`` is the :class:`~sheetsteer.estimation.params.PackedObserver` (one count's angle)."""
    rd, enc = ob.readings, ob.enc
    slots = (W_Z, W_VALID, W_T1, W_T2, W_RQ, W_STOP, W_HELD)  # R_Z .. R_HELD in enc
    for i in range(N_EDGE):
        o = i * R_EDGE_PER
        out[o + R_VALUE] = rd.value[i]
        out[o + R_VALID] = rd.valid[i]
        out[o + R_AGE] = rd.tau[i]
        out[o + R_SCANS] = rd.nscan[i]
        out[o + R_VIEW] = ob.acq[A_VIEW + i]
    for w in range(2):
        out[R_COUNT + w] = math.floor(enc[w] / op.q_theta)
        out[R_STEER + w] = enc[2 + w]
        for c in range(R_SPEED_PER):
            out[R_SPEED + w * R_SPEED_PER + c] = enc[W_BASE + w * W_PER + slots[c]]


@jitable(refcount=False)
def unpack_raw(raw, op, ob):
    """Raw readings ``raw`` (:data:`N_RAW`, :func:`pack_raw`'s layout) into ``ob``, where the
    observer's update reads them."""
    rd, enc = ob.readings, ob.enc
    slots = (W_Z, W_VALID, W_T1, W_T2, W_RQ, W_STOP, W_HELD)  # R_Z .. R_HELD in enc
    for i in range(N_EDGE):
        o = i * R_EDGE_PER
        rd.value[i] = raw[o + R_VALUE]
        rd.valid[i] = raw[o + R_VALID]
        rd.tau[i] = raw[o + R_AGE]
        rd.nscan[i] = raw[o + R_SCANS]
        ob.acq[A_VIEW + i] = raw[o + R_VIEW]
    for w in range(2):
        enc[w] = count_angle(raw[R_COUNT + w], op.q_theta)
        enc[2 + w] = raw[R_STEER + w]
        for c in range(R_SPEED_PER):
            enc[W_BASE + w * W_PER + slots[c]] = raw[R_SPEED + w * R_SPEED_PER + c]


__all__ = ["N_RAW", "RAW_COLUMNS", "R_COUNT", "R_EDGE_PER", "R_SPEED", "R_SPEED_PER",
           "R_STEER", "count_angle", "pack_raw", "unpack_raw"]
