"""q4 settling after a plan (issue 18 item 2's worst case): the approach's tail.

On the noise-free 2 kHz loop the wheel-speed reading is quantized (q = 2 pi / (counts *
window) = 0.0192 rad/s at 65,536 counts and 5 ms), so below q/2 it reads 0 and q4's speed
servo, v' = a (K x_e - v), loses its damping: the loop is x'' = -a K x there, an undamped
oscillator of omega = sqrt(a K) whose amplitude settles where its peak speed is q/2,
A = q r / (2 omega).  At q4's design rate (omega = 2 K_x = 8/s) that is 12 um, above the
0.01 mm spec, and a run drifted in and out of spec for ever.  The tail gain
(:func:`~sheetsteer.control.kanayama.approach_tail_scale`) raises omega near the target.

Checked here: the design rate away from the target (closed form), the dead zone's
amplitude against A = q r / (2 omega) with and without the tail, and the issue's case:
t_converged does not move when t_end grows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.control import kanayama
from sheetsteer.model.numeric import plant_flow_kernel
from sheetsteer.model.state import N_STATE, S

R, B = 10.0, 100.0
K_X, SERVO = 4.0, 16.0  # GainParams defaults: a double pole at lambda = 2 K_x = 8/s
Q_SPEED = 2.0 * math.pi / (65536 * 0.005)  # the default speed reading's quantum [rad/s]


def _q4_run(x0_mm, t_s, rate_hz=2000.0, q_speed=0.0, substeps=10):
    """The rigid plant under q4 sampled at rate_hz (zero-order hold), the law reading the
    wheel speeds rounded to q_speed (0: exact); returns (t, x [mm], wheel speed [rad/s])."""
    xs = np.zeros(N_STATE)
    xs[S.X] = x0_mm
    n = int(round(t_s * rate_hz))
    h = 1.0 / rate_hz / substeps
    out = np.empty((n + 1, 3))
    out[0] = 0.0, xs[S.X], xs[S.THETA1_DOT]
    for k in range(n):
        view = xs.copy()
        if q_speed > 0.0:
            for i in (S.THETA1_DOT, S.THETA2_DOT):
                view[i] = q_speed * round(view[i] / q_speed)
        u = np.array(kanayama.approach_kernel(k / rate_hz, view, (0.0, 0.0, 0.0), K_X, 1.0,
                                              10.0, SERVO, 100.0, 50.0, R, B))
        for _ in range(substeps):  # RK4 under the held input
            k1 = plant_flow_kernel(xs, u, R, B)
            k2 = plant_flow_kernel(xs + 0.5 * h * k1, u, R, B)
            k3 = plant_flow_kernel(xs + 0.5 * h * k2, u, R, B)
            k4 = plant_flow_kernel(xs + h * k3, u, R, B)
            xs = xs + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = (k + 1) / rate_hz, xs[S.X], xs[S.THETA1_DOT]
    return out


def test_tail_scale_is_continuous_and_bounded():
    h, g = kanayama.APPROACH_TAIL_MM, kanayama.APPROACH_TAIL_GAIN
    assert kanayama.approach_tail_scale(0.0) == g
    assert kanayama.approach_tail_scale(h) == 1.0
    assert kanayama.approach_tail_scale(-10 * h) == 1.0
    assert kanayama.approach_tail_scale(0.5 * h) == pytest.approx(1.0 + 0.75 * (g - 1.0),
                                                                  rel=1e-15)


def test_q4_error_decays_at_its_design_rate_outside_the_tail():
    # exact readings, from rest 0.3 mm off: e(t) = e0 (1 + lam t) exp(-lam t), lam = 8/s,
    # while |e| > the tail (the loop is linear there); sampled at 20 kHz so the ZOH's
    # lag (lam T / 2 = 2e-4 of the rate) stays inside the tolerance
    e0 = 0.3
    run = _q4_run(-e0, 0.4, rate_hz=20000.0)
    lam = 2.0 * K_X
    t, x = run[:, 0], run[:, 1]
    outside = np.abs(x) > kanayama.APPROACH_TAIL_MM
    assert outside.sum() > 0.8 * 0.4 * 20000 * 0.5  # most of the first 0.2 s at least
    want = -e0 * (1.0 + lam * t) * np.exp(-lam * t)
    assert np.max(np.abs(x[outside] - want[outside])) < 1e-3 * e0
    # and it does not overshoot on the way in
    assert np.all(x <= 1e-9)


def test_quantized_speed_reading_dead_zone_amplitude():
    # from 37 um at rest (the IPOPT plan's end error at the start), a second of q4
    # on the quantized reading; the residual oscillation's amplitude is the dead zone's,
    # A = q r / (2 omega), omega = m lam with m the tail factor at that amplitude
    lam = 2.0 * K_X
    run = _q4_run(-0.037, 1.5, q_speed=Q_SPEED)
    late = run[run[:, 0] >= 0.75]
    amp = np.max(np.abs(late[:, 1]))
    m = kanayama.approach_tail_scale(amp)
    assert amp == pytest.approx(Q_SPEED * R / (2.0 * m * lam), rel=0.25)
    assert amp < 0.01 * 0.7  # inside the 0.01 mm spec with margin
    assert np.max(np.abs(late[:, 2])) <= 0.01  # the at-rest speed limit


def test_without_the_tail_the_dead_zone_leaves_the_spec(monkeypatch):
    # the same run at q4's design gain only (the law as it was): A = q r / (2 lam) = 12 um
    monkeypatch.setattr(kanayama, "APPROACH_TAIL_GAIN", 1.0)
    lam = 2.0 * K_X
    run = _q4_run(-0.037, 1.5, q_speed=Q_SPEED)
    amp = np.max(np.abs(run[run[:, 0] >= 0.75, 1]))
    assert amp == pytest.approx(Q_SPEED * R / (2.0 * lam), rel=0.25)
    assert amp > 0.01


@pytest.mark.slow
def test_plan_run_converges_independently_of_t_end():
    # the case: the IPOPT plan from (-12.84, 2.80, -0.33 deg) on the ideal 2 kHz
    # loop converged at 0.359 s with t_end 0.5 and never with t_end 1.0 before the tail
    pytest.importorskip("casadi")
    got = []
    for t_end in (0.5, 1.0):
        sc = paper_scenario(x0_mm=-12.84, y0_mm=2.80, phi0_deg=-0.33, t_end_s=t_end,
                            reference="optimal", control_rate_hz=2000.0)
        got.append(simulate(sc).summary()["t_converged_s"])
    assert got[0] is not None and got[0] < 0.5
    assert got[1] == got[0]
