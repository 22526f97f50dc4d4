"""The ready phase: the steerable nips' own return to the ready state after they open.

When the transfer nip takes a sheet, the steerable nips open: nothing couples them to
a sheet any more until the next lead edge arrives.  By then they must be *ready*: zero
steering and the process speed, the state every sheet of a train starts its steering
window from (:func:`sheetsteer.problem.initial_state` on the fly).  Getting there is a
servo problem of the actuators alone, so it is modelled as that and not as a mode of
the automaton (whose modes and guards all read a sheet under the nips):

* the controller commands, each control period, q3's servos (the start mode's
  :func:`~sheetsteer.control.kanayama.zero_steer_kernel`, with the sheet gone): the
  wheels towards the ready speed at ``wheel_servo``, the steering towards zero at
  ``steer_servo``;
* the actuators deliver that command through their own limits and lags, the kernels of
  the sampled loop (:func:`~sheetsteer.model.actuators.actuator_rates`, hard stops
  :func:`~sheetsteer.model.actuators.apply_stops`), held over the period and integrated
  by RK4 with the loop's ``plant_substeps``; the open nips carry no sheet, so the sheet's
  twist is zero.

The ready time is the first sample from which both steering angles stay within
``final_steer_tol_deg`` of zero and both wheel speeds within ``final_speed_tol_rad_s`` of
the ready speed, up to :data:`READY_HORIZON_S`; never ready within it is ``inf``.  The
actuators start from the plant state at the transfer (steering angles, wheel speeds);
their lag states (the acceleration and steering rate actually delivered, with a lag)
start at zero, as the run's metrics do not keep them.
"""

from __future__ import annotations

import math

import numpy as np

from sheetsteer.jit import Jit, drop_stale_cache, jitable
from sheetsteer.model.actuators import actuator_rates, apply_stops, pack_actuators
from sheetsteer.model.numeric import plant_rates_into
from sheetsteer.model.state import N_STATE, S

#: how long after the nips open the return is followed [s]: 40 times the slowest return
#: the default limits allow (30 deg of steering at 600 deg/s, 50 ms); a return not done
#: by then counts as never ready
READY_HORIZON_S = 2.0
#: the sources the compiled return is built from (relative to the package)
SOURCES = ("studies/train_ready.py", "model/actuators.py", "model/numeric.py",
           "model/state.py", "model/_generated.py", "model/ranges.py")


@jitable(refcount=False)
def ready_command(z, w1, w2, wheel_servo, steer_servo, u_cmd):
    """q3's servos with the sheet gone, into ``u_cmd``: wheels to (w1, w2), steering to 0."""
    u_cmd[0] = wheel_servo * (w1 - z[S.THETA1_DOT])
    u_cmd[1] = wheel_servo * (w2 - z[S.THETA2_DOT])
    u_cmd[2] = -steer_servo * z[S.PHI1]
    u_cmd[3] = -steer_servo * z[S.PHI2]


@jitable(refcount=False)
def is_ready(z, w1, w2, steer_tol_rad, speed_tol):
    """Both steering angles within ``steer_tol_rad`` of 0, both wheels ``speed_tol`` of (w1, w2)."""
    return (abs(z[S.PHI1]) <= steer_tol_rad and abs(z[S.PHI2]) <= steer_tol_rad
            and abs(z[S.THETA1_DOT] - w1) <= speed_tol
            and abs(z[S.THETA2_DOT] - w2) <= speed_tol)


@jitable
def _open_rates(z, u_cmd, ap, u, dua, tw, out):
    """d/dt of (plant state, lag states) with the nips open: the actuators, no sheet."""
    actuator_rates(z, u_cmd, ap, u, dua)
    plant_rates_into(z, u, tw, out)
    for k in range(4):
        out[N_STATE + k] = dua[k]


@jitable
def ready_return(z0, w1, w2, wheel_servo, steer_servo, ap, period_s, substeps, n_periods,
                 steer_tol_rad, speed_tol):
    """The ready time [s] of actuators starting at ``z0`` (plant state, then 4 lag states).

    Sampled at ``period_s`` for ``n_periods`` periods: the time of the first sample from
    which every later sample is ready (:func:`is_ready`), or ``inf`` if the last is not.
    """
    n = z0.shape[0]
    z = z0.copy()
    u_cmd, u, dua, tw = np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(3)
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    zs = np.empty(n)
    h = period_s / substeps
    last_out = -1
    for k in range(n_periods + 1):
        if not is_ready(z, w1, w2, steer_tol_rad, speed_tol):
            last_out = k
        if k == n_periods:
            break
        ready_command(z, w1, w2, wheel_servo, steer_servo, u_cmd)
        for _ in range(substeps):
            _open_rates(z, u_cmd, ap, u, dua, tw, k1)
            for i in range(n):
                zs[i] = z[i] + 0.5 * h * k1[i]
            _open_rates(zs, u_cmd, ap, u, dua, tw, k2)
            for i in range(n):
                zs[i] = z[i] + 0.5 * h * k2[i]
            _open_rates(zs, u_cmd, ap, u, dua, tw, k3)
            for i in range(n):
                zs[i] = z[i] + h * k3[i]
            _open_rates(zs, u_cmd, ap, u, dua, tw, k4)
            for i in range(n):
                z[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            apply_stops(z, ap)
    if last_out == n_periods:
        return math.inf
    return (last_out + 1) * period_s


_COMPILED = None


def compiled_return():
    """:func:`ready_return` compiled (numba's cache in studies/, dropped when a source changes)."""
    global _COMPILED
    if _COMPILED is None:
        drop_stale_cache("train_ready", SOURCES, folder="studies")
        _COMPILED = Jit()(ready_return)
    return _COMPILED


def ready_time_s(sc, x_open: np.ndarray, ready_state: np.ndarray, *,
                 compiled: bool = True) -> float:
    """The ready time [s] of the nips after they open on the plant state ``x_open``.

    Parameters
    ----------
    sc : Scenario
        The sheet's scenario: its actuators, gains, control rate and spec tolerances.
    x_open : ndarray (9,)
        The plant state when the nips open (the state at the transfer).
    ready_state : ndarray (9,)
        The ready state (its wheel speeds are the target; the steering's is zero).
    compiled : bool
        Run the compiled return (default) or the same source as Python (the oracle).

    Returns
    -------
    float
        Seconds from the opening to ready, a whole number of control periods; ``inf``
        when not ready within :data:`READY_HORIZON_S` (or for a non-finite state).
    """
    x_open = np.asarray(x_open, dtype=float)
    if not np.all(np.isfinite(x_open)):
        return math.inf
    rate = sc.sampled.control_rate_hz
    period = 1.0 / rate
    z0 = np.concatenate([x_open, np.zeros(4)])
    fn = compiled_return() if compiled else ready_return
    return float(fn(z0, float(ready_state[S.THETA1_DOT]), float(ready_state[S.THETA2_DOT]),
                    sc.gains.wheel_servo, sc.gains.steer_servo, pack_actuators(sc.actuators),
                    period, sc.sampled.plant_substeps, int(round(READY_HORIZON_S * rate)),
                    math.radians(sc.spec.final_steer_tol_deg), sc.spec.final_speed_tol_rad_s))


__all__ = ["READY_HORIZON_S", "is_ready", "ready_command", "ready_return", "ready_time_s"]
