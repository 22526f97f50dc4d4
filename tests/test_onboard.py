"""The on-board planner (reference = "onboard"): library, kernel, fallback, hash, sampled loop.

A small library (2 x 2 x 3 nodes, away from the trivial start) is built once into a
temporary cache; the core box's full library is the benchmark's (bench_onboard.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sheetsteer import paper_scenario
from sheetsteer.control import plan_reference as tab
from sheetsteer.model import _generated as gen
from sheetsteer.planning import library
from sheetsteer.planning.onboard import plan_onboard
from sheetsteer.planning.onboard_kernel import OnboardStatus, onboard_plan, table_size
from sheetsteer.problem import Problem, plan_of
from sheetsteer.scenario import ConfigError

pytest.importorskip("casadi")

#: x0 in [4, 8] mm, y0 in [2, 4] mm, phi0 in [1, 3] deg
BOX = library.Box((4.0, 8.0), (2.0, 4.0), (1.0, 3.0), (2, 2, 3))
FRACTION = 0.85
LIMITS = np.array([100.0, 4000.0, math.radians(30.0), math.radians(600.0)])  # paper_scenario's


def _sc(x0, y0, phi0, **kw):
    return paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0, **{"t_end_s": 0.5, **kw})


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return library.build(_sc(0.0, 0.0, 0.0), BOX, folder=tmp_path_factory.mktemp("plans"),
                         progress=None)


def _rows(table):
    n = int(table[0])
    return table[tab.HEADER:tab.HEADER + n * tab.N_COLS].reshape(n, tab.N_COLS)


def test_node_reproduces_the_solved_plan(lib):
    """At a node the interpolated plan is the node's solved plan (to the solver's tolerance)."""
    sc = _sc(8.0, 2.0, 2.0)  # a node
    res = plan_onboard(sc, lib)
    assert res.status is OnboardStatus.PLANNED
    plan = plan_of(library.node_scenario(sc, BOX, 8.0, 2.0, 2.0), FRACTION)
    # T: the least time meeting the tracked limits; IPOPT stops within its barrier of them
    assert res.T_s == pytest.approx(plan.T_s, rel=2e-5)
    from sheetsteer.planning.tracking import reference_table

    ours, theirs = _rows(res.table), _rows(reference_table(plan))
    assert ours.shape == theirs.shape
    # the same normalized time on both grids: pose (mm, rad) and steering (rad) agree
    for col in (tab.COL_X, tab.COL_Y, tab.COL_PHI, tab.COL_STEER, tab.COL_STEER + 2):
        np.testing.assert_allclose(ours[:, col], theirs[:, col], atol=2e-6, rtol=0)
    # wheel speeds scale as 1 / T: relative to their peak, within the T tolerance
    for col in (tab.COL_WHEEL, tab.COL_WHEEL + 2):
        np.testing.assert_allclose(ours[:, col], theirs[:, col],
                                   atol=4e-5 * np.abs(theirs[:, col]).max(), rtol=0)


def test_plan_starts_at_the_start_and_ends_on_the_target(lib):
    """Independent facts: the table's first knot is the start pose, the last the target,
    with the wheels and steering at rest at both ends, and one tracked limit active."""
    for x0, y0, phi0 in ((8.0, 2.0, 2.0), (5.3, 3.1, 1.7), (7.9, 2.2, 2.9)):
        res = plan_onboard(_sc(x0, y0, phi0), lib)
        assert res.status is OnboardStatus.PLANNED
        rows = _rows(res.table)
        np.testing.assert_allclose(rows[0, [tab.COL_X, tab.COL_Y, tab.COL_PHI]],
                                   [x0, y0, math.radians(phi0)], atol=1e-12)
        np.testing.assert_allclose(rows[-1, [tab.COL_X, tab.COL_Y]], [0.0, 0.0], atol=1e-6)
        assert abs(rows[-1, tab.COL_PHI]) < 1e-8
        for end in (0, -1):
            np.testing.assert_allclose(rows[end, [tab.COL_WHEEL, tab.COL_WHEEL + 2,
                                                  tab.COL_STEER, tab.COL_STEER + 2]], 0.0,
                                       atol=1e-9)
        # rest to rest T is the least time meeting the tracked (0.85) limits: one is active
        assert res.worst_limit_ratio == pytest.approx(FRACTION, rel=1e-9)


def test_interpolated_plans_are_feasible(lib):
    """Between the nodes: within every actuator limit, and an exact trajectory of the model
    (its inputs integrated by DOP853 reproduce the table's poses)."""
    rng = np.random.default_rng(7)
    for x0, y0, phi0 in rng.uniform((4, 2, 1), (8, 4, 3), (4, 3)):
        res = plan_onboard(_sc(x0, y0, phi0), lib)
        assert res.status is OnboardStatus.PLANNED, (x0, y0, phi0)
        rows = _rows(res.table)
        wheels = rows[:, [tab.COL_WHEEL, tab.COL_WHEEL + 2]]
        accel = rows[:, [tab.COL_WHEEL + 1, tab.COL_WHEEL + 3]]
        steer = rows[:, [tab.COL_STEER, tab.COL_STEER + 2]]
        rate = rows[:, [tab.COL_STEER + 1, tab.COL_STEER + 3]]
        for v, lim in zip((wheels, accel, steer, rate), LIMITS, strict=True):
            assert np.abs(v).max() <= FRACTION * lim * (1 + 1e-9)
        # re-integrate the held inputs (one per interval of 10 knots) with scipy
        dt = res.table[1]
        pose = rows[0, [tab.COL_X, tab.COL_Y, tab.COL_PHI]].copy()
        w = np.zeros(4)  # theta1_dot, theta2_dot, phi1, phi2
        for k in range(0, len(rows) - 1, library.PER_INTERVAL):
            u = np.array([rows[k, tab.COL_WHEEL + 1], rows[k, tab.COL_WHEEL + 3],
                          rows[k, tab.COL_STEER + 1], rows[k, tab.COL_STEER + 3]])

            def f(t, z, u=u):
                ww = z[3:] + 0.0 * t
                return [*gen.sheet_twist(z[0], z[1], z[2], ww[0], ww[1], ww[2], ww[3], 10.0,
                                         50.0), *u]

            sol = solve_ivp(f, (0.0, library.PER_INTERVAL * dt), [*pose, *w], rtol=1e-12,
                            atol=1e-12, method="DOP853")
            pose, w = sol.y[:3, -1], sol.y[3:, -1]
            k1 = k + library.PER_INTERVAL
            np.testing.assert_allclose(pose, rows[k1, [tab.COL_X, tab.COL_Y, tab.COL_PHI]],
                                       atol=1e-9)


def test_outside_the_box_falls_back_to_the_paper_reference(lib):
    res = plan_onboard(_sc(9.0, 3.0, 2.0), lib)  # x0 beyond the box's 8 mm
    assert res.status is OnboardStatus.OUTSIDE_BOX and res.table is None
    assert res.summary()["onboard_fallback"] is True
    assert res.summary()["onboard_status"] == "outside_box"
    sc = _sc(9.0, 3.0, 2.0, reference="onboard")
    pb = Problem.from_scenario(sc, onboard_library=lib)
    assert pb.system.kind == "paper" and pb.onboard.status is OnboardStatus.OUTSIDE_BOX
    inside = Problem.from_scenario(_sc(6.0, 3.0, 2.0, reference="onboard"), onboard_library=lib)
    assert inside.system.kind == "optimal" and inside.onboard.planned


def test_a_node_without_plan_is_a_fallback(lib):
    packed = lib.packed.copy()
    base = onboard_kernel_node(lib, 1, 0, 1)
    packed[base] = 0.0  # that node "has no plan"
    n = library.N_INTERVALS
    out = onboard_plan(packed, 7.5, 2.5, math.radians(2.5), np.zeros(4 * n), np.zeros(9),
                       np.zeros(table_size(n, library.PER_INTERVAL)))
    assert OnboardStatus(int(out[0])) is OnboardStatus.NO_NODE_PLAN


def onboard_kernel_node(lib, i0, i1, i2):
    from sheetsteer.planning.onboard_kernel import node_offset

    return node_offset(lib.packed, i0, i1, i2)


@pytest.mark.parametrize("change", [{"r_mm": 10.5}, {"wheel_accel_limit_rad_s2": 3900.0},
                                    {"plan_limit_fraction": 0.8}, {"y_target_mm": 0.5}])
def test_the_hash_refuses_a_changed_parameter(lib, change):
    sc = _sc(6.0, 3.0, 2.0).with_params(**change)
    key = next(iter(change))
    with pytest.raises(ConfigError, match=key):
        lib.check(sc)
    with pytest.raises(ConfigError, match="was built for"):
        plan_onboard(sc, lib)
    assert library.fingerprint_hash(library.fingerprint(sc, BOX)) != lib.hash


def test_the_hash_ignores_what_the_tables_do_not_depend_on(lib):
    sc = _sc(-3.0, 1.0, 0.5, k_x=30.0, control_rate_hz=2000.0, t_end_s=2.0)
    lib.check(sc)  # start pose, gains, loop rate, t_end_s: not in the tables


def test_the_jitted_kernel_is_the_python_kernel(lib):
    n = library.N_INTERVALS
    size = table_size(n, library.PER_INTERVAL)
    args = (lib.packed, 5.7, 3.3, math.radians(1.4))
    a, b = np.zeros(size), np.zeros(size)
    got_py = onboard_plan(*args, np.zeros(4 * n), np.zeros(9), a)
    from sheetsteer.planning.onboard import kernel

    got_jit = kernel()(*args, np.zeros(4 * n), np.zeros(9), b)
    np.testing.assert_allclose(got_jit, got_py, rtol=1e-12)
    np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12)


