"""What an engine needs to run one maneuver, built once from a :class:`Scenario`.

:class:`Problem` is the adapter between the user's scenario and the engines:
the automaton H, the packed parameter vector its kernels read, the initial
state and mode, the spec vector and the event options.  Every engine takes a
Problem and nothing else, so the automaton is built once per run and every
engine sees the same one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from sheetsteer.control.gains import GainParams
from sheetsteer.control.precision import fly_terms
from sheetsteer.hybrid import DEFAULT_EVENTS, Controller, EventOptions, HybridAutomaton
from sheetsteer.model.state import N_STATE, S
from sheetsteer.nips import compiled
from sheetsteer.nips.automaton import LAWS, SheetMode, SheetSystem, build_automaton, build_system
from sheetsteer.nips.spec import pack_spec
from sheetsteer.planning.cache import plan_of
from sheetsteer.scenario import Scenario

#: the initial mode of H: q3, the start from rest (or the spin-up on the fly)
MODE0 = SheetMode.Q3


def initial_state(sc: Scenario) -> np.ndarray:
    """Init of H: the sheet at rest at (x0, y0, phi0), wheels still, steering zero.

    On the fly (``process_speed_mm_s`` > 0) the sheet arrives at the process
    speed instead: both wheels turn at v / r.
    """
    x0 = np.zeros(N_STATE)
    x0[S.X] = sc.x0_mm
    x0[S.Y] = sc.y0_mm
    x0[S.PHI] = math.radians(sc.phi0_deg)
    v = sc.reference.process_speed_mm_s
    if v > 0:
        x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = v / sc.mechanism.r_mm
    return x0


def tracking_gains(g: GainParams) -> GainParams:
    """The gains on a plan: q1/q2's scaled to the plan's bandwidth (see GainParams)."""
    return g.scaled(g.plan_gain_scale)


def system_of(sc: Scenario, plan=None, table: np.ndarray | None = None) -> SheetSystem:
    """The automaton's parameter object for a scenario (mechanism, gains, reference...).

    With a ``plan`` (the ``"optimal"`` reference), or a ready reference
    ``table`` (the on-board planner's), that table is the reference and the
    modes use :func:`tracking_gains`; a sampled loop's laws then average the plan's
    feedforward over its control period (packed at ``CONTROL_PERIOD``).
    """
    target = (sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg))
    rate = sc.sampled.control_rate_hz  # the laws average a plan over the period (0: none)
    period = 1.0 / rate if rate > 0 else 0.0
    sp = sc.spec  # the hold's zones are fractions of the final limits
    tol = (sp.final_pos_tol_mm, sp.final_phi_tol_deg, sp.final_steer_tol_deg)
    if plan is None and table is None:
        gains, creep = fly_terms(sc, sc.gains)  # the on-the-fly law (control.precision)
        return build_system(sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg), target,
                            sc.mechanism, gains, sc.switching, sc.reference, spec_tol=tol,
                            fly_creep_mm_s=creep, control_period_s=period)
    if table is None:
        from sheetsteer.planning.tracking import reference_table

        table = reference_table(plan)
    gains, creep = fly_terms(sc, tracking_gains(sc.gains), on_plan=True)
    return build_system(sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg), target,
                        sc.mechanism, gains, sc.switching, sc.reference,
                        table=table, plan_steer_gain=sc.gains.plan_steer_servo,
                        spec_tol=tol, fly_creep_mm_s=creep, control_period_s=period)


def spec_of(sc: Scenario) -> np.ndarray:
    """The packed spec vector of :mod:`sheetsteer.nips.spec` for a scenario."""
    sp = sc.spec
    return pack_spec(sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg),
                     sp.final_pos_tol_mm, sp.final_phi_tol_deg, sp.final_speed_tol_rad_s,
                     sp.final_steer_tol_deg, sc.reference.process_speed_mm_s)


@dataclass(frozen=True)
class Problem:
    """One maneuver, ready for an engine.

    Attributes
    ----------
    scenario : Scenario
        Every parameter, as the user gave it.
    system : SheetSystem
        The parameter objects and their packed vector (``system.packed``).
    automaton : HybridAutomaton
        H, built once.
    x0 : ndarray (9,)
        Initial plant state.
    mode0 : SheetMode
        Initial mode (q3: the start from rest, or the spin-up on the fly).
    spec : ndarray
        The packed spec vector (:func:`sheetsteer.nips.spec.pack_spec`).
    events : EventOptions
        How every engine watches and locates guards.
    """

    scenario: Scenario
    system: SheetSystem
    automaton: HybridAutomaton
    x0: np.ndarray
    mode0: SheetMode
    spec: np.ndarray
    events: EventOptions = DEFAULT_EVENTS
    plan: Any = None
    optimum: Any = None
    plan_wall_time_s: float = 0.0
    onboard: Any = None  # reference "onboard": the OnboardResult (its status), else None

    @classmethod
    def from_scenario(cls, sc: Scenario, events: EventOptions = DEFAULT_EVENTS,
                      onboard_library: Any = None) -> Problem:
        """Build the problem of a scenario (the only place a scenario becomes an automaton).

        With ``reference = "optimal"`` the maneuver is planned here, once per
        run: ``plan`` is the tracked plan (limits scaled by
        ``plan_limit_fraction``), ``optimum`` the plan under the full limits
        (the yardstick of ``optimality``; the same plan when the fraction is
        1), and ``plan_wall_time_s`` the time both took with the tabulation.
        With ``reference = "onboard"`` the on-board planner runs from the
        start pose (its library loaded, or built once and cached):
        ``onboard`` is its result, tracked when planned, else the paper's
        reference is (``onboard.status`` says why).  ``onboard_library``: a
        :class:`~sheetsteer.planning.library.Library` to use instead, built
        for the scenario's parameters (:meth:`~sheetsteer.planning.library.
        Library.check`: on the fly also one built for another target x or
        time budget, e.g. a train's, built once for its nominal sheet).
        """
        plan = optimum = onboard = None
        wall = 0.0
        if sc.reference.reference == "onboard":
            from sheetsteer.planning.onboard import plan_onboard

            t0 = time.perf_counter()
            onboard = plan_onboard(sc, onboard_library)
            system = system_of(sc, table=onboard.table) if onboard.planned else system_of(sc)
            wall = time.perf_counter() - t0
        elif sc.reference.reference == "optimal":
            t0 = time.perf_counter()
            plan = plan_of(sc, sc.reference.plan_limit_fraction)
            optimum = plan_of(sc)
            system = system_of(sc, plan)
            wall = time.perf_counter() - t0
        else:
            system = system_of(sc)
        # the hold (q5) is the sampled controller's: the continuous core engine has q1..q4
        hold = sc.sampled.control_rate_hz > 0 and (
            sc.switching.hold == "always"
            or (sc.switching.hold == "edges" and sc.sensing.sensing == "edges"))
        return cls(sc, system, build_automaton(sc.switching, hold=hold), initial_state(sc),
                   MODE0, spec_of(sc), events, plan, optimum, wall, onboard)

    @property
    def params(self) -> np.ndarray:
        """The packed parameter vector every flow, guard, reset and law reads."""
        return self.system.packed

    @cached_property
    def edges(self) -> compiled.EdgeTable:
        """The automaton's edges as the compiled engine's index arrays."""
        return compiled.edge_table(self.automaton)

    @cached_property
    def max_steps(self) -> np.ndarray:
        """Largest integrator step per mode (compiled engine order)."""
        return compiled.max_steps(self.automaton, self.scenario.solver.max_step_s)

    def controller(self) -> Controller:
        """A fresh sampled-data controller on this automaton, in the initial mode."""
        return Controller(self.automaton, LAWS, self.params, self.mode0, n_inputs=4)


__all__ = ["MODE0", "Problem", "initial_state", "plan_of", "spec_of", "system_of", "tracking_gains"]
