"""The on-the-fly precision law (issue 20, item 4): against hand-computed facts.

The facts (:mod:`sheetsteer.control.precision`): the steady creep of the compliant
plant's force balance in closed form; q1's longitudinal loop under a velocity bias s,
e'' + k e' + q e = k s from e(0) = e'(0) = 0, whose solution for a critically damped
pair (k = 2 w, q = w^2) is e(t) = (2 s / w) (1 - (1 + w t) exp(-w t)): today's law
ends 2 s / w behind schedule, the precision law's feedforward leaves the share of s its
model misses.  Then the law's selection (scenario, flag, packing) and the C export.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheetsteer import on_the_fly_scenario, paper_scenario
from sheetsteer.control.gains import FLY_LAWS, GainParams
from sheetsteer.control.precision import creep_reference, fly_gains, steady_creep_mm_s
from sheetsteer.engines import compiled_loop
from sheetsteer.model.compliance import ContactParams
from sheetsteer.nips.automaton import P
from sheetsteer.problem import Problem
from sheetsteer.scenario import ConfigError

V = 500.0  # process speed [mm/s]


def _closed_form_creep(contact: ContactParams, v: float, drag_ratio: float = 1.0) -> float:
    """Both nips carry half the drag: c s / sqrt(1 + c s^2 / a) = D_v / 2 with
    a = F_max^2 / c and D_v = D v / sqrt(v^2 + 1) (the drag law at 1 mm/s of smoothing);
    solved for s by hand: s = f / sqrt(c^2 - f^2 c / a), f = D_v / 2."""
    c, fmax = contact.creep_long_n_per_mm_s, contact.friction_limit_n
    f = 0.5 * contact.drag_n * drag_ratio * v / math.sqrt(v * v + 1.0)
    a = fmax * fmax / c
    return f / math.sqrt(c * c - f * f * c / a)


@pytest.mark.parametrize("kw", [{}, {"drag_n": 0.5, "creep_long_n_per_mm_s": 2.0},
                                {"drag_n": 1.5, "friction_limit_n": 1.0}])
def test_steady_creep_is_the_force_balance_in_closed_form(kw):
    contact = ContactParams(plant="compliant", **kw)
    for ratio in (1.0, 0.7, 1.3):
        s = steady_creep_mm_s(10.0, 50.0, V, contact, ratio)
        # the Newton solve stops at |net force| <= 1e-10 of its force scale, c_long (|w| + 1)
        # + F_max + D: ~5e-8 N of a 0.1-0.75 N load at 500 mm/s
        assert s == pytest.approx(_closed_form_creep(contact, V, ratio), rel=2e-6)
    assert steady_creep_mm_s(10.0, 50.0, V, ContactParams()) == 0.0  # rigid: no creep
    assert steady_creep_mm_s(10.0, 50.0, 0.0, contact) == 0.0  # at rest: no fly law


def test_creep_reference_shifts_only_the_x_speed():
    ref = tuple(float(k + 1) for k in range(9))
    out = creep_reference(ref, 0.25)
    assert out[1] == 2.25 and out[:1] + out[2:] == ref[:1] + ref[2:]
    assert creep_reference(ref, 0.0) == ref


#: readings without quantization: the encoders' speed quantum at 65,536 counts (0.019 rad/s
#: over the 5 ms window, 0.19 mm/s of surface speed) is larger than the creep itself
FINE = dict(encoder_counts_per_rev=2**32, pos_resolution_um=0.0, steer_resolution_mdeg=0.0)


def _fly(t_end: float, **kw):
    """A sheet on course (no lateral, skew or timing error), compliant, 2 kHz, exact
    readings: only the creep moves it off its schedule."""
    return on_the_fly_scenario(V, y0_mm=0.0, phi0_deg=0.0, plant="compliant",
                               control_rate_hz=2000.0, t_end_s=t_end, **FINE, **kw)


def _timing_um(sc) -> float:
    run = compiled_loop.run(Problem.from_scenario(sc), record=False)
    return 1e3 * run.figures["timing_error_mm"]


def _error_um(s: float, c: float, w: float, t: float) -> float:
    """x - schedule [um] at t of q1's loop with the pair at w (k = 2 w, q = w^2) when the
    sheet creeps by s and the law feeds c forward: e = x_ref - x obeys
    e'' + 2 w e' + w^2 e = 2 w m with m = s - c, e(0) = 0 and e'(0) = s (the wheels start
    at the process speed, the sheet s slower), so
    e(t) = (2 m / w)(1 - exp(-w t)) + (s - 2 m) t exp(-w t)."""
    m = s - c
    return -1e3 * ((2.0 * m / w) * (1.0 - math.exp(-w * t)) + (s - 2.0 * m) * t * math.exp(-w * t))


@pytest.mark.parametrize("t_end", [0.15, 0.5])
def test_todays_law_ends_behind_schedule_by_the_hand_computed_bias(t_end):
    s = _closed_form_creep(ContactParams(plant="compliant"), V)
    w = math.sqrt(GainParams().q_x)  # 10 rad/s, k = 2 w
    assert GainParams().k_x == 2.0 * w
    e = _timing_um(_fly(t_end))
    assert e == pytest.approx(_error_um(s, 0.0, w, t_end), rel=0.01)
    assert e < -12.0  # 12.2 um behind at 0.15 s, 19.6 um at 0.5 s (2 s / w = 20 um)


def test_precision_law_removes_the_creep_bias():
    e = _timing_um(_fly(0.5, fly_law="precision"))
    assert abs(e) < 0.01 * abs(_error_um(0.1, 0.0, 10.0, 0.5))  # 1 % of today's 19.6 um


@pytest.mark.parametrize("ratio", [0.7, 1.3])
@pytest.mark.parametrize("t_end", [0.1, 0.5])
def test_precision_law_leaves_the_share_its_drag_model_misses(ratio, t_end):
    """The controller's drag off by ``ratio``: the feedforward misses (1 - ratio) s, and
    the faster pair (w = 10 fly_gain_scale) leaves 2 (1 - ratio) s / w of it, at its
    designed rate."""
    s = _closed_form_creep(ContactParams(plant="compliant"), V)
    c = _closed_form_creep(ContactParams(plant="compliant"), V, ratio)
    w = 10.0 * GainParams().fly_gain_scale
    e = _timing_um(_fly(t_end, fly_law="precision", obs_drag_ratio=ratio))
    # abs: the sampled loop's transient (at 0.1 s still 0.8 um of the 1.1 um for 1.3) is
    # the continuous one's within the zero-order hold's half-period delay (w T / 2 = 0.75 %)
    assert e == pytest.approx(_error_um(s, c, w, t_end), rel=0.01, abs=0.03)


# --- selection ----------------------------------------------------------------------------
def test_fly_law_packs_the_scaled_gains_and_the_creep():
    base = Problem.from_scenario(_fly(0.2)).params
    prec = Problem.from_scenario(_fly(0.2, fly_law="precision")).params
    g = fly_gains(GainParams())
    assert base[P.FLY_CREEP] == 0.0 and base[P.K_X] == 20.0 and base[P.Q_Y] == 100.0
    assert prec[P.FLY_CREEP] == pytest.approx(0.1, rel=2e-3)
    for name in ("k_x", "q_x", "k_y", "q_y", "k_phi", "q_phi", "q_delta"):
        assert prec[P[name.upper()]] == getattr(g, name)
    assert (g.k_x, g.q_x, g.q_delta) == (60.0, 900.0, 150.0)
    differ = [i for i in range(len(base)) if base[i] != prec[i]]
    assert differ == sorted(int(P[n]) for n in ("K_X", "Q_X", "K_Y", "Q_Y", "K_PHI", "Q_PHI",
                                                 "Q_DELTA", "FLY_CREEP"))


def test_fly_law_leaves_rest_to_rest_and_the_rigid_creep_alone():
    a = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0)).params
    b = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0, fly_law="precision")).params
    assert np.array_equal(a, b)
    rigid = Problem.from_scenario(on_the_fly_scenario(V, control_rate_hz=2000.0,
                                                      fly_law="precision")).params
    assert rigid[P.FLY_CREEP] == 0.0 and rigid[P.K_X] == 60.0


def test_bad_fly_law_is_a_config_error_naming_it():
    with pytest.raises((ConfigError, ValueError), match="fly_law"):
        on_the_fly_scenario(V, fly_law="fast")
    with pytest.raises((ConfigError, ValueError), match="fly_gain_scale"):
        on_the_fly_scenario(V, fly_gain_scale=0.0)


def test_cli_choices_are_the_laws():
    from sheetsteer.cli.params import FLAG_PARAMS
    from sheetsteer.cli.parser import FLY_LAW_CHOICES

    assert FLY_LAW_CHOICES == FLY_LAWS
    assert FLAG_PARAMS["fly_law"] == ("--fly-law", "fly_law")


# --- the C controller ---------------------------------------------------------------------
def test_c_controller_runs_the_precision_law(tmp_path):
    """``sheetsteer export c`` carries the law by construction (the packed creep, the
    scaled gains): its replay of a noisy compliant run's samples gives the same commands."""
    from test_export_c import CC, _assert_agree, _export, _replay

    if CC is None:
        pytest.skip("no C compiler (cc or gcc) on this machine")
    from sheetsteer.export import c as export_c
    from sheetsteer.simulate import simulate

    sc = on_the_fly_scenario(V, timing_error_mm=0.3, y0_mm=0.8, phi0_deg=0.1,
                             plant="compliant", control_rate_hz=2000.0, sensor_noise=True,
                             t_end_s=0.25, fly_law="precision")
    pb = Problem.from_scenario(sc)
    assert export_c.defaults(pb)["fly_creep_mm_s"] == pytest.approx(0.1, rel=2e-3)
    assert export_c.defaults(pb)["k_x"] == 60.0
    rec, rep = _replay(simulate(sc), _export(pb, tmp_path))
    _assert_agree(rec, rep)


