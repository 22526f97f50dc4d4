"""Tests written against the survivors of the ui package's mutation sample
(docs/mutation.md), each against an independent fact: the documented contract of the
progress line (rate and time left by hand), rich's rendering of markup, of a colour
and of its box styles, and the two-press rule of Ctrl-C."""

from __future__ import annotations

import io

import pytest
from rich.text import Text

from sheetsteer.ui.console import (
    ProgressBar,
    _rate,
    _RateColumn,
    columns_table,
    console_for,
    print_table,
)
from sheetsteer.ui.interrupt import CtrlC


class _Terminal(io.StringIO):
    """A stream that says it is a terminal (what a user's terminal gets)."""

    def isatty(self):
        return True


def test_plain_progress_line_gives_the_time_left_by_hand_below_one_per_second():
    """10 of 100 runs after 20 s: 0.5 runs/s, so 90 runs are 180 s away."""
    buf = io.StringIO()
    bar = ProgressBar("sweep", 100, "runs", stream=buf, number=".0f")
    bar.update(10, elapsed=20.0)
    assert buf.getvalue() == "sweep: 10/100 runs (10%), 0.5 runs/s, ETA 180 s\n"


def test_plain_progress_of_nothing_to_do_reports_done_without_dividing_by_zero():
    """A job of total 0 is complete: one line at 100 %, no rate (nothing was done)."""
    buf = io.StringIO()
    bar = ProgressBar("sweep", 0, "runs", stream=buf, number=".0f")
    bar.update(0, elapsed=1.0)
    assert buf.getvalue() == "sweep: 0/0 runs (100%)\n"


def test_a_rate_of_one_per_second_has_its_decimal():
    """One decimal from 1 up, two significant digits below 1 (the docstring's rule)."""
    assert _rate(1.0) == "1.0"
    assert _rate(0.99) == "0.99"


def test_the_rate_column_is_cyan_on_a_terminal():
    """The rate is drawn in cyan: ANSI SGR 36 around its text."""

    class Task:
        finished_speed, speed = None, 2.5

    text = _RateColumn("runs").render(Task())
    term = _Terminal()
    console_for(term).print(text)  # a colour terminal
    assert "\x1b[36m2.5 runs/s" in term.getvalue()


def test_a_terminal_progress_bar_draws_its_bar():
    """The rich bar has a bar: a run of rich's bar glyph (U+2501) once half done."""
    term = _Terminal()
    with ProgressBar("sweep", 10, "runs", stream=term, number=".0f") as bar:
        bar.update(5)
    assert "\u2501\u2501\u2501" in term.getvalue()


def test_a_column_table_on_a_terminal_rules_its_header():
    """On a terminal the header row is ruled (rich's SIMPLE_HEAD box: a line of U+2500)."""
    term = _Terminal()
    print_table(columns_table([("a", "left"), ("b", "right")], [["1", "2"]]), term)
    assert "\u2500\u2500" in term.getvalue()


def test_a_plain_console_renders_markup():
    """console_for on a pipe renders rich markup as plain text: the tags go."""
    buf = io.StringIO()
    console_for(buf).print("[bold]done[/bold]")
    assert buf.getvalue() == "done\n"


def test_a_second_ctrl_c_interrupts_at_once():
    """The first press only sets the flag; the second raises KeyboardInterrupt."""
    c = CtrlC()
    c._handler(2, None)
    assert c.pressed
    with pytest.raises(KeyboardInterrupt):
        c._handler(2, None)
    with pytest.raises(KeyboardInterrupt):
        c.check()


def test_a_cell_is_literal_text():
    """A str cell is not markup: its brackets stay (the plain table shows them)."""
    buf = io.StringIO()
    print_table(columns_table([("name", "left")], [["[bold]x"], [Text("y")]]), buf)
    assert "[bold]x" in buf.getvalue()


def test_a_plain_console_has_no_colour_system_even_in_a_notebook(monkeypatch):
    """Plain means no colour wherever it runs: rich picks TRUECOLOR by itself inside
    Jupyter, so console_for must say None outright (rich's ``color_system`` is None)."""
    import rich.console

    monkeypatch.setattr(rich.console, "_is_jupyter", lambda: True)
    assert console_for(io.StringIO()).color_system is None


def test_a_columns_table_pads_two_spaces_before_each_column_and_none_after():
    from rich.console import Console

    from sheetsteer.ui.console import columns_table

    c = Console(width=40, record=True, color_system=None)
    c.print(columns_table([("a", "left"), ("bb", "right")], [["1", "22"], ["333", "4"]]))
    lines = c.export_text().splitlines()
    # the right-justified last column ends each line: no padding after it
    assert [ln.rstrip() == ln for ln in lines] == [True] * 4
    assert lines[0].endswith("bb") and lines[2].endswith("22") and lines[3].endswith(" 4")
    assert lines[2].startswith("  1") and lines[3].startswith("  333")  # two before


def test_a_rate_column_without_a_speed_shows_nothing():
    from types import SimpleNamespace

    from sheetsteer.ui.console import _RateColumn

    col = _RateColumn("runs")
    assert col.render(SimpleNamespace(finished_speed=None, speed=None)).plain == ""
    assert col.render(SimpleNamespace(finished_speed=None, speed=2.5)).plain.endswith(" runs/s")


def test_a_ctrl_c_block_begins_with_no_ctrl_c_seen():
    from sheetsteer.ui.interrupt import CtrlC

    try:
        with CtrlC() as c:
            assert not c.pressed
            c.check()  # nothing pressed: no KeyboardInterrupt
    except KeyboardInterrupt:  # caught, or pytest would stop as if the user had pressed it
        pytest.fail("CtrlC raised KeyboardInterrupt without a Ctrl-C")
