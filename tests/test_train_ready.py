"""The nips' ready phase against the closed form of the sampled servo it runs.

With no lag, q3's steering servo holds u = -k phi_n over each period T, so the
steering falls as phi_{n+1} = (1 - k T) phi_n (exact: the angle is the integral of a
constant rate), and at the slew limit by the limit times T; the wheels' servo at
k T = 1 reaches the ready speed in one period.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario
from sheetsteer.model.state import S
from sheetsteer.problem import initial_state
from sheetsteer.studies.train_ready import READY_HORIZON_S, ready_time_s

T = 1.0 / 2000.0


@pytest.fixture(scope="module")
def sc():
    return on_the_fly_scenario(500.0, control_rate_hz=2000.0, final_steer_tol_deg=0.05,
                               t_end_s=0.266, x0_mm=-1.5, x_target_mm=-1.5)


def _open(sc, phi1_deg=0.0, phi2_deg=0.0, dw=0.0):
    x = initial_state(sc)
    x[S.PHI1], x[S.PHI2] = math.radians(phi1_deg), math.radians(phi2_deg)
    x[S.THETA1_DOT] += dw
    return x


def periods_to(phi0: float, tol: float, k: float, rate_limit: float = math.inf) -> int:
    """Samples until |phi_n| <= tol under the sampled servo (hand recursion, deg)."""
    n, phi = 0, phi0
    while abs(phi) > tol:
        step = min(k * abs(phi), rate_limit) * T
        phi -= math.copysign(step, phi)
        n += 1
    return n


def test_the_steering_returns_as_the_sampled_servo_by_hand(sc):
    # 0.2 deg at k = 50/s: (1 - 0.025)^n <= 0.25, n = ceil(ln 0.25 / ln 0.975) = 55
    n = math.ceil(math.log(0.05 / 0.2) / math.log(1 - 50 * T))
    assert n == 55 == periods_to(0.2, 0.05, 50.0)
    x = _open(sc, 0.2, -0.1)
    for compiled in (True, False):
        assert ready_time_s(sc, x, initial_state(sc), compiled=compiled) == pytest.approx(
            55 * T, abs=1e-12)


def test_the_slew_limit_holds_the_return_back(sc):
    """15 deg: the command 50 * 15 = 750 deg/s is held to 600 deg/s until phi < 12 deg,
    ten periods of 0.3 deg; then geometric: 217 more to 0.05 deg."""
    n = periods_to(15.0, 0.05, 50.0, rate_limit=600.0)
    assert n == 10 + math.ceil(math.log(0.05 / 12.0) / math.log(1 - 50 * T)) == 227
    x = _open(sc, 15.0, 15.0)
    assert ready_time_s(sc, x, initial_state(sc)) == pytest.approx(227 * T, abs=1e-12)


def test_the_wheels_reach_the_process_speed_in_one_period(sc):
    """kT = 2000 / 2000 = 1: deadbeat (an acceleration of 2000 * 0.05 = 100 rad/s^2)."""
    x = _open(sc, dw=0.05)
    assert ready_time_s(sc, x, initial_state(sc)) == pytest.approx(T, abs=1e-15)
    assert ready_time_s(sc, initial_state(sc), initial_state(sc)) == 0.0


def test_the_wheels_accel_limit_holds_them_back(sc):
    """5 rad/s off at 4000 rad/s^2: the command 10,000 rad/s^2 is held to 4,000 for two
    periods (5 - 2 * 2 = 1 rad/s), then deadbeat: three periods."""
    x = _open(sc, dw=5.0)
    assert ready_time_s(sc, x, initial_state(sc)) == pytest.approx(3 * T, abs=1e-15)


def test_a_lag_changes_the_return_and_a_slow_servo_is_never_ready(sc):
    x = _open(sc, 0.2, 0.2)
    lagged = sc.with_params(steer_lag_s=0.005)
    t_lag = ready_time_s(lagged, x, initial_state(sc))
    assert t_lag == ready_time_s(lagged, x, initial_state(sc), compiled=False)
    assert t_lag != pytest.approx(55 * T) and math.isfinite(t_lag)
    # k = 1/s from 1 deg: ln(20) = 3 s to 0.05 deg, beyond the horizon
    slow = sc.with_params(steer_servo=1.0)
    assert READY_HORIZON_S < math.log(20.0)
    assert ready_time_s(slow, _open(sc, 1.0), initial_state(sc)) == math.inf
    bad = _open(sc)
    bad[S.PHI1] = np.nan
    assert ready_time_s(sc, bad, initial_state(sc)) == math.inf
