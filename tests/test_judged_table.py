"""The table of judged candidates reads compare_judged's JSONs (no physics, no jax)."""

import json

import pytest

from experiments import compare_judged as cj
from experiments import judged_table as jt


def _judge_folder(root, name, error, success, mpjpe_by_seed, sliding_by_seed):
    """The files judge_candidate.sh writes, with the figures the table reads."""
    d = root / name
    d.mkdir()
    splits = {}
    for split, clips in (("heldout_clean", 8), ("heldout_noisy", 8), ("train_clean", 55)):
        o = {"clips": clips, "success_rate": success, "mean_frames_before_failure": 50.0 + error / 10,
             "mean_body_error_mm": error}  # fmt: skip
        splits[split] = {"overall": o, "clips": []}
    (d / "policy_eval_mujoco_c_speed1.json").write_text(json.dumps({"splits": splits}))
    for s, m in mpjpe_by_seed.items():
        sim = {"mpjpe_mm": m}
        (d / f"capture_s{s}.json").write_text(json.dumps({"modes": {"full": {"overall": {"sim": sim}}}}))
    for s, v in sliding_by_seed.items():
        (d / f"calib_s{s}").mkdir()
        (d / f"calib_s{s}" / "summary.json").write_text(json.dumps({"quality": {"foot_sliding_mm": v}}))
    return str(d)


def test_rows_sorted_by_steps_with_the_baseline_and_ratios(tmp_path, capsys):
    res = tmp_path / "results"
    res.mkdir()
    shipped = _judge_folder(tmp_path, "shipped", 128.0, 0.125, {0: 100.0, 1: 110.0}, {0: 20.0, 1: 30.0})
    c300 = _judge_folder(tmp_path, "c300", 120.0, 0.25, {0: 90.0, 1: 121.0}, {0: 22.0, 1: 33.0})
    c250 = _judge_folder(tmp_path, "c250", 125.0, 0.125, {0: 100.0, 1: 110.0}, {0: 18.0, 1: 30.0})
    other = _judge_folder(tmp_path, "other", 130.0, 0.0, {0: 100.0}, {0: 20.0})
    again = _judge_folder(tmp_path, "shipped_again", 128.0, 0.125, {0: 100.0, 1: 110.0}, {0: 20.0, 1: 30.0})
    assert cj.main([shipped, c300, "--names", "shipped,c300", "--out", str(res / "policy_a_300.0M_judged.json")]) == 0
    assert cj.main([shipped, c250, "--names", "shipped,c250", "--out", str(res / "policy_b_250.0M_judged.json")]) == 0
    assert cj.main([other, c250, "--names", "other,c250", "--out", str(res / "policy_c_280.0M_judged.json")]) == 0
    # the shipped policy judged again in another folder, with the same figures: its candidate belongs in the table
    assert cj.main([again, c300, "--names", "shipped2,c200", "--out", str(res / "policy_d_200.0M_judged.json")]) == 0
    capsys.readouterr()

    table = jt.build(sorted(str(p) for p in res.glob("*_judged.json")))
    assert [r["candidate"] for r in table["rows"]] == ["c200", "c250", "c300"]  # by env steps, not by file name
    assert table["left_out"] == ["policy_c_280.0M_judged.json"]  # its ratios are to another policy
    # ... so it gets a table of its own, against its own baseline
    assert len(table["earlier"]) == 1 and table["earlier"][0]["baseline"]["name"] == "other"
    assert [r["candidate"] for r in table["earlier"][0]["rows"]] == ["c250"]
    assert table["earlier"][0]["baseline"]["heldout"]["clean"]["body_error_mm"] == 130.0
    b = table["baseline"]
    assert b["name"] == "shipped" and b["heldout"]["clean"]["body_error_mm"] == 128.0
    assert b["capture_mpjpe_mm"] == pytest.approx(105.0) and b["demo_calib_sliding_mm"] == pytest.approx(25.0)
    r300 = table["rows"][2]
    assert r300["env_steps_M"] == 300.0 and r300["heldout"]["noisy"]["success_rate"] == 0.25
    assert r300["capture_mpjpe"]["ratio_mean"] == pytest.approx((0.9 + 1.1) / 2)
    assert r300["capture_mpjpe"]["b_lower_on"] == 1
    assert r300["demo_calib_sliding"]["ratio_mean"] == pytest.approx(1.1)
    assert r300["demo_calib_sliding"]["b_lower_on"] == 0
    md = jt.markdown(table).splitlines()
    assert md[2].startswith("| shipped (baseline) |") and "1/8, 62.8, 128.0" in md[2]
    assert md[5] == "| c300 | 300.0 M | 2/8, 62.0, 120.0 | 2/8, 62.0, 120.0 | 62.0 | 1.000 (1/2) | 1.10 (0/2) |"

    out = tmp_path / "table.json"
    assert jt.main(["--glob", str(res / "*_judged.json"), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [r["candidate"] for r in doc["rows"]] == ["c200", "c250", "c300"]
    assert "against another baseline (other," in capsys.readouterr().out and len(doc["earlier"]) == 1


def test_clear_errors(tmp_path, capsys):
    assert jt.main(["--glob", str(tmp_path / "*.json")]) == 2  # nothing matched
    (tmp_path / "x_1.0M_judged.json").write_text(json.dumps({"what": "not a comparison"}))
    assert jt.main(["--glob", str(tmp_path / "*.json")]) == 2
    err = capsys.readouterr().err
    assert "no comparison files matched" in err and "not a compare_judged JSON" in err
