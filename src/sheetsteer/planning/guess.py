"""A cheap, slip-free, nearly feasible first maneuver to start the optimizer from.

IPOPT converges slowly from a guess that slips: the no-slip set
r theta1_dot sin(phi1) = r theta2_dot sin(phi2) is a cone, with a singular
point wherever a wheel reverses, and a guess on the wrong side of it spends
hundreds of iterations crossing.  This guess slips nowhere by construction.

Write the wheels' surface velocities in the world as (lambda_k, nu): lambda_k =
r theta_k_dot cos(phi_k) along x, nu = r theta_k_dot sin(phi_k) across, the
same for both wheels (that is delta = 0).  Choosing

    nu = kappa lambda_1 lambda_2,  tan(phi_1) = kappa lambda_2,  tan(phi_2) = kappa lambda_1

satisfies delta = 0 identically, is smooth through a reversal (lambda = 0), and
gives the sheet, by eqs. (17)-(19), x_dot ~ (lambda_1 + lambda_2)/2,
y_dot ~ nu, phi_dot = -(lambda_1 - lambda_2)/(2b).  The profiles are

    lambda_bar(s) = v + bump(s) (a + c m(s)),  lambda_{1,2} = lambda_bar -+ b rho(s),
    rho(s) = dphi/(T B0) bump(s),  kappa(s) = kappa_0 shape(s),

with s = t/T, bump = sin^2(pi s), m = -cos(pi s) (a reversal when c > |a|),
shape = 1 at rest to rest and bump on the fly.  a and kappa_0 are solved from
the longitudinal and lateral errors; (c, T) are searched on a small grid for the
shortest T whose sampled wheel speeds, accelerations, steering angles and rates
stay within the limits.  The pose is then integrated (RK4) under the held inputs
of the NLP's grid, so that the guess meets the collocation equations closely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sheetsteer.model import _generated as gen

_SAMPLES = 241
_S = np.linspace(0.0, 1.0, _SAMPLES)
_BUMP = np.sin(np.pi * _S) ** 2
_M = -np.cos(np.pi * _S)
_B0 = 0.5  # integral of bump over [0, 1]


@dataclass(frozen=True)
class Task:
    """What the guess must do, in the model's units (mm, rad, s)."""

    start: tuple[float, float, float]  # (x0, y0, phi0)
    end: tuple[float, float, float]  # (x_T, y_T, phi_T) of the schedule at t = 0
    speed: float  # process speed [mm/s]
    r: float
    b: float
    wheel_speed_limit: float
    wheel_accel_limit: float
    steer_limit: float
    steer_rate_limit: float


def _profiles(task: Task, c: float, T: float, s: np.ndarray = _S):
    """(theta1_dot, theta2_dot, phi1, phi2) along s for the pair (c, T), or None."""
    v = task.speed
    bump = np.sin(np.pi * s) ** 2
    m = -np.cos(np.pi * s)
    x0, y0, p0 = task.start
    xt, yt, pt = task.end
    dx = xt - x0  # travel beyond the process speed's
    dphi = pt - p0
    a = dx / (T * _B0)
    lam = v + bump * (a + c * m)
    rho = dphi / (T * _B0) * bump
    lam1, lam2 = lam - task.b * rho, lam + task.b * rho
    shape = np.ones_like(s) if v == 0.0 else bump
    # lateral: turning the sheet by dphi about the nips carries its reference point,
    # |x| away from them, across by about x dphi; nu supplies the rest
    x_mid = 0.5 * (x0 + xt + v * T)
    dy = yt - y0 - x_mid * dphi
    lat = np.trapezoid(shape * lam1 * lam2, s) * T
    if abs(lat) < 1e-12:
        if abs(dy) > 1e-9:
            return None
        kappa0 = 0.0
    else:
        kappa0 = dy / lat
    kappa = kappa0 * shape
    phi1, phi2 = np.arctan(kappa * lam2), np.arctan(kappa * lam1)
    th1 = lam1 / (task.r * np.cos(phi1))
    th2 = lam2 / (task.r * np.cos(phi2))
    return np.array([th1, th2, phi1, phi2])


