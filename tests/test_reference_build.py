"""The reference of a maneuver built from its start by one kernel (issue 18, item 1).

``reference_fields`` is what :meth:`Reference.build` calls and what the C controller
will run for each sheet: checked here against a hand calculation, against a bisection
written from the definition of S(t), and for translation to C.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheetsteer.control.references import (
    N_REFERENCE_PARAMS,
    Reference,
    ReferenceParams,
    reference_fields,
    rest_time_at_travel,
    travel_at,
)


def _travel_by_quadrature(t, amplitude, omega, phase):
    """S(t) = int_0^t |A w cos(w s + psi)| ds, integrated numerically (not through the
    antiderivative the kernel inverts)."""
    ts = np.linspace(0.0, t, 200001)
    return np.trapezoid(np.abs(amplitude * omega * np.cos(omega * ts + phase)), ts)


def test_the_time_the_lateral_correction_ends_by_hand():
    """dx = 0 (phase 0), dy = 2 mm: S_f = (15/8) 2 / tan 15 deg = 13.99 mm > A = 10 mm, so
    the first reversal has passed: S = A (2 - sin u) on [pi/2, pi], u = pi - asin(2 - S/A)."""
    p = ReferenceParams()
    ref = Reference.build(-10.0, 2.0, 0.0, (-10.0, 0.0, 0.0), p, 50.0)
    s_f = 15.0 / 8.0 * 2.0 / math.tan(math.radians(15.0))
    assert ref.travel == pytest.approx(s_f, rel=1e-15)
    assert ref.phase == 0.0 and ref.amplitude == 10.0
    omega = 2.0 * math.pi / 1.6
    t_hand = (math.pi - math.asin(2.0 - s_f / 10.0)) / omega
    assert ref.t_lateral_done == pytest.approx(t_hand, rel=1e-13, abs=0.0)


@settings(max_examples=60, deadline=None)
@given(amplitude=st.floats(0.5, 30.0), period=st.floats(0.2, 3.0),
       phase=st.floats(-math.pi, 2.0 * math.pi), s_target=st.floats(1e-3, 200.0))
def test_the_closed_form_is_the_first_time_the_travel_reaches_its_target(
        amplitude, period, phase, s_target):
    omega = 2.0 * math.pi / period
    t = rest_time_at_travel(amplitude, omega, phase, s_target)
    assert travel_at(t, amplitude, omega, phase) >= s_target
    # a little earlier it has not: the first such time (at a reversal S' = A w |cos|
    # vanishes and S is flat to second order, hence a step of 1e-6 periods)
    eps = 1e-6 * period
    assert travel_at(t - eps, amplitude, omega, phase) < s_target or t == 0.0
    assert _travel_by_quadrature(t, amplitude, omega, phase) == pytest.approx(
        s_target, rel=1e-6)


def test_nothing_to_correct_is_done_at_once():
    assert rest_time_at_travel(10.0, 4.0, 0.3, 0.0) == 0.0
    ref = Reference.build(-10.0, 0.0, 0.0, (-10.0, 0.0, 0.0), ReferenceParams(), 50.0)
    assert ref.travel == 0.0 and ref.t_lateral_done == 0.0


def test_build_is_the_kernel_and_on_the_fly_never_ends():
    p = ReferenceParams(process_speed_mm_s=500.0)
    rp = p.packed()
    assert len(rp) == N_REFERENCE_PARAMS
    fields = reference_fields(0.3, 5.0, 0.03, 0.0, 0.0, 0.0, rp, 50.0)
    ref = Reference.build(0.3, 5.0, 0.03, (0.0, 0.0, 0.0), p, 50.0)
    assert (ref.dy, ref.dphi, ref.amplitude, ref.omega, ref.phase, ref.travel,
            ref.t_lateral_done, ref.speed, ref.dx) == fields
    assert ref.t_lateral_done == math.inf and ref.speed == 500.0 and ref.dx == 0.3


def test_the_kernel_translates_to_c():
    from sheetsteer.export.ctranslate import D, Translator, arr

    tr = Translator()
    f = tr.function(reference_fields, [D, D, D, D, D, D, arr(N_REFERENCE_PARAMS), D])
    assert f.ret == ("v", 9)
    assert "ss_k_rest_time_at_travel" in [g.name for g in tr.functions]
