"""Tests of the time-optimal planner (issue 9, part 1): sheetsteer.planning.

Tolerances, and why:

* re-simulation: the plan's own held inputs, integrated by scipy (DOP853,
  rtol = atol = 1e-12) through the generated numeric model, must end within
  1e-6 mm / 1e-9 rad of the plan's final pose (the issue's check); Radau
  collocation of order 5 at h ~ 1.7 ms leaves ~1e-10 mm.
* limits: the wheel speeds and steering angles are exactly linear inside an
  interval and bounded at the nodes, so they hold everywhere to IPOPT's
  tolerance: 1e-6 relative.  Inputs are bounds of the NLP: 1e-6 relative.
* no slip: delta = 0 at every node; between nodes it is O(h^2): bounded by
  1e-3 r max|theta_dot| (conftest's bound for the hybrid runs), and 1e-6 mm/s at
  the nodes.
* figures of the issue: T* = 0.10 s and 0.23 s within 3 %; on-the-fly travel
  "about 38 mm" within 5 % (it measures 36.4 mm; see the README report).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from sheetsteer.model import _generated as gen
from sheetsteer.model import numeric
from sheetsteer.model.actuators import ActuatorParams
from sheetsteer.model.state import S
from sheetsteer.planning import PLAN_COLUMNS, Plan, PlanInfeasible, plan
from sheetsteer.planning.casadi_model import (
    constraint_error,
    input_integrator_rows,
    plant_rhs,
)
from sheetsteer.scenario import ConfigError, on_the_fly_scenario, paper_scenario

SLOW_LIMITS = {"steer_rate_limit_deg_s": 200.0, "wheel_accel_limit_rad_s2": 1000.0}


@pytest.fixture(scope="module")
def paper_plan() -> Plan:
    return plan(paper_scenario())


@pytest.fixture(scope="module")
def fly_plan() -> Plan:
    return plan(on_the_fly_scenario(500.0))


def resimulate(p: Plan, mech) -> np.ndarray:
    """Integrate the plan's held inputs, interval by interval, from its start state."""
    xs = p.state_at(0.0)
    for k in range(p.n_intervals):
        u = p.inputs[:, k]
        sol = solve_ivp(lambda t, x, u=u: numeric.plant_flow(t, x, u, mech), (0.0, p.h_s), xs,
                        method="DOP853", rtol=1e-12, atol=1e-12)
        assert sol.success
        xs = sol.y[:, -1]
    return xs


# --- the CasADi model is the SymPy model ----------------------------------------------
def test_casadi_dynamics_match_generated_module():
    rng = np.random.default_rng(9)
    rhs, delta = plant_rhs(), constraint_error()
    for _ in range(50):
        xs = rng.uniform(-1, 1, 9) * np.array([50, 50, 0.5, 10, 10, 100, 100, 0.6, 0.6])
        u = rng.uniform(-1, 1, 4) * np.array([4000, 4000, 10, 10])
        r, b = rng.uniform(5, 20), rng.uniform(30, 80)
        mech = paper_scenario(r_mm=r, b_mm=b).mechanism
        want = numeric.plant_flow(0.0, xs, u, mech)
        got = np.array(rhs(xs, u, r, b)).ravel()
        assert_allclose(got, want, rtol=1e-13, atol=1e-10)  # the same expressions
        d = gen.constraint_error(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT],
                                 xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2], r, b)[0]
        assert float(delta(xs, r, b)) == pytest.approx(d, rel=1e-13, abs=1e-10)


def test_input_integrator_rows_read_off_the_model():
    assert input_integrator_rows() == (S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2)


