"""A sampled-data controller: the automaton's discrete state and the four mode laws.

:class:`Controller` is what a real-time loop on a test rig calls every sample:
``u = ctl.step(t, measurement)``.  It holds the discrete state (the mode, when
it was entered, the jumps so far), evaluates the guards of the automaton
(:func:`sheetsteer.steerable_nips.build_automaton`) on the sample, takes the
enabled edge of highest priority, and returns the command of the new mode's
law (:data:`sheetsteer.steerable_nips.LAWS`) -- the same kernels the
continuous engines integrate.  The sampled-data simulator
(:mod:`sheetsteer.sampled`) runs this very object.

Guards are evaluated on samples: an edge fires at the first sample where its
guard is >= 0 and its minimum dwell has passed, which is why the wheel-speed
guards carry hysteresis and a dwell.  Resets that would move a physical
state (the steering) cannot act on a real plant; in the sampled loop the
steering is driven to zero by the q3/q4 laws instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sheetsteer.control.errors import ControlSingularityError
from sheetsteer.hybrid import mode_name
from sheetsteer.model.state import N_STATE

#: most edges taken within one sample before the controller reports Zeno behaviour
MAX_CHAIN = 4


class ZenoError(RuntimeError):
    """More than MAX_CHAIN edges fired within one sample."""


@dataclass(frozen=True)
class ControllerJump:
    """A mode change decided by the controller."""

    t: float
    edge: str
    source: object
    target: object


class Controller:
    """The steerable-nips hybrid controller, for a sampled-data loop.

    Parameters
    ----------
    system : SheetSystem
        Parameters and reference (``sheetsteer.simulate.system_of(scenario)``).
    automaton : HybridAutomaton
        ``build_automaton(scenario.switching)``.
    laws : dict
        Mode -> ``law(t, x, p) -> u`` (``steerable_nips.LAWS``).
    mode0 : mode key
        Initial mode (q3, the start from rest).

    Examples
    --------
    >>> from sheetsteer import paper_scenario
    >>> from sheetsteer.control.controller import Controller
    >>> ctl = Controller.for_scenario(paper_scenario())
    >>> u = ctl.step(0.0, ctl.initial_measurement)
    >>> ctl.mode.value, u.shape
    ('q3', (4,))
    """

    def __init__(self, system, automaton, laws, mode0) -> None:
        self.system = system
        self.p = system.packed
        self.automaton = automaton
        self.laws = laws
        self.mode = mode0
        self.t_entry = 0.0
        self.jumps: list[ControllerJump] = []
        self.singular_samples = 0  # samples where a law met a singular matrix
        self.initial_measurement = np.zeros(N_STATE)
        self._last_u = np.zeros(4)

    @classmethod
    def for_scenario(cls, sc) -> Controller:
        """The controller of a :class:`~sheetsteer.scenario.Scenario`."""
        from sheetsteer.simulate import initial_state, system_of
        from sheetsteer.steerable_nips import LAWS, SheetMode, build_automaton

        ctl = cls(system_of(sc), build_automaton(sc.switching), LAWS, SheetMode.Q3)
        ctl.initial_measurement = initial_state(sc)
        return ctl

    def step(self, t: float, measurement: np.ndarray) -> np.ndarray:
        """One sample: update the mode from the guards, return the command.

        Parameters
        ----------
        t : float
            Sample time [s].
        measurement : ndarray (9,)
            The measured plant state (:class:`sheetsteer.model.state.S` order).

        Returns
        -------
        ndarray (4,)
            (theta1_ddot, theta2_ddot, phi1_dot, phi2_dot) to hold until the next sample.

        Raises
        ------
        ZenoError
            If more than ``MAX_CHAIN`` edges fire within one sample.
        """
        y = np.asarray(measurement, dtype=float)
        for _ in range(MAX_CHAIN + 1):
            edge = self._enabled_edge(t, y)
            if edge is None:
                break
            self.jumps.append(ControllerJump(t, edge.label, self.mode, edge.target))
            self.mode, self.t_entry = edge.target, t
        else:
            raise ZenoError(f"Zeno behaviour at t = {t:.6g} s: more than {MAX_CHAIN} edges in "
                            f"one sample, last {self.jumps[-1].edge!r}")
        try:
            u = np.asarray(self.laws[self.mode](t, y, self.p), dtype=float)
        except ControlSingularityError:
            # a measured wheel speed or steering at the singular point: hold the last
            # command for this sample (the guards leave the mode on the next samples)
            self.singular_samples += 1
            u = self._last_u
        if not np.all(np.isfinite(u)):
            self.singular_samples += 1
            u = self._last_u
        self._last_u = u
        return u

    def _enabled_edge(self, t: float, y: np.ndarray):
        best = None
        for e in self.automaton.edges_from(self.mode):
            if t - self.t_entry < e.min_dwell_s:
                continue
            if e.guard(t, y, self.p) >= 0.0 and (best is None or e.priority < best.priority):
                best = e
        return best

    def __repr__(self) -> str:
        return (f"Controller(mode={mode_name(self.mode)}, t_entry={self.t_entry:.6g}, "
                f"{len(self.jumps)} jumps)")
