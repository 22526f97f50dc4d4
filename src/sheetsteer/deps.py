"""Optional and heavy dependencies, imported on first use with a message that says what to do.

A package that fails to import is never taken as "no result": :func:`require` raises
:class:`MissingDependency` naming the package, what needs it, the import error, and the
install command, and the command line prints that one line and exits 3.

>>> import math
>>> require("math", "the docs") is math
True
>>> require("no_such_module_xyz", "the example", install="pip install xyz")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
sheetsteer.deps.MissingDependency: the example needs no_such_module_xyz, ...: pip install xyz
"""

from __future__ import annotations

import importlib
from types import ModuleType


class MissingDependency(ImportError):
    """A package sheetsteer needs for a feature is not installed or does not import."""


def require(module: str, purpose: str, install: str | None = None) -> ModuleType:
    """Import ``module`` for ``purpose``, or raise :class:`MissingDependency` saying so.

    Parameters
    ----------
    module : str
        The module to import (``"casadi"``, ``"fmpy"``...).
    purpose : str
        What needs it, as the start of a sentence ("the time-optimal planner").
    install : str, optional
        The command that installs it; ``pip install <module>`` by default.

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingDependency
        When the import fails, for any reason (not installed, or a broken build
        whose import raises).
    """
    try:
        return importlib.import_module(module)
    except Exception as exc:  # ImportError, or a broken extension's own error
        hint = install or f"pip install {module}"
        raise MissingDependency(f"{purpose} needs {module}, which failed to import "
                                f"({exc}): {hint}") from exc


__all__ = ["MissingDependency", "require"]
