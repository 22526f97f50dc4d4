"""Tests written against the survivors of the nips package's mutation sample
(docs/mutation.md, "Survivors"), each against an independent fact: the board's rules as
its docstrings state them, worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer.nips import board
from sheetsteer.nips.automaton import P
from sheetsteer.scenario import paper_scenario


def test_board_defaults_are_the_plants_limits_and_the_sheet():
    sc = paper_scenario()
    act = sc.actuators
    bp = board.board_defaults(sc)
    # by the stated rule: 1.25 x the plant's limits, ten samples at 2 kHz, the sheet's size
    assert bp[board.BP_WHEEL_MAX] == pytest.approx(1.25 * act.wheel_speed_limit_rad_s)
    assert bp[board.BP_STEER_MAX] == pytest.approx(1.25 * act.steer_limit_deg * math.pi / 180)
    assert bp[board.BP_TIMEOUT] == pytest.approx(10 / 2000)
    assert bp[board.BP_SAFE_ACCEL] == pytest.approx(act.wheel_accel_limit_rad_s2)
    assert bp[board.BP_SAFE_STEER_RATE] == pytest.approx(act.steer_rate_limit_deg_s * math.pi / 180)
    assert bp[board.BP_SHEET_LENGTH] == sc.sheet_length_mm
    assert bp[board.BP_SHEET_WIDTH] == sc.sheet_width_mm


def test_screen_measurement_holds_a_bad_pose_and_coasts_a_bad_actuator_by_hand():
    sc = paper_scenario()
    bp = board.board_defaults(sc)
    p = np.zeros(P.B + 1)
    p[P.B] = sc.mechanism.b_mm
    held = np.array([1.0, 2.0, 0.01, 5.0, 6.0, 0.02, 0.03])
    t_good = np.full(7, 0.1)
    u = np.array([100.0, -200.0, 0.5, -0.5])  # the held command: accelerations, rates
    dt, t = 1e-3, 0.2
    # a good pose, wheel 2 not finite, steering 1 beyond its limit
    meas = np.array([3.0, -1.0, 0.02, 7.0, math.nan, 2 * bp[board.BP_STEER_MAX], 0.04])
    mask, age = board.screen_measurement(t, dt, meas, u, p, bp, held, t_good)
    assert mask == 16.0 + 32.0  # bit 4 (slot 4) and bit 5 (slot 5)
    assert held[:4].tolist() == [3.0, -1.0, 0.02, 7.0] and held[6] == 0.04
    assert held[4] == pytest.approx(6.0 + dt * -200.0)  # coasted on its command
    assert held[5] == pytest.approx(0.02 + dt * 0.5)
    assert age == pytest.approx(t - 0.1)  # slots 4 and 5 last good at 0.1 s
    # then a pose off its nips (x beyond the sheet's half length): the pose held, mask 7
    meas2 = np.array([sc.sheet_length_mm, 0.0, 0.0, 7.0, 6.0, 0.0, 0.0])
    mask2, age2 = board.screen_measurement(t + dt, dt, meas2, u, p, bp, held, t_good)
    assert mask2 == 7.0 and held[:3].tolist() == [3.0, -1.0, 0.02]
    assert age2 == pytest.approx(dt)  # every slot good at t, the pose's last at t


def _system(**kw):
    from sheetsteer.control.gains import GainParams
    from sheetsteer.control.references import ReferenceParams
    from sheetsteer.model.params import MechanismParams
    from sheetsteer.nips.automaton import SwitchingParams, build_system

    return build_system(5.0, 2.0, 0.01, (-10.0, 0.0, 0.0), MechanismParams(), GainParams(),
                        SwitchingParams(), ReferenceParams(), **kw)


def test_a_system_built_without_a_creep_feedforward_has_none():
    # the documented default: fly_creep_mm_s 0, no creep feedforward in q1 and q2
    assert _system().fly_creep_mm_s == 0.0
    assert _system(fly_creep_mm_s=0.3).fly_creep_mm_s == 0.3


def test_the_compiled_tables_refuse_foreign_flows_naming_FLOWS():
    from sheetsteer.hybrid import HybridAutomaton, Mode
    from sheetsteer.nips.compiled import FLOWS, MODES, edge_table

    assert len(FLOWS) == 4  # the constant the message names: q1..q4's flows
    aut = HybridAutomaton(tuple(Mode(q, lambda t, x, p: x) for q in MODES[:4]), (),
                          ("x",))
    with pytest.raises(ValueError, match="compiled engine's FLOWS"):
        edge_table(aut)


def _packed_with_plan(t_end_s: float, servo: float) -> np.ndarray:
    """A packed vector with the plan kind set and a plan table whose end is t_end_s."""
    from sheetsteer.nips.automaton import REF_KIND, REF_TABLE
    from sheetsteer.nips.begin import PLAN_T_END

    p = np.zeros(REF_TABLE + PLAN_T_END + 8)
    p[:REF_TABLE] = _system().packed  # the paper's: no table after it
    p[P.WHEEL_SERVO] = servo
    p[REF_KIND] = 1.0
    p[REF_TABLE + PLAN_T_END] = t_end_s
    return p


def test_a_plan_at_rest_hands_over_five_servo_time_constants_after_its_end():
    from sheetsteer.control.references import ReferenceParams
    from sheetsteer.nips.begin import sheet_reference

    p = _packed_with_plan(1.5, 40.0)
    rp = np.array(ReferenceParams().packed())  # at rest: process speed 0
    fields = sheet_reference(5.0, 2.0, 0.01, p, rp)
    assert fields[7] == 0.0  # the speed: at rest
    assert fields[6] == pytest.approx(1.5 + 5.0 / 40.0)  # by hand: t_end + 5 / servo


def test_begin_sheet_writes_every_sheet_slot_and_nothing_else():
    from sheetsteer.control.references import ReferenceParams
    from sheetsteer.nips.begin import SHEET_SLOTS, begin_sheet

    p = np.array(_system().packed, dtype=float)
    slots = list(SHEET_SLOTS)
    p[slots] = np.nan  # what a sheet must overwrite
    before = p.copy()
    assert begin_sheet(p, np.array(ReferenceParams().packed()), 5.0, 2.0, 0.01)
    assert np.all(np.isfinite(p[slots])), p[slots]
    others = np.setdiff1d(np.arange(len(p)), slots)
    np.testing.assert_array_equal(p[others], before[others])


def test_max_steps_are_float_seconds_whatever_the_default_is_given_as():
    """The compiled engine's per-mode step limits are seconds as float64 (the array the
    compiled loop reads), also when the default comes as an int: 1 s for every mode
    without its own limit."""
    from sheetsteer.hybrid import HybridAutomaton, Mode
    from sheetsteer.nips.compiled import MODES, max_steps

    aut = HybridAutomaton(tuple(Mode(q, lambda t, x, p: x) for q in MODES[:4]), (), ("x",))
    out = max_steps(aut, 1)
    assert out.dtype == np.float64
    assert out.tolist() == [1.0] * len(MODES)
