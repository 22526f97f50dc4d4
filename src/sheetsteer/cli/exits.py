"""Exit codes of the ``sheetsteer`` command and the interruption it reports."""

from __future__ import annotations

#: the run did what was asked (a run that did not converge in time included)
EXIT_OK = 0
#: bad input: a value, key, file or flag; one line on stderr, nothing written
EXIT_BAD_INPUT = 2
#: a run stopped early (max jumps, a left domain, NaN): its files are written
EXIT_RUN_FAILED = 3
#: Ctrl-C (128 + SIGINT); src/_sheetsteer_main.py states it again, unable to import it in time
EXIT_INTERRUPTED = 130
#: 128 + SIGPIPE, as a shell reports a tool stopped by a closed pipe
EXIT_BROKEN_PIPE = 141


class Interrupted(Exception):
    """Ctrl-C: the one line to print (what was kept, what to do)."""
