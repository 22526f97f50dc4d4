"""Ctrl-C at safe points: a KeyboardInterrupt raised where the caller checks for it.

A KeyboardInterrupt can land anywhere: inside the compiled engine calling back
into Python (numba then raises a ``SystemError``), or inside one of
distributed's blocking calls (its event loop is left with errors to log).
Inside a :class:`CtrlC` block a first Ctrl-C only sets a flag, and
:meth:`CtrlC.check` raises the KeyboardInterrupt at a point the caller chose:
between runs, between solver steps, between finished chunks.  A second
Ctrl-C interrupts at once.  Outside the main thread it does nothing.
"""

from __future__ import annotations

import signal
import threading


class CtrlC:
    """Defer Ctrl-C to :meth:`check` (a context manager)."""

    def __init__(self) -> None:
        self.pressed = False
        self._old = None

    def _handler(self, signum, frame) -> None:
        if self.pressed:
            raise KeyboardInterrupt
        self.pressed = True

    def check(self) -> None:
        """Raise KeyboardInterrupt if Ctrl-C was pressed since the block began."""
        if self.pressed:
            raise KeyboardInterrupt

    def __enter__(self) -> CtrlC:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None


__all__ = ["CtrlC"]
