"""Tests written against the survivors of the model package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: the rule a function's
docstring states, worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.model.actuators import ActuatorParams, Actuators
from sheetsteer.model.ranges import NIP_MARGIN_MM, nip1_target_margin_mm
from sheetsteer.model.state import S


def test_the_hard_stops_clamp_steering_and_wheel_speed_to_the_limits():
    act = Actuators(ActuatorParams(steer_limit_deg=30.0, wheel_speed_limit_rad_s=100.0),
                    10.0, 50.0)
    z = np.zeros(len(S))
    z[S.PHI1], z[S.PHI2] = math.radians(40.0), math.radians(-35.0)
    z[S.THETA1_DOT], z[S.THETA2_DOT] = 150.0, -20.0
    act.stops(z)
    assert z[S.PHI1] == pytest.approx(math.radians(30.0))
    assert z[S.PHI2] == pytest.approx(math.radians(-30.0))
    assert z[S.THETA1_DOT] == 100.0 and z[S.THETA2_DOT] == -20.0  # the second within


def test_nip1_target_margin_by_hand():
    # target (0, 0, 0), nip 1 at (0, b = 50): along the sheet u = 0, across v = 50; the
    # slacks are L/2 - 10 - 0 = 140 and W/2 - 10 - 50 = 40 on a 300 x 200 mm sheet
    assert NIP_MARGIN_MM == 10.0
    assert nip1_target_margin_mm(0.0, 0.0, 0.0, 50.0, 300.0, 200.0) == pytest.approx(40.0)
    # a long, narrow sheet: the along-sheet slack is the smaller, 60 / 2 - 10 - |u| at x = 5
    assert nip1_target_margin_mm(5.0, 0.0, 0.0, 50.0, 60.0, 400.0) == pytest.approx(15.0)


def test_the_contact_hessian_is_the_derivative_of_the_net_force():
    """_hessian is the Hessian of the potential whose gradient _net_force returns: central
    differences of that gradient (step 1e-6, error O(h^2)) give it, cross terms included,
    at a twist with both drag components nonzero."""
    from sheetsteer.model.compliance import _hessian, _net_force

    x, y, b = 3.0, -2.0, 50.0
    w = (40.0, 5.0, 35.0, -4.0)
    C1, C2 = (2.0, 0.3, 1.5), (1.8, -0.2, 1.2)
    ia1, ia2, drag, k_rot = 0.02, 0.03, 0.7, 0.4
    tw = np.array([38.0, 2.5, 0.01])

    def grad(t):
        return np.array(_net_force(x, y, b, t[0], t[1], t[2], w, C1, C2, ia1, ia2, drag,
                                   k_rot)[:3])

    G = _net_force(x, y, b, *tw, w, C1, C2, ia1, ia2, drag, k_rot)
    H = _hessian(x, y, b, tw[0], tw[1], G, C1, C2, ia1, ia2, drag, k_rot)
    h = 1e-6
    fd = np.array([(grad(tw + h * e) - grad(tw - h * e)) / (2 * h) for e in np.eye(3)]).T
    upper = [fd[0, 0], fd[0, 1], fd[0, 2], fd[1, 1], fd[1, 2], fd[2, 2]]
    np.testing.assert_allclose(H, upper, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_the_net_force_is_the_gradient_of_the_contact_potential():
    """_net_force's (g0, g1, g2) is the gradient of _potential: central differences of
    the potential (each evaluated with the G of its own twist) give it."""
    from sheetsteer.model.compliance import _net_force, _potential

    x, y, b = -4.0, 1.5, 50.0
    w = (40.0, 5.0, 35.0, -4.0)
    C1, C2 = (2.0, 0.3, 1.5), (1.8, -0.2, 1.2)
    ia1, ia2, drag, k_rot = 0.02, 0.03, 0.7, 0.4
    tw = np.array([38.0, 2.5, 0.01])

    def pot(t):
        G = _net_force(x, y, b, t[0], t[1], t[2], w, C1, C2, ia1, ia2, drag, k_rot)
        return _potential(t[0], t[1], t[2], G, drag, k_rot)

    g = _net_force(x, y, b, *tw, w, C1, C2, ia1, ia2, drag, k_rot)[:3]
    h = 1e-5
    fd = [(pot(tw + h * e) - pot(tw - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_the_reference_balance_returns_the_derivatives_of_its_potential():
    """_balance (the NumPy form of the balance that test_compliance.py checks the kernel
    against): its gradient is the central difference of its potential, and its Hessian
    that of its gradient."""
    from sheetsteer.model.compliance import _balance

    J = np.array([[1.0, 0.0, -50.0], [0.0, 1.0, 3.0], [1.0, 0.0, 50.0], [0.0, 1.0, -2.0]])
    w = np.array([40.0, 5.0, 35.0, -4.0])
    C1 = np.array([[2.0, 0.3], [0.3, 1.5]])
    C2 = np.array([[1.8, -0.2], [-0.2, 1.2]])
    a1, a2, drag, k_rot = 50.0, 30.0, 0.7, 0.4
    tw = np.array([38.0, 2.5, 0.01])

    def f(t):
        return _balance(t, J, w, C1, C2, a1, a2, drag, k_rot)

    pot, grad, hess, s = f(tw)
    np.testing.assert_allclose(s, J @ tw - w)
    h = 1e-5
    g_fd = [(f(tw + h * e)[0] - f(tw - h * e)[0]) / (2 * h) for e in np.eye(3)]
    H_fd = np.array([(f(tw + h * e)[1] - f(tw - h * e)[1]) / (2 * h) for e in np.eye(3)]).T
    np.testing.assert_allclose(grad, g_fd, rtol=1e-5, atol=1e-6 * np.abs(g_fd).max())
    np.testing.assert_allclose(hess, H_fd, rtol=1e-5, atol=1e-6 * np.abs(H_fd).max())
