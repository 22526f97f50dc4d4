"""Generic hybrid-automaton data structures.

The automaton mirrors the tuple ``H = (Q, X, Init, f, D, E, G, R)`` of Lygeros
et al. and of the HyEQ toolbox:

* ``Q`` -- the modes (:class:`Mode`, identified by a hashable ``key``),
* ``X`` -- the continuous state space, named by ``state_labels``,
* ``f`` -- the closed-loop flow of each mode, ``f(t, x, params) -> dx/dt``,
* ``D`` -- the domain of each mode, ``d(t, x, params) >= 0`` inside ``D(q)``,
* ``E`` -- the edges (:class:`Edge`),
* ``G`` -- each edge's guard, ``g(t, x, params) >= 0`` where the edge is enabled,
* ``R`` -- each edge's reset, ``r(t, x, params) -> x_plus``.

``Init`` is given to the simulator (``x0``, ``mode0``).  Function signatures follow
python-control's order ``(t, x, params)``.  Nothing here knows about any
application; see :func:`sheetsteer.hybrid.simulate_hybrid`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Hashable
from dataclasses import dataclass

__all__ = [
    "Edge",
    "HybridAutomaton",
    "Mode",
    "Priority",
    "TerminationCause",
    "callable_name",
    "mode_name",
]


class Priority(enum.Enum):
    """Flow/jump priority when the state lies in both the flow and the jump set."""

    JUMP_FIRST = "jump-first"
    """An enabled edge fires as soon as its guard becomes positive (default)."""
    FLOW_FIRST = "flow-first"
    """Flow while the mode's domain holds; enabled edges are taken only when the
    state would leave the domain."""


class TerminationCause(enum.Enum):
    """Why a hybrid simulation stopped."""

    END_OF_TIME = "end-of-time"
    MAX_JUMPS = "max-jumps"
    ZENO = "zeno"
    NAN_STATE = "nan-state"
    LEFT_DOMAIN = "left-domain"
    SOLVER_FAILURE = "solver-failure"
    FLOW_ERROR = "flow-error"
    """A flow raised an arithmetic error (e.g. a control law met a singular matrix)."""


def mode_name(key: Hashable) -> str:
    """Display name of a mode key.

    Parameters
    ----------
    key : Hashable
        A mode key (an Enum member, a str, ...).

    Returns
    -------
    str
        ``key.value`` if ``key`` is an Enum member with a str value, else ``str(key)``.
    """
    if isinstance(key, enum.Enum) and isinstance(key.value, str):
        return key.value
    return str(key)


def callable_summary(fun: Callable | None) -> str:
    """A callable's name and the first line of its docstring, for listings."""
    name = callable_name(fun)
    doc = (getattr(fun, "__doc__", None) or "").strip().splitlines()
    return f"{name}: {doc[0].rstrip('.')}" if doc and fun is not None else name


def callable_name(fun: Callable | None) -> str:
    """Readable name of a guard/reset/flow function (``__name__`` or ``repr``)."""
    if fun is None:
        return "identity"
    name = getattr(fun, "__qualname__", None) or getattr(fun, "__name__", None)
    return name if name else repr(fun)


@dataclass(frozen=True)
class Mode:
    """A discrete mode ``q`` of the automaton.

    Parameters
    ----------
    key : Hashable
        Identifier of the mode (e.g. an Enum member or a str).
    flow : callable
        ``f(t, x, params) -> dx/dt`` (1-D float array), the closed-loop flow.
    domain : callable or None
        ``d(t, x, params) -> float``, ``>= 0`` inside ``D(q)``.  ``None`` means the
        whole state space.  Must be continuous in ``(t, x)``.
    description : str
        Free text used by :meth:`HybridAutomaton.describe`.
    max_step : float or None
        Largest integrator step in this mode [time units], overriding the
        simulator's ``max_step``; ``None`` uses the simulator's.  A final mode
        with no outgoing edge and no domain has nothing to watch, so its steps
        may be bounded by accuracy alone (``numpy.inf``).
    """

    key: Hashable
    flow: Callable
    domain: Callable | None = None
    description: str = ""
    max_step: float | None = None

    @property
    def name(self) -> str:
        """Display name of the mode key (see :func:`mode_name`)."""
        return mode_name(self.key)


