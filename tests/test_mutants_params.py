"""Every parameter is validated and names itself (mutation survivors in the groups' checks).

The scenario's contract (``sheetsteer.scenario``): every parameter is checked once at
construction and a bad value raises ``ConfigError`` naming the parameter.  Every
parameter is a finite quantity, so NaN and +-inf are bad for all of them; only the
six pose values, the edge sensors' world coordinates and a sensor's bias are signed, so
-1 is bad for every other parameter.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sheetsteer import ConfigError, paper_scenario
from sheetsteer.scenario import flat_keys

SIGNED = {"x0_mm", "y0_mm", "phi0_deg", "x_target_mm", "y_target_mm", "phi_target_deg",
          # where the edge sensors sit (world coordinates) and which way a sensor is biased
          "side_sensor_x1_mm", "side_sensor_x2_mm", "side_sensor_y_mm", "lead_sensor_offset_mm",
          "lead_sensor_y_mm", "edge_fault_bias_um"}


@pytest.mark.parametrize("name", sorted(flat_keys()))
def test_every_parameter_rejects_non_finite_values_by_name(name):
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ConfigError, match=rf"\b{name}\b"):
            paper_scenario(**{name: bad})


@pytest.mark.parametrize("name", sorted(set(flat_keys()) - SIGNED))
def test_every_unsigned_parameter_rejects_minus_one_by_name(name):
    with pytest.raises(ConfigError, match=rf"\b{name}\b"):
        paper_scenario(**{name: -1.0})


@pytest.mark.parametrize("name", sorted(SIGNED))
def test_pose_values_may_be_negative(name):
    assert paper_scenario(**{name: -1.0}).flat()[name] == -1.0


def test_min_dwell_may_be_zero_but_not_infinite():
    assert paper_scenario(min_dwell_s=0.0).switching.min_dwell_s == 0.0
    with pytest.raises(ConfigError, match="min_dwell_s"):
        paper_scenario(min_dwell_s=math.inf)


# ----------------------------------------------------------------------------- odds and ends
def test_callable_name_falls_back_to_name_then_repr():
    from sheetsteer.hybrid import callable_name

    class Law:
        def __call__(self, t, x, p):
            return x

        def __repr__(self):
            return "<law>"

    law = Law()  # an instance has neither __qualname__ nor __name__ of its own
    assert callable_name(law) == "<law>"
    law.__name__ = "named_law"
    assert callable_name(law) == "named_law"


def test_edge_table_refuses_an_automaton_with_other_flows():
    from sheetsteer.nips.automaton import SheetMode, SwitchingParams, build_automaton
    from sheetsteer.nips.compiled import edge_table

    aut = build_automaton(SwitchingParams())
    modes = tuple(dataclasses.replace(m, flow=lambda t, x, p: x) if m.key is SheetMode.Q2
                  else m for m in aut.modes)
    with pytest.raises(ValueError, match="flows are not the compiled engine's FLOWS"):
        edge_table(dataclasses.replace(aut, modes=modes))


def test_compiled_creep_kernel_is_built_once_and_agrees(monkeypatch):
    from sheetsteer.model import compliance

    monkeypatch.setattr(compliance, "_COMPILED", None)
    k = compliance._compiled_kernel()
    assert callable(k) and compliance._compiled_kernel() is k  # built once, then reused
    contact = compliance.CompliantContact(compliance.ContactParams(), 10.0, 50.0)
    python = compliance.CompliantContact(compliance.ContactParams(), 10.0, 50.0, compiled=False)
    xs = np.array([-3.0, 2.0, 0.01, 0.0, 0.0, 2.0, 2.2, 0.05, -0.04])
    for a, b in zip(contact.solve(0.0, xs), python.solve(0.0, xs), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_law_wrappers_pass_each_gain_to_its_place():
    """The parameter-object forms of the laws equal the kernels called by hand."""
    from sheetsteer.control.feedback_linearization import normal_mode_kernel, normal_mode_law
    from sheetsteer.control.gains import GainParams
    from sheetsteer.control.kanayama import zero_steer_kernel, zero_steer_law
    from sheetsteer.control.singular_speed import singular_speed_kernel, singular_speed_law
    from sheetsteer.model.params import MechanismParams

    # every gain distinct, so that a gain passed in the wrong place changes the command
    g = GainParams(k_x=3.1, q_x=2.3, k_y=5.7, q_y=7.9, k_phi=4.3, q_phi=6.1, q_delta=11.0,
                   kanayama_kx=1.7, wheel_servo=90.0, steer_servo=45.0)
    m = MechanismParams(r_mm=9.0, b_mm=47.0)
    xs = [-3.0, 2.0, 0.01, 0.0, 0.0, 2.0, 2.5, 0.2, 0.15]
    ref = (1.0, 20.0, -3.0, 0.5, 1.0, -2.0, 0.01, 0.02, 0.0)
    x = np.array(xs)
    np.testing.assert_array_equal(
        normal_mode_law(0.1, xs, ref, g, m),
        normal_mode_kernel(0.1, x, ref, 3.1, 2.3, 5.7, 7.9, 4.3, 6.1, 11.0, 9.0, 47.0))
    np.testing.assert_array_equal(
        singular_speed_law(0.1, xs, ref, g, m),
        singular_speed_kernel(0.1, x, ref, 3.1, 2.3, 11.0, 9.0, 47.0))
    np.testing.assert_array_equal(
        zero_steer_law(0.1, xs, ref, g, m),
        zero_steer_kernel(0.1, x, ref, 1.7, 90.0, 45.0, 9.0, 47.0))
