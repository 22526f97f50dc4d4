"""The accepted range of every numeric scenario parameter, and the rules between them.

The only place a bound is typed.  Two readers: every parameter group of
:class:`sheetsteer.scenario.Scenario` (and the scenario itself) validates its fields
with :func:`check_fields`, which checks each against its entry of :data:`RANGES`
(:func:`check_value`) and the group's own :data:`RELATIONS`; and the C exports
(:mod:`sheetsteer.export`) print the same bounds and translate the same relation
kernels into the checks of ``sheetsteer_init`` and of the FMUs, so that a value the
Python refuses is refused in C with the same name.  The scenario's rules across groups
call the relation kernels with messages of their own (the remedy).
``tests/test_export_fmu_bad_calls.py`` probes each bound of the table through
:func:`sheetsteer.paper_scenario`.

A relation is a ``@jitable`` kernel of plain floats returning a margin: the
relation holds when the margin is > 0 (``strict``) or >= 0.  Its arguments are
flat parameter names (those of :meth:`Scenario.flat`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from sheetsteer.jit import jitable

INF = math.inf
#: slowest control rate accepted [Hz]: below it a sample period exceeds a tenth of the
#: fastest closed-loop time constant the default gains ask for (q1's 10 rad/s pair is fine,
#: but the 50/s constraint loop and the wheel servo are not)
MIN_RATE_HZ = 200.0
#: most trajectory rows one run may record (see :data:`sheetsteer.scenario.MAX_OUTPUT_ROWS`)
MAX_OUTPUT_ROWS = 1_000_000
#: least distance [mm] between a nip and the sheet's edge
NIP_MARGIN_MM = 10.0


@dataclass(frozen=True)
class Range:
    """``lo < v < hi`` (``lo <= v`` when ``lo_closed``; ``v <= hi`` when ``hi_closed``).

    ``integer``: v must be a whole number.  ``off``: a value outside the range
    that is accepted as "off" (``control_rate_hz = 0``: continuous control).
    ``why``: the reason of a bound, which the Python message gives.
    """

    lo: float
    hi: float
    lo_closed: bool = False
    hi_closed: bool = False
    integer: bool = False
    off: float | None = None
    why: str = ""

    def holds(self, v: float) -> bool:
        """v is in the range (or is the off value); False for NaN."""
        if self.off is not None and v == self.off:
            return True
        if self.integer and not float(v).is_integer():
            return False
        above = v >= self.lo if self.lo_closed else v > self.lo
        below = v <= self.hi if self.hi_closed else v < self.hi
        return bool(above and below)

    def text(self) -> str:
        """The range as the messages write it: ``> 0``, ``in [0, 64]``, ``in (-45, 45)``."""
        if self.hi == INF and self.lo == -INF:
            return "finite"
        kind = "an integer " if self.integer else ""
        lo, hi = self._num(self.lo), self._num(self.hi)
        if self.hi == INF:
            return f"{kind}{'>=' if self.lo_closed else '>'} {lo}"
        return (f"{kind}in {'[' if self.lo_closed else '('}{lo}, {hi}"
                f"{']' if self.hi_closed else ')'}")

    def says(self) -> str:
        """What the Python message asks for: the range, the off value, the reason."""
        notes = [f"or {self.off:g}"] if self.off is not None else []
        notes += [self.why] if self.why else []
        return self.text() + (f" ({': '.join(notes)})" if notes else "")

    def _num(self, v: float) -> str:
        """A bound as written: a count's in full (4294967296, not 4.29497e+09)."""
        return str(int(v)) if self.integer and math.isfinite(v) else f"{v:g}"


POSITIVE = Range(0.0, INF)
NONNEGATIVE = Range(0.0, INF, lo_closed=True)
FINITE = Range(-INF, INF)
PROBABILITY = Range(0.0, 1.0, why="a probability")

_GAINS = ("k_x", "q_x", "k_y", "q_y", "k_phi", "q_phi", "q_delta", "kanayama_kx", "wheel_servo",
          "steer_servo", "approach_servo", "turn_servo", "approach_min_horizon_mm",
          "approach_turn_rate", "plan_gain_scale", "plan_steer_servo", "hold_servo",
          "hold_accel_rad_s2", "fly_gain_scale")

