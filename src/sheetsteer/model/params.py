"""Geometry of the mechanism."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


def check_positive(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is finite and > 0."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def check_finite(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is a finite number."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def check_nonnegative(name: str, value: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``value`` is finite and >= 0."""
    check_finite(name, value)
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")


def check_fields_positive(obj) -> None:
    """check_positive on every field of a dataclass instance."""
    for f in fields(obj):
        check_positive(f.name, getattr(obj, f.name))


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
        check_positive("r_mm", self.r_mm)
        check_positive("b_mm", self.b_mm)
