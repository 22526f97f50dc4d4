"""The C of the exports lives in real files (issue 17, "C as C"): the templates.

Each template is filled by its generator and compiled warning-free with
``-std=c99 -Wall -Wextra -Werror -pedantic`` (the FMU's fmu.c once per kind,
against FMPy's FMI headers, in tests/test_export_fmu.py; the C library's files
in tests/test_export_c.py).  Here: the fill refuses a marker without a value
and a value without a marker, every template is used and shipped as package
data, and the Gaussian elimination template (no exported controller calls it
today) solves a system numpy solves.
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import tomllib
from fnmatch import fnmatch
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from sheetsteer.export import c as export_c
from sheetsteer.export import cloop, cobserver, csensors, csource, ctranslate, template

CC = shutil.which("cc") or shutil.which("gcc")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
ROOT = Path(__file__).resolve().parents[1]
TEMPLATES = resources.files("sheetsteer.export").joinpath("templates")


def test_fill_refuses_unfilled_and_unknown_markers():
    text = template.load("replay.c")
    want = template.markers(text)
    assert want == {"MEAS_COLS", "MEAS_SCALE", "CMD_COLS", "CMD_SCALE", "RAW_COLS", "EST_COLS",
                    "EST_SCALE", "N_STATUS", "STATUS_TEXT"}
    values = dict.fromkeys(want, "0")
    with pytest.raises(template.TemplateError, match=r"unfilled markers \['CMD_SCALE'\]"):
        template.fill("replay.c", **{k: v for k, v in values.items() if k != "CMD_SCALE"})
    with pytest.raises(template.TemplateError, match=r"no marker for \['NOPE'\]"):
        template.fill("replay.c", **values, NOPE="1")
    out = template.fill("replay.c", **values)
    assert "@@" not in out and out.count("{0}") == 10  # 8 markers in braces, 2 zero inits


def test_a_value_holding_marker_text_is_not_filled_again():
    out = template.fill("replay.c", MEAS_COLS="/* @@CMD_COLS@@ */", MEAS_SCALE="1",
                        CMD_COLS="2", CMD_SCALE="3", RAW_COLS="4", EST_COLS="5", EST_SCALE="6",
                        N_STATUS="7", STATUS_TEXT="8")
    assert "/* @@CMD_COLS@@ */" in out  # one pass: a value is text, never a template


def test_every_template_is_used_and_shipped():
    """Each file in templates/ is loaded by a generator and matched by the package data."""
    names = sorted(p.name for p in TEMPLATES.iterdir() if p.is_file())
    assert names == sorted([export_c.CONTROLLER_H, export_c.CONTROLLER_C, export_c.SOLVE_C,
                            export_c.REPLAY_C, export_c.PLANS_C, cloop.LOOP_H, cloop.LOOP_C,
                            csource.MODEL_H, csource.MODEL_C, "fmu.c", cobserver.OBSERVER_C,
                            csensors.SENSORS_H, csensors.SENSORS_C,
                            *ctranslate.HELPERS.values()])
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["sheetsteer.export"]
    for n in names:
        assert any(fnmatch(f"templates/{n}", g) for g in globs), n
    for n in names:  # the C is real C: no Python format escapes left behind
        text = (TEMPLATES / n).read_text()
        assert "{{" not in text and "}}" not in text, n
        assert not re.search(r"\{[a-z_][a-z_0-9.]*\}", text), n


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def test_python_modules_hold_no_static_c():
    """What stays in Python is generated: no string of an export module spans more than 7
    lines (docstrings and the FMUs' XML aside; the C used to be f-strings of up to 330; the
    longest left is one ss_vN type of csource.vector_types, generated for each size)."""
    for p in (ROOT / "src/sheetsteer/export").glob("*.py"):
        tree = ast.parse(p.read_text())
        docs = _docstrings(tree) | {id(v) for n in ast.walk(tree) if isinstance(n, ast.JoinedStr)
                                    for v in n.values}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and id(node) not in docs:
                assert node.value.count("\n") <= 7, (p.name, node.lineno)
            if isinstance(node, ast.JoinedStr):
                text = "".join(v.value for v in node.values if isinstance(v, ast.Constant))
                if not text.startswith("<?xml"):  # the FMU's XML files stay f-strings
                    assert text.count("\n") <= 7, (p.name, node.lineno)


@pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
def test_solve_template_solves_as_numpy(tmp_path):
    """templates/ss_solve.c (partial pivoting; a leading zero pivot forces a swap) against
    numpy.linalg.solve, to 1e-12 relative."""
    a = np.array([[0.0, 2.0, 1.0], [1.0, -1.0, 4.0], [3.0, 0.5, -2.0]])
    b = np.array([1.0, -2.0, 0.25])
    src = ("#include <math.h>\n#include <stdio.h>\n" + template.load(export_c.SOLVE_C)
           + "int main(void)\n{\n    double a[9] = {" + ", ".join(repr(float(v)) for v in a.ravel())
           + "};\n    double b[3] = {" + ", ".join(repr(float(v)) for v in b) + "};\n"
           "    ss_solve(a, b, 3);\n    printf(\"%.17g %.17g %.17g\\n\", b[0], b[1], b[2]);\n"
           "    return 0;\n}\n")
    (tmp_path / "t.c").write_text(src)
    proc = subprocess.run([CC, *STRICT, str(tmp_path / "t.c"), "-lm", "-o",
                           str(tmp_path / "t")], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = subprocess.run([str(tmp_path / "t")], capture_output=True, text=True, check=True)
    x = np.array([float(v) for v in out.stdout.split()])
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-12)
