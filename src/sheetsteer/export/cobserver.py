"""The observer of ``sensing = "edges"`` in C: the EKF or the extended Luenberger observer,
the acquisition and the edge-fault monitor, translated from their ``@jitable`` kernels.

:func:`translate_observer` hands :mod:`sheetsteer.export.ctranslate` the observer's update
on raw readings, :func:`sheetsteer.estimation.observer.observe` (the prediction, the fault
monitor, the acquisition, the corrections of either observer kind) and what the
controller reads, :func:`~sheetsteer.estimation.observer.controller_view`, for the
argument types of one run's arrays: the NamedTuples
:class:`~sheetsteer.sensing.edge_sensors.EdgeTable`,
:class:`~sheetsteer.estimation.params.PackedObserver` and
:class:`~sheetsteer.estimation.params.ObserverArrays` become C structs read by field
(:func:`~sheetsteer.export.ctranslate.struct_type`), each array of the shape it has in the
run (the rigid plant's filter of 9 states or the compliant plant's of 12, the encoders'
ring of rows).  Nothing of the observer is typed in C: a kernel changed in Python is
translated anew at the next export.

:func:`observer_source` is the C text (``sheetsteer_observer.c``): the struct typedefs,
the translated kernels and two entry points::

    void ss_observe(double k, double t_prev, double t, double *u_held,
                    ss_EdgeTable *ep, ss_PackedObserver *op, double *ap,
                    ss_ObserverArrays *ob);
    void ss_observer_view(double *xh, double *enc, ss_PackedObserver *op, double *y);

The caller owns every array (:func:`~sheetsteer.estimation.params.observer_arrays`' shapes)
and puts the sample's raw readings where :func:`~sheetsteer.estimation.observer.sample_readings`
puts them: ``ob->readings``, ``ob->enc`` and the views ``ob->acq[A_VIEW + i]``.
"""

from __future__ import annotations

import numpy as np

from sheetsteer.estimation import observer, raw
from sheetsteer.export import template
from sheetsteer.export.checks import cnum
from sheetsteer.export.ctranslate import D, Translator, arr, helper_source, struct_type
from sheetsteer.model.actuators import A_STEER_MAX, DEFAULT_RATE_HZ
from sheetsteer.model.state import MEASURED, N_STATE, S
from sheetsteer.sensing.encoders import COUNTS
from sheetsteer.sensing.measurement import N_NOISE

#: the C file of the observer
OBSERVER_C = "sheetsteer_observer.c"
#: the C names of the entry points
OBSERVE, VIEW = "ss_observe", "ss_observer_view"


def translate_observer(ep, op, ob, n_act: int) -> Translator:
    """The observer's kernels as C for the run's arrays ``ob``
    (:class:`~sheetsteer.estimation.params.ObserverArrays`), the sensors' table ``ep``, the
    packed observer ``op`` and ``n_act`` packed actuator numbers.

    Raises
    ------
    sheetsteer.export.ctranslate.TranslationError
        A kernel uses a construct the translator does not know.
    """
    tr = Translator(prefix="ss_o_")
    et, ot, obt = struct_type(ep), struct_type(op), struct_type(ob)
    nf = ob.xh.shape[0]
    f = tr.function(observer.observe, [D, D, D, arr(4), et, ot, arr(n_act), obt])
    f.name, f.private = OBSERVE, False
    v = tr.function(observer.controller_view, [arr(nf), arr(ob.enc.shape[0]), ot, arr(N_STATE)])
    v.name, v.private = VIEW, False
    return tr


def observer_source(tr: Translator, header: str = "sheetsteer_model.h") -> str:
    """The C text of a :func:`translate_observer` translation: includes ``header`` (the
    model's, with the ``ss_vN`` types of ``tr.vector_sizes``), then the typedefs, the
    helpers, the prototypes and the kernels."""
    return template.fill(OBSERVER_C, HEADER=header, HELPERS=helper_source(tr.helpers),
                         TYPEDEFS=tr.typedefs(),
                         PROTOTYPES="\n".join(f.prototype() + ";" for f in tr.functions),
                         KERNELS="\n".join(f.source() for f in tr.functions))


