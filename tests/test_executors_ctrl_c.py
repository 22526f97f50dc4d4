"""A Ctrl-C during a study's last chunk stops the study (it is never lost)."""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass

import pytest

from sheetsteer.studies.executors import fork_available, run_on_fork_pool


@dataclass
class _Report:
    n_runs: int


def _chunk_that_presses_ctrl_c(task):
    """The last chunk: Ctrl-C reaches the driver before the chunk's result does."""
    if task == "last":
        os.kill(os.getppid(), signal.SIGINT)
    return _Report(1)


def _chunk(task):
    return _Report(1)


@pytest.mark.skipif(not fork_available(), reason="forked workers need Linux")
def test_a_ctrl_c_during_the_last_chunk_of_a_fork_pool_raises():
    """Before, the flag set during the last wait was dropped and the study ended with 0.
    The handler the pool found is put back, whatever it was (Python's default in a
    terminal, SIG_IGN in a job a non-interactive shell started in the background)."""
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        run_on_fork_pool(["first", "last"], 1, 2, 0, None, _chunk_that_presses_ctrl_c)
    assert signal.getsignal(signal.SIGINT) is before  # handler restored


@pytest.mark.skipif(not fork_available(), reason="forked workers need Linux")
def test_a_fork_pool_without_ctrl_c_returns_its_runs():
    done = []
    n_w, wall, startup = run_on_fork_pool(["a", "b", "c"], 2, 3, 0,
                                          lambda d, n, s: done.append((d, n)), _chunk)
    assert n_w == 2 and wall >= 0 and startup >= 0
    assert done[-1] == (3, 3)
