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
    from sheetsteer.engines import _compiled_loop_kernel, _fast_kernel

    # fast.run and compiled_loop.run ask the numba dispatcher whether this
    # call compiles; a plain function has no signatures: treat every call as the first
    for loop in (_fast_kernel.run, _compiled_loop_kernel.run):
        if not hasattr(loop, "signatures"):
            loop.signatures = []
    # the compiled sampled loop's ``borrow`` is a numba intrinsic (an array view without
    # reference counting), which has no pure-Python body: as Python it is the array itself
    if not callable(getattr(_compiled_loop_kernel.borrow, "py_func", None)):
        _compiled_loop_kernel.borrow = lambda arr: arr


# Tests left out of mutation runs here rather than by ``--ignore`` in pyproject.toml
# (which would change mutmut's test-selection fingerprint and void every cached verdict,
# none of which these tests took part in):
# * the compiled sampled loop against the Python one: both run the same (mutated)
#   kernels, so a kernel's mutant moves both sides alike (5-30 s each with numba off);
# * the plots of a plan (plots are out of scope);
# * the tracked plan on a box sample (47 s with numba off; the paper case and the
#   other tracking tests stay).
LEFT_OUT = ("test_sampled_compiled.py", "test_plots_plan.py",
            "test_tracking.py::test_core_box_sample_continuous")


def pytest_collection_modifyitems(config, items):
    keep, drop = [], []
    for item in items:
        name = f"{item.path.name}::{item.name}"
        left_out = any(name == t or name.startswith(t + "::") or name.startswith(t + "[")
                       for t in LEFT_OUT)
        (drop if left_out else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