def library_observer(pb):
    """The observer of the exported scenario ``pb`` (a :class:`~sheetsteer.problem.Problem`):
    its :class:`~sheetsteer.engines.sensing.ObserverRun` arrays as a run starts (the
    scenario's sensors, observer, plant and control period; 2000/s where the scenario has
    none) and the packed actuators."""
    from sheetsteer.engines.sensing import EdgeObserver

    rate = pb.scenario.sampled.control_rate_hz
    period = 1.0 / (rate if rate > 0 else DEFAULT_RATE_HZ)
    obs = EdgeObserver(pb, period, 1, np.zeros((1, N_NOISE)), compiled=False)
    return obs.run, np.asarray(obs.ap, dtype=float)


def translate_library(pb) -> tuple[Translator, object, np.ndarray]:
    """The observer's kernels as the C library holds them (private to
    sheetsteer_controller.c): :func:`~sheetsteer.estimation.observer.observe`,
    :func:`~sheetsteer.estimation.observer.controller_view` and
    :func:`~sheetsteer.estimation.raw.unpack_raw`, for :func:`library_observer`'s arrays;
    also returns that run and the packed actuators."""
    run, ap = library_observer(pb)
    tr = Translator(prefix="ss_o_")
    et, ot, obt = struct_type(run.ep), struct_type(run.op), struct_type(run.arrays)
    ob = run.arrays
    tr.function(observer.observe, [D, D, D, arr(4), et, ot, arr(len(ap)), obt])
    tr.function(observer.controller_view, [arr(ob.xh.shape[0]), arr(ob.enc.shape[0]), ot,
                                           arr(N_STATE)])
    tr.function(raw.unpack_raw, [arr(raw.N_RAW), ot, obt])
    return tr, run, ap


def _c_struct_value(value) -> str:
    """A C initializer of a NamedTuple of numbers and tuples of numbers."""
    parts = []
    for v in value:
        if isinstance(v, tuple):
            parts.append("{" + ", ".join(cnum(float(e)) for e in v) + "}")
        else:
            parts.append(cnum(float(v)))
    return "{" + ", ".join(parts) + "}"


def _storage(ob) -> tuple[str, str, str]:
    """The observer's arrays in the controller (C members of ``ss_observer_state``), the
    ``ss_ObserverArrays`` that points into them, and their fresh values' C lines."""
    members, pointers, fresh = [], [], []
    for name in ob._fields:
        v = getattr(ob, name)
        if isinstance(v, tuple):  # the readings
            inner = []
            for f in v._fields:
                a = getattr(v, f)
                members.append(f"    double {name}_{f}[{a.size}];")
                inner.append(f"s->{name}_{f}")
                fresh.append(_fill(f"s->{name}_{f}", a))
            pointers.append("{" + ", ".join(inner) + "}")
        else:
            members.append(f"    double {name}[{v.size}];")
            pointers.append(f"s->{name}")
            fresh.append(_fill(f"s->{name}", v))
    return "\n".join(members), ", ".join(pointers), "\n".join(fresh)


def _fill(target: str, a: np.ndarray) -> str:
    """C lines that set the array ``target`` (``i`` a free counter) to ``a``'s values."""
    flat = np.asarray(a, dtype=float).ravel()
    if np.all(np.isnan(flat)):
        return f"    for (i = 0; i < {flat.size}; ++i) {target}[i] = NAN;"
    return "\n".join([f"    for (i = 0; i < {flat.size}; ++i) {target}[i] = 0.0;"]
                     + [f"    {target}[{k}] = {cnum(float(v))};" for k, v in enumerate(flat)
                        if v != 0.0])


