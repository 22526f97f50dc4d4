"""Tests written against the survivors of the engines package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: RK4 on a quadrature
it integrates exactly, slip errors by hand, a sheet that never begins staying put, a
non-finite state ending a run, an observer's records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.engines import python_loop
from sheetsteer.engines.sensing import slip_summary
from sheetsteer.hybrid import TerminationCause
from sheetsteer.model.state import S
from sheetsteer.problem import Problem
from sheetsteer.scenario import paper_scenario

RATE = 2000.0


class _Quadrature:
    """An 'actuator' whose flow is z' = (t^2, t^3): RK4 is Simpson's rule on it, exact."""

    contact = None

    def flow(self, t, z, u):
        return np.array([t * t, t ** 3])

    def stops(self, z):
        pass


def test_rk4_integrates_a_cubic_in_time_exactly():
    # by hand: from t = 0.3 over 4 steps of h = 0.05, int t^2 = (0.5^3 - 0.3^3) / 3 and
    # int t^3 = (0.5^4 - 0.3^4) / 4; Simpson's rule (RK4 on z' = f(t)) is exact on cubics
    z, slip = python_loop._rk4(_Quadrature(), 0.3, np.zeros(2), np.zeros(4), 0.05, 4)
    assert slip is None
    assert z[0] == pytest.approx((0.5 ** 3 - 0.3 ** 3) / 3, rel=1e-13)
    assert z[1] == pytest.approx((0.5 ** 4 - 0.3 ** 4) / 4, rel=1e-13)


def test_slip_summary_by_hand():
    # nip 1's slip is (s0, s1), nip 2's (s2, s3): errors of 5 and 10 mm/s, once each
    est = np.array([[3.0, 4.0, 0.0, 0.0], [0.0, 0.0, 6.0, 8.0]])
    out = slip_summary({"slip_truth": np.zeros((2, 4)), "slip_estimate": est})
    assert out["max_slip_estimate_error_mm_s"] == pytest.approx(10.0, rel=1e-15)
    assert out["rms_slip_estimate_error_mm_s"] == pytest.approx(math.sqrt(125.0 / 4),
                                                                rel=1e-15)
    assert out["max_slip_speed_estimate_mm_s"] == pytest.approx(10.0, rel=1e-15)
    assert slip_summary({"slip_estimate": est}) == {}  # rigid plant: no truth, no summary


def test_a_sheet_that_never_shows_a_plausible_pose_is_waited_for_at_rest(monkeypatch):
    # the loop's plausibility test made to fail at every sample: the sheet never begins,
    # and at rest the wait's safe command servos the wheels and the steering to zero,
    # where the paper scenario's sheet starts: it stays at its start, and nothing jumps
    monkeypatch.setattr(python_loop, "pose_plausible", lambda *a: 0.0)
    sc = paper_scenario(control_rate_hz=RATE, t_end_s=0.01)
    run = python_loop.run(Problem.from_scenario(sc))
    sol = run.solution
    assert sol.termination is TerminationCause.END_OF_TIME, sol.message
    assert len(sol.jumps) == 0 and sol.t[-1] == pytest.approx(0.01)
    np.testing.assert_allclose(sol.x[-1], sol.x[0], atol=1e-12)
    assert (sol.x[0][[S.X, S.Y]] == [sc.x0_mm, sc.y0_mm]).all()


def test_a_non_finite_state_ends_the_run_naming_its_time(monkeypatch):
    real = python_loop._rk4

    def poisoned(act, t, z, u, h, n):  # the plant's state turns NaN in the third period
        z, slip = real(act, t, z, u, h, n)
        return (z * np.nan if t >= 2.0 / RATE - 1e-12 else z), slip

    monkeypatch.setattr(python_loop, "_rk4", poisoned)
    run = python_loop.run(Problem.from_scenario(paper_scenario(control_rate_hz=RATE,
                                                               t_end_s=0.01)))
    sol = run.solution
    assert sol.termination is TerminationCause.NAN_STATE
    assert sol.message == f"non-finite state at t = {3.0 / RATE:.6g} s"  # the end of period 3


def test_the_loops_slip_figures_by_hand_on_the_compliant_plant():
    sc = paper_scenario(control_rate_hz=RATE, plant="compliant", t_end_s=0.1)
    extras = python_loop.loop_extras(Problem.from_scenario(sc), np.zeros(4), 0,
                                     np.array([2.0, 3.5]), 7.0)
    assert extras["max_slip_mm"] == 3.5  # the worse nip
    assert extras["slip_mm"] == {"nip1": 2.0, "nip2": 3.5}
    assert extras["max_slip_speed_mm_s"] == 7.0
    rigid = python_loop.loop_extras(Problem.from_scenario(paper_scenario(control_rate_hz=RATE)),
                                    np.zeros(4), 0, np.zeros(2), 0.0)
    assert "max_slip_mm" not in rigid and rigid["plant"] == "rigid"


def test_the_exact_tails_growth_of_a_contraction_is_one(monkeypatch):
    from scipy.linalg import expm

    from sheetsteer.engines import _fast_tail

    # a linear flow x' = A x in place of the plant's (the Python function, whose globals
    # the patch reaches; under NUMBA_DISABLE_JIT it is the function itself)
    A = np.array([[-1.0, 0.0], [0.0, -2.0]])

    def linear(mode, t, x, p, out):
        out[:] = A @ x

    monkeypatch.setattr(_fast_tail, "rhs_into", linear)
    fn = getattr(_fast_tail.tail_is_linear, "py_func", _fast_tail.tail_is_linear)
    x = np.array([1.0, 1.0])
    M = np.zeros((3, 3))
    test = fn(0, 0.0, x, A @ x, 1.0, np.zeros(1), 1e-6, 1e-9, M)
    # the affine model of a linear flow is the flow: accepted, to the end (T = 1)
    assert test.ok
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = A, A @ x
    # J by central differences of step 1e-6: rounding of ~1e-16 / 1e-6 = 1e-10
    np.testing.assert_allclose(test.E, expm(aug), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x + test.E[:2, 2], np.exp([-1.0, -2.0]), rtol=1e-9)
    # G = max over tau of |exp(A tau)|_inf: a contraction's is 1 (e^-tau <= 1)
    assert test.growth == 1.0


def test_the_observers_records_hold_its_sigmas_and_a_finite_track_at_rest():
    from sheetsteer.engines.sensing import EdgeObserver
    from sheetsteer.sensing.measurement import noise_draws

    sc = paper_scenario(control_rate_hz=RATE, sensing="edges", t_end_s=0.1)
    pb = Problem.from_scenario(sc)
    n = 6
    ob = EdgeObserver(pb, 1.0 / RATE, n, noise_draws(sc.sensors, n), compiled=False)
    for k in range(n - 1):  # the sheet held at its start, the last command zero
        y = ob.step(k / RATE, pb.x0, np.zeros(4))
        assert np.all(np.isfinite(y))
    assert abs(y[S.X] - sc.x0_mm) < 0.1 and abs(y[S.Y] - sc.y0_mm) < 0.1
    rec = ob.records()
    assert len(rec["t"]) == n - 1
    # sigma is the square root of the covariance's diagonal, sample by sample
    for k in range(n - 1):
        np.testing.assert_allclose(rec["sigma"][k] ** 2, np.diag(rec["cov"][k]),
                                   rtol=1e-12, atol=1e-300)



def test_the_dense_box_is_the_hand_bounds_of_the_dense_output_widened_by_1e_12():
    """y(theta) = y_old + h sum_k Q_k theta^k (k = 1..4, theta in [0, 1]): each term lies
    between 0 and h Q_k, so the box is y_old + [sum of the negative h Q_k, sum of the
    positive], widened by 1e-12 of (|y_old| + its width) for rounding (its docstring).
    By hand, h = 0.5: row (1, -2, 3, -4) from 1 gives terms (0.5, -1, 1.5, -2): [-2, 3];
    a zero row from -2 gives [-2, -2]; (-1, -1, -1, -1) from 0 gives [-2, 0].  A looser box
    holds the outputs too, but sends the engine's rows to one-by-one evaluation
    (``_fast_rows.record_box_rows``) when it could decide them at once."""
    from sheetsteer.engines._fast_flow import dense_box

    y_old = np.array([1.0, -2.0, 0.0])
    q = np.array([[1.0, -2.0, 3.0, -4.0], [0.0, 0.0, 0.0, 0.0], [-1.0, -1.0, -1.0, -1.0]])
    h = 0.5
    lo, hi = np.empty(3), np.empty(3)
    dense_box(lo, hi, y_old, q, h)
    for i, (a, b) in enumerate([(-2.0, 3.0), (-2.0, -2.0), (-2.0, 0.0)]):
        pad = 1e-12 * (abs(y_old[i]) + b - a) + 1e-300
        assert lo[i] == pytest.approx(a - pad, abs=1e-15), i
        assert hi[i] == pytest.approx(b + pad, abs=1e-15), i
        assert 0.0 < hi[i] - lo[i] - (b - a) <= 2e-11
    # every dense output lies in it
    for theta in np.linspace(0.0, 1.0, 101):
        y = y_old + h * q @ np.array([theta, theta ** 2, theta ** 3, theta ** 4])
        assert np.all(lo <= y) and np.all(y <= hi), theta


class _Dispatcher:
    """The fast engine's kernel with the ``signatures`` a numba dispatcher reports: empty
    until its first call has compiled it (or loaded it from numba's cache)."""

    def __init__(self, kern, signatures):
        self.kern, self.signatures = kern, signatures

    def __call__(self, *args):
        return self.kern(*args)


@pytest.mark.parametrize("signatures, first", [([], True), (["(spec, edges, ...)"], False)])
def test_a_fast_run_includes_compilation_only_when_its_kernel_had_no_signature(
        monkeypatch, signatures, first):
    from sheetsteer.engines import fast

    kern = fast.kernel()
    monkeypatch.setattr(fast, "_KERNEL", _Dispatcher(kern, signatures))
    res = fast.run(Problem.from_scenario(paper_scenario(t_end_s=0.02)))
    assert res.includes_compile is first
    assert res.t_end == pytest.approx(0.02)


def test_an_on_the_fly_run_that_never_registers_has_no_correction_distance():
    """On the fly the correction distance is the process speed times the time the sheet
    came within spec in y and phi (-1 in the kernel's figures: never); 10 ms from the
    box-free start (2 mm, 1 deg off) at 500 mm/s never registers: no distance, not
    -500 x 1 = -500 mm."""
    from sheetsteer.engines import compiled_loop
    from sheetsteer.scenario import on_the_fly_scenario

    sc = on_the_fly_scenario(500.0, control_rate_hz=RATE, t_end_s=0.01, y0_mm=2.0,
                             phi0_deg=1.0)
    res = compiled_loop.run(Problem.from_scenario(sc), record=False)
    assert res.figures["t_registered"] < 0.0
    assert res.figures["correction_distance_mm"] is None


def test_the_onboard_summary_of_a_loop_plan_leaves_its_compute_time_to_the_benchmark():
    """kernel_io.plan_summary: the plan was made inside the loop and not timed, so
    ``onboard_compute_s`` is None (benchmarks/bench_onboard.py times the planner); a plan
    made from the first sample (begin 0) names that view; the planner's figures as given
    (a stand-in plan: status PLANNED, T = 0.5 s, worst ratio 0.8, 3 shots)."""
    from types import SimpleNamespace

    from sheetsteer.engines.kernel_io import plan_summary
    from sheetsteer.nips.begin import PLAN_BEGIN, PLAN_SHOTS, PLAN_STATUS, PLAN_T, PLAN_WORST

    out = np.zeros(5)
    out[PLAN_STATUS], out[PLAN_T], out[PLAN_WORST], out[PLAN_SHOTS] = 0.0, 0.5, 0.8, 3.0
    out[PLAN_BEGIN] = 0.0
    pb = SimpleNamespace(onboard=SimpleNamespace(library_hash="53113ebb40871f67"))
    s = plan_summary(pb, SimpleNamespace(out=out), edge_sensing=False)
    assert s == {"onboard_status": "planned", "onboard_fallback": False, "onboard_T_s": 0.5,
                 "onboard_worst_limit_ratio": 0.8, "onboard_shots": 3,
                 "onboard_compute_s": None, "onboard_library": "53113ebb40871f67",
                 "onboard_view": "first sample", "onboard_t_begin_s": 0.0}


def test_the_python_loops_rows_count_the_jumps_and_its_slip_is_at_most_its_speed_by_time():
    """The Python sampled loop on the compliant plant over 0.5 s of the paper scenario: the
    rows' jump counter j starts at 0 and steps by one exactly where the mode changes (a
    hybrid time domain), its last value the number of jumps; the slip distance of each nip
    is at most the largest slip speed times the time (it is the speed's integral)."""
    sc = paper_scenario(control_rate_hz=RATE, plant="compliant", t_end_s=0.5)
    res = python_loop.run(Problem.from_scenario(sc))
    sol = res.solution
    j = np.asarray(sol.j)
    assert j.dtype.kind == "i" and j[0] == 0
    steps = np.diff(j)
    assert set(steps.tolist()) <= {0, 1}
    changed = np.array([a != b for a, b in zip(sol.mode[:-1], sol.mode[1:], strict=True)])
    assert np.all((steps == 1) <= changed)  # a jump only where the mode changes
    assert j[-1] == len(res.jumps) >= 1
    ex = res.extras
    assert 0.0 <= ex["max_slip_mm"] <= ex["max_slip_speed_mm_s"] * sc.t_end_s
    assert ex["max_slip_mm"] == max(ex["slip_mm"].values()) > 0.0


def test_the_observers_records_hold_its_estimate_of_a_sheet_at_rest():
    from sheetsteer.engines.sensing import EdgeObserver
    from sheetsteer.sensing.measurement import noise_draws

    sc = paper_scenario(control_rate_hz=RATE, sensing="edges", t_end_s=0.1)
    pb = Problem.from_scenario(sc)
    n = 6
    ob = EdgeObserver(pb, 1.0 / RATE, n, noise_draws(sc.sensors, n), compiled=False)
    for k in range(n - 1):  # the sheet held at its start
        ob.step(k / RATE, pb.x0, np.zeros(4))
    est = ob.records()["estimate"]
    assert est.shape == (n - 1, 9)
    assert np.all(np.abs(est[:, S.X] - sc.x0_mm) < 0.1)
    assert np.all(np.abs(est[:, S.Y] - sc.y0_mm) < 0.1)
