"""Read the house's docstrings as the plain text they are written as.

The docstrings are written to read in ``help()`` first, and they write an absolute value
as ``|x - x_T|``.  reStructuredText takes ``|name|`` for a substitution reference and
fails on it.  This hook escapes such bars before numpydoc and autodoc see the
docstring, everywhere except where a bar is markup or code: inline literals and
interpreted text (````x````, ``:math:`|x|```), literal blocks (after ``::``), doctest
lines, line blocks and table rows (lines that start with ``|`` or ``+``).
"""

from __future__ import annotations

import re
from typing import Any

from sphinx.application import Sphinx

#: code spans and interpreted text, kept as they are: ``...``, :role:`...`, `...`
_SPAN = re.compile(r"(``.+?``|(?::[\w:+-]+:)?`[^`]+`_{0,2})")


#: the border of a simple table: ``=====  ====``
_TABLE_BORDER = re.compile(r"^\s*=+(\s+=+)+\s*$")
#: a bar in a simple table's cell; ``\|`` would shift its columns, so it becomes a
#: divides sign of the same width
_TABLE_BAR = "\u2223"


def _escape_bars(text: str) -> str:
    parts = _SPAN.split(text)
    for i in range(0, len(parts), 2):  # the even parts lie outside the spans
        part = re.sub(r"(?<!\\)\|", r"\\|", parts[i])
        # ``meas_`` (a name's prefix) is not a hyperlink reference
        parts[i] = re.sub(r"(?<=\w)_(?=[\s,.;:)]|$)", r"\\_", part)
    return "".join(parts)


def escape_docstring(lines: list[str]) -> list[str]:
    """Escape the bars of plain text in one docstring's lines (returns new lines)."""
    out: list[str] = []
    literal_indent: int | None = None  # inside a literal block: its introducing indent
    in_table = False  # inside a simple table: from its first border to a border + blank
    prev_border = False
    for line in lines:
        if _TABLE_BORDER.match(line):
            in_table, prev_border = True, True
            out.append(line)
            continue
        if in_table and prev_border and not line.strip():
            in_table = False
        prev_border = False
        if in_table:
            out.append(line.replace("|", _TABLE_BAR))
            continue
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if not stripped or indent > literal_indent:
                out.append(line)
                continue
            literal_indent = None
        if stripped.startswith((">>>", "... ", "| ", "+-", "+=")) or stripped in ("...", "|"):
            out.append(line)
        else:
            out.append(_escape_bars(line))
        if stripped.endswith("::") and not stripped.startswith(".."):
            literal_indent = indent
        elif stripped.startswith(".. code-block::") or stripped.startswith(".. math::"):
            literal_indent = indent
    return out


def _process(app: Sphinx, what: str, name: str, obj: Any, options: Any,
             lines: list[str]) -> None:
    lines[:] = escape_docstring(lines)


def setup(app: Sphinx) -> dict[str, Any]:
    # before numpydoc's handler (priority 500), which turns the sections into reST
    app.connect("autodoc-process-docstring", _process, priority=100)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
