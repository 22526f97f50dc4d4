"""Fuzzing the command line: random command lines drawn from the parser's own options,
with random values, exit 0, 2 or 3, with no traceback and nothing half-written.

The options are read off :func:`sheetsteer.cli.build_parser` (a new option is fuzzed
without a change here); what each takes is drawn from its type, choices and metavar.  A
legal value is bounded so that a legal line stays short (a run or two, a short
``--t-end``, a short config'd ``t_end_s`` for the studies); the values around it are not:
negative, zero, huge, tiny, NaN, not numbers, unknown names.  ``--scheduler`` (it waits
on the network) is left out.

The examples run in-process (``main(argv)``), so that mutation testing sees them; a small
sample runs as a subprocess, for the contract a shell sees: the exit code, no traceback.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import event, given
from hypothesis import strategies as st

from fuzzing import cases_csv_texts, config_texts, fuzz_settings
from sheetsteer.cli import build_parser, main
from sheetsteer.cli.parser import _subcommands, finite, integer

pytestmark = pytest.mark.fuzz

#: options left out: waits on the network
LEFT_OUT = {"--scheduler", "--help", "-h"}


def leaf_commands(parser, path=()):
    subs = _subcommands(parser)
    if not subs:
        yield path, parser
    for name, sub in subs.items():
        yield from leaf_commands(sub, (*path, name))


COMMANDS = dict(leaf_commands(build_parser()))
#: how often each command is drawn: the slow ones (a compiler, a whole study) seldom
WEIGHT = {("simulate",): 6, ("sweep",): 5, ("plan",): 3, ("robustness",): 2,
          ("export", "c"): 3, ("export", "fmu"): 1, ("describe",): 2, ("warmup",): 1,
          ("train",): 1, ("animate",): 1}
assert set(WEIGHT) == set(COMMANDS), "a new command: give it a weight"

WILD_NUMBERS = ["0", "-1", "-0", "nan", "-inf", "inf", "1e400", "1e308", "-1e308", "1e-320",
                "5e-324", "abc", "", "1,5", "0x10", "1e9", "1_000", " 3"]


def _pick(legal_only, *options):
    """The first strategy (the legal values) on a legal line, else one of them all, the
    legal values as often as the rest."""
    legal, *rest = options
    return legal if legal_only or not rest else st.one_of(legal, legal, *rest)


def wild(legal_only, strategy):
    return _pick(legal_only, strategy, st.sampled_from(WILD_NUMBERS))


def floats(lo, hi):
    return st.floats(lo, hi, allow_nan=False).map(lambda v: f"{v:.6g}")


#: legal values, bounded so that a run stays short, by argparse dest
BOUNDED = {
    "t_end": floats(0.01, 0.3), "n": st.integers(1, 2).map(str),
    "workers": st.sampled_from(["0", "1", "0", "2"]), "chunk_size": st.sampled_from(["1", "2"]),
    "seed": st.integers(0, 5).map(str), "rate": floats(200.0, 5000.0),
    "x0": floats(-20, 20), "y0": floats(-10, 10), "phi0": floats(-5, 5),
    "process_speed": floats(100, 900), "timing_error": floats(-0.5, 0.5),
    "sheets": st.integers(1, 2).map(str), "ppm": floats(20, 120),
    "frames": st.integers(1, 3).map(str), "dpi": floats(10, 30),
    "extend": floats(0.3, 0.5),  # robustness's longer runs: just past its t_end_s = 0.2
}
#: drawn on every line of a command that has them: their defaults make a long run
ALWAYS = ("t_end", "n", "sheets", "frames")
#: parameters --vary and --factor may draw (a junk name among them): each bounded by the
#: range drawn below, none that multiplies a run's cost (plant_substeps, max_jumps, ...)
VARY_NAMES = ["r_mm", "b_mm", "k_x", "sigma_pos_um", "period_s", "y0_mm", "x0_mm",
              "process_speed_mm_s", "timing_error_mm", "steer_servo", "creep_lat_n_per_mm_s",
              "encoder_counts_per_rev", "r_m", "nonsense"]


def ranges(legal_only):
    lo_hi = st.tuples(floats(-2, 0), floats(0, 2)).map(lambda t: f"{t[0]}:{t[1]}")
    num = st.one_of(floats(-20, 20), st.sampled_from(["nan", "inf", "-1e400", "x", ""]))
    return _pick(legal_only, lo_hi, st.tuples(num, num).map(lambda t: f"{t[0]}:{t[1]}"),
                 st.sampled_from(["1:2", "-5:5", "3", "1:2:3", "", ":"]))


def target(legal_only):
    return _pick(legal_only,
                 st.tuples(floats(-2, 2), floats(-2, 2), floats(-1, 1)).map(",".join),
                 st.sampled_from(["1,2", "a,b,c", "nan,0,0", "1,2,3,4", ""]))


#: the input files a legal line names: a config and a cases CSV that are valid
LEGAL_FILES = {"legal.toml": "t_end_s = 0.3\n[mechanism]\nr_mm = 10.5\n",
               "legal.csv": "y0_mm,phi0_deg,t_end_s\n1,0.5,0.2\n-2,1,0.3\n"}
#: the --out a legal line names: a new folder, nested or not, or one that exists, or an
#: old spelling (a file name with its suffix)
LEGAL_OUT = ["o", "a/b", "afolder", "o.parquet", "O.csv", "o.fmu", "o.dot"]


@st.composite
def value_of(draw, action, legal_only=False):
    """A value for ``action``: from its choices, its type, its metavar or its name."""
    dest, meta = action.dest, action.metavar or ""
    if action.choices:
        return draw(_pick(legal_only, st.sampled_from(list(action.choices)),
                          st.sampled_from(["", "DOT", "bogus"])))
    if meta == "A:B":  # animate's --sheets of a train's RUN_DIR
        return draw(_pick(legal_only, st.sampled_from(["0:1", "1:3"]),
                          st.sampled_from(["3:1", "x", "", "-1:2", "1"])))
    if dest in BOUNDED:
        return draw(wild(legal_only, BOUNDED[dest]))
    if meta == "LO:HI":
        return draw(ranges(legal_only))
    if meta == "NAME=LO:HI":
        return f"{draw(st.sampled_from(VARY_NAMES))}={draw(ranges(legal_only))}"
    if meta.startswith("NAME=V1"):
        levels = st.lists(st.sampled_from(["1", "0.5", "2000", "-1", "nan", "x", "4096"]),
                          min_size=1, max_size=2).map(",".join)
        return f"{draw(st.sampled_from(VARY_NAMES))}={draw(levels)}"
    if meta.startswith("X_MM"):
        return draw(target(legal_only))
    if dest == "config":
        return draw(_pick(legal_only, st.just("legal.toml"),
                          st.sampled_from(["config", "config", "missing.toml", "afolder",
                                           "afile"])))
    if dest == "cases":
        return draw(_pick(legal_only, st.just("legal.csv"),
                          st.sampled_from(["cases", "cases", "missing.csv", "afolder"])))
    if dest == "run_dir":  # animate's RUN_DIR: none of them a run's folder
        return draw(st.sampled_from(["afolder", "missing", "afile"]))
    if dest == "animate" or dest == "out" and meta.startswith("FILE.gif"):
        return draw(_pick(legal_only, st.sampled_from(["m.gif", "a/m.gif"]),
                          st.sampled_from(["m.txt", "", "afolder", "afile/m.gif", "m"])))
    if dest in ("out", "dir"):
        return draw(_pick(legal_only, st.sampled_from(LEGAL_OUT),
                          st.sampled_from(["afile", "afile/x", ""])))
    if action.type is finite or getattr(action.type, "__name__", "").startswith("--"):
        return draw(wild(legal_only, floats(-10, 10)))  # (train's own number types too)
    if action.type in (integer, int):
        return draw(wild(legal_only, st.integers(0, 3).map(str)))
    raise AssertionError(f"no values for {action.option_strings or dest}: teach the fuzzer")


@st.composite
def command_lines(draw):
    """A command, a random subset of its options (a value each, as ``--opt v`` or
    ``--opt=v``), now and then a junk token; and the files its inputs name."""
    path = draw(st.sampled_from([p for p, w in WEIGHT.items() for _ in range(w)]))
    parser = COMMANDS[path]
    argv = list(path)
    legal = draw(st.integers(0, 2)) > 0  # every value a legal one (the line may not be)
    files = {"config": draw(config_texts()), "cases": draw(cases_csv_texts())[0]}
    if path == ("robustness",):  # a legal study stays short: its runs' simulated time
        files["config"] = "t_end_s = 0.2\n" + files["config"]
    actions = [a for a in parser._actions if not set(a.option_strings) & LEFT_OUT]
    for a in draw(st.permutations(actions)):
        if not a.option_strings:  # a positional (export c's old DIR)
            if draw(st.booleans()):
                argv.append(draw(value_of(a, legal)))
            continue
        if not draw(st.integers(0, 2)) == 0 and (a.dest not in ALWAYS
                                                  or a.metavar == "A:B"):  # animate's
            continue
        opt = draw(st.sampled_from(a.option_strings))
        if a.nargs == 0:
            argv.append(opt)
        elif a.nargs == "?" and draw(st.booleans()):
            argv.append(opt)
        else:
            v = draw(value_of(a, legal))
            argv += [f"{opt}={v}"] if draw(st.booleans()) else [opt, v]
    if path == ("robustness",) and "--config" not in " ".join(argv):
        argv += ["--config", "legal.toml" if legal else "config"]
    if not legal and draw(st.integers(0, 4)) == 0:
        argv.insert(draw(st.integers(1, len(argv))), draw(st.sampled_from(
            ["--bogus", "extra", "-x", "--", "--n", "--out"])))
    return argv, files


#: a progress line on stderr (not a terminal: a line per tenth)
PROGRESS = re.compile(r"^(sweep|simulate|level [^:]*): [0-9.]+/[0-9.]+ ")
#: what a command must not leave behind: temporary files, staging folders, chunks
LEFTOVERS = (".tmp", ".sheetsteer-partial-", ".parts", ".partial")


def prepare(root: Path, files: dict) -> set[str]:
    """The inputs the drawn paths name; returns everything there before the command."""
    (root / "config").write_text(files["config"], encoding="utf-8")
    (root / "cases").write_text(files["cases"], encoding="utf-8")
    for name, text in LEGAL_FILES.items():
        (root / name).write_text(text, encoding="utf-8")
    (root / "afolder").mkdir()
    (root / "afile").write_text("a file\n")
    return listing(root)


def listing(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


def run_in_process(argv: list[str], cwd: Path) -> tuple[int, str]:
    """main(argv) in ``cwd``: (exit code, stderr)."""
    err = io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse: a bad command line (2) or --help (0)
                code = exc.code
    finally:
        os.chdir(old)
    return code, err.getvalue()


def check_outcome(argv, code, err: str, before: set[str], after: set[str]) -> None:
    """The contract: 0, 2 or 3; a refusal is one line and leaves nothing; nothing is left
    half-written."""
    assert code in (0, 2, 3), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 2:
        *progress, last = err.strip().splitlines() or [""]
        if last.startswith("sheetsteer sweep: error: every run was "):
            # the runs ran, each row says why it is invalid: the table is whole (the one
            # exit 2 that writes, tests/test_cli_input.py), after the sweep's progress
            assert all(PROGRESS.match(line) for line in progress), (argv, err)
        else:
            assert not progress and last.startswith("sheetsteer: error: "), (argv, err)
            assert after == before, (argv, err, sorted(after - before))
    assert not [p for p in after if any(m in p for m in LEFTOVERS)], (argv, sorted(after))


def run_in_a_shell(argv: list[str], cwd: Path) -> tuple[int, str]:
    """``python -m sheetsteer.cli argv`` in ``cwd``: (exit code, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "sheetsteer.cli", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=600)
    return proc.returncode, proc.stderr


def fuzz_one(case, run) -> int:
    """Run one drawn command line with ``run`` in a fresh folder; check it; its exit code."""
    argv, files = case
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        before = prepare(root, files)
        code, err = run(argv, root)
        check_outcome(argv, code, err, before, listing(root))
    return code


@fuzz_settings(8)
@given(command_lines())
def test_random_command_lines_keep_the_exit_code_contract(case):
    code = fuzz_one(case, run_in_process)
    argv = case[0]
    event(f"{' '.join(argv[:2 if argv[0] == 'export' else 1])}: exit {code}")


@fuzz_settings(2)
@given(command_lines())
def test_random_command_lines_in_a_shell(case):
    """As a shell runs them: the exit code and stderr of the process itself."""
    fuzz_one(case, run_in_a_shell)


@fuzz_settings(2)
@given(st.data())
def test_every_option_gets_values(data):
    """The fuzzer knows a value for every option of every command (a new option that it
    cannot fill fails here, not silently left out)."""
    for parser in COMMANDS.values():
        for a in parser._actions:
            if not set(a.option_strings) & LEFT_OUT and a.nargs != 0:
                assert isinstance(data.draw(value_of(a)), str)
