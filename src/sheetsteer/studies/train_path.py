"""The paper path of a sheet train: nips, pitch, the feeder's errors and each sheet's clock.

The path, in path position s [mm] along the process direction, the steerable nips at
s = 0 (the world x of the nips' axle):

* the feeder nip at s = -``upstream_nip_mm`` holds a sheet, which moves rigidly with it
  at process speed v, until the sheet's tail passes it;
* from then on, the *steering window*, the steerable nips may steer the sheet
  (on-the-fly registration, :func:`sheetsteer.scenario.on_the_fly_scenario`);
* when the lead edge reaches the transfer nip at s = ``transfer_nip_mm``, the transfer
  nip takes the sheet, which again moves rigidly at v, the steerable nips open, and the
  sheet's errors are read.

The window is ``upstream_nip_mm + transfer_nip_mm - sheet_length_mm`` of travel (133 mm
with the defaults).  The feeder and transfer phases are phases of the plant: rigid
motion at v with the pose's lateral and skew parts frozen (:func:`rigid_phase`), not a
second contact model.

The schedule.  Sheet k's lead edge is due at the steerable nips at t_k = k p / v, p the
pitch (``60 v / ppm``, or the sheet's length plus ``gap_mm``).  The feeder delivers it
with a lateral error y0 [mm], a skew phi0 [deg] and a timing error e [mm], its lead on
the schedule (> 0: early), each drawn from its own normal or uniform law
(:class:`TrainParams`) by a seed that depends only on the train's seed and k
(:func:`sheet_seeds`), so a sheet's draws do not depend on how the train is chunked.
The transfer nip takes the sheet at its scheduled arrival t_k + T / v (a transfer nip
puts the image on by the clock): the errors read there are the sheet's pose then, its
timing error the lead on the schedule.  The nips open at that moment; the next lead
edge arrives at t_{k+1} - e_{k+1} / v, and the nips must be ready (zero steering,
process speed) by then (:mod:`sheetsteer.studies.train_ready`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from sheetsteer.scenario import (
    NIP_MARGIN_MM,
    ConfigError,
    config_params,
    did_you_mean,
    read_config,
)

#: the feeder's error laws: ``normal`` (the value is the standard deviation) or
#: ``uniform`` (the value is the half-width), each about its mean
DISTRIBUTIONS = ("normal", "uniform")
#: the three feeder errors, in the order each sheet draws them: (name, unit)
FEEDER_ERRORS = (("lateral", "mm"), ("skew", "deg"), ("timing", "mm"))
#: the spec limits a train is read against, unless the scenario's are given: 0.05 mm and
#: 0.05 deg, the realistic-plant limits of the robustness study; the steering limit is the
#: ready state's (zero steering within 0.05 deg)
TRAIN_SPEC = {"final_pos_tol_mm": 0.05, "final_phi_tol_deg": 0.05,
              "final_steer_tol_deg": 0.05}


@dataclass(frozen=True)
class TrainParams:
    """A train of sheets through the steerable nips (see the module doc).

    Parameters
    ----------
    upstream_nip_mm : float
        Distance of the feeder nip upstream of the steerable nips [mm]; 150.
    transfer_nip_mm : float
        Distance of the transfer nip downstream of the steerable nips [mm]; 280.
    ppm : float, optional
        Pages per minute: the pitch is 60 v / ppm.  Give ``ppm`` or ``gap_mm``, not both.
    gap_mm : float, optional
        Gap between a sheet's tail and the next lead edge [mm]: the pitch is the sheet's
        length plus the gap.
    feeder_lateral_dist, feeder_skew_dist, feeder_timing_dist : {"normal", "uniform"}
        The law of each feeder error; normal by default.
    feeder_lateral_mm, feeder_skew_deg, feeder_timing_mm : float
        Its spread: the standard deviation (normal) or the half-width (uniform) [mm,
        deg, mm]; 0.3 mm, 0.15 deg and 0.15 mm by default, a feeder whose 3-sigma
        errors are about 1 mm, 0.5 deg and 0.5 mm (the timing error 1 ms at 500 mm/s).
    feeder_lateral_mean_mm, feeder_skew_mean_deg, feeder_timing_mean_mm : float
        Its mean (a feeder's bias) [mm, deg, mm]; 0.

    Raises
    ------
    ConfigError
        A value that is not a finite number, a spread < 0, a nip distance <= 0, an
        unknown law, both or neither of ``ppm`` and ``gap_mm``, or a ``ppm`` or
        ``gap_mm`` <= 0; the message names the parameter.  The path's geometry
        against the sheet is checked by :class:`TrainSchedule`.
    """

    upstream_nip_mm: float = 150.0
    transfer_nip_mm: float = 280.0
    ppm: float | None = None
    gap_mm: float | None = None
    feeder_lateral_dist: str = "normal"
    feeder_lateral_mm: float = 0.3
    feeder_lateral_mean_mm: float = 0.0
    feeder_skew_dist: str = "normal"
    feeder_skew_deg: float = 0.15
    feeder_skew_mean_deg: float = 0.0
    feeder_timing_dist: str = "normal"
    feeder_timing_mm: float = 0.15
    feeder_timing_mean_mm: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_dist"):
                if v not in DISTRIBUTIONS:
                    raise ConfigError(f"{f.name} must be one of {DISTRIBUTIONS}, got {v!r}"
                                      f"{did_you_mean(str(v), DISTRIBUTIONS)}")
                continue
            if v is None and f.name in ("ppm", "gap_mm"):
                continue
            _check_number(f.name, v)
        for name in ("upstream_nip_mm", "transfer_nip_mm"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("feeder_lateral_mm", "feeder_skew_deg", "feeder_timing_mm"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0 (a spread), got {getattr(self, name)!r}")
        if (self.ppm is None) == (self.gap_mm is None):
            raise ConfigError("give the pitch by ppm (pages per minute) or by gap_mm"
                              + (", not both" if self.ppm is not None else ""))
        if self.ppm is not None and self.ppm <= 0:
            raise ConfigError(f"ppm must be > 0 (pages per minute), got {self.ppm!r}")
        if self.gap_mm is not None and self.gap_mm <= 0:
            raise ConfigError(f"gap_mm must be > 0 (the sheets may not touch), got "
                              f"{self.gap_mm!r}")

    def flat(self) -> dict[str, Any]:
        """Every parameter by name (``None`` for the pitch parameter not given)."""
        return asdict(self)

    def with_pitch(self, *, ppm: float | None = None, gap_mm: float | None = None
                   ) -> TrainParams:
        """A copy with the pitch set by ``ppm`` or ``gap_mm`` instead."""
        return replace(self, ppm=ppm, gap_mm=gap_mm)


def _check_number(name: str, v: Any) -> None:
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number, got {v!r}")


def train_keys() -> tuple[str, ...]:
    """The names of :class:`TrainParams`' parameters."""
    return tuple(f.name for f in fields(TrainParams))


def train_params(**kw: Any) -> TrainParams:
    """:class:`TrainParams` from keywords, an unknown name refused with a did-you-mean.

    Examples
    --------
    >>> train_params(ppm=60).upstream_nip_mm
    150.0
    >>> train_params(ppm=60, upstream_mm=100)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sheetsteer.scenario.ConfigError: unknown train parameter 'upstream_mm' (did you mean ...?)
    """
    keys = train_keys()
    for k in kw:
        if k not in keys:
            raise ConfigError(f"unknown train parameter {k!r}{did_you_mean(k, keys)}")
    return TrainParams(**kw)


def load_train_config(path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(train parameters, scenario parameters) of a TOML file.

    The train's parameters sit in a ``[train]`` table or at the top level; everything
    else is read as :func:`sheetsteer.scenario.load_config` reads it.

    Raises
    ------
    ConfigError
        A file that is no TOML, an unknown key or table (with a did-you-mean).
    """
    data = dict(read_config(path))
    keys = train_keys()
    train: dict[str, Any] = {}
    table = data.pop("train", {})
    if not isinstance(table, dict):
        raise ConfigError(f"train in {path} must be a table ([train])")
    for k, v in table.items():
        if k not in keys:
            raise ConfigError(f"unknown config key {k!r} in table [train] of {path}"
                              f"{did_you_mean(k, keys)}")
        train[k] = v
    for k in [k for k in data if k in keys]:
        train[k] = data.pop(k)
    return train, config_params(data, path)


@dataclass(frozen=True)
class SheetPath:
    """One sheet's way through the nips at one process speed: its window and clock.

    Parameters
    ----------
    upstream_nip_mm, transfer_nip_mm : float
        The feeder and transfer nips' distances from the steerable nips [mm].
    sheet_length_mm : float
        The sheet's length L [mm] (the scenario's).
    process_speed_mm_s : float
        v [mm/s].

    Times are relative to the moment the sheet's lead edge is due at the steerable nips.

    Raises
    ------
    ConfigError
        A window ``upstream_nip_mm + transfer_nip_mm - sheet_length_mm`` <= 0 (the
        transfer nip would take the sheet before the feeder lets it go); a nip that hands
        the sheet over with less than ``NIP_MARGIN_MM`` of it under the steerable nips
        (the sheet would be held by no nip, or by the steerable nips' edge); a process
        speed <= 0.
    """

    upstream_nip_mm: float
    transfer_nip_mm: float
    sheet_length_mm: float
    process_speed_mm_s: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_number(f.name, getattr(self, f.name))
        U, T, L, v = (self.upstream_nip_mm, self.transfer_nip_mm, self.sheet_length_mm,
                      self.process_speed_mm_s)
        if v <= 0:
            raise ConfigError(f"a train runs on the fly: process_speed_mm_s must be > 0, "
                              f"got {v!r}")
        if self.window_mm <= 0:
            raise ConfigError(
                f"the steering window upstream_nip_mm + transfer_nip_mm - sheet_length_mm = "
                f"{U:g} + {T:g} - {L:g} = {self.window_mm:g} mm must be > 0: the transfer "
                "nip would take the sheet before the feeder lets it go")
        for name, d in (("upstream_nip_mm", U), ("transfer_nip_mm", T)):
            if d > L - NIP_MARGIN_MM:
                raise ConfigError(
                    f"{name} = {d:g} mm leaves less than {NIP_MARGIN_MM:g} mm of the "
                    f"{L:g} mm sheet under the steerable nips when that nip hands it over "
                    f"({name} must be <= {L - NIP_MARGIN_MM:g} mm)")

    @classmethod
    def of(cls, params: TrainParams, sheet_length_mm: float, process_speed_mm_s: float
           ) -> SheetPath:
        """The path of ``params``' nips for a sheet of that length at that speed."""
        return cls(params.upstream_nip_mm, params.transfer_nip_mm, sheet_length_mm,
                   process_speed_mm_s)

    @property
    def window_mm(self) -> float:
        """The steering window's travel W = U + T - L [mm]."""
        return self.upstream_nip_mm + self.transfer_nip_mm - self.sheet_length_mm

    def lead_arrival_s(self, timing_mm):
        """When the lead edge actually reaches the steerable nips, -e / v [s].

        ``timing_mm`` is the sheet's feeder timing error e, its lead on the schedule.
        """
        return -timing_mm / self.process_speed_mm_s

    def release_s(self, timing_mm):
        """When the feeder lets the sheet go (its tail passes the feeder nip), (L - U - e) / v."""
        return (self.sheet_length_mm - self.upstream_nip_mm - timing_mm) / self.process_speed_mm_s

    def transfer_s(self):
        """When the transfer nip takes the sheet and the nips open, T / v [s] (by the clock)."""
        return self.transfer_nip_mm / self.process_speed_mm_s

    def steering_s(self, timing_mm):
        """How long the nips steer a sheet with feeder timing error e: (W + e) / v [s]."""
        return (self.window_mm + timing_mm) / self.process_speed_mm_s

    def window_start(self, pose: tuple[float, float, float]) -> tuple[float, float, float]:
        """The sheet's pose (x [mm], y [mm], phi [rad]) when the feeder lets it go.

        ``pose`` is its pose as its lead edge reaches the steerable nips; the feeder
        carries it rigidly (:func:`rigid_phase`) over the (L - U) / v it still holds it.
        """
        return rigid_phase(pose, self.process_speed_mm_s,
                           (self.sheet_length_mm - self.upstream_nip_mm)
                           / self.process_speed_mm_s)


@dataclass(frozen=True)
class TrainSchedule:
    """The train's clock at one process speed: the pitch and each sheet's times.

    Parameters
    ----------
    params : TrainParams
    sheet_length_mm : float
        The sheet's length L [mm] (the scenario's).
    process_speed_mm_s : float
        v [mm/s].

    Raises
    ------
    ConfigError
        What :class:`SheetPath` refuses, and a pitch that makes the sheets overlap.
    """

    params: TrainParams
    sheet_length_mm: float
    process_speed_mm_s: float

    def __post_init__(self) -> None:
        L, v = self.sheet_length_mm, self.process_speed_mm_s
        self.path  # noqa: B018 - validates the geometry first
        if self.pitch_mm <= L:
            raise ConfigError(
                f"ppm = {self.params.ppm:g} at process_speed_mm_s = {v:g} gives a pitch of "
                f"{self.pitch_mm:.4g} mm, no longer than the {L:g} mm sheet (the sheets "
                f"would overlap): use ppm < {most_ppm(L, v):.4g}")

    @property
    def path(self) -> SheetPath:
        """Each sheet's path through the nips."""
        return SheetPath.of(self.params, self.sheet_length_mm, self.process_speed_mm_s)

    @property
    def pitch_mm(self) -> float:
        """Sheet plus gap [mm]: 60 v / ppm, or L + gap_mm."""
        p = self.params
        if p.ppm is not None:
            return 60.0 * self.process_speed_mm_s / p.ppm
        return self.sheet_length_mm + p.gap_mm

    @property
    def gap_mm(self) -> float:
        """The gap between a tail and the next lead edge [mm]."""
        return self.pitch_mm - self.sheet_length_mm

    @property
    def ppm(self) -> float:
        """Pages per minute, 60 v / pitch."""
        return 60.0 * self.process_speed_mm_s / self.pitch_mm

    def lead_due_s(self, k):
        """When sheet k's lead edge is due at the steerable nips, t_k = k p / v [s]."""
        return k * self.pitch_mm / self.process_speed_mm_s

    def ready_available_s(self, next_timing_mm):
        """Time from the nips opening on sheet k to sheet k+1's lead edge at them [s].

        (p - T - e_{k+1}) / v, with e_{k+1} the next sheet's feeder timing error: the
        next lead edge arrives at t_{k+1} - e_{k+1} / v, the nips open at t_k + T / v.
        """
        return ((self.pitch_mm - self.params.transfer_nip_mm - next_timing_mm)
                / self.process_speed_mm_s)

    def flat(self) -> dict[str, float]:
        """The schedule's figures for a summary (mm, s, pages per minute)."""
        w = self.path.window_mm
        return {"pitch_mm": self.pitch_mm, "gap_mm": self.gap_mm, "ppm": self.ppm,
                "window_mm": w, "window_s": w / self.process_speed_mm_s,
                "ready_available_nominal_s": float(self.ready_available_s(0.0))}


def most_ppm(sheet_length_mm: float, process_speed_mm_s: float) -> float:
    """The pages per minute at which the sheets would touch (zero gap), 60 v / L."""
    return 60.0 * process_speed_mm_s / sheet_length_mm


def rigid_phase(pose: tuple[float, float, float], speed_mm_s: float, dt_s: float
                ) -> tuple[float, float, float]:
    """A sheet's pose (x [mm], y [mm], phi [rad]) after ``dt_s`` held by the feeder or the
    transfer nip: rigid motion along the process direction at ``speed_mm_s``."""
    x, y, phi = pose
    return x + speed_mm_s * dt_s, y, phi


def sheet_seeds(seed: int, k: int) -> tuple[np.random.SeedSequence, int]:
    """Sheet k's seeds: (the feeder draws' SeedSequence, its 63-bit sensor seed).

    Both are children of ``SeedSequence([seed, k])``: they depend on the train's seed and
    the sheet's index only, not on how many sheets the train has nor how it is chunked.
    """
    feeder, sensors = np.random.SeedSequence([int(seed), int(k)]).spawn(2)
    return feeder, int(sensors.generate_state(1, np.uint64)[0] >> np.uint64(1))


def feeder_draw(params: TrainParams, seed: int, k: int) -> dict[str, float]:
    """Sheet k's feeder errors: ``y0_mm``, ``phi0_deg``, ``timing_error_mm``.

    Each is its mean plus its spread times a standard normal (``normal``) or a uniform
    on [-1, 1] (``uniform``), drawn in the order lateral, skew, timing from sheet k's
    feeder seed (:func:`sheet_seeds`).
    """
    rng = np.random.default_rng(sheet_seeds(seed, k)[0])
    out = []
    for (name, unit) in FEEDER_ERRORS:
        law = getattr(params, f"feeder_{name}_dist")
        u = rng.standard_normal() if law == "normal" else rng.uniform(-1.0, 1.0)
        out.append(getattr(params, f"feeder_{name}_mean_{unit}")
                   + getattr(params, f"feeder_{name}_{unit}") * float(u))
    return {"y0_mm": out[0], "phi0_deg": out[1], "timing_error_mm": out[2]}


__all__ = ["DISTRIBUTIONS", "FEEDER_ERRORS", "TRAIN_SPEC", "SheetPath", "TrainParams",
           "TrainSchedule", "feeder_draw", "load_train_config", "most_ppm", "rigid_phase",
           "sheet_seeds", "train_keys", "train_params"]