def test_build_resumes_after_an_interruption(tmp_path, lib):
    calls = []

    def stop_after_three(msg):
        calls.append(msg)
        if len(calls) == 4:  # the header, then three nodes
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        library.build(_sc(0.0, 0.0, 0.0), BOX, folder=tmp_path, progress=stop_after_three,
                      save_every_s=0.0)
    assert list(tmp_path.glob("*.partial.npz")) and not list(tmp_path.glob("*[0-9a-f].npz"))
    lines = []
    again = library.build(_sc(0.0, 0.0, 0.0), BOX, folder=tmp_path, progress=lines.append)
    assert "(3 resumed)" in lines[0] and len(lines) == 1 + BOX.n_nodes - 3
    np.testing.assert_array_equal(again.packed, lib.packed)
    assert not list(tmp_path.glob("*.partial.npz"))


def test_reference_onboard_is_validated():
    assert _sc(1.0, 1.0, 1.0, reference="onboard").reference.reference == "onboard"
    with pytest.raises(ConfigError, match="'onboard'"):
        _sc(1.0, 1.0, 1.0, reference="onbord")


def test_sampled_loop_on_the_onboard_plan_converges(lib):
    """2 kHz loop with limits: converges, within 1.3x of tracking the Python plan."""
    from sheetsteer.engines import compiled_loop

    got = {}
    for ref in ("optimal", "onboard"):
        sc = _sc(6.5, 2.7, 1.6, reference=ref, control_rate_hz=2000.0)
        pb = Problem.from_scenario(sc, onboard_library=lib if ref == "onboard" else None)
        run = compiled_loop.run(pb, record=False)
        assert run.rows.t_converged > 0.0, ref
        got[ref] = run.rows.t_converged
    assert got["onboard"] <= 1.3 * got["optimal"]


