"""The parameter reference, generated from :class:`sheetsteer.scenario.Scenario`.

``.. sheetsteer-parameters::`` walks the dataclass ``Scenario``: its own scalar fields
form the group ``scenario``, and every field whose type is itself a dataclass is a
parameter group (``mechanism``, ``gains``, ...).  For each group it writes a section
with the group's class, the TOML table that sets it, and one table row per field:
the name, the default (read from the dataclass, not typed here), and the description
from the class's numpydoc ``Parameters`` section.  A new group or field appears by
itself, and a field without a description is a build warning (an error under ``-W``),
so the page cannot drift from the code.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from numpydoc.docscrape import NumpyDocString
from sheetsteer_docstrings import escape_docstring
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

logger = logging.getLogger(__name__)


def described_fields(cls: type) -> dict[str, tuple[str, str]]:
    """Map each name of ``cls``'s numpydoc ``Parameters`` section to (type, description).

    A line naming several fields (``rtol, atol : float``) describes each of them.
    """
    doc = NumpyDocString(inspect.getdoc(cls) or "")
    out: dict[str, tuple[str, str]] = {}
    for p in doc["Parameters"]:
        for name in p.name.split(","):
            out[name.strip()] = (p.type, " ".join(line.strip() for line in p.desc))
    return out


def parameter_groups() -> list[tuple[str, type, list[dataclasses.Field]]]:
    """``Scenario``'s groups in field order: (table name, class, its fields).

    The first is ``scenario``, the scalar fields of ``Scenario`` itself.
    """
    from sheetsteer.scenario import Scenario

    hints = typing.get_type_hints(Scenario)
    own = [f for f in dataclasses.fields(Scenario) if not dataclasses.is_dataclass(hints[f.name])]
    groups = [("scenario", Scenario, own)]
    for f in dataclasses.fields(Scenario):
        cls = hints[f.name]
        if dataclasses.is_dataclass(cls):
            groups.append((f.name, cls, list(dataclasses.fields(cls))))
    return groups


def default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _cell(text: str) -> str:
    """One table cell on one line, its plain-text bars escaped as in the API pages."""
    return escape_docstring([" ".join(text.split())])[0]


def _default_text(value: Any) -> str:
    if isinstance(value, bool):
        return "``true``" if value else "``false``"
    if isinstance(value, str):
        return f'``"{value}"``'
    if hasattr(value, "value") and isinstance(value.value, str):  # a str Enum
        return f'``"{value.value}"``'
    return f"``{value!r}``"


class ParametersDirective(SphinxDirective):
    """``.. sheetsteer-parameters::``: every group of ``Scenario`` as a section."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        lines: list[str] = []
        src = self.get_source_info()[0]
        for table, cls, fs in parameter_groups():
            described = described_fields(cls)
            title = f"``[{table}]``"
            lines += [title, "-" * len(title), "",
                      f"Class :class:`{cls.__module__}.{cls.__name__}`. "
                      + (f"In a TOML file these keys sit at the top level or in the table "
                         f"``[{table}]``."), "",
                      ".. list-table::", "   :header-rows: 1", "   :widths: 22 12 66",
                      "   :class: sheetsteer-params", "",
                      "   * - name", "     - default", "     - meaning [unit]"]
            for f in fs:
                if f.name not in described:
                    logger.warning("parameter %s.%s has no description in the numpydoc "
                                   "Parameters section of %s", table, f.name, cls.__name__,
                                   location=src)
                    kind, desc = "", ""
                else:
                    kind, desc = described[f.name]
                lines += [f"   * - ``{f.name}``",
                          f"     - {_default_text(default_of(f))}",
                          f"     - {_cell(desc) or '(undocumented)'}"
                          + (f" (*{_cell(kind)}*)" if kind else "")]
            lines.append("")
        container = nodes.section()
        nested_parse_with_titles(self.state, StringList(lines, source=src), container,
                                 self.content_offset)
        return list(container.children)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("sheetsteer-parameters", ParametersDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
