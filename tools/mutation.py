"""Run mutation testing (mutmut) on a prepared copy of the tree; see docs/mutation.md.

    python tools/mutation.py sample N PKG [PKG ...]  # a seeded random sample of N per package
    python tools/mutation.py draw N PKG [PKG ...]    # ... drawn, not run (then `resume`)
    python tools/mutation.py resume [PKG ...]        # the sample's unchecked and surviving ones
                                                     # (but the documented equivalents)
    python tools/mutation.py resume --timeouts PKG   # ... and its timed-out ones again
    python tools/mutation.py score [--sample] [--json]  # kill rate per package (of the sample)
    python tools/mutation.py table                   # the per-package table (Markdown)
    python tools/mutation.py survivors [PREFIX]      # surviving mutants, with their diffs
    python tools/mutation.py run [MUTANT_GLOB ...]   # one copy for every package, mutmut run
    python tools/mutation.py log                     # the timings of the runs so far
    python tools/mutation.py check MUTANT [PYTEST_ARGS]  # pytest on src/ with that mutant

PKG is a package's short name (``sensing``) or its full one (``sheetsteer.sensing``).

**One work directory per package** (``.mutation/<pkg>/``): the copy mutates only that
package (``only_mutate``), and mutmut's stats run (which test calls which function, with
numba off the long part of a run) runs only that package's own tests, ``OWN_TESTS`` below
(or ``MUTATION_TESTS="tests/test_a.py tests/test_b.py"``).  The score is then
conservative: a mutant killed only by another package's tests counts as a survivor.
A work directory of its own also keeps each package's cached verdicts: mutmut voids them
all when its test selection changes, which a shared directory would do at every package.

Each step (generating the mutants, the stats run, the mutants) is timed into
``.mutation/log.jsonl`` (wall and CPU seconds, the number of mutants), so that an
interrupted session can see what a package costs and ``resume`` where it stopped.

A full run is ~12,000 mutants at a few seconds each (days on two shared
cores); ``sample`` runs a uniform random sample per package instead, and
``score --sample`` reports its kill rate with a 95 % (Wilson) interval.

Why a copy: mutmut does not mutate decorated functions, and the model, the
control laws and the automaton's guards and flows are almost all ``@jitable``
kernels (plus the ``@cache``-d symbolic derivation).  ``prepare`` copies
``src/``, ``tests/`` and ``pyproject.toml`` into ``.mutation/<pkg>/`` and rewrites

    @jitable                       def f(...):
    def f(...):            ->          ...
        ...                        f = jitable(f)

(the same for ``@property`` and ``@cached_property``), which is the same
program: a decorator is that assignment.  ``@cache`` becomes a cache keyed also
by the mutant under test when that mutant is in the derivation's own module
(in mutmut's stats run, which collects which tests cover which function: derived
once, and the functions the derivation called replayed into every later test's
record), so that a value cached under one mutant is never served to another and
every test that uses a derivation is recorded as covering it.  numba cannot
compile mutmut's trampolines, so the run sets ``NUMBA_DISABLE_JIT=1``
(``tests/mutmut_support.py`` checks it) and uses one worker
(``--max-children 1``).  mutmut's state lives in ``.mutation/<pkg>/mutants``
and is reused by the next run: only changed functions are tested again.
"""

from __future__ import annotations

import ast
import functools
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / ".mutation"
WORK = BASE / "all"  # the work directory of the package at hand (see workdir())
LOG = BASE / "log.jsonl"
SCOPE = ("hybrid", "model", "control", "nips", "estimation", "sensing", "engines", "export",
         "planning", "studies", "cli", "ui")
SKIP = {"_generated.py"}

# each package's own tests: the files that test its modules by name (direct calls of its
# functions), not the end-to-end files that merely run through it.  MUTATION_TESTS
# overrides these.
OWN_TESTS = {
    "ui": ["tests/test_cli.py"],
    "sensing": ["tests/test_edge_sensors.py", "tests/test_encoders.py",
                "tests/test_acquisition.py"],
    "estimation": ["tests/test_edge_faults.py", "tests/test_luenberger.py",
                   "tests/test_observer.py", "tests/test_acquisition.py"],
    "hybrid": ["tests/test_hybrid_simulator.py", "tests/test_hybrid_properties.py",
               "tests/test_mutants_hybrid.py", "tests/test_event_features.py",
               "tests/test_automaton_dot.py"],  # HybridAutomaton.to_dot, read by Graphviz
    "nips": ["tests/test_mutants_nips.py", "tests/test_automaton_dot.py",
             "tests/test_errata.py", "tests/test_event_features.py",
             # nips/board.py's kernels against the rules they state
             "tests/test_export_bad_measurements.py::test_the_board_kernels_by_hand"],
    "control": ["tests/test_laws.py", "tests/test_mutants_control.py",
                "tests/test_reference_build.py", "tests/test_hold.py"],
    "model": ["tests/test_model.py", "tests/test_mutants_model.py",
              "tests/test_mutants_params.py"],
    "engines": ["tests/test_engine_contract.py", "tests/test_fast.py",
                "tests/test_sampled.py"],
    "export": ["tests/test_export_csource.py", "tests/test_export_templates.py",
               "tests/test_export_c.py", "tests/test_export_fmu.py",
               "tests/test_export_fmu_bad_calls.py", "tests/test_export_fmu_edges.py",
               "tests/test_export_pycontrol.py"],
    "planning": ["tests/test_plan.py", "tests/test_onboard.py"],
    "studies": ["tests/test_sweep.py", "tests/test_robustness.py", "tests/test_train.py"],
    "cli": ["tests/test_cli.py", "tests/test_cli_input.py", "tests/test_cli_out.py",
            "tests/test_animate.py", "tests/test_train_cli.py"],  # cli.animate, cli.train
}


