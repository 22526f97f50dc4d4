"""The C templates of the exports: real C files in ``templates/``, filled by name.

A template is C with markers ``/* @@NAME@@ */`` (NAME in upper case, digits and
underscores) where Python puts what it generates: the model's C-printed
functions, the translated kernels, the parameter defaults, the tables.  Every
other line is the template's own, written (and read) as C.

:func:`fill` replaces every marker by its value, and refuses both a marker it
was given no value for and a value no marker asks for, so that a template and
its generator cannot drift apart silently.
"""

from __future__ import annotations

import re
from functools import cache
from importlib import resources

#: a placeholder: the whole comment is replaced
MARKER = re.compile(r"/\* @@([A-Z][A-Z0-9_]*)@@ \*/")


class TemplateError(ValueError):
    """A template and its values do not match (an unknown or an unfilled marker)."""


@cache
def load(name: str) -> str:
    """The text of ``templates/<name>`` (package data of :mod:`sheetsteer.export`)."""
    return resources.files("sheetsteer.export").joinpath("templates", name).read_text("utf-8")


def markers(text: str) -> set[str]:
    """The names of the markers in ``text``."""
    return set(MARKER.findall(text))


def fill(name: str, **values: object) -> str:
    """Template ``name`` with each ``/* @@KEY@@ */`` replaced by ``str(values[KEY])``.

    Raises
    ------
    TemplateError
        If the template has a marker not in ``values``, or ``values`` has a key
        no marker of the template names; the message names them.
    """
    text = load(name)
    want = markers(text)
    missing, unknown = sorted(want - values.keys()), sorted(values.keys() - want)
    if missing or unknown:
        raise TemplateError(f"template {name}: "
                            + "; ".join(([f"unfilled markers {missing}"] if missing else [])
                                        + ([f"no marker for {unknown}"] if unknown else [])))
    return MARKER.sub(lambda m: str(values[m.group(1)]), text)


__all__ = ["MARKER", "TemplateError", "fill", "load", "markers"]