# --- the optimum, re-simulated ----------------------------------------------------------
@pytest.mark.parametrize("case", ["paper", "fly"])
def test_resimulated_controls_reach_the_planned_pose(case, paper_plan, fly_plan):
    p, sc = ((paper_plan, paper_scenario()) if case == "paper"
             else (fly_plan, on_the_fly_scenario(500.0)))
    end = resimulate(p, sc.mechanism)
    planned = p.state_at(p.T_s)
    assert_allclose(end[[S.X, S.Y]], planned[[S.X, S.Y]], rtol=0, atol=1e-6)  # mm
    assert abs(end[S.PHI] - planned[S.PHI]) <= 1e-9  # rad
    # and the planned end is the target (on the schedule)
    target = (sc.x_target_mm + sc.reference.process_speed_mm_s * p.T_s, sc.y_target_mm,
              math.radians(sc.phi_target_deg))
    assert_allclose(end[[S.X, S.Y, S.PHI]], target, rtol=0, atol=1e-6)
    rest = sc.reference.process_speed_mm_s / sc.mechanism.r_mm
    assert_allclose(end[[S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2]], [rest, rest, 0, 0],
                    rtol=0, atol=1e-8)


@pytest.mark.parametrize("case", ["paper", "fly"])
def test_limits_hold_on_the_fine_grid(case, paper_plan, fly_plan):
    p, sc = ((paper_plan, paper_scenario()) if case == "paper"
             else (fly_plan, on_the_fly_scenario(500.0)))
    a = sc.actuators
    tab = p.table()
    tol = 1 + 1e-6
    for c in ("theta1_dot_rad_s", "theta2_dot_rad_s"):
        assert np.abs(tab[c]).max() <= a.wheel_speed_limit_rad_s * tol
    for c in ("theta1_ddot_rad_s2", "theta2_ddot_rad_s2"):
        assert np.abs(tab[c]).max() <= a.wheel_accel_limit_rad_s2 * tol
    for c in ("phi1_deg", "phi2_deg"):
        assert np.abs(tab[c]).max() <= a.steer_limit_deg * tol
    for c in ("phi1_dot_deg_s", "phi2_dot_deg_s"):
        assert np.abs(tab[c]).max() <= a.steer_rate_limit_deg_s * tol
    assert np.abs(tab["phi_deg"]).max() <= 4.0 * tol  # the default skew limit
    r = sc.mechanism.r_mm
    speeds = np.abs(np.column_stack([tab["theta1_dot_rad_s"], tab["theta2_dot_rad_s"]]))
    assert np.abs(tab["delta_mm_s"]).max() <= 1e-3 * r * speeds.max()
    node_delta = [numeric.constraint_error(p.state_at(t), sc.mechanism) for t in p.t_nodes]
    assert np.abs(node_delta).max() <= 1e-6  # mm/s


# --- the figures ----------------------------------------------------------------
def test_paper_case_time_optimum(paper_plan):
    assert paper_plan.T_s == pytest.approx(0.10, rel=0.03)
    # "the steering peaks near 16 deg", and each wheel reverses once
    assert paper_plan.summary()["max_abs_steering_deg"] == pytest.approx(16.0, abs=1.0)
    for row in (0, 1):
        w = paper_plan.wheel_nodes[row, 1:-1]
        assert np.count_nonzero(np.diff(np.sign(w[np.abs(w) > 1e-6]))) == 1


def test_slow_actuators_time_optimum():
    p = plan(paper_scenario(**SLOW_LIMITS))
    assert p.T_s == pytest.approx(0.23, rel=0.03)


def test_on_the_fly_travel(fly_plan):
    assert fly_plan.travel_mm == pytest.approx(38.0, rel=0.05)
    assert fly_plan.travel_mm == pytest.approx(500.0 * fly_plan.T_s)
    # the objective "time" is the same problem on the fly
    assert plan(on_the_fly_scenario(500.0), objective="time").T_s == pytest.approx(
        fly_plan.T_s, rel=1e-6)


# --- warm starts -------------------------------------------------------------------------
TRACKED_LIMITS = {"wheel_speed_limit_rad_s": 85.0, "wheel_accel_limit_rad_s2": 3400.0,
                  "steer_limit_deg": 25.5, "steer_rate_limit_deg_s": 510.0}  # 0.85 x nominal


