"""C99 sources of the sampled plant and of the closed sampled loop (for the FMUs).

``sheetsteer_loop.h/.c`` hold, on top of :mod:`sheetsteer.export.csource`
(the model, the rigid plant's rates, the actuator limits) and
:mod:`sheetsteer.export.c` (the controller):

* the measurement model, translated from
  :func:`sheetsteer.model.measurement.measure_kernel` (noise, quantization,
  delay, freeze).  Its standard-normal draws come from a seeded C generator
  (xoshiro256** seeded by splitmix64, Marsaglia's polar method), not from
  NumPy's ``SeedSequence`` stream: the noise has the same law as in
  ``simulate --noise``, not the same numbers;
* ``ss_plant_advance``: RK4 under a held command through the actuators, the
  stage of :func:`sheetsteer.engines._compiled_loop_kernel.stage` on the rigid
  plant (``ss_actuator_rates``, ``ss_rigid_twist``, ``ss_plant_rates_into``)
  and the hard stops after each step (``ss_apply_stops``);
* ``ss_loop_*``: the loop of :func:`sheetsteer.engines._compiled_loop_kernel.run`
  on the rigid plant: sample k at t = k T (measure, controller step), the
  command held over the period, ``plant_substeps`` RK4 steps.  The loop may
  be advanced to any time: a time between two samples is reached with the
  held command, and the next sample still comes at its own k T.

The tick loop, RK4 and the noise generator are generic numerics written once
as C in ``templates/sheetsteer_loop.c`` (as the mode machine in
``templates/sheetsteer_controller.c``); every equation they call is
translated or printed from its single source.
"""

from __future__ import annotations

from sheetsteer.export import template
from sheetsteer.export.ctranslate import ARR, D, Translator, arr, helper_source, rows
from sheetsteer.model.state import N_STATE
from sheetsteer.sensing import measurement
from sheetsteer.sensing.measurement import N_NOISE, N_SENS

LOOP_H = "sheetsteer_loop.h"
LOOP_C = "sheetsteer_loop.c"
#: the longest measurement delay the fixed delay line holds [samples]
MAX_DELAY = 64


def _sensor_translator() -> Translator:
    tr = Translator(prefix="ss_")
    tr.function(measurement.measure_kernel, [D, D, arr(N_STATE), arr(N_NOISE), ARR, rows(N_STATE),
                                          arr(N_STATE), ARR, arr(N_STATE)])
    return tr


def loop_header(edges: bool = False) -> str:
    """sheetsteer_loop.h: templates/sheetsteer_loop.h with the packed sensors' sizes;
    ``edges``: the plant gives the raw readings too (:mod:`sheetsteer.export.csensors`)
    and the loop's controller steps on them."""
    return template.fill(LOOP_H, N_SENS=N_SENS, N_NOISE=N_NOISE, MAX_DELAY=MAX_DELAY,
                         P_DELAY=measurement.P_DELAY, P_NOISE=measurement.P_NOISE,
                         P_Q_ANGLE=measurement.P_Q_ANGLE, P_Q_STEER=measurement.P_Q_STEER,
                         P_S_STEER=measurement.P_S_STEER, EDGES=int(edges))


def loop_source() -> str:
    """sheetsteer_loop.c: templates/sheetsteer_loop.c with the translated measurement model."""
    tr = _sensor_translator()
    return template.fill(LOOP_C, HELPERS=helper_source(tr.helpers),
                         KERNELS="\n".join(f.source() for f in tr.functions))


def sources(edges: bool = False) -> dict[str, str]:
    """sheetsteer_loop.h and .c (``edges``: :func:`loop_header`)."""
    return {LOOP_H: loop_header(edges), LOOP_C: loop_source()}


__all__ = ["LOOP_C", "LOOP_H", "MAX_DELAY", "loop_header", "loop_source", "sources"]
