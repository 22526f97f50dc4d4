"""The facade: choose the engine for a scenario, run it, wrap the result.

Nothing here knows how an engine works: the scenario becomes a
:class:`~sheetsteer.problem.Problem` once, and the chosen engine runs it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from sheetsteer.problem import Problem
from sheetsteer.result import RunMetrics, SheetResult
from sheetsteer.scenario import ConfigError, Scenario

#: the engines a caller may ask for: "fast" compiled, "reference" the Python oracle, for
#: continuous and sampled-data scenarios alike
ENGINES = ("fast", "reference")


def _check_engine(engine: str) -> None:
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {ENGINES}, got {engine!r}")


def simulate(sc: Scenario, *, engine: str = "fast",
             progress: Callable[[float], None] | None = None) -> SheetResult:
    """Simulate one maneuver from rest at (x0, y0, phi0) to rest at the target.

    Parameters
    ----------
    sc : Scenario
        The maneuver and every parameter, e.g. ``paper_scenario()``.
    engine : {"fast", "reference"}
        "fast" (default) runs the numba-compiled loop (:mod:`sheetsteer.engines.fast`);
        "reference" runs the generic Python hybrid simulator.  Both run the
        same flow, guard and reset kernels with the same event semantics.
        With ``control_rate_hz`` > 0 the sampled-data loop
        (:mod:`sheetsteer.engines.sampled`) runs: compiled with "fast"
        (engine name "sampled-fast"), the Python oracle with "reference"
        ("sampled-reference").  Nothing falls back to another engine: the
        engine that ran is ``result.engine`` and the summary's ``engine``.
    progress : callable, optional
        Called with the simulated time [s] as the run goes on (the fast engine
        reports once, at the end).

    Returns
    -------
    SheetResult
        Arrays, derived signals, ``summary()``, ``to_csv()``.

    Examples
    --------
    >>> from sheetsteer import paper_scenario, simulate
    >>> res = simulate(paper_scenario(t_end_s=0.5))
    >>> str(res.mode[0]), res.engine
    ('q3', 'fast')
    """
    _check_engine(engine)
    pb = Problem.from_scenario(sc)
    if sc.sampled.control_rate_hz > 0:
        from sheetsteer.engines import sampled

        if engine == "fast":
            sol, m, wall = sampled.run_sampled_fast(pb, record=True)
            if progress is not None:
                progress(float(sol.t[-1]))
            extras = dict(m["extras"])
            estimates = extras.pop("estimates", None)
            if m["includes_compile"]:
                extras["wall_time_includes_compile"] = True
            return SheetResult(scenario=sc, hybrid=sol, wall_time_s=wall,
                               engine=sampled.FAST_NAME, samples=m["samples"],
                               estimates=estimates, **_plans(pb, extras))
        rows: list = []
        sol, extras, wall = sampled.simulate_sampled(pb, progress=progress, samples=rows)
        estimates = extras.pop("estimates", None)
        return SheetResult(scenario=sc, hybrid=sol, wall_time_s=wall,
                           engine=sampled.REFERENCE_NAME, estimates=estimates,
                           samples=np.array(rows).reshape(-1, sampled.N_SAMPLE),
                           **_plans(pb, extras))
    if engine == "fast":
        from sheetsteer.engines.fast import run_fast

        sol, metrics, wall = run_fast(pb, record=True)
        if progress is not None:
            progress(float(sol.t[-1]))
        extras = {"wall_time_includes_compile": True} if metrics["includes_compile"] else {}
        return SheetResult(scenario=sc, hybrid=sol, wall_time_s=wall, engine="fast",
                           **_plans(pb, extras))
    from sheetsteer.engines.reference import run_reference

    sol, wall = run_reference(pb, progress=progress)
    return SheetResult(scenario=sc, hybrid=sol, wall_time_s=wall, engine="reference",
                       **_plans(pb))


def _plans(pb: Problem, extras: dict | None = None) -> dict:
    """The problem's plans for the result (reference "optimal"; empty otherwise), and the
    ``extras`` with the on-board planner's status (reference "onboard")."""
    out = {} if extras is None else {"extras": extras}
    if pb.onboard is not None:
        out["extras"] = {**(extras or {}), **pb.onboard.summary()}
    if pb.plan is None:
        return out
    return {**out, "plan": pb.plan, "optimum": pb.optimum,
            "plan_wall_time_s": pb.plan_wall_time_s}


def run_metrics(sc: Scenario, *, engine: str = "fast",
                optimality: bool | None = None) -> RunMetrics:
    """Simulate one maneuver and keep only its metrics (a sweep's run).

    On the fast engine no trajectory is recorded.  Never raises for a run
    that fails numerically: the record's ``status`` says what happened.

    ``optimality`` (default: on for ``reference = "optimal"``, which plans
    anyway) adds the distance to optimal (:meth:`RunMetrics.with_optimality`):
    on the paper's reference that plans the optimum for each run (about
    0.1-0.3 s), so it is off by default there.

    Raises
    ------
    PlanInfeasible
        With ``reference = "optimal"`` when no maneuver meets the request.
    """
    _check_engine(engine)
    if optimality is None:
        optimality = sc.reference.reference == "optimal"
    onboard = None
    if engine == "reference":
        res = simulate(sc, engine=engine)
        m = res.metrics()
        optimum = res.optimum_plan() if optimality else None
        onboard = res.extras.get("onboard_status")
    else:
        pb = Problem.from_scenario(sc)
        if sc.sampled.control_rate_hz > 0:
            from sheetsteer.engines import sampled

            _, raw, _ = sampled.run_sampled_fast(pb, record=False)
            m = RunMetrics.from_sampled(raw)
        else:
            from sheetsteer.engines.fast import run_fast

            _, raw, _ = run_fast(pb, record=False)
            m = RunMetrics.from_fast(raw)
        optimum = _optimum(pb) if optimality else None
        if pb.onboard is not None:
            onboard = pb.onboard.status.name.lower()
    if onboard is not None:
        from sheetsteer.planning.onboard_kernel import OnboardStatus

        m = replace(m, onboard_status=int(OnboardStatus[onboard.upper()]))
    return m.with_optimality(optimum, sc.reference.process_speed_mm_s)


def _optimum(pb: Problem):
    """The problem's optimum (planned here on the paper's reference), None if none exists."""
    if pb.optimum is not None:
        return pb.optimum
    from sheetsteer.planning.cache import plan_of

    try:
        return plan_of(pb.scenario)
    except (ValueError, RuntimeError):  # no plan exists (as SheetResult.optimum_plan)
        return None  # a CasADi that does not import raises MissingDependency instead


__all__ = ["ENGINES", "run_metrics", "simulate"]
