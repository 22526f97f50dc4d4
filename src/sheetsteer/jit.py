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
instruction, dearer than most guards (the documentation's Benchmarks page,
"Reference counting", has the measurement).
numba refuses to compile such a function if it allocates.

``@jitable(inline=True)`` has numba inline the function into each compiled caller
(``inline="always"``), for a function too large for LLVM to inline by itself whose
call, with its many arguments, costs more than its body saves by being shared: the
force balance's solve, four times per control period.

:class:`Jit` and :func:`drop_stale_cache` compile with numba's on-disk cache, dropped
when a source changes.  numba itself only watches the file that defines a jitted
function; a compiled kernel is built from many (the kernels it inlines).
:func:`drop_stale_cache` hashes them all, with numba's version, into a stamp next to
the cache, and deletes the kernel's cache files when the stamp no longer matches.
Where no cache folder can be written, the kernel compiles in memory instead.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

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


#: the package folder; kernel sources are named relative to it
PKG = Path(__file__).resolve().parent


def source_hash(sources: tuple[str, ...]) -> str:
    """Hash of numba's version and the given sources (paths relative to the package)."""
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for rel in sources:
        h.update((PKG / rel).read_bytes())
    return h.hexdigest()[:16]


def cache_dirs(folder: str = "engines") -> list[Path]:
    """Where numba caches the functions of the package folder ``folder``."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    return [Path(env)] if env else [PKG / folder / "__pycache__"]


def drop_stale_cache(stem: str, sources: tuple[str, ...], folder: str = "engines") -> None:
    """Delete ``stem``'s cache files when one of ``sources`` changed since they were written.

    ``stem`` is the file (without .py) that defines the jitted functions, in the package
    folder ``folder``.
    """
    digest = source_hash(sources)
    for d in cache_dirs(folder):
        try:
            stamp = d / f"sheetsteer-{stem}.stamp"
            if stamp.exists() and stamp.read_text() == digest:
                continue
            for f in d.rglob(f"{stem}.*.nb[ic]"):
                f.unlink(missing_ok=True)
            d.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
        except OSError:
            pass  # read-only: see cache_writable


def cache_writable() -> bool:
    """Whether numba can write its cache (``NUMBA_CACHE_DIR`` honoured)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if not env:
        return True  # numba picks __pycache__ or its user-wide folder itself
    try:
        os.makedirs(env, exist_ok=True)
        probe = os.path.join(env, f".write-probe-{os.getpid()}")
        with open(probe, "w") as fh:
            fh.write("")
        os.remove(probe)
        return True
    except OSError:
        return False


class Jit:
    """A ``njit`` decorator with the on-disk cache where it can be written, in memory else."""

    def __init__(self) -> None:
        self.cache_enabled = cache_writable()

    def __call__(self, fn=None, **options):
        import numba

        if fn is None:  # @njit(inline="always") and friends
            return lambda f: self(f, **options)
        if self.cache_enabled:
            try:
                return numba.njit(cache=True, nogil=True, **options)(fn)
            except (RuntimeError, OSError):  # no writable cache locator (read-only install)
                self.cache_enabled = False
        return numba.njit(cache=False, nogil=True, **options)(fn)


__all__ = ["HAVE_NUMBA", "Jit", "drop_stale_cache", "jitable"]
