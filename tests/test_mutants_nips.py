"""Tests of the sheet's automaton that mutation testing showed missing (docs/mutation.md)."""

from __future__ import annotations

from sheetsteer.hybrid.automaton import mode_name
from sheetsteer.nips.automaton import SwitchingParams, build_automaton


def test_every_edge_label_names_its_source_and_target_modes():
    """A jump is reported by its edge's label ("q1->q4 aligned"): the label must start
    with the modes it connects, as the default label "<source>-><target>" does."""
    aut = build_automaton(SwitchingParams())
    assert len(aut.edges) == 9  # the paper's seven and the hold's two
    for e in aut.edges:
        head = f"{mode_name(e.source)}->{mode_name(e.target)}"
        assert e.label == head or e.label.startswith(head + " "), e.label
    assert len({e.label for e in aut.edges}) == len(aut.edges)  # each jump says which edge


def test_build_system_names_a_non_finite_start():
    import math

    import pytest

    from sheetsteer.control.gains import GainParams
    from sheetsteer.control.references import ReferenceParams
    from sheetsteer.model.params import MechanismParams
    from sheetsteer.nips.automaton import build_system

    for name, start in (("x0_mm", (math.nan, 0.0, 0.0)), ("y0_mm", (0.0, math.inf, 0.0)),
                        ("phi0", (0.0, 0.0, math.nan))):
        with pytest.raises(ValueError, match=rf"(?<![A-Za-z_]){name}(?![A-Za-z_])"):
            build_system(*start, (-10.0, 0.0, 0.0), MechanismParams(), GainParams(),
                         SwitchingParams(), ReferenceParams())


def test_a_tiny_lateral_error_is_corrected_over_the_minimum_travel():
    """ReferenceParams.min_travel_mm (10 mm): any lateral correction takes at least that
    much travel, however small (here dy = 0.01 mm, whose own travel is 0.07 mm)."""
    from sheetsteer.control.references import Reference, ReferenceParams

    ref = Reference.build(-5.0, 0.01, 0.0, (-10.0, 0.0, 0.0), ReferenceParams(), 50.0)
    assert ref.travel == 10.0
