"""Generic hybrid automata and an event-locating hybrid simulator.

Nothing in this subpackage knows about the application: a bouncing ball runs on it.
"""

from .automaton import (
    Edge,
    HybridAutomaton,
    Mode,
    Priority,
    TerminationCause,
    callable_name,
    mode_name,
)
from .options import DEFAULT_EVENTS, EventOptions
from .sampled_controller import Controller, ControllerJump, ZenoError
from .simulator import simulate_hybrid
from .solution import HybridSolution, Jump, verify_hybrid_domain

__all__ = [
    "DEFAULT_EVENTS",
    "Controller",
    "ControllerJump",
    "EventOptions",
    "ZenoError",
    "Edge",
    "HybridAutomaton",
    "HybridSolution",
    "Jump",
    "Mode",
    "Priority",
    "TerminationCause",
    "callable_name",
    "mode_name",
    "simulate_hybrid",
    "verify_hybrid_domain",
]
