"""The engine contract: one result type for every engine, one table that picks them, and
kernels that take named structures.

Facts checked by hand, not engine against engine: a sheet at rest on its target in the
final hold (q4) is an equilibrium, so every engine's rows are x0 to the bit on the exact
sample grid, with no jump and convergence at t = 0.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pytest

from sheetsteer import paper_scenario
from sheetsteer.engines.contract import EngineRun
from sheetsteer.engines.kernel_io import RowMetrics, Status
from sheetsteer.hybrid import TerminationCause
from sheetsteer.model.state import N_STATE, S
from sheetsteer.nips.automaton import SheetMode
from sheetsteer.problem import Problem
from sheetsteer.result import RunMetrics
from sheetsteer.scenario import ConfigError
from sheetsteer.simulate import ENGINE_TABLE, ENGINES, engine_for, run_metrics, simulate

RATE = 2000.0


def _scenario(sampled: bool, **kw):
    return paper_scenario(control_rate_hz=RATE if sampled else 0.0, **kw)


def test_the_table_names_four_engines_each_in_its_own_module():
    assert ENGINES == ("fast", "reference")
    mods = {key: engine_for(_scenario(key[1]), key[0]) for key in ENGINE_TABLE}
    assert len({m.__name__ for m in mods.values()}) == len(mods) == 4
    names = {key: m.NAME for key, m in mods.items()}
    assert names == {("fast", False): "fast", ("reference", False): "reference",
                     ("fast", True): "sampled-fast", ("reference", True): "sampled-reference"}
    for m in mods.values():
        assert m.__name__.startswith("sheetsteer.engines.")
        params = inspect.signature(m.run).parameters
        assert list(params)[:3] == ["pb", "record", "progress"]
        assert params["record"].kind is inspect.Parameter.KEYWORD_ONLY
    with pytest.raises(ConfigError, match="engine must be one of"):
        engine_for(_scenario(False), "turbo")


def _at_rest_on_target(sampled: bool, t_end: float) -> Problem:
    """A sheet at rest exactly on its target, steering 0, in the final hold q4."""
    sc = _scenario(sampled, t_end_s=t_end)
    pb = Problem.from_scenario(sc)
    x0 = np.zeros(N_STATE)
    x0[S.X], x0[S.Y], x0[S.PHI] = sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg)
    return dataclasses.replace(pb, x0=x0, mode0=SheetMode.Q4)


@pytest.mark.parametrize("asked,sampled", list(ENGINE_TABLE))
def test_every_engine_returns_one_run_type_and_holds_an_equilibrium(asked, sampled):
    """By hand: q4's law commands nothing at rest on the target and the plant does not
    move, so every row is x0 (bit for bit), on the grid k dt (k = 0 .. t_end / dt)."""
    t_end = 0.05
    pb = _at_rest_on_target(sampled, t_end)
    module = engine_for(pb.scenario, asked)
    seen = []
    run = module.run(pb, record=True, progress=seen.append)
    assert isinstance(run, EngineRun) and run.engine == module.NAME
    assert run.termination is TerminationCause.END_OF_TIME and run.success
    assert run.message == "reached the end of t_span"
    assert run.jumps == [] and run.mode_end is SheetMode.Q4
    assert run.t_end == pytest.approx(t_end, abs=1e-15) and seen and seen[-1] == run.t_end
    sol = run.solution
    dt = 1.0 / RATE if sampled else pb.scenario.solver.sample_dt_s
    n = round(t_end / dt) + 1
    assert len(sol.t) == n
    np.testing.assert_allclose(sol.t, np.arange(n) * dt, rtol=0, atol=1e-15)
    assert np.array_equal(sol.x, np.tile(pb.x0, (n, 1)))
    assert np.array_equal(run.x_end, pb.x0) and set(sol.mode) == {SheetMode.Q4}
    if sampled:
        assert run.samples.shape == (n, 13) and run.extras["loop"] == "sampled"
    if run.rows is not None:  # a compiled loop's own row figures say the same
        assert run.rows == RowMetrics(
            t_converged=0.0, max_abs_steer_rad=0.0, max_abs_delta=0.0, time_q1=0.0,
            time_q2=0.0, time_q3=0.0, time_q4=run.rows.time_q4, time_q5=0.0, n_rows=n,
            n_jumps=0, status=Status.END_OF_TIME)
        assert run.rows.time_q4 == pytest.approx(t_end, abs=1e-15)
        norows = module.run(pb, record=False)
        assert norows.solution is None and norows.rows.n_rows == n
        assert np.array_equal(norows.x_end, pb.x0)


@pytest.mark.parametrize("sampled", [False, True])
def test_one_record_from_every_engine(sampled):
    """RunMetrics.of is the one constructor: the compiled run's own figures and the
    recorded run's trajectory give the same sweep row."""
    sc = _scenario(sampled, t_end_s=0.4, sensor_noise=sampled)
    row = run_metrics(sc)
    full = simulate(sc)
    assert RunMetrics.of(full.engine, full.row_metrics(), full.x[-1], full.message,
                         full.extras) == full.metrics()
    for f in dataclasses.fields(row):
        a, b = getattr(row, f.name), getattr(full.metrics(), f.name)
        if isinstance(a, float) and math.isnan(a):
            assert math.isnan(b), f.name
        elif isinstance(a, float):
            assert a == pytest.approx(b, rel=1e-12, abs=1e-12), f.name
        else:
            assert a == b, f.name


def test_status_is_the_termination_cause_by_name():
    assert [s.cause for s in Status] == list(TerminationCause)
    assert Status.END_OF_TIME == 0


@pytest.mark.parametrize("module", ["sheetsteer.engines._fast_kernel",
                                    "sheetsteer.engines._compiled_loop_kernel"])
def test_no_kernel_entry_point_takes_over_twelve_arguments(module):
    import importlib

    run = importlib.import_module(module).run
    params = inspect.signature(getattr(run, "py_func", run)).parameters
    assert len(params) <= 12, list(params)