def test_a_plan_run_slower_is_a_plan_of_slower_limits(paper_plan):
    """The warm start's premise: rest to rest the kinematics are driftless, so the plan
    run c times slower (speeds / c, wheel accelerations / c^2, steering rates / c) is
    again slip free and reaches the same pose; c is the least stretch within the limits."""
    from sheetsteer.planning.optimal import _rescaled, _task

    sc = paper_scenario(**TRACKED_LIMITS)
    T, pose, inner, wheels, inputs = _rescaled(paper_plan, _task(sc))
    ratios = (np.abs(wheels[:2]).max() / 85.0, np.abs(inputs[:2]).max() / 3400.0,
              np.abs(inputs[2:]).max() / math.radians(510.0))
    assert max(ratios) == pytest.approx(1.0, rel=1e-12)  # one limit just met
    assert T / paper_plan.T_s >= 1 / 0.85 ** 0.5 - 1e-12  # at least the acceleration's stretch
    assert_allclose(wheels[2:], paper_plan.wheel_nodes[2:], rtol=0, atol=0)  # steering kept
    slow = dataclasses.replace(paper_plan, T_s=T, pose_nodes=pose, pose_inner=inner,
                               wheel_nodes=wheels, inputs=inputs)
    end = resimulate(slow, sc.mechanism)
    assert_allclose(end[[S.X, S.Y, S.PHI]], [0.0, 0.0, 0.0], rtol=0, atol=1e-6)
    assert_allclose(end[[S.THETA1_DOT, S.THETA2_DOT]], [0.0, 0.0], rtol=0, atol=1e-9)


def test_warm_start_from_the_solution_stays_there(paper_plan):
    again = plan(paper_scenario(), warm=paper_plan)
    assert again.info["warm_start"] and not paper_plan.info["warm_start"]
    # to the warm solve's tolerance (IPOPT tol = 1e-6, WARM_START_OPTIONS): 3.1e-5 at most
    assert again.T_s == pytest.approx(paper_plan.T_s, rel=1e-4)
    assert again.T_s >= paper_plan.T_s * (1 - 1e-8)  # not below the optimum


def test_warm_started_tracked_plan_matches_its_cold_solve(paper_plan):
    """plan_of's tracked plan (started from the optimum) against the same problem solved
    from the initial guess: the same optimum, in fewer iterations."""
    cold = plan(paper_scenario(**TRACKED_LIMITS))
    warm = plan(paper_scenario(**TRACKED_LIMITS), warm=paper_plan)
    # the warm solve stops at IPOPT tol = 1e-6 (WARM_START_OPTIONS): its T may be longer by
    # 3.1e-5 (relative) at most over the core box
    assert warm.T_s == pytest.approx(cold.T_s, rel=1e-4) and warm.T_s >= cold.T_s * (1 - 1e-8)
    assert warm.iterations < cold.iterations
    assert warm.T_s > paper_plan.T_s  # tighter limits cannot be faster


@pytest.mark.slow
def test_grid_refinement_changes_the_optimum_little(paper_plan):
    fine = plan(paper_scenario(), n_intervals=400)
    assert paper_plan.T_s >= fine.T_s * (1 - 1e-6)  # a coarser hold cannot be faster
    assert paper_plan.T_s == pytest.approx(fine.T_s, rel=2e-3)


def test_planning_time(paper_plan, fly_plan):
    # the target is 0.5 s; generous here for a loaded machine
    assert paper_plan.solve_time_s < 2.0 and fly_plan.solve_time_s < 2.0


