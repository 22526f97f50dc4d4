"""One mode's closed loop as a python-control system (issue 10, item 5).

:func:`control_system` returns the continuous closed loop of one mode of the
automaton, on the rigid plant, as a ``control.NonlinearIOSystem``:

* **states**: ``x_mm, y_mm, phi_deg, theta1_dot_rad_s, theta2_dot_rad_s,
  phi1_deg, phi2_deg``, named as in ``trajectory.csv`` and in its units
  (:data:`sheetsteer.result.STATE_COLUMNS`).  The wheel angles are left out:
  no flow, guard or law reads them.
* **inputs**: disturbances added to the four commands the mode's law issues,
  ``d_theta1_ddot_rad_s2, d_theta2_ddot_rad_s2, d_phi1_dot_deg_s,
  d_phi2_dot_deg_s``; zero gives the mode's own closed loop.
* **outputs**: the states.

The right-hand side is the engines' own: the mode's control law from
:data:`sheetsteer.nips.automaton.LAWS` and the plant
:func:`sheetsteer.model.numeric.plant_flow_kernel`, on the packed parameter
vector of :class:`sheetsteer.problem.Problem` (the composition every
``flow_qN`` of the automaton makes).  Nothing is retyped: the units are
converted at the boundary, and only there.

The system is time-varying through the reference (q1, q2, q3); q4 holds the
target and does not read t.  Only python-control is imported here lazily, so
that ``sheetsteer`` runs without it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.state import INPUT_LABELS, N_STATE
from sheetsteer.nips.automaton import LAWS, P, SheetMode
from sheetsteer.problem import Problem
from sheetsteer.result import STATE_COLUMNS
from sheetsteer.scenario import ConfigError, Scenario

#: the system's state names: trajectory.csv's plant-state columns
STATES: tuple[str, ...] = tuple(STATE_COLUMNS)
_INDEX = np.array([k for k, _ in STATE_COLUMNS.values()])
_FACTOR = np.array([f for _, f in STATE_COLUMNS.values()])
#: the inputs' units and factors from the library's, one per command of INPUT_LABELS
_INPUT_UNITS = (("rad_s2", 1.0), ("rad_s2", 1.0), ("deg_s", math.degrees(1.0)),
                ("deg_s", math.degrees(1.0)))
#: the system's input names: a disturbance added to each command, in the file units
INPUTS: tuple[str, ...] = tuple(f"d_{lab}_{unit}" for lab, (unit, _)
                                in zip(INPUT_LABELS, _INPUT_UNITS, strict=True))
_IN_FACTOR = np.array([f for _, f in _INPUT_UNITS])

MODES = tuple(m.value for m in SheetMode)
INSTALL_HINT = "pip install 'sheetsteer[control]'"


def to_plant_state(z: Any) -> np.ndarray:
    """The 9-entry plant state (mm, rad) of a system state (trajectory units); wheel angles 0."""
    z = np.asarray(z, dtype=float)
    if z.shape != (len(STATES),):
        raise ValueError(f"a state has {len(STATES)} entries {STATES}, got shape {z.shape}")
    xs = np.zeros(N_STATE)
    xs[_INDEX] = z / _FACTOR
    return xs


def from_plant_state(xs: Any) -> np.ndarray:
    """The system state (trajectory units) of a 9-entry plant state, or of rows of them."""
    xs = np.asarray(xs, dtype=float)
    return xs[..., _INDEX] * _FACTOR


def target_state(sc: Scenario) -> np.ndarray:
    """The scenario's target at rest (wheels still, steering zero) as a system state."""
    xs = np.zeros(N_STATE)
    xs[_INDEX[:3]] = (sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg))
    return from_plant_state(xs)


def _mode_of(mode: str | SheetMode) -> SheetMode:
    if isinstance(mode, SheetMode):
        return mode
    try:
        return SheetMode(str(mode).lower())
    except ValueError:
        raise ConfigError(f"mode must be one of {', '.join(MODES)}, got {mode!r}") from None


def closed_loop_rhs(sc: Scenario, mode: str | SheetMode):
    """``f(t, z, d) -> dz/dt`` of one mode's closed loop in the system's units (module doc).

    Raises
    ------
    ConfigError
        For an unknown mode, or a sampled-data scenario (``control_rate_hz`` > 0,
        which the compliant plant needs): the system is the continuous loop on
        the rigid plant.
    """
    q = _mode_of(mode)
    if sc.sampled.control_rate_hz > 0:
        raise ConfigError("control_system is the continuous closed loop: control_rate_hz "
                          f"must be 0, got {sc.sampled.control_rate_hz:g}")
    p = Problem.from_scenario(sc).params
    law = LAWS[q]
    r, b = p[P.R], p[P.B]

    def rhs(t: float, z: np.ndarray, d: np.ndarray) -> np.ndarray:
        xs = to_plant_state(z)
        u = law(t, xs, p) + np.asarray(d, dtype=float) / _IN_FACTOR
        return plant_flow_kernel(xs, u, r, b)[_INDEX] * _FACTOR

    return rhs


def control_system(sc: Scenario, mode: str | SheetMode, *, name: str | None = None):
    """The closed loop of one mode as a ``control.NonlinearIOSystem`` (module doc).

    Parameters
    ----------
    sc : Scenario
        Every parameter (gains, geometry, reference, target), e.g. ``paper_scenario()``.
    mode : {"q1", "q2", "q3", "q4"} or SheetMode
        The mode whose closed loop to return.
    name : str, optional
        The system's name; default ``"sheetsteer_q1"`` etc.

    Returns
    -------
    control.NonlinearIOSystem
        States :data:`STATES`, inputs :data:`INPUTS`, outputs the states.

    Examples
    --------
    >>> import control
    >>> from sheetsteer import paper_scenario
    >>> from sheetsteer.export import control_system
    >>> from sheetsteer.export.pycontrol import target_state
    >>> sc = paper_scenario()
    >>> lin = control.linearize(control_system(sc, "q4"), target_state(sc))
    >>> sorted(round(float(s.real)) for s in lin.poles())  # doctest: +SKIP
    [-89, -50, -50, -11, -8, -8, 0]
    """
    try:
        import control
    except ImportError:
        raise ImportError(f"control_system needs python-control: {INSTALL_HINT}") from None
    q = _mode_of(mode)
    rhs = closed_loop_rhs(sc, q)
    return control.NonlinearIOSystem(
        lambda t, z, d, params: rhs(t, z, d), None, inputs=list(INPUTS),
        states=list(STATES), outputs=list(STATES), name=name or f"sheetsteer_{q.value}")


__all__ = ["INPUTS", "STATES", "closed_loop_rhs", "control_system", "from_plant_state",
           "target_state", "to_plant_state"]
