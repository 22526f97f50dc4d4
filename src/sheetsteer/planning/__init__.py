"""Planning: time-optimal and minimum-travel maneuvers under the actuator limits.

The planner (:mod:`sheetsteer.planning.optimal`) needs CasADi and derives its model on
import, which takes about a second; this package loads it on first use of one of its
names, so that importing the plan cache (:mod:`sheetsteer.planning.cache`), which every
engine run does, costs nothing.

>>> from sheetsteer import paper_scenario
>>> from sheetsteer.planning import plan
>>> p = plan(paper_scenario())          # doctest: +SKIP
>>> round(p.T_s, 3)                     # doctest: +SKIP
0.101
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from sheetsteer.planning.optimal import Objective, PlanInfeasible, check_request, plan
    from sheetsteer.planning.result import PLAN_COLUMNS, Plan

#: public name -> the submodule that defines it
_HOME = {"Objective": "optimal", "PlanInfeasible": "optimal", "check_request": "optimal",
         "plan": "optimal", "PLAN_COLUMNS": "result", "Plan": "result"}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{home}"), name)


__all__ = ["PLAN_COLUMNS", "Objective", "Plan", "PlanInfeasible", "check_request", "plan"]