# tests that take minutes with numba off (measured by a stats run, `log` shows the
# slowest): deselected from every package's run; each mutant they alone would kill is
# then a survivor (conservative), to be killed by a faster test
LONG_TESTS = [
    # 33-141 s each (350 s of sensing's 361 s stats run)
    "tests/test_encoders.py::test_box_corner_ends_within_spec_on_speed_encoders",
    # the C controller against the compiled loop on the compliant plant (14-19 s each,
    # 50 s of export's 232 s): the controller's C is the rigid cases' (the plant differs);
    # the rigid, faults, optimal, on-the-fly and edge-sensing cases stay
    *(f"tests/test_export_c.py::test_c_controller_agrees_with_the_compiled_loop[{case}]"
      for case in ("paper-compliant-noise", "box-compliant-noise", "optimal-compliant-faults")),
]

# tests that cannot see a mutant, deselected like LONG_TESTS: they run the code in a
# subprocess (`python -m sheetsteer.cli`, `python -c`), which imports the tree's unmutated
# source, or they need numba on (with NUMBA_DISABLE_JIT=1 they fail on the clean tree,
# which stops mutmut's run)
UNSEEN_TESTS = [
    "tests/test_fast.py::test_cache_honours_numba_cache_dir",  # numba's cache files
    "tests/test_fast.py::test_unwritable_cache_falls_back_to_memory",
    "tests/test_fast.py::test_import_does_not_compile",
    "tests/test_fast.py::test_cli_engine_flag_and_warmup",  # subprocesses, 16 s
    "tests/test_sampled.py::test_cli_rate_noise_and_target",  # 16 s
    # studies: `python -m sheetsteer.cli sweep/robustness` in a subprocess
    *(f"tests/test_sweep.py::{t}" for t in (
        "test_resume_after_a_kill_skips_written_chunks", "test_cli_sweep_bad_input_is_one_line",
        "test_library_on_the_fly_sweep_uses_the_on_the_fly_box",
        "test_ctrl_c_keeps_the_chunks_and_says_resume",
        "test_ctrl_c_on_local_workers_is_one_line")),
    "tests/test_robustness.py::test_bad_factor_is_named_before_any_run",
    "tests/test_robustness.py::test_sensing_defaults_and_command_line",
    # a Hypothesis property that fails as Python (numba off) by one ulp: the closed form's
    # time gives travel 1.9999999999999998 < 2.0 (amplitude 2, period 2, phase 1e-4)
    "tests/test_reference_build.py::"
    "test_the_closed_form_is_the_first_time_the_travel_reaches_its_target",
]


