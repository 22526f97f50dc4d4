"""``.. sheetsteer-layers::``: the package's floors, read from ``tests/test_layers.py``.

The layering test holds the one list of floors (``LAYERS``) and the pairs on one floor
that must not see each other (``APART``).  This directive prints them, floor by floor,
with every module of each package and the first line of its docstring, so the design
notes show the layout the test enforces, not a copy of it.
"""

from __future__ import annotations

import ast
import importlib.util
import pkgutil
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sheetsteer_docstrings import escape_docstring
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

ROOT = Path(__file__).resolve().parents[2]


def _first_line(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    return " ".join(doc.strip().split("\n\n")[0].split()) if doc else ""


def _modules(name: str) -> list[tuple[str, str]]:
    """(module, summary) for ``name`` and, for a package, each module in it."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        return []
    out = [(name, _first_line(Path(spec.origin)))]
    if spec.submodule_search_locations:
        for info in sorted(pkgutil.iter_modules(spec.submodule_search_locations),
                           key=lambda i: i.name):
            sub = f"{name}.{info.name}"
            subspec = importlib.util.find_spec(sub)
            if subspec and subspec.origin and subspec.origin.endswith(".py"):
                out.append((sub, _first_line(Path(subspec.origin))))
    return out


def _layers() -> tuple[dict[str, int], set[tuple[str, str]]]:
    spec = importlib.util.spec_from_file_location("_test_layers",
                                                  ROOT / "tests" / "test_layers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod.LAYERS, mod.APART


class LayersDirective(SphinxDirective):
    has_content = False

    def run(self) -> list[nodes.Node]:
        layers, apart = _layers()
        self.env.note_dependency(str(ROOT / "tests" / "test_layers.py"))
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 6 30 64", "",
                 "   * - floor", "     - module", "     - what it is"]
        for floor in sorted(set(layers.values()), reverse=True):
            for top in sorted(k for k, v in layers.items() if v == floor):
                mods = [(top, "the package facade")] if top == "sheetsteer" else _modules(top)
                for name, summary in mods:
                    text = escape_docstring([summary])[0]
                    lines += [f"   * - {floor}", f"     - ``{name}``",
                              f"     - {text or '–'}"]
        lines += ["", "Pairs on one floor that must not import each other: "
                  + "; ".join(f"``{a}`` and ``{b}``" for a, b in sorted(apart) if a < b) + "."]
        container = nodes.section()
        nested_parse_with_titles(self.state, StringList(lines), container, self.content_offset)
        return list(container.children)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("sheetsteer-layers", LayersDirective)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
