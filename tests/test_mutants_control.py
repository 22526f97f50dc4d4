"""Control-law tests that mutation testing showed missing (see docs/mutation.md)."""

from __future__ import annotations

import numpy as np
import pytest

from sheetsteer.control.kanayama import zero_steer_kernel
from sheetsteer.model.state import N_STATE, S

RNG = np.random.default_rng(7)


@pytest.mark.parametrize("k", range(5))
def test_q3_law_tracks_speed_only_whatever_the_lateral_and_skew_errors(k):
    """q3 runs Kanayama with K_y = K_phi = 0 and omega_r = 0: no wheel-speed differential.

    With both wheels at the same speed, both get the same acceleration however far the
    sheet is off the reference laterally and in skew; the steering servos drive the
    steering to zero at steer_servo per second.
    """
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.Y], xs[S.PHI] = RNG.uniform(-20, 20), RNG.uniform(-10, 10), RNG.uniform(
        -0.1, 0.1)
    xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = RNG.uniform(-3, 3)
    xs[S.PHI1], xs[S.PHI2] = RNG.uniform(-0.2, 0.2, 2)
    ref = (RNG.uniform(-20, 20), RNG.uniform(-40, 40), 0.0, RNG.uniform(-10, 10), 0.0, 0.0,
           RNG.uniform(-0.1, 0.1), 0.0, 0.0)
    u = zero_steer_kernel(0.0, xs, ref, 4.0, 100.0, 50.0, 10.0, 50.0)
    assert u[0] == pytest.approx(u[1], rel=1e-12, abs=1e-9)
    assert abs(u[0]) > 1.0  # the speed error is acted on
    np.testing.assert_allclose(u[2:], -50.0 * xs[[S.PHI1, S.PHI2]], rtol=1e-15)
