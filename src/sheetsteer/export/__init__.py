"""Exports of the controller and its closed loops to tools outside sheetsteer.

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
