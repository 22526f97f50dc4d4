"""Translate the plain-float ``@jitable`` kernels to C99, from their own source.

The control laws, references, guards and plant kernels are written once, as
plain-float Python that numba compiles unchanged (:mod:`sheetsteer.jit`).  This
module reads that very source (``inspect.getsource`` + :mod:`ast`) and prints
it as C, so the C controller is not a second, hand-typed copy of any law:
change a kernel and the next export follows it (``tests/test_export_c.py``
rebuilds and replays it).  The generated model functions it calls
(``gen.*``) are printed from the SymPy model by SymPy's C printer
(:mod:`sheetsteer.export.csource`).

The subset is the one the kernels use: float arithmetic, comparisons, ``if``,
``for`` over ``range`` or a tuple of constants, tuples of floats (C structs
``ss_vN`` returned by value), small arrays (``np.empty``/``np.zeros``, a
reshaped model matrix), ``np.linalg.solve`` (a C template with partial
pivoting), ``min``/``max``/``abs``/``int``/``round``/``math.*``, ``%`` (Python's
floored modulo, ``ss_pymod``), chained comparisons, module constants and
IntEnum members (folded to literals), and arrays of a known length
(:func:`arr`: ``a.shape[0]`` folds to it, a local may name one, e.g. a row
of a :func:`rows` array: ``y = hist[k]``).  ``raise`` returns a NaN result: the
sampled controller treats a non-finite command as a singular law and holds
the last command, exactly as :class:`sheetsteer.hybrid.Controller` does for
an exception.  Anything else is refused with a message naming the kernel and
the line, so an unsupported construct cannot be translated wrongly.

Types: every number is a C ``double`` (loop counters ``long``); a parameter
named ``p`` is the packed parameter vector (``const ss_packed *``, read with
``ss_p``); other array parameters are ``double *`` (``const double *`` for one typed
``CARR``: a read-only table, which a kernel may read but not write).
"""

from __future__ import annotations

import ast
import builtins
import inspect
import math
import textwrap
from enum import IntEnum
from types import FunctionType

import numpy as np

from sheetsteer.export.cfunction import (  # the translator's types (re-exported)
    ARR,
    CARR,
    HELPERS,
    PK,
    VOID,
    B,
    CFunction,
    D,
    L,
    StructType,
    TranslationError,
    TupleType,
    _grid,
    _known_len,
    _row_len,
    arr,
    ctype,
    grid,
    helper_source,
    mat,
    rows,
    size,
    struct_type,
    vec,
)
from sheetsteer.model import _generated as gen

#: C names a Python local must not take
_RESERVED = {
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
    "union", "unsigned", "void", "volatile", "while", "sin", "cos", "tan", "sqrt", "fabs",
    "floor", "pow", "exp", "log", "fmin", "fmax", "copysign", "trunc", "isfinite", "y0", "y1",
    "j0", "j1", "jn", "yn", "NAN", "INFINITY", "rint", "fmod",
    "atan2", "asin", "acos", "atan", "round",
}
#: math functions with a C99 <math.h> twin of the same meaning
_MATH = {"sin": "sin", "cos": "cos", "tan": "tan", "sqrt": "sqrt", "floor": "floor",
         "ceil": "ceil", "exp": "exp", "log": "log", "atan2": "atan2", "asin": "asin",
         "acos": "acos", "atan": "atan", "copysign": "copysign", "isfinite": "isfinite",
         "fabs": "fabs", "hypot": "hypot"}
_PI = repr(math.pi)
_MATH["isnan"] = "isnan"
#: the bit operators (on the small non-negative integers the kernels keep as bit sets)
_BITOPS = {ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.LShift: "<<",
           ast.RShift: ">>"}


def _bitop(op: ast.operator, a: str, b: str) -> str:
    """a OP b on the integers the doubles a, b hold (exact below 2^53), as a double."""
    return f"((double)((long)({a}) {_BITOPS[type(op)]} (long)({b})))"



def _fold(node: ast.AST, glb: dict, local=frozenset(), env=None):
    """The value of a constant expression over module constants (None if not constant).

    ``local`` names the function's variables, which shadow module constants; ``env``
    (node -> value or None), where given, folds what the function itself knows first
    (an array's shape, a local bound once to a constant).
    """
    if env is not None:
        v = env(node)
        if v is not None:
            return v
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return node.value
    if isinstance(node, ast.Name):
        if node.id in local:
            return None
        v = glb.get(node.id)
        return v if isinstance(v, (int, float)) and not isinstance(v, bool) else None
    if isinstance(node, ast.Attribute):
        base = _fold_obj(node.value, glb)
        if base is None:
            return None
        v = getattr(base, node.attr, None)
        if isinstance(v, IntEnum):
            return int(v)
        return v if isinstance(v, (int, float)) and not isinstance(v, bool) else None
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult)):
        a, b = _fold(node.left, glb, local, env), _fold(node.right, glb, local, env)
        if a is None or b is None:
            return None
        return {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}[type(node.op)]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        a = _fold(node.operand, glb, local, env)
        return None if a is None else -a
    return None


