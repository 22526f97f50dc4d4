"""``.. sheetsteer-benchmark:: NAME``: a benchmark's own JSON output as a table.

``docs/benchmarks/NAME.json`` is written by ``docs/benchmarks/record.py``: the command,
its date, the machine, the load and the commit, and the rows the benchmark wrote with
``--json``.  The directive states the first five and tabulates the rows, one column per
key, so the page shows what the script measured and nothing typed by hand.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "–" if math.isnan(v) else f"{v:+.4f}" if abs(v) < 1e4 else f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x).lstrip('+')}" for k, x in v.items()) or "–"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v) or "–"
    return str(v)


class BenchmarkDirective(SphinxDirective):
    required_arguments = 1
    has_content = False

    def run(self) -> list[nodes.Node]:
        path = Path(self.env.srcdir) / "benchmarks" / f"{self.arguments[0]}.json"
        self.env.note_dependency(str(path))
        rec = json.loads(path.read_text())
        rows = rec["rows"]
        keys = list(dict.fromkeys(k for r in rows for k in r))
        lines = [f"Measured with ``{rec['command']}`` on {rec['date']} "
                 f"(commit ``{rec['commit']}``, {rec['wall_s']:.0f} s of wall clock), on "
                 f"{rec['machine']}; {rec['load']}.", "",
                 ".. list-table::", "   :header-rows: 1", ""]
        lines.append("   * - " + "\n     - ".join(f"``{k}``" for k in keys))
        for r in rows:
            lines.append("   * - " + "\n     - ".join(_fmt(r.get(k)) for k in keys))
        container = nodes.section()
        nested_parse_with_titles(self.state, StringList(lines, source=str(path)), container,
                                 self.content_offset)
        return list(container.children)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("sheetsteer-benchmark", BenchmarkDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
