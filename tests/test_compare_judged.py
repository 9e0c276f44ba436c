"""The judge-folder comparison reads only the files judge_candidate.sh writes (no physics, no jax)."""

import json

import pytest

from experiments import compare_judged as cj


def _folder(root, name, frames, mpjpe_by_seed, demo_success, clips=()):
    d = root / name
    d.mkdir()
    o = {"success_rate": 0.125, "mean_frames_before_failure": frames, "mean_body_error_mm": 128.0}
    rows = [{"clip": c, "frames_before_failure": f, "mean_body_error_mm": e} for c, f, e in clips]
    split = {"overall": o, "clips": rows}
    (d / "policy_eval_mujoco_c_speed1.json").write_text(json.dumps({"splits": {"heldout_clean": split}}))
    for s, m in mpjpe_by_seed.items():
        sim = {"mpjpe_mm": m, "pa_mpjpe_mm": 67.0, "success_frames": 0.93}
        (d / f"capture_s{s}.json").write_text(json.dumps({"modes": {"full": {"overall": {"sim": sim, "kin": {}}}}}))
    (d / "calib_s0").mkdir()
    (d / "calib_s0" / "summary.json").write_text(json.dumps({"quality": {"success_share": demo_success}}))
    return str(d)


def test_ratios_seed_by_seed(tmp_path):
    a = _folder(tmp_path, "a", 50.0, {0: 100.0, 1: 110.0, 2: 120.0}, 0.9)
    b = _folder(tmp_path, "b", 60.0, {0: 90.0, 1: 121.0, 3: 1.0}, 0.95)  # seed 3 has no partner: left out
    res = cj.compare(cj.read_judged(a), cj.read_judged(b))
    m = res["capture"]["mpjpe_mm"]
    assert m["seeds"] == ["0", "1"] and m["b_lower_on"] == 1
    assert m["ratio_mean"] == pytest.approx((0.9 + 1.1) / 2)
    assert res["capture"]["success_frames"]["higher_is_better"] is True
    t = res["tracking"]["heldout_clean@1x"]["mean_frames_before_failure"]
    assert t["ratio"] == pytest.approx(1.2) and t["higher_is_better"]
    assert res["calib"]["success_share"]["ratio_mean"] == pytest.approx(0.95 / 0.9)
    assert res["demo"] == {}


def test_cli_writes_json_and_rejects_bad_folders(tmp_path, capsys):
    a = _folder(tmp_path, "a", 50.0, {0: 100.0}, 0.9)
    b = _folder(tmp_path, "b", 55.0, {0: 95.0}, 0.9)
    t = tmp_path / "a" / "policy_eval_mujoco_c_speed1.json"  # the baseline held no clip to the end
    t.write_text(t.read_text().replace('"success_rate": 0.125', '"success_rate": 0.0'))
    out = tmp_path / "ab.json"
    assert cj.main([a, b, "--names", "shipped,candidate", "--out", str(out)]) == 0

    def strict(name):
        raise ValueError(f"{name} in the JSON")

    doc = json.loads(out.read_text(), parse_constant=strict)  # strict JSON: no NaN for the ratio to zero
    assert doc["b"]["name"] == "candidate" and doc["comparison"]["capture"]["mpjpe_mm"]["ratio_mean"] == 0.95
    assert doc["comparison"]["tracking"]["heldout_clean@1x"]["success_rate"] == {
        "a": 0.0, "b": 0.125, "ratio": None, "higher_is_better": True}  # fmt: skip
    (tmp_path / "empty").mkdir()
    assert cj.main([a, str(tmp_path / "empty")]) == 2
    assert cj.main([a, str(tmp_path / "missing")]) == 2
    assert cj.main([a, b, "--names", "one"]) == 2
    assert "error:" in capsys.readouterr().err


def test_tracking_is_also_paired_clip_by_clip(tmp_path):
    # B's mean error is worse only through one clip: the paired counts show the rest
    clips_a = [("walk", 60, 100.0), ("jog", 20, 140.0), ("zombie", 51, 60.0), ("dance", 24, 190.0)]
    clips_b = [("walk", 70, 90.0), ("jog", 20, 130.0), ("zombie", 51, 140.0), ("spin", 5, 1.0)]
    a = _folder(tmp_path, "a", 50.0, {0: 100.0}, 0.9, clips=clips_a)
    b = _folder(tmp_path, "b", 52.0, {0: 100.0}, 0.9, clips=clips_b)
    res = cj.compare(cj.read_judged(a), cj.read_judged(b))
    c = res["tracking_clips"]["heldout_clean@1x"]
    # "dance" and "spin" have no partner: three clips compared
    assert c == {"clips": 3, "b_longer": 1, "b_shorter": 0, "b_lower_error": 2,
                 "error_ratio_median": pytest.approx(130 / 140)}  # fmt: skip
    lines = []
    cj._print(res, ["a", "b"], log=lines.append)
    assert any("per clip: B holds longer on 1, shorter on 0 of 3; lower error on 2" in ln for ln in lines)


def test_failure_runs_count_each_run_of_failed_frames_once(tmp_path):
    import numpy as np

    def npz(name, success):
        p = tmp_path / name
        np.savez(p, success=np.array(success, bool), joints=np.zeros((len(success), 3)))
        return str(p)

    assert cj.failure_runs(npz("a.npz", [1, 0, 1, 1, 0, 0, 1, 0])) == 3
    assert cj.failure_runs(npz("b.npz", [0, 0, 1])) == 1
    assert cj.failure_runs(npz("c.npz", [1, 1])) == 0
    assert cj.failure_runs(str(tmp_path / "missing.npz")) is None
    # read beside a demo summary, compared seed by seed
    a = _folder(tmp_path, "fa", 50.0, {0: 100.0}, 0.9)
    b = _folder(tmp_path, "fb", 50.0, {0: 100.0}, 0.8)
    np.savez(tmp_path / "fa" / "calib_s0" / "motion.npz", success=np.array([1, 0, 1, 1], bool))
    np.savez(tmp_path / "fb" / "calib_s0" / "motion.npz", success=np.array([0, 1, 0, 1], bool))
    r = cj.compare(cj.read_judged(a), cj.read_judged(b))["calib"]["failure_runs"]
    assert (r["a_mean"], r["b_mean"], r["b_lower_on"]) == (1.0, 2.0, 0)
