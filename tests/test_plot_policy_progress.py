"""The policy-progress picture reads only what the result files say (no physics, no jax)."""

import json

import pytest

from experiments import plot_policy_progress as ppp


def _eval(steps, clean_err, noisy_err, physics="mjx", grounded=True, frames=True):
    def overall(err):
        o = {"mean_body_error_mm": err, "success_rate": 0.0}
        if frames:
            o["mean_frames_before_failure"] = 40.0
        return {"overall": o}

    return {"policy_env_steps": steps, "physics": physics, "reference_ground_feet": grounded,
            "splits": {"heldout_clean": overall(clean_err), "heldout_noisy": overall(noisy_err)}}


def test_heldout_evaluations_filters_sorts_and_dedupes(tmp_path):
    files = {
        "policy_eval.json": _eval(30_000_000, 120.0, 130.0),
        "policy_eval_10.0M_steps.json": _eval(10_000_000, 160.0, 170.0, frames=False),
        "policy_eval_rerun.json": _eval(10_000_000, 999.0, 999.0),  # same steps: the first name wins
        "policy_eval_cpu_run9.json": _eval(20_000_000, 150.0, 155.0),  # a branch
        "policy_eval_mujoco_c_40.0M.json": _eval(40_000_000, 1.0, 1.0, physics="mujoco_c"),  # other engine
        "policy_eval_old.json": _eval(5_000_000, 1.0, 1.0, grounded=False),  # judged otherwise
        "policy_eval_pd_only.json": _eval(None, 190.0, 190.0),  # no policy, no steps
        "policy_eval_40.0M_speed1.25.json": {**_eval(40_000_000, 1.0, 1.0), "speed": 1.25},  # clips retimed
    }
    for name, d in files.items():
        (tmp_path / name).write_text(json.dumps(d))
    rows = ppp.heldout_evaluations(str(tmp_path))
    assert [r["steps_m"] for r in rows] == [10.0, 20.0, 30.0]
    assert rows[0]["file"] == "policy_eval_10.0M_steps.json" and rows[0]["clean"] == (None, 160.0)
    assert [r["branch"] for r in rows] == [False, True, False]
    assert rows[2]["noisy"] == (40.0, 130.0)


def test_training_history_in_mm_and_the_picture(tmp_path):
    meta = {"history": [
        {"step": 4_000_000, "episode/length": 50.0, "episode/mean_err": 5.0},
        {"step": 2_000_000, "episode/length": 40.0, "episode/mean_err": 6.0},
        {"step": 6_000_000, "episode/sps": 1.0},  # a row without episode figures is left out
    ]}
    h = ppp.training_history(meta)
    assert h["steps_m"] == [2.0, 4.0]
    assert h["err_mm"] == pytest.approx([150.0, 100.0])  # the sum over an episode / its length
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "policy_eval.json").write_text(json.dumps(_eval(4_000_000, 120.0, 130.0)))
    policy = tmp_path / "policy.json"
    policy.write_text(json.dumps(meta))
    out = tmp_path / "p.png"
    assert ppp.main(["--policy", str(policy), "--results", str(tmp_path / "results"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_train_vs_heldout_needs_both_splits_with_frames(tmp_path):
    def both(steps, train_frames, physics="mujoco_c", frames=True):
        d = _eval(steps, 120.0, 130.0, physics=physics, frames=frames)
        for kind in ("clean", "noisy"):
            o = {"mean_body_error_mm": 100.0, "success_rate": 0.0}
            if frames:
                o["mean_frames_before_failure"] = train_frames
            d["splits"][f"train_{kind}"] = {"overall": o}
        return d

    files = {
        "policy_eval_mujoco_c_20.0M.json": both(20_000_000, 70.0),
        "policy_eval_mujoco_c_10.0M.json": both(10_000_000, 60.0),
        "policy_eval_mujoco_c_5.0M.json": both(5_000_000, 1.0, frames=False),  # no frame counts
        "policy_eval_mujoco_c_7.0M.json": _eval(7_000_000, 1.0, 1.0, physics="mujoco_c"),  # held-out only
        "policy_eval_30.0M_steps.json": both(30_000_000, 1.0, physics="mjx"),  # the other engine
        "policy_eval_mujoco_c_20.0M_speed0.8.json": {**both(20_000_000, 1.0), "speed": 0.8},  # another test
    }
    for name, d in files.items():
        (tmp_path / name).write_text(json.dumps(d))
    rows = ppp.train_vs_heldout(str(tmp_path))
    assert [r["steps_m"] for r in rows] == [10.0, 20.0]
    assert rows[1]["train_clean"] == 70.0 and rows[1]["heldout_noisy"] == 40.0
    # judged candidates: their own files, not on the shipped line
    (tmp_path / "policy_speeds_25.0M_eval_mujoco_c_speed1.json").write_text(json.dumps(both(25_000_000, 80.0)))
    (tmp_path / "policy_speeds_25.0M_eval_mujoco_c_speed0.8.json").write_text(json.dumps(both(25_000_000, 1.0)))
    assert [r["steps_m"] for r in ppp.train_vs_heldout(str(tmp_path))] == [10.0, 20.0]
    cands = ppp.train_vs_heldout(str(tmp_path), ppp.BRANCH_GLOB)
    assert [(r["steps_m"], r["train_clean"]) for r in cands] == [(25.0, 80.0)]
    # an A/B: two recipes' candidates at the same steps are both kept (per_step=False)
    (tmp_path / "policy_speeds_root_25.0M_eval_mujoco_c_speed1.json").write_text(json.dumps(both(25_000_000, 85.0)))
    assert len(ppp.train_vs_heldout(str(tmp_path), ppp.BRANCH_GLOB)) == 1
    cands = ppp.train_vs_heldout(str(tmp_path), ppp.BRANCH_GLOB, per_step=False)
    assert [(r["steps_m"], r["train_clean"]) for r in cands] == [(25.0, 80.0), (25.0, 85.0)]
    # a candidate shipped later: the shipped policy's JSON names its file, so it joins the line
    shipped = "experiments/results/policy_speeds_root_25.0M_eval_mujoco_c_speed1.json"
    meta = {"scores": {"mujoco_c_300_frames": [shipped]}}
    line, rest = ppp.promote_shipped(meta, rows, cands)
    assert [(r["steps_m"], r["train_clean"]) for r in line] == [(10.0, 60.0), (20.0, 70.0), (25.0, 85.0)]
    assert [(r["steps_m"], r["train_clean"]) for r in rest] == [(25.0, 80.0)]
    assert ppp.promote_shipped({}, rows, cands) == (rows, cands)
    meta = {"history": [{"step": 2_000_000, "episode/length": 40.0, "episode/mean_err": 6.0}]}
    out = tmp_path / "p.png"
    ppp.plot(meta, ppp.heldout_evaluations(str(tmp_path)), str(out), rows, cands)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_policy_json_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        ppp.main(["--policy", str(tmp_path / "none.json"), "--out", str(tmp_path / "p.png")])
    assert e.value.code == 2 and "not found" in capsys.readouterr().err
