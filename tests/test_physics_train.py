"""PPO pipeline (our wrappers, networks, checkpoints) learns a task with a tiny budget."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import base as brax_base
from flax import serialization

from mjxmocap.physics import train


class Reach(brax_base.Env):
    """1-D point that must move to a target: x' = x + 0.1 clip(a), r = -|x - g|.

    With x, g ~ U(-1, 1) the mean start distance is 2/3, so standing still for
    20 steps scores about -13; moving at full speed scores about -3.
    """

    observation_size = 2
    action_size = 1
    backend = "none"

    def reset(self, rng):
        k1, k2, k3 = jax.random.split(rng, 3)
        x = jax.random.uniform(k1, (), minval=-1, maxval=1)
        g = jax.random.uniform(k2, (), minval=-1, maxval=1)
        z = jnp.zeros(())
        return brax_base.State(jnp.stack([x, g]), jnp.stack([x, g]), z, z, {"dist": z}, {"rng": k3})

    def step(self, state, action):
        x, g = state.pipeline_state[0], state.pipeline_state[1]
        x = x + 0.1 * jnp.clip(action[0], -1, 1)
        d = jnp.abs(x - g)
        ps = jnp.stack([x, g])
        return state.replace(pipeline_state=ps, obs=ps, reward=-d, metrics={**state.metrics, "dist": d})


def _cfg():
    c = train.default_config().copy_and_resolve_references()
    c.network.policy_hidden = (32, 32)
    c.network.value_hidden = (32, 32)
    c.network.init_std = 0.5
    p = c.ppo
    p.num_timesteps, p.num_envs, p.batch_size, p.num_minibatches = 2**15, 32, 32, 4
    p.unroll_length, p.num_updates_per_batch, p.episode_length = 8, 4, 20
    p.num_evals, p.num_eval_envs, p.learning_rate, p.discounting = 3, 64, 3e-3, 0.9
    return c


def test_ppo_learns_reach_and_checkpoint_round_trips(tmp_path):
    cfg = _cfg()
    params, summary = train.train(cfg, str(tmp_path), env=Reach(), log=lambda *_: None)
    rewards = [h["eval/episode_reward"] for h in summary["history"]]
    # Untrained policy ~ -13 (barely moves); threshold -7 needs the policy to
    # head for the target in most episodes.
    assert rewards[0] < -9, rewards
    assert rewards[-1] > -7, rewards
    # Checkpoint written, loads back to identical policy outputs.
    path = tmp_path / "policy_latest.msgpack"
    assert path.exists() and (tmp_path / "policy_latest.json").exists()
    loaded = train.load_params(str(path), train.params_template(cfg, 2, 1))
    obs = jnp.array([0.5, -0.5])
    a1, _ = train.make_policy_fn(cfg, params, 2, 1)(obs, jax.random.PRNGKey(0))
    a2, _ = train.make_policy_fn(cfg, loaded, 2, 1)(obs, jax.random.PRNGKey(0))
    np.testing.assert_allclose(a1, a2, rtol=1e-6)
    assert float(a1[0]) < 0  # target is below: move down


def test_training_episode_metrics_reach_progress_without_evals(tmp_path):
    # The full-reset wrapper must leave the Episode wrapper's done flags alone,
    # or no finished episode is ever counted (regression).
    cfg = _cfg()
    cfg.ppo.num_timesteps, cfg.ppo.run_evals = 2**13, False
    cfg.ppo.log_training_metrics, cfg.ppo.training_metrics_steps = True, 2048
    _, summary = train.train(cfg, str(tmp_path), env=Reach(), log=lambda *_: None)
    rows = [h for h in summary["history"] if "episode/length" in h]
    assert rows and all(r["episode/length"] == 20 for r in rows)
    assert all(r["episode/sum_reward"] < 0 for r in rows)


def test_a_run_that_logs_no_row_still_counts_its_steps_on_resume(tmp_path):
    # Training metrics every 1e9 steps and no evals: no history row, yet the
    # checkpoint must add the steps trained to those it resumed from.
    cfg = _cfg()
    cfg.ppo.num_timesteps, cfg.ppo.run_evals = 2**12, False
    cfg.ppo.log_training_metrics, cfg.ppo.training_metrics_steps = True, 10**9
    train.train(cfg, str(tmp_path / "a"), env=Reach(), log=lambda *_: None)
    first = json.loads((tmp_path / "a" / "policy_latest.json").read_text())
    assert first["history"] == [] and first["total_env_steps"] >= 2**12
    _, summary = train.train(cfg, str(tmp_path / "b"), resume=str(tmp_path / "a" / "policy_latest.msgpack"),
                             env=Reach(), log=lambda *_: None)  # fmt: skip
    assert summary["total_env_steps"] == 2 * first["total_env_steps"]
    second = json.loads((tmp_path / "b" / "policy_latest.json").read_text())
    assert second["total_env_steps"] == 2 * first["total_env_steps"]
    # a fresh run keeps the config's seed; a resumed one draws new random numbers, the same for every
    # run that resumes the same checkpoint (both arms of an A/B)
    assert first["seed"] == cfg.seed == 0 and second["seed"] != first["seed"]
    assert second["seed"] == train.run_seed(0, first["total_env_steps"])


def test_run_seed_differs_per_resume_point_and_is_deterministic():
    seeds = [train.run_seed(0, n) for n in (0, 317_276_160, 321_536_000, 330_055_680)]
    assert seeds[0] == 0 and len(set(seeds)) == 4
    assert all(0 <= s < 2**31 for s in seeds)
    assert train.run_seed(0, 321_536_000) == seeds[2] and train.run_seed(1, 321_536_000) != seeds[2]
    assert train.run_seed(7, 0) == 7


def test_hard_clip_weights_follow_the_lost_share_and_copies_share_their_clip(tmp_path):
    ev = {"splits": {"train_clean": {"clips": [
        {"clip": "walk", "frames": 300, "success": True, "frames_before_failure": 299},
        {"clip": "flip[10:70]", "frames": 60, "success": False, "frames_before_failure": 15},
        {"clip": "run", "frames": 100, "success": False, "frames_before_failure": 0},
    ]}}}  # fmt: skip
    names = ["walk", "walk@mirrored", "flip[10:70]", "flip[10:70]@mirrored@x0.8", "run@x1.25"]
    w = train.hard_clip_weights(names, ev, "train_clean", 2.0)
    np.testing.assert_allclose(w, [1.0, 1.0, 2.5, 2.5, 3.0])  # lost 3/4 of flip's frames, all of run's
    np.testing.assert_array_equal(train.hard_clip_weights(names, ev, boost=0.0), np.ones(5))
    with pytest.raises(ValueError, match="no result for 1 training clip"):
        train.hard_clip_weights(["walk", "jog@mirrored"], ev)
    with pytest.raises(ValueError, match="no split 'heldout_clean'"):
        train.hard_clip_weights(names, ev, "heldout_clean")
    with pytest.raises(ValueError, match="boost must be >= 0"):
        train.hard_clip_weights(names, ev, boost=-1.0)
    with pytest.raises(ValueError, match="not a physics.evaluate result"):
        train.hard_clip_weights(names, {"splits": {"train_clean": {"clips": [{"clip": "walk"}]}}})
    # from the config: off by default, a clear error for a file that is not there or not JSON
    cfg = train.default_config().copy_and_resolve_references()
    assert cfg.data.hard_clips.eval == "" and train.load_hard_clip_weights(cfg, names) is None
    cfg.data.hard_clips.eval, cfg.data.hard_clips.boost = str(tmp_path / "ev.json"), 1.0
    with pytest.raises(ValueError, match="cannot read"):
        train.load_hard_clip_weights(cfg, names)
    (tmp_path / "ev.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        train.load_hard_clip_weights(cfg, names)
    config = str(Path(__file__).parent.parent / "experiments" / "train_policy_cpu.py")
    cli = ["--config", config, "--out", str(tmp_path / "run"), "--set", f"data.hard_clips.eval={tmp_path / 'ev.json'}"]
    assert train.main(cli) == 2  # refused before any clip loads: an error line, no traceback
    (tmp_path / "ev.json").write_text(json.dumps(ev))
    np.testing.assert_allclose(train.load_hard_clip_weights(cfg, names), [1.0, 1.0, 1.75, 1.75, 2.0])
    train.check_hard_clips(cfg)
    cfg.data.hard_clips.split = "train_noisy"
    with pytest.raises(ValueError, match="no split 'train_noisy'"):
        train.check_hard_clips(cfg)


def test_hard_frame_weights_mark_the_second_before_each_failure_on_every_copy(tmp_path):
    result = {"splits": {"train": {"clips": [
        {"clip": "walk", "frames": 100, "failure_frame": [50, -1, 52]},
        {"clip": "run", "frames": 40, "failure_frame": []},
    ]}}}  # fmt: skip
    infos = [{"name": "walk"}, {"name": "walk@mirrored"}, {"name": "walk@x1.25", "speed": 1.25}, {"name": "run"}]
    w = train.hard_frame_weights(infos, [100, 100, 80, 40], result, "train", lead_frames=10, boost=2.0)
    assert [len(x) for x in w] == [100, 100, 80, 40]
    hot = np.nonzero(w[0] > 1)[0]
    assert hot.tolist() == list(range(40, 53)) and set(w[0][hot]) == {3.0}  # 10 frames before 50 .. 52
    np.testing.assert_array_equal(w[1], w[0])  # the mirror shares its clip's frames
    hot125 = np.nonzero(w[2] > 1)[0]  # frame k shows frame 1.25 k: 40 <= 1.25 k <= 52
    assert hot125.tolist() == [32, 33, 34, 35, 36, 37, 38, 39, 40, 41]
    assert np.all(w[3] == 1.0)
    with pytest.raises(ValueError, match="has no clip"):
        train.hard_frame_weights([{"name": "jog"}], [10], result)
    with pytest.raises(ValueError, match="do not fit"):
        train.hard_frame_weights([{"name": "run"}], [41], result)
    with pytest.raises(ValueError, match="no split 'heldout'"):
        train.hard_frame_weights(infos, [100, 100, 80, 40], result, "heldout")
    with pytest.raises(ValueError, match="boost >= 0"):
        train.hard_frame_weights(infos, [100, 100, 80, 40], result, boost=-1.0)
    with pytest.raises(ValueError, match="not an experiments.failure_points result"):
        train.hard_frame_weights(infos, [100], {"splits": {"train": {"clips": [{"clip": "walk"}]}}})
    cfg = train.default_config().copy_and_resolve_references()
    assert cfg.data.hard_frames.eval == "" and train.load_hard_frame_weights(cfg, infos, [100] * 4) is None
    cfg.data.hard_frames.eval, cfg.data.hard_frames.boost = str(tmp_path / "fp.json"), 1.0
    with pytest.raises(ValueError, match="cannot read"):
        train.check_hard_clips(cfg)
    (tmp_path / "fp.json").write_text(json.dumps(result))
    train.check_hard_clips(cfg)
    got = train.load_hard_frame_weights(cfg, infos, [100, 100, 80, 40])
    assert got.shape == (320,) and got.max() == 2.0 and (got > 1).sum() == 33 + 33 + 26  # lead 1 s = 30 frames
    config = str(Path(__file__).parent.parent / "experiments" / "train_policy_cpu.py")
    cli = ["--config", config, "--out", str(tmp_path / "run"), "--set", f"data.hard_frames.eval={tmp_path / 'x.json'}"]
    assert train.main(cli) == 2  # refused before any clip loads


def test_a_widened_checkpoint_acts_and_values_as_before_on_its_old_inputs(tmp_path):
    from brax.training.agents.ppo import networks as ppo_networks

    cfg, n, m, act = _cfg(), 6, 4, 3
    tmpl = train.params_template(cfg, n, act)
    rng = np.random.default_rng(0)
    params = jax.tree.map(lambda a: np.asarray(a) + rng.normal(0, 0.3, np.shape(a)).astype(np.asarray(a).dtype),
                          tmpl)  # fmt: skip
    norm = params[0].replace(mean=rng.normal(size=n).astype(np.float32),
                             std=rng.uniform(0.5, 2, n).astype(np.float32))  # fmt: skip
    path = tmp_path / "ckpt.msgpack"
    path.write_bytes(serialization.msgpack_serialize(serialization.to_state_dict((norm, params[1], params[2]))))
    state = serialization.msgpack_restore(path.read_bytes())
    mean, std = rng.normal(size=m), rng.uniform(1, 3, m)
    wide = train.load_params(str(path), train.params_template(cfg, n + m, act),
                             train.widen_observation(state, n + m, mean, std))  # fmt: skip
    np.testing.assert_allclose(wide[0].mean[n:], mean, rtol=1e-6)
    np.testing.assert_allclose(wide[0].std[n:], std, rtol=1e-6)
    obs = rng.normal(size=(5, n)).astype(np.float32)
    obs_wide = np.concatenate([obs, rng.normal(size=(5, m)).astype(np.float32) * 10], -1)
    a0, _ = train.make_policy_fn(cfg, (norm, params[1]), n, act)(obs, jax.random.PRNGKey(0))
    a1, _ = train.make_policy_fn(cfg, wide, n + m, act)(obs_wide, jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(a1), np.asarray(a0), atol=1e-5)  # the new inputs weigh nothing yet
    v0 = ppo_networks.make_ppo_networks(n, act, value_hidden_layer_sizes=(32, 32), policy_hidden_layer_sizes=(32, 32))
    v1 = ppo_networks.make_ppo_networks(n + m, act, value_hidden_layer_sizes=(32, 32),
                                        policy_hidden_layer_sizes=(32, 32))  # fmt: skip
    np.testing.assert_allclose(np.asarray(v1.value_network.apply(wide[0], wide[2], obs_wide)),
                               np.asarray(v0.value_network.apply(norm, params[2], obs)), atol=1e-5)  # fmt: skip
    with pytest.raises(ValueError, match="must be larger"):
        train.widen_observation(state, n, [], [])
    with pytest.raises(ValueError, match="positive stds"):
        train.widen_observation(state, n + m, mean, -std)
    with pytest.raises(ValueError, match="never fewer"):
        train.restore_params(cfg, n - 1, act, str(path))
    with pytest.raises(ValueError, match="takes 6 observation inputs"):
        train.restore_params(cfg, n + m, act, str(path))  # no statistics for the new inputs: refused
    got = train.restore_params(cfg, n + m, act, str(path), widen_stats=lambda old: (mean, std))
    assert got[1]["params"]["MLP_0"]["hidden_0"]["kernel"].shape == (n + m, 32)


def test_adaptive_kl_moves_the_learning_rate_and_fixed_keeps_it(tmp_path):
    # Brax's adaptive-KL rule: a KL far under desired_kl / 2 raises the rate to
    # lr_max, one far over 2 x desired_kl lowers it to lr_min; "fixed" keeps it.
    def rates(name, **ppo):
        cfg = _cfg()
        cfg.ppo.num_timesteps, cfg.ppo.run_evals = 2**13, False
        cfg.ppo.log_training_metrics, cfg.ppo.training_metrics_steps = True, 2048
        for k, v in ppo.items():
            cfg.ppo[k] = v
        lines = []
        _, summary = train.train(cfg, str(tmp_path / name), env=Reach(),
                                 log=lines.append)  # fmt: skip
        rows = [r for r in summary["history"] if "episode/learning_rate" in r]
        # each training row's log line shows the step PPO took: its KL and rate
        shown = [ln for ln in lines if " steps " in ln]
        assert len(shown) == len(rows) and all(f"lr {r['episode/learning_rate']:.2e}" in ln and " kl " in ln
                                               for r, ln in zip(rows, shown, strict=True)), shown  # fmt: skip
        return [r["episode/learning_rate"] for r in rows]

    fixed = rates("fixed", learning_rate=1e-3)
    assert fixed and all(r == pytest.approx(1e-3) for r in fixed)
    up = rates("up", lr_schedule="adaptive_kl", learning_rate=1e-3, desired_kl=1e3, lr_min=1e-4, lr_max=5e-3)
    assert up[-1] == pytest.approx(5e-3), up
    down = rates("down", lr_schedule="adaptive_kl", learning_rate=1e-3, desired_kl=1e-12, lr_min=1e-4, lr_max=5e-3)
    assert down[-1] == pytest.approx(1e-4), down


def test_overrides_and_config_errors(tmp_path):
    cfg = train.apply_overrides(train.default_config(), ["ppo.num_envs=8", "data.mirror=false"])
    assert cfg.ppo.num_envs == 8 and cfg.data.mirror is False
    cfg = train.apply_overrides(train.default_config(), ["network.value_hidden=1024,512", "data.include=a,b"])
    assert cfg.network.value_hidden == (1024, 512) and cfg.data.include == ("a", "b")
    # an empty tuple default takes numbers as numbers, "(5, 10, 15)" as "5,10,15"
    for val in ("5,10,15", "(5, 10, 15)"):
        cfg = train.apply_overrides(train.default_config(), [f"env.ref_lookahead_extra={val}"])
        assert cfg.env.ref_lookahead_extra == (5, 10, 15), val
    assert train.apply_overrides(train.default_config(), ["env.ref_lookahead_extra="]).env.ref_lookahead_extra == ()
    cfg = train.apply_overrides(train.default_config(), ["data.include=cmu_01_01,01_01"])
    assert cfg.data.include == ("cmu_01_01", "01_01")  # names stay names, though int("01_01") == 101
    with pytest.raises(ValueError, match="key.sub=value"):
        train.apply_overrides(train.default_config(), ["ppo.num_envs"])
    assert train.main(["--config", str(tmp_path / "missing.py")]) == 2
    cfg_file = str(Path(__file__).resolve().parents[1] / "experiments" / "train_policy_cpu.py")
    assert train.main(["--config", cfg_file, "--set", "ppo.lr_schedule=cosine"]) == 2
    assert train.main(["--config", cfg_file, "--set", "ppo.lr_schedule=adaptive_kl", "ppo.lr_max=1e-5"]) == 2


def test_policy_export_drops_the_value_net_and_loads_back(tmp_path):
    cfg = train.default_config().copy_and_resolve_references()
    cfg.network.policy_hidden = (16, 8)
    cfg.network.value_hidden = (16, 8)
    tmpl = train.params_template(cfg, 5, 3)
    key = jax.random.PRNGKey(1)
    params = jax.tree.map(lambda a: a + jax.random.normal(key, jnp.shape(a)), tmpl)
    src = str(tmp_path / "full.msgpack")
    train.save_params(src, params, {"total_env_steps": 7, "obs_size": 5, "action_size": 3})
    dst = str(tmp_path / "ship.msgpack")
    train.export_policy(src, dst)
    back = train.load_params(dst, tmpl)
    for a, b in zip(jax.tree.leaves(back[:2]), jax.tree.leaves(params[:2]), strict=True):
        assert np.asarray(a).dtype == np.asarray(b).dtype
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-3, atol=2e-3)  # float16 policy
    for a, b in zip(jax.tree.leaves(back[2]), jax.tree.leaves(tmpl[2]), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # value net: the template's
    assert (tmp_path / "ship.json").exists()
    train.export_policy(src, str(tmp_path / "state.msgpack"), with_value=True)  # a training state
    back = train.load_params(str(tmp_path / "state.msgpack"), tmpl)
    for a, b in zip(jax.tree.leaves(back[2]), jax.tree.leaves(params[2]), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-3, atol=2e-3)  # float16 critic kept
    assert json.loads((tmp_path / "state.json").read_text())["value_network"] == "float16"


def test_value_from_takes_normaliser_and_critic_from_another_checkpoint(tmp_path):
    cfg = train.default_config().copy_and_resolve_references()
    cfg.network.policy_hidden = cfg.network.value_hidden = (8,)
    tmpl = train.params_template(cfg, 5, 3)
    a = jax.tree.map(lambda x: x + 1.0, tmpl)
    b = jax.tree.map(lambda x: x - 2.0, tmpl)
    pa, pb = str(tmp_path / "a.msgpack"), str(tmp_path / "b.msgpack")
    train.save_params(pa, a, {"total_env_steps": 3})
    train.save_params(pb, b, {"total_env_steps": 5})
    train.export_policy(pa, str(tmp_path / "ship.msgpack"))
    got = train.restore_params(cfg, 5, 3, str(tmp_path / "ship.msgpack"), value_from=pb)
    for part, want in ((0, b), (2, b)):
        for x, y in zip(jax.tree.leaves(got[part]), jax.tree.leaves(want[part]), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    for x, y in zip(jax.tree.leaves(got[1]), jax.tree.leaves(a[1]), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-3, atol=2e-3)  # float16 export
    with pytest.raises(ValueError, match="no value network"):
        train.restore_params(cfg, 5, 3, pa, value_from=str(tmp_path / "ship.msgpack"))
    config = str(Path(__file__).parent.parent / "experiments" / "train_policy_cpu.py")
    assert train.main(["--config", config, "--resume", pa, "--value-from", str(tmp_path / "ship.msgpack")]) == 2


def test_every_experiments_config_loads_locked():
    """Each experiments/*.py config builds (a typo'd key fails here, not on a GPU) and is locked."""
    from mjxmocap.config import load_config_file

    files = [p for p in sorted((Path(__file__).parent.parent / "experiments").glob("*.py"))
             if "def get_config" in p.read_text()]  # fmt: skip
    assert len(files) >= 10
    for p in files:
        c = load_config_file(str(p))
        assert c.is_locked, p.name
        with pytest.raises(AttributeError):
            c.no_such_key = 1
    root = load_config_file(str(Path(__file__).parent.parent / "experiments" / "train_policy_gpu_speeds_root.py"))
    assert root.env.reward.w_root == 0.1 and tuple(root.data.speeds) == (0.8, 1.0, 1.25)
    assert train.default_config().env.reward.w_root == 0.0


def test_every_hard_clip_config_has_an_evaluation_of_all_its_training_clips(monkeypatch):
    """A config that weights its resets reads an evaluation in the repo covering its clips (else a GPU
    round would stop at its start, after the machine came)."""
    from mjxmocap.config import load_config_file

    repo = Path(__file__).parent.parent
    cfgs = [load_config_file(str(p)) for p in sorted((repo / "experiments").glob("train_policy*.py"))]
    cfgs = [c for c in cfgs if c.data.hard_clips.eval]
    assert cfgs, "no experiments config uses data.hard_clips"
    monkeypatch.chdir(repo)  # the path is relative to the repo root, where train_round.sh runs
    for c in cfgs:
        clips, infos = train.load_clips(c)
        w = train.load_hard_clip_weights(c, [i["name"] for i in infos])
        assert w.shape == (len(infos),) and w.min() == 1.0 and w.max() > 1.0
        if c.data.hard_frames.eval:  # hard frames too: failure points for every clip, of its length
            fw = train.load_hard_frame_weights(c, infos, [len(r) for r, _ in clips])
            assert fw.shape == (sum(len(r) for r, _ in clips),) and 0.1 < (fw > 1).mean() < 0.5
