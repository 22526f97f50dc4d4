"""The edge sensors and the encoders of ``sensing = "edges"`` in C: a plant's raw readings.

What a rig's sensors hand the observer each sample, made from the plant's state by the
very kernels the sampled loops run: :func:`sheetsteer.estimation.observer.sample_readings`
(the three edge sensors of :mod:`sheetsteer.sensing.edge_sensors`, with their scans,
pixels, faults and views; the wheel and steering encoders and the speed interface of
:mod:`sheetsteer.sensing.encoders`) and :func:`sheetsteer.estimation.raw.pack_raw` (the
flat raw vector, ``samples.csv``'s ``raw_*`` columns), translated by
:mod:`sheetsteer.export.ctranslate`.  Nothing of them is typed in C.

``sheetsteer_sensors.h/.c`` (:func:`sources`) give the plant FMU its raw outputs and the
closed-loop FMU the readings its controller's observer takes::

    void ss_sensors_init(ss_sensors *s, double q_count, double q_steer, double s_steer);
    void ss_sensors_sample(ss_sensors *s, double t, const double x[SS_N_STATE],
                           const double edge_noise[3 * SS_SENS_SCANS],
                           const double state_noise[SS_SENS_N_NOISE], double raw[SS_N_RAW]);

The sensors' layout, pixel pitch, line rate, scan noise, faults and speed interface are
the exported scenario's (its :class:`~sheetsteer.sensing.edge_sensors.SensingParams`, the
scan noise's sigma whether or not the scenario draws noise: the caller's standard normals
are zeros without noise); the encoders' count and steering quanta and the steering noise
come from the plant's parameters at ``ss_sensors_init``.  The structs are the C library's
(``sheetsteer_controller.h``: the observer's types), so the files build with it.
"""

from __future__ import annotations

from sheetsteer.estimation import observer, raw
from sheetsteer.export import template
from sheetsteer.export.cobserver import _c_struct_value, _storage, library_observer
from sheetsteer.export.ctranslate import (
    D,
    TranslationError,
    Translator,
    arr,
    grid,
    helper_source,
    struct_type,
)
from sheetsteer.model.state import N_STATE
from sheetsteer.sensing.edge_sensors import N_EDGE, max_scans, pack_sensing
from sheetsteer.sensing.measurement import N_NOISE

SENSORS_H = "sheetsteer_sensors.h"
SENSORS_C = "sheetsteer_sensors.c"


def sensor_tables(pb):
    """(edge table, packed observer, the run's arrays, scans per sample) of the exported
    scenario ``pb`` for the plant's sensors: the library observer's arrays and parameters
    (:func:`~sheetsteer.export.cobserver.library_observer`), with the edge table's scan
    noise packed as with ``sensor_noise`` (the caller's normals turn it off)."""
    sc = pb.scenario
    run, _ = library_observer(pb)
    ep = pack_sensing(sc.sensing, sc.sheet_length_mm, sc.sheet_width_mm, sc.x_target_mm, True)
    op = run.op
    scans = max_scans(sc.sensing, run.op.period)
    if run.edge_noise.shape[2] != scans:
        raise AssertionError((run.edge_noise.shape, scans))
    return ep, op, run.arrays, scans


def translate_sensors(ep, op, ob, scans: int) -> Translator:
    """:func:`~sheetsteer.estimation.observer.sample_readings` and
    :func:`~sheetsteer.estimation.raw.pack_raw` as C for these types (prefix ``ss_s_``).

    Raises
    ------
    sheetsteer.export.ctranslate.TranslationError
        A kernel uses a construct the translator does not know.
    """
    tr = Translator(prefix="ss_s_")
    et, ot, obt = struct_type(ep), struct_type(op), struct_type(ob)
    tr.function(observer.sample_readings, [D, D, D, arr(N_STATE), arr(N_STATE),
                                           grid(N_EDGE, scans), arr(N_NOISE), et, ot, obt])
    tr.function(raw.pack_raw, [obt, ot, arr(raw.N_RAW)])
    return tr


def sources(pb, library_types: str) -> tuple[dict[str, str], set[int]]:
    """``sheetsteer_sensors.h`` and ``.c`` of the exported scenario ``pb``, and the vector
    sizes they need (the model header must declare them).  ``library_types`` is the C
    library's header text: the structs the translation uses must be typed there, alike."""
    ep, op, ob, scans = sensor_tables(pb)
    tr = translate_sensors(ep, op, ob, scans)
    for st in (*tr.tuple_types, *tr.structs):
        if st.typedef() not in library_types:
            raise TranslationError(f"{st.cname}: the sensors' struct is not the library's")
    members, pointers, fresh = _storage(ob)
    names = {f.py: f.name for f in tr.functions}
    head = template.fill(SENSORS_H, SCANS=scans, N_NOISE=N_NOISE, SENSOR_STATE=members)
    src = template.fill(
        SENSORS_C, HELPERS=helper_source(tr.helpers),
        PROTOTYPES="\n".join(f.prototype() + ";" for f in tr.functions),
        KERNELS="\n".join(f.source() for f in tr.functions),
        CONSTANTS=(f"    static const ss_EdgeTable ep = {_c_struct_value(ep)};\n"
                   f"    static const ss_PackedObserver op = {_c_struct_value(op)};"),
        FRESH=fresh, ARRAYS=pointers, SAMPLE=names[observer.sample_readings],
        PACK=names[raw.pack_raw])
    return {SENSORS_H: head, SENSORS_C: src}, set(tr.vector_sizes)


__all__ = ["SENSORS_C", "SENSORS_H", "sensor_tables", "sources", "translate_sensors"]