def test_the_kernel_stays_in_the_c_translators_subset():
    from sheetsteer.export import ctranslate as ct
    from sheetsteer.planning import onboard_kernel as k

    tr = ct.Translator()
    f = tr.function(k.onboard_plan, [ct.ARR, ct.D, ct.D, ct.D, ct.ARR, ct.ARR, ct.ARR])
    assert f.ret == ct.vec(4) and "ss_gen_sheet_twist" in "".join(
        line for g in tr.functions for line in g.lines)


def test_on_the_fly_plan_ends_on_the_schedule(tmp_path):
    """On the fly (sheared box): the plan starts at the start, ends on x_T + v T with the
    lateral and skew errors removed and both wheels back at v / r, steering at zero."""
    from sheetsteer import on_the_fly_scenario

    sc = on_the_fly_scenario(500.0)
    box = library.Box((-0.5, 0.5), (0.0, 2.4), (0.5, 1.0), (2, 2, 2),
                      shear_mm_per_rad=-sc.x_target_mm)
    lib = library.build(sc, box, folder=tmp_path, progress=None)
    y0 = 1.0 - 130.0 * math.radians(0.7)  # sheared offset 1.0 mm at 0.7 deg
    sc = on_the_fly_scenario(500.0, timing_error_mm=0.2, y0_mm=y0, phi0_deg=0.7)
    res = plan_onboard(sc, lib)
    assert res.status is OnboardStatus.PLANNED
    rows = _rows(res.table)
    np.testing.assert_allclose(rows[0, [tab.COL_X, tab.COL_Y]], [sc.x0_mm, y0], atol=1e-12)
    np.testing.assert_allclose(rows[-1, [tab.COL_X, tab.COL_Y]],
                               [sc.x_target_mm + 500.0 * res.T_s, 0.0], atol=1e-6)
    assert abs(rows[-1, tab.COL_PHI]) < 1e-8
    np.testing.assert_allclose(rows[-1, [tab.COL_WHEEL, tab.COL_WHEEL + 2]], 50.0, atol=1e-9)
    np.testing.assert_allclose(rows[-1, [tab.COL_STEER, tab.COL_STEER + 2]], 0.0, atol=1e-9)
    assert res.travel_mm == pytest.approx(500.0 * res.T_s)
    assert not box.contains(0.2, 5.0, 0.7) and box.contains(0.2, y0, 0.7)