def _fold_obj(node: ast.AST, glb: dict):
    if isinstance(node, ast.Name):
        return glb.get(node.id)
    if isinstance(node, ast.Attribute):
        base = _fold_obj(node.value, glb)
        return None if base is None else getattr(base, node.attr, None)
    return None


def _literal(v) -> str:
    if isinstance(v, int):
        return f"{v}.0"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    if math.isnan(v):
        return "NAN"
    text = repr(float(v))
    return text if ("." in text or "e" in text) else text + ".0"


class Translator:
    """Translates kernels on demand, callees first; ``functions`` in emission order."""

    def __init__(self, prefix: str = "ss_k_", model_prefix: str = "ss_gen_") -> None:
        self.prefix = prefix
        #: the C name of a generated model function ``gen.f`` is ``model_prefix + "f"``:
        #: ``ss_gen_`` those of sheetsteer_model.c; another prefix names copies the caller
        #: prints into its own file (:func:`sheetsteer.export.csource.model_function`'s
        #: ``static``), which the compiler may inline into the translated loops
        self.model_prefix = model_prefix
        self.functions: list[CFunction] = []
        self._done: dict[int, CFunction] = {}
        self.model_calls: set[str] = set()
        self.vector_sizes: set[int] = set()
        #: names of :data:`HELPERS` the translations call
        self.helpers: set[str] = set()
        #: the struct types of the translations' NamedTuple values and their mixed tuples,
        #: in the order their typedefs must come (:meth:`typedefs`)
        self.structs: list[StructType] = []
        self.tuple_types: list[TupleType] = []

    def typedefs(self) -> str:
        """The C typedefs of the structs and mixed tuples the translations use (after the
        ``ss_vN`` vector types, which they may hold)."""
        return "".join(t.typedef() for t in self.tuple_types + self.structs)

    def register_struct(self, st: StructType) -> None:
        """Emit ``st``'s typedef (and its nested structs'); two layouts of one name are
        refused."""
        for u in st.nested():
            for old in self.structs:
                if old.name == u.name and old.typedef() != u.typedef():
                    raise TranslationError(f"struct {u.name} with two layouts: "
                                           f"{old.fields} and {u.fields}")
            if all(old.name != u.name for old in self.structs):
                self.structs.append(u)

    # -- functions -------------------------------------------------------------------
    def function(self, fn: FunctionType, arg_types: list) -> CFunction:
        """The translation of ``fn`` for these argument types (translated once)."""
        key = id(fn)
        if key in self._done:
            f = self._done[key]
            if [t for _, t in f.params] != list(arg_types):
                raise TranslationError(f"{fn.__name__} is called with argument types "
                                       f"{arg_types}, earlier {[t for _, t in f.params]}")
            return f
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
        fdef = tree.body[0]
        if not isinstance(fdef, ast.FunctionDef):
            raise TranslationError(f"{fn.__name__}: not a plain function")
        names = [a.arg for a in fdef.args.args]
        if len(names) != len(arg_types):
            raise TranslationError(f"{fn.__name__}: {len(arg_types)} arguments for {names}")
        params = [(self._cname(n), t) for n, t in zip(names, arg_types, strict=True)]
        cf = CFunction(fn, self.prefix + fn.__name__.lstrip("_"), params)
        self._done[key] = cf  # no recursion in the kernels; set early for the check above
        for t in arg_types:
            if isinstance(t, StructType):
                self.register_struct(t)
        body = _Body(self, fn, cf, dict(zip(names, arg_types, strict=True)))
        body.once = _bound_once(fdef, names)
        body.block(fdef.body, 1)
        if cf.ret is None:
            cf.ret = VOID
        raises = any("@RAISE@" in ln for ln in body.out)
        if _known_len(cf.ret) is not None or isinstance(cf.ret, TupleType):
            if raises:  # no NaN of a pointer or a mixed tuple
                raise TranslationError(f"{fn.__name__}: raise in a function returning {cf.ret}")
            nan = ""
        else:
            nan = {D: "NAN", VOID: ""}.get(cf.ret) or f"ss_nan_v{size(cf.ret)}()"
        if cf.ret not in (D, VOID) and not isinstance(cf.ret, (tuple, TupleType)) \
                and _known_len(cf.ret) is None:
            raise TranslationError(f"{fn.__name__}: unsupported return type {cf.ret}")
        if isinstance(cf.ret, tuple):
            self.vector_sizes.add(size(cf.ret))
        decls = [_declaration(self._cname(n), t) for n, t in body.locals.items()]
        uses = ([f"    (void){n};" for n, _ in params]
                + [f"    (void){self._cname(n)};" for n in body.locals])
        ret = f"return {nan};".replace("return ;", "return;")
        cf.lines = decls + uses + [ln.replace("@RAISE@", ret) for ln in body.out]
        self.functions.append(cf)
        return cf

    @staticmethod
    def _cname(name: str) -> str:
        return name + "_" if name in _RESERVED else name


