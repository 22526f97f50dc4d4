"""sheetsteer: control of paper sheets by steerable nips, with hybrid automata.

>>> from sheetsteer import paper_scenario, simulate
>>> res = simulate(paper_scenario())          # doctest: +SKIP
>>> res.summary()["converged"]                # doctest: +SKIP
True
"""

from sheetsteer.scenario import (
    ConfigError,
    Scenario,
    load_config,
    on_the_fly_scenario,
    paper_scenario,
)
from sheetsteer.simulate import simulate

__all__ = ["ConfigError", "Scenario", "load_config", "on_the_fly_scenario", "paper_scenario",
           "plan", "simulate"]


def __getattr__(name: str):
    """``sheetsteer.plan`` loads the planner (and CasADi) only when first asked for."""
    if name == "plan":
        from sheetsteer.planning import plan

        return plan
    raise AttributeError(f"module 'sheetsteer' has no attribute {name!r}")
__version__ = "0.1.0"
