"""The automaton as Graphviz DOT (issue 10, item 6): HybridAutomaton.to_dot and
``sheetsteer describe --format dot``.

The DOT text is parsed by Graphviz itself (``dot -Tsvg`` and ``dot -Tjson``)
where ``dot`` is on PATH (CI installs graphviz); the structural checks without
it read the edge lines.  Every mode, edge, guard, reset, dwell and priority
of the automaton object must be in it, and in the README's rendered picture.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sheetsteer.cli import main
from sheetsteer.hybrid import Edge, HybridAutomaton, Mode
from sheetsteer.hybrid.automaton import callable_name
from sheetsteer.nips.automaton import SheetMode, build_automaton
from sheetsteer.problem import MODE0
from sheetsteer.scenario import Scenario

DOT = shutil.which("dot")
needs_dot = pytest.mark.skipif(DOT is None, reason="graphviz `dot` not on PATH")
SVG = Path(__file__).resolve().parents[1] / "docs" / "images" / "automaton.svg"


def sheet_automaton():
    return build_automaton(Scenario().switching)


def edge_lines(dot: str) -> list[tuple[str, str, str]]:
    """(tail, head, label) of every edge statement of our DOT text."""
    pat = re.compile(r'^\s*("?[^"\s]+"?) -> ("?[^"\s]+"?)(?: \[label="((?:[^"\\]|\\.)*)")?')
    out = []
    for line in dot.splitlines():
        m = pat.match(line)
        if m:
            out.append((m[1].strip('"'), m[2].strip('"'), m[3] or ""))
    return out


def expected_label_lines(e: Edge) -> list[str]:
    lines = [e.label, f"priority {e.priority}", f"guard {callable_name(e.guard)} >= 0",
             f"reset {callable_name(e.reset)}"]
    return lines + ([f"dwell {e.min_dwell_s:g} s"] if e.min_dwell_s > 0 else [])


def test_dot_has_every_mode_edge_guard_reset_and_priority():
    aut = sheet_automaton()
    dot = aut.to_dot(init=MODE0)
    assert dot.startswith('digraph "steerable nips') and dot.rstrip().endswith("}")
    for m in aut.modes:
        assert re.search(rf'^\s*"{m.name}" \[label="{m.name}\\l', dot, re.M), m.name
    edges = edge_lines(dot)
    assert ("_start", MODE0.value, "") in edges  # Init
    got = [(t, h, lab.split("\\l")[:-1]) for t, h, lab in edges if t != "_start"]
    want = [(e.source.value, e.target.value, expected_label_lines(e)) for e in aut.edges]
    assert got == want
    # with the hold (the sampled controller's) every mode has an edge out: none is final;
    # the core engine's four modes end in q4, drawn with a double border
    finals = re.findall(r'^\s*"(q\d)" \[.*peripheries=2', dot, re.M)
    assert finals == []
    assert SheetMode.Q5.value in [m.name for m in aut.modes]
    core = build_automaton(Scenario().switching, hold=False).to_dot(init=MODE0)
    assert re.findall(r'^\s*"(q\d)" \[.*peripheries=2', core, re.M) == [SheetMode.Q4.value]
    assert SheetMode.Q5.value not in core


def test_dot_escapes_quotes_and_backslashes():
    aut = HybridAutomaton(
        modes=(Mode("fly", lambda t, x, p: x, description='says "hi" \\ there'),),
        edges=(Edge("fly", "fly", guard=lambda t, x, p: -x[0], priority=3),),
        state_labels=("h",))
    dot = aut.to_dot()
    assert r'says \"hi\" \\ there' in dot
    assert "_start" not in dot  # no init given
    assert [(t, h) for t, h, _ in edge_lines(dot)] == [("fly", "fly")]
    with pytest.raises(KeyError, match="unknown mode 'land'"):
        aut.to_dot(init="land")
    if DOT:
        parsed = graphviz_json(dot)
        assert '"hi"' in parsed["objects"][0]["label"]


def graphviz_json(dot: str) -> dict:
    proc = subprocess.run([DOT, "-Tjson"], input=dot, capture_output=True, text=True,
                          check=True)
    assert proc.stderr == ""  # no warning either
    return json.loads(proc.stdout)


@needs_dot
def test_graphviz_parses_it_and_reads_every_mode_and_edge():
    aut = sheet_automaton()
    dot = aut.to_dot(init=MODE0)
    svg = subprocess.run([DOT, "-Tsvg"], input=dot, capture_output=True, text=True, check=True)
    assert svg.stderr == "" and "<svg" in svg.stdout
    g = json.loads(subprocess.run([DOT, "-Tjson"], input=dot, capture_output=True, text=True,
                                  check=True).stdout)
    names = [o["name"] for o in g["objects"]]
    assert sorted(names) == sorted([m.name for m in aut.modes] + ["_start"])
    got = sorted((names[e["tail"]], names[e["head"]], e.get("label", "")) for e in g["edges"])
    want = sorted([("_start", MODE0.value, "")] + [
        (e.source.value, e.target.value, "".join(s + "\\l" for s in expected_label_lines(e)))
        for e in aut.edges])
    assert got == want


def test_the_readme_picture_shows_the_automaton_as_it_is():
    """docs/images/automaton.svg is regenerated when an edge or its priority changes:
    `sheetsteer describe --format dot | dot -Tsvg -o docs/images/automaton.svg`."""
    text = html.unescape(SVG.read_text(encoding="utf-8"))
    texts = re.findall(r"<text[^>]*>([^<]*)</text>", text)
    aut = sheet_automaton()
    for m in aut.modes:
        assert m.name in texts and m.description in texts
    for e in aut.edges:
        for line in expected_label_lines(e):
            assert line in texts, (e.label, line)
    assert len([t for t in texts if t.startswith("priority ")]) == len(aut.edges)


# --- the command ---------------------------------------------------------------------------
def test_describe_dot_to_stdout_and_to_a_file_agree(tmp_path, capsys):
    assert main(["describe", "--format=dot"]) == 0
    shown = capsys.readouterr().out
    assert shown == sheet_automaton().to_dot(init=MODE0)
    out = tmp_path / "sub" / "h.dot"
    assert main(["describe", "--format", "dot", "--out", str(out)]) == 0
    assert capsys.readouterr().out == ""
    assert out.read_text(encoding="utf-8") == shown
    assert sorted(p.name for p in out.parent.iterdir()) == ["h.dot"]  # no temporary left


def test_describe_dot_shows_the_configured_dwell(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[switching]\nmin_dwell_s = 0.0025\n")
    assert main(["describe", "--format", "dot", "--config", str(cfg)]) == 0
    # the three wheel-speed edges and the hold's two
    assert capsys.readouterr().out.count("dwell 0.0025 s") == 5


def exit_code(argv: list[str]) -> int:
    """main's exit code, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("argv,needle", [
    (["describe", "--format", "xml"], "argument --format: invalid choice: 'xml'"),
    (["describe", "--format=DOT"], "argument --format: invalid choice: 'DOT'"),
    (["describe", "--format"], "argument --format: expected one argument"),
    (["describe", "--out", "."], "--out . is a folder"),
    (["describe", "--config", "missing.toml"], "missing.toml"),
])
def test_describe_bad_input_is_one_line_and_writes_nothing(argv, needle, tmp_path,
                                                           monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert exit_code(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
