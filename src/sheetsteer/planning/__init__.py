"""Planning: time-optimal and minimum-travel maneuvers under the actuator limits.

>>> from sheetsteer import paper_scenario
>>> from sheetsteer.planning import plan
>>> p = plan(paper_scenario())          # doctest: +SKIP
>>> round(p.T_s, 3)                     # doctest: +SKIP
0.101
"""

from sheetsteer.planning.optimal import Objective, PlanInfeasible, check_request, plan
from sheetsteer.planning.result import PLAN_COLUMNS, Plan

__all__ = ["PLAN_COLUMNS", "Objective", "Plan", "PlanInfeasible", "check_request", "plan"]
