"""Run mutation testing (mutmut) on a prepared copy of the tree; see docs/mutation.md.

    python tools/mutation.py run [MUTANT_GLOB ...]   # copy + prepare, then mutmut run
    python tools/mutation.py sample N PKG [PKG ...]  # run a seeded random sample of N per package
    python tools/mutation.py resume                  # the sample's unchecked and surviving ones
                                                     # (but the documented equivalents)
    python tools/mutation.py score [--sample]        # kill rate per package (of the sample)
    python tools/mutation.py survivors [PREFIX]      # surviving mutants, with their diffs

MUTATION_TESTS="tests/test_a.py tests/test_b.py" runs against those test files only
(a package's own tests: a far shorter stats run, and a conservative score).

A full run is ~4400 mutants at a few seconds each (hours on two shared
cores); ``sample`` runs a uniform random sample per package instead, and
``score --sample`` reports its kill rate with a 95 % (Wilson) interval.

Why a copy: mutmut does not mutate decorated functions, and the model, the
control laws and the automaton's guards and flows are almost all ``@jitable``
kernels (plus the ``@cache``-d symbolic derivation).  ``prepare`` copies
``src/``, ``tests/`` and ``pyproject.toml`` into ``.mutation/`` and rewrites

    @jitable                       def f(...):
    def f(...):            ->          ...
        ...                        f = jitable(f)

(the same for ``@property`` and ``@cached_property``), which is the same
program: a decorator is that assignment.  ``@cache`` becomes a cache keyed also
by the mutant under test when that mutant is in the derivation's own module
(and, while mutmut collects which tests cover which function, by the running
test), so that a value cached under one mutant is never served to another and
every test that uses a derivation is recorded as covering it.  numba cannot
compile mutmut's trampolines, so the run sets ``NUMBA_DISABLE_JIT=1``
(``tests/mutmut_support.py`` checks it) and uses one worker
(``--max-children 1``).  mutmut's state lives in ``.mutation/mutants``
and is reused by the next run: only changed functions are tested again.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / ".mutation"
SCOPE = ("hybrid", "model", "control", "nips", "estimation", "sensing", "engines", "export",
         "planning", "studies", "cli", "ui")
SKIP = {"_generated.py"}
REWRITE = {"jitable", "property", "cached_property", "cache"}

CACHE_HELPER = '''

def _mutation_cache(fn):
    """functools.cache, keyed also by the mutant (and, in mutmut's stats run, the test)."""
    import functools as _ft
    import os as _os

    @_ft.cache
    def keyed(_mutant, _test, *args):
        return fn(*args)

    @_ft.wraps(fn)
    def cached(*args):
        mutant = _os.environ.get("MUTANT_UNDER_TEST", "")
        if not mutant.startswith(__name__ + "."):
            mutant = ""  # a derivation only depends on mutants of its own module
        test = ""
        if _os.environ.get("MUTANT_UNDER_TEST") == "stats":
            test = _os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0]
        return keyed(mutant, test, *args)

    cached.cache_info = keyed.cache_info  # what functools.cache offers, for its callers
    cached.cache_clear = keyed.cache_clear
    return cached
