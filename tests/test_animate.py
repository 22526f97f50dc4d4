"""sheetsteer.viz and ``sheetsteer animate``: frame geometry against hand facts, the GIF
writer's frames, bad input, and no file after an interruption.

The tracks here are built by hand (a few rows), so that the geometry is checked against
numbers worked out on paper and the movies are written in well under a second each
(few frames, 20-40 dpi).  One test runs ``simulate --animate`` and ``animate RUN_DIR`` end
to end on the compiled loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from PIL import Image

from sheetsteer.cli import main
from sheetsteer.scenario import ConfigError, on_the_fly_scenario, paper_scenario
from sheetsteer.viz import frames as F
from sheetsteer.viz.movie import _Picture, write_movie
from sheetsteer.viz.track import SheetSpan, Track

L, W = 297.0, 210.0  # the default sheet [mm]
B = 50.0  # the default half spacing of the nips [mm]


def hand_corners(x, y, phi):
    """The corners worked out on paper: centre + R(phi) (+-L/2, +-W/2), in sheet_corners'
    order (tail-right, lead-right, lead-left, tail-left)."""
    c, s = math.cos(phi), math.sin(phi)
    out = []
    for u, v in ((-L / 2, -W / 2), (L / 2, -W / 2), (L / 2, W / 2), (-L / 2, W / 2)):
        out.append((x + c * u - s * v, y + s * u + c * v))
    return np.array(out)


def span(sc=None, t=(0.0, 0.1, 0.2), pose=None, steer=None, mode=None, **kw):
    t = np.asarray(t, dtype=float)
    n = len(t)
    pose = np.array([[-130.0, 5.0, math.radians(2.0)]] * n) if pose is None else np.asarray(pose)
    steer = np.zeros((n, 2)) if steer is None else np.asarray(steer, dtype=float)
    mode = np.array(["q1"] * n) if mode is None else np.asarray(mode)
    return SheetSpan(sc or on_the_fly_scenario(500.0), t, pose, steer, mode, **kw)


# --- geometry against hand facts ---------------------------------------------------------------
def test_at_t0_the_sheets_corners_are_the_poses_hand_computed_corners():
    phi = math.radians(2.0)
    tr = Track((span(pose=[[-130.0, 5.0, phi], [-80.0, 4.0, 0.03], [-30.0, 1.0, 0.0]]),))
    f = F.frame_at(tr, 0.0)
    assert_allclose(f.sheets[0], hand_corners(-130.0, 5.0, phi), atol=1e-12)
    # the lead-right corner by hand: x + L/2 cos(phi) + W/2 sin(phi)
    assert f.sheets[0][1][0] == pytest.approx(-130.0 + 148.5 * math.cos(phi)
                                              + 105.0 * math.sin(phi), abs=1e-12)


def test_between_rows_the_pose_is_linear_and_a_jumps_later_row_wins():
    t = (0.0, 0.1, 0.1, 0.2)
    pose = [[0.0, 0.0, 0.0], [10.0, 2.0, 0.0], [10.0, 2.0, 0.0], [20.0, 2.0, 0.0]]
    steer = [[0.0, 0.0], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0]]  # a reset at t = 0.1 zeroes it
    tr = Track((span(t=t, pose=pose, steer=steer, mode=["q1", "q1", "q4", "q4"]),))
    f = F.frame_at(tr, 0.05)
    assert_allclose(f.poses[0], [5.0, 1.0, 0.0], atol=1e-12)
    assert_allclose(f.steer_rad, [0.05, 0.1], atol=1e-12)
    f = F.frame_at(tr, 0.1)
    assert f.mode == "q4" and f.steer_rad.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("phi1_deg, phi2_deg", [(0.0, 0.0), (12.0, -7.5), (-30.0, 25.0)])
def test_a_wheel_at_steering_angle_phi_is_drawn_at_that_angle(phi1_deg, phi2_deg):
    steer = np.radians([[phi1_deg, phi2_deg]] * 3)
    tr = Track((span(steer=steer),))
    f = F.frame_at(tr, 0.1)
    pic = _Picture(tr, dpi=20)
    try:
        pic.draw(0.1)
        for k, (phi_deg, y) in enumerate(((phi1_deg, B), (phi2_deg, -B))):
            for seg in (f.wheels[k], np.column_stack(pic.wheels[k].get_data())):
                (x0, y0), (x1, y1) = seg
                assert math.degrees(math.atan2(y1 - y0, x1 - x0)) == pytest.approx(phi_deg,
                                                                                   abs=1e-9)
                assert_allclose(seg.mean(axis=0), [0.0, y], atol=1e-12)  # through (0, +-b)
                assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(2 * F.WHEEL_HALF_MM)
        # the drawn sheet is the frame's outline
        assert_allclose(pic.sheets[0].get_xy()[:4], f.sheets[0], atol=1e-9)
    finally:
        import matplotlib.pyplot as plt

        plt.close(pic.fig)


def test_a_trains_sheet_moves_rigidly_with_the_feeder_and_the_transfer_nip():
    pose = [[-100.0, 0.3, 0.002], [-50.0, 0.1, 0.0], [0.0, 0.0, 0.0]]
    s = span(pose=pose, t=(1.0, 1.1, 1.2), speed_mm_s=500.0, sheet=4, ready_s=1.25)
    tr = Track((s,), 150.0, 280.0)
    before, after = F.frame_at(tr, 0.9), F.frame_at(tr, 1.3)
    assert_allclose(before.poses[0], [-150.0, 0.3, 0.002], atol=1e-12)  # 0.1 s x 500 mm/s
    assert_allclose(after.poses[0], [50.0, 0.0, 0.0], atol=1e-12)
    assert (before.stages, F.frame_at(tr, 1.1).stages, after.stages) == (
        ("feeder",), ("steered",), ("transfer",))
    assert (before.nips, F.frame_at(tr, 1.1).nips, F.frame_at(tr, 1.22).nips,
            after.nips) == ("ready", "steering", "open", "ready")
    assert F.frame_at(tr, 1.1).sheet == 4 and before.mode is None


def test_a_single_runs_sheet_is_shown_only_within_its_run():
    tr = Track((span(t=(0.0, 0.2)),), t1_s=0.5)
    assert F.frame_at(tr, 0.3).sheets == (None,)


def test_the_edge_sensors_read_the_hand_computed_crossing_and_the_runs_flags():
    sc = on_the_fly_scenario(500.0, sensing="edges", control_rate_hz=2000.0)
    x, y, phi = -130.0, 5.0, math.radians(2.0)
    seen = np.array([[True, False, True], [False, True, False]])
    s = span(sc, pose=[[x, y, phi]] * 3, sample_t=np.array([0.0, 0.1]), seen=seen,
             estimate=np.array([[x, y, phi], [x + 1.0, y, phi]]))
    tr = Track((s,))
    f = F.frame_at(tr, 0.05)
    side1 = f.sensors[0]
    xs = sc.sensing.side_sensor_x1_mm
    # Y = y + tan(phi) (x_s - x) - (W/2) / cos(phi), the side edge at the line x = x_s
    assert side1.value_mm == pytest.approx(y + math.tan(phi) * (xs - x) - 105.0 / math.cos(phi),
                                           abs=1e-9)
    assert_allclose(side1.crossing, [xs, side1.value_mm])
    assert [v.read for v in f.sensors] == [True, False, True]
    assert [v.read for v in F.frame_at(tr, 0.15).sensors] == [False, True, False]
    assert_allclose(F.frame_at(tr, 0.15).estimate, hand_corners(x + 1.0, y, phi), atol=1e-9)


def test_frame_times_play_the_clock_at_the_speed_and_stop_at_frames():
    tr = Track((span(t=(0.0, 0.3)),))
    assert_allclose(F.frame_times(tr, fps=10, speed=1.0), [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    assert len(F.frame_times(tr, fps=20, speed=0.1)) == 61  # 0.3 s at 0.1x, 20 fps
    assert len(F.frame_times(tr, fps=20, speed=0.1, frames=7)) == 7


def test_without_speed_the_whole_run_plays_in_ten_seconds():
    import argparse

    from sheetsteer.cli.animate import DEFAULT_MOVIE_S, playback_speed

    tr = Track((span(t=(0.0, 0.3)),))
    speed = playback_speed(tr, argparse.Namespace(speed=None))
    assert DEFAULT_MOVIE_S == 10.0 and speed == pytest.approx(0.03)
    assert len(F.frame_times(tr, fps=20, speed=speed)) == 201  # 10 s at 20 fps, both ends
    assert playback_speed(tr, argparse.Namespace(speed=2.0)) == 2.0


@pytest.mark.parametrize("kw, name", [({"fps": 0}, "--fps"), ({"fps": -3}, "--fps"),
                                      ({"speed": math.nan}, "--speed"),
                                      ({"frames": 0}, "--frames")])
def test_frame_times_refuse_bad_playback(kw, name):
    tr = Track((span(),))
    with pytest.raises(ConfigError, match=name):
        F.frame_times(tr, **{"fps": 10, "speed": 1.0, **kw})


# --- the writer ---------------------------------------------------------------------------------
def rest_track():
    t = np.linspace(0.0, 0.3, 7)
    pose = np.column_stack([-5.0 + 10 * t, 2.0 - 5 * t, np.radians(1.0 - 3 * t)])
    steer = np.column_stack([np.radians(10 * t), np.radians(-10 * t)])
    return Track((span(paper_scenario(), t=t, pose=pose, steer=steer,
                       mode=["q3"] * 3 + ["q1"] * 4),))


def test_the_gif_holds_the_requested_frames_at_the_requested_rate(tmp_path):
    out = tmp_path / "run.gif"
    n = write_movie(rest_track(), out, fps=10, speed=1.0, dpi=20)
    with Image.open(out) as im:
        assert (im.format, im.n_frames) == ("GIF", 4) and n == 4  # 0.3 s at 10 fps, 1x
        assert im.info["duration"] == 100  # ms per frame at 10 fps
        assert im.size == (160, 108)  # 8 x 5.4 in at 20 dpi
    n = write_movie(rest_track(), out, fps=20, speed=0.1, frames=3, dpi=20)
    with Image.open(out) as im:
        assert im.n_frames == 3 == n
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]


def test_an_interrupt_from_a_frame_leaves_no_file(tmp_path):
    calls = []

    def check():
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt

    out = tmp_path / "movie.gif"
    with pytest.raises(KeyboardInterrupt):
        write_movie(rest_track(), out, fps=10, speed=0.1, dpi=20, check=check)
    assert list(tmp_path.iterdir()) == []
    out.write_bytes(b"an earlier movie")  # one already there is left as it was
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        write_movie(rest_track(), out, fps=10, speed=0.1, dpi=20, check=check)
    assert [p.name for p in tmp_path.iterdir()] == ["movie.gif"]
    assert out.read_bytes() == b"an earlier movie"


def test_an_mp4_without_ffmpeg_names_the_missing_tool(tmp_path, monkeypatch):
    from matplotlib import animation

    from sheetsteer.deps import MissingDependency

    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    with pytest.raises(MissingDependency, match="ffmpeg"):
        write_movie(rest_track(), tmp_path / "x.mp4", fps=10, speed=1.0, dpi=20)
    assert list(tmp_path.iterdir()) == []


# --- the command line's bad input ------------------------------------------------------------
def exit_code(argv):
    """``sheetsteer argv``'s exit code (argparse's refusals exit through SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.fixture
