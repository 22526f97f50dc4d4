"""Time-optimal and minimum-travel maneuvers under the actuator limits (issue 9, part 1).

The problem
-----------
States: the plant's 9-state (x, y, phi, theta1, theta2, theta1_dot,
theta2_dot, phi1, phi2) of :mod:`sheetsteer.model.symbolic` [mm, rad, s].
Controls: u = (theta1_ddot, theta2_ddot, phi1_dot, phi2_dot), the model's inputs.
Dynamics: x_dot = f(x) + B(x) u, translated from the SymPy derivation into
CasADi (:mod:`sheetsteer.planning.casadi_model`); no second copy.

minimize T (``objective="time"``) or the schedule's travel v T
(``objective="travel"``, on the fly; the two are the same problem there), over
the free final time T and the controls, subject to

* boundary conditions: rest to rest, the start pose with zero wheel speeds and
  steering at t = 0, the target pose with the same at T; on the fly (process
  speed v > 0), both wheels at v / r and zero steering at both ends, the start
  pose at 0 and the pose on the schedule at T: x(T) = x_T + v T, y_T, phi_T;
* actuator limits: |theta_i_dot| <= wheel_speed_limit, |theta_i_ddot| <=
  wheel_accel_limit, |phi_i| <= steer_limit, |phi_i_dot| <= steer_rate_limit;
* no slip: delta = r sin(phi1) theta1_dot - r sin(phi2) theta2_dot = 0 (eq. 23);
* the sheet stays under the nips: both nips at least ``NIP_MARGIN_MM`` inside
  the sheet's edges, the test of ``Scenario._check_nips_under_sheet``;
* optionally |phi| <= skew_limit.

Discretization
--------------
N intervals of equal length h = T / N.  The controls are held over each
interval (zero-order hold: what a sampled controller applies).  Under a held
input the wheel speeds and steering angles are exactly linear in time (their
rows of f + B u depend on u only, which the code reads off the symbolic
model), so they are propagated in closed form and the wheel-speed and steering
limits, imposed at the nodes, hold at every instant.  The pose is collocated
with Radau IIA of degree 3 (order 5 at the nodes) on each interval; the skew
bound holds at every Radau point and the sheet-under-the-nips test at every
node.  No slip is imposed at the nodes: with four held inputs per interval,
imposing it at all three Radau points leaves one degree of freedom per
interval against the continuous problem's three, and IPOPT then fails to
converge (its multipliers grow without bound); at the nodes it leaves three,
and delta between the nodes is O(h^2) (reported by the tests).

Initial guess and solver
------------------------
:mod:`sheetsteer.planning.guess` builds a slip-free maneuver from smooth
profiles, searched for the shortest one within the limits, and integrates the
pose under its held inputs; IPOPT (exact Hessian, MUMPS, adaptive barrier)
starts there (monotone barrier from mu = 1e-4, tolerances 1e-8 on the scaled
optimality and 1e-9 on the scaled constraints) and converges in 20-90
iterations.  A second solve of the same maneuver under other limits starts
from the first one's solution, rescaled in time (``warm``).  The NLP is built
once per grid size (every number is a parameter or a bound) and cached.
"""

from __future__ import annotations

import math
import time
from enum import Enum

import numpy as np

from sheetsteer.planning import guess as guess_mod
from sheetsteer.planning.result import Plan
from sheetsteer.planning.transcription import N_PARAMS, NlpParam, Transcription, transcription
from sheetsteer.scenario import NIP_MARGIN_MM, ConfigError, Scenario

#: the shortest horizon [s] a plan may have (the NLP's lower bound on T)
T_FLOOR_S = 1e-6


class PlanInfeasible(ConfigError):
    """No maneuver meets the request; the message names the limiting constraint."""


class Objective(Enum):
    """What the planner minimizes."""

    TIME = "time"  #: the maneuver's duration T
    TRAVEL = "travel"  #: on the fly: the schedule's travel v T (same optimum as TIME)


