"""The engines: each takes one :class:`sheetsteer.problem.Problem` and runs it.

* :mod:`~sheetsteer.engines.reference`: the generic Python hybrid simulator;
* :mod:`~sheetsteer.engines.fast`: the same automaton compiled with numba;
* :mod:`~sheetsteer.engines.python_loop`: sampled-data control with sensors,
  actuators and an optional compliant plant, in Python ("sampled-reference", the
  oracle);
* :mod:`~sheetsteer.engines.compiled_loop`: the same loop compiled ("sampled-fast").

Every engine keeps one contract (:mod:`~sheetsteer.engines.contract`): a module with
``NAME`` and ``run(pb, *, record, progress)`` returning an
:class:`~sheetsteer.engines.contract.EngineRun`; :data:`sheetsteer.simulate.ENGINE_TABLE`
says which one runs a scenario.  :mod:`sheetsteer.simulate` wraps their runs in results.
"""
