"""The steerable-nips model as CasADi functions, translated from the SymPy derivation.

There is no hand-typed copy of the kinematics here: every expression is an
expression of :mod:`sheetsteer.model.symbolic`, turned into CasADi by
``sympy.lambdify`` with CasADi's elementary functions, and applied to CasADi
``SX`` symbols.  ``tests/test_plan.py`` checks the result against the
generated numeric module :mod:`sheetsteer.model._generated` at random states.

Units: mm, s, rad (the model's).
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import sympy as sp

from sheetsteer.model import symbolic as sym

#: SymPy function name -> CasADi function, for ``sympy.lambdify``
_CASADI_FUNCTIONS = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "sqrt": ca.sqrt, "Abs": ca.fabs,
    "exp": ca.exp, "log": ca.log, "atan2": ca.atan2, "sign": ca.sign,
}


def to_casadi(args: tuple[sp.Symbol, ...], exprs: sp.Matrix | list[sp.Expr],
              values: list[ca.SX]) -> ca.SX:
    """Evaluate SymPy expressions on CasADi symbols.

    Parameters
    ----------
    args : tuple of sympy.Symbol
        The free symbols of ``exprs``, in the order of ``values``.
    exprs : sympy.Matrix or list of sympy.Expr
        Expressions to translate (a matrix is read row-major).
    values : list of casadi.SX
        One scalar CasADi expression per symbol of ``args``.

    Returns
    -------
    casadi.SX
        Column of the translated expressions.

    Raises
    ------
    ValueError
        If an expression uses a function the translator does not know.
    """
    flat = list(exprs)
    known = set(_CASADI_FUNCTIONS) | {"Pow", "Mul", "Add"}
    for e in flat:
        for f in e.atoms(sp.Function):
            if type(f).__name__ not in known:
                raise ValueError(f"no CasADi translation for SymPy function {type(f).__name__}")
    fn = sp.lambdify(args, flat, modules=[_CASADI_FUNCTIONS])
    return ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in fn(*values)])


@cache
def plant_rhs() -> ca.Function:
    """``rhs(x, u, r, b) -> x_dot``: the plant f(x) + B(x) u of eqs. (29)-(33).

    x is the 9-state :data:`sheetsteer.model.symbolic.STATE`, u the 4 inputs
    (theta1_ddot [rad/s^2], theta2_ddot [rad/s^2], phi1_dot [rad/s],
    phi2_dot [rad/s]), r and b [mm] the wheel radius and half nip spacing.
    """
    f, B = sym.drift_and_input_matrix()
    xs = ca.SX.sym("x", len(sym.STATE))
    us = ca.SX.sym("u", len(sym.INPUT))
    r, b = ca.SX.sym("r"), ca.SX.sym("b")
    expr = f + B * sp.Matrix(sym.INPUT)
    args = (*sym.STATE, *sym.INPUT, sym.r, sym.b)
    values = [xs[i] for i in range(xs.numel())] + [us[i] for i in range(us.numel())] + [r, b]
    return ca.Function("plant_rhs", [xs, us, r, b], [to_casadi(args, expr, values)],
                       ["x", "u", "r", "b"], ["x_dot"])


@cache
def constraint_error() -> ca.Function:
    """``delta(x, r, b)`` [mm/s] of eq. (23), the no-slip residual (0 without slip)."""
    xs = ca.SX.sym("x", len(sym.STATE))
    r, b = ca.SX.sym("r"), ca.SX.sym("b")
    args = (*sym.STATE, sym.r, sym.b)
    values = [xs[i] for i in range(xs.numel())] + [r, b]
    out = to_casadi(args, [sym.constraint_error()], values)
    return ca.Function("constraint_error", [xs, r, b], [out], ["x", "r", "b"], ["delta"])


@cache
def input_integrator_rows() -> tuple[int, ...]:
    """State indices whose derivative depends on the inputs only (no state).

    Under an input held over an interval these states are exactly linear in
    time; the planner propagates them in closed form instead of collocating
    them.  Read off the symbolic model (here: theta1_dot, theta2_dot, phi1,
    phi2).
    """
    f, B = sym.drift_and_input_matrix()
    expr = f + B * sp.Matrix(sym.INPUT)
    states = set(sym.STATE)
    return tuple(i for i, e in enumerate(expr)
                 if not (e.free_symbols & states) and e.free_symbols)