@dataclass(frozen=True)
class Edge:
    """A discrete transition ``(source, target)`` with guard and reset.

    Parameters
    ----------
    source, target : Hashable
        Keys of the source and target modes.
    guard : callable
        ``g(t, x, params) -> float``; the edge is enabled where ``g >= 0``.  It must
        be a *continuous* signed function (e.g. ``min(-h, -v)``), never a 0/1
        indicator, because crossings are located by root finding.
    reset : callable or None
        ``r(t, x, params) -> x_plus``; ``None`` is the identity.
    priority : int
        When several edges fire at the same instant the lowest number wins; ties
        are broken by the order in :attr:`HybridAutomaton.edges`.
    min_dwell_s : float
        The edge cannot fire until this long after entering the source mode.
    name : str
        Used in messages; defaults to ``"<source>-><target>"``.
    """

    source: Hashable
    target: Hashable
    guard: Callable
    reset: Callable | None = None
    priority: int = 0
    min_dwell_s: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        if not callable(self.guard):
            raise TypeError(f"guard of edge {self.label!r} is not callable")
        if self.reset is not None and not callable(self.reset):
            raise TypeError(f"reset of edge {self.label!r} is not callable")
        if not self.min_dwell_s >= 0.0:
            raise ValueError(
                f"min_dwell_s of edge {self.label!r} must be >= 0, got {self.min_dwell_s!r}"
            )

    @property
    def label(self) -> str:
        """``name`` if given, else ``"<source>-><target>"``."""
        return self.name or f"{mode_name(self.source)}->{mode_name(self.target)}"


