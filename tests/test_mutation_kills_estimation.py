"""Tests written against the survivors of the estimation package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: an observer follows a
sheet held at rest, whatever its encoders' speed mode."""

from __future__ import annotations

import numpy as np
import pytest

from sheetsteer.engines.sensing import EdgeObserver
from sheetsteer.model.state import S
from sheetsteer.problem import Problem
from sheetsteer.scenario import paper_scenario
from sheetsteer.sensing.measurement import noise_draws

RATE = 2000.0


def _observer(n=6, **kw):
    sc = paper_scenario(control_rate_hz=RATE, sensing="edges", t_end_s=0.1, **kw)
    pb = Problem.from_scenario(sc)
    return sc, pb, EdgeObserver(pb, 1.0 / RATE, n, noise_draws(sc.sensors, n),
                                compiled=False)


@pytest.mark.parametrize("mode", ["counts", "window", "edge_timing"])
def test_the_observer_follows_a_sheet_at_rest_whatever_the_encoders_speed_mode(mode):
    sc, pb, ob = _observer(encoder_speed=mode)
    for k in range(5):
        y = ob.step(k / RATE, pb.x0, np.zeros(4))
        assert np.all(np.isfinite(y)), (mode, k)
    assert abs(y[S.X] - sc.x0_mm) < 0.1 and abs(y[S.Y] - sc.y0_mm) < 0.1
    assert abs(y[S.THETA1_DOT]) < 0.5 and abs(y[S.THETA2_DOT]) < 0.5  # the wheels at rest
