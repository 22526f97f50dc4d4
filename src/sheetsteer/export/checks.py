"""The C checks of the exports' parameters, printed from :mod:`sheetsteer.model.ranges`.

Every parameter of ``sheetsteer_params`` and of the FMUs is either the value of
a scenario parameter in another unit (:data:`SOURCES`: ``steer_limit_rad`` is
``steer_limit_deg`` times pi/180), whose range is the scenario's table entry
scaled to it, or a value the export derives (the board's bounds, the quanta, the
FMUs' initial speeds), with the range of :data:`DERIVED`.  The
rules between parameters are the kernels of :data:`sheetsteer.model.ranges.RELATIONS`,
translated to C; an argument that is no parameter of the C (the sheet's size,
the run's length) is the exported scenario's value.  Nothing here types a
bound: they all come from the table.
"""

from __future__ import annotations

import math
from dataclasses import replace

from sheetsteer.export.ctranslate import D, Translator
from sheetsteer.model.ranges import FINITE, INF, NONNEGATIVE, POSITIVE, RANGES, RELATIONS, Range

D2R = math.pi / 180.0
#: a C parameter -> (the scenario parameter it holds, its factor to the C parameter's unit)
SOURCES = {
    "phi_target_rad": ("phi_target_deg", D2R),
    "max_start_phase_rad": ("max_start_phase_deg", D2R),
    "max_ref_steer_rad": ("max_ref_steer_deg", D2R),
    "steer_limit_rad": ("steer_limit_deg", D2R),
    "steer_rate_limit_rad_s": ("steer_rate_limit_deg_s", D2R),
    "sigma_pos_mm": ("sigma_pos_um", 1e-3),
    "sigma_phi_rad": ("sigma_phi_udeg", 1e-6 * D2R),
    "sigma_steer_rad": ("sigma_steer_mdeg", 1e-3 * D2R),
    "pos_quantum_mm": ("pos_resolution_um", 1e-3),
    "steer_quantum_rad": ("steer_resolution_mdeg", 1e-3 * D2R),
    **{n: (n, 1.0) for n in RANGES},
}
#: the C parameters no scenario parameter holds, and their ranges
DERIVED = {
    # the board (sheetsteer.nips.board): the measurements' bounds, the safe command's
    "meas_wheel_speed_max_rad_s": POSITIVE, "meas_steer_max_rad": POSITIVE,
    "meas_timeout_s": NONNEGATIVE, "safe_wheel_accel_rad_s2": POSITIVE,
    "safe_steer_rate_rad_s": POSITIVE,
    "ref_kind": Range(0, 1, True, True, integer=True),
    "plan_steer_gain": NONNEGATIVE,
    # the period a plan's feedforward is averaged over (SheetSystem.control_period_s)
    "control_period_s": NONNEGATIVE,
    # the on-the-fly creep feedforward (sheetsteer.control.precision: the steady creep, >= 0)
    "fly_creep_mm_s": NONNEGATIVE,
    # the hold's zones: fractions of the spec's limits (SheetSystem.packed)
    **dict.fromkeys(("hold_enter_pos_mm", "hold_enter_phi_deg", "hold_enter_steer_deg",
                     "hold_exit_pos_mm", "hold_exit_phi_deg"), POSITIVE),
    # the encoder's quanta (from encoder_counts_per_rev and speed_window_s)
    "encoder_quantum_rad": NONNEGATIVE, "wheel_speed_quantum_rad_s": NONNEGATIVE,
    # the FMUs' start (the scenario starts at rest, steering straight) and the switch
    **dict.fromkeys(("theta1_dot0_rad_s", "theta2_dot0_rad_s", "phi1_0_deg", "phi2_0_deg"),
                    FINITE),
    "sensor_noise": Range(0, 1, True, True, integer=True),
}


def param_range(name: str) -> Range:
    """The range of C parameter ``name`` in its own unit."""
    if name in DERIVED:
        return DERIVED[name]
    src, f = SOURCES[name]
    r = RANGES[src]
    lo, hi = r.lo * f, r.hi * f
    return replace(r, lo=lo, hi=hi, off=None if r.off is None else r.off * f)


def cnum(v: float) -> str:
    """A float as a C99 constant (INFINITY, NAN, or its repr)."""
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    if math.isnan(v):
        return "NAN"
    return repr(float(v))


def condition(expr: str, r: Range) -> str:
    """A C expression, true when the value of ``expr`` lies in ``r`` (false for NaN)."""
    if r.lo == -INF and r.hi == INF and not r.lo_closed:
        c = f"isfinite({expr})"
    else:
        c = (f"({expr}) {'>=' if r.lo_closed else '>'} {cnum(r.lo)} && "
             f"({expr}) {'<=' if r.hi_closed else '<'} {cnum(r.hi)}")
        if r.integer:
            c += f" && floor({expr}) == ({expr})"
    if r.off is not None:
        c = f"({expr}) == {cnum(r.off)} || ({c})"
    return c


def rule(r: Range, unit: str | None = None) -> str:
    """The range in words, with the unit: ``must be > 0 [mm]``."""
    text = "must not be NaN" if (r.lo, r.hi) == (-INF, INF) and r.lo_closed else \
        f"must be {r.text()}" + (f" (or {r.off:g})" if r.off is not None else "")
    return text + (f" [{unit}]" if unit and unit != "1" else "")


def relations(available: dict[str, tuple[str, str]], constants: dict[str, float],
              skip=lambda args: False, prefix: str = "ss_r_"
              ) -> tuple[str, list[tuple[str, str, str]]]:
    """The relations whose arguments are all parameters (``available``: scenario name ->
    (C expression in the scenario's unit, the C parameter's name)) or ``constants``.

    Returns the translated kernels' C and, per relation, (C condition, the C parameter it
    names: its first argument, the rule followed by the C parameters it reads).
    ``skip(args)``: leave a relation out.
    """
    tr = Translator(prefix=prefix)
    out = []
    for rel in RELATIONS:
        if not all(a in available or a in constants for a in rel.args) or skip(rel.args):
            continue
        f = tr.function(rel.kernel, [D] * len(rel.args))
        args = ", ".join(available[a][0] if a in available else cnum(constants[a])
                         for a in rel.args)
        names = [available[a][1] for a in rel.args if a in available]
        out.append((f"{f.name}({args}) {'>' if rel.strict else '>='} 0.0", names[0],
                    f"{rel.why} ({', '.join(names)})"))
    if not out:
        return "", []
    return "\n".join(f.source() for f in tr.functions), out


def scenario_expr(name: str, expr: str) -> tuple[str, tuple[str, str]] | None:
    """(scenario name, (C expression in the scenario's unit, ``name``)) of the C parameter
    ``name`` held in ``expr`` (None: a derived parameter)."""
    if name not in SOURCES:
        return None
    src, f = SOURCES[name]
    return src, (expr if f == 1.0 else f"(({expr}) / {cnum(f)})", name)


def c_string(text: str) -> str:
    """``text`` as a C string literal."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


__all__ = ["DERIVED", "SOURCES", "c_string", "cnum", "condition", "param_range", "relations",
           "rule", "scenario_expr"]