def run_dir(tmp_path):
    """A minimal folder as ``simulate --out`` writes it (rest to rest, three rows)."""
    import json

    d = tmp_path / "run"
    d.mkdir()
    sc = paper_scenario(t_end_s=0.2)
    (d / "summary.json").write_text(json.dumps({"params": sc.flat()}))
    head = "t_s,mode,x_mm,y_mm,phi_deg,theta1_dot_rad_s,theta2_dot_rad_s,phi1_deg,phi2_deg\n"
    rows = ["0,q3,-20,10,4,0,0,0,0", "0.1,q1,-10,5,2,1,1,3,-2", "0.2,q4,0,0,0,0,0,0,0"]
    (d / "trajectory.csv").write_text(head + "\n".join(rows) + "\n")
    return d


@pytest.mark.parametrize("argv, words", [
    (["--fps=0"], "--fps must be a finite number > 0"),
    (["--fps", "-3"], "--fps must be a finite number > 0"),
    (["--fps", "inf"], "--fps"),
    (["--speed", "0"], "--speed must be"),
    (["--frames", "0"], "--frames must be an integer >= 1"),
    (["--dpi", "1"], "--dpi"),
    (["--out", "x.txt"], "--out must name a .gif or .mp4 file"),
    (["--out", ""], "--out must name"),
    (["--sheets", "0:2"], "--sheets is for a train"),
    (["--y0", "3"], "give RUN_DIR or the scenario options (--y0)"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(run_dir, tmp_path, monkeypatch,
                                                          capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    assert exit_code(["animate", str(run_dir), *argv]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_missing_or_foreign_run_dir_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", "no-such-run"]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["animate", "empty"]) == 2
    assert "no summary.json" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


def test_animate_reads_a_run_folder_and_writes_the_gif(run_dir, tmp_path, monkeypatch, capsys):
    from sheetsteer.viz.track import track_of_folder

    tr = track_of_folder(run_dir)
    f = F.frame_at(tr, 0.0)
    assert_allclose(f.sheets[0], hand_corners(-20.0, 10.0, math.radians(4.0)), atol=1e-9)
    assert f.mode == "q3" and tr.transfer_nip_mm is None  # from rest: no transfer nip
    assert_allclose(np.degrees(F.frame_at(tr, 0.1).steer_rad), [3.0, -2.0], atol=1e-9)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "sub" / "m.gif"
    assert main(["animate", str(run_dir), "--out", str(out), "--fps", "10", "--speed", "1",
                 "--dpi", "20", "--quiet"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 3  # 0.2 s at 1x, 10 fps
    assert "wrote" in capsys.readouterr().out


def test_simulate_animate_and_animate_run_dir_end_to_end(tmp_path, monkeypatch):
    """On the fly with edge sensing on the compiled loop: the movie of the run, and the run's
    folder read back gives the start the scenario states (x0 = -130 mm, y0, phi0)."""
    from sheetsteer.viz.track import track_of_folder

    monkeypatch.chdir(tmp_path)
    argv = ["simulate", "--process-speed", "500", "--y0", "5", "--phi0", "2", "--rate", "2000",
            "--sensing", "edges", "--t-end", "0.05", "--out", "run", "--no-figures", "--quiet",
            "--animate", "sim.gif", "--speed", "0.1", "--fps", "10", "--dpi", "20"]
    assert main(argv) == 0
    with Image.open(tmp_path / "sim.gif") as im:
        assert im.n_frames == 6  # 0.05 s at 0.1x and 10 fps
    tr = track_of_folder(tmp_path / "run")
    assert tr.edges and tr.spans[0].seen is not None and tr.transfer_nip_mm == 280.0
    assert_allclose(F.frame_at(tr, 0.0).sheets[0], hand_corners(-130.0, 5.0, math.radians(2)),
                    atol=1e-9)
    assert main(["animate", "run", "--out", "again.gif", "--frames", "2", "--dpi", "20",
                 "--quiet"]) == 0
    with Image.open(tmp_path / "again.gif") as im:
        assert im.n_frames == 2


def test_a_trains_sheets_keep_the_trains_clock_and_path():
    """Sheets 1 and 2 of a train at 80 ppm and 500 mm/s: sheet k's window starts when its tail
    leaves the feeder nip (tail at -150 mm) and ends at its scheduled arrival at the transfer
    nip, k p / v + 280 / v with p = 60 v / ppm = 375 mm; its feeder errors are the train's."""
    from sheetsteer.studies.train_path import feeder_draw, train_params
    from sheetsteer.viz.track import track_of_train

    train = train_params(ppm=80.0)
    tr = track_of_train(train, {"process_speed_mm_s": 500.0, "control_rate_hz": 2000.0}, 7,
                        range(1, 3))
    assert [s.sheet for s in tr.spans] == [1, 2]
    for s in tr.spans:
        k = s.sheet
        assert s.t_end == pytest.approx(k * 375.0 / 500.0 + 280.0 / 500.0, abs=1e-12)
        assert s.pose[0][0] - L / 2 == pytest.approx(-150.0, abs=1e-9)
        draw = feeder_draw(train, 7, k)
        assert s.pose[0][1] == pytest.approx(draw["y0_mm"], abs=1e-12)
        assert s.t_start == pytest.approx(s.t_end - (133.0 + draw["timing_error_mm"]) / 500.0,
                                          abs=1e-12)  # the 133 mm window plus the lead
        assert s.t_end <= s.ready_s < math.inf  # ready at once: the window ends registered
    assert tr.start_s == pytest.approx(375.0 / 500.0 - 150.0 / 500.0)  # lead due at the feeder
    between = F.frame_at(tr, 0.5 * (tr.spans[0].ready_s + tr.spans[1].t_start))
    assert between.nips == "ready" and between.mode is None
    with pytest.raises(ConfigError, match="--sheets"):
        track_of_train(train, {"process_speed_mm_s": 500.0}, 0, range(3, 3))


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--animate", "x.txt", "--out", "run"], "--out must name a .gif or .mp4"),
    (["simulate", "--animate", "x.gif", "--fps", "0", "--out", "run"], "--fps must be"),
    (["train", "--max-ppm", "60:70", "--animate", "t.gif", "--out", "tp"],
     "--animate draws one train"),
    (["train", "--ppm", "80", "--sheets", "2", "--animate", "t.mp4", "--out", "tp"], "ffmpeg"),
])
def test_animate_on_simulate_and_train_is_checked_before_any_work(tmp_path, monkeypatch, capsys,
                                                                  argv, words):
    from matplotlib import animation

    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    monkeypatch.chdir(tmp_path)
    assert exit_code(argv) in (2, 3)
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
