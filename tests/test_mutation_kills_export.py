"""Tests written against the survivors of the export package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: C99's spellings of
the non-finite constants, an array's extent, the source line a refusal names."""

from __future__ import annotations

import math

import pytest

from sheetsteer.export.cfunction import D, grid
from sheetsteer.export.checks import cnum
from sheetsteer.export.ctranslate import TranslationError, Translator


def test_cnum_spells_floats_as_c99_constants():
    # <math.h>: INFINITY and NAN; a negative infinity parenthesized, so that it stays one
    # operand after a minus sign (x - (-INFINITY))
    assert cnum(math.inf) == "INFINITY"
    assert cnum(-math.inf) == "(-INFINITY)"
    assert cnum(math.nan) == "NAN"
    assert cnum(0.1) == "0.1" and cnum(3) == "3.0" and cnum(-2.5e-300) == "-2.5e-300"


def _rows_past_the_end(g):
    b = g[1:5, :]
    return b[0, 0]


def _rows_to_the_end(g):
    b = g[1:, :]
    return b[1, 1]


def test_a_block_of_rows_must_lie_in_the_grid():
    # a grid of 3 rows: rows 1:5 run past its end, rows 1: are rows 1 and 2
    with pytest.raises(TranslationError, match="a slice 1:5 of an axis of 3"):
        Translator().function(_rows_past_the_end, [grid(3, 2)])
    f = Translator().function(_rows_to_the_end, [grid(3, 2)])
    assert f.name.endswith("_rows_to_the_end")


def _attribute_of_a_double(x):
    return x.real


def test_a_refused_attribute_names_its_own_line():
    line = _attribute_of_a_double.__code__.co_firstlineno + 1  # the return statement
    with pytest.raises(TranslationError, match=rf"\(line {line}\): attribute x\.real of a"):
        Translator().function(_attribute_of_a_double, [D])


def test_a_relation_is_checked_once_its_arguments_are_parameters_or_constants():
    from sheetsteer.export.checks import relations

    hi = {"wheel_speed_high_rad_s": ("p->hi", "hi")}
    lo = {"wheel_speed_low_rad_s": ("p->lo", "lo")}
    # both speeds parameters: the one relation between them, strict (the hysteresis)
    _, out = relations({**hi, **lo}, {})
    assert [c for c, _, _ in out] == ["ss_r_hysteresis_margin(p->hi, p->lo) > 0.0"]
    assert out[0][1] == "hi" and out[0][2].endswith("(hi, lo)")
    # the low speed a constant: still checked, the constant written in
    _, out = relations(hi, {"wheel_speed_low_rad_s": 2.0})
    assert [c for c, _, _ in out] == ["ss_r_hysteresis_margin(p->hi, 2.0) > 0.0"]
    assert relations(hi, {}) == ("", [])  # an argument neither: nothing to check
