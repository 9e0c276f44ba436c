"""physics.evaluate: the success rule on hand-made rollouts, and the CLI end to end."""

import json
import os

import numpy as np
import pytest

from mjxmocap.body import humanoid as hu
from mjxmocap.physics import evaluate as ev
from mjxmocap.physics import reference as reflib


def test_summarize_applies_the_half_metre_rule_and_scores_before_the_failure():
    spec = hu.build(hu.default_config())
    ref = reflib.build_reference(spec, [reflib.standing_clip(12), reflib.standing_clip(12)])
    steps = 11
    frame = np.stack([np.arange(1, 12), 12 + np.arange(1, 12)])  # frames reached after each step
    pos = np.asarray(ref.body_pos)[frame].copy()  # perfect tracking ...
    pos[1, :, :, 2] += 0.01  # ... clip 1 is 1 cm high, then drifts off from step 6 on
    pos[1, 6:, :, 0] += np.linspace(0.6, 2.0, steps - 6)[:, None]
    sole = np.zeros((2, steps, 4))
    sole[0, :, 0] = -0.02  # clip 0: one sole 2 cm in the floor on every frame
    rows = ev.summarize(ref, pos, sole, frame, ["a", "b"])
    assert rows[0]["success"] and rows[0]["failed_at_frame"] is None
    np.testing.assert_allclose(rows[0]["mean_body_error_mm"], 0.0, atol=1e-3)
    np.testing.assert_allclose(rows[0]["penetration_mm"], 20.0, rtol=1e-4)
    assert rows[0]["penetration_freq"] == 1.0
    assert not rows[1]["success"] and rows[1]["failed_at_frame"] == 6
    np.testing.assert_allclose(rows[1]["mean_body_error_mm"], 10.0, rtol=1e-3)  # the frames before it only
    o = ev.overall(rows)
    assert o["success_rate"] == 0.5 and o["clips"] == 2
    assert [r["frames_before_failure"] for r in rows] == [steps, 6] and o["mean_frames_before_failure"] == 8.5
    # clip 1's 1 cm lift moves every body alike: all of it is the pelvis's, none the pose's
    np.testing.assert_allclose(rows[1]["root_error_mm"], 10.0, rtol=1e-3)
    np.testing.assert_allclose(rows[1]["root_aligned_error_mm"], 0.0, atol=1e-3)
    # weighted by the frames scored (11 and 6), not one clip one vote
    assert [r["frames_scored"] for r in rows] == [steps, 6]
    np.testing.assert_allclose(o["mean_body_error_mm"], 5.0, rtol=1e-3)
    np.testing.assert_allclose(o["body_error_by_frames_mm"], 10.0 * 6 / 17, rtol=1e-3)


def test_summarize_splits_the_body_error_into_pelvis_and_pose_and_gives_the_median():
    spec = hu.build(hu.default_config())
    ref = reflib.build_reference(spec, [reflib.standing_clip(12)])
    frame = np.arange(1, 12)[None]
    pos = np.asarray(ref.body_pos)[frame].copy()
    pos[0, :, 5, 1] += 0.24  # one of the 24 bodies 24 cm to the side: 1 cm a body on average
    pos[0, :3, :, 0] += 0.1  # the whole body 10 cm ahead on the first 3 frames
    rows = ev.summarize(ref, pos, np.zeros((1, 11, 4)), frame, ["a"])
    assert pos.shape[2] == 24 and rows[0]["success"]
    np.testing.assert_allclose(rows[0]["root_aligned_error_mm"], 10.0, rtol=1e-3)  # the pose: the one body
    np.testing.assert_allclose(rows[0]["root_error_mm"], 100.0 * 3 / 11, rtol=1e-3)
    np.testing.assert_allclose(rows[0]["median_body_error_mm"], 10.0, rtol=1e-3)  # 8 of 11 frames: 1 cm
    assert rows[0]["mean_body_error_mm"] > rows[0]["median_body_error_mm"] + 20


