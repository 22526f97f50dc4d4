"""Compliant nips: the creep law, its limits, and the controller on it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sheetsteer import ConfigError, paper_scenario, simulate
from sheetsteer.model import numeric
from sheetsteer.model.compliance import CompliantContact, ContactParams, compliant_twist_kernel
from test_model import MECH, random_states
from test_sampled import REALISTIC, check_realistic_limits

ISOTROPIC = ContactParams(plant="compliant", creep_long_n_per_mm_s=1.0, creep_lat_n_per_mm_s=1.0,
                          drag_n=0.0, drag_rot_nmm_s=0.0, friction_limit_n=1e9)


def test_isotropic_undragged_creep_is_the_rigid_plant():
    """Equal creep stiffness, no drag, far from the friction limit: eqs. (17)-(19).

    With friction_limit 1e9 N the creep law's nonlinearity is ~1e-13 relative, so the
    solutions agree to the solver's tolerance (1e-9 relative is asked)."""
    cc = CompliantContact(ISOTROPIC, MECH.r_mm, MECH.b_mm)
    for xs in random_states(200):
        tw, _ = cc.solve(0.0, xs)
        assert_allclose(tw, numeric.sheet_twist(xs, MECH), rtol=1e-9, atol=1e-9)


def test_no_slip_when_the_wheels_agree():
    cc = CompliantContact(ContactParams(plant="compliant", drag_n=0.0, drag_rot_nmm_s=0.0),
                          MECH.r_mm, MECH.b_mm)
    for xs in random_states(100):
        xs = xs.copy()
        if abs(np.sin(xs[8])) < 0.1:
            continue
        xs[6] = xs[5] * np.sin(xs[7]) / np.sin(xs[8])  # delta = 0
        _, slip = cc.solve(0.0, xs)
        assert np.abs(slip).max() <= 1e-8 * max(1.0, np.abs(xs[5:7]).max())


def test_force_balance_holds_with_drag_and_saturation():
    from sheetsteer.model import _generated as gen
    from sheetsteer.model.compliance import _balance, _stiffness

    p = ContactParams(plant="compliant", drag_n=0.5, friction_limit_n=0.3)
    rng = np.random.default_rng(3)
    for xs in random_states(80):
        xs = xs.copy()
        if abs(np.sin(xs[8])) < 0.2 or abs(np.cos(xs[7])) < 0.3 or abs(np.cos(xs[8])) < 0.3:
            continue
        # wheels that disagree by up to 1 rad/s (10 mm/s of slip: far past the 0.3 N limit)
        xs[6] = xs[5] * np.sin(xs[7]) / np.sin(xs[8]) + rng.uniform(-1.0, 1.0)
        tw, slip = compliant_twist_kernel(xs, MECH.r_mm, MECH.b_mm, p.creep_long_n_per_mm_s,
                                          p.creep_lat_n_per_mm_s, 0.3, 0.3, 0.5,
                                          p.drag_rot_nmm_s, np.full(3, np.nan))
        assert np.all(np.isfinite(tw)) and np.all(np.isfinite(slip))
        args = (xs[0], xs[1], xs[2], xs[5], xs[6], xs[7], xs[8], MECH.r_mm, MECH.b_mm)
        J = np.array(gen.contact_jacobian(*args)).reshape(4, 3)
        w = np.array(gen.wheel_surface_velocity(*args))
        _, g, _, _ = _balance(tw, J, w, _stiffness(xs[7], 1.0, 0.3),
                              _stiffness(xs[8], 1.0, 0.3), 0.09, 0.09, 0.5, p.drag_rot_nmm_s)
        # forces [N] and torque [N mm] balance to the solver's 1e-10 of the creep-force
        # scale (c |w| ~ 10-100 N here); torques carry the lever arm b = 50 mm
        assert np.abs(g[:2]).max() <= 1e-7 and abs(g[2]) <= 1e-7 * MECH.b_mm


def test_compiled_and_python_kernels_agree():
    # in the creep (unsaturated) range, where the balance has one solution
    p = ContactParams(plant="compliant", friction_limit_n=1e6)
    for xs in random_states(30):
        fast = CompliantContact(p, MECH.r_mm, MECH.b_mm, compiled=True)
        slow = CompliantContact(p, MECH.r_mm, MECH.b_mm, compiled=False)
        a, b = fast.solve(0.0, xs), slow.solve(0.0, xs)
        assert_allclose(a[0], b[0], rtol=1e-10, atol=1e-10)


def test_paper_scenario_on_the_compliant_plant():
    res = simulate(paper_scenario(plant="compliant", **REALISTIC))
    s = check_realistic_limits(res)
    assert s["plant"] == "compliant"
    assert 0.0 < s["max_slip_mm"] < 5.0 and s["max_slip_speed_mm_s"] > 0.0


def test_one_wheel_slipping_for_10ms_recovers():
    res = simulate(paper_scenario(plant="compliant", slip_fault_wheel=1, slip_fault_at_s=0.4,
                                  slip_fault_for_s=0.01, **REALISTIC))
    assert np.all(np.isfinite(res.x))
    s = check_realistic_limits(res)
    assert s["max_slip_speed_mm_s"] > 5.0  # the fault shows as real slip


@pytest.mark.slow
@pytest.mark.parametrize("x0,y0,phi0", list(itertools.product((-20.0, 20.0), (-10.0, 10.0),
                                                              (-5.0, 5.0)))
                         + [(0.0, 10.0, 5.0), (0.0, -5.0, 3.0), (7.3, -2.1, 4.4),
                            (-13.0, 6.5, -1.2)])
def test_box_on_the_compliant_plant(x0, y0, phi0):
    check_realistic_limits(simulate(paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0,
                                                   plant="compliant", **REALISTIC)))


@pytest.mark.parametrize("kw,name", [
    (dict(plant="compliant", control_rate_hz=2000.0, creep_long_n_per_mm_s=0.0),
     "creep_long_n_per_mm_s"),
    (dict(plant="compliant", control_rate_hz=2000.0, creep_lat_n_per_mm_s=-1.0),
     "creep_lat_n_per_mm_s"),
    (dict(plant="compliant", control_rate_hz=2000.0, drag_n=-0.1), "drag_n"),
    (dict(plant="compliant"), "control_rate_hz"),
    (dict(plant="elastic"), "plant"),
])
def test_bad_contact_parameters_name_themselves(kw, name):
    with pytest.raises(ConfigError, match=name):
        paper_scenario(**kw)


def test_compliant_run_with_edge_sensing_passes_the_instant_that_stopped_it():
    """A period's last RK stage (t0 + h) and the next period's first (k T) are one instant
    a few ULP apart.  The force balance's warm start once extrapolated across that gap (by
    ~2e12 times the twist's change) and, from so far out on the saturated potential,
    Newton could not always come back: this box run stopped at 0.656 s, in q3, with
    "the force balance at the nips did not converge" (24 % of the compliant runs of
    ``robustness --sensing edges``)."""
    res = simulate(paper_scenario(x0_mm=18.76735793, y0_mm=-3.24076102, phi0_deg=-0.88599219,
                                  control_rate_hz=2000.0, sensing="edges", sensor_noise=True,
                                  plant="compliant", t_end_s=0.75))
    assert res.summary()["termination"] == "end-of-time", res.summary()["message"]
