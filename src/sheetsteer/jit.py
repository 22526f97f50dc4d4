"""Mark plain-float functions as callable from compiled (numba) code.

``@jitable`` is :func:`numba.extending.register_jitable`: the function stays an
ordinary Python function (the reference engine calls it as it is), and numba
compiles it, from the same source, wherever a jitted function calls it (the
fast engine).  Nothing is compiled at import.  Without numba installed it is
the identity, and only the fast engine is unavailable.

``@jitable(refcount=False)`` compiles the function without reference counting:
for a function that only *borrows* arrays (reads them, or writes them in
place), allocates none and returns none, as guards, spec checks and
references do.  numba otherwise takes and drops a reference on every array
argument of a call it cannot prune, and each of those is an atomic
instruction (14 ns on the development machine, more than most guards cost).
numba refuses to compile such a function if it allocates.

``@jitable(inline=True)`` has numba inline the function into each compiled caller
(``inline="always"``), for a function too large for LLVM to inline by itself whose
call, with its many arguments, costs more than its body saves by being shared: the
force balance's solve, four times per control period.
"""

from __future__ import annotations

try:  # pragma: no cover - exercised by whichever branch is installed
    from numba.extending import register_jitable as _register_jitable

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False
    _register_jitable = None


def jitable(fn=None, *, refcount: bool = True, inline: bool = False):
    """Register ``fn`` for compiled callers (module doc); ``@jitable`` or ``@jitable(...)``."""
    if fn is None:
        return lambda f: jitable(f, refcount=refcount, inline=inline)
    if not HAVE_NUMBA:  # pragma: no cover
        return fn
    options = {}
    if not refcount:
        options["_nrt"] = False
    if inline:
        options["inline"] = "always"
    return _register_jitable(**options)(fn) if options else _register_jitable(fn)


__all__ = ["HAVE_NUMBA", "jitable"]
