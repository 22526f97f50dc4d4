"""The facade: choose the engine for a scenario, run it, wrap the result.

Nothing here knows how an engine works: the scenario becomes a
:class:`~sheetsteer.problem.Problem` once, and the chosen engine runs it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import replace
from types import ModuleType

from sheetsteer.problem import Problem
from sheetsteer.result import RunMetrics, SheetResult
from sheetsteer.scenario import ConfigError, Scenario

#: which engine runs a scenario: (the engine asked for, a sampled-data scenario?) -> the
#: module of :mod:`sheetsteer.engines` that runs it (its ``NAME`` is the engine that ran,
#: its ``run(pb, *, record, progress)`` returns an
#: :class:`~sheetsteer.engines.contract.EngineRun`).  A new engine is a new module and a
#: row here.
ENGINE_TABLE: dict[tuple[str, bool], str] = {
    ("fast", False): "fast",
    ("reference", False): "reference",
    ("fast", True): "compiled_loop",
    ("reference", True): "python_loop",
}
#: the engines a caller may ask for: "fast" compiled, "reference" the Python oracle, for
#: continuous and sampled-data scenarios alike
ENGINES = tuple(dict.fromkeys(asked for asked, _ in ENGINE_TABLE))


def engine_for(sc: Scenario, engine: str) -> ModuleType:
    """The engine module that runs ``sc`` when ``engine`` is asked for (:data:`ENGINE_TABLE`).

    Raises
    ------
    ConfigError
        For an engine name not in :data:`ENGINES`.
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {ENGINES}, got {engine!r}")
    module = ENGINE_TABLE[engine, sc.sampled.control_rate_hz > 0]
    return importlib.import_module(f"sheetsteer.engines.{module}")


def simulate(sc: Scenario, *, engine: str = "fast",
             progress: Callable[[float], None] | None = None,
             onboard_library=None) -> SheetResult:
    """Simulate one maneuver from rest at (x0, y0, phi0) to rest at the target.

    Parameters
    ----------
    sc : Scenario
        The maneuver and every parameter, e.g. ``paper_scenario()``.
    engine : {"fast", "reference"}
        "fast" (default) runs the numba-compiled loop (:mod:`sheetsteer.engines.fast`);
        "reference" runs the generic Python hybrid simulator.  Both run the
        same flow, guard and reset kernels with the same event semantics.
        With ``control_rate_hz`` > 0 the sampled-data loop runs: compiled with
        "fast" (:mod:`sheetsteer.engines.compiled_loop`, engine name
        "sampled-fast"), the Python oracle with "reference"
        (:mod:`sheetsteer.engines.python_loop`, "sampled-reference").
        :data:`ENGINE_TABLE` holds the choice.  Nothing falls back to another engine: the
        engine that ran is ``result.engine`` and the summary's ``engine``.
    progress : callable, optional
        Called with the simulated time [s] as the run goes on (the fast engine
        reports once, at the end).
    onboard_library : Library, optional
        Reference "onboard": the plan library to plan with (a train's, built for its
        nominal sheet), as :meth:`sheetsteer.problem.Problem.from_scenario` takes it.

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
    runner = engine_for(sc, engine)
    pb = Problem.from_scenario(sc, onboard_library=onboard_library)
    run = runner.run(pb, record=True, progress=progress)
    extras = dict(run.extras)
    if run.includes_compile:
        extras["wall_time_includes_compile"] = True
    return SheetResult(scenario=sc, hybrid=run.solution, wall_time_s=run.wall_time_s,
                       engine=run.engine, samples=run.samples, estimates=run.estimates,
                       **_plans(pb, extras))


def _plans(pb: Problem, extras: dict | None = None) -> dict:
    """The problem's plans for the result (reference "optimal"; empty otherwise), and the
    ``extras`` with the on-board planner's status (reference "onboard")."""
    out = {} if extras is None else {"extras": extras}
    if pb.onboard is not None:
        # a sampled run's own plan (made from its view of the start) over the problem's
        out["extras"] = {**pb.onboard.summary(), **(extras or {})}
    if pb.plan is None:
        return out
    return {**out, "plan": pb.plan, "optimum": pb.optimum,
            "plan_wall_time_s": pb.plan_wall_time_s}


def run_metrics(sc: Scenario, *, engine: str = "fast",
                optimality: bool | None = None) -> RunMetrics:
    """Simulate one maneuver and keep only its metrics (a sweep's run).

    On the compiled engines no trajectory is recorded.  Never raises for a run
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
    runner = engine_for(sc, engine)
    if optimality is None:
        optimality = sc.reference.reference == "optimal"
    pb = Problem.from_scenario(sc)
    run = runner.run(pb, record=False)
    if run.rows is not None:  # a compiled loop: its own row figures, no trajectory
        m = RunMetrics.of(run.engine, run.rows, run.x_end, run.message, run.extras)
    else:  # a Python engine: the figures of its trajectory
        m = SheetResult(scenario=sc, hybrid=run.solution, engine=run.engine,
                        extras=dict(run.extras)).metrics()
    optimum = _optimum(pb) if optimality else None
    if pb.onboard is not None:
        from sheetsteer.planning.onboard_kernel import OnboardStatus

        status = run.extras.get("onboard_status", pb.onboard.status.name.lower())
        m = replace(m, onboard_status=int(OnboardStatus[status.upper()]))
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


__all__ = ["ENGINES", "ENGINE_TABLE", "engine_for", "run_metrics", "simulate"]
