"""Direct collocation of the steerable-nips maneuver as one CasADi NLP.

The formulation (why each choice) is described in
:mod:`sheetsteer.planning.optimal`; this module builds the NLP once per grid
size and hands back a solver whose every numeric setting (geometry, limits,
boundary poses, scales) is an NLP parameter or a bound, so that one compiled
solver serves every scenario of that grid.

Decision variables, all scaled to O(1):

* ``T``: the final time [s] over ``t_scale``;
* ``pose[:, k]``, k = 0..N: (x, y, phi) at the grid nodes, over
  (pos_scale, pos_scale, phi_scale);
* ``pose_inner[:, k, c]``: (x, y, phi) at the d - 1 interior Radau points of
  interval k (the last Radau point is the node k + 1);
* ``wheels[:, k]``, k = 0..N: (theta1_dot, theta2_dot, phi1, phi2) over
  (wheel_speed_limit, wheel_speed_limit, steer_limit, steer_limit);
* ``inputs[:, k]``, k = 0..N-1: (theta1_ddot, theta2_ddot, phi1_dot,
  phi2_dot) over their limits, held over interval k.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from functools import cache

import casadi as ca
import numpy as np

from sheetsteer.model.state import S
from sheetsteer.planning import casadi_model

#: pose states collocated by the NLP, and the input-integrator states propagated exactly
POSE = (S.X, S.Y, S.PHI)
WHEELS = (S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2)
#: the wheel angles: they enter no derivative, and are the integrals of the wheel speeds
WHEEL_ANGLES = ((S.THETA1, S.THETA1_DOT), (S.THETA2, S.THETA2_DOT))


class NlpParam(IntEnum):
    """Named entries of the planner NLP's parameter vector ``p`` (geometry, scales)."""

    R = 0  #: wheel radius [mm]
    B = 1  #: half nip spacing [mm]
    SPEED = 2  #: process speed [mm/s] (0: rest to rest)
    X_TARGET = 3  #: x of the target at t = 0 of the schedule [mm]
    HALF_LENGTH = 4  #: half sheet length less the nip margin [mm]
    HALF_WIDTH = 5  #: half sheet width less the nip margin [mm]
    POS_SCALE = 6  #: scale of x, y [mm]
    PHI_SCALE = 7  #: scale of phi [rad]
    WHEEL_SCALE = 8  #: scale of the wheel speeds [rad/s]
    STEER_SCALE = 9  #: scale of the steering angles [rad]
    ACCEL_SCALE = 10  #: scale of the wheel accelerations [rad/s^2]
    STEER_RATE_SCALE = 11  #: scale of the steering rates [rad/s]
    T_SCALE = 12  #: scale of the final time [s]
    SMOOTHING = 13  #: weight of the input-smoothing term [-]


N_PARAMS = len(NlpParam)


