"""A sampled-data hybrid controller: an automaton's discrete state and its mode laws.

Generic, like the rest of :mod:`sheetsteer.hybrid`: it knows no sheets.
:class:`Controller` is what a real-time loop calls every sample:
``u = ctl.step(t, measurement)``.  It holds the discrete state (the mode, when
it was entered, the jumps so far), evaluates the guards of a
:class:`~sheetsteer.hybrid.HybridAutomaton` on the sample, takes the enabled
edge of highest priority, and returns the command of the new mode's law.  The
steerable-nips problem (:mod:`sheetsteer.problem`) builds one from the same
automaton and kernels that the continuous engines integrate, and the sampled
engine (:mod:`sheetsteer.engines.python_loop`) runs this very object.

Guards are evaluated on samples: an edge fires at the first sample where its
guard is >= 0 and its minimum dwell has passed, which is why the wheel-speed
guards carry hysteresis and a dwell.  Resets that would move a physical
state (the steering) cannot act on a real plant; in the sampled loop the
steering is driven to zero by the q3/q4 laws instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .automaton import mode_name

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
    """A hybrid controller for a sampled-data loop.

    Parameters
    ----------
    automaton : HybridAutomaton
        Its edges (guards, dwell, priority) decide the mode on each sample.
    laws : dict
        Mode -> ``law(t, y, params) -> u``.
    params : any
        Passed to the guards and laws (e.g. a packed parameter vector).
    mode0 : mode key
        Initial mode.
    n_inputs : int
        Length of the command (the hold value before the first good command).

    A law that raises :class:`ArithmeticError` or numpy's ``LinAlgError`` (a
    singular decoupling matrix, say) or returns a non-finite command holds the last command for that
    sample; ``singular_samples`` counts such samples.

    Examples
    --------
    >>> from sheetsteer import paper_scenario
    >>> from sheetsteer.problem import Problem
    >>> pb = Problem.from_scenario(paper_scenario())
    >>> ctl = pb.controller()
    >>> u = ctl.step(0.0, pb.x0)
    >>> ctl.mode.value, u.shape
    ('q3', (4,))
    """

    def __init__(self, automaton, laws, params, mode0, n_inputs: int) -> None:
        self.p = params
        self.automaton = automaton
        self.laws = laws
        self.mode = mode0
        self.t_entry = 0.0
        self.jumps: list[ControllerJump] = []
        self.singular_samples = 0  # samples where a law met a singular matrix
        self._last_u = np.zeros(n_inputs)

    def step(self, t: float, measurement: np.ndarray) -> np.ndarray:
        """One sample: update the mode from the guards, return the command.

        Parameters
        ----------
        t : float
            Sample time [s].
        measurement : ndarray
            What the guards and laws read (for the sheet: the measured plant
            state in :class:`sheetsteer.model.state.S` order).

        Returns
        -------
        ndarray (n_inputs,)
            The command to hold until the next sample.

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
        except (ArithmeticError, np.linalg.LinAlgError):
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