'''


def rewrite(source: str) -> str:
    """Decorators of REWRITE turned into assignments after the function (see module doc)."""
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    edits = []  # (decorator line index, end line index, indent, name, wrapper)
    for node in ast.walk(tree):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        if len(node.decorator_list) != 1:
            continue
        dec = node.decorator_list[0]
        if not (isinstance(dec, ast.Name) and dec.id in REWRITE):
            continue
        wrapper = "_mutation_cache" if dec.id == "cache" else dec.id
        indent = re.match(r"\s*", lines[dec.lineno - 1]).group(0)
        edits.append((dec.lineno - 1, node.end_lineno, indent, node.name, wrapper))
    for dec_i, end_i, indent, name, wrapper in sorted(edits, reverse=True):
        lines.insert(end_i, f"{indent}{name} = {wrapper}({name})\n")
        del lines[dec_i]
    out = "".join(lines)
    if any(e[4] == "_mutation_cache" for e in edits):
        # the helper goes after the imports, before the first function that uses it
        first = min(e[0] for e in edits if e[4] == "_mutation_cache")
        head = "".join(lines[:first]).rstrip("\n")
        out = head + "\n" + CACHE_HELPER + "\n\n" + "".join(lines[first:])
    compile(out, "<rewritten>", "exec")
    return out


def prepare() -> Path:
    """Copy src/, tests/, docs/, pyproject.toml and README.md into WORK; rewrite decorators."""
    WORK.mkdir(exist_ok=True)
    for name in ("src", "tests"):
        shutil.rmtree(WORK / name, ignore_errors=True)
        shutil.copytree(ROOT / name, WORK / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]", "*.stamp"))
    shutil.rmtree(WORK / "docs", ignore_errors=True)
    shutil.copytree(ROOT / "docs", WORK / "docs")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, WORK / name)
    tests = os.environ.get("MUTATION_TESTS", "").split()
    if tests:  # a run against these test files only (e.g. one package's own tests)
        toml = WORK / "pyproject.toml"
        text = toml.read_text(encoding="utf-8")
        text, n_sub = re.subn(r"pytest_add_cli_args_test_selection = \[.*?\n\]",
                              "pytest_add_cli_args_test_selection = "
                              + json.dumps(tests), text, flags=re.S)
        if n_sub != 1:
            raise SystemExit("MUTATION_TESTS: no test selection in pyproject.toml to replace")
        toml.write_text(text, encoding="utf-8")
    n = 0
    for pkg in SCOPE:
        for path in sorted((WORK / "src" / "sheetsteer" / pkg).rglob("*.py")):
            if path.name in SKIP:
                continue
            text = path.read_text(encoding="utf-8")
            new = rewrite(text)
            if new != text:
                path.write_text(new, encoding="utf-8")
                n += 1
    print(f"prepared {WORK} ({n} files with decorators rewritten)")
    return WORK


def mutmut(*args: str, capture: bool = False) -> subprocess.CompletedProcess:
    exe = shutil.which("mutmut") or str(Path(sys.executable).with_name("mutmut"))
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    return subprocess.run([exe, *args], cwd=WORK, env=env, text=True,
                          capture_output=capture, check=False)


def results() -> dict[str, str]:
    """mutant name -> status, from ``mutmut results --all true``."""
    proc = mutmut("results", "--all", "true", capture=True)
    out = {}
    for line in proc.stdout.splitlines():
        m = re.match(r"\s*([\w.ǁ]+__mutmut_\d+): (.+)$", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


def package_of(mutant: str) -> str:
    parts = mutant.split(".")
    return ".".join(parts[:2]) if parts[0] == "sheetsteer" else parts[0]


def score() -> dict:
    """Kill rate per package: killed (incl. timeouts) / all tested mutants."""
    by_pkg: dict[str, Counter] = {}
    for name, status in results().items():
        by_pkg.setdefault(package_of(name), Counter())[status] += 1
    table = {}
    for pkg, c in sorted(by_pkg.items()):
        killed = c["killed"] + c["timeout"]
        total = sum(c.values())
        table[pkg] = dict(c, total=total, score=round(100.0 * killed / total, 1) if total else None)
        print(f"{pkg:24s} {killed:5d} / {total:5d} killed  {table[pkg]['score']}%  {dict(c)}")
    allc = sum((Counter(v) for v in by_pkg.values()), Counter())
    total = sum(allc.values())
    if total:
        print(f"{'all':24s} {allc['killed'] + allc['timeout']:5d} / {total:5d} killed  "
              f"{100.0 * (allc['killed'] + allc['timeout']) / total:.1f}%")
    return table


SAMPLE_SEED = 20261213
FIRST = "sheetsteer.hybrid.options.xǁEventOptionsǁ__post_init____mutmut_1"


def sample_file(pkg: str) -> Path:
    return WORK / f"sample-{pkg}.txt"


def sample(n: int, packages: list[str]) -> list[str]:
    """A seeded uniform sample of n mutants of each package, saved next to mutmut's state."""
    import random

    names = sorted(results())
    chosen = []
    for pkg in packages:
        pool = [m for m in names if package_of(m) == pkg]
        pick = sorted(random.Random(f"{SAMPLE_SEED}-{pkg}").sample(pool, min(n, len(pool))))
        sample_file(pkg).write_text("\n".join(pick) + "\n")
        chosen += pick
    return chosen


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / d
    return (c - h, c + h)


EQUIVALENT_DOC = ROOT / "docs" / "mutation.md"


def equivalent() -> set[str]:
    """Mutants documented as equivalent: the names in backticks in the section
    "## Equivalent mutants" of docs/mutation.md (one line each, with the reason)."""
    text = EQUIVALENT_DOC.read_text(encoding="utf-8")
    m = re.search(r"^## Equivalent mutants\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    return set(re.findall(r"`(sheetsteer\.[^`]+__mutmut_\d+)`", m.group(1))) if m else set()


def sample_score() -> dict:
    """Kill rate of the sample per package and overall.

    ``raw``: killed / tested, where an equivalent mutant never counts as killed (one that
    timed out, on a loaded machine, is counted as a survivor); ``excl_equiv``: killed /
    (tested - equivalent).  "no tests" counts as not killed; "not checked" (not run yet,
    or no longer a mutant of today's code) is left out.
    """
    res, equiv = results(), equivalent()
    table, tot = {}, Counter()
    for f in sorted(WORK.glob("sample-*.txt")):
        pkg = f.stem.removeprefix("sample-")
        names = f.read_text().split()
        c = Counter(res.get(m, "not checked") for m in names)
        # a documented equivalent counts as tested (and not killed) even when not run
        tested_names = [m for m in names if res.get(m, "not checked") != "not checked"
                        or (m in equiv and m in res)]
        eq = [m for m in tested_names if m in equiv]
        killed = sum(1 for m in tested_names
                     if res[m] in ("killed", "timeout") and m not in equiv)
        tested = len(tested_names)
        row = dict(c, sampled=len(names), of=sum(1 for m in res if package_of(m) == pkg),
                   tested=tested, killed=killed, equivalent=len(eq),
                   equivalent_timed_out=sum(1 for m in eq if res[m] == "timeout"))
        lo, hi = wilson(killed, tested)
        row["raw"] = round(100.0 * killed / tested, 1) if tested else None
        row["ci95"] = (round(100 * lo, 1), round(100 * hi, 1))
        row["excl_equiv"] = (round(100.0 * killed / (tested - len(eq)), 1)
                             if tested > len(eq) else None)
        table[pkg] = row
        tot.update(tested=tested, killed=killed, equivalent=len(eq), sampled=len(names))
        print(f"{pkg:20s} {killed:3d} / {tested:3d} killed (sample {len(names)} of "
              f"{row['of']}): raw {row['raw']}% [{100 * lo:.1f}, {100 * hi:.1f}], "
              f"{len(eq)} equivalent, excl. them {row['excl_equiv']}%  {dict(c)}")
    if tot["tested"]:
        k, n, e = tot["killed"], tot["tested"], tot["equivalent"]
        lo, hi = wilson(k, n)
        table["all"] = dict(tot, raw=round(100.0 * k / n, 1),
                            ci95=(round(100 * lo, 1), round(100 * hi, 1)),
                            excl_equiv=round(100.0 * k / (n - e), 1) if n > e else None)
        print(f"{'all':20s} {k:3d} / {n:3d} killed (sample {tot['sampled']}): raw "
              f"{100.0 * k / n:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}], {e} equivalent, "
              f"excl. them {table['all']['excl_equiv']}%")
    return table


def survivors(prefix: str = "") -> None:
    for name, status in sorted(results().items()):
        if status in ("survived", "no tests") and name.startswith(prefix):
            print(f"## {name} ({status})")
            print(mutmut("show", name, capture=True).stdout)


def main(argv: list[str]) -> int:
    cmd, rest = (argv[0], argv[1:]) if argv else ("run", [])
    if cmd == "prepare":
        prepare()
    elif cmd == "run":
        prepare()
        return mutmut("run", "--max-children", "1", *rest).returncode
    elif cmd == "sample":
        prepare()
        # mutmut makes the mutants (and collects which tests cover what) in a run; one
        # cheap mutant first, so that the sample is drawn from the current mutants
        mutmut("run", "--max-children", "1", FIRST)
        names = sample(int(rest[0]), rest[1:])
        return mutmut("run", "--max-children", "1", *names).returncode
    elif cmd == "resume":  # after new tests, or an interrupted sample
        res, equiv = results(), equivalent()
        # documented equivalents are not run again (a survivor's run takes all its tests)
        names = [m for f in sorted(WORK.glob("sample-*.txt")) for m in f.read_text().split()
                 if res.get(m) not in ("killed", "timeout") and m not in equiv
                 and m in res]  # m not in res: no longer a mutant of today's code
        prepare()
        print(f"{len(names)} mutants of the sample to (re)run")
        return mutmut("run", "--max-children", "1", *names).returncode
    elif cmd == "score":
        table = sample_score() if "--sample" in rest else score()
        if "--json" in rest:
            json.dump(table, sys.stdout, indent=1)
    elif cmd == "survivors":
        survivors(rest[0] if rest else "")
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