#: flat parameter name -> its range
RANGES: dict[str, Range] = {
    # the scenario
    "x0_mm": FINITE, "y0_mm": FINITE, "x_target_mm": FINITE, "y_target_mm": FINITE,
    "phi0_deg": Range(-45.0, 45.0), "phi_target_deg": Range(-45.0, 45.0),
    "t_end_s": POSITIVE, "sheet_length_mm": POSITIVE, "sheet_width_mm": POSITIVE,
    # the spec
    **dict.fromkeys(("final_pos_tol_mm", "final_phi_tol_deg", "final_speed_tol_rad_s",
                     "final_steer_tol_deg"), POSITIVE),
    # mechanism
    "r_mm": POSITIVE, "b_mm": POSITIVE,
    # gains
    **dict.fromkeys(_GAINS, POSITIVE),
    "hold_pose_gain": NONNEGATIVE,
    # switching
    "wheel_speed_low_rad_s": POSITIVE, "wheel_speed_high_rad_s": POSITIVE,
    "min_dwell_s": NONNEGATIVE, "aligned_y_mm": POSITIVE, "aligned_phi_deg": POSITIVE,
    "aligned_steer_deg": POSITIVE, "q2_min_conditioning": POSITIVE,
    "handover_speed_tol_mm_s": POSITIVE,
    "hold_enter_fraction": Range(0.0, 1.0, hi_closed=True),
    "hold_exit_fraction": Range(0.0, 1.0, hi_closed=True,
                                why="the hold ends before the spec is left"),
    # solver
    "rtol": POSITIVE, "atol": POSITIVE, "max_step_s": POSITIVE, "sample_dt_s": POSITIVE,
    "max_jumps": Range(1, MAX_OUTPUT_ROWS // 2, True, True, integer=True,
                       why="each switch records two trajectory rows"),
    # reference (the shape of the paper's reference, ReferenceParams)
    "process_speed_mm_s": NONNEGATIVE, "amplitude_mm": POSITIVE, "period_s": POSITIVE,
    "max_start_phase_deg": Range(0.0, 90.0), "max_ref_steer_deg": Range(0.0, 60.0),
    "max_skew_speed_ratio": Range(0.0, 1.0), "min_travel_mm": POSITIVE,
    "max_timing_speed_ratio": Range(0.0, 1.0),
    "plan_skew_limit_deg": POSITIVE, "plan_limit_fraction": Range(0.0, 1.0, hi_closed=True),
    # sampled
    "control_rate_hz": Range(MIN_RATE_HZ, INF, lo_closed=True, off=0.0,
                             why="continuous control; a slower rate cannot resolve the "
                                 "closed-loop dynamics"),
    "plant_substeps": Range(1, 1000, True, True, integer=True,
                            why="RK4 steps per control period: the default 1 resolves the "
                                "plant at 2 kHz already, 1000 cost a thousand times as much"),
    # actuators
    "steer_limit_deg": Range(0.0, 90.0), "steer_rate_limit_deg_s": POSITIVE,
    "wheel_speed_limit_rad_s": POSITIVE, "wheel_accel_limit_rad_s2": POSITIVE,
    "wheel_lag_s": NONNEGATIVE, "steer_lag_s": NONNEGATIVE,
    # sensors
    **dict.fromkeys(("sigma_pos_um", "sigma_phi_udeg", "sigma_wheel_rad_s", "sigma_steer_mdeg",
                     "pos_resolution_um", "steer_resolution_mdeg", "freeze_at_s",
                     "freeze_for_s"), NONNEGATIVE),
    "speed_window_s": POSITIVE,
    "encoder_counts_per_rev": Range(1, 2**32, True, True, integer=True,
                                    why="counts per wheel revolution: a 32-bit encoder"),
    "delay_samples": Range(0, MAX_OUTPUT_ROWS, True, True, integer=True,
                           why="control periods of measurement delay: more than a run can "
                               "last"),
    "sensor_seed": Range(0, INF, lo_closed=True, integer=True),
    # the contact
    **dict.fromkeys(("creep_long_n_per_mm_s", "creep_lat_n_per_mm_s", "friction_limit_n"),
                    POSITIVE),
    **dict.fromkeys(("drag_n", "drag_rot_nmm_s", "slip_fault_at_s", "slip_fault_for_s"),
                    NONNEGATIVE),
    "slip_fault_wheel": Range(0, 2, True, True, integer=True,
                              why="0 none, 1 or 2 the nip that loses its grip"),
    # the edge sensors (sheetsteer.sensing.edge_sensors: N_EDGE = 3 of them)
    **dict.fromkeys(("side_sensor_x1_mm", "side_sensor_x2_mm", "side_sensor_y_mm",
                     "lead_sensor_offset_mm", "lead_sensor_y_mm", "edge_fault_bias_um"),
                    FINITE),
    **dict.fromkeys(("side_fov_mm", "lead_fov_mm", "edge_pixel_um", "edge_line_rate_hz",
                     "encoder_timer_mhz"), POSITIVE),
    **dict.fromkeys(("edge_noise_um", "edge_fault_at_s", "edge_fault_for_s",
                     "encoder_timeout_s", "sheet_sensor_blackout_at_s",
                     "sheet_sensor_blackout_for_s"), NONNEGATIVE),
    "edge_fault_sensor": Range(0, 3, True, True, integer=True,
                               why="0 none, 1 side1, 2 side2, 3 lead"),
    # the observer
    **dict.fromkeys(("obs_fault_alarm", "obs_fault_suspect"), PROBABILITY),
    **dict.fromkeys(("obs_accel_sigma_rad_s2", "obs_steer_rate_sigma_deg_s",
                     "obs_pose_sigma_mm_s", "obs_phi_sigma_deg_s", "obs_gate_sigma",
                     "obs_creep_sigma_mm_s2", "obs_drag_ratio", "obs_fault_creep_mm_s"),
                    NONNEGATIVE),
    **dict.fromkeys(("obs_p0_pos_mm", "obs_p0_phi_deg", "obs_p0_speed_rad_s",
                     "obs_p0_creep_mm_s", "obs_acquire_handover_mm",
                     "obs_acquire_handover_deg", "obs_acquire_bin_mm", "luen_pose_rad_s",
                     "luen_skew_length_mm", "luen_wheel_rad_s", "luen_steer_rad_s",
                     "luen_creep_rad_s", "obs_fault_window_s", "obs_fault_rejoin_s"),
                    POSITIVE),
    "obs_acquire_iterations": Range(1, 100, True, True, integer=True,
                                    why="Gauss-Newton iterations per sample: it converges "
                                        "in a few (default 4), more is only cost"),
    "obs_reacquire_samples": Range(1, MAX_OUTPUT_ROWS, True, True, integer=True,
                                   why="rejected readings in a row: more than a run can "
                                       "take"),
}


