"""Hybrid-time-domain solutions returned by :func:`sheetsteer.hybrid.simulate_hybrid`."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field

import numpy as np

from .automaton import TerminationCause, mode_name

__all__ = ["HybridSolution", "Jump", "verify_hybrid_domain"]


@dataclass(frozen=True)
class Jump:
    """One discrete transition.

    Attributes
    ----------
    t : float
        Time of the jump.
    j : int
        Jump index *after* the jump (the first jump has ``j == 1``).
    edge : str
        Label of the edge taken.
    source, target : Hashable
        Mode keys before and after the jump.
    x_minus, x_plus : numpy.ndarray
        State just before and just after the reset.
    """

    t: float
    j: int
    edge: str
    source: Hashable
    target: Hashable
    x_minus: np.ndarray
    x_plus: np.ndarray


@dataclass
class HybridSolution:
    """A solution on a hybrid time domain: rows ``(t, j, mode, x)``.

    At a jump at time ``t`` there is a row ``(t, j, source, x_minus)`` followed by a
    row ``(t, j + 1, target, x_plus)``.  Between jumps ``t`` strictly increases.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
    j : numpy.ndarray of int, shape (n,)
    mode : numpy.ndarray of object, shape (n,)
        Mode keys.
    x : numpy.ndarray, shape (n, nx)
    state_labels : tuple of str
    jumps : list of Jump
    termination : TerminationCause
    message : str
    """

    t: np.ndarray
    j: np.ndarray
    mode: np.ndarray
    x: np.ndarray
    state_labels: tuple[str, ...]
    jumps: list[Jump] = field(default_factory=list)
    termination: TerminationCause = TerminationCause.END_OF_TIME
    message: str = ""

    @property
    def success(self) -> bool:
        """True if the run reached the end of ``t_span``."""
        return self.termination is TerminationCause.END_OF_TIME

    def __len__(self) -> int:
        return len(self.t)

    def mode_intervals(self) -> list[tuple[Hashable, float, float]]:
        """One ``(mode_key, t_start, t_end)`` per hybrid-time interval ``j``, in order.

        Consecutive intervals are not merged even if they share a mode (a self-loop
        such as a bounce gives one interval per flight); an interval may have zero
        length when several jumps happen at the same instant.
        """
        out: list[tuple[Hashable, float, float]] = []
        n = len(self.t)
        start = 0
        for k in range(1, n + 1):
            if k == n or self.j[k] != self.j[start]:
                out.append((self.mode[start], float(self.t[start]), float(self.t[k - 1])))
                start = k
        return out

    def _subset(self, mask: np.ndarray, jumps: list[Jump]) -> HybridSolution:
        return HybridSolution(
            t=self.t[mask],
            j=self.j[mask],
            mode=self.mode[mask],
            x=self.x[mask],
            state_labels=self.state_labels,
            jumps=jumps,
            termination=self.termination,
            message=self.message,
        )

    def select_jump(self, j: int) -> HybridSolution:
        """Rows of hybrid-time interval ``j``; keeps the jumps entering/leaving it."""
        jumps = [jp for jp in self.jumps if jp.j in (j, j + 1)]
        return self._subset(self.j == j, jumps)

    def select_time(self, t0: float, t1: float) -> HybridSolution:
        """Rows with ``t0 <= t <= t1`` and the jumps in that closed window."""
        jumps = [jp for jp in self.jumps if t0 <= jp.t <= t1]
        return self._subset((self.t >= t0) & (self.t <= t1), jumps)

    def state(self, label: str) -> np.ndarray:
        """Column of ``x`` named ``label``.

        Raises
        ------
        KeyError
            If ``label`` is not a state label; the message lists the valid ones.
        """
        try:
            idx = self.state_labels.index(label)
        except ValueError:
            raise KeyError(
                f"unknown state label {label!r}; valid labels are {list(self.state_labels)}"
            ) from None
        return self.x[:, idx]

    def __repr__(self) -> str:
        modes = sorted({mode_name(m) for m in self.mode})
        return (
            f"HybridSolution({len(self.t)} rows, {len(self.jumps)} jumps, "
            f"t in [{self.t[0] if len(self.t) else np.nan:g}, "
            f"{self.t[-1] if len(self.t) else np.nan:g}], modes {modes}, "
            f"termination={self.termination.value!r})"
        )


def verify_hybrid_domain(sol: HybridSolution) -> None:
    """Check that ``sol`` lives on a hybrid time domain (as HyEQ does).

    Between consecutive rows exactly one of ``t`` and ``j`` must advance, ``t`` and
    ``j`` must never decrease, and ``j`` advances by one at a time.

    Raises
    ------
    AssertionError
        Describing the first offending pair of rows.
    """
    t = np.asarray(sol.t, dtype=float)
    j = np.asarray(sol.j)
    n = len(t)
    if not (len(j) == n and len(sol.mode) == n and len(sol.x) == n):
        raise AssertionError(
            f"inconsistent lengths: t {n}, j {len(j)}, mode {len(sol.mode)}, x {len(sol.x)}"
        )
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        dj = int(j[k + 1]) - int(j[k])
        where = f"rows {k}->{k + 1} (t {t[k]!r}->{t[k + 1]!r}, j {j[k]}->{j[k + 1]})"
        if not dt >= 0:
            raise AssertionError(f"t decreases at {where}")
        if dj < 0:
            raise AssertionError(f"j decreases at {where}")
        if dj > 1:
            raise AssertionError(f"j advances by more than one at {where}")
        if dt > 0 and dj > 0:
            raise AssertionError(f"row advances both t and j at {where}")
        if dt == 0 and dj == 0:
            raise AssertionError(f"row advances neither t nor j at {where}")
