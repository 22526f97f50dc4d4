"""C99 sources of the steerable-nips model, reusable by every C export.

* :func:`model_source` prints every function of
  :func:`sheetsteer.model.symbolic.generated_expressions` with SymPy's C
  printer (the same expressions and the same common-subexpression
  elimination :mod:`sheetsteer.model.codegen` prints as Python), as
  ``ss_gen_<name>(x, y, phi, theta1_dot, theta2_dot, phi1, phi2, r, b)``
  returning a struct ``ss_vN`` (row-major).
* The rigid plant's rates and the actuators' limits, translated from their
  kernels (:mod:`sheetsteer.model.actuators`, :mod:`sheetsteer.model.numeric`)
  by :mod:`sheetsteer.export.ctranslate`: ``ss_rigid_twist`` (the sheet's
  twist, eqs. 17-19), ``ss_plant_rates_into`` (the 9-state x_dot under an
  input), ``ss_actuator_rates`` (the input the plant receives under a held
  command: ``ss_clamp_command``'s acceleration and slew limits, lags, stops),
  ``ss_apply_stops`` (steering range and wheel-speed limit, in place) and
  ``ss_add_saturated``.  The
  packed actuator vector is :func:`sheetsteer.model.actuators.pack_actuators`'s.

Everything here is plain C99 on doubles: no allocation, no global state,
nothing beyond ``<math.h>``.
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.c import C99CodePrinter

from sheetsteer.export import template
from sheetsteer.export.ctranslate import ARR, Translator, vec
from sheetsteer.model import _generated as gen
from sheetsteer.model import actuators, numeric
from sheetsteer.model import symbolic as s
from sheetsteer.model.actuators import N_ACT
from sheetsteer.model.state import N_STATE

MODEL_H = "sheetsteer_model.h"
MODEL_C = "sheetsteer_model.c"


class _Printer(C99CodePrinter):
    """SymPy's C99 printer, with small integer powers as products (as the Python module)."""

    def _print_Pow(self, expr):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 1 < int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        return super()._print_Pow(expr)


def _c_number(e: sp.Expr) -> str:
    text = repr(float(e))
    return text if ("." in text or "e" in text or "inf" in text) else text + ".0"


def model_function(name: str, expr: sp.Matrix, prefix: str = "ss_gen_",
                   static: bool = False) -> str:
    """C source of one generated model function (SymPy's C printer, after CSE).

    Named ``prefix + name``; with ``static`` a file-local copy (the planner's, which
    the compiler may then inline into its integration: :class:`~sheetsteer.export.
    ctranslate.Translator`'s ``model_prefix``), the same text otherwise.
    """
    printer = _Printer()
    flat = list(expr)
    subs, reduced = sp.cse(flat, symbols=sp.numbered_symbols("t"), optimizations="basic")
    args = s.SPECIAL_ARGS.get(name, s.ARGS)
    n = len(flat)
    storage = "static " if static else ""
    lines = [f"{storage}ss_v{n} {prefix}{name}({', '.join(f'double {a}' for a in args)})", "{"]
    lines += [f"    (void){a};" for a in args]
    for sym, e in subs:
        lines.append(f"    const double {sym} = {printer.doprint(e)};")
    lines.append(f"    ss_v{n} out;")
    for k, e in enumerate(reduced):
        value = _c_number(e) if e.is_Number else printer.doprint(e)
        lines.append(f"    out.v[{k}] = {value};")
    lines += ["    return out;", "}"]
    return "\n".join(lines) + "\n"


def model_prototype(name: str, expr: sp.Matrix) -> str:
    args = s.SPECIAL_ARGS.get(name, s.ARGS)
    r, c = expr.shape
    return (f"/* {r} x {c}, row-major */\n"
            f"ss_v{r * c} ss_gen_{name}({', '.join(f'double {a}' for a in args)});")


def vector_types(sizes: set[int]) -> str:
    """The ss_vN structs and their helpers (make, zero, NaN) for each size."""
    out = []
    for n in sorted(sizes):
        params = ", ".join(f"double a{i}" for i in range(n))
        sets = " ".join(f"r.v[{i}] = a{i};" for i in range(n))
        out.append(f"typedef struct {{ double v[{n}]; }} ss_v{n};\n"
                   f"static inline ss_v{n} ss_v{n}_make({params})\n"
                   f"{{ ss_v{n} r; {sets} return r; }}\n"
                   f"static inline ss_v{n} ss_v{n}_zero(void)\n"
                   f"{{ ss_v{n} r; int i; for (i = 0; i < {n}; ++i) r.v[i] = 0.0; return r; }}\n"
                   f"static inline ss_v{n} ss_nan_v{n}(void)\n"
                   f"{{ ss_v{n} r; int i; for (i = 0; i < {n}; ++i) r.v[i] = NAN; return r; }}\n")
    return "\n".join(out)


def _plant_translator() -> Translator:
    from sheetsteer.export.ctranslate import D

    tr = Translator(prefix="ss_")
    tr.function(actuators.rigid_twist, [ARR, D, D])
    tr.function(numeric.plant_rates_into, [ARR, ARR, vec(3), ARR])
    tr.function(actuators.actuator_rates, [ARR, ARR, ARR, ARR, ARR])
    tr.function(actuators.apply_stops, [ARR, ARR])
    tr.function(actuators.add_saturated, [ARR, ARR, ARR, D, ARR])
    for f in tr.functions:
        f.private = False
    return tr


def model_sizes() -> set[int]:
    """The vector sizes the model functions return."""
    return {int(r * c) for r, c in gen.SHAPES.values()}


def model_header(extra_sizes: set[int] = frozenset()) -> str:
    """sheetsteer_model.h: the vector types, the model functions, the plant kernels."""
    exprs = s.generated_expressions()
    tr = _plant_translator()
    sizes = model_sizes() | tr.vector_sizes | set(extra_sizes) | {3}
    protos = "\n".join(model_prototype(k, v) for k, v in exprs.items())
    plant = "\n".join(f.prototype() + ";" for f in tr.functions)
    return template.fill(MODEL_H, N_STATE=N_STATE, N_ACT=N_ACT, VECTOR_TYPES=vector_types(sizes),
                         PROTOTYPES=protos, PLANT_PROTOTYPES=plant)


def model_source() -> str:
    """sheetsteer_model.c: the generated model functions and the plant kernels."""
    exprs = s.generated_expressions()
    funcs = "\n".join(model_function(k, v) for k, v in exprs.items())
    tr = _plant_translator()
    plant = "\n".join(f.source() for f in tr.functions)
    return template.fill(MODEL_C, MODEL_FUNCTIONS=funcs, PLANT_KERNELS=plant)


__all__ = ["MODEL_C", "MODEL_H", "model_function", "model_header", "model_sizes",
           "model_source", "vector_types"]