# --- the relations --------------------------------------------------------------------------
@jitable
def q5_poles_margin(hold_servo, hold_pose_gain):
    """>= 0: the hold's servo has real poles (hold_servo >= 4 hold_pose_gain)."""
    return hold_servo - 4.0 * hold_pose_gain


@jitable
def hold_hysteresis_margin(hold_exit_fraction, hold_enter_fraction):
    """> 0: the hold is left further out than it is entered."""
    return hold_exit_fraction - hold_enter_fraction


@jitable
def hysteresis_margin(wheel_speed_high_rad_s, wheel_speed_low_rad_s):
    """> 0: q1 is re-entered above the speed at which it is left."""
    return wheel_speed_high_rad_s - wheel_speed_low_rad_s


@jitable
def q4_poles_margin(approach_servo, kanayama_kx):
    """>= 0: the q4 approach servo has real poles (approach_servo >= 4 kanayama_kx)."""
    return approach_servo - 4.0 * kanayama_kx


@jitable
def servo_rate_margin(wheel_servo, control_rate_hz):
    """> 0: the sampled wheel servo is stable (wheel_servo / rate < 2)."""
    return 2.0 - wheel_servo / control_rate_hz


@jitable
def output_rows_margin(control_rate_hz, t_end_s):
    """>= 0: one run's control periods fit in the row budget (MAX_OUTPUT_ROWS)."""
    return MAX_OUTPUT_ROWS - t_end_s * control_rate_hz


@jitable
def nip_margin_mm(x_mm, y_mm, phi_deg, nip_y_mm, sheet_length_mm, sheet_width_mm):
    """>= 0: the nip at world (0, nip_y_mm) lies under the sheet at pose (x, y, phi), at
    least NIP_MARGIN_MM inside its edges: the least of the two slacks [mm]."""
    phi = phi_deg * (math.pi / 180.0)
    c, s = math.cos(phi), math.sin(phi)
    u = c * (0.0 - x_mm) + s * (nip_y_mm - y_mm)
    v = -s * (0.0 - x_mm) + c * (nip_y_mm - y_mm)
    return min(sheet_length_mm / 2 - NIP_MARGIN_MM - abs(u),
               sheet_width_mm / 2 - NIP_MARGIN_MM - abs(v))


@jitable
def nip1_start_margin_mm(x0_mm, y0_mm, phi0_deg, b_mm, sheet_length_mm, sheet_width_mm):
    """nip_margin_mm of nip 1 (0, +b) at the start pose."""
    return nip_margin_mm(x0_mm, y0_mm, phi0_deg, b_mm, sheet_length_mm, sheet_width_mm)


@jitable
def nip2_start_margin_mm(x0_mm, y0_mm, phi0_deg, b_mm, sheet_length_mm, sheet_width_mm):
    """nip_margin_mm of nip 2 (0, -b) at the start pose."""
    return nip_margin_mm(x0_mm, y0_mm, phi0_deg, -b_mm, sheet_length_mm, sheet_width_mm)