def _boundaries(U):
    """(W1, W2, S1, S2) at the N interval boundaries after the start, by numpy's cumsum."""
    n = U.size // 4
    u = U.reshape(n, 4)
    return np.cumsum(u, axis=0).T / n


def _blend_at(lib, q):
    from sheetsteer.planning.onboard_kernel import blend

    U = np.zeros(4 * library.N_INTERVALS)
    T, _, ok = blend(lib.packed, *q, U)
    assert ok == 1.0
    return U, T


def test_make_compatible_meets_the_nips_compatibility(lib, monkeypatch):
    """Between nodes the blend breaks delta = r (theta1' sin phi1 - theta2' sin phi2) = 0;
    the moved blend meets it to the band at every boundary (checked with numpy's sums,
    in mm/s at the blend's T), and ends at rest with the steering straight.
    The small library's nodes lie close, so its blends miss by under 1 mm/s: the band is
    0.1 mm/s here (the Python kernel reads the module's constant)."""
    from sheetsteer.planning import onboard_kernel as ok

    band = 0.1
    monkeypatch.setattr(ok, "COMPATIBLE_BAND_MM_S", band)
    q = (6.0, 3.0, math.radians(2.0))  # the cell's centre (offsets from the target)
    U, T = _blend_at(lib, q)
    W1, W2, S1, S2 = _boundaries(U)
    r = 10.0
    delta = r * (W1 * np.sin(S1) - W2 * np.sin(S2)) / T  # [mm/s] at duration T
    assert np.abs(delta).max() > 2.0 * band  # the blend is incompatible
    assert ok.compat_excess(lib.packed, U, T) == pytest.approx(
        (np.abs(delta).max() - band) * T / r, rel=1e-9)
    V = U.copy()
    ok.make_compatible(lib.packed, V, T)
    W1c, W2c, S1c, S2c = _boundaries(V)
    moved = r * (W1c * np.sin(S1c) - W2c * np.sin(S2c)) / T
    assert np.abs(moved[:-1]).max() <= band * (1.0 + 1e-6)
    assert abs(S1c[-1]) < 1e-12 and abs(S2c[-1]) < 1e-12  # back at zero at the end
    scale = np.abs(W1).max()
    assert abs(W1c[-1]) < 1e-12 * scale and abs(W2c[-1]) < 1e-12 * scale  # and at rest
    assert ok.compat_excess(lib.packed, V, T) <= 1e-6 * band * T / r


