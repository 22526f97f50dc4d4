"""The C types and functions of :mod:`sheetsteer.export.ctranslate`'s translations.

Type tags of the kernels' values (``D`` a double, ``ARR`` a ``double *``, :func:`vec`
an ``ss_vN`` struct ...), their C spelling (:func:`ctype`), the C helpers a
translation may call (templates, :func:`helper_source`) and :class:`CFunction`,
one translated kernel.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path
from types import FunctionType

D = "d"  # double
L = "l"  # long (loop counters, folded integer constants)
B = "b"  # truth value (int in C)
ARR = "arr"  # double * (a state or work array)
CARR = "carr"  # const double * (a read-only table: written to, the C compiler refuses it)
#: C helpers a translation may call: name -> its template (emit them with :func:`helper_source`)
HELPERS = {"ss_pymod": "ss_pymod.c"}
PK = "p"  # the packed parameters
VOID = "void"  # no result (a kernel that writes into its array arguments)


def vec(n: int) -> tuple:
    """The type of an n-vector (struct ss_vN)."""
    return ("v", n)


def arr(n: int) -> str:
    """The type of a double array of n entries (``double *``; ``a.shape[0]`` is n)."""
    return f"arr{n}"


def rows(n: int) -> str:
    """The type of a 2-D array of rows of n doubles, row-major (``double *``); a[k] is arr(n)."""
    return f"rows{n}"


def _known_len(t) -> int | None:
    """n of arr(n) (None for anything else)."""
    if isinstance(t, str) and t.startswith("arr") and t[3:].isdigit():
        return int(t[3:])
    return None


def _row_len(t) -> int | None:
    if isinstance(t, str) and t.startswith("rows") and t[4:].isdigit():
        return int(t[4:])
    return None


def grid(r: int, c: int, stride: int | None = None) -> str:
    """The type of an r x c block of doubles, row-major with ``stride`` doubles from one
    row to the next (c by default; ``double *``): ``a[i, j]`` is ``a[i * stride + j]``,
    ``a.shape`` is (r, c), and constant slices of it are blocks or rows of it."""
    return f"grid{r}x{c}s{c if stride is None else stride}"


def _grid(t) -> tuple[int, int, int] | None:
    """(r, c, stride) of a :func:`grid` type (None for anything else)."""
    if not (isinstance(t, str) and t.startswith("grid")):
        return None
    r, rest = t[4:].split("x")
    c, st = rest.split("s")
    return int(r), int(c), int(st)


@dataclass(frozen=True)
class StructType:
    """A NamedTuple parameter as a C struct ``ss_<name>`` passed by pointer (its fields read
    by name: ``op.q_pos`` is ``(*op).q_pos``).  ``fields``: (name, type, C declaration)."""

    name: str
    fields: tuple

    def field(self, attr: str):
        for n, t, _ in self.fields:
            if n == attr:
                return t
        return None

    @property
    def cname(self) -> str:
        return f"ss_{self.name}"

    def typedef(self) -> str:
        body = "".join(f"    {decl}\n" for _, _, decl in self.fields)
        return f"typedef struct {{\n{body}}} {self.cname};\n"

    def nested(self) -> list:
        """The struct types of its fields (first), then itself."""
        out = []
        for _, t, _ in self.fields:
            if isinstance(t, StructType):
                out += [u for u in t.nested() if u not in out]
        return out + [self]


def struct_type(value, name: str | None = None) -> StructType:
    """The :class:`StructType` of a NamedTuple instance (its class name, or ``name``): a
    number is a ``double``, a tuple of numbers a ``double[n]``, a 1-D array a ``double *``
    of its length (:func:`arr`), a 2-D array a ``double *`` block (:func:`grid`), a
    NamedTuple a nested struct.  Raises TranslationError for any other field."""
    import numpy as np

    fields = []
    for f in value._fields:
        v = getattr(value, f)
        if isinstance(v, bool) or not isinstance(v, (int, float, tuple, np.ndarray)):
            raise TranslationError(f"{type(value).__name__}.{f}: a field of type "
                                   f"{type(v).__name__} has no C form")
        if isinstance(v, (int, float)):
            fields.append((f, D, f"double {f};"))
        elif isinstance(v, tuple) and hasattr(v, "_fields"):
            st = struct_type(v)
            fields.append((f, st, f"{st.cname} {f};"))
        elif isinstance(v, tuple):
            if not all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in v):
                raise TranslationError(f"{type(value).__name__}.{f}: a tuple of non-numbers")
            fields.append((f, arr(len(v)), f"double {f}[{len(v)}];"))
        elif v.ndim == 1:
            fields.append((f, arr(v.shape[0]), f"double *{f}; /* [{v.shape[0]}] */"))
        elif v.ndim == 2:
            fields.append((f, grid(v.shape[0], v.shape[1]),
                           f"double *{f}; /* [{v.shape[0]}][{v.shape[1]}] */"))
        else:
            raise TranslationError(f"{type(value).__name__}.{f}: a {v.ndim}-D array")
    return StructType(name or type(value).__name__, tuple(fields))


@dataclass(frozen=True)
class TupleType:
    """A tuple of mixed values (numbers and n-vectors), a C struct ``ss_t_...`` returned by
    value (fields f0, f1, ...)."""

    items: tuple

    @property
    def cname(self) -> str:
        return "ss_t_" + "_".join("d" if t == D else f"v{size(t)}" for t in self.items)

    def typedef(self) -> str:
        body = "".join(f"    {ctype(t)} f{k};\n" for k, t in enumerate(self.items))
        return f"typedef struct {{\n{body}}} {self.cname};\n"


def helper_source(names) -> str:
    """The C text of the named helpers (:data:`HELPERS`)."""
    from sheetsteer.export import template

    return "".join(template.load(HELPERS[n]) for n in sorted(names))


def mat(r: int, c: int) -> tuple:
    """The type of an r x c matrix (struct ss_v{r*c}, row-major)."""
    return ("m", r, c)


def size(t) -> int:
    return t[1] if t[0] == "v" else t[1] * t[2]


def ctype(t) -> str:
    if t == VOID:
        return "void"
    if t == D:
        return "double"
    if t in (L, B):
        return "long" if t == L else "int"
    if t == ARR or _known_len(t) is not None or _row_len(t) is not None \
            or _grid(t) is not None:
        return "double *"
    if isinstance(t, StructType):
        return f"{t.cname} *"
    if isinstance(t, TupleType):
        return t.cname
    if t == CARR:
        return "const double *"
    if t == PK:
        return "const ss_packed *"
    return f"ss_v{size(t)}"


class TranslationError(ValueError):
    """A kernel uses a construct the translator does not support."""


@dataclass
class CFunction:
    """One translated kernel."""

    py: FunctionType
    name: str
    params: list[tuple[str, object]]
    ret: object = None
    lines: list[str] = field(default_factory=list)

    #: False: an exported function (no ``static``), declared in a header
    private: bool = True

    def prototype(self) -> str:
        args = ", ".join(f"{ctype(t)}{'' if ctype(t).endswith('*') else ' '}{n}"
                         for n, t in self.params)
        return f"{'static ' if self.private else ''}{ctype(self.ret)} {self.name}({args or 'void'})"

    def source(self) -> str:
        """The C definition, headed by where its Python source is."""
        where = f"/* {self.py.__module__}.{self.py.__name__}"
        try:
            where += f" ({Path(inspect.getsourcefile(self.py)).name}:" \
                     f"{self.py.__code__.co_firstlineno}) */\n"
        except TypeError:  # pragma: no cover - a kernel without a source file
            where += " */\n"
        return where + self.prototype() + "\n{\n" + "\n".join(self.lines) + "\n}\n"


__all__ = ["ARR", "B", "CARR", "CFunction", "D", "HELPERS", "L", "PK", "StructType",
           "TranslationError", "TupleType", "VOID", "arr", "ctype", "grid", "helper_source",
           "mat", "rows", "size", "struct_type", "vec"]