# --- the reference a tracking controller reads ------------------------------------------
def test_reference_tuple_is_consistent(paper_plan):
    p = paper_plan
    t, dt = (24.5 / p.n_intervals) * p.T_s, 1e-6  # inside an interval: the input is held
    x, xd, xdd, y, yd, ydd, ph, phd, phdd = p.at(t)
    lo, hi = p.at(t - dt), p.at(t + dt)
    assert (hi[0] - lo[0]) / (2 * dt) == pytest.approx(xd, rel=1e-5, abs=1e-3)
    assert (hi[3] - lo[3]) / (2 * dt) == pytest.approx(yd, rel=1e-5, abs=1e-3)
    assert (hi[1] - lo[1]) / (2 * dt) == pytest.approx(xdd, rel=1e-3, abs=1.0)
    assert (hi[4] - lo[4]) / (2 * dt) == pytest.approx(ydd, rel=1e-3, abs=1.0)
    assert (hi[7] - lo[7]) / (2 * dt) == pytest.approx(phdd, rel=1e-3, abs=1e-3)
    # before the start and after the end the reference holds still
    assert p.at(-1.0)[1:3] == (0.0, 0.0)
    end = p.at(p.T_s + 1.0)
    assert_allclose(end, [0, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-8)


def test_on_the_fly_reference_continues_on_the_schedule(fly_plan):
    p = fly_plan
    x, xd, xdd, y, *_ = p.at(p.T_s + 0.1)
    assert x == pytest.approx(-130.0 + 500.0 * (p.T_s + 0.1), abs=1e-6)
    assert xd == pytest.approx(500.0) and xdd == pytest.approx(0.0, abs=1e-9)


def test_csv_header_and_rows(paper_plan):
    text = paper_plan.to_csv()
    lines = text.splitlines()
    assert lines[0].split(",") == list(PLAN_COLUMNS)
    assert lines[0].startswith("t_s,x_mm,y_mm,phi_deg,theta1_dot_rad_s,theta2_dot_rad_s,"
                               "phi1_deg,phi2_deg")
    assert len(lines) == 1 + paper_plan.n_intervals * paper_plan.fine_per_interval + 1
    last = [float(v) for v in lines[-1].split(",")]
    assert last[0] == pytest.approx(paper_plan.T_s)
    assert_allclose(last[1:4], [0.0, 0.0, 0.0], atol=1e-9)


# --- failures ---------------------------------------------------------------------------
def test_target_skew_beyond_the_skew_limit_is_named():
    with pytest.raises(PlanInfeasible, match=r"target skew .* exceeds skew_limit_deg = 4"):
        plan(paper_scenario(phi_target_deg=10.0))
    assert plan(paper_scenario(phi_target_deg=10.0), skew_limit_deg=None).T_s > 0


def test_process_speed_beyond_the_wheels_is_named():
    sc = on_the_fly_scenario(500.0)
    # the Scenario already refuses this; bypass it to test the planner's own check
    object.__setattr__(sc, "actuators", ActuatorParams(wheel_speed_limit_rad_s=40.0))
    with pytest.raises(PlanInfeasible, match="process speed 500 mm/s .* wheel speed limit"):
        plan(sc)


def test_failed_solve_names_the_binding_constraint():
    with pytest.raises(PlanInfeasible, match="time budget T <= t_max_s = 0.05 s") as info:
        plan(paper_scenario(), t_max_s=0.05)
    assert isinstance(info.value, ConfigError)


def test_bad_arguments():
    with pytest.raises(ConfigError, match="objective"):
        plan(paper_scenario(), objective="fastest")
    with pytest.raises(ConfigError, match="on-the-fly objective"):
        plan(paper_scenario(), objective="travel")
    with pytest.raises(ConfigError, match="n_intervals"):
        plan(paper_scenario(), n_intervals=2)


def test_nothing_to_do_is_an_empty_plan():
    p = plan(paper_scenario(x0_mm=0.0, y0_mm=0.0, phi0_deg=0.0))
    assert p.T_s == 0.0 and p.n_intervals == 0
    assert_allclose(p.at(0.5), [0] * 9)