#: IPOPT statuses accepted as a solution
_SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: human names of the NLP's constraint groups and variable blocks (for failures)
_GROUP_NAMES = {
    "collocation": "the kinematics (collocation equations)",
    "wheel_update": "the wheel-speed/steering integration",
    "no_slip": "the no-slip condition delta = 0",
    "nips_under_sheet": "the sheet staying under the nips",
    "schedule": "the target pose on the schedule",
}


def _objective(objective: Objective | str | None, speed: float) -> Objective:
    if objective is None:
        return Objective.TRAVEL if speed > 0 else Objective.TIME
    try:
        obj = Objective(objective) if not isinstance(objective, Objective) else objective
    except ValueError:
        raise ConfigError(f"objective must be 'time' or 'travel', got {objective!r}") from None
    if obj is Objective.TRAVEL and speed <= 0:
        raise ConfigError("objective = 'travel' is the on-the-fly objective (process_speed_mm_s "
                          "> 0); rest to rest, minimize 'time'")
    return obj


def check_request(sc: Scenario, skew_limit_deg: float | None) -> None:
    """Reject requests no maneuver can meet, before solving.

    Raises
    ------
    PlanInfeasible
        Naming the limit: a start or target skew beyond ``skew_limit_deg``, a
        process speed the wheels cannot reach.
    """
    if skew_limit_deg is not None:
        if not math.isfinite(skew_limit_deg) or skew_limit_deg <= 0:
            raise ConfigError(f"skew_limit_deg must be > 0 (or None), got {skew_limit_deg!r}")
        for name, value in (("target skew phi_target_deg", sc.phi_target_deg),
                            ("initial skew phi0_deg", sc.phi0_deg)):
            if abs(value) > skew_limit_deg:
                raise PlanInfeasible(f"{name} = {value:g} deg exceeds skew_limit_deg = "
                                     f"{skew_limit_deg:g} deg")
    v = sc.reference.process_speed_mm_s
    wmax = sc.actuators.wheel_speed_limit_rad_s
    if v / sc.mechanism.r_mm > wmax:
        raise PlanInfeasible(
            f"process speed {v:g} mm/s needs {v / sc.mechanism.r_mm:g} rad/s, above the wheel "
            f"speed limit wheel_speed_limit_rad_s = {wmax:g}")


def _task(sc: Scenario) -> guess_mod.Task:
    a, m = sc.actuators, sc.mechanism
    return guess_mod.Task(
        start=(sc.x0_mm, sc.y0_mm, math.radians(sc.phi0_deg)),
        end=(sc.x_target_mm, sc.y_target_mm, math.radians(sc.phi_target_deg)),
        speed=sc.reference.process_speed_mm_s, r=m.r_mm, b=m.b_mm,
        wheel_speed_limit=a.wheel_speed_limit_rad_s,
        wheel_accel_limit=a.wheel_accel_limit_rad_s2,
        steer_limit=math.radians(a.steer_limit_deg),
        steer_rate_limit=math.radians(a.steer_rate_limit_deg_s))


def _scales(task: guess_mod.Task, t_guess: float) -> np.ndarray:
    (x0, y0, p0), (xt, yt, pt) = task.start, task.end
    p = np.zeros(N_PARAMS)
    p[NlpParam.R], p[NlpParam.B] = task.r, task.b
    p[NlpParam.SPEED], p[NlpParam.X_TARGET] = task.speed, xt
    p[NlpParam.POS_SCALE] = max(1.0, abs(xt - x0), abs(yt - y0))
    p[NlpParam.PHI_SCALE] = max(0.01, abs(pt - p0), abs(p0), abs(pt))
    p[NlpParam.WHEEL_SCALE] = task.wheel_speed_limit
    p[NlpParam.STEER_SCALE] = task.steer_limit
    p[NlpParam.ACCEL_SCALE] = task.wheel_accel_limit
    p[NlpParam.STEER_RATE_SCALE] = task.steer_rate_limit
    p[NlpParam.T_SCALE] = t_guess
    p[NlpParam.SMOOTHING] = 0.0
    return p


