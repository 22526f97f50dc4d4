"""What the command line shows while it works: progress bars and tables, drawn by rich.

On a terminal a progress bar shows the rate and the time left, and tables are
drawn with colour.  When the stream is not a terminal (a pipe, a log file, CI)
the same information is plain text: a progress line per ~10 % and tables
without borders, colours or any ANSI escape code, with no trailing blanks.
"""

from __future__ import annotations

import io
import math
import sys
import time
from typing import TextIO

from rich import box
from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    ProgressColumn,
    TaskProgressColumn,
    TextColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

#: width given to rich when the output is not a terminal (no wrapping of long rows)
PLAIN_WIDTH = 200
#: a plain progress line is printed each time this fraction of the work is done
PLAIN_STEP = 0.1


def is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # a closed or unusual stream
        return False


def console_for(stream: TextIO) -> Console:
    """A rich console on ``stream``: styled on a terminal, plain (no escape codes) otherwise."""
    if is_terminal(stream):
        return Console(file=stream, highlight=False)
    return Console(file=stream, color_system=None, force_terminal=False, width=PLAIN_WIDTH,
                   highlight=False, emoji=False, markup=True)


def _cell(v: str | Text) -> Text:
    """A cell as it is: a str is literal text (no rich markup), a Text keeps its style."""
    return Text(v) if isinstance(v, str) else v


def key_value_table(rows: list[tuple[str, str | Text]]) -> Table:
    """A two-column table, name then value, with no header (the summaries' layout)."""
    t = Table(show_header=False, box=None, padding=(0, 0, 0, 2), show_edge=False)
    t.add_column(style="bold", no_wrap=True)
    t.add_column(no_wrap=True)
    for k, v in rows:
        t.add_row(_cell(k), _cell(v))
    return t


def columns_table(headers: list[tuple[str, str]], rows: list[list[str | Text]]) -> Table:
    """A table with a header row; ``headers`` are (title, justify) pairs."""
    t = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 0, 0, 2), header_style="bold")
    for title, justify in headers:
        t.add_column(_cell(title), justify=justify, no_wrap=True)
    for r in rows:
        t.add_row(*(_cell(v) for v in r))
    return t


def render_plain(table: Table) -> str:
    """The table as plain text: no borders, colours or escape codes, no trailing blanks."""
    buf = io.StringIO()
    table.box = None  # the header row stays; the rules go
    console_for(buf).print(table)
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines())


def print_table(table: Table, stream: TextIO | None = None) -> None:
    """Print a table: drawn by rich on a terminal, :func:`render_plain` otherwise."""
    stream = sys.stdout if stream is None else stream
    if is_terminal(stream):
        console_for(stream).print(table)
    else:
        stream.write(render_plain(table) + "\n")
        stream.flush()


def _rate(speed: float) -> str:
    """A rate to read at a glance: one decimal, or two significant digits below 1."""
    return f"{speed:.1f}" if speed >= 1.0 else f"{speed:.2g}"


class _RateColumn(ProgressColumn):
    """Work done per second, in the bar's unit."""

    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{_rate(speed)} {self.unit}/s", style="cyan")


class ProgressBar:
    """Progress of one job on ``stream`` (stderr by default).

    On a terminal: a rich bar with the amount done, the rate and the time left.
    Otherwise: a plain line each time another ~10 % is done, and at the end.
    ``update(done)`` reports progress; ``close()`` ends the bar (also on an
    interruption, so that the terminal is left clean).  Use as a context manager.
    """

    def __init__(self, label: str, total: float, unit: str, stream: TextIO | None = None,
                 enabled: bool = True, number: str = ".3g") -> None:
        self.label, self.total, self.unit, self.number = label, float(total), unit, number
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.done = 0.0
        self._last_step = 0  # the first plain line at ~10 %
        self._rich: Progress | None = None
        self._task = None
        if enabled and is_terminal(self.stream):
            self._rich = Progress(
                TextColumn(f"[bold]{label}"), BarColumn(), TaskProgressColumn(),
                TextColumn(f"{{task.completed:{number}}}/{{task.total:{number}}} {unit}"),
                _RateColumn(unit), TimeRemainingColumn(), console=Console(file=self.stream),
                transient=False)
            self._rich.start()
            self._task = self._rich.add_task(label, total=self.total)

    def update(self, done: float, elapsed: float | None = None) -> None:
        if not self.enabled:
            return
        self.done = float(done)
        if self._rich is not None:
            self._rich.update(self._task, completed=self.done)
            return
        frac = self.done / self.total if self.total > 0 else 1.0
        step = math.floor(frac / PLAIN_STEP + 1e-9)
        if step > self._last_step:
            self._last_step = step
            elapsed = time.perf_counter() - self.t0 if elapsed is None else elapsed
            rate = self.done / elapsed if elapsed > 0 else math.inf
            eta = (self.total - self.done) / rate if 0 < rate < math.inf else 0.0
            line = (f"{self.label}: {self.done:{self.number}}/{self.total:{self.number}} "
                    f"{self.unit} ({100 * frac:.0f}%)")
            if self.done > 0 and math.isfinite(rate):
                line += f", {_rate(rate)} {self.unit}/s"
                if self.done < self.total:
                    line += f", ETA {eta:.0f} s"
            self.stream.write(line + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self._rich is not None:
            self._rich.stop()
            self._rich = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RunsProgress:
    """A ``progress(done, total, elapsed)`` callable for sweeps: one bar per sweep.

    A robustness study runs one sweep per level through the same callable: a
    bar that reached its total is closed, and the next report starts a new one.
    """

    def __init__(self, label: str = "sweep", stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.label, self.stream, self.enabled = label, stream, enabled
        self.bar: ProgressBar | None = None

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        if self.bar is None:
            self.bar = ProgressBar(self.label, total, "runs", self.stream, self.enabled,
                                   number=".0f")
        self.bar.update(done, elapsed)
        if done >= total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


__all__ = ["ProgressBar", "RunsProgress", "columns_table", "console_for", "is_terminal",
           "key_value_table", "print_table", "render_plain"]
