"""experiments/hard_clip_gain.py: training clips grouped by the share the weighting policy lost."""

import json

from experiments import hard_clip_gain


def _ev(held):  # clip -> frames held of 100 (100: to the end)
    clips = [{"clip": c, "frames": 100, "success": h == 100, "frames_before_failure": h} for c, h in held.items()]
    return {"splits": {"train_clean": {"clips": clips},
                       "heldout_clean": {"clips": [{"clip": "h", "frames": 50, "success": False,
                                                    "frames_before_failure": held["a"] // 4}]}}}  # fmt: skip


def test_groups_follow_the_weighting_policy_not_the_judged_one(tmp_path, capsys):
    base = _ev({"a": 100, "b": 70, "c": 20, "d": 10})  # held, lost late (30 %), lost early (80 %, 90 %)
    later = _ev({"a": 60, "b": 100, "c": 40, "d": 30})
    t = hard_clip_gain.gain_table(base, {"base": base, "later": later})
    g = t["groups"]
    assert [g[k]["clips"] for k in hard_clip_gain.GROUPS] == [1, 1, 2]
    assert g["held (weight 1)"]["later"] == {"to_the_end": 0, "mean_frames_held": 60.0}
    assert g["lost late (< half lost)"]["later"]["to_the_end"] == 1
    assert g["lost early (>= half lost)"]["base"]["mean_frames_held"] == 15.0
    assert g["lost early (>= half lost)"]["later"]["mean_frames_held"] == 35.0
    assert t["heldout_clean_frames_held"]["h"] == {"frames": 50, "base": 25, "later": 15}
    for n, e in (("base", base), ("later", later)):
        (tmp_path / f"{n}.json").write_text(json.dumps(e))
    out = tmp_path / "gain.json"
    assert hard_clip_gain.main(["--weights-from", str(tmp_path / "base.json"), f"later={tmp_path / 'later.json'}",
                                "--out", str(out)]) == 0  # fmt: skip
    assert json.loads(out.read_text())["groups"]["held (weight 1)"]["later"]["mean_frames_held"] == 60.0


def test_a_missing_clip_or_a_bad_argument_is_a_clear_error(tmp_path, capsys):
    base = _ev({"a": 100, "b": 70, "c": 20, "d": 10})
    (tmp_path / "base.json").write_text(json.dumps(base))
    short = _ev({"a": 100, "b": 70, "c": 20, "d": 10})
    short["splits"]["train_clean"]["clips"].pop()
    (tmp_path / "short.json").write_text(json.dumps(short))
    assert hard_clip_gain.main(["--weights-from", str(tmp_path / "base.json"), f"s={tmp_path / 'short.json'}"]) == 2
    assert "no train_clean result" in capsys.readouterr().err
    assert hard_clip_gain.main(["--weights-from", str(tmp_path / "base.json"), "nonameorpath"]) == 2
    assert "NAME=PATH" in capsys.readouterr().err