# per package: the closed-loop runs of its own test files that take minutes as Python
# (numba off): deselected from that package's run only (its unit tests stay)
PKG_LONG_TESTS = {
    # test_hold.py's runs through the hold: the issue case to 12 and 20 s, the robustness
    # study, the Python loop and the C replay (minutes each with numba off; measured: the
    # first alone ran > 300 s at load 15)
    "control": [f"tests/test_hold.py::{t}" for t in (
        "test_the_issue_case_converges_once_and_for_all",
        "test_without_the_hold_the_issue_case_converges_where_it_ends",
        "test_the_robustness_study_checks_its_verdicts_on_longer_runs",
        "test_the_study_runs_an_observer_factor",
        "test_the_python_loop_agrees_through_the_hold",
        "test_the_c_controller_replays_the_hold")]
    # the C translator reads a kernel's source, which mutmut's copy of the package has
    # rewritten into trampolines: it fails on the clean copy, which stops mutmut's run
    + ["tests/test_reference_build.py::test_the_kernel_translates_to_c"],
    "planning": ["tests/test_onboard.py::test_the_kernel_stays_in_the_c_translators_subset"],
    # export: what compares the C or an FMU with a closed-loop run simulated as Python (the
    # compiled sampled loop and the fast engine with numba off: 150-210 s each in the third
    # session's stats run, 2,710 s for its 20 mutants), the sanitizer builds and the long
    # random call sequences.  What stays: the translator and its templates, the C export's
    # builds with strict flags, its designed facts, the translated C against the Python on
    # single calls, the replay's and the CLI's refusals; the FMUs built once per file
    # (validation, parameters, the plant by hand, bad calls, the edge readings by hand,
    # the fixed rate), the python-control export's flows, poles and refusals
    "export": [
        *(f"tests/test_export_c.py::test_c_controller_agrees_with_the_compiled_loop[{case}]"
          for case in ("paper-rigid-noise", "paper-faults", "optimal-noise",
                       "on-the-fly-noise", "paper-edges-blackout")),
        *(f"tests/test_export_c.py::{t}" for t in (
            "test_c_controller_agrees_with_the_python_loop",
            "test_samples_record_what_the_controller_saw",
            "test_simulate_writes_samples_csv_beside_the_trajectory")),
        *(f"tests/test_export_fmu.py::{t}" for t in (
            "test_closed_loop_matches_simulate_rate",
            "test_closed_loop_on_the_fly_matches_simulate_rate",
            "test_controller_fmu_issues_the_recorded_commands",
            "test_controller_and_plant_connected_match_the_closed_loop")),
        *(f"tests/test_export_fmu_bad_calls.py::{t}" for t in (
            "test_random_call_sequences_follow_the_fmi_state_machine",
            "test_bad_calls_under_the_sanitizers")),
        *(f"tests/test_export_fmu_edges.py::{t}" for t in (
            "test_cosimulation_is_the_compiled_loop_on_edges",
            "test_cosimulation_registers_the_sheet_within_spec",
            "test_closed_loop_fmu_on_edges_is_simulate_sensing_edges",
            "test_closed_loop_on_edges_from_another_start",
            "test_export_fmu_takes_sensing_edges_on_the_command_line",
            "test_noisy_edge_readings_have_the_scan_noise_law",
            "test_closed_loop_on_edges_variants_are_simulate",
            "test_closed_loop_on_noisy_edges_registers_within_spec",
            "test_closed_loop_on_edges_on_the_fly_is_simulate")),
        *(f"tests/test_export_pycontrol.py::{t}" for t in (
            "test_states_are_named_and_scaled_as_in_trajectory_csv",
            "test_response_matches_the_fast_engine_over_the_modes_segment"))],
    # the studies' sweeps of many runs (the 60-run reference table, again chunked and on
    # two workers, a Dask cluster, sampled runs with noise, edge sensing), their robustness
    # studies and trains (the compiled loop at 2 kHz with noise): the first session's stats
    # run with them had not finished after 31 min.  What stays: the cases (uniform, Latin
    # hypercube, CSV and its errors), the bad inputs, a chunk task through cloudpickle, a bad
    # case in a sweep, the t_end ranges, an on-the-fly sweep of 6 runs, the resume checks,
    # a factor the study cannot take, a draw that makes no run
    "studies": [
        *(f"tests/test_sweep.py::{t}" for t in (
            "test_table_is_bit_identical_across_chunk_sizes",
            "test_table_is_bit_identical_with_two_local_workers",
            "test_dask_local_cluster_survives_a_killed_worker",
            "test_each_sampled_run_meets_its_own_noise_whatever_the_chunking_and_workers",
            "test_a_continuous_sweep_has_no_sensor_seed_column",
            "test_sweep_on_estimates_rows_carry_the_estimation_keys")),
        *(f"tests/test_robustness.py::{t}" for t in (
            "test_small_study_writes_yield_table_and_plot",
            "test_an_interrupted_study_resumes_without_running_finished_levels",
            "test_cli_robustness_labels_its_levels_and_resumes",
            "test_coarser_pixel_pitch_never_improves_the_estimation_of_y",
            "test_sensing_study_rows_do_not_depend_on_the_workers")),
        *(f"tests/test_train.py::{t}" for t in (
            "test_a_train_sheet_is_the_single_on_the_fly_run_of_its_window",
            "test_the_table_does_not_depend_on_chunks_or_workers",
            "test_late_and_not_registered_sheets_are_counted_with_their_reasons",
            "test_the_summary_and_files_agree_with_the_table",
            "test_an_interrupted_train_resumes_to_the_same_table"))],
    # the estimators' closed-loop runs (the stuck_runs and blackout_runs fixtures, the box
    # and on-the-fly registrations, the CLI): the last session's stats run with them had
    # not finished after 68 min; the unit tests of the four files stay, and one run, the
    # stuck sensor let back (the rule issue 19 names as missed by the fast suite)
    "estimation": [
        *(f"tests/test_edge_faults.py::{t}" for t in (
            "test_a_stuck_sensor_is_isolated_and_the_run_ends_within_its_bound",
            "test_the_isolated_direction_is_dead_reckoned_within_its_grown_sigma",
            "test_healthy_paper_scenario_isolates_nothing_and_is_unchanged",
            "test_no_false_alarm_over_the_box",
            "test_python_and_compiled_loops_agree_on_a_stuck_sensor",
            "test_isolation_is_recorded_per_sample_in_samples_csv",
            "test_a_nip_slip_is_not_isolated_as_a_sensor_fault",
            "test_a_bias_within_the_gate_is_kept_out_by_the_track_test")),
        *(f"tests/test_luenberger.py::{t}" for t in (
            "test_python_and_compiled_loops_agree_on_the_luenberger_observer",
            "test_luenberger_sigma_grows_while_blind_and_bounds_its_error",
            "test_cli_observer_flag")),
        *(f"tests/test_observer.py::{t}" for t in (
            "test_nees_is_consistent_on_seeded_runs",
            "test_covariance_grows_honestly_while_blind",
            "test_blackout_mid_q1_is_survived")),
        *(f"tests/test_acquisition.py::{t}" for t in (
            "test_box_corner_with_a_side_edge_out_of_view",
            "test_on_the_fly_registers_within_300_mm"))],
}


def short(pkg: str) -> str:
    """``sheetsteer.sensing`` or ``sensing`` -> ``sensing`` (checked against SCOPE)."""
    name = pkg.removeprefix("sheetsteer.")
    if name not in SCOPE:
        raise SystemExit(f"package: {pkg!r} is not one of {', '.join(SCOPE)}")
    return name


