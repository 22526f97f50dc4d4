"""The house has floors: no module imports a higher layer, and no import circle.

The layers, from the ground up (see README, "Layout"):

    ground (jit, files, ui) -> hybrid | model -> sensing -> estimation | control
    -> nips -> scenario -> planning -> problem -> engines -> result -> simulate
    -> plots | studies | export -> cli -> the package facade

Every import counts, including those inside functions: a lazy import that
reaches upward is still a circle waiting to happen.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "sheetsteer"

LAYERS = {
    "sheetsteer.jit": 0, "sheetsteer.files": 0, "sheetsteer.deps": 0, "sheetsteer.ui": 0,
    "sheetsteer.hybrid": 1, "sheetsteer.model": 1,
    "sheetsteer.sensing": 2,
    "sheetsteer.estimation": 3, "sheetsteer.control": 3,
    "sheetsteer.nips": 4,
    "sheetsteer.scenario": 5,
    "sheetsteer.planning": 6,
    # the on-board planner's kernel is a run-time kernel of the board (the sheet's begin,
    # nips.begin, runs it in the loops and in the C); it imports only jit, model and
    # control, so it stands on the nips floor while the rest of planning (IPOPT, the
    # library's build) stays above the scenario
    "sheetsteer.planning.onboard_kernel": 4,
    "sheetsteer.problem": 7,
    "sheetsteer.engines": 8,
    "sheetsteer.result": 9,
    "sheetsteer.simulate": 10,
    "sheetsteer.plots": 11, "sheetsteer.studies": 11, "sheetsteer.export": 11,
    "sheetsteer.viz": 11,
    "sheetsteer.cli": 12,
    "sheetsteer": 13,
}
#: pairs on one floor that must not see each other: generic machinery knows no physics,
#: the estimators know no control law (and the laws no estimator), the terminal tools
#: nothing of the rest
APART = {("sheetsteer.hybrid", "sheetsteer.model"), ("sheetsteer.model", "sheetsteer.hybrid"),
         ("sheetsteer.estimation", "sheetsteer.control"),
         ("sheetsteer.control", "sheetsteer.estimation"),
         ("sheetsteer.ui", "sheetsteer.jit"), ("sheetsteer.ui", "sheetsteer.files"),
         ("sheetsteer.jit", "sheetsteer.ui"), ("sheetsteer.files", "sheetsteer.ui")}


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(mod: str) -> tuple[str, int]:
    """The longest LAYERS key that is ``mod`` or a package above it."""
    best = max((k for k in LAYERS if mod == k or mod.startswith(k + ".")), key=len)
    return best, LAYERS[best]


def imports(path: Path, me: str | None = None) -> list[tuple[str, bool]]:
    """(imported sheetsteer module, at module level?) for every import in a file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    me = me or module_name(path)
    pkg = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names = [mod]
            # "from sheetsteer.engines import fast" imports the submodule
            names += [f"{mod}.{a.name}" for a in node.names
                      if (PKG.parent / Path(*f"{mod}.{a.name}".split("."))).with_suffix(".py")
                      .exists()]
        else:
            continue
        for n in names:
            if n == "sheetsteer" or n.startswith("sheetsteer."):
                out.append((n, id(node) in top))
    return out


SOURCES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_module_has_a_layer():
    for p in SOURCES:
        layer_of(module_name(p))  # raises ValueError (empty max) for an unplaced module


def upward(me: str, target: str) -> str | None:
    """Why ``me`` may not import ``target``, or None when it may."""
    my_key, mine = layer_of(me)
    key, theirs = layer_of(target)
    if theirs > mine:
        return f"{me} (layer {my_key}) imports {target} (layer {key}, higher)"
    if (my_key, key) in APART:
        return f"{me} imports {target}: {my_key} must not see {key}"
    return None


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PKG)))
def test_no_module_imports_a_higher_layer(path):
    me = module_name(path)
    bad = [why for target, _ in imports(path) if (why := upward(me, target))]
    assert not bad, "; ".join(bad)


