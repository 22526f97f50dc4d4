"""Geometry of the mechanism."""

from __future__ import annotations

from dataclasses import dataclass

from sheetsteer.model.ranges import FINITE, NONNEGATIVE, POSITIVE, check_fields, check_value


def check_positive(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is finite and > 0 (a value
    outside the scenario's table: a function's argument)."""
    check_value(name, value, POSITIVE)


def check_finite(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite number."""
    check_value(name, value, FINITE)


def check_nonnegative(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is finite and >= 0."""
    check_value(name, value, NONNEGATIVE)


@dataclass(frozen=True)
class MechanismParams:
    """The steerable-nips mechanism (paper Fig. 2).

    Parameters
    ----------
    r_mm : float
        Wheel radius [mm].  10 mm: a typical drive roller of a printer paper
        path (the paper gives no value).
    b_mm : float
        Half the spacing of the two nips [mm]; nip 1 sits at (0, +b), nip 2 at
        (0, -b).  50 mm: a 100 mm nip pair sits well inside a 210 mm (A4) or
        216 mm (letter) sheet even with 10 mm of lateral error.
    """

    r_mm: float = 10.0
    b_mm: float = 50.0

    def __post_init__(self) -> None:
        check_fields(self)
