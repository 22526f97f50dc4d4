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
           "simulate"]
__version__ = "0.1.0"
