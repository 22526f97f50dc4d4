"""The planned maneuver: its grid solution, evaluation at any time, tables and CSV.

A :class:`Plan` holds the NLP's solution exactly as the collocation defines
it: inputs held over each interval, wheel speeds and steering angles linear
in time inside it (their exact response to a held input), wheel angles
quadratic, and the pose (x, y, phi) the collocation polynomial through the
interval's Radau points.  Everything else (the fine grid, the CSV, the
reference tuple a tracking controller reads) is evaluated from that.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sheetsteer.model import _generated as gen
from sheetsteer.model.state import N_STATE, S

#: plan.csv columns (the trajectory.csv names where they coincide), then the inputs
PLAN_COLUMNS = (
    "t_s", "x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s", "theta2_dot_rad_s",
    "phi1_deg", "phi2_deg", "delta_mm_s", "x_dot_mm_s", "y_dot_mm_s", "phi_dot_deg_s",
    "x_ddot_mm_s2", "y_ddot_mm_s2", "phi_ddot_deg_s2", "theta1_rad", "theta2_rad",
    "theta1_ddot_rad_s2", "theta2_ddot_rad_s2", "phi1_dot_deg_s", "phi2_dot_deg_s",
)

_POSE = (S.X, S.Y, S.PHI)
_WHEELS = (S.THETA1_DOT, S.THETA2_DOT, S.PHI1, S.PHI2)


def _lagrange_weights(tau: np.ndarray, s: float) -> np.ndarray:
    """Weights of the Lagrange interpolant through ``tau`` at ``s``."""
    wts = np.ones(len(tau))
    for j in range(len(tau)):
        for m in range(len(tau)):
            if m != j:
                wts[j] *= (s - tau[m]) / (tau[j] - tau[m])
    return wts


@dataclass(frozen=True)
class Plan:
    """A time-optimal (or minimum-travel) maneuver of the sheet.

    Attributes
    ----------
    T_s : float
        Duration of the maneuver [s] (the optimum of the NLP's grid).
    travel_mm : float
        Distance the sheet's schedule covers during it, process speed times
        T_s [mm]; 0 at rest to rest.
    process_speed_mm_s : float
        0 at rest to rest, else the speed the sheet arrives and leaves at [mm/s].
    objective : str
        "time" or "travel".
    tau : ndarray (d + 1,)
        0 and the Radau points of each interval.
    pose_nodes : ndarray (3, N + 1)
        (x [mm], y [mm], phi [rad]) at the grid nodes.
    pose_inner : ndarray (3, N, d - 1)
        The pose at the interior Radau points.
    wheel_nodes : ndarray (4, N + 1)
        (theta1_dot, theta2_dot [rad/s], phi1, phi2 [rad]) at the nodes.
    inputs : ndarray (4, N)
        (theta1_ddot, theta2_ddot [rad/s^2], phi1_dot, phi2_dot [rad/s]) held
        over each interval.
    r_mm, b_mm : float
        The mechanism the plan is for.
    solve_time_s : float
        Wall time of the IPOPT solve [s] (the initial guess included).
    build_time_s : float
        Time spent building the NLP on this call [s]; 0 when a cached one served.
    iterations : int
        IPOPT iterations.
    status : str
        IPOPT's return status.
    fine_per_interval : int
        Samples per interval of the fine grid (:attr:`t`).
    """

    T_s: float
    travel_mm: float
    process_speed_mm_s: float
    objective: str
    tau: np.ndarray
    pose_nodes: np.ndarray
    pose_inner: np.ndarray
    wheel_nodes: np.ndarray
    inputs: np.ndarray
    r_mm: float
    b_mm: float
    solve_time_s: float = 0.0
    build_time_s: float = 0.0
    iterations: int = 0
    status: str = ""
    fine_per_interval: int = 10
    info: dict[str, Any] = field(default_factory=dict)

    # --- the grid ---------------------------------------------------------------------
    @property
    def n_intervals(self) -> int:
        return self.inputs.shape[1]

    @property
    def h_s(self) -> float:
        """Interval length [s]."""
        return self.T_s / self.n_intervals if self.n_intervals else 0.0

    @property
    def t_nodes(self) -> np.ndarray:
        """Grid nodes [s]; the inputs switch there."""
        return np.linspace(0.0, self.T_s, self.n_intervals + 1)

    @property
    def wheel_angle_nodes(self) -> np.ndarray:
        """(theta1, theta2) [rad] at the nodes, from 0 at t = 0 (exact integrals)."""
        h = self.h_s
        steps = h * self.wheel_nodes[:2, :-1] + 0.5 * h * h * self.inputs[:2]
        return np.concatenate([np.zeros((2, 1)), np.cumsum(steps, axis=1)], axis=1)

    def _locate(self, t: float) -> tuple[int, float]:
        """Interval k and local time s [s] of t in [0, T] (right-continuous)."""
        n = self.n_intervals
        k = min(int(math.floor(t / self.h_s)), n - 1) if self.h_s > 0 else 0
        return max(k, 0), t - max(k, 0) * self.h_s

    # --- evaluation -------------------------------------------------------------------
    def state_at(self, t: float) -> np.ndarray:
        """The 9-state of :class:`sheetsteer.model.state.S` at time t [s].

        Before 0 the start is held; after T_s the final state is held at rest
        to rest, and on the fly the sheet moves on at process speed.
        """
        xs = np.zeros(N_STATE)
        if self.n_intervals == 0:
            xs[list(_POSE)] = self.pose_nodes[:, 0]
            xs[list(_WHEELS)] = self.wheel_nodes[:, 0]
            if t > 0:
                xs[S.X] += self.process_speed_mm_s * t
                xs[S.THETA1] = xs[S.THETA1_DOT] * t
                xs[S.THETA2] = xs[S.THETA2_DOT] * t
            return xs
        if t >= self.T_s:
            extra = t - self.T_s
            xs[list(_POSE)] = self.pose_nodes[:, -1]
            xs[S.X] += self.process_speed_mm_s * extra
            xs[list(_WHEELS)] = self.wheel_nodes[:, -1]
            ang = self.wheel_angle_nodes[:, -1]
            xs[S.THETA1] = ang[0] + self.wheel_nodes[0, -1] * extra
            xs[S.THETA2] = ang[1] + self.wheel_nodes[1, -1] * extra
            return xs
        t = max(t, 0.0)
        k, s = self._locate(t)
        u = self.inputs[:, k]
        xs[list(_WHEELS)] = self.wheel_nodes[:, k] + s * u
        ang = self.wheel_angle_nodes[:, k]
        xs[S.THETA1] = ang[0] + s * self.wheel_nodes[0, k] + 0.5 * s * s * u[0]
        xs[S.THETA2] = ang[1] + s * self.wheel_nodes[1, k] + 0.5 * s * s * u[1]
        pts = np.column_stack([self.pose_nodes[:, k], self.pose_inner[:, k, :],
                               self.pose_nodes[:, k + 1]])
        xs[list(_POSE)] = pts @ _lagrange_weights(self.tau, s / self.h_s)
        return xs

    def input_at(self, t: float) -> np.ndarray:
        """The held input [rad/s^2, rad/s^2, rad/s, rad/s] at t; 0 outside [0, T_s)."""
        if self.n_intervals == 0 or t < 0 or t >= self.T_s:
            return np.zeros(4)
        return self.inputs[:, self._locate(t)[0]].copy()

    def _derivatives(self, xs: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT], xs[S.PHI1],
                xs[S.PHI2], self.r_mm, self.b_mm)
        vel = np.array(gen.sheet_twist(*args))
        C1 = np.array(gen.drift_q1(*args))
        E1 = np.array(gen.decoupling_q1(*args)).reshape(4, 4)
        acc = (C1 + E1 @ u)[:3]
        return vel, acc

    def at(self, t: float) -> tuple[float, float, float, float, float, float, float, float, float]:
        """(x, x', x'', y, y', y'', phi, phi', phi'') at t [mm, s, rad].

        The tuple :meth:`sheetsteer.control.references.Reference.at` gives, so
        that a feedback-linearizing mode can track the plan.  Velocities are
        the model's twist (eqs. 17-19) at the planned state, accelerations its
        q1 output derivatives C1 + E1 u (eq. 35) under the held input.
        """
        xs = self.state_at(t)
        vel, acc = self._derivatives(xs, self.input_at(t))
        return (float(xs[S.X]), float(vel[0]), float(acc[0]),
                float(xs[S.Y]), float(vel[1]), float(acc[1]),
                float(xs[S.PHI]), float(vel[2]), float(acc[2]))

    # --- the fine grid ----------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """The fine grid [s]: ``fine_per_interval`` samples per interval, and T_s."""
        n = max(self.n_intervals, 1) * self.fine_per_interval
        return np.linspace(0.0, self.T_s, n + 1)

    def table(self) -> dict[str, np.ndarray]:
        """The plan on the fine grid, as columns named as in plan.csv."""
        ts = self.t
        rows = []
        for t in ts:
            xs = self.state_at(t)
            u = self.input_at(t) if t < self.T_s else (
                self.inputs[:, -1] if self.n_intervals else np.zeros(4))
            vel, acc = self._derivatives(xs, u)
            delta = gen.constraint_error(xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT],
                                         xs[S.THETA2_DOT], xs[S.PHI1], xs[S.PHI2],
                                         self.r_mm, self.b_mm)[0]
            rows.append([t, xs[S.X], xs[S.Y], math.degrees(xs[S.PHI]), xs[S.THETA1_DOT],
                         xs[S.THETA2_DOT], math.degrees(xs[S.PHI1]), math.degrees(xs[S.PHI2]),
                         delta, vel[0], vel[1], math.degrees(vel[2]), acc[0], acc[1],
                         math.degrees(acc[2]), xs[S.THETA1], xs[S.THETA2], u[0], u[1],
                         math.degrees(u[2]), math.degrees(u[3])])
        arr = np.array(rows)
        return {name: arr[:, i] for i, name in enumerate(PLAN_COLUMNS)}

    def to_csv(self) -> str:
        """plan.csv as text: the fine grid, one row per sample, columns :data:`PLAN_COLUMNS`."""
        cols = self.table()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(PLAN_COLUMNS)
        for k in range(len(cols["t_s"])):
            w.writerow([f"{cols[c][k]:.12g}" for c in PLAN_COLUMNS])
        return buf.getvalue()

    def summary(self) -> dict[str, Any]:
        """The plan's figures in the units of the summary files."""
        out = {"objective": self.objective, "T_s": self.T_s,
               "n_intervals": self.n_intervals, "solve_time_s": self.solve_time_s,
               "build_time_s": self.build_time_s, "iterations": self.iterations,
               "status": self.status,
               "max_abs_wheel_speed_rad_s": float(np.abs(self.wheel_nodes[:2]).max()),
               "max_abs_steering_deg": float(np.degrees(np.abs(self.wheel_nodes[2:]).max())),
               "max_abs_skew_deg": float(np.degrees(np.abs(
                   np.concatenate([self.pose_nodes[2], self.pose_inner[2].ravel()])).max()))}
        if self.process_speed_mm_s > 0:
            out["travel_mm"] = self.travel_mm
        out.update(self.info)
        return out