def _synthetic_lib(n, accel, rate, r=10.0):
    """A library header with what make_compatible reads (rest to rest, N intervals)."""
    from sheetsteer.planning import onboard_kernel as ok

    lib = np.zeros(ok.LIB_HEADER)
    lib[ok.LibField.N], lib[ok.LibField.R] = n, r
    lib[ok.LibField.WHEEL_ACCEL], lib[ok.LibField.STEER_RATE] = accel, rate
    return lib


def test_make_compatible_aligns_wheel_reversals():
    """A hand-made incompatible profile: both nips steered alike (S1 = S2 = S, a ramp to
    6 deg and back), the wheels equal but wheel 2 two intervals ahead, so that at each wheel's
    reversal the other wheel still turns while sin S is far from 0.  Compatibility then
    asks (delta = r (W1 sin S1 - W2 sin S2) = 0 with S1 = S2 != 0) for W1 = W2 there: the
    two reversals at the same instant.  The moved profile meets the band at every boundary
    and reverses both wheels within a quarter interval of each other, and its steering
    rates stay within twice the profile's: moving the steering alone would have had to put
    the other nip's steering through zero at the reversal, a rate of about S N (here over
    10 times the profile's)."""
    from sheetsteer.planning import onboard_kernel as ok

    n, T, r = 40, 0.1, 10.0
    s = (np.arange(n) + 1.0) / n  # the boundaries in normalized time
    S = np.radians(6.0) * np.sin(np.pi * s)  # 0 at the end
    W = 6.0 * np.sin(2.0 * np.pi * s)  # one reversal mid-plan, at rest at the end
    W2 = np.concatenate([W[2:], [0.0, 0.0]])  # two intervals ahead
    U = np.zeros(4 * n)
    for c, prof in enumerate((W, W2, S, S)):
        U[c::4] = np.diff(np.concatenate([[0.0], prof])) * n
    lib = _synthetic_lib(n, accel=4000.0, rate=math.radians(600.0), r=r)
    delta = r * (W * np.sin(S) - W2 * np.sin(S)) / T
    assert np.abs(delta).max() > 10.0 * ok.COMPATIBLE_BAND_MM_S
    V = U.copy()
    ok.make_compatible(lib, V, T)
    W1c, W2c, S1c, S2c = _boundaries(V)
    moved = r * (W1c * np.sin(S1c) - W2c * np.sin(S2c)) / T
    assert np.abs(moved[:-1]).max() <= ok.COMPATIBLE_BAND_MM_S * (1.0 + 1e-6)
    def reversal(w):  # the mid-plan zero crossing, linearly interpolated [intervals]
        k = n // 4 + np.flatnonzero(np.diff(np.sign(w[n // 4:3 * n // 4])) != 0)
        assert len(k) == 1
        return k[0] + w[k[0]] / (w[k[0]] - w[k[0] + 1])

    assert reversal(W) - reversal(W2) == pytest.approx(2.0, abs=1e-9)
    assert abs(reversal(W1c) - reversal(W2c)) < 0.25
    rate = np.abs(U.reshape(n, 4)[:, 2:]).max()
    assert np.abs(V.reshape(n, 4)[:, 2:]).max() <= 2.0 * rate
    assert np.radians(6.0) * n > 10.0 * rate


def _shoot_lib(n, m, r, b):
    """A library header with what shoot reads (rest to rest, N intervals of M steps)."""
    from sheetsteer.planning import onboard_kernel as ok

    lib = np.zeros(ok.LIB_HEADER)
    lib[ok.LibField.N], lib[ok.LibField.M] = n, m
    lib[ok.LibField.R], lib[ok.LibField.B] = r, b
    return lib