def radau_matrices(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Radau IIA collocation points and the differentiation matrix of their interpolant.

    Returns
    -------
    tau : ndarray, shape (degree + 1,)
        0 followed by the ``degree`` Radau points on (0, 1] (the last is 1).
    D : ndarray, shape (degree, degree + 1)
        ``D[c, j]`` = L_j'(tau[c + 1]), L_j the Lagrange polynomial through tau.
    """
    tau = np.array([0.0, *ca.collocation_points(degree, "radau")])
    D = np.zeros((degree, degree + 1))
    for j in range(degree + 1):
        others = np.delete(tau, j)
        lj = np.poly1d(others, r=True) / np.prod(tau[j] - others)
        dlj = lj.deriv()
        for c in range(degree):
            D[c, j] = dlj(tau[c + 1])
    return tau, D


@dataclass(frozen=True)
class Layout:
    """Where each block of decision variables and constraints sits in the NLP vectors."""

    n_intervals: int
    degree: int
    tau: np.ndarray
    n_x: int
    t: int
    pose: np.ndarray  # indices, shape (3, N + 1)
    pose_inner: np.ndarray  # (3, N, degree - 1)
    wheels: np.ndarray  # (4, N + 1)
    inputs: np.ndarray  # (4, N)
    constraint_groups: dict[str, tuple[int, int]]  # name -> (start, stop) in g


def _layout(n: int, degree: int) -> Layout:
    counter = iter(range(10**9))

    def block(*shape):
        size = int(np.prod(shape))
        return np.array([next(counter) for _ in range(size)]).reshape(shape)

    t = int(block(1)[0])
    pose = block(3, n + 1)
    pose_inner = block(3, n, degree - 1)
    wheels = block(4, n + 1)
    inputs = block(4, n)
    tau, _ = radau_matrices(degree)
    return Layout(n, degree, tau, next(counter), t, pose, pose_inner, wheels, inputs, {})


@dataclass(frozen=True)
class Transcription:
    """A compiled NLP for one grid, with its layout."""

    layout: Layout
    solver: ca.Function
    constraints: ca.Function  # g(w, p): to evaluate violations after a solve
    warm_solver: ca.Function  # the same NLP, started from a solution (WARM_START_OPTIONS)


#: IPOPT's convergence settings.  Measured over the core box (62 poses, N = 60), against
#: the former adaptive barrier at tol = constr_viol_tol = 1e-10: 28 % fewer iterations
#: in all (worst case 70 against 151), every T* equal to within 8e-7 or lower (6 poses
#: reach a better local optimum, by up to 2.8 %).  A scaled constraint violation of 1e-9
#: is below 2e-8 mm of pose (pos_scale <= 22 mm), far inside the 1e-6 mm to which the
#: re-simulated plan must match, and the tracked table is re-simulated anyway
#: (:mod:`sheetsteer.planning.tracking`); tol = 1e-8 moves T* by < 1e-6 relative.
SOLVER_OPTIONS = {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-4,
                  "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-9}
#: IPOPT settings of a solve started from another plan's solution: the tracked plan,
#: which must be feasible (constr_viol_tol stays 1e-9) but need not be optimal to 1e-8:
#: at tol = 1e-6 its T is within 3.1e-5 (relative, longer) of the 1e-8 solve over the core
#: box, in 23 % fewer iterations (median 16, worst 51).  No multipliers: the other plan's
#: did not cut the iterations.
WARM_START_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
                      "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.tol": 1e-6,
                      "ipopt.acceptable_tol": 1e-5}


@cache
def transcription(n_intervals: int, degree: int = 3) -> Transcription:
    """Build (once per grid) the NLP of the maneuver; see the module docstring."""
    lay = _layout(n_intervals, degree)
    tau, D = radau_matrices(degree)
    w = ca.SX.sym("w", lay.n_x)
    p = ca.SX.sym("p", N_PARAMS)
    rhs = casadi_model.plant_rhs()
    delta_fn = casadi_model.constraint_error()
    r, b = p[NlpParam.R], p[NlpParam.B]
    pose_scale = ca.vertcat(p[NlpParam.POS_SCALE], p[NlpParam.POS_SCALE],
                            p[NlpParam.PHI_SCALE])
    wheel_scale = ca.vertcat(p[NlpParam.WHEEL_SCALE], p[NlpParam.WHEEL_SCALE],
                             p[NlpParam.STEER_SCALE], p[NlpParam.STEER_SCALE])
    input_scale = ca.vertcat(p[NlpParam.ACCEL_SCALE], p[NlpParam.ACCEL_SCALE],
                             p[NlpParam.STEER_RATE_SCALE], p[NlpParam.STEER_RATE_SCALE])
    T = w[lay.t] * p[NlpParam.T_SCALE]
    h = T / n_intervals

    def pose_at(k, c):  # physical pose at Radau point c (0 = node k) of interval k
        if c == 0:
            return w[lay.pose[:, k]] * pose_scale
        if c == degree:
            return w[lay.pose[:, k + 1]] * pose_scale
        return w[lay.pose_inner[:, k, c - 1]] * pose_scale

    def full_state(pose, wheels):
        xs = [0] * len(S)
        for i, idx in enumerate(POSE):
            xs[idx] = pose[i]
        for i, idx in enumerate(WHEELS):
            xs[idx] = wheels[i]
        return ca.vertcat(*xs)

    groups: dict[str, list[ca.SX]] = {"collocation": [], "wheel_update": [], "no_slip": [],
                                      "nips_under_sheet": [], "schedule": []}
    smooth = 0
    for k in range(n_intervals):
        wk = w[lay.wheels[:, k]] * wheel_scale
        uk = w[lay.inputs[:, k]] * input_scale
        poses = [pose_at(k, c) for c in range(degree + 1)]
        for c in range(1, degree + 1):
            wc = wk + tau[c] * h * uk[[0, 1, 2, 3]]
            xc = full_state(poses[c], wc)
            dx = rhs(xc, ca.vertcat(uk), r, b)
            slope = sum(D[c - 1, j] * poses[j] for j in range(degree + 1))
            groups["collocation"].append((slope - h * dx[list(POSE)]) / pose_scale)
            if c == degree and k < n_intervals - 1:  # at the nodes; node N is fixed
                groups["no_slip"].append(delta_fn(xc, r, b) / (r * p[NlpParam.WHEEL_SCALE]))
        w_next = w[lay.wheels[:, k + 1]] * wheel_scale
        groups["wheel_update"].append((w_next - wk - h * uk) / wheel_scale)
        if k + 1 < n_intervals:
            du = w[lay.inputs[:, k + 1]] - w[lay.inputs[:, k]]
            smooth += ca.sumsqr(du)
    half_l, half_w = p[NlpParam.HALF_LENGTH], p[NlpParam.HALF_WIDTH]
    for k in range(1, n_intervals + 1):  # node 0 is fixed (and checked by the Scenario)
        x, y, phi = ca.vertsplit(pose_at(k, 0))
        c, s = ca.cos(phi), ca.sin(phi)
        for py in (b, -b):  # the nip at world (0, py) in the sheet's frame, over the margins
            u_sheet = c * (-x) + s * (py - y)
            v_sheet = -s * (-x) + c * (py - y)
            groups["nips_under_sheet"].append(ca.vertcat(u_sheet / half_l, v_sheet / half_w))
    x_end = w[lay.pose[0, n_intervals]] * p[NlpParam.POS_SCALE]
    groups["schedule"].append((x_end - p[NlpParam.SPEED] * T - p[NlpParam.X_TARGET])
                              / p[NlpParam.POS_SCALE])

    g_parts, bounds = [], {}
    start = 0
    for name, parts in groups.items():
        g = ca.vertcat(*parts)
        g_parts.append(g)
        bounds[name] = (start, start + g.numel())
        start += g.numel()
    g = ca.vertcat(*g_parts)
    objective = w[lay.t] + p[NlpParam.SMOOTHING] * smooth / n_intervals
    lay = Layout(lay.n_intervals, lay.degree, lay.tau, lay.n_x, lay.t, lay.pose, lay.pose_inner,
                 lay.wheels, lay.inputs, bounds)
    nlp = {"x": w, "p": p, "f": objective, "g": g}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": 1000, "ipopt.linear_solver": "mumps", **SOLVER_OPTIONS}
    solver = ca.nlpsol("sheetsteer_plan", "ipopt", nlp, opts)
    warm = ca.nlpsol("sheetsteer_plan_warm", "ipopt", nlp, {**opts, **WARM_START_OPTIONS})
    return Transcription(lay, solver, ca.Function("g", [w, p], [g]), warm)
