"""Tests of the sheet's automaton that mutation testing showed missing (docs/mutation.md)."""

from __future__ import annotations

from sheetsteer.hybrid.automaton import mode_name
from sheetsteer.nips.automaton import SwitchingParams, build_automaton


def test_every_edge_label_names_its_source_and_target_modes():
    """A jump is reported by its edge's label ("q1->q4 aligned"): the label must start
    with the modes it connects, as the default label "<source>-><target>" does."""
    aut = build_automaton(SwitchingParams())
    assert len(aut.edges) == 7
    for e in aut.edges:
        head = f"{mode_name(e.source)}->{mode_name(e.target)}"
        assert e.label == head or e.label.startswith(head + " "), e.label
    assert len({e.label for e in aut.edges}) == len(aut.edges)  # each jump says which edge