def _shape(t):
    """The shape of an array type of known extent (None otherwise)."""
    if _known_len(t) is not None:
        return (_known_len(t),)
    if _grid(t) is not None:
        return _grid(t)[:2]
    return None


def _bound_once(fdef: ast.FunctionDef, params) -> set:
    """The local names the function binds exactly once, by a plain ``name = ...``: the ones
    a constant value (an array's shape) may fold into (:meth:`_Body.fold`)."""
    count: dict[str, int] = {}
    plain: set = set()

    def bump(t, is_plain):
        if isinstance(t, ast.Name):
            count[t.id] = count.get(t.id, 0) + 1
            if is_plain:
                plain.add(t.id)
        elif isinstance(t, (ast.Tuple, ast.List)):
            for e in t.elts:
                bump(e, False)

    for node in ast.walk(fdef):
        if isinstance(node, ast.Assign):
            for t in node.targets:
                bump(t, len(node.targets) == 1)
        elif isinstance(node, (ast.AugAssign, ast.For)):
            bump(node.target, False)
    return {n for n, c in count.items() if c == 1 and n in plain and n not in params}


def _declaration(name: str, t) -> str:
    """A local's C declaration (a struct or mixed tuple is assigned before it is read)."""
    if isinstance(t, (StructType, TupleType)):
        return f"    {t.cname} {name};"
    return f"    {ctype(t)} {name} = {_zero(t)};"


def _zero(t) -> str:
    if t in (D,):
        return "0.0"
    if _known_len(t) is not None or _grid(t) is not None:
        return "0"
    if t in (L, B):
        return "0"
    return "{{0.0}}"