def workdir(pkg: str | None) -> Path:
    """Point WORK at the package's work directory (``all`` for every package at once)."""
    global WORK
    WORK = BASE / (short(pkg) if pkg else "all")
    return WORK


def tests_of(pkg: str | None) -> list[str]:
    """The test files a package's run uses: MUTATION_TESTS, else OWN_TESTS[pkg]."""
    env = os.environ.get("MUTATION_TESTS", "").split()
    files = env or (OWN_TESTS[short(pkg)] if pkg else [])
    kills = f"tests/test_mutation_kills_{short(pkg)}.py" if pkg else ""
    if not env and kills and (ROOT / kills).is_file():  # the tests written against survivors
        files = [*files, kills]
    long = LONG_TESTS + UNSEEN_TESTS + (PKG_LONG_TESTS.get(short(pkg), []) if pkg else [])
    return files + [a for t in long if t.split("::")[0] in files for a in ("--deselect", t)]


def packages_done() -> list[str]:
    """The packages with a work directory (prepared before)."""
    return sorted(p.name for p in BASE.glob("*/") if p.name in SCOPE)


def log(pkg: str | None, step: str, wall: float, cpu: float, **extra) -> None:
    """Append one timed step to LOG (and print it)."""
    BASE.mkdir(exist_ok=True)
    row = dict(utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), pkg=pkg or "all",
               step=step, wall_s=round(wall, 1), cpu_s=round(cpu, 1), **extra)
    with LOG.open("a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
    print(f"[mutation log] {json.dumps(row)}", flush=True)


def timed(fn, *args, **kwargs):
    """fn's result, wall seconds, and the CPU seconds of this process and its children."""
    t0, c0 = time.perf_counter(), os.times()
    out = fn(*args, **kwargs)
    c1 = os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system) + (c1.children_user - c0.children_user) \
        + (c1.children_system - c0.children_system)
    return out, time.perf_counter() - t0, cpu
REWRITE = {"jitable", "property", "cached_property", "cache"}