# --- the benchmark's item-4 figures ---------------------------------------------------------
def _bench():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_train

    return bench_train


def test_bench_item4_reports_both_laws_and_what_holds(tmp_path):
    bench = _bench()
    rows = bench.precision(3, tmp_path, workers=1)
    assert [(r["law"], r["case"]) for r in rows] == [
        (law, name) for law in bench.LAWS for name, _ in bench.CASES]
    for r in rows:
        for k in ("timing_error_p9973_um", "timing_error_mean_um", "lateral_error_p9973_um",
                  "skew_error_p9973_deg", "yield"):
            assert math.isfinite(r[k]), (r["law"], r["case"], k)
        assert r["meets"] == bench.meets(r)
    by = {(r["law"], r["case"]): r for r in rows}
    # today's law runs behind by about 2 s / w_n = 20 um (the creep bias); the precision
    # law's feedforward takes it away
    assert by["paper", "no lag"]["timing_error_mean_um"] < -10.0
    assert abs(by["precision", "no lag"]["timing_error_mean_um"]) < 3.0


def test_bench_meets_reads_the_targets():
    bench = _bench()
    row = {"timing_error_p9973_um": 20.0, "lateral_error_p9973_um": 49.0,
           "skew_error_p9973_deg": 0.06}
    assert bench.meets(row) == {"timing": False, "lateral": True, "skew": False}
    assert bench.meets({**row, "wheel_lag_s": 0.005})["timing"]  # <= 25 um with the lag


def test_bench_refuses_an_unknown_law(monkeypatch, capsys):
    bench = _bench()
    monkeypatch.setattr("sys.argv", ["bench_train.py", "--item4", "--laws", "paper,fast"])
    assert bench.main() == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--laws" in err


def test_a_train_runs_the_precision_law_unless_told(tmp_path):
    from sheetsteer.studies.train_sheets import train_base

    assert train_base({"process_speed_mm_s": V})["fly_law"] == "precision"
    assert train_base({"process_speed_mm_s": V, "fly_law": "paper"})["fly_law"] == "paper"


def test_train_cli_flag_chooses_the_law(tmp_path):
    import json

    from sheetsteer.cli import main

    for law in ("paper", None):
        out = tmp_path / str(law)
        argv = ["train", "--sheets", "2", "--ppm", "90", "--rate", "--plant", "compliant",
                "--workers", "1", "--no-figures", "--quiet", "--out", str(out)]
        assert main(argv + (["--fly-law", law] if law else [])) == 0
        base = json.loads((out / "summary.json").read_text())["base"]
        assert base["fly_law"] == (law or "precision")