@dataclass(frozen=True)
class HybridAutomaton:
    """A hybrid automaton ``H = (Q, X, Init, f, D, E, G, R)``.

    Parameters
    ----------
    modes : tuple of Mode
        The discrete modes; keys must be unique.
    edges : tuple of Edge
        The transitions; each source and target must be a mode key.
    state_labels : tuple of str
        Names of the continuous state components (unique).
    name : str
        Name of the automaton.
    priority : Priority
        :attr:`Priority.JUMP_FIRST` (default) or :attr:`Priority.FLOW_FIRST`.

    Raises
    ------
    ValueError
        On duplicate mode keys or labels, or on an edge referring to an unknown mode.
    """

    modes: tuple[Mode, ...]
    edges: tuple[Edge, ...]
    state_labels: tuple[str, ...]
    name: str = ""
    priority: Priority = Priority.JUMP_FIRST

    def __post_init__(self) -> None:
        object.__setattr__(self, "modes", tuple(self.modes))
        object.__setattr__(self, "edges", tuple(self.edges))
        object.__setattr__(self, "state_labels", tuple(self.state_labels))
        who = f"automaton {self.name!r}" if self.name else "automaton"
        if not self.modes:
            raise ValueError(f"{who}: at least one mode is required")
        keys = [m.key for m in self.modes]
        dupes = sorted({mode_name(k) for k in keys if keys.count(k) > 1})
        if dupes:
            raise ValueError(f"{who}: duplicate mode keys {dupes}")
        labels = list(self.state_labels)
        dup_labels = sorted({s for s in labels if labels.count(s) > 1})
        if dup_labels:
            raise ValueError(f"{who}: duplicate state labels {dup_labels}")
        if not isinstance(self.priority, Priority):
            raise ValueError(f"{who}: priority must be a Priority, got {self.priority!r}")
        known = set(keys)
        valid = [mode_name(k) for k in keys]
        for i, e in enumerate(self.edges):
            for role, k in (("source", e.source), ("target", e.target)):
                if k not in known:
                    raise ValueError(
                        f"{who}: edge #{i} {e.label!r} has unknown {role} mode "
                        f"{mode_name(k)!r}; valid modes are {valid}"
                    )

    def mode(self, key: Hashable) -> Mode:
        """Return the mode with the given key.

        Raises
        ------
        KeyError
            If no mode has this key.
        """
        for m in self.modes:
            if m.key == key:
                return m
        raise KeyError(
            f"unknown mode {mode_name(key)!r}; valid modes are {[m.name for m in self.modes]}"
        )

    def edges_from(self, key: Hashable) -> tuple[Edge, ...]:
        """Outgoing edges of mode ``key``, in declaration order."""
        self.mode(key)
        return tuple(e for e in self.edges if e.source == key)

    def describe(self, init: str = "") -> str:
        """Readable text listing the modes, the edges, their guards, priorities and dwell.

        ``init`` describes Init, the initial set, when the caller knows it.
        """
        lines = [f"Hybrid automaton {self.name!r}" if self.name else "Hybrid automaton"]
        lines.append(f"  priority: {self.priority.value}")
        lines.append(f"  X = ({', '.join(self.state_labels)})")
        if init:
            lines.append(f"  Init: {init}")
        lines.append(f"  Q ({len(self.modes)} modes):")
        for m in self.modes:
            dom = callable_summary(m.domain) if m.domain is not None else "whole space"
            desc = f" -- {m.description}" if m.description else ""
            lines.append(f"    {m.name}: flow {callable_name(m.flow)}, domain {dom}{desc}")
        lines.append(f"  E ({len(self.edges)} edges):")
        for e in self.edges:
            lines.append(
                f"    {e.label}: {mode_name(e.source)} -> {mode_name(e.target)}, "
                f"priority {e.priority}, min dwell {e.min_dwell_s:g} s\n"
                f"        guard  {callable_summary(e.guard)}  (fires at >= 0)\n"
                f"        reset  {callable_summary(e.reset)}"
            )
        return "\n".join(lines)

    def to_dot(self, init: Hashable | None = None) -> str:
        """Graphviz DOT of the automaton, generated from its modes and edges.

        One node per mode (its name, description, flow and domain; a mode with
        no outgoing edge, a final one, is drawn with a double border), one
        directed edge per transition, labelled with its name, priority, guard,
        reset and dwell, and an arrow from a point into ``init``, the initial
        mode, when given.  Each node's and edge's tooltip (shown on hover in
        SVG) is the first docstring line of its functions.  Render it with
        ``dot -Tsvg``.

        Examples
        --------
        >>> aut = HybridAutomaton(modes=(Mode("a", lambda t, x, p: x),), edges=(),
        ...                       state_labels=("x",))
        >>> print(aut.to_dot(init="a").splitlines()[0])
        digraph "automaton" {
        """
        if init is not None:
            self.mode(init)  # KeyError naming the valid modes
        names = [m.name for m in self.modes] + ["_start"]
        unique = len(set(names)) == len(names)  # else numbered ids (keys unique, names not)
        ids = {m.key: _dot_str(m.name if unique else f"m{i}") for i, m in enumerate(self.modes)}
        lines = [f"digraph {_dot_str(self.name or 'automaton')} {{",
                 '  graph [fontname="Helvetica", fontsize=12];',
                 '  node [shape=box, style=rounded, fontname="Helvetica", fontsize=11];',
                 '  edge [fontname="Helvetica", fontsize=9];',
                 f"  label={_dot_str(f'{self.name}; {self.priority.value}'.lstrip('; '))};",
                 "  labelloc=t;"]
        for m in self.modes:
            final = not any(e.source == m.key for e in self.edges)
            text = [m.name] + ([m.description] if m.description else [])
            text.append(f"flow {callable_name(m.flow)}")
            text.append(f"domain {callable_name(m.domain)}" if m.domain else "domain: all of X")
            tip = [callable_summary(m.flow)] + ([callable_summary(m.domain)] if m.domain else [])
            lines.append(f"  {ids[m.key]} [label={_dot_lines(text)}, "
                         f"tooltip={_dot_str('; '.join(tip))}"
                         f"{', peripheries=2' if final else ''}];")
        if init is not None:
            lines.append('  _start [shape=point, width=0.12, label=""];')
            lines.append(f"  _start -> {ids[init]};")
        for e in self.edges:
            text = [e.label, f"priority {e.priority}", f"guard {callable_name(e.guard)} >= 0",
                    f"reset {callable_name(e.reset)}"]
            if e.min_dwell_s > 0:
                text.append(f"dwell {e.min_dwell_s:g} s")
            tip = f"guard {callable_summary(e.guard)}; reset {callable_summary(e.reset)}"
            lines.append(f"  {ids[e.source]} -> {ids[e.target]} [label={_dot_lines(text)}, "
                         f"tooltip={_dot_str(tip)}];")
        lines.append("}")
        return "\n".join(lines) + "\n"


def _dot_str(text: str) -> str:
    """A DOT double-quoted string: backslashes and quotes escaped, newlines as spaces."""
    text = " ".join(str(text).split("\n"))
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _dot_lines(lines: list[str]) -> str:
    """A DOT label of left-justified lines (each ended by DOT's ``\\l``)."""
    return '"' + "".join(_dot_str(s)[1:-1] + "\\l" for s in lines) + '"'