def library_parts(pb) -> tuple[dict, dict, Translator]:
    """The markers of templates/sheetsteer_controller.h and .c that hold the observer and
    the step on raw readings (their values by marker name, header's then source's), and
    the translation (its vector sizes and helpers join the controller's)."""
    tr, run, ap = translate_library(pb)
    members, pointers, fresh = _storage(run.arrays)
    ep, op = run.ep, run.op
    layout = {"SS_R_EDGE_PER": raw.R_EDGE_PER, "SS_R_VALUE": raw.R_VALUE,
              "SS_R_VALID": raw.R_VALID, "SS_R_AGE": raw.R_AGE, "SS_R_SCANS": raw.R_SCANS,
              "SS_R_VIEW": raw.R_VIEW, "SS_R_COUNT": raw.R_COUNT, "SS_R_STEER": raw.R_STEER,
              "SS_R_SPEED": raw.R_SPEED, "SS_R_SPEED_PER": raw.R_SPEED_PER,
              "SS_R_Z": raw.R_Z, "SS_R_SVALID": raw.R_SVALID, "SS_R_T1": raw.R_T1,
              "SS_R_T2": raw.R_T2, "SS_R_VAR": raw.R_VAR, "SS_R_STOP": raw.R_STOP,
              "SS_R_HELD": raw.R_HELD, "SS_N_RAW": raw.N_RAW,
              "SS_OBS_NF": run.arrays.xh.shape[0], "SS_OBS_N_ACT": len(ap),
              "SS_I_THETA1": int(S.THETA1), "SS_I_THETA1_DOT": int(S.THETA1_DOT),
              "SS_I_PHI1": int(S.PHI1), "SS_A_STEER_MAX": A_STEER_MAX,
              "SS_ENC_COUNTS": 1 if op.enc_mode == COUNTS else 0}
    head = {"OBSERVER_TYPES": tr.typedefs(), "OBSERVER_STATE": members,
            "RAW_LAYOUT": "\n".join(f"#define {k} {v}" for k, v in layout.items())}
    src = {"OBSERVER_KERNELS": "\n".join(f.prototype() + ";" for f in tr.functions) + "\n\n"
           + "\n".join(f.source() for f in tr.functions),
           "OBSERVER_ARRAYS": pointers, "OBSERVER_FRESH": fresh,
           "OBSERVER_CONSTANTS": (f"    static const ss_EdgeTable ep = {_c_struct_value(ep)};\n"
                                  f"    static const ss_PackedObserver op = "
                                  f"{_c_struct_value(op)};\n"
                                  f"    static const double ap[{len(ap)}] = "
                                  f"{{{', '.join(cnum(float(v)) for v in ap)}}};"),
           "VIEW_TO_MEAS": "\n".join(f"    meas[{k}] = y[{int(i)}];"
                                      for k, i in enumerate(MEASURED)),
           "OBSERVE": "ss_o_observe", "OBSERVER_VIEW": "ss_o_controller_view",
           "UNPACK_RAW": "ss_o_unpack_raw"}
    return head, src, tr


def ctypes_value(value, st):
    """A ctypes struct of the :class:`~sheetsteer.export.ctranslate.StructType` ``st`` whose
    fields read the NamedTuple ``value``: numbers copied, arrays by pointer (they must be
    C-contiguous float64, kept alive by the caller; the C writes them in place), tuples
    copied into fixed arrays.  For calling a compiled translation from Python (tests,
    benchmarks)."""
    import ctypes

    import numpy as np

    fields, args = [], []
    for name, _t, decl in st.fields:
        v = getattr(value, name)
        if decl.startswith("double *"):
            a = np.asarray(v)
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError(f"{st.name}.{name}: needs a C-contiguous float64 array")
            fields.append((name, ctypes.POINTER(ctypes.c_double)))
            args.append(a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        elif decl.startswith("double ") and "[" in decl.split(";")[0]:
            n = len(v)
            fields.append((name, ctypes.c_double * n))
            args.append((ctypes.c_double * n)(*v))
        elif decl.startswith("double "):
            fields.append((name, ctypes.c_double))
            args.append(float(v))
        else:  # a nested struct
            inner = ctypes_value(v, _t)
            fields.append((name, type(inner)))
            args.append(inner)
    cls = type(f"c_{st.name}", (ctypes.Structure,), {"_fields_": fields})
    return cls(*args)


__all__ = ["OBSERVE", "OBSERVER_C", "VIEW", "ctypes_value",
           "library_observer", "library_parts", "observer_source", "translate_library",
           "translate_observer"]
