"""pytest plugin for mutation runs (``mutmut run``; see docs/mutation.md).

mutmut wraps every mutated function in a Python trampoline that picks the
mutant at call time; numba cannot compile such a wrapper, so the compiled
kernels run as plain Python here: ``NUMBA_DISABLE_JIT=1`` (the fast engine's
loop is the same source, and as Python it runs the paper scenario in under a
second).  Loaded only by the ``[tool.mutmut]`` pytest arguments in
pyproject.toml, never by the ordinary suite.
"""

from __future__ import annotations

import os

import pytest

os.environ["NUMBA_DISABLE_JIT"] = "1"  # before anything imports numba


def pytest_configure(config):
    import numba

    if not numba.config.DISABLE_JIT:  # numba was imported before this plugin
        raise pytest.UsageError("mutation runs need NUMBA_DISABLE_JIT=1 in the environment")
    from sheetsteer.engines import _fast_kernel

    # fast.run_fast asks the numba dispatcher whether this call compiles; a plain
    # function has no signatures: treat every call as the first
    if not hasattr(_fast_kernel.run, "signatures"):
        _fast_kernel.run.signatures = []