CACHE_HELPER = '''

def _mutation_cache(fn):
    """functools.cache, keyed also by the mutant (in mutmut's stats run: once, its trampoline
    hits replayed at every call)."""
    import functools as _ft
    import os as _os

    @_ft.cache
    def keyed(_mutant, _test, *args):
        return fn(*args)

    hits_of = {}  # args -> the trampolines the derivation hit when it ran (stats run)

    def stats_run(args):
        # mutmut's stats run: derived once for the whole run (not once per test: the model's
        # took 66-98 s a test), and every later call replays the functions the derivation
        # called into mutmut's record of the running test, so that each test using it is
        # still recorded as covering them
        try:
            from mutmut.state import state as _state
            hits = _state()._stats
        except (ImportError, AttributeError):  # another mutmut: a derivation per test
            test = _os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0]
            return keyed("", test, *args)
        if args in hits_of:
            hits.update(hits_of[args])
            return keyed("", "", *args)
        before = set(hits)
        hits.clear()
        try:
            out = keyed("", "", *args)
        finally:
            new = set(hits)
            hits.update(before)
        hits_of[args] = new
        return out

    @_ft.wraps(fn)
    def cached(*args):
        mutant = _os.environ.get("MUTANT_UNDER_TEST", "")
        if mutant == "stats":
            return stats_run(args)
        if not mutant.startswith(__name__ + "."):
            mutant = ""  # a derivation only depends on mutants of its own module
        return keyed(mutant, "", *args)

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
        # @jitable, and @jitable(refcount=False): the decorator a call's value
        called = isinstance(dec, ast.Call) and isinstance(dec.func, ast.Name)
        name = dec.func.id if called else getattr(dec, "id", None)
        if name not in REWRITE or (called and name == "cache"):
            continue
        wrapper = "_mutation_cache" if name == "cache" else ast.unparse(dec)
        indent = re.match(r"\s*", lines[dec.lineno - 1]).group(0)
        edits.append((dec.lineno - 1, node.end_lineno, indent, node.name, wrapper,
                      dec.end_lineno - dec.lineno + 1))
    for dec_i, end_i, indent, name, wrapper, n_dec in sorted(edits, reverse=True):
        lines.insert(end_i, f"{indent}{name} = {wrapper}({name})\n")
        del lines[dec_i:dec_i + n_dec]
    out = "".join(lines)
    if any(e[4] == "_mutation_cache" for e in edits):
        # the helper goes after the imports, before the first function that uses it
        first = min(e[0] for e in edits if e[4] == "_mutation_cache")
        head = "".join(lines[:first]).rstrip("\n")
        out = head + "\n" + CACHE_HELPER + "\n\n" + "".join(lines[first:])
    compile(out, "<rewritten>", "exec")
    return out


def prepare(pkg: str | None = None) -> Path:
    """Copy src/, tests/, docs/, pyproject.toml and README.md into the package's work
    directory (every package's: ``.mutation/all``); only that package is mutated, against
    ``tests_of(pkg)`` (all tests when empty); rewrite decorators."""
    workdir(pkg)
    WORK.mkdir(parents=True, exist_ok=True)
    for name in ("src", "tests"):
        shutil.rmtree(WORK / name, ignore_errors=True)
        shutil.copytree(ROOT / name, WORK / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]", "*.stamp"))
    shutil.rmtree(WORK / "docs", ignore_errors=True)
    shutil.copytree(ROOT / "docs", WORK / "docs")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, WORK / name)
    tests = tests_of(pkg)
    toml = WORK / "pyproject.toml"
    text = toml.read_text(encoding="utf-8")
    if tests:  # a run against these test files only (e.g. one package's own tests)
        missing = [t for t in tests if not t.startswith("-") and "::" not in t
                   and not (ROOT / t).is_file()]
        if missing:
            raise SystemExit(f"MUTATION_TESTS: no such test file: {' '.join(missing)}")
        text, n_sub = re.subn(r"pytest_add_cli_args_test_selection = \[.*?\n\]",
                              "pytest_add_cli_args_test_selection = "
                              + json.dumps(tests), text, flags=re.S)
        if n_sub != 1:
            raise SystemExit("MUTATION_TESTS: no test selection in pyproject.toml to replace")
    # mutmut's CPU limit for a mutant is 4 x (its tests' time in the stats run +
    # timeout_constant); a mutant's child pays imports and first calls that the stats run
    # paid once for all tests (seen: an error message's case, 4.5 s of tests, stopped at
    # 22 CPU s), so the constant is 30 s, not 1 s: a timeout then means a slower program
    if "timeout_constant" not in text:
        text = text.replace("timeout_multiplier =", "timeout_constant = 30.0\n"
                            "timeout_multiplier =", 1)
    if pkg:  # mutate this package only: a far shorter generation step
        text, n_sub = re.subn(r"only_mutate = \[.*?\n\]",
                              f'only_mutate = ["src/sheetsteer/{short(pkg)}/*"]', text,
                              flags=re.S)
        if n_sub != 1:
            raise SystemExit("mutation: no only_mutate in pyproject.toml to replace")
    toml.write_text(text, encoding="utf-8")
    n = 0
    for name in SCOPE:
        for path in sorted((WORK / "src" / "sheetsteer" / name).rglob("*.py")):
            if path.name in SKIP:
                continue
            text = path.read_text(encoding="utf-8")
            new = rewrite(text)
            if new != text:
                path.write_text(new, encoding="utf-8")
                # the source's own time: mutmut makes a file's mutants again (and forgets
                # their verdicts) when the file is newer than them, which a fresh rewrite
                # would be at every prepare (every resume)
                st = (ROOT / path.relative_to(WORK)).stat()
                os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
                n += 1
    print(f"prepared {WORK} ({n} files with decorators rewritten; tests: "
          f"{' '.join(tests) or 'all'})")
    return WORK


# numba off; one thread per BLAS (a second thread would double a mutant's CPU time, which
# mutmut's limit counts, on a machine whose cores are shared)
RUN_ENV = {"NUMBA_DISABLE_JIT": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}


def mutmut(*args: str, capture: bool = False) -> subprocess.CompletedProcess:
    exe = shutil.which("mutmut") or str(Path(sys.executable).with_name("mutmut"))
    env = {**os.environ, **RUN_ENV}
    return subprocess.run([exe, *args], cwd=WORK, env=env, text=True,
                          capture_output=capture, check=False)


GENERATE = """
import os
os.environ["MUTANT_UNDER_TEST"] = "mutant_generation"
from mutmut import __main__ as m
from mutmut.configuration import config, get_mutants_dir
config()
os.makedirs(get_mutants_dir(), exist_ok=True)
m.copy_src_dir(); m.copy_also_copy_files(); m.setup_source_paths()
m.store_lines_covered_by_tests()
m.create_mutants(1)
"""


def generate() -> None:
    """Make the mutants (mutmut's first step) without running anything: the sample is
    drawn from them before the stats run.  Uses mutmut's own functions (3.10)."""
    env = {**os.environ, **RUN_ENV}
    proc = subprocess.run([sys.executable, "-c", GENERATE], cwd=WORK, env=env, check=False)
    if proc.returncode:
        raise SystemExit(f"mutation: generating the mutants failed in {WORK}")


def selection() -> str:
    """The test selection of WORK's copy (what its verdicts were measured with)."""
    m = re.search(r"pytest_add_cli_args_test_selection = (\[.*?\])\n",
                  (WORK / "pyproject.toml").read_text(encoding="utf-8"))
    return " ".join(json.loads(m[1])) if m else "?"


def stats_seconds() -> float | None:
    """The stats run's duration as mutmut recorded it (None before one)."""
    try:
        data = json.loads((WORK / "mutants" / "mutmut-stats.json").read_text())
    except (OSError, ValueError):
        return None
    return data.get("stats_time")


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


def all_results() -> dict[str, str]:
    """results() over every package's work directory."""
    out = {}
    for pkg in packages_done() or [None]:
        workdir(pkg)
        if (WORK / "mutants").is_dir():
            out.update(results())
    return out


def score() -> dict:
    """Kill rate per package: killed (incl. timeouts) / all tested mutants."""
    by_pkg: dict[str, Counter] = {}
    for name, status in all_results().items():
        if status == "not checked":
            continue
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
def sample_file(pkg: str) -> Path:
    return WORK / f"sample-sheetsteer.{short(pkg)}.txt"


def sample(n: int, pkg: str) -> list[str]:
    """A seeded uniform sample of n mutants of the package, saved next to mutmut's state."""
    import random

    full = f"sheetsteer.{short(pkg)}"
    pool = sorted(m for m in results() if package_of(m) == full)
    pick = sorted(random.Random(f"{SAMPLE_SEED}-{full}").sample(pool, min(n, len(pool))))
    sample_file(pkg).write_text("\n".join(pick) + "\n")
    return pick


def run_sample(pkg: str, names: list[str], step: str) -> int:
    """mutmut run on these mutants in the package's work directory, timed into LOG."""
    before = stats_seconds()
    proc, wall, cpu = timed(mutmut, "run", "--max-children", "1", *names)
    after = stats_seconds()
    res = results()
    c = Counter(res.get(m, "not checked") for m in names)
    slowest = {}
    try:
        durations = json.loads((WORK / "mutants" / "mutmut-stats.json").read_text())
        slowest = dict(sorted(((t, round(d, 1)) for t, d in
                               durations["duration_by_test"].items()),
                              key=lambda x: -x[1])[:3])
    except (OSError, ValueError, KeyError):
        pass
    log(pkg, step, wall, cpu, mutants=len(names), slowest_tests=slowest,
        stats_s=round(after, 1) if after is not None and after != before else 0.0,
        tests=selection(), **dict(c))
    return proc.returncode


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / d
    return (c - h, c + h)


# argparse's display-only arguments: what `--help` prints, never what a command line parses
HELP_KEYWORDS = {"help", "metavar", "description", "epilog", "title", "usage"}
HELP_CALLS = {"add_argument_group"}  # (title, description) may be positional
# the cli's option builders (cli/parser.py, cli/animate.py): the arguments, by position and
# by name, that they pass only into help= (read from their source)
HELP_HELPERS = {"config_options": {0: "text"}, "pose_options": {0: "t_end"},
                "reference_options": {0: "text"}, "loop_options": {0: "each_run"},
                "quiet_options": {0: "text"}, "out_options": {1: "writes", 2: "old"},
                "runs_options": {1: "n_help", 2: "resume"}, "animate_option": {0: "what"}}


def _strip_help(fn: ast.AST) -> str:
    """fn's AST without the name and the display-only arguments of its calls."""
    fn = ast.parse(ast.unparse(fn)).body[0]  # a copy
    fn.name = "f"
    for node in ast.walk(fn):
        if isinstance(node, ast.Call):
            node.keywords = [k for k in node.keywords if k.arg not in HELP_KEYWORDS]
            name = getattr(node.func, "attr", getattr(node.func, "id", None))
            if name in HELP_CALLS:
                node.args = []
            for i, kw in HELP_HELPERS.get(name, {}).items():
                node.keywords = [k for k in node.keywords if k.arg != kw]
                if i < len(node.args):
                    node.args[i] = ast.Constant("help")
    return ast.dump(fn)


def help_only(mutant: str) -> bool:
    """Whether the mutant changes only help text: its function, with the display-only
    arguments (``HELP_KEYWORDS``; a group's title and description) of every call removed,
    is the original function with the same removed.  Such a mutant changes what ``--help``
    prints and nothing that argparse parses (read from mutmut's mutated module in WORK)."""
    module, _, func = mutant.rpartition(".")
    fns = _functions(WORK / "mutants" / "src" / Path(*module.split(".")).with_suffix(".py"))
    orig = func.rsplit("__mutmut_", 1)[0] + "__mutmut_orig"
    return (func in fns and orig in fns
            and _strip_help(fns[func]) == _strip_help(fns[orig]))


@functools.cache
def _functions(path: Path) -> dict[str, ast.FunctionDef]:
    """The functions of a mutated module by name (empty if it cannot be read)."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (OSError, SyntaxError):
        return {}
    return {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


EQUIVALENT_DOC = ROOT / "docs" / "mutation.md"


def equivalent() -> set[str]:
    """Mutants documented as equivalent: the names in backticks in the section
    "## Equivalent mutants" of docs/mutation.md (one line each, with the reason)."""
    text = EQUIVALENT_DOC.read_text(encoding="utf-8")
    m = re.search(r"^## Equivalent mutants\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    return set(re.findall(r"`(sheetsteer\.[^`]+__mutmut_\d+)`", m.group(1))) if m else set()


def sample_score() -> dict:
    """sample_score_here() over every package's work directory."""
    table = {}
    for pkg in packages_done():
        workdir(pkg)
        table.update(sample_score_here(quiet_total=True))
    tot = Counter()
    for row in table.values():
        tot.update({k: row[k] for k in ("tested", "killed", "equivalent", "sampled",
                                        "help_text")})
    if tot["tested"]:
        table["all"] = r = total_row(tot)
        print(f"{'all':20s} {r['killed']:3d} killed of {r['tested']:3d} (sample "
              f"{r['sampled']}), {r['equivalent']} equivalent, {r['help_text']} help text: "
              f"excl. them {r['excl_equiv']}%")
    return table


def total_row(tot: Counter) -> dict:
    """The overall row: killed / (tested - equivalent - help text), with its interval."""
    k, n = tot["killed"], tot["tested"] - tot["equivalent"] - tot["help_text"]
    lo, hi = wilson(k, n)
    return dict(tot, ci95=(round(100 * lo, 1), round(100 * hi, 1)),
                excl_equiv=round(100.0 * k / n, 1) if n > 0 else None)


def sample_score_here(quiet_total: bool = False) -> dict:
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
        # help-text mutants (help_only) are a class apart, killed or not: out of the score
        helps = [m for m in tested_names if m not in equiv and help_only(m)]
        is_killed = [m for m in tested_names
                     if res[m] in ("killed", "timeout") and m not in equiv]
        killed = sum(1 for m in is_killed if m not in helps)
        tested = len(tested_names)
        row = dict(c, sampled=len(names), of=sum(1 for m in res if package_of(m) == pkg),
                   tests=selection(), tested=tested, killed=killed, equivalent=len(eq),
                   equivalent_timed_out=sum(1 for m in eq if res[m] == "timeout"),
                   help_text=len(helps), help_killed=sum(1 for m in helps if m in is_killed))
        lo, hi = wilson(len(is_killed), tested)
        row["raw"] = round(100.0 * len(is_killed) / tested, 1) if tested else None
        row["ci95"] = (round(100 * lo, 1), round(100 * hi, 1))
        n = tested - len(eq) - len(helps)
        row["excl_equiv"] = round(100.0 * killed / n, 1) if n > 0 else None
        table[pkg] = row
        tot.update(tested=tested, killed=killed, equivalent=len(eq), sampled=len(names),
                   help_text=len(helps))
        print(f"{pkg:20s} {len(is_killed):3d} / {tested:3d} killed (sample {len(names)} of "
              f"{row['of']}): raw {row['raw']}% [{100 * lo:.1f}, {100 * hi:.1f}], "
              f"{len(eq)} equivalent, {len(helps)} help text, excl. them "
              f"{row['excl_equiv']}%  {dict(c)}")
    if tot["tested"] and not quiet_total:
        table["all"] = total_row(tot)
    return table


def markdown_table(table: dict) -> None:
    """The sample's per-package table, in Markdown: the score and its 95 % (Wilson)
    interval are over the sample without the documented equivalents."""
    print("| package | mutants | sampled | killed | survived | equivalent | help text "
          "| score | 95 % interval | tests used |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for pkg, r in table.items():
        if pkg == "all":
            continue
        n = r["tested"] - r["equivalent"] - r["help_text"]
        lo, hi = wilson(r["killed"], n)
        tests = " ".join(f"`{t.removeprefix('tests/')}`" for t in r["tests"].split()
                         if t.startswith("tests/") and "::" not in t)
        print(f"| `{pkg}` | {r['of']} | {r['sampled']} | {r['killed']} | "
              f"{n - r['killed']} | {r['equivalent']} | {r['help_text']} | "
              f"**{100.0 * r['killed'] / n:.1f} %** | [{100 * lo:.1f}, {100 * hi:.1f}] | "
              f"{tests} |" if n else f"| `{pkg}` | {r['of']} | {r['sampled']} | - | - | - | - "
              f"| - | - | {tests} |")
    r = table.get("all")
    if r:
        n = r["tested"] - r["equivalent"] - r["help_text"]
        lo, hi = wilson(r["killed"], n)
        print(f"| all | | {r['sampled']} | {r['killed']} | {n - r['killed']} | "
              f"{r['equivalent']} | {r['help_text']} | **{100.0 * r['killed'] / n:.1f} %** | "
              f"[{100 * lo:.1f}, {100 * hi:.1f}] | |")


def survivors(prefix: str = "") -> None:
    for pkg in packages_done() or [None]:
        workdir(pkg)
        if not (WORK / "mutants").is_dir():
            continue
        for name, status in sorted(results().items()):
            if status in ("survived", "no tests") and name.startswith(prefix):
                print(f"## {name} ({status})")
                print(mutmut("show", name, capture=True).stdout)


def apply_hunk(src: list[str], lines: list[str], indent: str, mutant: str) -> list[str]:
    """src (a module's lines) with one hunk of ``mutmut show`` applied.  mutmut shows a
    method dedented by ``indent``, but not the continuation lines of its docstring (a
    string's content), so an old line matches the source with or without ``indent``;
    the hunk's old lines must match at exactly one place."""
    old = [ln[1:] for ln in lines if ln[0] in " -"]

    def fits(i: int) -> bool:
        return all(src[i + j].rstrip() in ((indent + o).rstrip(), o.rstrip()) if o.strip()
                   else not src[i + j].strip() for j, o in enumerate(old))
    at = [i for i in range(len(src) - len(old) + 1) if fits(i)]
    if len(at) != 1:
        raise SystemExit(f"check: the diff of {mutant} does not apply to src/")
    out, i = src[:at[0]], at[0]
    for ln in lines:
        if ln[0] == " ":
            out.append(src[i])
        if ln[0] in " -":
            i += 1
        elif ln[0] == "+":
            out.append(indent + ln[1:] if ln[1:].strip() else "")
    return out + src[i:]


def check(mutant: str, pytest_args: list[str]) -> int:
    """Apply one mutant's diff (``mutmut show``) to a scratch copy of src/ and run pytest
    on it (numba off, with the mutation plugin, as mutmut runs it): a test written to
    kill the mutant must fail here, and pass on the real tree."""
    import tempfile

    pkg = package_of(mutant)
    workdir(short(pkg))
    diff = mutmut("show", mutant, capture=True).stdout
    diff = diff[diff.index("--- "):] if "--- " in diff else ""
    if not diff:
        raise SystemExit(f"check: no diff for {mutant} in {WORK}")
    indent = "    " if "ǁ" in mutant else ""  # mutmut shows a method dedented
    target = re.search(r"^\+\+\+ (\S+)", diff, re.M)[1]
    hunks = re.split(r"^@@[^\n]*\n", diff.split("\n", 2)[2], flags=re.M)[1:]
    with tempfile.TemporaryDirectory(prefix="mutant-") as tmp:
        shutil.copytree(ROOT / "src", Path(tmp) / "src",
                        ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]"))
        path = Path(tmp) / target
        src = path.read_text(encoding="utf-8").splitlines()
        for hunk in hunks:  # each hunk's old lines, found once in the source, replaced
            lines = [ln or " " for ln in hunk.splitlines() if ln[:1] in ("", " ", "+", "-")]
            src = apply_hunk(src, lines, indent, mutant)
        text = "\n".join(src) + "\n"
        path.write_text(text, encoding="utf-8")
        # numba off, as in the mutation run (a scratch copy would recompile every kernel)
        env = {**os.environ, "PYTHONPATH": f"{Path(tmp) / 'src'}{os.pathsep}{ROOT}",
               "NUMBA_DISABLE_JIT": "1"}
        return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                               "-p", "tests.mutmut_support", *pytest_args], cwd=ROOT, env=env,
                              check=False).returncode


def sampled(pkg: str) -> bool:
    """Whether the log has a finished sample run of the package."""
    if not LOG.is_file():
        return False
    return any(r.get("pkg") == short(pkg) and r.get("step") == "sample"
               for r in map(json.loads, LOG.read_text(encoding="utf-8").splitlines()))


def show_log() -> None:
    """The timed steps so far, one line each."""
    if not LOG.is_file():
        print("no runs logged yet")
        return
    for line in LOG.read_text(encoding="utf-8").splitlines():
        r = json.loads(line)
        rest = {k: v for k, v in r.items() if k not in ("utc", "pkg", "step", "wall_s",
                                                         "cpu_s", "tests")}
        print(f"{r['utc']} {r['pkg']:11s} {r['step']:9s} wall {r['wall_s']:7.1f} s  "
              f"cpu {r['cpu_s']:7.1f} s  {rest}")


def main(argv: list[str]) -> int:
    cmd, rest = (argv[0], argv[1:]) if argv else ("help", [])
    if cmd == "prepare":
        prepare(rest[0] if rest else None)
    elif cmd == "run":  # every package in one copy, against the whole selection
        prepare()
        return mutmut("run", "--max-children", "1", *rest).returncode
    elif cmd == "draw":  # the sample without its run: write its kill tests first
        for pkg in rest[1:]:
            prepare(pkg)
            _, wall, cpu = timed(generate)
            names = sample(int(rest[0]), pkg)
            log(pkg, "generate", wall, cpu, mutants=len(results()), sampled=len(names))
            print("\n".join(names))
    elif cmd == "sample":
        n, rc = int(rest[0]), 0
        for pkg in rest[1:]:
            if sampled(pkg) and not os.environ.get("MUTATION_AGAIN"):
                print(f"{short(pkg)}: sampled before (see `log`); `resume` it, or set "
                      "MUTATION_AGAIN=1 to draw and run it again")
                continue
            prepare(pkg)
            _, wall, cpu = timed(generate)
            names = sample(n, pkg)
            log(pkg, "generate", wall, cpu, mutants=len(results()), sampled=len(names))
            rc = run_sample(pkg, names, "sample") or rc
        return rc
    elif cmd == "resume":  # after new tests, or an interrupted sample
        rc = 0
        again = ("killed",) if "--timeouts" in rest else ("killed", "timeout")
        rest = [p for p in rest if p != "--timeouts"]
        for pkg in [short(p) for p in rest] or packages_done():
            workdir(pkg)
            if not sample_file(pkg).is_file():
                print(f"{pkg}: no sample drawn yet")
                continue
            res, equiv = results(), equivalent()
            # a new test file in the selection (tests/test_mutation_kills_PKG.py): mutmut
            # then voids every verdict, so the whole sample runs again
            toml = (WORK / "pyproject.toml").read_text(encoding="utf-8")
            reset = f"pytest_add_cli_args_test_selection = {json.dumps(tests_of(pkg))}" \
                not in toml
            # documented equivalents are not run again (a survivor's run takes all its tests)
            names = [m for m in sample_file(pkg).read_text().split()
                     if (reset or res.get(m) not in again) and m not in equiv
                     and m in res]  # m not in res: no longer a mutant of today's code
            print(f"{pkg}: {len(names)} mutants of the sample to (re)run")
            if names:
                prepare(pkg)
                rc = run_sample(pkg, names, "resume") or rc
                # mutmut forgets the verdicts of the mutants a changed test file covers
                # (its test_file_hashes) when the run starts: run those again too
                res = results()
                lost = [m for m in sample_file(pkg).read_text().split()
                        if res.get(m) == "not checked" and m not in equiv and m not in names]
                if lost:
                    print(f"{pkg}: {len(lost)} verdicts forgotten by mutmut, run again")
                    rc = run_sample(pkg, lost, "resume") or rc
        return rc
    elif cmd == "score":
        table = sample_score() if "--sample" in rest else score()
        if "--json" in rest:
            json.dump(table, sys.stdout, indent=1)
    elif cmd == "table":  # the per-package table of docs/mutation.md
        markdown_table(sample_score())
    elif cmd == "survivors":
        survivors(rest[0] if rest else "")
    elif cmd == "log":
        show_log()
    elif cmd == "check":
        return check(rest[0], rest[1:])
    else:
        print(__doc__)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