def _worst_ratio(task: Task, c: float, T: float) -> float:
    """Largest sampled |quantity| / limit over the four actuator limits."""
    w = _profiles(task, c, T)
    if w is None:
        return math.inf
    dt = T / (_SAMPLES - 1)
    rates = np.abs(np.diff(w, axis=1)) / dt
    return max(np.abs(w[:2]).max() / task.wheel_speed_limit,
               rates[:2].max() / task.wheel_accel_limit,
               np.abs(w[2:]).max() / task.steer_limit,
               rates[2:].max() / task.steer_rate_limit)


def search(task: Task, margin: float = 0.9) -> tuple[float, float]:
    """(c, T): the grid pair with the shortest T whose limits hold within ``margin``."""
    x0, y0, p0 = task.start
    xt, yt, pt = task.end
    span = (abs(xt - x0) + abs(yt - y0) / math.tan(task.steer_limit)
            + task.b * abs(pt - p0) + 1e-3)
    best = (0.0, math.inf)
    for gamma in np.linspace(-8.0, 8.0, 33):
        lo, hi = 1e-3, 0.05

        def c_of(T: float, g: float = gamma) -> float:
            return g * span / T

        while _worst_ratio(task, c_of(hi), hi) > margin:
            hi *= 2.0
            if hi > 60.0:
                break
        else:
            for _ in range(14):
                mid = 0.5 * (lo + hi)
                if _worst_ratio(task, c_of(mid), mid) > margin:
                    lo = mid
                else:
                    hi = mid
            if hi < best[1]:
                best = (c_of(hi), hi)
    if not math.isfinite(best[1]):
        best = (0.0, 1.0)
    return best


def _twist(pose: np.ndarray, w: np.ndarray, r: float, b: float) -> np.ndarray:
    return np.array(gen.sheet_twist(pose[0], pose[1], pose[2], w[0], w[1], w[2], w[3], r, b))


def initial_guess(task: Task, n_intervals: int, tau: np.ndarray, substeps: int = 2):
    """The guess on the NLP's grid.

    Returns
    -------
    T : float
        Final time [s].
    pose : ndarray (3, N + 1)
        (x, y, phi) at the nodes, integrated under the held inputs.
    pose_inner : ndarray (3, N, d - 1)
        At the interior Radau points.
    wheels : ndarray (4, N + 1)
        (theta1_dot, theta2_dot, phi1, phi2) at the nodes (exactly the profiles).
    inputs : ndarray (4, N)
        Held inputs: the node-to-node slopes of ``wheels``.
    """
    c, T = search(task)
    n = n_intervals
    wheels = _profiles(task, c, T, np.linspace(0.0, 1.0, n + 1))
    h = T / n
    inputs = np.diff(wheels, axis=1) / h
    pose = np.zeros((3, n + 1))
    inner = np.zeros((3, n, len(tau) - 2))
    p = np.array(task.start, dtype=float)
    pose[:, 0] = p
    r, b = task.r, task.b
    for k in range(n):
        t_prev = 0.0
        for ci, tc in enumerate(tau[1:]):
            dt = (tc - t_prev) * h / substeps
            for j in range(substeps):
                s0 = t_prev * h + j * dt
                wk0 = wheels[:, k] + s0 * inputs[:, k]
                wk1 = wheels[:, k] + (s0 + dt / 2) * inputs[:, k]
                wk2 = wheels[:, k] + (s0 + dt) * inputs[:, k]
                k1 = _twist(p, wk0, r, b)
                k2 = _twist(p + dt / 2 * k1, wk1, r, b)
                k3 = _twist(p + dt / 2 * k2, wk1, r, b)
                k4 = _twist(p + dt * k3, wk2, r, b)
                p = p + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if ci < len(tau) - 2:
                inner[:, k, ci] = p
            t_prev = tc
        pose[:, k + 1] = p
    return T, pose, inner, wheels, inputs
