"""The plan cache: each maneuver planned once per process, beside the planner.

:func:`plan_of` is what the engines, the results and the command line call for a
scenario's plan; it keeps the last :data:`PLANS_MAX` plans, keyed by everything a
plan depends on.  The planner needs CasADi: a CasADi that does not import raises
:class:`sheetsteer.deps.MissingDependency`, never a silent "no plan".
"""

from __future__ import annotations

from typing import Any

from sheetsteer.deps import require
from sheetsteer.scenario import Scenario


def _planning_scenario(sc: Scenario, limit_fraction: float) -> Scenario:
    """The scenario the planner sees: the actuator limits scaled by ``limit_fraction``."""
    if limit_fraction == 1.0:
        return sc
    a = sc.actuators
    return sc.with_params(
        wheel_speed_limit_rad_s=a.wheel_speed_limit_rad_s * limit_fraction,
        wheel_accel_limit_rad_s2=a.wheel_accel_limit_rad_s2 * limit_fraction,
        steer_limit_deg=a.steer_limit_deg * limit_fraction,
        steer_rate_limit_deg_s=a.steer_rate_limit_deg_s * limit_fraction)


def _plan_key(sc: Scenario, limit_fraction: float) -> tuple:
    """Everything a plan depends on (the cache key of :func:`plan_of`)."""
    return (sc.x0_mm, sc.y0_mm, sc.phi0_deg, sc.x_target_mm, sc.y_target_mm,
            sc.phi_target_deg, sc.t_end_s, sc.sheet_length_mm, sc.sheet_width_mm,
            sc.mechanism, sc.actuators, sc.reference.process_speed_mm_s,
            sc.reference.plan_skew_limit_deg, limit_fraction)


_PLANS: dict[tuple, Any] = {}
PLANS_MAX = 256


def plan_of(sc: Scenario, limit_fraction: float = 1.0):
    """The time-optimal (on the fly, minimum-travel) plan of a scenario's maneuver.

    ``limit_fraction`` scales every actuator limit the planner sees (1: the
    scenario's own, the true optimum).  The skew bound is
    ``plan_skew_limit_deg``, raised to the start's or the target's skew when
    either lies beyond it.  A plan under scaled limits starts from the
    optimum's solution, rescaled in time to fit them
    (:func:`sheetsteer.planning.optimal.plan`'s ``warm``), so the optimum is
    planned first and the pair costs one cold and one warm solve.  Plans are
    cached (the last 256 requests), so the same maneuver is planned once per
    process.

    Raises
    ------
    PlanInfeasible
        When no maneuver meets the request (the message names the constraint).
    MissingDependency
        When CasADi does not import.
    """
    key = _plan_key(sc, limit_fraction)
    hit = _PLANS.get(key)
    if hit is not None:
        return hit
    require("casadi", "the time-optimal planner (reference optimal, sheetsteer plan)",
            "pip install 'casadi>=3.6'")
    from sheetsteer.planning.optimal import plan

    skew = max(sc.reference.plan_skew_limit_deg, abs(sc.phi0_deg), abs(sc.phi_target_deg))
    # under scaled limits: started from the optimum, slowed down to fit (one cold solve per
    # maneuver; the warm one takes about half the iterations)
    warm = None if limit_fraction == 1.0 else plan_of(sc)
    out = plan(_planning_scenario(sc, limit_fraction), skew_limit_deg=skew, warm=warm)
    if len(_PLANS) >= PLANS_MAX:
        _PLANS.pop(next(iter(_PLANS)))
    _PLANS[key] = out
    return out


__all__ = ["PLANS_MAX", "plan_of"]
