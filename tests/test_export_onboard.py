"""The on-board planner in the exported C library (issue 18, item 2): ref_kind 2.

A small library (2 x 2 x 3 nodes, away from the trivial start: the one of
``test_onboard.py``) is built once into a temporary cache and exported with
``reference = "onboard"``.  The C plans each sheet in ``sheetsteer_begin_sheet``; it is
compared with the Python on-board planner (plumbing: the same kernel), and paired with
independent facts: the C plan's held inputs integrated by scipy's DOP853 end on the target,
its T is no shorter than the time-optimal plan IPOPT finds for the same start, and the C
closed loop (C plant, C controller) from a start the export was not made at converges.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sheetsteer import paper_scenario
from sheetsteer.control import plan_reference as tab
from sheetsteer.export import c as export_c
from sheetsteer.export import cloop
from sheetsteer.model import _generated as gen
from sheetsteer.model import actuators
from sheetsteer.nips.automaton import PLAN_STEER_GAIN, REF_KIND
from sheetsteer.planning import library
from sheetsteer.planning.onboard import plan_onboard
from sheetsteer.planning.onboard_kernel import OnboardStatus
from sheetsteer.problem import Problem, plan_of
from sheetsteer.scenario import ConfigError
from sheetsteer.sensing import measurement

pytest.importorskip("casadi")
CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc or gcc) on this machine")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]

#: x0 in [4, 8] mm, y0 in [2, 4] mm, phi0 in [1, 3] deg
BOX = library.Box((4.0, 8.0), (2.0, 4.0), (1.0, 3.0), (2, 2, 3))
FRACTION = 0.85
#: the export's start (a pose inside the box); the tests plan others
EXPORT_START = (6.0, 3.0, 2.0)


def _sc(x0, y0, phi0, **kw):
    return paper_scenario(x0_mm=x0, y0_mm=y0, phi0_deg=phi0,
                          **{"t_end_s": 0.5, "reference": "onboard", "control_rate_hz": 2000.0,
                             **kw})


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return library.build(_sc(0.0, 0.0, 0.0), BOX, folder=tmp_path_factory.mktemp("plans"),
                         progress=None)


@pytest.fixture(scope="module")
def export(lib, tmp_path_factory):
    """The export's folder and its Problem (reference onboard, planned at EXPORT_START)."""
    pb = Problem.from_scenario(_sc(*EXPORT_START), onboard_library=lib)
    folder = tmp_path_factory.mktemp("export")
    export_c.write_c(pb, folder)
    return folder, pb


