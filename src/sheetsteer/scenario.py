"""A maneuver: initial pose, target, every parameter, and how to set them.

All parameters live in small frozen dataclasses (mechanism, reference, gains,
switching, solver, spec), validated once at construction.  Users see one flat
namespace of unit-suffixed names: :func:`paper_scenario` takes any of them as
keywords, and a TOML config file sets any of them at its top level or inside
a table named after its group.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cache
from pathlib import Path
from typing import Any

from sheetsteer.control.gains import GainParams
from sheetsteer.control.references import Reference, ReferenceParams
from sheetsteer.estimation.params import ObserverParams
from sheetsteer.model.actuators import ActuatorParams, SampledParams
from sheetsteer.model.compliance import ContactParams
from sheetsteer.model.params import MechanismParams, check_finite
from sheetsteer.model.ranges import (
    MAX_OUTPUT_ROWS,
    MIN_RATE_HZ,
    NIP_MARGIN_MM,
    check_fields,
    nip_margin_mm,
    output_rows_margin,
    servo_rate_margin,
    target_steer_margin_deg,
)
from sheetsteer.nips.automaton import SwitchingParams
from sheetsteer.sensing.edge_sensors import LayoutError, SensingParams, check_layout, pack_sensing
from sheetsteer.sensing.measurement import SensorParams


class ConfigError(ValueError):
    """A bad parameter, key or configuration file; the message names it."""


#: NIP_MARGIN_MM and MAX_OUTPUT_ROWS live in sheetsteer.model.ranges (the C exports check
#: them too).  A trajectory row costs about 0.7 kB by the time the summary, trajectory.csv
#: and the figures are made (measured: 0.9 GB peak and 45 s for 1e6 rows), so the row budget
#: keeps one run's output within about 1 GB: 1000 s of simulated time at the 1 ms output
#: step ``sample_dt_s``, or 500 s of sampled-data control at 2 kHz (one row per period).
#: Every count that sets a loop or an array size (``max_jumps``: each switch records the
#: rows on both of its sides; ``plant_substeps``, ``delay_samples``, ...) has its largest
#: value and the reason in that table: beyond it a run would hang, allocate more than the
#: machine has, or (past 2**63, when packed for the compiled loops) wrap silently


@dataclass(frozen=True)
class SolverParams:
    """Numerical settings of the hybrid simulation.

    Parameters
    ----------
    rtol, atol : float
        Integrator tolerances (DOP853) [-], [mm or rad].  1e-9 and 1e-10 keep
        the position error far below the 1 um cross-check.
    max_step_s : float
        Largest integrator step [s]; 5 ms so that no guard excursion shorter
        than a few steps can hide inside one step.
    sample_dt_s : float
        Output sampling [s]; 1 ms (the trajectory contract), plus every switch.
    max_jumps : int
        Total number of mode switches allowed before the run stops.
    """

    rtol: float = 1e-9
    atol: float = 1e-10
    max_step_s: float = 5e-3
    sample_dt_s: float = 1e-3
    max_jumps: int = 200

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class SpecParams:
    """The final limits a maneuver must meet to count as converged.

    Parameters
    ----------
    final_pos_tol_mm : float
        |x - x_T| and |y - y_T| [mm]; 0.01 mm (the core issue's spec).
    final_phi_tol_deg : float
        |phi - phi_T| [deg]; 0.01 deg.
    final_speed_tol_rad_s : float
        |theta_i_dot| [rad/s] (at rest); 0.01 rad/s.
    final_steer_tol_deg : float
        |phi_i| [deg]; 0.01 deg.
    """

    final_pos_tol_mm: float = 0.01
    final_phi_tol_deg: float = 0.01
    final_speed_tol_rad_s: float = 0.01
    final_steer_tol_deg: float = 0.01

    def __post_init__(self) -> None:
        check_fields(self)


_GROUPS = {
    "mechanism": MechanismParams,
    "reference": ReferenceParams,
    "gains": GainParams,
    "switching": SwitchingParams,
    "solver": SolverParams,
    "spec": SpecParams,
    "sampled": SampledParams,
    "actuators": ActuatorParams,
    "sensors": SensorParams,
    "contact": ContactParams,
    "sensing": SensingParams,
    "observer": ObserverParams,
}


@dataclass(frozen=True)
class Scenario:
    """One maneuver from rest at (x0, y0, phi0) to rest at the target.

    Parameters
    ----------
    x0_mm, y0_mm, phi0_deg : float
        Initial pose [mm, mm, deg].  The paper's §5: (-10, 10, 4).
    x_target_mm, y_target_mm, phi_target_deg : float
        Target pose [mm, mm, deg]; the paper's is the origin.
    t_end_s : float
        Simulated time [s]; 10 s, the paper scenario's time budget.
    sheet_length_mm, sheet_width_mm : float
        The sheet [mm], centred on its reference point; A4 (297 x 210) by
        default.  Both nips must stay under the sheet, at least
        ``NIP_MARGIN_MM`` inside its edges, over the whole maneuver (initial
        pose, target and the longitudinal oscillation); a pose that breaks
        this is rejected with the parameter's name.
    mechanism, reference, gains, switching, solver, spec, sampled, actuators, sensors
        Parameter groups; see their classes.  ``sampled``, ``actuators`` and
        ``sensors`` act only when ``control_rate_hz`` > 0 (sampled-data control).
    """

    x0_mm: float = -10.0
    y0_mm: float = 10.0
    phi0_deg: float = 4.0
    x_target_mm: float = 0.0
    y_target_mm: float = 0.0
    phi_target_deg: float = 0.0
    t_end_s: float = 10.0
    sheet_length_mm: float = 297.0
    sheet_width_mm: float = 210.0
    mechanism: MechanismParams = field(default_factory=MechanismParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    gains: GainParams = field(default_factory=GainParams)
    switching: SwitchingParams = field(default_factory=SwitchingParams)
    solver: SolverParams = field(default_factory=SolverParams)
    spec: SpecParams = field(default_factory=SpecParams)
    sampled: SampledParams = field(default_factory=SampledParams)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    contact: ContactParams = field(default_factory=ContactParams)
    sensing: SensingParams = field(default_factory=SensingParams)
    observer: ObserverParams = field(default_factory=ObserverParams)

    def __post_init__(self) -> None:
        try:  # the poses, the time, the sheet (the groups have checked themselves)
            check_fields(self)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        ref = self.reference_trajectory()
        self._check_nips_under_sheet(ref)
        if target_steer_margin_deg(self.actuators.steer_limit_deg, self.phi_target_deg) < 0:
            raise ConfigError(
                f"phi_target_deg = {self.phi_target_deg:g} lies beyond the steering limit "
                f"steer_limit_deg = {self.actuators.steer_limit_deg:g}: the nips cannot turn "
                "the sheet that far")
        rate = self.sampled.control_rate_hz
        if self.contact.plant == "compliant" and rate <= 0:
            raise ConfigError("plant = 'compliant' runs in the sampled-data loop: set "
                              "control_rate_hz > 0 (e.g. --rate)")
        if self.sensors.sensor_noise and rate <= 0:
            raise ConfigError("sensor_noise = true acts only in the sampled-data loop (the "
                              "continuous engines measure exactly): set control_rate_hz > 0 "
                              "(e.g. --rate)")
        if rate > 0 and servo_rate_margin(self.gains.wheel_servo, rate) <= 0:
            raise ConfigError(
                f"control_rate_hz = {rate:g} is too slow for wheel_servo = "
                f"{self.gains.wheel_servo:g}/s (the sampled servo needs wheel_servo/rate < 2)")
        self._check_output_rows()
        self._check_actuator_limits(ref)
        self._check_sensing()
        self._check_faults()

    def _check_faults(self) -> None:
        """A fault set to strike must be able to: else it is silently without effect (a
        robustness factor edge_fault=stuck or slip_fault_wheel=1,2 at the yield of no
        fault). Level "none" / 0 stays valid with the rest set (a factor's first level)."""
        c, e = self.contact, self.sensing
        if c.slip_fault_wheel != 0:
            if c.plant != "compliant":
                raise ConfigError(f"slip_fault_wheel = {c.slip_fault_wheel} makes a nip lose "
                                  "its grip in the compliant contact: it needs plant = "
                                  "'compliant' (--plant compliant)")
            if not c.slip_fault_for_s > 0:
                raise ConfigError(f"slip_fault_wheel = {c.slip_fault_wheel} needs "
                                  "slip_fault_for_s > 0 (how long the nip slips, from "
                                  "slip_fault_at_s), got 0")
        if e.sensing == "edges" and e.edge_fault != "none":
            if e.edge_fault_sensor == 0:
                raise ConfigError(f"edge_fault = {e.edge_fault!r} needs the sensor it strikes: "
                                  "set edge_fault_sensor to 1 or 2 (the side sensors) or 3 "
                                  "(the lead), got 0")
            if not e.edge_fault_for_s > 0:
                raise ConfigError(f"edge_fault = {e.edge_fault!r} needs edge_fault_for_s > 0 "
                                  "(how long, from edge_fault_at_s), got 0")

    def _check_sensing(self) -> None:
        """``sensing = "edges"``: sampled loop only, and the layout must see the start."""
        if self.sensing.sensing != "edges":
            if self.observer.observer != "ekf":
                raise ConfigError(f"observer = {self.observer.observer!r} is the observer of "
                                  "sensing = 'edges' (--sensing edges, with --rate)")
            if self.sensing.encoder_speed != "counts" or self.observer.obs_raw_speed:
                name = ("encoder_speed = " + repr(self.sensing.encoder_speed)
                        if self.sensing.encoder_speed != "counts" else "obs_raw_speed")
                raise ConfigError(f"{name} is what the wheel encoders hand the observer: it "
                                  "needs sensing = 'edges' (--sensing edges, with --rate)")
            if self.sensing.edge_fault != "none":  # no edge sensor to fail: it would be
                # silently without effect (a robustness factor edge_fault=stuck at 100 %)
                raise ConfigError(f"edge_fault = {self.sensing.edge_fault!r} is a fault of an "
                                  "edge sensor: it needs sensing = 'edges' (--sensing edges, "
                                  "with --rate)")
            return
        if self.sampled.control_rate_hz <= 0:
            raise ConfigError("sensing = 'edges' runs in the sampled-data loop: set "
                              "control_rate_hz > 0 (e.g. --rate)")
        if self.observer.obs_raw_speed and self.sensing.encoder_speed == "counts":
            raise ConfigError("obs_raw_speed needs a speed reading: set encoder_speed to "
                              "'window' or 'edge_timing'")
        if self.sensing.encoder_speed != "counts":
            periods = self.sensors.speed_window_s * self.sampled.control_rate_hz
            if periods < 1 - 1e-9 or abs(periods - round(periods)) > 1e-6 * periods:
                raise ConfigError(
                    f"speed_window_s = {self.sensors.speed_window_s:g} s must be a whole number "
                    f"of control periods (1/{self.sampled.control_rate_hz:g} Hz) for "
                    f"encoder_speed = {self.sensing.encoder_speed!r}: the counts are latched "
                    "at the samples")
        ep = pack_sensing(self.sensing, self.sheet_length_mm, self.sheet_width_mm,
                          self.x_target_mm, False)
        try:
            check_layout(ep, self.x0_mm, self.y0_mm, math.radians(self.phi0_deg))
        except LayoutError as exc:
            raise ConfigError(str(exc)) from None

    def reference_trajectory(self) -> Reference:
        """The maneuver's reference (the one the automaton follows)."""
        target = (self.x_target_mm, self.y_target_mm, math.radians(self.phi_target_deg))
        return Reference.build(self.x0_mm, self.y0_mm, math.radians(self.phi0_deg), target,
                               self.reference, self.mechanism.b_mm)

    def _check_output_rows(self) -> None:
        """Refuse a run whose trajectory would not fit in memory (see MAX_OUTPUT_ROWS)."""
        rate, t_end, dt = self.sampled.control_rate_hz, self.t_end_s, self.solver.sample_dt_s
        rows = t_end * rate if rate > 0 else t_end / dt
        if (output_rows_margin(rate, t_end) >= 0) if rate > 0 else rows <= MAX_OUTPUT_ROWS:
            return
        v = self.reference.process_speed_mm_s
        # on the fly, t_end_s is the sheet's travel over the speed unless set: a tiny speed
        # is what made it long, so the message names the speed first
        slow = (f"on the fly at process_speed_mm_s = {v:g} (use process_speed_mm_s >= "
                f"{v * rows / MAX_OUTPUT_ROWS:.3g} for the default travel), " if v > 0 else "")
        if rate > 0:
            # a slower rate is advice only where one that slow is still allowed
            slower = (f"control_rate_hz <= {MAX_OUTPUT_ROWS / t_end:g} or "
                      if MAX_OUTPUT_ROWS / t_end >= MIN_RATE_HZ else "")
            raise ConfigError(
                f"{slow}t_end_s = {t_end:g} s at control_rate_hz = {rate:g} would record "
                f"{rows:.3g} trajectory rows (one per control period), more than the "
                f"{MAX_OUTPUT_ROWS:.0e} a run may hold (about 1 GB): use {slower}"
                f"t_end_s <= {MAX_OUTPUT_ROWS / rate:g} s")
        raise ConfigError(
            f"{slow}t_end_s = {t_end:g} s would record {rows:.3g} trajectory rows at "
            f"sample_dt_s = {dt:g} s, more than the {MAX_OUTPUT_ROWS:.0e} a run may hold "
            f"(about 1 GB): use t_end_s <= {MAX_OUTPUT_ROWS * dt:g} s or a larger "
            "sample_dt_s")

    def _check_actuator_limits(self, ref: Reference) -> None:
        """Refuse a reference whose own peak speed or acceleration the wheels cannot give.

        :meth:`Reference.peak_demand` is the sheet speed and acceleration along x
        that the reference asks for; through the wheel radius these are the least
        wheel speed and acceleration the maneuver needs (lateral and skew
        corrections only add to them).
        """
        speed, accel = ref.peak_demand()
        r = self.mechanism.r_mm
        w_max = self.actuators.wheel_speed_limit_rad_s
        a_max = self.actuators.wheel_accel_limit_rad_s2
        over_speed, over_accel = speed / r > w_max, accel / r > a_max
        if not (over_speed or over_accel):
            return
        # both demands scale with 1/period (speed) and 1/period^2 (acceleration), and on
        # the fly with v and v^2: the remedy below meets both limits at once
        factor = max(speed / (r * w_max), math.sqrt(accel / (r * a_max)))
        v = self.reference.process_speed_mm_s
        if over_speed:
            need = (f"asks for a sheet speed of {speed:.3g} mm/s, {speed / r:.3g} rad/s at "
                    f"r_mm = {r:g}, above wheel_speed_limit_rad_s = {w_max:g}")
        else:
            need = (f"asks for a sheet acceleration of {accel:.3g} mm/s^2, {accel / r:.3g} "
                    f"rad/s^2 at r_mm = {r:g}, above wheel_accel_limit_rad_s2 = {a_max:g}")
        if v > 0:
            if over_speed:
                timing = f" with a timing correction of {ref.dx:+g} mm" if ref.dx else ""
                raise ConfigError(
                    f"process_speed_mm_s = {v:g}{timing} {need}: use process_speed_mm_s <= "
                    f"{v / factor:.4g}")
            raise ConfigError(
                f"process_speed_mm_s = {v:g} with a timing correction of {ref.dx:+g} mm over "
                f"{ref.travel:g} mm of travel {need}: raise min_travel_mm to >= "
                f"{ref.travel * math.sqrt(accel / (r * a_max)):.4g} or lower process_speed_mm_s")
        p = self.reference
        raised = (f", raised for |x0_mm - x_target_mm| = {abs(self.x0_mm - self.x_target_mm):g}"
                  if ref.amplitude > p.amplitude_mm else "")
        raise ConfigError(
            f"period_s = {p.period_s:g} with an amplitude of {ref.amplitude:g} mm (amplitude_mm = "
            f"{p.amplitude_mm:g}{raised}) {need}: use period_s >= {p.period_s * factor:.4g}")

    def _check_nips_under_sheet(self, ref: Reference) -> None:
        """Reject poses that would put a nip off the sheet (see the class docstring)."""
        half_l = self.sheet_length_mm / 2 - NIP_MARGIN_MM
        half_w = self.sheet_width_mm / 2 - NIP_MARGIN_MM
        b = self.mechanism.b_mm
        if b > half_w:
            raise ConfigError(f"b_mm = {b:g} puts the nips within {NIP_MARGIN_MM:g} mm of the "
                              f"edges of a {self.sheet_width_mm:g} mm wide sheet "
                              f"(b_mm must be <= {half_w:g})")
        poses = (("x0_mm/y0_mm/phi0_deg", self.x0_mm, self.y0_mm, self.phi0_deg),
                 ("x_target_mm/y_target_mm/phi_target_deg", self.x_target_mm, self.y_target_mm,
                  self.phi_target_deg))
        for names, x, y, phi_deg in poses:
            for py in (b, -b):
                if nip_margin_mm(x, y, phi_deg, py, self.sheet_length_mm,
                                 self.sheet_width_mm) < 0:
                    raise ConfigError(
                        f"{names} = ({x:g}, {y:g}, {phi_deg:g}) puts nip (0, {py:+g}) off the "
                        f"{self.sheet_length_mm:g} x {self.sheet_width_mm:g} mm sheet "
                        f"(closer than {NIP_MARGIN_MM:g} mm to its edge)")
        v = self.reference.process_speed_mm_s
        if v > 0:  # on the fly: the sheet travels through; it must stay under the nips
            x_end = self.x_target_mm + v * self.t_end_s
            if abs(x_end) > half_l:
                raise ConfigError(
                    f"on the fly at process_speed_mm_s = {v:g}, the sheet reaches x = "
                    f"{x_end:g} mm by t_end_s = {self.t_end_s:g} s and leaves the nips "
                    f"(|x| must stay <= {half_l:g} mm): shorten t_end_s")
            return
        if self.reference.reference == "optimal":
            return  # a plan keeps the nips under the sheet by construction (its constraint)
        # "onboard" falls back to the paper's reference outside its library: checked as it
        reach = abs(self.x_target_mm) + ref.amplitude
        if reach > half_l:
            raise ConfigError(
                f"the longitudinal oscillation reaches |x| = {reach:g} mm, so the nips would "
                f"leave the {self.sheet_length_mm:g} mm sheet: reduce amplitude_mm or "
                f"|x0_mm - x_target_mm| (|x| must stay <= {half_l:g} mm)")

    def flat(self) -> dict[str, Any]:
        """Every parameter in one flat dict of unit-suffixed names."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in _GROUPS:
                out.update(asdict(v))
            else:
                out[f.name] = v
        return out

    def with_params(self, **overrides: Any) -> Scenario:
        """A copy with any flat parameters replaced (``dataclasses.replace`` per group).

        Raises
        ------
        ConfigError
            For an unknown name or a bad value; the message names the parameter.
        """
        top, grouped = _split(overrides)
        try:
            groups = {g: replace(getattr(self, g), **kw) for g, kw in grouped.items()}
            return replace(self, **top, **groups)
        except ConfigError:
            raise
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc)) from None


def flat_keys() -> dict[str, str]:
    """Map of every flat parameter name to its group ('' for top-level); a fresh copy."""
    return dict(_flat_keys())


@cache
def _flat_keys() -> tuple[tuple[str, str], ...]:
    # the dataclass fields never change: read them once (a sweep asks for every run)
    keys = {f.name: "" for f in fields(Scenario) if f.name not in _GROUPS}
    for g, cls in _GROUPS.items():
        for f in fields(cls):
            keys[f.name] = g
    return tuple(keys.items())


def did_you_mean(name: str, known) -> str:
    """`` (did you mean 'x'?)`` for the name of ``known`` closest to ``name``, else ''."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _unknown(key: str) -> ConfigError:
    return ConfigError(f"unknown parameter {key!r}{did_you_mean(key, flat_keys())}")


def _split(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    keys = flat_keys()
    top: dict[str, Any] = {}
    grouped: dict[str, dict[str, Any]] = {}
    for k, v in overrides.items():
        if k not in keys:
            raise _unknown(k)
        g = keys[k]
        if g:
            grouped.setdefault(g, {})[k] = v
        else:
            top[k] = v
    return top, grouped


@cache
def _default_scenario() -> Scenario:
    """Scenario() built and validated once (it is immutable, so it can be shared)."""
    return Scenario()


def paper_scenario(**overrides: Any) -> Scenario:
    """The paper's §5 maneuver, with any parameter overridden by keyword.

    Examples
    --------
    >>> sc = paper_scenario(x0_mm=-10, y0_mm=10, phi0_deg=4, r_mm=12.0)
    >>> sc.mechanism.r_mm
    12.0
    """
    return _default_scenario().with_params(**overrides)


#: on the fly: where the sheet's reference point starts on its schedule [mm] (the sheet's
#: leading part over the nips, so that it can travel ON_THE_FLY_TRAVEL_MM under them)
ON_THE_FLY_START_MM = -130.0
ON_THE_FLY_TRAVEL_MM = 260.0


def on_the_fly_scenario(process_speed_mm_s: float = 500.0, timing_error_mm: float = 0.0,
                        **overrides: Any) -> Scenario:
    """On-the-fly registration: the sheet arrives at process speed, errors to remove.

    The schedule is x(t) = v t + x_T with x_T = -130 mm (the sheet's front
    part over the nips at t = 0); the sheet starts at x_T + timing_error_mm
    with ``y0_mm``, ``phi0_deg`` as given, and the run lasts until 260 mm of
    travel (an A4 sheet under one nip pair).  Any parameter may be overridden.

    Examples
    --------
    >>> sc = on_the_fly_scenario(500.0, timing_error_mm=0.5, y0_mm=5.0, phi0_deg=2.0)
    >>> sc.reference.process_speed_mm_s, sc.x0_mm
    (500.0, -129.5)
    """
    base = {"x_target_mm": ON_THE_FLY_START_MM,
            "x0_mm": ON_THE_FLY_START_MM + timing_error_mm,
            "y0_mm": 5.0, "phi0_deg": 2.0, "y_target_mm": 0.0, "phi_target_deg": 0.0,
            "t_end_s": ON_THE_FLY_TRAVEL_MM / process_speed_mm_s if process_speed_mm_s > 0
            else 1.0,
            "process_speed_mm_s": process_speed_mm_s}
    return _default_scenario().with_params(**{**base, **overrides})


#: on the fly, the sheet's lead on its schedule at t = 0 [mm], x0_mm - x_target_mm: not a
#: field of Scenario but the argument of :func:`on_the_fly_scenario` that a sweep may vary
TIMING_ERROR_KEY = "timing_error_mm"


def scenario_from_params(params: dict[str, Any]) -> Scenario:
    """A scenario from flat parameters, as a sweep's row gives them.

    With ``process_speed_mm_s`` > 0 it is :func:`on_the_fly_scenario` (its
    target, start and ``t_end_s`` unless given), and ``timing_error_mm`` may
    set the start instead of ``x0_mm``; otherwise :func:`paper_scenario`.
    """
    params = dict(params)
    timing = params.pop(TIMING_ERROR_KEY, None)
    if timing is not None:
        try:
            check_finite(TIMING_ERROR_KEY, timing)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    speed = params.get("process_speed_mm_s", 0.0)
    if isinstance(speed, (int, float)) and not isinstance(speed, bool) and speed > 0:
        if timing is not None and "x0_mm" in params:
            raise ConfigError(f"on the fly, give {TIMING_ERROR_KEY} or x0_mm, not both "
                              f"(x0_mm = x_target_mm + {TIMING_ERROR_KEY})")
        params.pop("process_speed_mm_s")
        try:
            return on_the_fly_scenario(speed, timing_error_mm=0.0 if timing is None
                                       else timing, **params)
        except ConfigError as exc:
            if timing is None or "x0_mm" not in str(exc):
                raise
            # the start is the target's x plus the timing error: name what was given
            raise ConfigError(f"{TIMING_ERROR_KEY} = {timing:g} (the start x0_mm = "
                              f"x_target_mm + {TIMING_ERROR_KEY}): {exc}") from None
    if timing is not None:
        raise ConfigError(f"{TIMING_ERROR_KEY} needs process_speed_mm_s > 0 "
                          "(on-the-fly registration)")
    return paper_scenario(**params)


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a TOML file of parameters into a flat dict (validated keys).

    Keys may sit at the top level or inside a table named after their group
    (``[mechanism]``, ``[reference]``, ``[gains]``, ``[switching]``,
    ``[solver]``, ``[spec]``, ``[sampled]``, ``[actuators]``, ``[sensors]``,
    ``[contact]``, ``[sensing]``, ``[observer]``, ``[scenario]``).
    """
    return config_params(read_config(path), path)


def read_config(path: str | Path) -> dict[str, Any]:
    """A TOML file's tables and keys as they stand (ConfigError for a file that is none)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"config file {p} is a folder, not a TOML file")
    if p.exists() and not p.is_file():  # /dev/null, a pipe: nothing to read the keys from
        raise ConfigError(f"config file {p} is not a regular file")
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None


def config_params(data: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """The flat parameters of a read config (:func:`load_config`'s rules; ``path`` names it)."""
    p = Path(path)
    keys = flat_keys()
    flat: dict[str, Any] = {}
    where: dict[str, str] = {}  # each key's place in the file, for a key given twice
    for k, v in data.items():
        if isinstance(v, dict):
            if k not in _GROUPS and k != "scenario":
                raise ConfigError(f"unknown config table [{k}] in {p}; "
                                  f"valid tables: {sorted([*_GROUPS, 'scenario'])}")
            for kk, vv in v.items():
                want = "" if k == "scenario" else k
                if kk not in keys:
                    hint = did_you_mean(kk, [n for n, g in keys.items() if g == want])
                    raise ConfigError(f"unknown config key {kk!r} in table [{k}] of {p}{hint}")
                if keys[kk] != want:
                    right = keys[kk] or "scenario"
                    raise ConfigError(f"config key {kk!r} belongs in table [{right}] (or at the "
                                      f"top level), not in [{k}] of {p}")
                _once(kk, where, f"in [{k}]", p)
                flat[kk] = vv
        else:
            if k not in keys:
                raise _unknown(k)
            _once(k, where, "at the top level", p)
            flat[k] = v
    return flat


def _once(key: str, where: dict[str, str], here: str, path: Path) -> None:
    """Refuse a key set both at the top level and in its table (one would silently win)."""
    if key in where:
        raise ConfigError(f"config key {key!r} is set twice in {path}: {where[key]} and {here}; "
                          "keep one")
    where[key] = here
