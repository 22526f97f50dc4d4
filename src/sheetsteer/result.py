"""The result of one maneuver: raw arrays, derived signals, metrics, files."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import Any

import numpy as np

from sheetsteer.engines.kernel_io import RowMetrics, Status
from sheetsteer.estimation.raw import RAW_COLUMNS
from sheetsteer.hybrid import HybridSolution, TerminationCause, mode_name
from sheetsteer.model import _generated as gen
from sheetsteer.model.state import S
from sheetsteer.nips import spec as spec_rule
from sheetsteer.planning.cache import plan_of
from sheetsteer.problem import spec_of
from sheetsteer.scenario import Scenario
from sheetsteer.sensing.edge_sensors import SENSOR_NAMES

#: trajectory.csv columns (the contract's first ten, then extras)
TRAJECTORY_COLUMNS = (
    "t_s", "mode", "x_mm", "y_mm", "phi_deg", "theta1_dot_rad_s", "theta2_dot_rad_s",
    "phi1_deg", "phi2_deg", "delta_mm_s", "j", "x_dot_mm_s", "y_dot_mm_s", "phi_dot_deg_s",
    "residual_norm_mm_s",
)
#: trajectory.csv's plant-state columns: name -> (index into the state, factor from the
#: library's units to the file's: mm stays mm, rad becomes deg).  The wheel angles
#: theta1, theta2 are not written (no flow, guard or law reads them).
STATE_COLUMNS: dict[str, tuple[S, float]] = {
    "x_mm": (S.X, 1.0), "y_mm": (S.Y, 1.0), "phi_deg": (S.PHI, math.degrees(1.0)),
    "theta1_dot_rad_s": (S.THETA1_DOT, 1.0), "theta2_dot_rad_s": (S.THETA2_DOT, 1.0),
    "phi1_deg": (S.PHI1, math.degrees(1.0)), "phi2_deg": (S.PHI2, math.degrees(1.0)),
}

#: samples.csv columns: one row per control period of a sampled run, the sample time,
#: the mode the controller chose, what it measured (after noise, quantization, delay and
#: faults) and the command it issued
SAMPLE_COLUMNS = (
    "t_s", "mode", "meas_x_mm", "meas_y_mm", "meas_phi_deg", "meas_theta1_dot_rad_s",
    "meas_theta2_dot_rad_s", "meas_phi1_deg", "meas_phi2_deg", "cmd_theta1_ddot_rad_s2",
    "cmd_theta2_ddot_rad_s2", "cmd_phi1_dot_deg_s", "cmd_phi2_dot_deg_s",
)
#: factor from the internal unit (mm, rad, s) to each samples.csv column after ``mode``
SAMPLE_SCALES = (1.0, 1.0, math.degrees(1.0), 1.0, 1.0, math.degrees(1.0), math.degrees(1.0),
                 1.0, 1.0, math.degrees(1.0), math.degrees(1.0))
#: samples.csv's further columns under ``sensing = "edges"`` (absent under ``ideal``, where
#: nothing is estimated): the observer's pose estimate at the sample (what the controller
#: read: equal to the meas_ pose columns), its 1-sigma, the correlation coefficients of the
#: pose covariance (so that cov_ij = rho_ij sigma_i sigma_j, in the columns' units), and for
#: each edge sensor whether it gave a reading on that sample (1) or none (0)
ESTIMATE_COLUMNS = (
    "est_x_mm", "est_y_mm", "est_phi_deg", "sigma_x_mm", "sigma_y_mm", "sigma_phi_deg",
    "rho_xy", "rho_xphi", "rho_yphi", *(f"read_{name}" for name in SENSOR_NAMES),
    *(f"isolated_{name}" for name in SENSOR_NAMES),
)


def estimate_columns(estimates: dict, n: int) -> np.ndarray:
    """The :data:`ESTIMATE_COLUMNS` of the first ``n`` samples (n, 15), in the file's units.

    ``estimates`` is a sampled run's ``SheetResult.estimates`` (the observer's records: t,
    estimate, the pose covariance in mm and rad, which sensors read, which the fault monitor
    held isolated).
    """
    pose = np.asarray(estimates["estimate"])[:n, :3]
    cov = np.asarray(estimates["cov"])[:n]
    if len(pose) < n:
        raise ValueError(f"the observer recorded {len(pose)} samples, the loop {n}")
    sig = np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = [cov[:, i, j] / (sig[:, i] * sig[:, j]) for i, j in ((0, 1), (0, 2), (1, 2))]
    deg = math.degrees(1.0)
    return np.column_stack([pose[:, 0], pose[:, 1], pose[:, 2] * deg, sig[:, 0], sig[:, 1],
                            sig[:, 2] * deg, *rho,
                            np.asarray(estimates["seen"])[:n].astype(float),
                            np.asarray(estimates["isolated"])[:n].astype(float)])


@dataclass(frozen=True)
class RunMetrics:
    """The figures of one run that a sweep keeps: the one record a sweep row comes from.

    Built by :meth:`of` from a run's row figures: a compiled loop's own (a run without a
    trajectory) or a full result's (:meth:`SheetResult.metrics`); or for a run that could
    not start (:meth:`failed`).  ``status`` is ``"ok"`` for a run
    that reached its end time, else the termination cause (or ``"invalid"``).
    """

    engine: str
    status: str
    message: str
    converged: bool
    t_converged_s: float = math.nan
    final_x_mm: float = math.nan
    final_y_mm: float = math.nan
    final_phi_deg: float = math.nan
    final_theta1_dot_rad_s: float = math.nan
    final_theta2_dot_rad_s: float = math.nan
    final_phi1_deg: float = math.nan
    final_phi2_deg: float = math.nan
    max_abs_steering_deg: float = math.nan
    max_abs_delta_mm_s: float = math.nan
    switch_count: int = 0
    time_q1_s: float = math.nan
    time_q2_s: float = math.nan
    time_q3_s: float = math.nan
    time_q4_s: float = math.nan
    time_q5_s: float = math.nan  # the hold (sampled loops only; 0 where the run had none)
    # the realistic loop's own figures: time each actuator's applied limits held it back,
    # slip distance of the worse nip, samples that held the last command.  0 where the
    # run has none: continuous runs apply no limits, the rigid plant does not slip.
    saturated_steer1_s: float = 0.0
    saturated_steer2_s: float = 0.0
    saturated_wheel1_s: float = 0.0
    saturated_wheel2_s: float = 0.0
    max_slip_mm: float = 0.0
    singular_samples: int = 0
    # distance to optimal (issue 9): the time-optimal plan's T* under the full limits (rest
    # to rest) or its travel (on the fly), and the achieved figure over it; None (a null
    # in the table, so that tables still compare equal) where the sweep did not plan (see
    # :meth:`with_optimality`) or the run did not converge
    t_optimal_s: float | None = None
    travel_optimal_mm: float | None = None
    optimality: float | None = None
    # sensing "edges" (issue 11): the observer's estimation errors over the run and the time
    # with no sheet reading, as in the summary (:data:`ESTIMATION_KEYS`); None (a null) under
    # "ideal", where nothing is estimated
    estimation_rms_x_mm: float | None = None
    estimation_rms_y_mm: float | None = None
    estimation_max_y_mm: float | None = None
    estimation_rms_phi_deg: float | None = None
    estimation_max_phi_deg: float | None = None
    blind_s: float | None = None
    # sensing "edges": the fault monitor's isolations of an edge sensor (over the three
    # sensors) and the samples it read as a nip slip (issue 19: a slip is not a sensor
    # fault); None (a null) under "ideal"
    edge_isolations: int | None = None
    nip_slip_samples: int | None = None
    # reference "onboard": the on-board planner's OnboardStatus code (0: planned, else the
    # reason it fell back to the paper's reference); None (a null) on the other references
    onboard_status: int | None = None

    @classmethod
    def failed(cls, engine: str, status: str, message: str) -> RunMetrics:
        """A run that produced no trajectory (bad parameters, an engine error)."""
        return cls(engine=engine, status=status, message=message, converged=False)

    @classmethod
    def of(cls, engine: str, rows: RowMetrics, x_end: np.ndarray, message: str,
           extras: dict) -> RunMetrics:
        """The record of one run: every engine's, from its row figures.

        Parameters
        ----------
        engine : str
            The engine's name.
        rows : RowMetrics
            The run's row figures (a compiled loop's own, or :meth:`SheetResult.row_metrics`).
        x_end : ndarray
            The final state.
        message : str
            Why the run ended (kept only for a run that did not reach its end).
        extras : dict
            The loop's summary figures; a sampled-data loop's (``"loop": "sampled"``) give
            the saturation, slip and held-command columns, under ``sensing = "edges"`` the
            estimation columns.
        """
        ok = rows.status is Status.END_OF_TIME
        converged = ok and rows.t_converged >= 0.0
        sampled = cls._sampled_figures(extras) if extras.get("loop") == "sampled" else {}
        return cls(
            engine=engine, status="ok" if ok else rows.status.cause.value,
            message="" if ok else message, converged=bool(converged),
            t_converged_s=float(rows.t_converged) if converged else math.nan,
            final_x_mm=float(x_end[S.X]), final_y_mm=float(x_end[S.Y]),
            final_phi_deg=math.degrees(x_end[S.PHI]),
            final_theta1_dot_rad_s=float(x_end[S.THETA1_DOT]),
            final_theta2_dot_rad_s=float(x_end[S.THETA2_DOT]),
            final_phi1_deg=math.degrees(x_end[S.PHI1]), final_phi2_deg=math.degrees(x_end[S.PHI2]),
            max_abs_steering_deg=math.degrees(rows.max_abs_steer_rad),
            max_abs_delta_mm_s=float(rows.max_abs_delta), switch_count=int(rows.n_jumps),
            time_q1_s=float(rows.time_q1), time_q2_s=float(rows.time_q2),
            time_q3_s=float(rows.time_q3), time_q4_s=float(rows.time_q4),
            time_q5_s=float(rows.time_q5), **sampled)

    @staticmethod
    def _sampled_figures(extras: dict) -> dict[str, Any]:
        sat = extras["saturated_s"]
        out = {f"saturated_{k}_s": float(sat[k]) for k in ("steer1", "steer2", "wheel1",
                                                            "wheel2")}
        out["max_slip_mm"] = float(extras.get("max_slip_mm", 0.0))
        out["singular_samples"] = int(extras["singular_samples"])
        if extras.get("sensing") == "edges":
            out.update({k: float(extras[k]) for k in ESTIMATION_KEYS})
            out["edge_isolations"] = int(sum(extras["edge_isolations"].values()))
            out["nip_slip_samples"] = int(extras["nip_slip_samples"])
        return out

    def with_optimality(self, optimum, process_speed_mm_s: float) -> RunMetrics:
        """This record with the distance to ``optimum`` (a Plan under the full limits).

        Rest to rest: ``t_optimal_s`` = T* and ``optimality`` = t_converged / T*,
        as in the summary.  On the fly: ``travel_optimal_mm`` only; the
        summary's ratio uses the correction distance (lateral and skew within
        spec), which a run without a trajectory does not record, so
        ``optimality`` stays None there.
        """
        if optimum is None:
            return self
        if process_speed_mm_s > 0:
            return replace(self, travel_optimal_mm=float(optimum.travel_mm))
        best = float(optimum.T_s)
        got = None if not self.converged else self.t_converged_s
        return replace(self, t_optimal_s=best, optimality=optimality_ratio(got, best))

    def row(self) -> dict[str, Any]:
        """The sweep row: METRIC_COLUMNS -> value."""
        return {k: getattr(self, k) for k in METRIC_COLUMNS}


def optimality_ratio(achieved: float | None, best: float | None) -> float | None:
    """achieved / best: the distance to optimal (None if either is unknown or best <= 0)."""
    if achieved is None or best is None or not best > 0:
        return None
    return float(achieved / best)


#: the columns of a sweep's metrics table, in order: the fields of RunMetrics
METRIC_COLUMNS = tuple(f.name for f in fields(RunMetrics))
#: the summary's estimation figures a sweep row keeps (sensing "edges")
ESTIMATION_KEYS = ("estimation_rms_x_mm", "estimation_rms_y_mm", "estimation_max_y_mm",
                   "estimation_rms_phi_deg", "estimation_max_phi_deg", "blind_s")


@dataclass(frozen=True)
class SteeringJump:
    """A reset that moved the steering (q1 -> q4, q1 -> q3)."""

    t_s: float
    edge: str
    dphi1_deg: float
    dphi2_deg: float

    @property
    def max_abs_deg(self) -> float:
        """Largest |steering change| of the two nips [deg]."""
        return max(abs(self.dphi1_deg), abs(self.dphi2_deg))


@dataclass
class SheetResult:
    """One simulated maneuver.

    Attributes
    ----------
    t, j, mode, x
        Hybrid time domain and plant state (see :class:`sheetsteer.model.state.S`);
        ``mode`` holds the names "q1".."q5".
    scenario : Scenario
        Every parameter used.
    hybrid : HybridSolution
        The raw solution, with its jumps.
    termination, message
        Why the run stopped.
    wall_time_s : float
        Wall-clock time of the simulation.
    """

    scenario: Scenario
    hybrid: HybridSolution
    wall_time_s: float = 0.0
    engine: str = "reference"
    extras: dict = field(default_factory=dict)  # engine-specific metrics (e.g. saturated_s)
    plan: Any = None  # the tracked plan (reference "optimal"), else None
    optimum: Any = None  # the plan under the full limits (the yardstick of optimality)
    plan_wall_time_s: float = 0.0  # planning and tabulating before the run [s]
    #: a sampled run's control periods (sheetsteer.engines.python_loop: t, mode index, the
    #: seven measured values, the four commands; internal units), else None
    samples: np.ndarray | None = None
    estimates: dict | None = None  # sensing "edges": the observer's records (t, estimate, sigma)

    # --- raw arrays ------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        return self.hybrid.t

    @property
    def j(self) -> np.ndarray:
        return self.hybrid.j

    @cached_property
    def mode(self) -> np.ndarray:
        return np.array([mode_name(m) for m in self.hybrid.mode])

    @property
    def x(self) -> np.ndarray:
        return self.hybrid.x

    @property
    def termination(self) -> TerminationCause:
        return self.hybrid.termination

    @property
    def message(self) -> str:
        return self.hybrid.message

    @property
    def success(self) -> bool:
        """True when the run reached t_end without a numerical or switching failure."""
        return self.hybrid.success

    # --- derived signals ----------------------------------------------------------
    @cached_property
    def derived(self) -> dict[str, np.ndarray]:
        """Sheet velocities, delta and the constraint residual A(p) p_dot, per sample."""
        m = self.scenario.mechanism
        n = len(self.t)
        tw = np.empty((n, 3))
        delta = np.empty(n)
        resid = np.empty((n, 4))
        for k in range(n):
            xs = self.x[k]
            args = (xs[S.X], xs[S.Y], xs[S.PHI], xs[S.THETA1_DOT], xs[S.THETA2_DOT],
                    xs[S.PHI1], xs[S.PHI2], m.r_mm, m.b_mm)
            tw[k] = gen.sheet_twist(*args)
            delta[k] = gen.constraint_error(*args)[0]
            A = np.array(gen.pfaffian_matrix(*args)).reshape(4, 7)
            p_dot = np.array([*tw[k], xs[S.THETA1_DOT], xs[S.THETA2_DOT], 0.0, 0.0])
            resid[k] = A @ p_dot  # the steering-rate columns of A are zero
        return {"x_dot": tw[:, 0], "y_dot": tw[:, 1], "phi_dot": tw[:, 2], "delta": delta,
                "residual": resid}

    def signal(self, name: str) -> np.ndarray:
        """A state column (by label) or a derived signal (x_dot, y_dot, phi_dot, delta)."""
        if name in self.derived:
            return self.derived[name]
        return self.hybrid.state(name)

    def mode_intervals(self) -> list[tuple[str, float, float]]:
        """(mode, t_start, t_end) in order, consecutive equal modes merged."""
        out: list[tuple[str, float, float]] = []
        for key, a, b in self.hybrid.mode_intervals():
            name = mode_name(key)
            if out and out[-1][0] == name:
                out[-1] = (name, out[-1][1], b)
            else:
                out.append((name, a, b))
        return out

    @cached_property
    def steering_jumps(self) -> list[SteeringJump]:
        """Every reset that changed a steering angle."""
        out = []
        for jp in self.hybrid.jumps:
            d1 = math.degrees(jp.x_plus[S.PHI1] - jp.x_minus[S.PHI1])
            d2 = math.degrees(jp.x_plus[S.PHI2] - jp.x_minus[S.PHI2])
            if d1 != 0.0 or d2 != 0.0:
                out.append(SteeringJump(jp.t, jp.edge, d1, d2))
        return out

    # --- metrics ---------------------------------------------------------------------
    @property
    def on_the_fly(self) -> bool:
        """True for on-the-fly registration (the sheet keeps its process speed)."""
        return self.scenario.reference.process_speed_mm_s > 0

    @cached_property
    def spec_vector(self) -> np.ndarray:
        """The packed spec of :mod:`sheetsteer.nips.spec` for this scenario."""
        return spec_of(self.scenario)

    def schedule_error(self) -> np.ndarray:
        """On the fly: x - (x_T + v t) per sample [mm]."""
        sv = self.spec_vector
        return np.array([spec_rule.schedule_error(t, x, sv) for t, x in zip(self.t, self.x,
                                                                              strict=True)])

    def registered(self) -> np.ndarray:
        """Per sample: lateral and skew errors within the spec's position and skew limits."""
        sv = self.spec_vector
        return np.array([spec_rule.registered(x, sv) for x in self.x], dtype=bool)

    def correction_distance_mm(self) -> float | None:
        """On the fly: travel until lateral and skew are within spec and stay there."""
        ok = self.registered()
        if not ok[-1]:
            return None
        bad = np.flatnonzero(~ok)
        t = self.t[0] if len(bad) == 0 else self.t[bad[-1] + 1]
        return float(self.scenario.reference.process_speed_mm_s * t)

    def within_spec(self) -> np.ndarray:
        """Per sample: every final limit of ``scenario.spec`` holds.

        The rule is :func:`sheetsteer.nips.spec.within_spec`, the one the
        compiled engine applies: on the fly the limits are on y, phi, the
        steering and the timing error x - (x_T + v t), not on the wheel speeds.
        """
        sv = self.spec_vector
        return np.array([spec_rule.within_spec(t, x, sv)
                         for t, x in zip(self.t, self.x, strict=True)], dtype=bool)

    def t_converged(self) -> float | None:
        """First sampled time after which every final limit holds to the end, or None."""
        ok = self.within_spec()
        if not self.success or len(ok) == 0 or not ok[-1]:
            return None
        bad = np.flatnonzero(~ok)
        return float(self.t[0] if len(bad) == 0 else self.t[bad[-1] + 1])

    def limit_excess_s(self) -> dict[str, float]:
        """Continuous runs: time each actuator's ideal command exceeded its limits [s].

        The continuous engines apply no actuator limits (the paper's ideal
        actuators); this reports, per actuator, the sampled time during which
        the steering angle or rate, or the wheel speed or acceleration, lay
        beyond ``scenario.actuators``.  The sampled-data loop applies the
        limits and reports the time saturated instead.
        """
        a = self.scenario.actuators
        t, x = self.t, self.x
        dt = np.diff(t)
        keep = dt > 1e-12
        out = {}
        for name, ix, lim_v, lim_r in (
                ("steer1", S.PHI1, math.radians(a.steer_limit_deg),
                 math.radians(a.steer_rate_limit_deg_s)),
                ("steer2", S.PHI2, math.radians(a.steer_limit_deg),
                 math.radians(a.steer_rate_limit_deg_s)),
                ("wheel1", S.THETA1_DOT, a.wheel_speed_limit_rad_s, a.wheel_accel_limit_rad_s2),
                ("wheel2", S.THETA2_DOT, a.wheel_speed_limit_rad_s, a.wheel_accel_limit_rad_s2)):
            v = x[:, ix]
            rate = np.zeros_like(dt)
            rate[keep] = np.diff(v)[keep] / dt[keep]
            over = (np.abs(v[1:]) > lim_v) | (np.abs(rate) > lim_r)
            out[name] = float(dt[over & keep].sum())
        return out

    def optimum_plan(self):
        """The time-optimal (on the fly, minimum-travel) plan under the full limits, or None.

        A run on the paper's reference plans it here, once (and cached), for the
        summary's ``t_optimal_s`` / ``travel_optimal_mm``; None when the planner
        finds no maneuver (``optimum_message`` says why).

        Raises
        ------
        sheetsteer.deps.MissingDependency
            When CasADi does not import (never taken as "no optimum").
        """
        if self.optimum is None and "optimum_message" not in self.extras:
            try:
                self.optimum = plan_of(self.scenario)
            except (ValueError, RuntimeError) as exc:
                self.extras["optimum_message"] = f"no optimum: {exc}"
        return self.optimum

    def optimality(self) -> dict[str, Any]:
        """Distance to optimal: the achieved figure over the optimum's (issue 9, item 3).

        Rest to rest: ``t_optimal_s`` (the optimum's duration T*) and
        ``optimality`` = t_converged / T*.  On the fly: ``travel_optimal_mm``
        (the optimum's travel v T*) and ``optimality`` = correction distance /
        that travel.  ``optimality`` is None when the run did not converge
        (register) or no optimum is known.
        """
        opt = self.optimum_plan()
        out: dict[str, Any] = {"reference": self.scenario.reference.reference}
        if self.on_the_fly:
            best = None if opt is None else float(opt.travel_mm)
            got = self.correction_distance_mm()
            out["travel_optimal_mm"] = best
        else:
            best = None if opt is None else float(opt.T_s)
            got = self.t_converged()
            out["t_optimal_s"] = best
        out["optimality"] = optimality_ratio(got, best)
        if self.plan is not None:
            out["plan"] = {"T_s": self.plan.T_s, "travel_mm": self.plan.travel_mm,
                           "limit_fraction": self.scenario.reference.plan_limit_fraction,
                           "solve_time_s": self.plan.solve_time_s,
                           "wall_time_s": self.plan_wall_time_s}
        if opt is not None:
            out["optimum_solve_time_s"] = opt.solve_time_s
        return out

    def summary(self) -> dict[str, Any]:
        """The metrics written to summary.json (see README, "Outputs")."""
        x_end = self.x[-1]
        tc = self.t_converged()
        modes = [{"mode": m, "t_start": a, "t_end": b} for m, a, b in self.mode_intervals()]
        jumps_q1q4 = [sj.max_abs_deg for sj in self.steering_jumps if sj.edge.startswith("q1->q4")]
        time_in = {f"q{k}": 0.0 for k in range(1, 6)}
        for m, a, b in self.mode_intervals():
            time_in[m] += b - a
        return {
            "converged": tc is not None,
            "t_converged_s": tc,
            "final": {
                "x_mm": float(x_end[S.X]),
                "y_mm": float(x_end[S.Y]),
                "phi_deg": math.degrees(x_end[S.PHI]),
                "theta1_dot_rad_s": float(x_end[S.THETA1_DOT]),
                "theta2_dot_rad_s": float(x_end[S.THETA2_DOT]),
                "phi1_deg": math.degrees(x_end[S.PHI1]),
                "phi2_deg": math.degrees(x_end[S.PHI2]),
            },
            "modes": modes,
            "switch_count": len(self.hybrid.jumps),
            "time_in_mode_s": time_in,
            "max_abs_steering_deg": float(np.degrees(np.abs(self.x[:, [S.PHI1, S.PHI2]]).max())),
            "max_abs_delta_mm_s": float(np.abs(self.derived["delta"]).max()),
            "max_abs_residual_mm_s": float(np.abs(self.derived["residual"]).max()),
            "steering_jump_q1_q4_deg": max(jumps_q1q4) if jumps_q1q4 else None,
            "steering_jumps": [
                {"t_s": sj.t_s, "edge": sj.edge, "dphi1_deg": sj.dphi1_deg,
                 "dphi2_deg": sj.dphi2_deg} for sj in self.steering_jumps],
            "termination": self.termination.value,
            "message": self.message,
            "wall_time_s": self.wall_time_s,
            "engine": self.engine,
            "saturated_s": self.limit_excess_s(),  # replaced by the applied one when sampled
            **self.optimality(),
            **self.extras,
            **({"correction_distance_mm": self.correction_distance_mm(),
                "timing_error_mm": float(self.schedule_error()[-1]),
                "process_speed_mm_s": self.scenario.reference.process_speed_mm_s}
               if self.on_the_fly else {}),
            "params": self.scenario.flat(),
        }

    def row_metrics(self) -> RowMetrics:
        """The row figures of this run, from its trajectory (as a compiled loop keeps them)."""
        time_in = {f"q{k}": 0.0 for k in range(1, 6)}
        for m, a, b in self.mode_intervals():
            time_in[m] += b - a
        tc = self.t_converged()
        return RowMetrics(
            -1.0 if tc is None else tc, float(np.abs(self.x[:, [S.PHI1, S.PHI2]]).max()),
            float(np.abs(self.derived["delta"]).max()), time_in["q1"], time_in["q2"],
            time_in["q3"], time_in["q4"], time_in["q5"], len(self.t), len(self.hybrid.jumps),
            Status[self.termination.name])

    def metrics(self) -> RunMetrics:
        """The figures a sweep row keeps (the same record the compiled engine's runs give)."""
        return RunMetrics.of(self.engine, self.row_metrics(), self.x[-1], self.message,
                             self.extras)

    # --- tables -----------------------------------------------------------------------
    def table(self) -> dict[str, np.ndarray]:
        """The trajectory as columns named as in trajectory.csv."""
        x, d = self.x, self.derived
        return {
            "t_s": self.t, "mode": self.mode,
            **{name: x[:, k] * f for name, (k, f) in STATE_COLUMNS.items()},
            "delta_mm_s": d["delta"], "j": self.j,
            "x_dot_mm_s": d["x_dot"], "y_dot_mm_s": d["y_dot"],
            "phi_dot_deg_s": np.degrees(d["phi_dot"]),
            "residual_norm_mm_s": np.linalg.norm(d["residual"], axis=1),
        }

    def to_csv(self) -> str:
        """trajectory.csv as text."""
        cols = self.table()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(TRAJECTORY_COLUMNS)
        for k in range(len(self.t)):
            row = []
            for c in TRAJECTORY_COLUMNS:
                v = cols[c][k]
                row.append(v if isinstance(v, str) else (int(v) if c == "j" else f"{v:.12g}"))
            w.writerow(row)
        return buf.getvalue()

    def samples_csv(self) -> str:
        """samples.csv as text (a sampled run; :data:`SAMPLE_COLUMNS`, then under
        ``sensing = "edges"`` the :data:`ESTIMATE_COLUMNS` and the sensors' raw readings,
        :data:`~sheetsteer.estimation.raw.RAW_COLUMNS`, in mm, rad and s).

        Every number is written with 17 significant digits, so that a replay
        reads back exactly what the controller saw.  The ``read_*`` and ``isolated_*`` flags
        are 0 or 1.
        """
        if self.samples is None:
            raise ValueError("samples.csv needs a sampled run (control_rate_hz > 0)")
        from sheetsteer.nips.compiled import MODES

        head = list(SAMPLE_COLUMNS)
        est = None
        if self.estimates is not None:
            est = estimate_columns(self.estimates, len(self.samples))
            t_est = np.asarray(self.estimates["t"])[:len(self.samples)]
            if not np.array_equal(t_est, self.samples[:, 0]):
                raise ValueError("the observer's sample times differ from the loop's")
            head += ESTIMATE_COLUMNS
        raw = None if self.estimates is None else self.estimates.get("raw")
        if raw is not None:  # the sensors' raw readings (a replay feeds them to the C observer)
            head += RAW_COLUMNS
        n_flags = 2 * len(SENSOR_NAMES)  # read_* and isolated_*
        buf = io.StringIO()
        buf.write(",".join(head) + "\n")
        scales = np.array(SAMPLE_SCALES)
        for k, row in enumerate(self.samples):
            vals = row[2:] * scales
            line = (f"{float(row[0])!r},{MODES[int(row[1])].value},"
                    + ",".join(repr(float(v)) for v in vals))
            if est is not None:
                line += ("," + ",".join(repr(float(v)) for v in est[k, :-n_flags]) + ","
                         + ",".join(str(int(v)) for v in est[k, -n_flags:]))
            if raw is not None:
                line += "," + ",".join(repr(float(v)) for v in raw[k])
            buf.write(line + "\n")
        return buf.getvalue()

    def __repr__(self) -> str:
        tc = self.t_converged()
        return (f"SheetResult({len(self.t)} samples, {len(self.hybrid.jumps)} switches, "
                f"converged={'no' if tc is None else f'at {tc:.3f} s'}, "
                f"termination={self.termination.value!r})")
