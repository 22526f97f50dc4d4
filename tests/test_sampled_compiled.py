"""The compiled sampled-data loop ("sampled-fast") against the Python loop, the oracle.

Agreement (the issue's tolerances): the same mode sequence, every switch within one
control period of the oracle's, final poses within 1e-6 mm and 1e-6 deg, and the
loop's own figures (time saturated, slip, held commands) within 1e-9 of the oracle's.
Both loops run the same kernels on the same pre-drawn noise, so in practice they agree
to the last bit; the tests ask only for the stated tolerances.  Facts checked against
hand calculations, not the oracle: the accel-limited wheel ramp, and named failures.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.engines import compiled_loop, python_loop
from sheetsteer.hybrid import TerminationCause
from sheetsteer.model.state import S
from sheetsteer.nips.automaton import P
from sheetsteer.problem import Problem
from sheetsteer.scenario import on_the_fly_scenario
from sheetsteer.sensing.measurement import noise_draws
from sheetsteer.simulate import run_metrics
from test_sampled import check_realistic_limits

RATE = 2000.0
T = 1.0 / RATE
POS_TOL_MM = 1e-6
ANGLE_TOL_DEG = 1e-6


def assert_loops_agree(sc):
    """Run both loops; assert the issue's agreement; return (fast, reference)."""
    fast = simulate(sc, engine="fast")
    ref = simulate(sc, engine="reference")
    assert fast.engine == "sampled-fast" and ref.engine == "sampled-reference"
    assert fast.termination is ref.termination, (fast.message, ref.message)
    assert fast.message == ref.message
    fm = [(m, ) for m, _, _ in fast.mode_intervals()]
    rm = [(m, ) for m, _, _ in ref.mode_intervals()]
    assert fm == rm
    fj, rj = fast.hybrid.jumps, ref.hybrid.jumps
    assert [j.edge for j in fj] == [j.edge for j in rj]
    for a, b in zip(fj, rj, strict=True):
        assert abs(a.t - b.t) <= T + 1e-12, (a.edge, a.t, b.t)
    xf, xr = fast.x[-1], ref.x[-1]
    for k in (S.X, S.Y):
        assert abs(xf[k] - xr[k]) <= POS_TOL_MM
    for k in (S.PHI, S.PHI1, S.PHI2):
        assert abs(math.degrees(xf[k] - xr[k])) <= ANGLE_TOL_DEG
    for k in (S.THETA1_DOT, S.THETA2_DOT):
        assert abs(xf[k] - xr[k]) <= 1e-6  # rad/s
    sf, sr = fast.summary(), ref.summary()
    for name in ("steer1", "steer2", "wheel1", "wheel2"):
        assert sf["saturated_s"][name] == pytest.approx(sr["saturated_s"][name], abs=1e-9)
    assert sf["singular_samples"] == sr["singular_samples"]
    assert sf["converged"] == sr["converged"] and sf["loop"] == sr["loop"] == "sampled"
    if sc.contact.plant == "compliant":
        for key in ("max_slip_mm", "max_slip_speed_mm_s"):
            assert sf[key] == pytest.approx(sr[key], rel=1e-9, abs=1e-12)
    if fast.on_the_fly:
        assert sf["timing_error_mm"] == pytest.approx(sr["timing_error_mm"], abs=POS_TOL_MM)
        cf, cr = sf["correction_distance_mm"], sr["correction_distance_mm"]
        assert (cf is None) == (cr is None)
        if cf is not None:  # one control period of travel
            assert abs(cf - cr) <= sc.reference.process_speed_mm_s * T + 1e-9
    return fast, ref


REALISTIC = dict(control_rate_hz=RATE, sensor_noise=True)


@pytest.mark.parametrize("plant", ["rigid", "compliant"])
def test_paper_scenario_loops_agree(plant):
    fast, _ = assert_loops_agree(paper_scenario(plant=plant, **REALISTIC))
    assert fast.success and fast.summary()["converged"]
    assert fast.summary()["plant"] == plant


def _box(n, seed):
    rng = np.random.default_rng(seed)
    return [tuple(v) for v in np.column_stack([rng.uniform(-20, 20, n), rng.uniform(-10, 10, n),
                                               rng.uniform(-5, 5, n)])]


@pytest.mark.parametrize("plant", ["rigid", "compliant"])
@pytest.mark.parametrize("x0,y0,phi0", _box(2, 8))
def test_box_sample_loops_agree(x0, y0, phi0, plant):
    assert_loops_agree(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, plant=plant,
                                      t_end_s=6.0, **REALISTIC))


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["rigid", "compliant"])
@pytest.mark.parametrize("x0,y0,phi0", _box(6, 81))
def test_box_sample_loops_agree_more(x0, y0, phi0, plant):
    fast, _ = assert_loops_agree(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, plant=plant,
                                                t_end_s=15.0, **REALISTIC))
    check_realistic_limits(fast)


