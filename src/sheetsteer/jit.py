"""Mark plain-float functions as callable from compiled (numba) code.

``@jitable`` is :func:`numba.extending.register_jitable`: the function stays an
ordinary Python function (the reference engine calls it as it is), and numba
compiles it, from the same source, wherever a jitted function calls it (the
fast engine).  Nothing is compiled at import.  Without numba installed it is
the identity, and only the fast engine is unavailable.
"""

from __future__ import annotations

try:  # pragma: no cover - exercised by whichever branch is installed
    from numba.extending import register_jitable as jitable

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def jitable(fn):  # type: ignore[no-redef]
        """Identity stand-in when numba is missing."""
        return fn

__all__ = ["HAVE_NUMBA", "jitable"]