def test_shoot_follows_the_analytic_arc():
    """Both nips alike (equal wheel accelerations a, equal steering rates rho, from rest and
    straight): the sheet translates along x' = r a t cos(rho t), y' = r a t sin(rho t), phi
    constant, so x(T) = r a (cos(rho T) - 1 + rho T sin(rho T)) / rho^2 and y(T) = r a
    (sin(rho T) - rho T cos(rho T)) / rho^2.  The steering turns 6 rad (60 intervals of 20
    half steps, each angle's cosine and sine carried by rotation from the interval's
    start).  The integrand depends on t alone, so RK4 is Simpson's rule per step: its error
    is at most T dt^4 max|f| / 2880 = 5.8e-10 mm here (f <= r a (rho^4 T + 4
    rho^3)); the tolerance is that bound (the gap measured: 5e-11 mm)."""
    from sheetsteer.planning import onboard_kernel as ok

    n, m, r, b, T = 60, 10, 10.0, 50.0, 0.1
    a, rho = 1000.0, 60.0
    U = np.zeros(4 * n)
    U[0::4], U[1::4] = a * T * T, a * T * T  # normalized: a T^2, rho T
    U[2::4], U[3::4] = rho * T, rho * T
    x, y, f = ok.shoot(_shoot_lib(n, m, r, b), U, T, 1.0, -2.0, 0.03, np.zeros(1), False)
    c, s = math.cos(rho * T), math.sin(rho * T)
    dt = T / (n * m)
    bound = T * dt ** 4 * r * a * (rho ** 4 * T + 4.0 * rho ** 3) / 2880.0
    assert bound < 1e-9
    assert x - 1.0 == pytest.approx(r * a * (c - 1.0 + rho * T * s) / rho ** 2, abs=bound)
    assert y + 2.0 == pytest.approx(r * a * (s - rho * T * c) / rho ** 2, abs=bound)
    assert f == pytest.approx(0.03, abs=1e-15)


def test_shoot_matches_a_tight_integration_of_the_model():
    """Two nips apart (the wheels' accelerations and the steering rates differ and change
    sign between intervals, so x, y and phi couple): the end pose of shoot's RK4 against
    scipy's DOP853 (rtol 1e-12) on the model's own twist with math.cos and math.sin at the
    exact angles.  RK4's global error at this step (dt = 0.17 ms) is the gap: 1.9e-12 mm
    measured, and 3.0e-11 mm (16 times, fourth order) with M halved; the tolerance, 1e-10
    mm, is far below the shooting's own 1e-7 mm and would catch a rotation that drifts."""
    from sheetsteer.planning import onboard_kernel as ok

    n, m, r, b, T = 60, 10, 10.0, 50.0, 0.1
    rng = np.random.default_rng(7)
    U = np.zeros(4 * n)
    U[0::4], U[1::4] = rng.uniform(-1.0, 1.0, (2, n)) * 4000.0 * T * T
    U[2::4], U[3::4] = rng.uniform(-1.0, 1.0, (2, n)) * 10.0 * T
    start = (3.0, -1.5, 0.02)

    # the wheel speeds and steering angles at the intervals' starts (exact sums of the held
    # inputs); within interval k they grow linearly from there
    h = T / n
    acc = np.column_stack([U[0::4], U[1::4]]) / (T * T)
    rate = np.column_stack([U[2::4], U[3::4]]) / T
    w0 = np.vstack([[0.0, 0.0], np.cumsum(acc * h, axis=0)])
    s0 = np.vstack([[0.0, 0.0], np.cumsum(rate * h, axis=0)])

    def rhs(t, q, k):
        w = w0[k] + acc[k] * (t - k * h)
        s = s0[k] + rate[k] * (t - k * h)
        return gen.sheet_twist(q[0], q[1], q[2], w[0], w[1], s[0], s[1], r, b)

    ref = np.array(start)
    for k in range(n):  # interval by interval: the inputs jump at the boundaries
        sol = solve_ivp(rhs, (k * h, (k + 1) * h), ref, method="DOP853", args=(k,),
                        rtol=1e-12, atol=1e-12)
        ref = sol.y[:, -1]
    got = ok.shoot(_shoot_lib(n, m, r, b), U, T, *start, np.zeros(1), False)
    assert abs(got[0] - ref[0]) < 1e-10 and abs(got[1] - ref[1]) < 1e-10
    assert abs(got[2] - ref[2]) * b < 1e-10


