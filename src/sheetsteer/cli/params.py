"""The one place where the command line's flags become scenario parameters.

Every command that takes scenario flags (the parent parsers of
:mod:`sheetsteer.cli.parser`) turns them into flat parameters here, with
:func:`scenario_params`: the ``--config`` file first, then each flag that was
given, which wins over it.  A single run's scenario is then
:func:`sheetsteer.scenario.scenario_from_params` of them (on the fly when the
process speed is > 0), a sweep's and a robustness study's base is the dict itself.
"""

from __future__ import annotations

import argparse
from typing import Any

from sheetsteer.scenario import TIMING_ERROR_KEY, ConfigError, load_config

#: every flag that sets one scenario parameter: argparse dest -> (flag, flat parameter)
FLAG_PARAMS: dict[str, tuple[str, str]] = {
    "x0": ("--x0", "x0_mm"),
    "y0": ("--y0", "y0_mm"),
    "phi0": ("--phi0", "phi0_deg"),
    "t_end": ("--t-end", "t_end_s"),
    "process_speed": ("--process-speed", "process_speed_mm_s"),
    "timing_error": ("--timing-error", TIMING_ERROR_KEY),
    "reference": ("--reference", "reference"),
    "fly_law": ("--fly-law", "fly_law"),
    "rate": ("--rate", "control_rate_hz"),
    "plant": ("--plant", "plant"),
    "noise": ("--noise", "sensor_noise"),
    "sensing": ("--sensing", "sensing"),
    "observer": ("--observer", "observer"),
    "encoder_speed": ("--encoder-speed", "encoder_speed"),
}
#: the flags whose value must be > 0 and its unit (the scenario reads 0 as "off")
POSITIVE = {"rate": "Hz", "process_speed": "mm/s"}
#: the flags that choose what an observer does: they need sensing = "edges"
EDGES_ONLY = ("observer", "encoder_speed")
#: --target X_MM,Y_MM,PHI_DEG -> these parameters
TARGET_PARAMS = ("x_target_mm", "y_target_mm", "phi_target_deg")


def parse_target(text: str) -> dict[str, float]:
    """``"X,Y,PHI"`` -> the three target parameters (a ConfigError naming ``--target``)."""
    try:
        xt, yt, pt = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--target must be X_MM,Y_MM,PHI_DEG, got {text!r}") from None
    return dict(zip(TARGET_PARAMS, (xt, yt, pt), strict=True))


def scenario_params(args: argparse.Namespace, base: dict[str, Any] | None = None,
                    swept: tuple[str, ...] = ()) -> dict[str, Any]:
    """The flat parameters the command line sets: ``base``, then --config, then the flags.

    Parameters
    ----------
    args : argparse.Namespace
        A parsed command line; a flag the command lacks or that was not given is None.
    base : dict, optional
        Parameters below the config file (a study's realistic base).
    swept : tuple of str
        Parameters the command varies over its runs (a sweep's ranges): a process speed
        among them makes it on the fly, as one set by a flag does.

    Returns
    -------
    dict
        Flat parameter names -> values; ``timing_error_mm`` is among them when given.

    Raises
    ------
    ConfigError
        A bad config file or flag value, ``--timing-error`` without on-the-fly
        registration, or ``--observer``/``--encoder-speed`` without ``--sensing
        edges``; the message names the flag.
    """
    params: dict[str, Any] = dict(base or {})
    if getattr(args, "config", None):
        params.update(load_config(args.config))
    for dest, (flag, key) in FLAG_PARAMS.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        if dest in POSITIVE and not value > 0:
            raise ConfigError(f"{flag} must be > 0 {POSITIVE[dest]} ({key}), got {value:g}")
        params[key] = value
    if getattr(args, "target", None):
        params.update(parse_target(args.target))
    speed = params.get("process_speed_mm_s", 0.0)
    on_the_fly = ("process_speed_mm_s" in swept
                  or isinstance(speed, (int, float)) and not isinstance(speed, bool)
                  and speed > 0)
    if TIMING_ERROR_KEY in (*params, *swept) and not on_the_fly:
        raise ConfigError("--timing-error needs --process-speed (on-the-fly registration)")
    if params.get("sensing") != "edges":
        for dest in EDGES_ONLY:
            if getattr(args, dest, None) is not None:
                flag = FLAG_PARAMS[dest][0]
                raise ConfigError(f"{flag} {getattr(args, dest)} needs --sensing edges (or "
                                  "sensing = \"edges\" in --config): only then does an "
                                  "observer estimate what the controller reads")
    return params


def scenario_from_args(args: argparse.Namespace):
    """The one scenario a command line describes (simulate, plan, export)."""
    from sheetsteer.scenario import scenario_from_params

    return scenario_from_params(scenario_params(args))
