"""Control-law tests that mutation testing showed missing (see docs/mutation.md)."""

from __future__ import annotations

import math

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


# ------------------------------------------------------------------ references (paper §3)
def _fd(f, t, h=1e-5):
    """Central differences of a vector function of t (error O(h^2))."""
    return (np.array(f(t + h)) - np.array(f(t - h))) / (2.0 * h)


def test_smooth_step_values_and_extremes_by_hand():
    """sigma = 1 - (10 s^3 - 15 s^4 + 6 s^5): sigma(0) = 1, sigma(1/2) = 1/2, sigma(1) = 0;
    sigma' = -30 s^2 (1 - s)^2, -15/8 at s = 1/2; sigma'' = -60 s (1 - s)(1 - 2 s), whose
    extremes at s = 1/2 -+ sqrt(3)/6 are -+ 10 sqrt(3) / 3 (s (1 - s) = 1/6 there)."""
    from sheetsteer.control.references import _smooth_step_down

    assert _smooth_step_down(0.0) == (1.0, 0.0, 0.0)
    assert _smooth_step_down(1.0) == (0.0, 0.0, 0.0)
    assert _smooth_step_down(-0.5) == (1.0, 0.0, 0.0) and _smooth_step_down(2.0) == (0, 0, 0)
    val, d1, d2 = _smooth_step_down(0.5)
    assert (val, d1, d2) == pytest.approx((0.5, -15.0 / 8.0, 0.0), abs=1e-15)
    s = 0.5 - math.sqrt(3.0) / 6.0
    assert _smooth_step_down(s)[2] == pytest.approx(-10.0 * math.sqrt(3.0) / 3.0, rel=1e-13)
    assert _smooth_step_down(1.0 - s)[2] == pytest.approx(10.0 * math.sqrt(3.0) / 3.0,
                                                          rel=1e-13)


def test_rest_to_rest_reference_without_lateral_error_is_the_sinusoid():
    """y0 = y_T, phi0 = phi_T: nothing to correct (travel 0); x_ref = x_T + A sin(w t + psi0)
    with A = 10 mm (|dx| / sin 60 deg = 5.8 mm is less), w = 2 pi / 1.6 s, sin psi0 =
    dx / A and psi0 in the second quadrant (start towards the target)."""
    from sheetsteer.control.references import Reference, ReferenceParams

    ref = Reference.build(-5.0, 2.0, 0.01, (-10.0, 2.0, 0.01), ReferenceParams(), 50.0)
    assert ref.travel == 0.0 and ref.amplitude == 10.0
    w, psi0 = 2.0 * math.pi / 1.6, math.pi - math.asin(0.5)
    for t in (0.0, 0.3, 1.1):
        u = w * t + psi0
        expected = (-10.0 + 10.0 * math.sin(u), 10.0 * w * math.cos(u),
                    -10.0 * w * w * math.sin(u), 2.0, 0.0, 0.0, 0.01, 0.0, 0.0)
        assert ref.at(t) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert ref.at(0.0)[1] < 0.0  # towards the target at x = -10


@pytest.mark.parametrize("speed", [0.0, 40.0])
def test_reference_starts_at_the_sheet_and_its_rates_are_its_derivatives(speed):
    """From (x0, y0, phi0) = (-5, 3, 0.02) to (-10, 1, -0.01), rest to rest and on the fly
    (40 mm/s): the reference starts at the sheet's pose, and each rate is the derivative
    of its value (central differences, h = 1e-5 s: 1e-6 relative)."""
    from sheetsteer.control.references import Reference, ReferenceParams

    params = ReferenceParams(process_speed_mm_s=speed)
    ref = Reference.build(-5.0, 3.0, 0.02, (-10.0, 1.0, -0.01), params, 50.0)
    assert ref.travel > 0.0
    r0 = ref.at(0.0)
    if speed == 0.0:
        assert (r0[0], r0[3], r0[6]) == pytest.approx((-5.0, 3.0, 0.02), abs=1e-12)
    else:  # x_ref = x_T + v t + dx sigma: at t = 0 the sheet's x (timing error dx = 5)
        assert (r0[0], r0[1], r0[3], r0[6]) == pytest.approx((-5.0, 40.0, 3.0, 0.02),
                                                             abs=1e-12)
    t_done = ref.travel / speed if speed else ref.t_lateral_done
    for t in np.linspace(0.05, 0.95, 7) * t_done:
        r = np.array(ref.at(t))
        d = _fd(ref.at, t)
        for value, rate in ((0, 1), (1, 2), (3, 4), (4, 5), (6, 7), (7, 8)):
            assert r[rate] == pytest.approx(d[value], rel=1e-6, abs=1e-6 * (1 + abs(r[rate])))
    end = ref.at(1.5 * t_done)  # the lateral and skew corrections are done
    assert end[3:] == pytest.approx((1.0, 0.0, 0.0, -0.01, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("k_x, servo, expected", [
    (4.0, 16.0, (8.0, 8.0)),  # a = 4 K_x: the double pole 2 K_x (the default gains)
    (4.0, 25.0, (5.0, 20.0)),  # s^2 + 25 s + 100 = (s + 5)(s + 20)
    (4.0, 12.0, (6.0, 6.0)),  # complex pair (GainParams refuses it): the real part a/2
])
def test_q4_approach_rates_are_the_roots_by_hand(k_x, servo, expected):
    """approach_rates: the roots of s^2 + a s + a K_x, negated (kanayama module doc)."""
    from sheetsteer.control.kanayama import approach_rates

    assert approach_rates(k_x, servo) == pytest.approx(expected, rel=1e-14)


def test_handover_excess_by_hand():
    """q4's sector (handover_excess): max(-sgn(x_e) v, |v| - lambda_s |x_e|) [mm/s].

    Sheet at rest at the target's pose (phi = 0), 2 mm behind it: x_e = 2 mm seen from
    the nip pair, lambda_s = 8/s (K_x = 4/s, a = 16/s): nothing moves, so the excess is
    max(0, 0 - 16) = 0; moving the nip pair towards the target at 10 mm/s (both wheels,
    r = 10 mm, v = r theta_dot) is within lambda_s |x_e| = 16 mm/s: max(-10, 10 - 16) = -6;
    at 20 mm/s it is outside by 4; away from the target at 5 mm/s, by 5.
    """
    from sheetsteer.control.kanayama import approach_errors, handover_excess, unicycle_speeds

    target = (-10.0, 0.0, 0.0)
    xs = np.zeros(N_STATE)
    xs[S.X] = -12.0
    x_e = approach_errors(xs, target, 10.0, 50.0)[0]
    assert abs(x_e) == pytest.approx(2.0, rel=1e-14)
    assert handover_excess(xs, target, 4.0, 16.0, 10.0, 50.0) == pytest.approx(0.0, abs=1e-12)
    for speed, excess in ((10.0, -6.0), (20.0, 4.0), (-5.0, 5.0)):
        # the wheel speed that moves the nip pair at `speed` towards the target
        xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = 1.0
        per_rad = unicycle_speeds(xs, 10.0, 50.0)[0]
        assert abs(per_rad) == pytest.approx(10.0, rel=1e-14)  # v = r theta_dot
        xs[S.THETA1_DOT] = xs[S.THETA2_DOT] = speed * math.copysign(1.0, x_e) / per_rad
        assert handover_excess(xs, target, 4.0, 16.0, 10.0, 50.0) == pytest.approx(
            excess, rel=1e-12)
