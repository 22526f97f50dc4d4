"""numba's on-disk cache for a compiled engine module, dropped when a source changes.

numba itself only watches the file that defines a jitted function; a compiled
engine is built from many (the kernels it inlines).  :func:`prepare` hashes
them all, with numba's version, into a stamp next to the cache, and deletes
the module's cache files when the stamp no longer matches.  Where no cache
folder can be written, the module compiles in memory instead.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

PKG = Path(__file__).resolve().parent.parent


def source_hash(sources: tuple[str, ...]) -> str:
    """Hash of numba's version and the given sources (paths relative to the package)."""
    h = hashlib.sha256(numba.__version__.encode())
    for rel in sources:
        h.update((PKG / rel).read_bytes())
    return h.hexdigest()[:16]


def cache_dirs() -> list[Path]:
    env = os.environ.get("NUMBA_CACHE_DIR")
    return [Path(env)] if env else [PKG / "engines" / "__pycache__"]


def drop_stale_cache(stem: str, sources: tuple[str, ...]) -> None:
    """Delete ``stem``'s cache files when one of ``sources`` changed since they were written."""
    digest = source_hash(sources)
    for d in cache_dirs():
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
        if fn is None:  # @njit(inline="always") and friends
            return lambda f: self(f, **options)
        if self.cache_enabled:
            try:
                return numba.njit(cache=True, nogil=True, **options)(fn)
            except (RuntimeError, OSError):  # no writable cache locator (read-only install)
                self.cache_enabled = False
        return numba.njit(cache=False, nogil=True, **options)(fn)