def test_no_import_circle():
    graph = {module_name(p): {t for t, _ in imports(p)} for p in SOURCES}
    known = set(graph)
    state: dict[str, int] = {}

    def visit(m: str, trail: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph[m] & known):
            if n == m or m.startswith(n + "."):  # a package's own __init__ is not a circle
                continue
            if state.get(n) == 1:
                raise AssertionError("import circle: " + " -> ".join([*trail, m, n]))
            if n not in state:
                visit(n, [*trail, m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


def test_the_checker_sees_an_upward_import(tmp_path):
    """The rule has teeth: a lazy import from the model up into the engines is caught."""
    probe = tmp_path / "probe.py"
    probe.write_text("import math\n\ndef f():\n    from sheetsteer.engines import fast\n"
                     "    from ..hybrid import Edge\n")
    found = imports(probe, me="sheetsteer.model.probe")
    assert ("sheetsteer.engines.fast", False) in found
    assert ("sheetsteer.hybrid", False) in found
    assert "higher" in upward("sheetsteer.model.probe", "sheetsteer.engines.fast")
    assert "must not see" in upward("sheetsteer.model.probe", "sheetsteer.hybrid")
    assert upward("sheetsteer.engines.fast", "sheetsteer.model.numeric") is None
    assert "higher" in upward("sheetsteer.studies.sweep", "sheetsteer")


def _compiled_sources(mod_path: str) -> set[str]:
    """The package files a compiled kernel is built from: the kernel file and, transitively,
    every module it imports at module level that defines ``@jitable`` functions or is the
    generated model (numba inlines them; its own cache watches only the kernel file)."""
    todo, seen = [PKG / mod_path], set()
    while todo:
        p = todo.pop()
        rel = str(p.relative_to(PKG))
        if rel in seen:
            continue
        seen.add(rel)
        for name, top in imports(p):
            q = (PKG.parent / Path(*name.split("."))).with_suffix(".py")
            if q == PKG / "jit.py":  # the decorator itself, no compiled code
                continue
            if top and q.exists() and ("@jitable" in q.read_text() or q.name == "_generated.py"
                                       or q.name == "state.py"):
                todo.append(q)
    return seen


@pytest.mark.parametrize("module, kernel", [
    ("sheetsteer.engines._fast_kernel", "engines/_fast_kernel.py"),
    ("sheetsteer.engines._compiled_loop_kernel", "engines/_compiled_loop_kernel.py"),
    ("sheetsteer.engines.sensing", "estimation/observer.py"),
    ("sheetsteer.engines.sensing", "engines/sensing.py"),
    ("sheetsteer.model.compliance", "model/compliance.py")])
def test_a_compiled_kernels_cache_watches_every_source_it_is_built_from(module, kernel):
    """``SOURCES`` decides when numba's cache is dropped: a module of ``@jitable`` code that
    the kernel reaches and that is missing from it leaves a stale cache after an edit
    (``nips/compiled.py`` was missing from both lists)."""
    import importlib

    sources = set(importlib.import_module(module).SOURCES)
    assert _compiled_sources(kernel) <= sources, sorted(_compiled_sources(kernel) - sources)


@pytest.mark.parametrize("cached, compile_fn, kernel, stale_name, stem", [
    ("_TICK", "compiled_tick", "observer_tick",
     "estimation/observer.observer_tick-381.py311.nbi", "observer"),
    ("_SAMPLE", "compiled_sample", "sense_and_estimate",
     "engines/sensing.sense_and_estimate-97.py311.nbi", "sensing")])
def test_the_observers_stale_cache_is_dropped_where_numba_keeps_it(
        tmp_path, monkeypatch, cached, compile_fn, kernel, stale_name, stem):
    """numba names a cache after the file that defines the jitted function: observer_tick's
    lives as ``observer.observer_tick-*.nbi`` (estimation/), so dropping ``sensing.*`` left it
    stale when luenberger.py, edge_faults.py or acquisition.py changed; both sampled loops
    run the observer through ``sense_and_estimate``, cached as ``sensing.*`` (engines/).
    Either goes when any source of the observer changes (the stamp is their hash)."""
    import sheetsteer.jit as jit
    from sheetsteer.engines import sensing

    stale = tmp_path / stale_name
    stale.parent.mkdir()
    stale.write_text("stale")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(jit, "Jit", lambda: (lambda fn: fn))  # no compile: only the drop
    monkeypatch.setattr(sensing, cached, None)
    assert getattr(sensing, compile_fn)() is getattr(sensing, kernel)
    assert not stale.exists()
    assert (tmp_path / f"sheetsteer-{stem}.stamp").read_text() == jit.source_hash(
        sensing.SOURCES)
