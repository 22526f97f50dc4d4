"""Tests written against the survivors of the cli package's mutation sample
(docs/mutation.md), run in-process (mutmut sees no mutant in a subprocess): the lines a
command prints after its table, by hand from the result it reports."""

from __future__ import annotations

import io
from types import SimpleNamespace

from sheetsteer.cli import main
from sheetsteer.cli.report import sweep_tail


def test_a_resumed_sweep_tail_keeps_every_line():
    """A sweep that kept 2 chunks and ran 3: its plots, what was resumed, and the
    throughput, in that order, each from the result's own figures."""
    res = SimpleNamespace(chunks_skipped=2, chunks_run=3, compile_s=1.5, startup_s=0.25,
                          runs_per_s=12.34)
    assert sweep_tail(res, ("a.png", "b.png")) == [
        "  plots: a.png, b.png",
        "  resumed: 2 chunk(s) kept, 3 run now",
        "  compile/cache load 1.50 s, worker start-up 0.25 s (both excluded below)",
        "12.3 runs/s",
    ]


def test_a_sweep_with_every_run_on_disk_says_so():
    res = SimpleNamespace(chunks_skipped=4, chunks_run=0, compile_s=0.0, startup_s=0.0,
                          runs_per_s=0.0)
    assert sweep_tail(res, None) == ["  resumed: 4 chunk(s) kept, 0 run now",
                                     "  every run was on disk already: none run now"]


def test_simulate_prints_its_engine_line_then_the_files_it_wrote(tmp_path, capsys):
    """After the table `simulate` prints the engine and its run time on one line, then
    the files that are on disk afterwards on the next (no figures asked: summary.json and
    trajectory.csv)."""
    out = tmp_path / "run"
    assert main(["simulate", "--t-end", "0.2", "--no-figures", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    engine = [i for i, ln in enumerate(lines) if ln.startswith("  engine ")]
    assert len(engine) == 1 and " run time " in lines[engine[0]]
    assert lines[engine[0] + 1] == f"  wrote {out}/summary.json, trajectory.csv"
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv"]


class _Terminal(io.StringIO):
    """A stream that says it is a terminal (what a user's terminal gets)."""

    def isatty(self):
        return True


def test_a_converged_run_reads_yes_in_green_on_a_terminal():
    """The summary's verdict is coloured: "yes" in green (ANSI SGR 32), "NO" in bold red."""
    from sheetsteer.cli.report import summary_table
    from sheetsteer.scenario import paper_scenario
    from sheetsteer.simulate import simulate
    from sheetsteer.ui.console import print_table

    s = simulate(paper_scenario(t_end_s=0.2)).summary()
    for verdict, code in ((True, "\x1b[32myes"), (False, "\x1b[1;31mNO")):
        s["converged"], s["t_converged_s"] = verdict, (0.1 if verdict else None)
        term = _Terminal()
        print_table(summary_table(s), term)
        assert code in term.getvalue()


def test_export_fmu_needs_its_kind(tmp_path, capsys):
    """`export fmu` without --kind is refused by the parser (exit 2), naming --kind."""
    import pytest

    with pytest.raises(SystemExit) as exc:
        main(["export", "fmu", "--out", str(tmp_path / "a.fmu")])
    assert exc.value.code == 2
    assert "--kind" in capsys.readouterr().err
    assert not (tmp_path / "a.fmu").exists()


def test_animate_reports_its_run_and_checks_for_ctrl_c_while_it_runs(tmp_path, capsys):
    """`animate` without RUN_DIR simulates first and reports it: plain progress lines on
    stderr, the last at 100 % of the 0.2 s, and a Ctrl-C check at each report as well as
    the one once the run is over."""
    from sheetsteer.cli import build_parser
    from sheetsteer.cli.animate import build_track

    args = build_parser().parse_args(["animate", "--t-end", "0.2", "--out",
                                      str(tmp_path / "a.gif")])
    calls = []
    build_track(args, lambda: calls.append(1))
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("simulate:")]
    assert lines and lines[-1].startswith("simulate: 0.20/0.20 s (100%)")
    assert len(calls) >= 2


def test_train_resume_keeps_the_sheets_on_disk(tmp_path, capsys):
    """A finished train run again with --resume finds every chunk on disk and runs none
    (2 sheets, one chunk each: "resumed: 2 chunk(s) kept, 0 run now")."""
    out = tmp_path / "t"
    cmd = ["train", "--sheets", "2", "--ppm", "80", "--out", str(out), "--workers", "0",
           "--chunk-size", "1", "--quiet", "--no-figures"]
    assert main(cmd) == 0
    capsys.readouterr()
    assert main([*cmd[:-2], "--no-figures", "--resume"]) == 0
    text = capsys.readouterr().out
    assert "resumed: 2 chunk(s) kept, 0 run now" in text


def test_an_interrupted_sweep_with_chunks_on_disk_says_rerun_with_resume(
        tmp_path, capsys, monkeypatch):
    """Ctrl-C during a sweep that has written one chunk: one line naming the chunk kept
    and the flag that goes on from it, `--resume` (a real option of `sweep`), in-process."""
    import sheetsteer.studies.sweep as study

    out = tmp_path / "sw"

    def interrupted_sweep(n, **kw):
        parts = kw["out"].with_name(kw["out"].name + ".parts")
        parts.mkdir(parents=True)
        (parts / "chunk-00000.parquet").write_bytes(b"")
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "sweep", interrupted_sweep)
    code = main(["sweep", "--n", "2", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 130, err
    assert "1 chunk(s) of runs are kept" in err
    assert "rerun with --resume to go on from there" in err
    assert "--resume" in main_help("sweep")


def main_help(command: str) -> str:
    from sheetsteer.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[command].format_help()
