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

from sheetsteer.estimation import observer
from sheetsteer.export import template
from sheetsteer.export.ctranslate import D, Translator, arr, helper_source, struct_type
from sheetsteer.model.state import N_STATE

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


__all__ = ["OBSERVE", "OBSERVER_C", "VIEW", "ctypes_value", "observer_source",
           "translate_observer"]
