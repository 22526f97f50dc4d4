"""The engines: each takes one :class:`sheetsteer.problem.Problem` and runs it.

* :mod:`~sheetsteer.engines.reference`: the generic Python hybrid simulator;
* :mod:`~sheetsteer.engines.fast`: the same automaton compiled with numba;
* :mod:`~sheetsteer.engines.sampled`: sampled-data control with sensors,
  actuators and an optional compliant plant, compiled ("sampled-fast") or in
  Python ("sampled-reference", the oracle).

They return raw solutions; :mod:`sheetsteer.simulate` wraps them in results.
"""

#: the names an engine goes by in summaries and sweep rows
ENGINE_NAMES = ("fast", "reference", "sampled-fast", "sampled-reference")