def test_make_compatible_leaves_a_node_plan_alone(lib):
    """A node's plan is IPOPT's, compatible to its tolerance: nothing to move (within the
    band the projection takes no step; the rates come back to rounding)."""
    from sheetsteer.planning.onboard_kernel import compat_excess, make_compatible

    U, T = _blend_at(lib, (8.0, 2.0, math.radians(2.0)))  # a node
    assert compat_excess(lib.packed, U, T) < 0.0
    V = U.copy()
    make_compatible(lib.packed, V, T)
    np.testing.assert_allclose(V, U, rtol=0, atol=1e-12 * np.abs(U).max())


def test_planned_tables_are_compatible_or_the_blend_itself(lib, monkeypatch):
    """What the planner returns rest to rest (the Python kernel, band 0.1 mm/s as above):
    each table keeps |delta| within the band at the interval boundaries, or is exactly the
    table of the blend as it was (COMPATIBLE_T_RATIO = 0: never the compatible one), where
    the compatible plan would cost more than COMPATIBLE_T_RATIO in T; both kinds occur."""
    from sheetsteer.planning import onboard_kernel as ok

    band = 0.1
    monkeypatch.setattr(ok, "COMPATIBLE_BAND_MM_S", band)
    n = library.N_INTERVALS
    size = table_size(n, library.PER_INTERVAL)

    def plan(x0, y0, phi0):
        table = np.zeros(size)
        out = ok.onboard_plan(lib.packed, x0, y0, math.radians(phi0), np.zeros(4 * n),
                              np.zeros(9), table)
        assert out[0] == float(OnboardStatus.PLANNED)
        return out[1], table

    rng = np.random.default_rng(11)
    kinds = []
    for x0, y0, phi0 in rng.uniform((4, 2, 1), (8, 4, 3), (6, 3)):
        T, table = plan(x0, y0, phi0)
        b = _rows(table)[::library.PER_INTERVAL]  # the boundaries: every PER_INTERVAL-th knot
        d = np.abs(10.0 * (b[:, tab.COL_WHEEL] * np.sin(b[:, tab.COL_STEER])
                           - b[:, tab.COL_WHEEL + 2] * np.sin(b[:, tab.COL_STEER + 2])))
        with monkeypatch.context() as m:
            m.setattr(ok, "COMPATIBLE_T_RATIO", 0.0)
            T0, table0 = plan(x0, y0, phi0)
        if d.max() <= band * (1.0 + 1e-6):
            kinds.append("compatible")
            assert T <= ok.COMPATIBLE_T_RATIO * T0 * (1.0 + 1e-12)
        else:
            kinds.append("blend")
            np.testing.assert_array_equal(table, table0)
    assert "compatible" in kinds


def test_the_fly_box_holds_the_issue_box_with_its_fold_on_a_node_plane():
    """The on-the-fly library (FLY_BOX, sheared about the nips' line): every start of the
    issue's fly box (timing +-0.5 mm, |y0| <= 5 mm, |phi0| <= 2 deg) lies inside it, by the
    hand bound |y0 - x_target phi0| <= 5 mm + 130 mm x 0.0349 rad = 9.54 mm < 9.6 mm, and
    the fold (a start aligned at the nips: sheared offset 0, where the plans' T has its
    square-root kink) lies on a plane of nodes, with nodes 1.2 mm apart across it."""
    from sheetsteer import on_the_fly_scenario

    sc = on_the_fly_scenario(500.0)
    box = library.box_for(sc)
    assert box.shear_mm_per_rad == pytest.approx(-sc.x_target_mm)
    reach = 5.0 + abs(sc.x_target_mm) * math.radians(2.0)
    assert reach < box.dy_mm[1] and -reach > box.dy_mm[0]
    for dx, y0, phi0 in ((0.5, 5.0, -2.0), (-0.5, -5.0, 2.0), (0.5, -5.0, -2.0)):
        assert box.contains(dx, y0, phi0)
    lateral = box.axes()[1]
    assert np.min(np.abs(lateral)) == 0.0
    assert np.diff(lateral) == pytest.approx(np.full(lateral.size - 1, 1.2))
