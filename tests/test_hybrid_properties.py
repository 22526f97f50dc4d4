"""Property-based tests of the generic simulator against hybrid systems with known solutions.

Every example is drawn by Hypothesis, and the simulator's answer is compared
with a closed form:

* a bouncing ball (height h0, gravity g, restitution e): impact times
  t_1 = sqrt(2 h0 / g), t_{k+1} = t_k + 2 v_1 e^k / g with v_1 = g t_1, and
  the Zeno time t_inf = t_1 + 2 v_1 e / (g (1 - e)), where the run must stop
  with ZENO;
* a guard crossed and crossed back inside one integrator step,
  g = a - (x - c)^2 with x = t: the edge fires at c - sqrt(a);
* several guards with the same crossing time: the lowest priority number
  wins, ties go to the first edge in declaration order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sheetsteer.hybrid import (
    Edge,
    EventOptions,
    HybridAutomaton,
    Mode,
    TerminationCause,
    simulate_hybrid,
    verify_hybrid_domain,
)

# a few seconds per test in the fast suite; the slow variant draws many more balls
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------- bouncing ball
def ball() -> HybridAutomaton:
    def fall(t, x, p):
        return np.array([x[1], -p["g"]])

    def impact(t, x, p):
        """h <= 0 and moving down."""
        return min(-x[0], -x[1])

    def bounce(t, x, p):
        return np.array([x[0], -p["e"] * x[1]])

    return HybridAutomaton(modes=(Mode("flight", fall),),
                           edges=(Edge("flight", "flight", impact, bounce),),
                           state_labels=("h", "v"), name="bouncing ball")


def impact_times(h0: float, g: float, e: float, n: int) -> np.ndarray:
    t1 = math.sqrt(2.0 * h0 / g)
    v1 = g * t1
    return t1 + np.concatenate([[0.0], np.cumsum([2.0 * v1 * e**k / g for k in range(1, n)])])


def zeno_time(h0: float, g: float, e: float) -> float:
    t1 = math.sqrt(2.0 * h0 / g)
    v1 = g * t1
    return t1 + 2.0 * v1 * e / (g * (1.0 - e))


balls = dict(h0=st.floats(0.05, 10.0), g=st.floats(1.0, 25.0), e=st.floats(0.2, 0.85))


def check_ball(h0: float, g: float, e: float) -> None:
    t_inf = zeno_time(h0, g, e)
    sol = simulate_hybrid(ball(), [h0, 0.0], "flight", (0.0, 2.0 * t_inf), {"g": g, "e": e})
    verify_hybrid_domain(sol)
    # the run stops with ZENO at the accumulation point of the impacts: the remaining
    # flights after 21 impacts within zeno_window_s = 1e-6 s sum to less than that
    assert sol.termination is TerminationCause.ZENO, sol.message
    assert sol.t[-1] == pytest.approx(t_inf, abs=2e-6 + 1e-9 * t_inf)
    assert sol.t[-1] <= t_inf + 1e-9 * t_inf
    t = np.array([jp.t for jp in sol.jumps])
    n = min(len(t), 12)
    # impact times: integration (rtol 1e-9) and location (1e-13) errors, both tiny
    np.testing.assert_allclose(t[:n], impact_times(h0, g, e, n), rtol=0,
                               atol=1e-9 * (1.0 + t_inf))
    # every impact is at the floor, moving down, and the reset keeps a fraction e of v
    v1 = math.sqrt(2.0 * g * h0)
    for k, jp in enumerate(sol.jumps[:n]):
        assert abs(jp.x_minus[0]) <= 1e-9 * max(1.0, h0)
        assert jp.x_minus[1] == pytest.approx(-v1 * e**k, abs=1e-9 * v1)
        assert jp.x_plus[1] == pytest.approx(-e * jp.x_minus[1], rel=1e-12)
    assert sol.state("h").min() >= -1e-9 * max(1.0, h0)


@FAST
@given(**balls)
def test_bouncing_ball_impacts_and_zeno_time(h0, g, e):
    check_ball(h0, g, e)


@pytest.mark.slow
@SLOW
@given(**balls)
def test_bouncing_ball_impacts_and_zeno_time_many(h0, g, e):
    check_ball(h0, g, e)


def test_ball_closed_form_by_hand():
    """The closed forms the properties use, on h0 = 4.905 m, g = 9.81: t_1 = 1 s, v_1 = 9.81."""
    np.testing.assert_allclose(impact_times(4.905, 9.81, 0.5, 3), [1.0, 2.0, 2.5], rtol=1e-12)
    assert zeno_time(4.905, 9.81, 0.5) == pytest.approx(3.0, rel=1e-12)


# ----------------------------------------------------------------------------- double crossing
def window(a: float, c: float) -> HybridAutomaton:
    def clock(t, x, p):
        return np.array([1.0])  # x = t exactly (the dense output is exact for it)

    def near_c(t, x, p):
        """Enabled for x in [c - sqrt(a), c + sqrt(a)] only."""
        return a - (x[0] - c) ** 2

    def stop(t, x, p):
        return np.array([0.0])

    return HybridAutomaton(modes=(Mode("run", clock), Mode("caught", stop)),
                           edges=(Edge("run", "caught", near_c),), state_labels=("x",))


@FAST
@given(c=st.floats(0.2, 0.8), frac=st.floats(0.0, 1.0), n_sub=st.integers(1, 16))
def test_guard_crossed_twice_inside_one_step_is_located(c, frac, n_sub):
    T = 1.0
    # the enabled window 2 sqrt(a) is longer than the spacing T/(n_sub + 1) of the scan
    # points (so one of them lies inside it) and ends inside the step (g < 0 at both ends)
    lo, hi = T / (2.0 * (n_sub + 1)) * 1.001, 0.95 * min(c, T - c)
    assume(lo < hi)
    r = lo + frac * (hi - lo)
    a = r * r
    assert a - c**2 < 0 and a - (T - c) ** 2 < 0
    sol = simulate_hybrid(window(a, c), [0.0], "run", (0.0, T),
                          events=EventOptions(guard_subsamples=n_sub),
                          first_step=T, max_step=T, rtol=1e-3, atol=1e-6)
    assert sol.success, sol.message
    assert len(sol.jumps) == 1
    # one integrator step: the rows before the jump are x0 and the event
    assert np.count_nonzero(sol.j == 0) == 2
    jp = sol.jumps[0]
    assert jp.t == pytest.approx(c - math.sqrt(a), abs=1e-12)
    assert a - (jp.x_minus[0] - c) ** 2 >= -1e-12  # the guard holds at the event state


# ----------------------------------------------------------------------------- simultaneous
def simultaneous(t_star: float, scales, cubes, priorities) -> HybridAutomaton:
    def clock(t, x, p):
        return np.array([1.0])

    def rest(t, x, p):
        return np.array([0.0])

    def guard(s, q):
        def g(t, x, p):
            """Increasing in x; zero exactly at x = t_star."""
            d = x[0] - t_star
            return s * d + q * d**3

        return g

    targets = [f"T{k}" for k in range(len(scales))]
    edges = tuple(Edge("A", tk, guard(s, q), priority=pr)
                  for tk, s, q, pr in zip(targets, scales, cubes, priorities, strict=True))
    modes = (Mode("A", clock),) + tuple(Mode(tk, rest) for tk in targets)
    return HybridAutomaton(modes=modes, edges=edges, state_labels=("x",))


@st.composite
def edge_sets(draw):
    n = draw(st.integers(2, 5))
    scales = draw(st.lists(st.floats(0.05, 20.0), min_size=n, max_size=n))
    cubes = draw(st.lists(st.floats(0.0, 5.0), min_size=n, max_size=n))
    priorities = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    return scales, cubes, priorities


def expected_winner(priorities) -> str:
    k = min(range(len(priorities)), key=lambda i: (priorities[i], i))
    return f"T{k}"


@FAST
@given(edges=edge_sets(), t_star=st.floats(0.05, 0.95), max_step=st.sampled_from([0.01, 1.0]))
def test_simultaneous_guards_priority_decides_during_flow(edges, t_star, max_step):
    scales, cubes, priorities = edges
    aut = simultaneous(t_star, scales, cubes, priorities)
    sol = simulate_hybrid(aut, [0.0], "A", (0.0, 1.0), max_step=max_step)
    assert sol.success, sol.message
    assert len(sol.jumps) == 1
    jp = sol.jumps[0]
    assert jp.target == expected_winner(priorities)
    assert jp.t == pytest.approx(t_star, abs=1e-12)


@FAST
@given(edges=edge_sets(), x0=st.floats(0.5, 5.0))
def test_simultaneous_guards_priority_decides_at_the_start(edges, x0):
    scales, cubes, priorities = edges
    aut = simultaneous(0.0, scales, cubes, priorities)  # every guard > 0 at x0 > 0
    sol = simulate_hybrid(aut, [x0], "A", (0.0, 1.0))
    assert sol.success, sol.message
    assert [jp.t for jp in sol.jumps] == [0.0]
    assert sol.jumps[0].target == expected_winner(priorities)