class _Body:
    """The statements of one function."""

    def __init__(self, tr: Translator, fn: FunctionType, cf: CFunction, types: dict) -> None:
        self.tr, self.fn, self.cf = tr, fn, cf
        self.glb = fn.__globals__
        self.args = dict(types)
        code = fn.__code__
        #: every name the function binds (arguments and locals) shadows a module constant
        self.bound = frozenset(code.co_varnames)
        self.locals: dict[str, object] = {}
        self.out: list[str] = []
        self.tmp = 0
        #: locals bound once (:func:`_bound_once`) and those of them bound to an integer
        #: constant (folded where they are read)
        self.once: set = set()
        self.consts: dict[str, int] = {}

    def fold(self, node: ast.AST):
        """:func:`_fold` with what this function knows: array shapes and its constants."""
        return _fold(node, self.glb, self.bound, self._env)

    def _env(self, node: ast.AST):
        if isinstance(node, ast.Name):
            return self.consts.get(node.id)
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) \
                and node.value.attr == "shape":
            try:
                t = self.expr(node.value.value)[1]
            except TranslationError:
                return None
            axis = _fold(node.slice, self.glb, self.bound)
            shape = _shape(t)
            if shape is not None and isinstance(axis, int) and 0 <= axis < len(shape):
                return shape[axis]
        return None

    def fail(self, node: ast.AST, what: str) -> TranslationError:
        line = self.fn.__code__.co_firstlineno + getattr(node, "lineno", 1) - 1
        return TranslationError(f"{self.fn.__module__}.{self.fn.__name__} (line {line}): {what}")

    def type_of(self, name: str):
        if name in self.args:
            return self.args[name]
        return self.locals.get(name)

    def new_tmp(self, t) -> str:
        self.tmp += 1
        name = f"tmp_{self.tmp}"
        self.locals[name] = t
        return name

    def bind(self, node: ast.AST, name: str, t) -> str:
        c = Translator._cname(name)
        old = self.type_of(name)
        if old is None:
            self.locals[name] = t
        elif old != t and {old, t} <= {D, B} and name in self.locals:
            self.locals[name] = D  # a truth value and a kernel's (0.0/1.0) one: a double
        elif old != t and not ({old, t} <= {D, L}):
            raise self.fail(node, f"{name} changes type ({old} -> {t})")
        return c

    # -- statements ------------------------------------------------------------------
    def block(self, stmts: list, depth: int) -> None:
        for s in stmts:
            self.stmt(s, depth)

    def emit(self, depth: int, text: str) -> None:
        self.out.append("    " * depth + text)

    def stmt(self, s: ast.stmt, depth: int) -> None:
        if isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant):
            return  # docstring
        if isinstance(s, ast.Pass):
            return
        if isinstance(s, ast.Expr) and isinstance(s.value, ast.Call):
            code, _ = self.expr(s.value)
            self.emit(depth, f"{code};")
            return
        if isinstance(s, ast.Return):
            if s.value is None:  # the end of a function that returns nothing
                if self.cf.ret not in (None, VOID):
                    raise self.fail(s, f"bare return, earlier {self.cf.ret}")
                self.cf.ret = VOID
                self.emit(depth, "return;")
                return
            code, t = self.expr(s.value)
            if t == B:
                t, code = D, f"(double)({code})"
            if t == L:
                t, code = D, f"(double)({code})"
            if self.cf.ret is None:
                self.cf.ret = t
            elif self.cf.ret != t:
                raise self.fail(s, f"returns {t}, earlier {self.cf.ret}")
            self.emit(depth, f"return {code};")
            return
        if isinstance(s, ast.Raise):
            self.emit(depth, "@RAISE@")
            return
        if isinstance(s, (ast.Break, ast.Continue)):  # C's, in C's loops of the same nesting
            self.emit(depth, "break;" if isinstance(s, ast.Break) else "continue;")
            return
        if isinstance(s, ast.If):
            cond, _ = self.expr(s.test)
            self.emit(depth, f"if ({cond}) {{")
            self.block(s.body, depth + 1)
            if s.orelse:
                self.emit(depth, "} else {")
                self.block(s.orelse, depth + 1)
            self.emit(depth, "}")
            return
        if isinstance(s, ast.For):
            self.loop(s, depth)
            return
        if isinstance(s, ast.AugAssign) and type(s.op) in _BITOPS:
            target, _ = self.lvalue(s.target)
            code, _ = self.expr(s.value)
            self.emit(depth, f"{target} = {_bitop(s.op, target, code)};")
            return
        if isinstance(s, ast.AugAssign):
            op = self.binop(s.op, s)
            target, tt = self.lvalue(s.target)
            code, _ = self.expr(s.value)
            self.emit(depth, f"{target} = ({target} {op} ({code}));")
            return
        if isinstance(s, ast.Assign):
            if len(s.targets) != 1:
                self.chained(s, depth)
                return
            self.assign(s.targets[0], s.value, depth, s)
            return
        raise self.fail(s, f"unsupported statement {type(s).__name__}")

    def loop(self, s: ast.For, depth: int) -> None:
        if not isinstance(s.target, ast.Name) or s.orelse:
            raise self.fail(s, "for loops take one name and no else")
        it = s.iter
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            bounds = [self.expr(a)[0] for a in it.args]
            lo, hi = ("0", bounds[0]) if len(bounds) == 1 else (bounds[0], bounds[1])
            if len(bounds) > 2:
                raise self.fail(s, "range with a step")
            var = self.bind(s, s.target.id, L)
            self.emit(depth, f"for ({var} = (long)({lo}); {var} < (long)({hi}); ++{var}) {{")
            self.block(s.body, depth + 1)
            self.emit(depth, "}")
            return
        if isinstance(it, ast.Tuple):
            values = [self.fold(e) for e in it.elts]
            if any(v is None or not isinstance(v, int) for v in values):
                raise self.fail(s, "for over a tuple of integer constants only")
            var = self.bind(s, s.target.id, L)
            arr = self.new_tmp(vec(len(values)))
            self.tr.vector_sizes.add(len(values))
            idx = self.new_tmp(L)
            for k, v in enumerate(values):
                self.emit(depth, f"{arr}.v[{k}] = {v}.0;")
            self.emit(depth, f"for ({idx} = 0; {idx} < {len(values)}; ++{idx}) {{")
            self.emit(depth + 1, f"{var} = (long){arr}.v[{idx}];")
            self.block(s.body, depth + 1)
            self.emit(depth, "}")
            return
        raise self.fail(s, "for over range(...) or a constant tuple only")

    def chained(self, s: ast.Assign, depth: int) -> None:
        """a = b[i] = value: the value once, then each target from left to right."""
        if not all(isinstance(t, (ast.Name, ast.Subscript)) for t in s.targets):
            raise self.fail(s, "chained assignment to a tuple")
        code, t = self.expr(s.value)
        if t not in (D, L, B):
            raise self.fail(s, "chained assignment of an array or a struct")
        if self.fold(s.value) is None:
            tmp = self.new_tmp(t)
            self.emit(depth, f"{tmp} = {code};")
            code = tmp
        for tgt in s.targets:
            self._store(tgt, code, t, depth, s)

    def assign(self, target: ast.expr, value: ast.expr, depth: int, node: ast.stmt) -> None:
        if isinstance(target, ast.Name):
            code, t = self.expr(value)
            if t in (ARR, CARR) or _row_len(t) is not None:
                raise self.fail(node, "aliasing an array of unknown length")
            var = self.bind(node, target.id, t)
            self.emit(depth, f"{var} = {code};")
            v = self.fold(value)
            if target.id in self.once and isinstance(v, int) and not isinstance(v, bool):
                self.consts[target.id] = v
            return
        if isinstance(target, ast.Subscript):
            lv, _ = self.lvalue(target)
            code, _ = self.expr(value)
            self.emit(depth, f"{lv} = {code};")
            return
        if isinstance(target, ast.Tuple):
            n = len(target.elts)
            if isinstance(value, ast.Tuple):
                if len(value.elts) != n:
                    raise self.fail(node, "tuple assignment of unequal lengths")
                parts = [self.expr(v) for v in value.elts]
                temps = []
                for code, t in parts:  # Python evaluates the whole right side first
                    tmp = self.new_tmp(t)
                    self.emit(depth, f"{tmp} = {code};")
                    temps.append((tmp, t))
                for tgt, (tmp, t) in zip(target.elts, temps, strict=True):
                    self._store(tgt, tmp, t, depth, node)
                return
            code, t = self.expr(value)
            if isinstance(t, TupleType) and len(t.items) == n:
                tmp = self.new_tmp(t)
                self.emit(depth, f"{tmp} = {code};")
                for k, tgt in enumerate(target.elts):
                    self._store(tgt, f"{tmp}.f{k}", t.items[k], depth, node)
                return
            if not (isinstance(t, tuple) and size(t) == n):
                raise self.fail(node, f"unpacking {n} names from {t}")
            tmp = self.new_tmp(t)
            self.emit(depth, f"{tmp} = {code};")
            for k, tgt in enumerate(target.elts):
                self._store(tgt, f"{tmp}.v[{k}]", D, depth, node)
            return
        raise self.fail(node, f"unsupported assignment target {type(target).__name__}")

    def _store(self, tgt, code, t, depth, node) -> None:
        if isinstance(tgt, ast.Name):
            var = self.bind(node, tgt.id, t)
            self.emit(depth, f"{var} = {code};")
        elif isinstance(tgt, ast.Subscript):
            lv, _ = self.lvalue(tgt)
            self.emit(depth, f"{lv} = {code};")
        else:
            raise self.fail(node, "nested tuple targets")

    def name(self, node: ast.Name) -> tuple[str, object]:
        """A variable's C name and type."""
        t = self.type_of(node.id)
        if t is None:
            raise self.fail(node, f"{node.id} used before assignment")
        if isinstance(t, StructType) and node.id in self.args:  # passed by pointer
            return f"(*{Translator._cname(node.id)})", t
        return Translator._cname(node.id), t

    def lvalue(self, target: ast.expr) -> tuple[str, object]:
        if isinstance(target, ast.Name):
            return self.name(target)
        if isinstance(target, ast.Subscript):
            return self.subscript(target, store=True)
        raise self.fail(target, "unsupported assignment target")

    # -- expressions -----------------------------------------------------------------
    def index(self, node: ast.expr) -> str:
        v = self.fold(node)
        if isinstance(v, int):
            return str(v)
        if v is not None:
            raise self.fail(node, f"non-integer constant index {v!r}")
        code, _ = self.expr(node)
        return f"(long)({code})"

    def subscript(self, node: ast.Subscript, store: bool = False) -> tuple[str, object]:
        sl = node.slice
        if isinstance(node.value, ast.Attribute) and node.value.attr == "shape" and not store:
            t_arr = self.expr(node.value.value)[1]
            if _row_len(t_arr) is not None and self.fold(sl) == 1:
                return str(_row_len(t_arr)), L  # a block's row length
            n = _known_len(t_arr)
            if n is None or self.fold(sl) != 0:
                raise self.fail(node, "shape[0] of an array of unknown length")
            return str(n), L
        if isinstance(node.value, ast.Subscript) and not isinstance(node.value.slice,
                                                                    (ast.Slice, ast.Tuple)):
            inner, ti = self.expr(node.value.value)  # m[i][j] of a constant matrix
            if isinstance(ti, tuple) and ti[0] == "m" and not store:
                i, j = self.index(node.value.slice), self.index(sl)
                return f"{inner}.v[({i}) * {ti[2]} + ({j})]", D
        base, t = self.expr(node.value)
        if _grid(t) is not None or (isinstance(sl, ast.Slice)
                                    and (t == ARR or _known_len(t) is not None)):
            return self.block_subscript(node, base, t, store)
        if isinstance(sl, ast.Slice):
            raise self.fail(node, "slices")
        if _row_len(t) is not None and isinstance(sl, ast.Tuple) and len(sl.elts) == 2:
            i, j = (self.index(e) for e in sl.elts)  # one element of a row-major block
            return f"{base}[({i}) * {_row_len(t)} + ({j})]", D
        if _row_len(t) is not None:
            if store:
                raise self.fail(node, "assigning a row")
            return f"({base} + ({self.index(sl)}) * {_row_len(t)})", arr(_row_len(t))
        if t == PK:
            if store:
                raise self.fail(node, "writing the packed parameters")
            return f"ss_p({base}, {self.index(sl)})", D
        if t == CARR:
            if store:
                raise self.fail(node, "writing a read-only array")
            return f"{base}[{self.index(sl)}]", D
        if t == ARR or _known_len(t) is not None:
            return f"{base}[{self.index(sl)}]", D
        if isinstance(t, tuple) and t[0] == "m" and isinstance(sl, ast.Tuple):
            i, j = (self.index(e) for e in sl.elts)
            return f"{base}.v[({i}) * {t[2]} + ({j})]", D
        if isinstance(t, tuple):
            return f"{base}.v[{self.index(sl)}]", D
        raise self.fail(node, f"indexing a {t}")

    def bounds(self, node: ast.AST, sl: ast.Slice, n: int | None) -> tuple[int, int]:
        """The constant (lo, hi) of a slice of an axis of extent n (None: unknown)."""
        if sl.step is not None:
            raise self.fail(node, "a slice with a step")
        lo = 0 if sl.lower is None else self.fold(sl.lower)
        hi = n if sl.upper is None else self.fold(sl.upper)
        if not (isinstance(lo, int) and isinstance(hi, int)):
            raise self.fail(node, "a slice of non-constant bounds")
        if n is not None and not 0 <= lo <= hi <= n:
            raise self.fail(node, f"a slice {lo}:{hi} of an axis of {n}")
        return lo, hi

    def block_subscript(self, node: ast.Subscript, base: str, t, store: bool):
        """An element, row, slice or sub-block of a 1-D array or a :func:`grid`: rows and
        blocks are pointers into it (numpy's views), with their shape in the type."""
        sl = node.slice
        g = _grid(t)
        if g is None:  # a slice of a 1-D array
            lo, hi = self.bounds(node, sl, _known_len(t))
            return f"({base} + {lo})", arr(hi - lo)
        r, c, st = g
        parts = sl.elts if isinstance(sl, ast.Tuple) else [sl]
        if len(parts) > 2:
            raise self.fail(node, "indexing a 2-D array with more than two indices")
        if len(parts) == 1:
            parts = [parts[0], ast.Slice(None, None, None)]
        ri, ci = parts
        if not isinstance(ri, ast.Slice) and not isinstance(ci, ast.Slice):
            return f"{base}[({self.index(ri)}) * {st} + ({self.index(ci)})]", D
        if store:
            raise self.fail(node, "assigning a row or a block")
        clo, chi = (0, c) if not isinstance(ci, ast.Slice) else self.bounds(node, ci, c)
        if not isinstance(ci, ast.Slice):
            raise self.fail(node, "a column of a 2-D array")
        if not isinstance(ri, ast.Slice):  # a row (or part of one)
            return f"({base} + ({self.index(ri)}) * {st} + {clo})", arr(chi - clo)
        rlo, rhi = self.bounds(node, ri, r)
        return f"({base} + {rlo * st + clo})", grid(rhi - rlo, chi - clo, st)

    def binop(self, op: ast.operator, node) -> str:
        ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Mod: "%"}
        if type(op) not in ops:
            raise self.fail(node, f"operator {type(op).__name__}")
        return ops[type(op)]

    def expr(self, node: ast.expr) -> tuple[str, object]:
        v = self.fold(node)
        if v is not None:
            return _literal(v), D
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return ("1" if node.value else "0"), B
            raise self.fail(node, f"constant {node.value!r}")
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.Attribute) and self.is_value(node.value):
            code, t = self.expr(node.value)  # a struct's field
            if not isinstance(t, StructType):
                raise self.fail(node, f"attribute {ast.unparse(node)} of a {t}")
            ft = t.field(node.attr)
            if ft is None:
                raise self.fail(node, f"{t.name} has no field {node.attr}")
            return f"{code}.{node.attr}", ft
        if isinstance(node, ast.Attribute):
            obj = _fold_obj(node, self.glb)
            if obj is math.pi:
                return _PI, D
            if obj == math.inf:
                return "INFINITY", D
            raise self.fail(node, f"attribute {ast.unparse(node)}")
        if isinstance(node, ast.Subscript):
            return self.subscript(node)
        if isinstance(node, ast.BinOp):
            if isinstance(node.op, ast.Pow):
                a, _ = self.expr(node.left)
                b, _ = self.expr(node.right)
                return f"pow({a}, {b})", D
            a, ta = self.expr(node.left)
            b, tb = self.expr(node.right)
            if ta not in (D, L) or tb not in (D, L):
                raise self.fail(node, "arithmetic on arrays")
            if type(node.op) in _BITOPS:
                return _bitop(node.op, a, b), D
            op = self.binop(node.op, node)
            if op == "%":  # Python's floored modulo, on doubles
                self.tr.helpers.add("ss_pymod")
                return f"ss_pymod({a}, {b})", D
            if op == "/":
                return f"((double)({a}) / ({b}))", D
            return f"({a} {op} {b})", (L if ta == tb == L else D)
        if isinstance(node, ast.UnaryOp):
            a, t = self.expr(node.operand)
            if isinstance(node.op, ast.USub):
                return f"(-{a})", t
            if isinstance(node.op, ast.Not):
                return f"(!{a})", B
            raise self.fail(node, "unary operator")
        if isinstance(node, ast.Compare):  # a < b < c: (a < b && b < c), b side-effect free
            ops = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==",
                   ast.NotEq: "!="}
            terms = [self.expr(node.left)[0]] + [self.expr(c)[0] for c in node.comparators]
            parts = [f"({terms[k]} {ops[type(o)]} {terms[k + 1]})"
                     for k, o in enumerate(node.ops)]
            return (parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")"), B
        if isinstance(node, ast.BoolOp):
            op = " && " if isinstance(node.op, ast.And) else " || "
            return "(" + op.join(self.expr(v)[0] for v in node.values) + ")", B
        if isinstance(node, ast.IfExp):
            c, _ = self.expr(node.test)
            a, ta = self.expr(node.body)
            b, tb = self.expr(node.orelse)
            if ta != tb and not {ta, tb} <= {D, L}:
                raise self.fail(node, "conditional of two types")
            return f"({c} ? {a} : {b})", ta
        if isinstance(node, ast.Tuple) and node.elts \
                and all(isinstance(e, ast.Tuple) for e in node.elts):
            return self.matrix_literal(node)
        if isinstance(node, ast.Tuple):
            parts = [self.expr(e) for e in node.elts]
            if all(t in (D, L, B) or isinstance(t, tuple) for _, t in parts) \
                    and any(isinstance(t, tuple) for _, t in parts):
                return self.mixed_tuple(parts)
            if any(t not in (D, L, B) for _, t in parts):
                raise self.fail(node, "tuples of arrays")
            n = len(parts)
            self.tr.vector_sizes.add(n)
            return f"ss_v{n}_make({', '.join(c for c, _ in parts)})", vec(n)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(node, f"unsupported expression {type(node).__name__}")

    def is_value(self, node: ast.expr) -> bool:
        """The expression is rooted in a variable of the function (not a module)."""
        while isinstance(node, (ast.Attribute, ast.Subscript)):
            node = node.value
        return isinstance(node, ast.Name) and self.type_of(node.id) is not None

    def matrix_literal(self, node: ast.Tuple) -> tuple[str, object]:
        """((a, b), (c, d)): a constant-shape matrix (row-major ``ss_v{r*c}``)."""
        rows_ = [[self.expr(e) for e in row.elts] for row in node.elts]
        n_c = len(rows_[0])
        if any(len(r) != n_c for r in rows_) or any(t not in (D, L, B) for r in rows_
                                                     for _, t in r):
            raise self.fail(node, "a nested tuple that is not a matrix of numbers")
        n = len(rows_) * n_c
        self.tr.vector_sizes.add(n)
        return f"ss_v{n}_make({', '.join(c for r in rows_ for c, _ in r)})", mat(len(rows_), n_c)

    def mixed_tuple(self, parts) -> tuple[str, object]:
        """A tuple of numbers and vectors: a :class:`TupleType` struct, by value."""
        tt = TupleType(tuple(D if t in (L, B) else t for _, t in parts))
        for t in tt.items:
            if isinstance(t, tuple):
                self.tr.vector_sizes.add(size(t))
        if tt not in self.tr.tuple_types:
            self.tr.tuple_types.append(tt)
        return f"(({tt.cname}){{{', '.join(c for c, _ in parts)}}})", tt

    def construct(self, node: ast.Call, cls) -> tuple[str, object]:
        """NamedTuple(a, b, ...) of arrays and numbers: a struct value (its fields'
        pointers alias the arrays, as the NamedTuple's fields do)."""
        if len(node.args) != len(cls._fields):
            raise self.fail(node, f"{cls.__name__} of {len(node.args)} fields")
        fields, codes = [], []
        for f, a in zip(cls._fields, node.args, strict=True):
            code, t = self.expr(a)
            if t == D or t in (L, B):
                fields.append((f, D, f"double {f};"))
            elif _known_len(t) is not None:
                fields.append((f, t, f"double *{f}; /* [{_known_len(t)}] */"))
            elif _grid(t) is not None and _grid(t)[1] == _grid(t)[2]:
                r, c, _ = _grid(t)
                fields.append((f, t, f"double *{f}; /* [{r}][{c}] */"))
            else:
                raise self.fail(node, f"{cls.__name__}.{f} of a {t}")
            codes.append(code)
        st = StructType(cls.__name__, tuple(fields))
        self.tr.register_struct(st)
        return f"(({st.cname}){{{', '.join(codes)}}})", st

    def call(self, node: ast.Call) -> tuple[str, object]:
        if node.keywords:
            raise self.fail(node, "keyword arguments")
        f = node.func
        # x.copy(), np.array(gen.f(...)).reshape((r, c))
        if isinstance(f, ast.Attribute) and f.attr == "reshape":
            inner = f.value
            if not (isinstance(inner, ast.Call) and _fold_obj(inner.func, self.glb) is np.array):
                raise self.fail(node, "reshape of np.array(...) only")
            code, t = self.expr(inner.args[0])
            shape = [self.fold(e) for e in node.args[0].elts]
            if not isinstance(t, tuple) or size(t) != shape[0] * shape[1]:
                raise self.fail(node, "reshape to another size")
            return code, mat(shape[0], shape[1])
        obj = _fold_obj(f, self.glb)
        args = node.args
        if obj is None and isinstance(f, ast.Name) and f.id in ("min", "max", "abs", "int",
                                                                "float", "round"):
            obj = getattr(builtins, f.id)
        if obj in (min, max):
            codes = [self.expr(a)[0] for a in args]
            if len(codes) < 2:
                raise self.fail(node, f"{obj.__name__} of one argument")
            fn = "ss_min" if obj is min else "ss_max"
            acc = codes[0]
            for c in codes[1:]:
                acc = f"{fn}({acc}, {c})"
            return acc, D
        if obj is abs or obj is np.abs:
            return f"fabs({self.expr(args[0])[0]})", D
        if obj is int:
            return f"trunc({self.expr(args[0])[0]})", D
        if obj is round:  # one argument: half to even, as rint in the default rounding mode
            if len(args) != 1:
                raise self.fail(node, "round with ndigits")
            return f"rint({self.expr(args[0])[0]})", D
        if obj is float:
            return f"(double)({self.expr(args[0])[0]})", D
        if obj is math.degrees:
            return f"(({self.expr(args[0])[0]}) * (180.0 / {_PI}))", D
        if obj is math.radians:
            return f"(({self.expr(args[0])[0]}) * ({_PI} / 180.0))", D
        if obj in (np.empty, np.zeros):
            shape = args[0]
            if isinstance(shape, ast.Tuple):
                r, c = (self.fold(e) for e in shape.elts)
                self.tr.vector_sizes.add(r * c)
                return f"ss_v{r * c}_zero()", mat(r, c)
            n = self.fold(shape)
            if not isinstance(n, int):
                raise self.fail(node, "array of a non-constant size")
            self.tr.vector_sizes.add(n)
            return f"ss_v{n}_zero()", vec(n)
        if obj is np.linalg.solve:
            a, ta = self.expr(args[0])
            b, tb = self.expr(args[1])
            if not (isinstance(ta, tuple) and ta[0] == "m" and ta[1] == ta[2]
                    and isinstance(tb, tuple) and size(tb) == ta[1]):
                raise self.fail(node, "solve of a square matrix and a vector")
            n = ta[1]
            self.tr.vector_sizes.update((n, n * n))
            return f"ss_solve{n}({a}, {b})", vec(n)
        if isinstance(obj, type) and issubclass(obj, tuple) and hasattr(obj, "_fields"):
            return self.construct(node, obj)
        if isinstance(obj, (FunctionType,)) or callable(obj):
            name = getattr(obj, "__name__", "")
            mod = getattr(obj, "__module__", "")
            if mod == "math" or obj in (np.sin, np.cos, np.sqrt):
                if name not in _MATH:
                    raise self.fail(node, f"math.{name}")
                return f"{_MATH[name]}({', '.join(self.expr(a)[0] for a in args)})", D
            if mod == gen.__name__:
                rows, cols = gen.SHAPES[name]
                self.tr.model_calls.add(name)
                self.tr.vector_sizes.add(rows * cols)
                codes = [self.expr(a)[0] for a in args]
                return f"{self.tr.model_prefix}{name}({', '.join(codes)})", vec(rows * cols)
            if isinstance(obj, FunctionType) and mod.startswith("sheetsteer."):
                parts = [self.expr(a) for a in args]
                types = [D if t in (L, B) else t for _, t in parts]
                cf = self.tr.function(obj, types)
                codes = [f"&({c})" if isinstance(t, StructType) else c for c, t in parts]
                return f"{cf.name}({', '.join(codes)})", cf.ret
        if isinstance(f, ast.Attribute) and f.attr == "copy":
            raise self.fail(node, "array copies")
        raise self.fail(node, f"call of {ast.unparse(f)}")


__all__ = ["ARR", "CARR", "CFunction", "D", "HELPERS", "PK", "StructType", "TranslationError",
           "Translator", "TupleType", "arr", "ctype", "grid", "helper_source", "mat", "rows",
           "size", "struct_type", "vec"]
