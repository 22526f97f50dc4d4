"""The documentation builds with warnings as errors, the gallery's examples run, and the
generated reference pages say what the code says.

The build runs in a copy of ``docs/`` and ``examples/`` in a temporary directory, so a
test never writes into the source tree (autosummary and sphinx-gallery write their pages
into the source directory they build).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

sphinx = pytest.importorskip("sphinx", reason="the docs extra is not installed")


def _copy_tree(tmp: Path) -> Path:
    for name in ("docs", "examples"):
        shutil.copytree(ROOT / name, tmp / name,
                        ignore=shutil.ignore_patterns("_build", "auto_examples", "generated",
                                                      "sg_execution_times.rst"))
    (tmp / "tests").mkdir()
    shutil.copy(ROOT / "tests" / "test_layers.py", tmp / "tests")  # the design notes read it
    return tmp / "docs"


@pytest.mark.slow
def test_the_docs_build_with_warnings_as_errors_and_the_gallery_runs(tmp_path):
    src = _copy_tree(tmp_path)
    out = tmp_path / "html"
    env = {**os.environ, "SHEETSTEER_GALLERY": "all", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", str(src), str(out)], capture_output=True, text=True, env=env,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-4000:]
    # every example ran and drew at least one figure
    examples = sorted(p.stem for p in (ROOT / "examples").glob("plot_*.py"))
    assert len(examples) >= 7
    images = {p.name for p in (src / "auto_examples" / "images").glob("sphx_glr_*.png")}
    for name in examples:
        assert any(i.startswith(f"sphx_glr_{name}_") for i in images), name
    # the generated references are there: API pages per module, every parameter, the CLI
    assert (out / "reference" / "generated" / "sheetsteer.scenario.html").exists()
    params = (out / "reference" / "parameters.html").read_text()
    from sheetsteer.scenario import flat_keys

    missing = [k for k in flat_keys() if f">{k}<" not in params]
    assert not missing, f"the parameter reference lacks {missing}"
    cli = (out / "reference" / "cli.html").read_text()
    for option in ("--process-speed", "--encoder-speed", "--factor", "--kind"):
        assert option in cli


def test_every_parameter_has_its_meaning_in_its_groups_docstring():
    """The parameter reference takes each field's meaning from the numpydoc Parameters
    section of its group's class; the build fails on a field without one."""
    from sheetsteer_params import described_fields, parameter_groups

    groups = parameter_groups()
    names = [f.name for _, _, fs in groups for f in fs]
    from sheetsteer.scenario import flat_keys

    assert sorted(names) == sorted(flat_keys())  # the walk finds every flat parameter
    for table, cls, fs in groups:
        described = described_fields(cls)
        for f in fs:
            assert described.get(f.name, ("", ""))[1].strip(), f"{table}.{f.name}"


def test_the_parameter_walk_reads_defaults_from_the_dataclasses():
    from sheetsteer_params import default_of, parameter_groups

    from sheetsteer.scenario import Scenario

    sc = Scenario()
    for table, _, fs in parameter_groups():
        obj = sc if table == "scenario" else getattr(sc, table)
        for f in fs:
            assert default_of(f) == getattr(obj, f.name), (table, f.name)
    # one hand-checked value of each kind: the paper's x0, the wheel radius, the observer
    fields = {f.name: default_of(f) for _, _, fs in parameter_groups() for f in fs}
    assert fields["x0_mm"] == -10.0 and fields["r_mm"] == 10.0
    assert fields["observer"] == "ekf"
    assert all(not dataclasses.is_dataclass(v) for v in fields.values())


def test_docstring_bars_are_escaped_outside_code_only():
    from sheetsteer_docstrings import escape_docstring

    got = escape_docstring([
        "guard |y - y_T| <= tol, ``|x|`` and :math:`|x|` stay, the meas_ columns",
        "Example::",
        "",
        "    |z| in a literal block",
        "back |out|",
        ">>> abs(-1) | 0",
        "=====  =====",
        "a      |b|",
        "=====  =====",
        "",
        "after |t|",
    ])
    assert got[0] == (r"guard \|y - y_T\| <= tol, ``|x|`` and :math:`|x|` stay, the meas\_ "
                      "columns")
    assert got[3] == "    |z| in a literal block"
    assert got[4] == r"back \|out\|"
    assert got[5] == ">>> abs(-1) | 0"
    assert got[7] == "a      \u2223b\u2223"  # a simple table keeps its columns
    assert got[10] == r"after \|t\|"


def test_the_benchmark_records_state_their_provenance():
    import json

    for path in (ROOT / "docs" / "benchmarks").glob("*.json"):
        rec = json.loads(path.read_text())
        for key in ("command", "date", "machine", "load", "commit", "rows"):
            assert rec.get(key), (path.name, key)
        assert rec["command"].startswith("python benchmarks/"), path.name


def test_the_readme_is_a_front_page():
    """At most about 250 lines, with exactly the two commands for a fresh machine, and
    every relative link pointing at a file that exists."""
    import re

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    assert ("python3 -m venv .venv && . .venv/bin/activate && pip install . && "
            "sheetsteer simulate") in text
    assert ("python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && "
            "pytest -n 2") in text
    for target in re.findall(r"\]\(([^)#:]+)\)", text):
        assert (ROOT / target).exists(), target


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pip install -e '.[test]' && pytest -n 2" in ci
    subprocess.run(["bash", "-n", str(ROOT / ".ci" / "run")], check=True)
