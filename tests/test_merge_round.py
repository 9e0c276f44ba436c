"""Merging a GPU round's per-call checkpoint JSONs into the training state's metadata (json only)."""

import json

import pytest

from experiments.gpu import merge_round as mr


def _call(steps, wall=480.0):
    h = [{"step": s, "episode/length": 80.0} for s in steps]
    return {"config": {"lr": 1}, "total_env_steps": steps[-1], "wall_s": wall, "device": "cuda:0", "history": h}


def test_histories_join_in_order_and_earlier_rounds_stay():
    base = {"history": [{"step": 10}], "total_env_steps": 10, "gpu_rounds_a": [1], "note": "old", "config": {"lr": 0}}
    calls = [_call([12, 14]), _call([16, 18, 20], wall=491.06)]
    out = mr.merge_round(base, calls, "gpu_rounds_b", timeouts=[530, 570], notes=["cold", ""],
                         extra={"note": "new"})  # fmt: skip
    assert [h["step"] for h in out["history"]] == [10, 12, 14, 16, 18, 20]
    assert out["total_env_steps"] == 20 and out["config"] == {"lr": 1}  # the last call's own fields
    assert out["gpu_rounds_a"] == [1] and out["note"] == "new"
    assert out["gpu_rounds_b"] == [
        dict(total_env_steps_after=14, wall_s=480.0, device="cuda:0", history_points=2, timeout_s=530, note="cold"),
        dict(total_env_steps_after=20, wall_s=491.1, device="cuda:0", history_points=3, timeout_s=570),
    ]
    assert base["history"] == [{"step": 10}] and "gpu_rounds_b" not in base  # inputs left alone


@pytest.mark.parametrize("calls, key, msg", [
    ([_call([12, 14]), _call([12, 14])], "gpu_rounds_b", "out of order or repeated"),
    ([_call([8, 9])], "gpu_rounds_b", "not after 10"),
    ([_call([12])], "gpu_rounds_a", "already has"),
    ([{"total_env_steps": 12, "wall_s": 1.0, "history": []}], "gpu_rounds_b", "no history"),
    ([], "gpu_rounds_b", "no call JSONs"),
    ([{**_call([12, 14]), "total_env_steps": 13}], "gpu_rounds_b", "< its last step"),
])  # fmt: skip
def test_bad_rounds_are_refused(calls, key, msg):
    base = {"history": [{"step": 10}], "gpu_rounds_a": []}
    with pytest.raises(mr.MergeError, match=msg):
        mr.merge_round(base, calls, key)


def test_cli_writes_the_merge_and_reports_user_mistakes(tmp_path, capsys):
    (tmp_path / "base.json").write_text(json.dumps({"history": [{"step": 10}]}))
    for i, steps in enumerate(([12, 14], [16])):
        (tmp_path / f"c{i}.json").write_text(json.dumps(_call(steps)))
    calls = [str(tmp_path / "c0.json"), str(tmp_path / "c1.json")]
    args = ["--base", str(tmp_path / "base.json"), "--calls", *calls, "--key", "gpu_rounds_x",
            "--timeouts", "530,570", "--set", "note=judged", "--out", str(tmp_path / "o.json")]  # fmt: skip
    assert mr.main(args) == 0
    out = json.loads((tmp_path / "o.json").read_text())
    assert out["total_env_steps"] == 16 and out["note"] == "judged" and len(out["gpu_rounds_x"]) == 2
    assert mr.main(args[:-1] + [str(tmp_path / "o2.json"), "--timeouts", "530"]) == 2  # 1 timeout, 2 calls
    assert "1 timeouts for 2 calls" in capsys.readouterr().err
    assert mr.main(["--base", str(tmp_path / "missing.json")] + args[2:]) == 2
