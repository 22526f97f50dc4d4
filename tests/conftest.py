"""Shared checks of the core issue's limits on one maneuver."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import paper_scenario, simulate
from sheetsteer.model.state import S


def check_core_limits(res, t_limit_s: float) -> None:
    """Assert every 'done when' limit of the core issue on one result.

    Tolerances are the issue's: final |x|, |y| <= 0.01 mm, |phi| <= 0.01 deg,
    |theta_dot| <= 0.01 rad/s, |phi_i| <= 0.01 deg, converged by ``t_limit_s``;
    <= 40 switches; |phi_i| <= 30 deg; no wheel-speed sign change inside a q1
    interval; |delta| <= 1e-3 r max|theta_dot| in q1 and q2; steering jump at
    q1 -> q4 <= 0.05 deg; ends in q4.
    """
    s = res.summary()
    assert res.success, res.message
    assert s["converged"], s["final"]
    assert s["t_converged_s"] <= t_limit_s, s["t_converged_s"]
    f = s["final"]
    assert abs(f["x_mm"]) <= 0.01 and abs(f["y_mm"]) <= 0.01
    assert abs(f["phi_deg"]) <= 0.01
    assert abs(f["theta1_dot_rad_s"]) <= 0.01 and abs(f["theta2_dot_rad_s"]) <= 0.01
    assert abs(f["phi1_deg"]) <= 0.01 and abs(f["phi2_deg"]) <= 0.01
    assert s["switch_count"] <= 40
    assert s["max_abs_steering_deg"] <= 30.0
    modes = [m["mode"] for m in s["modes"]]
    assert modes[0] == "q3" and modes[-1] == "q4"
    jump = s["steering_jump_q1_q4_deg"]
    assert jump is None or jump <= 0.05
    r = res.scenario.mechanism.r_mm
    speeds = res.x[:, [S.THETA1_DOT, S.THETA2_DOT]]
    delta_bound = 1e-3 * r * np.abs(speeds).max()
    in_lin = np.isin(res.mode, ["q1", "q2"])
    if in_lin.any():
        assert np.abs(res.derived["delta"][in_lin]).max() <= delta_bound
    for jj in np.unique(res.j[res.mode == "q1"]):
        sel = (res.j == jj)
        for k in (0, 1):
            v = speeds[sel, k]
            assert (np.all(v > 0) or np.all(v < 0)), f"wheel {k + 1} changes sign in q1 (j={jj})"


@pytest.fixture(scope="session")
def paper_result():
    """The paper scenario on the reference engine (the generic hybrid simulator)."""
    return simulate(paper_scenario(), engine="reference")


@pytest.fixture(scope="session")
def paper_result_fast():
    """The paper scenario on the fast (numba) engine."""
    return simulate(paper_scenario(), engine="fast")


def reversal_times(res) -> np.ndarray:
    """Times where the sheet's longitudinal velocity changes sign (before q4)."""
    xd = res.derived["x_dot"]
    pre = res.mode != "q4"
    idx = np.flatnonzero((np.sign(xd[:-1]) * np.sign(xd[1:]) < 0) & pre[:-1] & pre[1:])
    return res.t[idx]


__all__ = ["check_core_limits", "reversal_times", "math"]
