"""experiments/demo_failures.py: per-frame failure shares of the demo captures of judge folders."""

import json

import numpy as np

from experiments import demo_failures as df


def _capture(root, folder, kind, seed, success, pace=1.0, up="z"):  # infer writes up_axis "z"
    d = root / folder / f"{kind}_s{seed}"
    d.mkdir(parents=True)
    joints = np.zeros((len(success), 24, 3))
    joints[:, 0, 0] = np.arange(len(success)) * pace / 30.0  # the pelvis walks along x at `pace` m/s
    np.savez(d / "motion.npz", success=np.array(success, bool), joints=joints, fps=np.float64(30.0),
             up_axis=np.str_(up))


def test_counts_pool_the_seeds_of_several_folders(tmp_path, capsys):
    _capture(tmp_path, "j", "calib", 0, [1, 0, 1, 1, 0, 0])  # 3 failed frames, 2 runs (1 in frames 0-1)
    _capture(tmp_path, "f", "calib", 4, [0, 1, 1, 1, 1, 1])  # 1 failed frame, 1 run
    _capture(tmp_path, "j", "demo", 0, [1, 1, 1, 1, 1, 1])
    s = df.load_success([str(tmp_path / "j"), str(tmp_path / "f")], "calib")
    r = df.summarise(s, window=2, share=0.4)
    assert r["captures"] == 2 and r["failed_frames_per_capture"] == 2.0
    assert r["failed_in_first_window"] == 1.0 and r["failed_after_first_window"] == 1.0
    assert r["failure_runs_per_capture"] == 1.5
    assert r["frames_failing_often"] == {0: 0.5, 1: 0.5, 4: 0.5, 5: 0.5}
    out = tmp_path / "o.json"
    assert df.main([f"p={tmp_path / 'j'},{tmp_path / 'f'}", "--window", "2", "--out", str(out)]) == 0
    got = json.loads(out.read_text())["policies"]["p"]
    assert got["calib"]["captures"] == 2 and got["demo"]["failed_frames_per_capture"] == 0.0


def test_clips_of_different_lengths_or_empty_folders_are_clear_errors(tmp_path, capsys):
    _capture(tmp_path, "a", "calib", 0, [1, 0, 1])
    _capture(tmp_path, "a", "calib", 1, [1, 0])
    assert df.main([f"p={tmp_path / 'a'}"]) == 2
    assert "different lengths" in capsys.readouterr().err
    (tmp_path / "e").mkdir()
    assert df.main([f"p={tmp_path / 'e'}"]) == 2
    assert "no demo_sN/ or calib_sN/" in capsys.readouterr().err
    assert df.main(["nameonly"]) == 2


def test_pelvis_pace_leaves_out_the_reset_jumps():
    success = np.array([[1, 1, 1, 0, 1, 1, 1]], bool)
    speed = np.array([[2.0, 2.0, 9.0, 9.0, 1.0, 1.0]])  # steps 2-3 touch the failed frame 3: left out
    r = df.pelvis_pace(success, speed, start=2)
    assert r["pelvis_speed_start_m_s"] == 2.0 and r["pelvis_speed_after_m_s"] == 1.0


def test_cli_reports_the_pace_from_the_joints(tmp_path):
    _capture(tmp_path, "j", "calib", 0, [1] * 40, pace=1.5)
    out = tmp_path / "o.json"
    assert df.main([f"p={tmp_path / 'j'}", "--out", str(out)]) == 0
    r = json.loads(out.read_text())["policies"]["p"]["calib"]
    assert abs(r["pelvis_speed_start_m_s"] - 1.5) < 1e-9 and abs(r["pelvis_speed_after_m_s"] - 1.5) < 1e-9


def test_a_capture_with_another_up_axis_is_refused(tmp_path, capsys):
    _capture(tmp_path, "y", "calib", 0, [1] * 5, up="y")
    assert df.main([f"p={tmp_path / 'y'}"]) == 2
    assert "not Z" in capsys.readouterr().err
