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
    if t == ARR or _known_len(t) is not None or _row_len(t) is not None:
        return "double *"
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


__all__ = ["ARR", "B", "CARR", "CFunction", "D", "HELPERS", "L", "PK", "TranslationError",
           "VOID",
           "arr", "ctype", "helper_source", "mat", "rows", "size", "vec"]
