"""The registered sheet held at rest with ordinary encoders (issue 19, item 3): q5.

The hold's law against hand calculations (the per-wheel stop, the clamp, the closed
loop's double pole, the sampled stop's exact recursion and the true wheel speed's RMS
under white reading noise), its place in the automaton (which scenarios have it, the
describe and DOT output, the guards), and what it is for: a verdict that does not
depend on where the run ends, on the issue's case and in the robustness study.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sheetsteer import on_the_fly_scenario, paper_scenario, simulate
from sheetsteer.cli import main
from sheetsteer.control.hold import hold_kernel
from sheetsteer.engines import compiled_loop
from sheetsteer.export import c as export_c
from sheetsteer.model.state import N_STATE, S
from sheetsteer.nips.automaton import (
    P,
    SheetMode,
    SwitchingParams,
    build_automaton,
    flow_q5,
    guard_hold,
    guard_unhold,
)
from sheetsteer.problem import Problem
from sheetsteer.scenario import ConfigError
from sheetsteer.studies.robustness import (
    REALISTIC_BASE,
    parse_factor,
    robustness_study,
    verdict_stability,
)
from test_sampled_compiled import assert_loops_agree

RATE = 2000.0
T = 1.0 / RATE
#: the issue's case: compliant, 2 kHz, noise, edge sensing, 4,096 counts
ISSUE_CASE = {**REALISTIC_BASE, "sensing": "edges", "encoder_counts_per_rev": 4096,
              "x0_mm": 17.7, "y0_mm": -3.67, "phi0_deg": 2.22,
              "sensor_seed": 4334430513956379144}
#: a reading of the wheel speed with no quantization to speak of (2**32 counts: 2.9e-7 rad/s)
FINE = {"encoder_counts_per_rev": 2**32}


def q5_rows(res):
    """Indices of the rows at samples the controller spent in q5 (after its jumps)."""
    return np.flatnonzero(res.mode == SheetMode.Q5.value)


# --- the law -------------------------------------------------------------------------------
def test_the_plain_stop_is_each_wheel_times_minus_a():
    """K = 0: v' = -a v and omega' = -a omega, mapped to the wheels by the linear
    unicycle map and back, are th_i'' = -a th_i' for each wheel; the steering goes to
    zero at steer_servo; the clamp bounds each wheel."""
    xs = np.zeros(N_STATE)
    xs[S.X], xs[S.PHI] = 0.3, 0.01  # the pose does not matter at K = 0
    xs[S.THETA1_DOT], xs[S.THETA2_DOT] = 0.03, -0.02
    xs[S.PHI1], xs[S.PHI2] = 1e-3, -2e-3
    u = hold_kernel(0.0, xs, (0.0, 0.0, 0.0), 4.0, 0.0, 1.0, 50.0, 10.0, 50.0)
    assert u[0] == pytest.approx(-0.12, rel=1e-12) and u[1] == pytest.approx(0.08, rel=1e-12)
    assert u[2] == pytest.approx(-0.05, rel=1e-15) and u[3] == pytest.approx(0.1, rel=1e-15)
    u = hold_kernel(0.0, xs, (0.0, 0.0, 0.0), 100.0, 0.0, 1.0, 50.0, 10.0, 50.0)
    assert (u[0], u[1]) == (-1.0, 1.0)  # -3 and +2 rad/s^2 asked, 1 allowed


@pytest.mark.parametrize("k,e0", [(S.X, 0.02), (S.X, -0.005), (S.PHI, 2e-4)])
def test_the_continuous_hold_from_rest_is_the_double_pole(k, e0):
    """a = 4 K: from rest at an error e0 the error is e0 (1 + 2 K t) exp(-2 K t), in x
    (the common mode) and in skew (the turn on the spot)."""
    pb = Problem.from_scenario(paper_scenario())
    p = pb.params
    K = p[P.HOLD_POSE_GAIN]
    assert p[P.HOLD_SERVO] == pytest.approx(4 * K)
    x0 = np.zeros(N_STATE)
    x0[k] = e0
    ts = np.linspace(0.0, 4.0, 41)
    sol = solve_ivp(lambda t, x: flow_q5(t, x, p), (0.0, 4.0), x0, t_eval=ts, rtol=1e-10,
                    atol=1e-14)
    want = e0 * (1.0 + 2.0 * K * ts) * np.exp(-2.0 * K * ts)
    np.testing.assert_allclose(sol.y[k], want, rtol=0, atol=1e-4 * abs(e0))
    assert np.all(np.sign(sol.y[k][:-1]) == np.sign(e0))  # no overshoot from rest


def test_the_sampled_stop_is_the_geometric_recursion():
    """K = 0 on the compiled loop: u = -a Q(th'), the wheel integrates it exactly over the
    period, so th'[n+1] = th'[n] - a T Q(th'[n]), within a T q / 2 of (1 - a T) th'[n]
    for the speed reading's quantum q."""
    a = 40.0
    sc = paper_scenario(control_rate_hz=RATE, hold="always", hold_pose_gain=0.0,
                        hold_servo=a, final_pos_tol_mm=0.05, final_phi_tol_deg=0.05,
                        final_steer_tol_deg=0.05, **FINE)
    res = simulate(sc)
    rows = q5_rows(res)
    assert rows.size > 1000, "the hold was not reached"
    t = res.t[rows]
    w = res.x[rows][:, [S.THETA1_DOT, S.THETA2_DOT]]
    step = np.isclose(np.diff(t), T, rtol=0, atol=1e-12)  # consecutive samples in q5
    q = 2 * math.pi / (sc.sensors.encoder_counts_per_rev * sc.sensors.speed_window_s)
    gap = np.abs(w[1:] - (1 - a * T) * w[:-1])[step]
    assert gap.max() <= a * T * q / 2 + 1e-15
    assert np.abs(w[0]).max() > 1e3 * q  # the stop starts well above the quantum


def test_true_wheel_rms_under_white_reading_noise():
    """K = 0 and a reading th' + sigma n (n white, unit): th'[n+1] = (1 - a T) th'[n] -
    a T sigma n, an AR(1) of RMS sigma sqrt(a T / (2 - a T)) (2.5 % at a = 40/s, 2 kHz):
    the hold passes that much of the reading's error to the true wheels."""
    a = 40.0
    sc = paper_scenario(control_rate_hz=RATE, sensor_noise=True, hold="always",
                        hold_pose_gain=0.0, hold_servo=a, t_end_s=12.0, final_pos_tol_mm=0.05,
                        final_phi_tol_deg=0.05, final_steer_tol_deg=0.05, **FINE)
    res = simulate(sc)
    rows = q5_rows(res)
    t = res.t[rows]
    settled = rows[t >= t[0] + 10.0 / a]  # ten time constants after the hold began
    assert res.t[settled[-1]] - res.t[settled[0]] > 5.0
    w = res.x[settled][:, [S.THETA1_DOT, S.THETA2_DOT]]
    want = sc.sensors.sigma_wheel_rad_s * math.sqrt(a * T / (2 - a * T))
    # ~190 independent samples per wheel over 6 s (correlation time 1/a): 7 % per wheel
    np.testing.assert_allclose(np.sqrt(np.mean(w ** 2, axis=0)), want, rtol=0.25)
    assert np.abs(w).max() <= 6 * want


# --- the automaton -------------------------------------------------------------------------
@pytest.mark.parametrize("kw,has_hold", [
    (dict(), False),  # continuous: the core engine's four modes
    (dict(control_rate_hz=RATE), False),  # ideal sensing: hold = "edges" leaves it out
    (dict(control_rate_hz=RATE, sensing="edges"), True),
    (dict(control_rate_hz=RATE, hold="always"), True),
    (dict(control_rate_hz=RATE, sensing="edges", hold="never"), False),
    (dict(hold="always"), False),  # never in the continuous engine
])
def test_which_scenarios_have_the_hold(kw, has_hold):
    aut = Problem.from_scenario(paper_scenario(**kw)).automaton
    keys = [m.key for m in aut.modes]
    assert (SheetMode.Q5 in keys) is has_hold
    assert len(aut.edges) == (9 if has_hold else 7)
    assert [e.label for e in aut.edges if SheetMode.Q5 in (e.source, e.target)] == (
        ["q4->q5 registered: the view within the hold zone",
         "q5->q4 the view left the hold's exit limits"] if has_hold else [])


def test_bad_hold_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="hold must be one of edges, always, never"):
        SwitchingParams(hold="sometimes")
    with pytest.raises(ValueError, match=r"hold_exit_fraction must be > hold_enter_fraction "
                       r"\(hysteresis\), got hold_exit_fraction = 0.5, hold_enter_fraction"):
        SwitchingParams(hold_enter_fraction=0.5, hold_exit_fraction=0.5)
    with pytest.raises(ValueError, match="hold_exit_fraction"):
        SwitchingParams(hold_exit_fraction=1.5)
    with pytest.raises(ConfigError, match="hold_servo must be >= 4 hold_pose_gain"):
        paper_scenario(hold_servo=3.0)
    with pytest.raises(ConfigError, match="hold_pose_gain"):
        paper_scenario(hold_pose_gain=-1.0)


def test_the_guards_are_continuous_about_their_zones():
    """guard_hold is 0 on the entry zone's edge and negative outside; guard_unhold is 0 on
    the exit limit; on the fly the hold is disabled."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=RATE, sensing="edges"))
    p = pb.params
    sp = pb.scenario.spec
    f_in, f_out = SwitchingParams().hold_enter_fraction, SwitchingParams().hold_exit_fraction
    xs = np.zeros(N_STATE)
    xs[S.X] = f_in * sp.final_pos_tol_mm
    assert guard_hold(0.0, xs, p) == pytest.approx(0.0, abs=1e-12)
    xs[S.X] *= 1.01
    assert guard_hold(0.0, xs, p) == pytest.approx(-0.01, rel=1e-9)
    xs[S.X] = 0.0
    xs[S.PHI1] = math.radians(0.5 * f_in * sp.final_steer_tol_deg)
    assert guard_hold(0.0, xs, p) == pytest.approx(0.5, rel=1e-9)
    xs[S.PHI] = math.radians(f_out * sp.final_phi_tol_deg)
    assert guard_unhold(0.0, xs, p) == pytest.approx(0.0, abs=1e-12)
    xs[S.PHI] = 0.0
    xs[S.Y] = -2 * f_out * sp.final_pos_tol_mm
    assert guard_unhold(0.0, xs, p) == pytest.approx(1.0, rel=1e-12)
    fly = Problem.from_scenario(on_the_fly_scenario(500.0, control_rate_hz=RATE,
                                                    sensing="edges"))
    assert guard_hold(0.0, np.zeros(N_STATE), fly.params) == -1.0


def test_describe_and_dot_show_the_hold(capsys):
    assert main(["describe"]) == 0
    text = capsys.readouterr().out
    assert "Q (5 modes):" in text and "q5: flow flow_q5" in text
    assert "q4->q5 registered: the view within the hold zone: q4 -> q5" in text
    assert "guard  guard_hold" in text and "guard  guard_unhold" in text
    assert main(["describe", "--format", "dot"]) == 0
    dot = capsys.readouterr().out
    assert '"q4" -> "q5" [label="q4->q5 registered' in dot
    assert '"q5" -> "q4" [label="q5->q4 the view left' in dot
    assert "guard guard_hold >= 0" in dot and "guard guard_unhold >= 0" in dot
    core = build_automaton(SwitchingParams(), hold=False).describe()
    assert "q5" not in core and "Q (4 modes):" in core


# --- what it is for: a verdict that does not depend on where the run ends -------------------
def _issue_run(t_end, **kw):
    pb = Problem.from_scenario(paper_scenario(**{**ISSUE_CASE, "t_end_s": t_end, **kw}))
    run = compiled_loop.run(pb)
    return run.solution, run.rows._asdict()


def test_the_issue_case_converges_once_and_for_all():
    """The issue's case: t_converged at 12 s and at 20 s is the same, long before either
    end; the true wheels from then on stay within the at-rest limit, in q5."""
    s12, m12 = _issue_run(12.0)
    s20, m20 = _issue_run(20.0)
    assert 0 < m12["t_converged"] < 6.0
    assert m20["t_converged"] == m12["t_converged"]
    assert [j.edge for j in s20.jumps] == [j.edge for j in s12.jumps]
    assert s20.jumps[-1].edge.startswith("q4->q5") and m20["time_q5"] > 14.0
    after = s20.t >= m20["t_converged"]
    wheels = np.abs(s20.x[after][:, [S.THETA1_DOT, S.THETA2_DOT]])
    assert wheels.max() <= ISSUE_CASE.get("final_speed_tol_rad_s", 0.01)


def test_without_the_hold_the_issue_case_converges_where_it_ends():
    """The fault the hold removes (hold = "never", q4 to the end): no verdict holds, the
    last dither above the at-rest limit comes within the last 2 s of either run, or the run
    never converges (-1: since q4's tail, 20 s ends in a dither)."""
    _, m12 = _issue_run(12.0, hold="never")
    _, m20 = _issue_run(20.0, hold="never")
    for t_end, m in ((12.0, m12), (20.0, m20)):
        assert m["t_converged"] == -1.0 or m["t_converged"] > t_end - 2.0, (t_end, m)


def test_verdict_stability_counts_what_held_and_what_moved():
    short = {"run_id": [0, 1, 2, 3], "converged": [True, True, False, True],
             "t_converged_s": [2.0, 11.9, math.nan, 3.0]}
    long = {"run_id": [0, 1, 2, 3], "converged": [True, True, True, False],
            "t_converged_s": [2.0, 19.8, 4.0, math.nan]}
    assert verdict_stability(short, long) == {"stable": 1, "moved": 2, "moved_run_ids": [1, 3]}
    with pytest.raises(ValueError, match="same runs"):
        verdict_stability(short, {**long, "run_id": [0, 1, 2, 4]})


def test_the_robustness_study_checks_its_verdicts_on_longer_runs(tmp_path):
    res = robustness_study({"encoder_counts_per_rev": [4096]}, n=3, seed=5,
                           base={"sensing": "edges"}, out_dir=tmp_path, workers=1,
                           extend_s=20.0)
    row = res["rows"][0]
    assert res["extend_s"] == 20.0 and row["n_runs"] == 3
    assert row["converged"] == 3 and row["stable"] == 3 and row["moved"] == 0
    head = (tmp_path / "yield.csv").read_text().splitlines()[0].split(",")
    assert head[-2:] == ["stable", "moved"]
    with pytest.raises(ConfigError, match="extend_s"):
        robustness_study({"encoder_counts_per_rev": [4096]}, n=1, out_dir=tmp_path,
                         extend_s=5.0)


# --- factors that are names ------------------------------------------------------------------
def test_a_factor_may_be_an_observer_or_a_fault_kind():
    assert parse_factor("observer=ekf,luenberger") == ("observer", ["ekf", "luenberger"])
    assert parse_factor("edge_fault=none,stuck") == ("edge_fault", ["none", "stuck"])
    assert parse_factor("sigma_pos_um=1,5") == ("sigma_pos_um", [1.0, 5.0])
    with pytest.raises(ConfigError, match="'kalman' is not one of ekf, luenberger"):
        parse_factor("observer=ekf,kalman")
    with pytest.raises(ConfigError, match="levels must be numbers"):
        parse_factor("sigma_pos_um=1,big")
    with pytest.raises(ConfigError, match="given twice"):
        parse_factor("observer=ekf,ekf")


def test_the_study_runs_an_observer_factor(tmp_path):
    res = robustness_study(dict([parse_factor("observer=ekf,luenberger")]), n=1,
                           base={"sensing": "edges", "t_end_s": 0.2}, out_dir=tmp_path,
                           workers=1)
    assert [r["level"] for r in res["rows"]] == ["ekf", "luenberger"]
    assert (tmp_path / "observer=luenberger.parquet").exists()
    lines = (tmp_path / "yield.csv").read_text().splitlines()
    assert [ln.split(",")[:2] for ln in lines[1:]] == [["observer", "ekf"],
                                                       ["observer", "luenberger"]]
    assert (tmp_path / "yield.png").stat().st_size > 0


# --- the other loops run it too --------------------------------------------------------------
def test_the_python_loop_agrees_through_the_hold():
    sc = paper_scenario(control_rate_hz=RATE, sensor_noise=True, hold="always", t_end_s=5.0)
    fast, ref = assert_loops_agree(sc)
    assert SheetMode.Q5.value in set(ref.mode)


CC = shutil.which("cc") or shutil.which("gcc")


@pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
def test_the_c_controller_replays_the_hold(tmp_path):
    """The exported C controller (its edge table and laws from the automaton object)
    recomputes the modes and commands of a recorded run that enters and holds q5."""
    sc = paper_scenario(**{**ISSUE_CASE, "t_end_s": 3.0})
    res = simulate(sc)
    assert SheetMode.Q5.value in set(res.mode)
    export_c.write_c(Problem.from_scenario(sc), tmp_path)
    (tmp_path / "samples.csv").write_text(res.samples_csv())
    exe = tmp_path / "replay"
    srcs = sorted(str(p) for p in tmp_path.glob("*.c"))
    subprocess.run([CC, "-std=c99", "-O2", *srcs, "-lm", "-o", str(exe)], check=True)
    # the sheet begins from the first recorded (noisy) measurement, as the simulation's did
    out = subprocess.run([str(exe), str(tmp_path / "samples.csv")],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    rec = (tmp_path / "samples.csv").read_text().splitlines()
    assert len(out) == len(rec)
    rec_modes = [ln.split(",")[1] for ln in rec[1:]]
    assert [ln.split(",")[1] for ln in out[1:]] == rec_modes and "q5" in rec_modes
    cmd = slice(9, 13)
    a = np.array([[float(v) for v in ln.split(",")[cmd]] for ln in rec[1:]])
    b = np.array([[float(v) for v in ln.split(",")[cmd]] for ln in out[1:]])
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12)