FAULTS = {
    "freeze": dict(freeze_at_s=0.3, freeze_for_s=0.02),
    "delay": dict(delay_samples=3),
    "lags": dict(wheel_lag_s=0.002, steer_lag_s=0.002),
    "steer_rate_limit": dict(steer_rate_limit_deg_s=200.0),
    "slip_fault": dict(plant="compliant", slip_fault_wheel=1, slip_fault_at_s=0.4,
                       slip_fault_for_s=0.01),
    "substeps": dict(plant_substeps=3),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_each_fault_loops_agree(fault):
    kw = {**REALISTIC, "t_end_s": 2.0, **FAULTS[fault]}
    fast, _ = assert_loops_agree(paper_scenario(**kw))
    if fault == "steer_rate_limit":
        rates = np.abs(np.diff(fast.x[:, S.PHI1])) / np.maximum(np.diff(fast.t), 1e-12)
        assert np.degrees(rates[np.diff(fast.t) > 0]).max() <= 200.0 * (1 + 1e-6)
        assert fast.summary()["saturated_s"]["steer1"] > 0.0
    if fault == "slip_fault":
        assert fast.summary()["max_slip_speed_mm_s"] > 5.0


def test_on_the_fly_loops_agree():
    assert_loops_agree(on_the_fly_scenario(500.0, timing_error_mm=0.5, y0_mm=2.0, phi0_deg=1.0,
                                           plant="compliant", **REALISTIC))


def test_sweep_row_is_the_recorded_runs_metrics():
    """record=False (a sweep's run) keeps the same figures as the recorded run's rows."""
    for sc in (paper_scenario(plant="compliant", t_end_s=4.0, **REALISTIC),
               on_the_fly_scenario(500.0, timing_error_mm=0.5, **REALISTIC)):
        m = compiled_loop.run(Problem.from_scenario(sc), record=False).figures
        s = simulate(sc).summary()
        if sc.reference.process_speed_mm_s > 0:
            assert m["timing_error_mm"] == pytest.approx(s["timing_error_mm"], abs=1e-12)
            assert m["correction_distance_mm"] == pytest.approx(s["correction_distance_mm"],
                                                                abs=1e-9)
        row = run_metrics(sc)
        full = simulate(sc).metrics()
        ref = simulate(sc, engine="reference").metrics()
        assert row.engine == full.engine == "sampled-fast" and ref.engine == "sampled-reference"
        for f in dataclasses.fields(row):
            a, b, c = getattr(row, f.name), getattr(full, f.name), getattr(ref, f.name)
            if f.name == "engine":
                continue
            if isinstance(a, float) and math.isnan(a):
                assert math.isnan(b) and math.isnan(c), f.name
            elif isinstance(a, float):
                assert a == pytest.approx(b, abs=1e-9) and a == pytest.approx(c, abs=1e-6), f.name
            else:
                assert a == b == c, f.name


def test_noise_is_drawn_as_seven_per_sample_from_the_seed():
    """The pre-drawn array is the stream the per-sample draws would give."""
    p = paper_scenario(sensor_noise=True, sensor_seed=7, control_rate_hz=RATE).sensors
    rng = np.random.default_rng(np.random.SeedSequence(7))
    by_sample = np.array([rng.standard_normal(7) for _ in range(50)])
    assert np.array_equal(noise_draws(p, 50), by_sample)
    # the compiled loop draws its own, sample by sample, with numba's Generator: NumPy's
    # ziggurat, so the very same numbers (over a whole 15 s run's worth of samples)
    from sheetsteer.engines._compiled_loop_kernel import draw_noise
    from sheetsteer.sensing.measurement import N_NOISE, noise_generator

    n = 30_001
    rng, row, kernel = noise_generator(p), np.empty(N_NOISE), np.empty((n, N_NOISE))
    for k in range(n):
        draw_noise(rng, row)
        kernel[k] = row
    assert np.array_equal(kernel, noise_draws(p, n))
    a = simulate(paper_scenario(t_end_s=0.3, sensor_seed=3, **REALISTIC))
    b = simulate(paper_scenario(t_end_s=0.3, sensor_seed=3, **REALISTIC))
    c = simulate(paper_scenario(t_end_s=0.3, sensor_seed=4, **REALISTIC))
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_saturated_wheel_ramp_is_the_accel_limit_times_time(engine):
    """Independent fact: from rest, q3's wheel servo asks far more than 20 rad/s^2, so both
    wheels ramp at exactly the limit, theta_dot = a t (RK4 is exact on a ramp); with zero
    steering and equal wheels the sheet moves straight, x = x0 + r a t^2 / 2 (eqs. 17-19
    at phi_i = 0), and each wheel is saturated the whole time."""
    a, t_end = 20.0, 0.04  # q3 -> q1 needs 1 rad/s: reached at 0.05 s
    res = simulate(paper_scenario(control_rate_hz=RATE, wheel_accel_limit_rad_s2=a,
                                  t_end_s=t_end), engine=engine)
    assert set(res.mode) == {"q3"}
    t, x = res.t, res.x
    r, x0 = res.scenario.mechanism.r_mm, res.scenario.x0_mm
    assert np.abs(x[:, S.THETA1_DOT] - a * t).max() <= 1e-12
    assert np.abs(x[:, S.THETA2_DOT] - a * t).max() <= 1e-12
    assert np.abs(x[:, S.X] - (x0 + r * a * t ** 2 / 2)).max() <= 1e-12
    assert np.abs(x[:, S.Y] - res.scenario.y0_mm).max() == 0.0
    sat = res.summary()["saturated_s"]
    assert sat["wheel1"] == pytest.approx(t_end, abs=1e-12)
    assert sat["wheel2"] == pytest.approx(t_end, abs=1e-12)
    assert sat["steer1"] == sat["steer2"] == 0.0


# --- failures end the run with a named cause, in both loops, never an exception ------------
def _both(pb):
    run = compiled_loop.run(pb, record=True)
    fast, ref = run.solution, python_loop.run(pb).solution
    assert fast.termination is ref.termination and fast.message == ref.message
    assert len(fast.t) == len(ref.t) and np.array_equal(fast.mode, ref.mode)
    norec = compiled_loop.run(pb, record=False)
    assert norec.termination is fast.termination and norec.solution is None
    return fast, run


def test_a_zeno_chain_is_named():
    """Guards forced to overlap (low 10 > high 0 rad/s, no dwell): q3 -> q1 -> q3 ... in one
    sample; more than MAX_CHAIN edges end the run with ZENO at t = 0."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, min_dwell_s=0.0,
                                              t_end_s=0.01))
    x0 = pb.x0.copy()
    x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = 5.0
    pb = dataclasses.replace(pb, x0=x0)
    pb.params[P.SPEED_LOW], pb.params[P.SPEED_HIGH] = 10.0, 0.0
    fast, _ = _both(pb)
    assert fast.termination is TerminationCause.ZENO and "Zeno" in fast.message
    assert fast.t[-1] == 0.0


@pytest.mark.parametrize("plant,cause", [("rigid", TerminationCause.NAN_STATE),
                                         ("compliant", TerminationCause.SOLVER_FAILURE)])
def test_a_non_finite_state_is_named(plant, cause):
    """A NaN in the state: the rigid plant ends with NAN_STATE after the first period, the
    compliant one with SOLVER_FAILURE (its force balance cannot be evaluated)."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, t_end_s=0.01, plant=plant))
    x0 = pb.x0.copy()
    x0[S.Y] = np.nan
    fast, _ = _both(dataclasses.replace(pb, x0=x0))
    assert fast.termination is cause
    assert len(fast.t) == 1  # the one sample before the failing period


def test_a_non_converging_force_balance_is_named():
    """Nips with almost no grip (1e-9 N) under a sheet arriving at 500 mm/s: the Newton
    solve of the force balance stalls far from balance; the run says so."""
    sc = on_the_fly_scenario(500.0, plant="compliant", t_end_s=0.2, creep_long_n_per_mm_s=1e-3,
                             creep_lat_n_per_mm_s=1e-6, friction_limit_n=1e-9, **REALISTIC)
    fast, m = _both(Problem.from_scenario(sc))
    assert fast.termination is TerminationCause.SOLVER_FAILURE
    assert "force balance" in fast.message and m.figures["balance_ratio"] > 1e-6
    row = run_metrics(sc)  # a sweep row: no exception, the cause in status and message
    assert row.status == "solver-failure" and "force balance" in row.message
    assert row.engine == "sampled-fast"


def test_a_singular_law_holds_the_command_in_both_loops():
    """q2 entered with zero steering: E2 is singular, every sample holds the last command
    (counted), the run goes on; both loops count the same samples."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, t_end_s=0.01))
    x0 = pb.x0.copy()
    x0[S.THETA1_DOT] = x0[S.THETA2_DOT] = 0.7  # inside the hysteresis band: no edge fires
    from sheetsteer.nips.automaton import SheetMode

    pb = dataclasses.replace(pb, x0=x0, mode0=SheetMode.Q2)
    fast, m = _both(pb)
    ref_ex = python_loop.run(pb).extras
    assert fast.success and m.extras["singular_samples"] == ref_ex["singular_samples"] > 0


def test_compiled_loop_runs_as_python_with_numba_disabled():
    """NUMBA_DISABLE_JIT=1 (debugging, mutation runs): the loop runs uncompiled, same answer."""
    import json
    import os
    import subprocess
    import sys

    code = (
        "import json\n"
        "from sheetsteer.scenario import scenario_from_params\n"
        "from sheetsteer.simulate import simulate\n"
        "r = simulate(scenario_from_params({'control_rate_hz': 2000, 't_end_s': 0.02}))\n"
        "s = r.summary()\n"
        "print(json.dumps([s['engine'], s['final']['x_mm'], s['final']['phi_deg']]))\n"
    )
    out = {}
    for flag in ("1", "0"):
        env = {**os.environ, "NUMBA_DISABLE_JIT": flag}
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0, p.stderr[-2000:]
        out[flag] = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["1"][0] == out["0"][0] == "sampled-fast"
    assert out["1"][1] == pytest.approx(out["0"][1], abs=1e-9)  # mm
    assert out["1"][2] == pytest.approx(out["0"][2], abs=1e-9)  # deg
