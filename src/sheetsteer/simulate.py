"""The one entry point: simulate a maneuver on the steerable-nips automaton."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from sheetsteer.hybrid import simulate_hybrid
from sheetsteer.model.state import N_STATE, S
from sheetsteer.result import SheetResult
from sheetsteer.scenario import ConfigError, Scenario
from sheetsteer.steerable_nips import SheetMode, SheetSystem, build_automaton, build_system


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


def system_of(sc: Scenario) -> SheetSystem:
    """The automaton's params object for a scenario (mechanism, gains, reference...)."""
    target = (sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg))
    return build_system(sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg), target,
                        sc.mechanism, sc.gains, sc.switching, sc.reference)


ENGINES = ("fast", "reference")


def simulate(sc: Scenario, *, engine: str = "fast",
             progress: Callable[[float], None] | None = None) -> SheetResult:
    """Simulate one maneuver from rest at (x0, y0, phi0) to rest at the target.

    Parameters
    ----------
    sc : Scenario
        The maneuver and every parameter, e.g. ``paper_scenario()``.
    engine : {"fast", "reference"}
        "fast" (default) runs the numba-compiled loop (:mod:`sheetsteer.fast`);
        "reference" runs the generic Python hybrid simulator.  Both run the
        same flow, guard and reset kernels with the same event semantics.
        With ``control_rate_hz`` > 0 the sampled-data loop
        (:mod:`sheetsteer.sampled`) runs instead, whatever ``engine`` says.
    progress : callable, optional
        Called with the simulated time [s] after each integrator step
        (reference engine; the fast engine reports once, at the end).

    Returns
    -------
    SheetResult
        Arrays, derived signals, ``summary()``, ``to_csv()``.

    Examples
    --------
    >>> from sheetsteer import paper_scenario, simulate
    >>> res = simulate(paper_scenario(t_end_s=0.5))
    >>> res.mode[0]
    'q3'
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {ENGINES}, got {engine!r}")
    if sc.sampled.control_rate_hz > 0:
        from sheetsteer.sampled import simulate_sampled

        return simulate_sampled(sc, progress=progress)  # engine "sampled"
    system = system_of(sc)
    if engine == "fast":
        from sheetsteer.fast import run_fast

        try:
            sol, metrics, wall = run_fast(sc, system, record=True)
        except (ArithmeticError, np.linalg.LinAlgError):
            # a control law failed inside the compiled loop: the reference engine stops at
            # the same place and keeps the trajectory up to it, with the mode and time
            return simulate(sc, engine="reference", progress=progress)
        if progress is not None:
            progress(sc.t_end_s)
        extras = {"wall_time_includes_compile": True} if metrics["includes_compile"] else {}
        return SheetResult(scenario=sc, hybrid=sol, wall_time_s=wall, engine="fast",
                           extras=extras)
    automaton = build_automaton(sc.switching)
    so = sc.solver
    t0 = time.perf_counter()
    sol = simulate_hybrid(
        automaton, initial_state(sc), SheetMode.Q3, (0.0, sc.t_end_s), system.packed,
        max_jumps=so.max_jumps, rtol=so.rtol, atol=so.atol, max_step=so.max_step_s,
        sample_dt=so.sample_dt_s, progress=progress)
    return SheetResult(scenario=sc, hybrid=sol, wall_time_s=time.perf_counter() - t0,
                       engine="reference")