@jitable
def nip1_target_margin_mm(x_target_mm, y_target_mm, phi_target_deg, b_mm, sheet_length_mm,
                          sheet_width_mm):
    """nip_margin_mm of nip 1 (0, +b) at the target pose."""
    return nip_margin_mm(x_target_mm, y_target_mm, phi_target_deg, b_mm, sheet_length_mm,
                         sheet_width_mm)


@jitable
def nip2_target_margin_mm(x_target_mm, y_target_mm, phi_target_deg, b_mm, sheet_length_mm,
                          sheet_width_mm):
    """nip_margin_mm of nip 2 (0, -b) at the target pose."""
    return nip_margin_mm(x_target_mm, y_target_mm, phi_target_deg, -b_mm, sheet_length_mm,
                         sheet_width_mm)


@jitable
def target_steer_margin_deg(steer_limit_deg, phi_target_deg):
    """>= 0: the nips can turn the sheet to the target skew (|phi_T| <= steer limit)."""
    return steer_limit_deg - abs(phi_target_deg)


@dataclass(frozen=True)
class Relation:
    """A rule between parameters: ``kernel(*args) > 0`` (strict) or ``>= 0``."""

    kernel: object
    strict: bool
    why: str

    @property
    def args(self) -> tuple[str, ...]:
        code = self.kernel.__code__
        return code.co_varnames[:code.co_argcount]

    def holds(self, values: dict) -> bool:
        """The relation holds for these flat parameter values."""
        m = self.kernel(*(float(values[a]) for a in self.args))
        return bool(m > 0 if self.strict else m >= 0)


RELATIONS = (
    Relation(hysteresis_margin, True,
             "wheel_speed_high_rad_s must be > wheel_speed_low_rad_s (hysteresis)"),
    Relation(q4_poles_margin, False, "approach_servo must be >= 4 kanayama_kx (real q4 poles)"),
    Relation(q5_poles_margin, False, "hold_servo must be >= 4 hold_pose_gain (real q5 poles)"),
    Relation(hold_hysteresis_margin, True,
             "hold_exit_fraction must be > hold_enter_fraction (hysteresis)"),
    Relation(servo_rate_margin, True,
             "control_rate_hz is too slow for wheel_servo (the sampled servo needs "
             "wheel_servo/rate < 2)"),
    Relation(output_rows_margin, False,
             f"t_end_s * control_rate_hz must be <= {MAX_OUTPUT_ROWS:.0e} (trajectory rows)"),
    Relation(nip1_start_margin_mm, False, "x0_mm/y0_mm/phi0_deg puts nip 1 off the sheet"),
    Relation(nip2_start_margin_mm, False, "x0_mm/y0_mm/phi0_deg puts nip 2 off the sheet"),
    Relation(nip1_target_margin_mm, False,
             "x_target_mm/y_target_mm/phi_target_deg puts nip 1 off the sheet"),
    Relation(nip2_target_margin_mm, False,
             "x_target_mm/y_target_mm/phi_target_deg puts nip 2 off the sheet"),
    Relation(target_steer_margin_deg, False,
             "phi_target_deg lies beyond the steering limit steer_limit_deg"),
)


def check_value(name: str, value, rng: Range | None = None) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` lies in its range.

    The range is ``RANGES[name]`` unless ``rng`` is given.  One line, the parameter's name
    first: ``r_mm must be > 0, got -1.0``; a value that is no finite number (NaN, inf, a
    string, a bool) ``... must be a finite number, got nan``; a count must be an ``int``.
    """
    r = RANGES[name] if rng is None else rng
    if r.integer:
        ok = isinstance(value, int) and not isinstance(value, bool) and r.holds(value)
    elif (not isinstance(value, (int, float)) or isinstance(value, bool)
          or not math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    else:
        ok = r.holds(value)
    if not ok:
        raise ValueError(f"{name} must be {r.says()}, got {value!r}")


def check_relations(values: dict) -> None:
    """Raise ``ValueError`` with the rule of the first relation among ``values`` (every
    argument given) that does not hold; the values must be in their ranges already."""
    for rel in RELATIONS:
        if all(a in values for a in rel.args) and not rel.holds(values):
            got = ", ".join(f"{a} = {values[a]!r}" for a in rel.args)
            raise ValueError(f"{rel.why}, got {got}")


def check_fields(obj) -> None:
    """A parameter group's validation: each dataclass field of ``obj`` that has a range
    (:func:`check_value`), then the relations among them (:func:`check_relations`)."""
    values = {f.name: getattr(obj, f.name) for f in fields(obj) if f.name in RANGES}
    for name, v in values.items():
        check_value(name, v)
    check_relations(values)


__all__ = ["FINITE", "MIN_RATE_HZ", "NONNEGATIVE", "POSITIVE", "PROBABILITY", "RANGES",
           "RELATIONS", "Range", "Relation", "check_fields", "check_relations", "check_value"]
