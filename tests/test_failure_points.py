"""experiments/failure_points.py: where a policy loses a clip, and what the reference does there."""

import json

import numpy as np
import pytest

from experiments import failure_points as fp


def _walk(speeds, fps=30.0, yaw_rate=0.0):
    """A pelvis walking along its heading at the given per-frame speeds (m/s), turning at yaw_rate rad/s."""
    T = len(speeds)
    yaw = yaw_rate * np.arange(T) / fps
    pos = np.zeros((T, 3, 3))
    step = np.stack([np.cos(yaw), np.sin(yaw)], -1) * np.asarray(speeds)[:, None] / fps
    pos[:, :, :2] = np.cumsum(step, 0)[:, None, :]
    pos[:, :, 2] = [0.9, 0.5, 0.05]  # pelvis, knee, foot
    rot = np.zeros((T, 3, 3, 3))
    c, s = np.cos(yaw), np.sin(yaw)
    rot[:, :, 0, 0], rot[:, :, 0, 1], rot[:, :, 1, 0], rot[:, :, 1, 1], rot[:, :, 2, 2] = (
        c[:, None], -s[:, None], s[:, None], c[:, None], 1.0)  # fmt: skip
    return pos, rot


def test_features_of_a_straight_walk_a_stop_and_a_turn():
    f = fp.reference_features(*_walk(np.full(90, 1.2)), fps=30.0)
    assert np.allclose(f["speed_m_s"][10:-10], 1.2, atol=1e-6)
    assert np.all(f["accel_m_s2"][10:-10] < 1e-6) and np.all(f["turn_deg_s"] < 1e-6)
    assert np.allclose(f["low_body_m"], 0.05)
    stop = fp.reference_features(*_walk(np.r_[np.full(45, 1.0), np.zeros(45)]), fps=30.0)
    assert stop["speed_m_s"][80] < 1e-6 and stop["speed_m_s"][10] > 0.99
    assert stop["accel_m_s2"][45] > 1.0 > stop["accel_m_s2"][80]  # slowing down shows, standing does not
    turn = fp.reference_features(*_walk(np.full(90, 1.0), yaw_rate=np.radians(90)), fps=30.0)
    assert np.allclose(turn["turn_deg_s"][10:-10], 90.0, atol=0.5)
    assert np.allclose(turn["speed_m_s"][10:-10], 1.0, atol=0.02)  # smoothing a turning velocity shortens it a little
    with pytest.raises(ValueError, match="at least 2 frames"):
        fp.reference_features(np.zeros((1, 3, 3)), np.zeros((1, 3, 3, 3)), 30.0)


def test_failure_frames_and_hot_spots():
    dist = np.zeros((3, 10))
    dist[0, 4:] = 0.6  # start 0 fails at step 4: clip frame 0 + 4 + 1
    dist[2, 0] = 0.51  # start 20 fails on its first step
    assert fp.failure_frames(dist, [0, 10, 20]).tolist() == [5, -1, 21]
    spots = fp.hot_spots(np.array([5, -1, 21, 25, 40, 33, 100]), gap=10)
    assert spots[0] == {"first": 21, "last": 40, "starts": 4}
    assert {"first": 5, "last": 5, "starts": 1} in spots and len(spots) == 3
    assert fp.hot_spots(np.array([-1, -1])) == []


def test_window_stat_takes_the_extreme_of_the_second_before():
    x = np.array([5.0, 1.0, 3.0, 4.0, 2.0])
    assert fp.window_stat(x, np.array([0, 2, 4]), 2, low=True).tolist() == [5.0, 1.0, 2.0]
    assert fp.window_stat(x, np.array([0, 2, 4]), 3, low=False).tolist() == [5.0, 5.0, 4.0]


def test_enrichment_tells_failures_at_stops_from_failures_anywhere():
    rng = np.random.default_rng(0)
    speeds = np.tile(np.r_[np.full(60, 1.0), np.linspace(1, 0, 15), np.zeros(15), np.linspace(0, 1, 15)], 4)
    feats = fp.reference_features(*_walk(speeds), fps=30.0)
    stops = np.nonzero(speeds == 0)[0]
    at_stops = fp.enrichment([(feats, stops[::15] + 3)], 30)["speed_m_s"]
    anywhere = fp.enrichment([(feats, rng.integers(0, len(speeds), 400))], 30)["speed_m_s"]
    assert at_stops["failures"] == len(stops[::15]) and at_stops["at_failure_median"] < 0.01
    assert at_stops["mean_rank"] < 0.2 and at_stops["share_in_extreme_fifth"] > 0.5
    assert 0.4 < anywhere["mean_rank"] < 0.6 and anywhere["share_in_extreme_fifth"] < 0.4
    none = fp.enrichment([(feats, np.array([-1, -1]))], 30)["turn_deg_s"]
    assert none["failures"] == 0 and none["mean_rank"] is None


