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
