"""Exports of the controller and its closed loops to tools outside sheetsteer.

``sheetsteer export c DIR`` writes the sampled controller as a C99 library
(:mod:`sheetsteer.export.c`; the model's C functions, reusable by other C
exports, are :mod:`sheetsteer.export.csource`).

``sheetsteer export fmu --kind controller|plant|closed-loop --out FILE.fmu``
builds an FMI 3.0 co-simulation FMU on that C (:mod:`sheetsteer.export.fmu`;
the sampled plant and closed loop in C are :mod:`sheetsteer.export.cloop`;
the FMI headers come from the optional extra ``pip install 'sheetsteer[fmu]'``).

``sheetsteer.export.control_system(sc, mode)`` is one mode's closed loop as a
python-control ``NonlinearIOSystem`` (:mod:`sheetsteer.export.pycontrol`; needs
the optional extra ``pip install 'sheetsteer[control]'``).  It is loaded on
first use, so importing this package imports neither python-control nor the
model.
"""


def __getattr__(name: str):
    """``control_system`` is loaded only when first asked for."""
    if name == "control_system":
        from sheetsteer.export.pycontrol import control_system

        return control_system
    raise AttributeError(f"module 'sheetsteer.export' has no attribute {name!r}")