def test_failure_state_splits_the_root_error_along_and_across_the_travel():
    from experiments import policy_failures as pf

    T = 5
    ref = np.zeros((T, 24, 3))
    ref[..., 2] = 1.0
    ref[:, :, 0] += np.arange(T)[:, None] * 0.04  # walking along +x at 1.2 m/s
    pos = ref.copy()
    pos[3] += [-0.2, 0.1, -0.05]  # body 20 cm behind, 10 cm to the side, 5 cm low ...
    pos[3, 7] += [0.0, 0.0, 0.3]  # ... and one body 30 cm above where it belongs
    vel = np.zeros((T, 3))
    vel[:, 0] = 1.2
    s = pf.failure_state(pos, ref, vel, 3)
    np.testing.assert_allclose([s["root_along_travel_m"], s["root_across_travel_m"], s["pelvis_height_error_m"]],
                               [-0.2, 0.1, -0.05], atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(s["root_xy_m"], np.hypot(0.2, 0.1))
    np.testing.assert_allclose([s["pose_error_max_m"], s["pose_error_mean_m"]], [0.3, 0.3 / 24])
    assert s["furthest_body"] == pf.sk.JOINT_NAMES[7] and s["frame"] == 3
    vel[:] = 0.0  # standing still: no direction of travel
    assert np.isnan(pf.failure_state(pos, ref, vel, 3)["root_along_travel_m"])


def test_cli_runs_pd_baseline_on_heldout_and_rejects_a_missing_policy(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert ev.main(["--splits", "heldout", "--max-frames", "8", "--pd-only", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["policy"].startswith("none") and res["helper_forces"].startswith("none")
    # the PD baseline takes the shipped policy's data config (whole clips if it predates the cut)
    assert res["cut_unsupported_s"] == ev.load_policy(ev.DEFAULT_POLICY)[0].data.max_unsupported_s
    for key in ("heldout_clean", "heldout_noisy"):
        rows = res["splits"][key]["clips"]
        assert len(rows) >= 4 and all(r["frames"] == 8 for r in rows)
        # 7 steps of PD on the reference stay on their feet and near it
        assert all(np.isfinite(r["mean_body_error_mm"]) and r["mean_body_error_mm"] < 200 for r in rows)
        assert res["splits"][key]["overall"]["success_rate"] > 0.5
    # one compiled rollout for both: its traced noise switch must still add the noise
    splits = res["splits"]
    clean, noisy = ([r["mean_body_error_mm"] for r in splits[k]["clips"]] for k in ("heldout_clean", "heldout_noisy"))
    assert not np.allclose(clean, noisy, rtol=1e-3)
    assert ev.main(["--policy", str(tmp_path / "nope.msgpack"), "--out", str(out)]) == 2
    assert "not found" in capsys.readouterr().err
    assert ev.main(["--speed", "0", "--out", str(out)]) == 2  # a clear error, before any policy is loaded
    assert "--speed must be > 0" in capsys.readouterr().err
    for bad, says in (("no_such=1", "has no key 'no_such'"), ("velocity_feedforward", "key.sub=value"),
                      ("velocity_feedforward=fast", "could not convert")):  # fmt: skip
        assert ev.main(["--set", bad, "--out", str(out)]) == 2
        assert says in capsys.readouterr().err
    assert res["env_overrides"] == []  # the env as the policy trained, and the file says so
    assert res["speed"] == 1.0  # the default plays clips as recorded, and the file says so
    assert res["pushes"] is None  # no shoves unless asked for, as the capture runs
    assert ev.main(["--push", "1.5", "--out", str(out)]) == 2 and "--push is a probability" in capsys.readouterr().err
    # --push reaches the rollout as the training's shove (PushWrapper's own behaviour: test_physics_env)
    class Built(Exception):
        pass

    def wrapper(env, push):
        raise Built(push.to_dict())

    import mjxmocap.physics.train as trainlib

    orig, trainlib.PushWrapper = trainlib.PushWrapper, wrapper
    try:
        with pytest.raises(Built) as e:
            ev.main(["--splits", "heldout", "--max-frames", "8", "--pd-only", "--push", "0.5",
                     "--push-speed", "0.1,0.3", "--out", str(tmp_path / "push.json")])  # fmt: skip
    finally:
        trainlib.PushWrapper = orig
    assert e.value.args[0] == {"prob": 0.5, "speed_min": 0.1, "speed_max": 0.3}
    assert ev.main(["--push", "0.1", "--push-speed", "0.5", "--out", str(out)]) == 2
    assert "--push-speed takes LO,HI" in capsys.readouterr().err
    # a policy trained on other noise (here pose drift) is judged on the documented noise all the same ...
    import shutil

    src = os.path.splitext(ev.DEFAULT_POLICY)[0]
    shutil.copy(src + ".msgpack", tmp_path / "drift.msgpack")
    meta = json.loads(open(src + ".json").read())
    meta["config"]["env"]["noise"]["pose_drift_rad"] = 0.3
    (tmp_path / "drift.json").write_text(json.dumps(meta))
    assert ev.load_policy(str(tmp_path / "drift.msgpack"))[0].env.noise.pose_drift_rad == 0.3
    base = ["--splits", "heldout", "--max-frames", "8", "--pd-only", "--policy", str(tmp_path / "drift.msgpack")]
    assert ev.main([*base, "--out", str(out)]) == 0
    same = json.loads(out.read_text())["splits"]["heldout_noisy"]["clips"]
    assert [r["mean_body_error_mm"] for r in same] == noisy
    # ... unless --set changes it (the config the rollout is built from; the env test shows the drift moves it)
    env = ev.load_policy(str(tmp_path / "drift.msgpack"))[0].env
    assert ev.judged_env_config(env).noise.pose_drift_rad == 0.0
    assert ev.judged_env_config(env, ("noise.pose_drift_rad=0.3",)).noise.pose_drift_rad == 0.3
    assert ev.judged_env_config(env, ("velocity_feedforward=0.5",)).velocity_feedforward == 0.5
    assert env.noise.pose_drift_rad == 0.3  # the policy's own config is left alone


def test_a_checkpoint_without_its_json_says_so(tmp_path):
    import shutil

    bare = tmp_path / "policy.msgpack"
    shutil.copy(ev.DEFAULT_POLICY, bare)
    with pytest.raises(ValueError, match="has no 'policy.json' beside it"):
        ev.load_policy(str(bare))
    with pytest.raises(ValueError, match="not found"):
        ev.check_checkpoint_files(str(tmp_path / "nope.msgpack"))
    shutil.copy(ev.DEFAULT_POLICY.replace(".msgpack", ".json"), tmp_path / "policy.json")
    ev.check_checkpoint_files(str(bare))  # both there: no error


def test_policies_from_before_grounding_load_as_they_were_trained(tmp_path):
    import shutil

    meta = json.loads(open(ev.DEFAULT_POLICY.replace(".msgpack", ".json")).read())
    shutil.copy(ev.DEFAULT_POLICY, tmp_path / "p.msgpack")
    for saved, want in ((None, False), (True, True), (False, False)):
        meta["config"]["data"].pop("ground_feet", None)  # None: a policy from before data.ground_feet existed
        if saved is not None:
            meta["config"]["data"]["ground_feet"] = saved
        (tmp_path / "p.json").write_text(json.dumps(meta))
        assert ev.load_policy(str(tmp_path / "p.msgpack"))[0].data.ground_feet is want, saved
    # likewise data.max_unsupported_s: a policy trained on whole clips is judged on whole clips
    for saved, want in ((None, 0.0), (0.7, 0.7), (0.0, 0.0)):
        meta["config"]["data"].pop("max_unsupported_s", None)
        if saved is not None:
            meta["config"]["data"]["max_unsupported_s"] = saved
        (tmp_path / "p.json").write_text(json.dumps(meta))
        assert ev.load_policy(str(tmp_path / "p.msgpack"))[0].data.max_unsupported_s == want, saved


def test_policy_failures_tracks_clips_as_recorded_for_a_speeds_trained_policy(tmp_path):
    """A policy trained with data.speeds is analysed on the clips as recorded, not on its retimed copies."""
    import shutil

    from experiments import policy_failures as pf

    src = os.path.splitext(ev.DEFAULT_POLICY)[0]
    shutil.copy(src + ".msgpack", tmp_path / "p.msgpack")
    meta = json.loads(open(src + ".json").read())
    meta["config"]["data"]["speeds"] = [0.8, 1.0, 1.25]
    (tmp_path / "p.json").write_text(json.dumps(meta))
    assert tuple(ev.load_policy(str(tmp_path / "p.msgpack"))[0].data.speeds) == (0.8, 1.0, 1.25)
    res = pf.analyse(str(tmp_path / "p.msgpack"), ("heldout",), max_frames=8, log=lambda *a: None)
    rows = res["splits"]["heldout"]["clips"]
    assert len(rows) == 8 and not any("@x" in r["clip"] for r in rows)
    assert all(r["steps"] == 7 for r in rows) and isinstance(res["splits"]["heldout"]["mujoco_warnings"], dict)