def _trivial_plan(sc: Scenario, task: guess_mod.Task, obj: Objective, fine: int) -> Plan:
    rest = task.speed / task.r
    d = 3
    return Plan(T_s=0.0, travel_mm=0.0, process_speed_mm_s=task.speed, objective=obj.value,
                tau=np.array([0.0, 1.0]), pose_nodes=np.array(task.start, float)[:, None],
                pose_inner=np.zeros((3, 0, d - 1)),
                wheel_nodes=np.array([[rest], [rest], [0.0], [0.0]]),
                inputs=np.zeros((4, 0)), r_mm=task.r, b_mm=task.b, status="trivial",
                fine_per_interval=fine)


def plan(sc: Scenario, *, objective: Objective | str | None = None,
         skew_limit_deg: float | None = 4.0, n_intervals: int = 60,
         fine_per_interval: int = 10, t_max_s: float | None = None,
         max_iter: int = 500, warm: Plan | None = None) -> Plan:
    """The time-optimal (or minimum-travel) maneuver of scenario ``sc``.

    Parameters
    ----------
    sc : Scenario
        Start pose (x0_mm, y0_mm, phi0_deg), target, mechanism, actuator limits
        (``sc.actuators``), sheet size, and ``reference.process_speed_mm_s``
        (0: rest to rest; > 0: on the fly).
    objective : {"time", "travel"} or Objective, optional
        Default "time" at rest to rest, "travel" on the fly.
    skew_limit_deg : float or None
        Bound on |phi| along the maneuver [deg]; 4 deg (the issue's); None: no bound.
    n_intervals : int
        Grid intervals N; 60 resolves T* of the paper case to 0.02 % of its
        N = 400 value (0.100682 s against 0.100660 s; a slow test checks 0.2 %).
    fine_per_interval : int
        Samples per interval of the plan's fine grid (``Plan.t``, CSV).
    t_max_s : float, optional
        Longest maneuver accepted [s]; default the scenario's ``t_end_s``.
    max_iter : int
        IPOPT iteration limit.
    warm : Plan, optional
        A solved plan of the same maneuver (start, target, grid) under other
        limits: the solve starts from it, rescaled in time to fit this
        scenario's limits (rest to rest; see :func:`_rescaled`), with IPOPT's
        warm-start settings, instead of from :mod:`~sheetsteer.planning.guess`.
        Over the core box the tracked plan (0.85 of the limits) started from
        the optimum needs a median 20 iterations against 36 from the guess.

    Returns
    -------
    Plan

    Raises
    ------
    PlanInfeasible
        When no maneuver meets the request; the message names the constraint.
    ConfigError
        For a bad argument.
    """
    obj = _objective(objective, sc.reference.process_speed_mm_s)
    if not isinstance(n_intervals, int) or n_intervals < 4:
        raise ConfigError(f"n_intervals must be an integer >= 4, got {n_intervals!r}")
    check_request(sc, skew_limit_deg)
    task = _task(sc)
    t_max = sc.t_end_s if t_max_s is None else float(t_max_s)
    errors = np.subtract(task.end, task.start)
    if np.all(np.abs(errors) < 1e-12):
        return _trivial_plan(sc, task, obj, fine_per_interval)
    if not t_max > T_FLOOR_S:  # the horizon's lower bound would pass its upper one
        budget = "t_end_s" if t_max_s is None else "t_max_s"
        raise PlanInfeasible(f"no maneuver found: the time budget {budget} = {t_max:g} s is "
                             f"below the planner's shortest horizon ({T_FLOOR_S:g} s); "
                             "raise it (the plans here take about 0.05-0.3 s)")

    t0 = time.perf_counter()
    cached = transcription.cache_info().currsize
    tr = transcription(n_intervals)
    build_s = time.perf_counter() - t0 if transcription.cache_info().currsize > cached else 0.0

    t1 = time.perf_counter()
    lay = tr.layout
    if warm is not None and warm.n_intervals == n_intervals and warm.T_s > 0:
        t_guess, pose, inner, wheels, inputs = _rescaled(warm, task)
    else:
        warm = None
        t_guess, pose, inner, wheels, inputs = guess_mod.initial_guess(task, n_intervals, lay.tau)
    t_guess = min(t_guess, t_max)
    p = _scales(task, t_guess)
    p[NlpParam.HALF_LENGTH] = sc.sheet_length_mm / 2 - NIP_MARGIN_MM
    p[NlpParam.HALF_WIDTH] = sc.sheet_width_mm / 2 - NIP_MARGIN_MM
    pose_scale = np.array([p[NlpParam.POS_SCALE], p[NlpParam.POS_SCALE],
                           p[NlpParam.PHI_SCALE]])[:, None]
    wheel_scale = np.array([task.wheel_speed_limit] * 2 + [task.steer_limit] * 2)[:, None]
    input_scale = np.array([task.wheel_accel_limit] * 2 + [task.steer_rate_limit] * 2)[:, None]

    lbx, ubx = np.full(lay.n_x, -np.inf), np.full(lay.n_x, np.inf)
    lbx[lay.t], ubx[lay.t] = T_FLOOR_S / t_guess, t_max / t_guess
    skew = math.radians(skew_limit_deg) / p[NlpParam.PHI_SCALE] if skew_limit_deg else np.inf
    for block in (lay.pose[2], lay.pose_inner[2]):
        lbx[block], ubx[block] = -skew, skew
    lbx[lay.wheels], ubx[lay.wheels] = -1.0, 1.0
    lbx[lay.inputs], ubx[lay.inputs] = -1.0, 1.0
    start = np.array(task.start) / pose_scale[:, 0]
    lbx[lay.pose[:, 0]] = ubx[lay.pose[:, 0]] = start
    end = np.array(task.end[1:]) / pose_scale[1:, 0]
    lbx[lay.pose[1:, -1]] = ubx[lay.pose[1:, -1]] = end
    rest = np.array([task.speed / task.r] * 2 + [0.0, 0.0]) / wheel_scale[:, 0]
    for k in (0, n_intervals):
        lbx[lay.wheels[:, k]] = ubx[lay.wheels[:, k]] = rest
    lbg, ubg = _constraint_bounds(tr)

    x_init = np.zeros(lay.n_x)
    x_init[lay.t] = 1.0
    x_init[lay.pose] = pose / pose_scale
    x_init[lay.pose_inner] = inner / pose_scale[:, :, None]
    x_init[lay.wheels] = np.clip(wheels / wheel_scale, -1.0, 1.0)
    x_init[lay.inputs] = np.clip(inputs / input_scale, -1.0, 1.0)
    x_init = np.clip(x_init, lbx, ubx)

    solver = tr.solver if warm is None else tr.warm_solver
    sol = solver(x0=x_init, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    solve_s = time.perf_counter() - t1
    stats = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    if stats["return_status"] not in _SOLVED:
        budget = "t_end_s" if t_max_s is None else "t_max_s"
        raise PlanInfeasible(_failure_message(tr, sc, w, p, lbx, ubx, lbg, ubg,
                                              np.asarray(sol["lam_x"]).ravel(),
                                              stats["return_status"], t_max, budget))
    T = float(w[lay.t] * t_guess)
    return Plan(T_s=T, travel_mm=task.speed * T, process_speed_mm_s=task.speed,
                objective=obj.value, tau=lay.tau.copy(),
                pose_nodes=w[lay.pose] * pose_scale,
                pose_inner=w[lay.pose_inner] * pose_scale[:, :, None],
                wheel_nodes=w[lay.wheels] * wheel_scale, inputs=w[lay.inputs] * input_scale,
                r_mm=task.r, b_mm=task.b, solve_time_s=solve_s, build_time_s=build_s,
                iterations=int(stats["iter_count"]), status=stats["return_status"],
                fine_per_interval=fine_per_interval,
                info={"skew_limit_deg": skew_limit_deg, "t_guess_s": t_guess,
                      "warm_start": warm is not None})


def _rescaled(warm: Plan, task: guess_mod.Task):
    """A solved plan as the starting point of another solve of the same maneuver.

    Rest to rest the kinematics are driftless, so a plan run c times slower is
    again slip free and reaches the same poses: wheel speeds / c, wheel
    accelerations / c^2, steering rates / c, steering angles and poses unchanged.
    c is the least stretch (or the most compression) that keeps the warm plan's
    wheel speeds, accelerations and steering rates within ``task``'s limits, so
    the starting point is feasible there unless its steering angles are not
    (they are clipped to the bounds).  On the fly (fixed end speeds) c = 1.
    """
    c = 1.0
    if task.speed == 0.0:
        c = max(np.abs(warm.wheel_nodes[:2]).max() / task.wheel_speed_limit,
                math.sqrt(np.abs(warm.inputs[:2]).max() / task.wheel_accel_limit),
                np.abs(warm.inputs[2:]).max() / task.steer_rate_limit)
    scale_w = np.array([1 / c, 1 / c, 1.0, 1.0])[:, None]
    scale_u = np.array([1 / c ** 2, 1 / c ** 2, 1 / c, 1 / c])[:, None]
    return (c * warm.T_s, warm.pose_nodes.copy(), warm.pose_inner.copy(),
            warm.wheel_nodes * scale_w, warm.inputs * scale_u)


def _constraint_bounds(tr: Transcription) -> tuple[np.ndarray, np.ndarray]:
    ng = tr.constraints.size1_out(0)
    lbg, ubg = np.zeros(ng), np.zeros(ng)
    a, b = tr.layout.constraint_groups["nips_under_sheet"]
    lbg[a:b], ubg[a:b] = -1.0, 1.0
    return lbg, ubg


def _failure_message(tr: Transcription, sc: Scenario, w, p, lbx, ubx, lbg, ubg, lam_x,
                     status: str, t_max: float, budget: str) -> str:
    """Name the constraints that bind or fail at IPOPT's last iterate."""
    lay = tr.layout
    g = np.asarray(tr.constraints(w, p)).ravel()
    viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
    worst = sorted(((float(viol[a:b].max()), name)
                    for name, (a, b) in lay.constraint_groups.items() if b > a), reverse=True)
    blocks = {
        f"the time budget T <= {budget} = {t_max:g} s": [lay.t],
        "the wheel speed limit": lay.wheels[:2].ravel(),
        "the steering limit": lay.wheels[2:].ravel(),
        "the wheel acceleration limit": lay.inputs[:2].ravel(),
        "the steering rate limit": lay.inputs[2:].ravel(),
        "the skew limit": np.concatenate([lay.pose[2].ravel(), lay.pose_inner[2].ravel()]),
    }
    free = lbx < ubx  # fixed variables carry the boundary conditions, not limits
    active = []
    for name, idx in blocks.items():
        idx = np.asarray(idx)
        idx = idx[free[idx]]
        if idx.size:
            at_bound = (np.isclose(w[idx], ubx[idx], atol=1e-6)
                        | np.isclose(w[idx], lbx[idx], atol=1e-6))
            if at_bound.any():
                active.append((float(np.abs(lam_x[idx]).max()), name))
    active.sort(reverse=True)
    lines = [f"no maneuver found (IPOPT: {status}) from ({sc.x0_mm:g}, {sc.y0_mm:g}, "
             f"{sc.phi0_deg:g} deg) to ({sc.x_target_mm:g}, {sc.y_target_mm:g}, "
             f"{sc.phi_target_deg:g} deg)"]
    if worst and worst[0][0] > 1e-6:
        lines.append("largest violation: " + ", ".join(
            f"{_GROUP_NAMES[n]} ({v:.2g})" for v, n in worst[:2] if v > 1e-6))
    if active:
        lines.append("limiting: " + ", ".join(n for _, n in active[:3]))
    return "; ".join(lines)