def _build(folder: Path, main_c: str, name: str, extra: dict[str, str] | None = None) -> Path:
    work = folder / name
    work.mkdir()
    for p in folder.glob("*.[ch]"):
        if p.name != "replay.c":
            shutil.copy(p, work / p.name)
    for fname, text in (extra or {}).items():
        (work / fname).write_text(text)
    (work / "main.c").write_text(main_c)
    exe = work / name
    proc = subprocess.run([CC, *STRICT, *sorted(str(p) for p in work.glob("*.c")), "-lm",
                           "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", proc.stderr  # warning-free
    return exe


_PLAN_MAIN = r"""
#include <stdio.h>
#include "sheetsteer_controller.h"
/* argv[1]: start poses, one "x y phi" (mm, mm, rad) a line; for each: the begin status, the
 * plan status, T, the table's length, the table, then the packed fixed block */
int main(int argc, char **argv)
{
    static sheetsteer_controller ctl;
    sheetsteer_params par;
    double s[3];
    long i;
    FILE *f = argc > 1 ? fopen(argv[1], "r") : 0;
    if (!f) return 2;
    sheetsteer_params_default(&par);
    if (sheetsteer_init(&ctl, &par) != SHEETSTEER_OK) return 3;
    printf("%d %s %ld\n", SHEETSTEER_API_VERSION, SHEETSTEER_PLAN_LIBRARY_HASH,
           (long)SHEETSTEER_PLAN_LIBRARY_BYTES);
    printf("%d\n", sheetsteer_plan_status(&ctl));
    while (fscanf(f, "%lf %lf %lf", s, s + 1, s + 2) == 3) {
        int st = sheetsteer_begin_sheet(&ctl, 0.0, s);
        printf("%d %d %.17g %ld\n", st, sheetsteer_plan_status(&ctl),
               sheetsteer_plan_duration(&ctl), ctl.p.table_len);
        for (i = 0; i < ctl.p.table_len; ++i) printf("%.17g\n", ctl.p.table[i]);
        for (i = 0; i < SS_N_FIXED; ++i) printf("%.17g\n", ctl.p.fixed[i]);
    }
    fclose(f);
    return 0;
}
"""


def _c_plans(export, poses_deg, tmp_path):
    """The C's (begin status, plan status, T, table or None, fixed block) per start."""
    folder, _ = export
    exe = _build(folder, _PLAN_MAIN, f"plan{len(list(folder.glob('plan*')))}")
    path = tmp_path / "poses.txt"
    path.write_text("".join(f"{x!r} {y!r} {math.radians(p)!r}\n" for x, y, p in poses_deg))
    out = subprocess.run([str(exe), str(path)], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    head = out[0].split()
    first_status = int(out[1])
    k, rows = 2, []
    for _ in poses_deg:
        st, plan_st, t_plan, n = out[k].split()
        k += 1
        n = int(n)
        table = np.array([float(v) for v in out[k:k + n]]) if n else None
        k += n
        fixed = np.array([float(v) for v in out[k:k + export_c.N_FIXED]])
        k += export_c.N_FIXED
        rows.append((int(st), int(plan_st), float(t_plan), table, fixed))
    return head, first_status, rows


def _poses():
    """A seeded sample of the box and its 8 corners (mm, mm, deg)."""
    rng = np.random.default_rng(18)
    corners = [(x, y, p) for x in (4.0, 8.0) for y in (2.0, 4.0) for p in (1.0, 3.0)]
    return corners + [tuple(float(v) for v in r) for r in rng.uniform((4, 2, 1), (8, 4, 3),
                                                                       (6, 3))]


def test_c_plans_each_sheet_as_the_python_planner(export, lib, tmp_path):
    """At a seeded box sample and the 8 corners: the same status, T and table (1e-9 rel),
    and the packed block the Python problem tracks (plan gains, ref_kind 1)."""
    poses = _poses()
    head, first, rows = _c_plans(export, poses, tmp_path)
    assert head == [str(export_c.API_VERSION), lib.hash, str(lib.nbytes)]
    assert first == -1  # no sheet yet: SHEETSTEER_PLAN_NONE
    assert lib.nbytes <= 2_000_000
    planned = 0
    for pose, (st, plan_st, t_plan, table, fixed) in zip(poses, rows, strict=True):
        sc = _sc(*pose)
        py = plan_onboard(sc, lib)
        assert st == 0, pose  # SHEETSTEER_OK
        assert plan_st == int(py.status), pose
        pb = Problem.from_scenario(sc, onboard_library=lib)
        np.testing.assert_allclose(fixed, pb.params[:export_c.N_FIXED], rtol=1e-9, atol=1e-12)
        if not py.planned:
            assert table is None and math.isnan(t_plan)
            continue
        planned += 1
        assert t_plan == pytest.approx(py.T_s, rel=1e-9)
        assert table.shape == py.table.shape
        scale = np.abs(py.table).max()
        np.testing.assert_allclose(table, py.table, rtol=1e-9, atol=1e-9 * scale)
    assert planned >= len(poses) - 2  # the box's own poses plan (a corner may not)


def test_the_full_boxes_tables_fit_the_2_mb_the_header_states(export, lib):
    """Item 2's memory bound for the libraries a rig exports, without building them: the
    layout (sheetsteer.planning.onboard_kernel) is a 32-double header and per node its ok
    flag, T and 4 inputs over 60 intervals, 8 bytes each; by hand 8 (32 + 729 x 242) =
    1,411,600 bytes for the core box's 9 x 9 x 9 nodes and 8 (32 + 459 x 242) = 888,880
    for the fly box's 3 x 17 x 9, both within 2 MB.  The small library's built size and
    its header's SHEETSTEER_PLAN_LIBRARY_BYTES follow the same count (12 nodes)."""
    def by_hand(n_nodes):
        return 8 * (32 + n_nodes * (2 + 4 * 60))

    assert library.N_INTERVALS == 60 and BOX.n_nodes == 12
    assert lib.nbytes == by_hand(12)
    head = (export[0] / export_c.CONTROLLER_H).read_text()
    assert f"#define SHEETSTEER_PLAN_LIBRARY_BYTES {by_hand(12)}L" in head
    assert (library.CORE_BOX.n_nodes, library.FLY_BOX.n_nodes) == (729, 459)
    assert by_hand(729) == 1_411_600 <= 2_000_000
    assert by_hand(459) == 888_880 <= 2_000_000


def test_the_planner_calls_its_own_copies_of_the_model_functions(export):
    """sheetsteer_plans.c calls no function of sheetsteer_model.c's (which gcc -O2 cannot
    inline across files: 40 % of the planning time); each generated function it calls is
    there as a static ss_pgen_ copy whose body is sheetsteer_model.c's, character for
    character, so the two cannot compute different numbers."""
    import re

    folder, _ = export
    plans = (folder / export_c.PLANS_C).read_text()
    model = (folder / "sheetsteer_model.c").read_text()
    assert "ss_gen_" not in plans
    called = set(re.findall(r"ss_pgen_(\w+)\(", plans))
    assert "sheet_twist_trig" in called  # the shooting's twist
    for name in called:
        copy = re.search(rf"^static (ss_v\d+) ss_pgen_{name}(\(.*?\n}}\n)", plans,
                         re.S | re.M)
        own = re.search(rf"^(ss_v\d+) ss_gen_{name}(\(.*?\n}}\n)", model, re.S | re.M)
        assert copy is not None and own is not None, name
        assert copy.groups() == own.groups(), name


def _rows(table):
    n = int(table[0])
    return table[tab.HEADER:tab.HEADER + n * tab.N_COLS].reshape(n, tab.N_COLS)


def test_rest_to_rest_the_run_length_does_not_refuse_a_plan(export, lib):
    """At rest t_end_s is the run's length, not a window: a plan longer than the run is
    tracked all the same (a run's verdict must not depend on where it ends, and the C has
    no run length), unlike on the fly (tests/test_train_onboard.py)."""
    sc = _sc(*EXPORT_START)
    full = plan_onboard(sc, lib)
    assert full.planned and full.T_s > 0.05
    short = plan_onboard(sc.with_params(t_end_s=0.5 * full.T_s), lib)
    assert short.planned and short.T_s == full.T_s
    np.testing.assert_array_equal(short.table, full.table)


def test_c_plans_end_on_the_target_and_are_no_faster_than_the_optimum(export, lib, tmp_path):
    """Independent facts: the C plan's held inputs, integrated by DOP853 from the start, end on
    the target (within 1e-6 mm, 1e-8 rad: the shooting's tolerance plus the fixed-step RK4's
    error); and its T is no shorter than the time-optimal plan IPOPT solves for that start
    under the same tracked limits (it is the optimum at most to the solver's tolerance)."""
    poses = [(5.3, 3.1, 1.7), (7.2, 2.4, 2.6), (4.6, 3.8, 1.2)]
    _, _, rows = _c_plans(export, poses, tmp_path)
    m = library.PER_INTERVAL
    for pose, (_, plan_st, t_plan, table, _) in zip(poses, rows, strict=True):
        assert plan_st == int(OnboardStatus.PLANNED), pose
        r = _rows(table)
        z = [pose[0], pose[1], math.radians(pose[2]), 0.0, 0.0, 0.0, 0.0]
        dt = table[1]
        for k in range(0, len(r) - 1, m):  # each interval's held inputs (right-continuous)
            u = r[k, [tab.COL_WHEEL + 1, tab.COL_WHEEL + 3, tab.COL_STEER + 1, tab.COL_STEER + 3]]

            def f(t, s, u=u):
                return [*gen.sheet_twist(*s[:3], *s[3:], 10.0, 50.0), *u]

            z = solve_ivp(f, (0.0, m * dt), z, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        np.testing.assert_allclose(z[:2], [0.0, 0.0], atol=1e-6)
        assert abs(z[2]) < 1e-8
        np.testing.assert_allclose(z[3:], 0.0, atol=1e-9)  # at rest, steering straight
        opt = plan_of(_sc(*pose, reference="optimal"), FRACTION)
        assert t_plan >= opt.T_s * (1.0 - 1e-4), (pose, t_plan, opt.T_s)


def test_c_falls_back_to_the_paper_reference_outside_the_box(export, lib, tmp_path):
    """Outside the box: SHEETSTEER_PLAN_OUTSIDE_BOX, ref_kind 0, the gains as given, and the
    Python problem's paper packed block; the next sheet inside plans again."""
    poses = [(9.0, 3.0, 2.0), (6.0, 3.0, 3.5), (6.5, 2.5, 1.5)]
    _, _, rows = _c_plans(export, poses, tmp_path)
    paper = Problem.from_scenario(_sc(9.0, 3.0, 2.0, reference="paper"))
    for pose, (st, plan_st, t_plan, table, fixed) in zip(poses[:2], rows[:2], strict=True):
        assert st == 0 and plan_st == int(OnboardStatus.OUTSIDE_BOX), pose
        assert table is None and math.isnan(t_plan)
        ref = Problem.from_scenario(_sc(*pose, reference="paper")).params[:export_c.N_FIXED]
        # all but plan_steer_gain, which the C keeps as given and no law reads at ref_kind 0
        keep = np.arange(export_c.N_FIXED) != PLAN_STEER_GAIN
        np.testing.assert_allclose(fixed[keep], ref[keep], rtol=1e-12, atol=1e-12)
    assert rows[0][4][2] == paper.scenario.gains.k_x  # unscaled
    st, plan_st, t_plan, table, fixed = rows[2]
    assert plan_st == int(OnboardStatus.PLANNED) and table is not None
    assert fixed[REF_KIND] == 1.0
    assert fixed[2] == paper.scenario.gains.k_x * paper.scenario.gains.plan_gain_scale


def _refusal_main(fields) -> str:
    cases = "\n".join(
        f"    sheetsteer_params_default(&par); par.{n} += 1e-6 * (fabs(par.{n}) + 1.0);\n"
        f"    st = sheetsteer_init(&ctl, &par);\n"
        f"    printf(\"{n} %d %s\\n\", st, sheetsteer_bad_param(&ctl));\n"
        f"    par.ref_kind = 0.0; st = sheetsteer_init(&ctl, &par);\n"
        f"    printf(\"{n}@0 %d %s\\n\", st, sheetsteer_bad_param(&ctl));" for n in fields)
    return ("#include <math.h>\n#include <stdio.h>\n#include \"sheetsteer_controller.h\"\n"
            "int main(void)\n{\n    static sheetsteer_controller ctl;\n"
            "    sheetsteer_params par;\n    int st;\n" + cases
            + "\n    sheetsteer_params_default(&par); par.ref_kind = 3.0;\n"
            "    st = sheetsteer_init(&ctl, &par);\n"
            "    printf(\"ref_kind %d %s\\n\", st, sheetsteer_bad_param(&ctl));\n"
            "    sheetsteer_params_default(&par);\n    st = sheetsteer_init(&ctl, &par);\n"
            "    printf(\"default %d %s\\n\", st, sheetsteer_bad_param(&ctl));\n"
            "    return 0;\n}\n")


def test_init_refuses_a_change_to_what_the_tables_were_built_for(export):
    """Each field of PLAN_FIELDS changed by a millionth: refused by name with ref_kind 2, and
    accepted with ref_kind 0 (the tables unused); ref_kind 3 refused."""
    folder, _ = export
    fields = list(export_c.PLAN_FIELDS)
    exe = _build(folder, _refusal_main(fields), "refuse")
    out = dict(line.split(" ", 1) for line in
               subprocess.run([str(exe)], capture_output=True, text=True,
                              check=True).stdout.splitlines())
    for n in fields:
        assert out[n] == f"-1 {n}", (n, out[n])
        assert out[f"{n}@0"].startswith("0"), (n, out[f"{n}@0"])
    assert out["ref_kind"] == "-1 ref_kind"
    assert out["default"].strip() == "0"
    text = (folder / export_c.CONTROLLER_H).read_text()
    # the header states every parameter the tables were built for, by name and value
    for key, value in library.fingerprint(_sc(0, 0, 0), BOX).items():
        if not isinstance(value, dict):
            assert f"{key} = " in text, key


_LOOP_MAIN = r"""
#include <stdio.h>
#include "sheetsteer_loop.h"
/* the closed loop from x0 (argv: 9 states), sampled at RATE Hz until T_END: the end state,
 * the plan's status and duration, and the worst step status */
int main(int argc, char **argv)
{
    static ss_loop lp;
    sheetsteer_params par;
    double x0[SS_N_STATE];
    const double ap[SS_N_ACT] = {AP}, sp[SS_N_SENS] = {SP};
    int i, worst;
    if (argc != 1 + SS_N_STATE) return 2;
    for (i = 0; i < SS_N_STATE; ++i) sscanf(argv[1 + i], "%lf", &x0[i]);
    sheetsteer_params_default(&par);
    if (ss_loop_init(&lp, &par, x0, ap, sp, 1.0 / RATE, 1, 0) != 0) return 3;
    printf("plan %d %.17g\n", sheetsteer_plan_status(&lp.ctl), sheetsteer_plan_duration(&lp.ctl));
    worst = ss_loop_advance(&lp, T_END);
    printf("worst %d mode %d\n", worst, lp.mode);
    for (i = 0; i < SS_N_STATE; ++i) printf("%.17g\n", lp.plant.z[i]);
    return 0;
}
"""


def test_c_closed_loop_converges_on_its_own_plan_from_another_start(export, lib):
    """The C plant and controller (cloop) from a start the export was not made at: the first
    step plans from the measurement (the Python planner's T), and the loop ends on the target
    within the spec's tolerances, at rest, as the Python compiled loop does there."""
    folder, _ = export
    start = (5.1, 2.4, 2.6)
    sc = _sc(*start)
    pb = Problem.from_scenario(sc, onboard_library=lib)
    assert pb.onboard.planned
    main_c = (_LOOP_MAIN.replace("AP", ", ".join(repr(float(v)) for v in
                                                 actuators.pack_actuators(sc.actuators)))
              .replace("SP", ", ".join(repr(float(v)) for v in
                                       measurement.pack_sensors(sc.sensors)))
              .replace("RATE", repr(sc.sampled.control_rate_hz))
              .replace("T_END", repr(sc.t_end_s)))
    exe = _build(folder, main_c, "loop", cloop.sources())
    out = subprocess.run([str(exe), *(repr(float(v)) for v in pb.x0)], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    _, status, t_plan = out[0].split()
    assert int(status) == int(OnboardStatus.PLANNED)
    assert float(t_plan) == pytest.approx(pb.onboard.T_s, rel=1e-9)
    worst = out[1].split()
    assert int(worst[1]) in (0, 4)  # OK (or a bad-measurement flag: none without noise)
    z = np.array([float(v) for v in out[2:]])
    sp = sc.spec
    assert abs(z[0] - sc.x_target_mm) < sp.final_pos_tol_mm
    assert abs(z[1] - sc.y_target_mm) < sp.final_pos_tol_mm
    assert abs(math.degrees(z[2]) - sc.phi_target_deg) < sp.final_phi_tol_deg
    assert np.abs(z[5:7]).max() < sp.final_speed_tol_rad_s
    assert max(abs(math.degrees(z[7])), abs(math.degrees(z[8]))) < sp.final_steer_tol_deg


def _replay_agrees(folder: Path, res, name: str) -> None:
    """The C's replay of the run's samples.csv: the same modes and commands (1e-9)."""
    from test_export_c import _assert_agree

    work = folder / name
    work.mkdir()
    for p in folder.glob("*.[ch]"):
        shutil.copy(p, work / p.name)
    (work / "samples.csv").write_text(res.samples_csv())
    exe = work / "replay"
    proc = subprocess.run([CC, *STRICT, *sorted(str(p) for p in work.glob("*.c")), "-lm",
                           "-o", str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    out = subprocess.run([str(exe), str(work / "samples.csv")], capture_output=True,
                         text=True, check=True).stdout
    rec = [line.split(",") for line in (work / "samples.csv").read_text().splitlines()]
    rep = [line.split(",") for line in out.splitlines()]
    _assert_agree(rec, rep)


def test_c_replays_a_run_planned_at_another_start(export, lib, monkeypatch):
    """A 2 kHz run from a start the export was not made at (the compiled loop tracking the
    Python on-board plan), replayed by the C, which begins the sheet and plans from the first
    recorded measurement: the same modes and commands (1e-9 relative, as every replay
    test).  Noise-free, at a start the 0.5 um quantum leaves as it is: the first
    measurement is the true start (the noisy case is the next test)."""
    from sheetsteer.simulate import simulate

    monkeypatch.setattr(library, "load", lambda sc, *a, **k: lib)  # the small library
    folder, _ = export
    res = simulate(_sc(7.3, 2.2, 1.4))
    assert res.summary()["onboard_status"] == "planned"
    _replay_agrees(folder, res, "replay_run")


def test_a_noisy_run_plans_from_its_first_measurement_as_the_c(export, lib, monkeypatch,
                                                               tmp_path):
    """With sensor noise the first measurement is not the true start: the sampled loop
    plans the sheet from it, as the C plans it at its first step (the C's plan from that
    measurement: the same T within 1e-9, the replay the same modes and commands within
    1e-9), and not from the true start (whose plan's T differs)."""
    from sheetsteer.simulate import simulate

    monkeypatch.setattr(library, "load", lambda sc, *a, **k: lib)  # the small library
    folder, _ = export
    sc = _sc(7.3, 2.2, 1.4, sensor_noise=True)
    res = simulate(sc)
    s = res.summary()
    assert s["onboard_status"] == "planned" and s["onboard_view"] == "first sample"
    view = res.samples[0, 2:5]  # x, y [mm], phi [rad] as the controller read them
    _, _, ((st, plan_st, t_plan, _table, _fixed),) = _c_plans(
        export, [(float(view[0]), float(view[1]), math.degrees(float(view[2])))], tmp_path)
    assert st == 0 and plan_st == 0
    assert t_plan == pytest.approx(s["onboard_T_s"], rel=1e-9)
    assert plan_onboard(sc, lib).T_s != s["onboard_T_s"]  # the true start's plan
    _replay_agrees(folder, res, "replay_noisy")


def test_export_refuses_a_library_built_for_other_parameters(lib):
    sc = _sc(*EXPORT_START, r_mm=10.5)
    pb = Problem.from_scenario(_sc(*EXPORT_START), onboard_library=lib)
    import dataclasses

    with pytest.raises(ConfigError, match="r_mm"):
        export_c.sources(dataclasses.replace(pb, scenario=sc))


def test_optimal_and_paper_exports_do_not_plan_on_board(tmp_path):
    """Without a library: no sheetsteer_plans.c, SHEETSTEER_PLAN_ON_BOARD 0, ref_kind <= 1."""
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0))
    files = export_c.sources(pb)
    assert export_c.PLANS_C not in files
    h = files[export_c.CONTROLLER_H]
    assert "#define SHEETSTEER_PLAN_ON_BOARD 0" in h
    assert f"#define SHEETSTEER_API_VERSION {export_c.API_VERSION}" in h
    assert "must be an integer in [0, 1]" in files[export_c.CONTROLLER_C]


def test_the_closed_loop_fmu_plans_each_start_on_board_as_simulate(export, lib, monkeypatch,
                                                                   tmp_path):
    """`export fmu --reference onboard`: one closed-loop FMU, exported at EXPORT_START and
    started (x0_mm, y0_mm, phi0_deg) at other poses of the box and outside it, runs what
    `simulate --rate` runs there (the same mode at every sample, the final pose within
    1e-6 mm), and the planned sheets end on the target within the spec.  The FMU used to
    refuse its own default ref_kind 2 at fmi3ExitInitializationMode (its range check was
    the paper's [0, 1]), so no onboard FMU ever ran."""
    pytest.importorskip("fmpy")
    from fmpy import simulate_fmu

    from sheetsteer.export import fmu
    from sheetsteer.simulate import simulate

    monkeypatch.setattr(library, "load", lambda sc, *a, **k: lib)  # the small library
    _, pb = export
    path = fmu.write_fmu(pb, "closed-loop", tmp_path / "onboard.fmu")
    for pose, status in [((5.1, 2.4, 2.6), "planned"), ((7.3, 2.2, 1.4), "planned"),
                         ((4.0, 4.0, 3.0), "planned"), ((9.0, 3.0, 2.0), "outside_box")]:
        sc = _sc(*pose)
        res = simulate(sc)
        assert res.summary()["onboard_status"] == status, pose
        r = simulate_fmu(str(path), output_interval=1.0 / 2000.0, output=[
            "x_mm", "y_mm", "phi_deg", "mode", "plan_status"], start_values=dict(zip(
                ("x0_mm", "y0_mm", "phi0_deg"), pose, strict=True)))
        x = res.hybrid.x[-1]
        assert np.array_equal(r["mode"], res.samples[:, 1] + 1), pose
        # the plan's status is an output: the planner's code once the sheet has begun
        # (SHEETSTEER_PLAN_NONE, -1, before its first step), the one Python reports
        code = int(OnboardStatus[status.upper()])
        assert set(r["plan_status"][1:]) == {code} and r["plan_status"][0] in (-1, code), pose
        assert abs(r["x_mm"][-1] - x[0]) <= 1e-6 and abs(r["y_mm"][-1] - x[1]) <= 1e-6, pose
        assert abs(math.radians(r["phi_deg"][-1]) - x[2]) * 100.0 <= 1e-6, pose  # at 100 mm
        if status == "planned":
            sp = sc.spec
            assert abs(r["x_mm"][-1] - sc.x_target_mm) < sp.final_pos_tol_mm, pose
            assert abs(r["y_mm"][-1] - sc.y_target_mm) < sp.final_pos_tol_mm, pose
            assert abs(r["phi_deg"][-1] - sc.phi_target_deg) < sp.final_phi_tol_deg, pose