def test_bad_arguments_are_clear_errors(capsys):
    assert fp.main(["--stride", "0", "--out", "/nonexistent/x.json"]) == 2
    assert "--stride must be >= 1" in capsys.readouterr().err


def _result(held, stride=30, window=150):
    return {"stride_frames": stride, "window_frames": window,
            "splits": {"heldout": {"clips": [{"clip": "walk", "starts": [0, 30, 60, 90][: len(held)],
                                              "frames_held": list(held)}]}}}  # fmt: skip


def test_sign_test_and_the_start_by_start_comparison(tmp_path, capsys):
    assert fp.sign_test(0, 0) == 1.0 and fp.sign_test(3, 3) == 1.0
    assert abs(fp.sign_test(10, 0) - 2 / 2**10) < 1e-12  # all ten one way
    assert fp.sign_test(66, 33) < 0.002 < fp.sign_test(55, 44)
    r = fp.compare(_result([10, 20, 30, 40]), _result([15, 20, 25, 60]))["heldout"]
    assert (r["longer"], r["shorter"], r["even"], r["starts"]) == (2, 1, 1, 4)
    assert r["frames_held_ratio"] == 120 / 100 and r["candidate_mean_frames_held"] == 30.0
    with pytest.raises(ValueError, match="stride_frames"):
        fp.compare(_result([1, 2]), _result([1, 2], stride=15))
    with pytest.raises(ValueError, match="different clips or frames"):
        fp.compare(_result([1, 2, 3]), _result([1, 2]))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(_result([10, 20])))
    b.write_text(json.dumps(_result([12, 30])))
    assert fp.main(["--compare", str(a), str(b), "--out", str(tmp_path / "c.json")]) == 0
    assert "holds 2 longer, 0 shorter" in capsys.readouterr().out
    assert json.loads((tmp_path / "c.json").read_text())["splits"]["heldout"]["longer"] == 2
    assert fp.main(["--compare", str(a), str(tmp_path / "missing.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_trend_sorts_checkpoints_by_steps_and_draws_them(tmp_path, capsys):
    def res(steps, held, stride=30):
        r = _result(held, stride=stride)
        r["policy_env_steps"] = steps
        r["splits"]["heldout"].update(starts=len(held), starts_failing=1, mean_frames_held=float(np.mean(held)))
        return r

    rows = fp.trend([("b", res(200e6, [20, 40])), ("a", res(100e6, [10, 20]))])
    assert [r["name"] for r in rows] == ["a", "b"] and rows[1]["splits"]["heldout"]["mean_frames_held"] == 30.0
    with pytest.raises(ValueError, match="stride_frames"):
        fp.trend([("a", res(1, [1])), ("b", res(2, [1], stride=15))])
    no_steps = res(1, [1])
    no_steps["policy_env_steps"] = None
    with pytest.raises(ValueError, match="no env steps"):
        fp.trend([("a", no_steps)])
    paths = []
    for i, r in enumerate([res(300e6, [30]), res(100e6, [10])]):
        paths.append(tmp_path / f"r{i}.json")
        paths[-1].write_text(json.dumps(r))
    out = tmp_path / "trend.json"
    assert fp.main(["--trend", *map(str, paths), "--out", str(out)]) == 0
    got = json.loads(out.read_text())
    assert [r["policy_env_steps"] for r in got["rows"]] == [100_000_000, 300_000_000]
    assert (tmp_path / "trend.png").stat().st_size > 1000
    assert "100.0 M" in capsys.readouterr().out


def test_files_that_are_not_results_are_clear_errors(tmp_path, capsys):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"stride_frames": 30, "window_frames": 150, "splits": {"heldout": {"overall": {}}}}))
    good = tmp_path / "good.json"
    good.write_text(json.dumps(_result([1, 2])))
    assert fp.main(["--compare", str(good), str(other)]) == 2
    assert "not failure_points results" in capsys.readouterr().err
    (tmp_path / "list.json").write_text("[1, 2]")
    assert fp.main(["--trend", str(tmp_path / "list.json")]) == 2
    assert "as a failure_points result" in capsys.readouterr().err
