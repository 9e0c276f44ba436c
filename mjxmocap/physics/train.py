"""Train the tracking policy with Brax PPO over the MJX tracking env.

    python -m mjxmocap.physics.train --config experiments/train_policy_cpu.py \
        --out runs/policy [--resume runs/policy/policy_latest.msgpack] [--value-from CKPT]
        [--set ppo.num_timesteps=1e6]

Checkpoints (params as flax msgpack, no pickle, plus a JSON with the config
and cumulative steps) are written after every evaluation, so a run cut short
resumes from its last one. Brax restores normaliser, policy and value
parameters; the optimiser state restarts (Brax's restore API has no slot for
it), which costs a few updates after a resume.

Resuming from a policy-only export (the shipped file) restarts the value
network, and PPO's first updates then follow a random critic's advantages.
Measured on MuJoCo C physics (README, "Training on a CPU"): 2.45 M steps
that way left the policy worse than it started. ``--value-from CKPT`` takes
the normaliser and the value network from another checkpoint (e.g. that
run's) and only the policy from ``--resume``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers import training as brax_wrappers
from brax.training.acme import running_statistics
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo
from flax import serialization
from ml_collections import ConfigDict

from mjxmocap.body import humanoid as hu
from mjxmocap.config import apply_overrides, load_config_file  # noqa: F401 (re-exported)
from mjxmocap.physics import env as envlib
from mjxmocap.physics import reference as reflib


def _ensure_device_put_replicated():
    """brax 0.14.2 calls jax.device_put_replicated, which jax 0.10 removed.

    Checked fix (TRACKING_NOTES): replicate with a NamedSharding over a mesh
    whose axis is named 'i', brax's pmap axis (another name recompiles every
    evaluation). Only installed when jax lacks the function.
    """
    if hasattr(jax, "device_put_replicated"):
        return
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    def device_put_replicated(x, devices):
        mesh = Mesh(np.asarray(devices), ("i",))
        sharding = NamedSharding(mesh, P("i"))
        return jax.tree.map(lambda a: jax.device_put(jnp.stack([a] * len(devices)), sharding), x)

    jax.device_put_replicated = device_put_replicated


# info entries the Episode wrapper (or this one) owns: a reset must not touch
# them, or finished episodes would never be counted.
_WRAPPER_INFO = ("steps", "truncation", "rng", "episode_done", "episode_metrics")


class FullResetWrapper(brax_wrappers.Wrapper):
    """Auto-reset that calls ``env.reset`` with a fresh key on done.

    Brax's AutoResetWrapper restores a cached first state, so every episode
    would restart at the same reference frame; reference-state
    initialisation needs a real reset (mujoco_playground's full_reset).
    """

    def reset(self, rng):
        return self.env.reset(rng)

    def step(self, state, action):
        if "steps" in state.info:
            state.info.update(steps=jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"]))
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self.env.step(state, action)
        keys = jax.vmap(lambda k: jax.random.split(k, 2))(state.info["rng"])
        fresh = self.env.reset(keys[:, 0])
        done = state.done

        def where_done(x, y):
            if not hasattr(x, "shape") or not x.shape or x.shape[0] != done.shape[0]:
                return y
            return jnp.where(done.reshape([-1] + [1] * (x.ndim - 1)), x, y)

        info = dict(state.info)
        # Episode-level info of the env comes from the fresh reset; the
        # wrappers' own counters (steps, truncation) are theirs to manage.
        for k in fresh.info:
            if k in info and k not in _WRAPPER_INFO:
                info[k] = where_done(fresh.info[k], info[k])
        info["rng"] = keys[:, 1]
        return state.replace(
            pipeline_state=jax.tree.map(where_done, fresh.pipeline_state, state.pipeline_state),
            obs=where_done(fresh.obs, state.obs),
            info=info,
        )


# the key stream of the pushes' draws (fold_in data the noise's frame indices never reach)
_PUSH_STREAM = 0x7FFFFFFE


def check_push(push: ConfigDict) -> None:
    """Refuse a ``push`` config the shoves cannot mean: prob outside [0, 1], a negative or
    inverted speed range (jax.random.uniform would silently draw from a reversed one)."""
    prob, lo, hi = float(push.prob), float(push.speed_min), float(push.speed_max)
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"push.prob is a probability per control step, in [0, 1]; got {prob}")
    if not 0.0 <= lo <= hi:
        raise ValueError(f"push needs 0 <= speed_min <= speed_max (m/s), got {lo}, {hi}")


def push_kick(push: ConfigDict, key: jax.Array, frame: jax.Array) -> jax.Array:
    """The root's horizontal velocity change [2] (m/s) a push gives at ``frame`` of the episode whose
    noise key is ``key``: with probability ``push.prob`` a speed U(speed_min, speed_max) in a uniform
    direction, else 0. A pure function of (key, frame), like the reference noise."""
    kh, kd, ks = jax.random.split(jax.random.fold_in(jax.random.fold_in(key, _PUSH_STREAM), frame), 3)
    hit = (jax.random.uniform(kh) < push.prob).astype(jnp.float32)
    ang = jax.random.uniform(kd, maxval=2 * jnp.pi)
    speed = jax.random.uniform(ks, minval=push.speed_min, maxval=push.speed_max)
    return hit * speed * jnp.stack([jnp.cos(ang), jnp.sin(ang)])


class PushWrapper(brax_wrappers.Wrapper):
    """Random shoves in training: before a control step, the root's horizontal velocity may change.

    A disturbance of the simulated state, not a helper force and not part of the env: the
    evaluation and the capture build ``TrackingEnv`` from ``cfg.env`` and never see it. Why: the
    policy holds the training clips for 88 frames on average (18 of 55 to the end, 300 frames)
    and loses unseen ones by drifting off the root (docs/MEASUREMENTS.md, "How it loses a clip"),
    and it lost the training walks played 0.8x as fast: it plays what it learnt more than it
    corrects the state it is in. A push puts the body off its reference at a time the policy
    cannot foresee, so only feedback recovers it (legged-robot PPO recipes shove the same way).
    Wraps one env (inside the vmap)."""

    def __init__(self, env, push: ConfigDict):
        super().__init__(env)
        check_push(push)
        self.push = push

    def step(self, state, action):
        kick = push_kick(self.push, state.info["noise_key"], state.info["frame"])
        d = state.pipeline_state
        d = d.replace(qvel=d.qvel.at[0:2].add(kick.astype(d.qvel.dtype)))
        return self.env.step(state.replace(pipeline_state=d), action)


def wrap_for_training(env, episode_length=300, action_repeat=1, randomization_fn=None):
    env = brax_wrappers.VmapWrapper(env)
    env = brax_wrappers.EpisodeWrapper(env, episode_length, action_repeat)
    return FullResetWrapper(env)


def default_config() -> ConfigDict:
    c = ConfigDict()
    c.env = envlib.default_config()
    c.data = ConfigDict()
    c.data.split = "train"
    c.data.max_clips = 0  # 0 = all clips of the split
    c.data.mirror = True  # add left-right mirrored copies
    c.data.bank = ""  # "" = the shipped bank
    c.data.max_stance_height_mm = 40.0
    # Lift frames whose sole boxes are under the floor until they touch it
    # (reference.build_reference): the bank's feet dip 13 mm (median) into it.
    c.data.ground_feet = True
    c.data.include = ()  # clip names to keep; empty = every clip of the split
    # Cut clips where no flat floor can hold the body: every body more than
    # support_height_m above it for longer than max_unsupported_s (the
    # longest flight in the bank's flat-floor clips, jumps and flips, is 16
    # frames, 0.53 s). CMU subject 01 hangs from and stands on a playground
    # structure for up to 9 s in clips whose median stance is on the floor,
    # so the stance filter above keeps them: 21-49 % of five such takes'
    # frames are unsupported (measured on the shipped bank). Frames within
    # unsupported_margin_s of such a run go too (the climb onto the support);
    # what is left is kept as segments of at least min_segment_frames. On the
    # shipped train split: 88 clips / 33,270 frames (mirrors included) ->
    # 110 clips and segments / 29,076 frames.
    # 0 = whole clips (policies trained before this existed).
    c.data.max_unsupported_s = 0.7
    c.data.support_height_m = 0.05
    c.data.unsupported_margin_s = 0.5
    c.data.min_segment_frames = 45
    # Playback speeds of every clip and segment (mirrors included), each a
    # clip of its own (reference.retime_clip): (1.0,) = the bank as it is.
    # Why another speed might help: the shipped policy holds the train
    # split's long walks for all 300 frames at 27-36 mm but the held-out
    # long walk for 76-79 frames (policy_eval_mujoco_c_174.1M.json), and
    # held-out scores stayed flat over 102 -> 174 M steps while the training
    # clips' rose: it learns the bank's clips more than walking.
    c.data.speeds = (1.0,)
    # Hard-clip sampling (PHC's hard-negative mining, once per run rather than
    # online): resets start in a clip with weight 1 + boost x (the share of
    # its first 300 frames that the policy being resumed lost), read from
    # that policy's `physics.evaluate` JSON (split `split`), per frame of the
    # clip; its mirrors and retimed copies share its weight. Why: the
    # uniform reset gives every frame the same chance, so the 18 of 55
    # training clips the 330.1 M policy holds to the end get as many starts
    # as the 37 it loses (most within 2-4 s), and the clips it has learnt
    # keep most of the batch. "" = the uniform reset (every policy so far).
    c.data.hard_clips = ConfigDict()
    c.data.hard_clips.eval = ""
    c.data.hard_clips.split = "train_clean"
    c.data.hard_clips.boost = 0.0
    # Hard frames, on top of the clip weights: a frame within lead_s before a spot where some start
    # of experiments.failure_points fell (mean body distance past 0.5 m, starts every 30 frames of
    # every clip, whole clips) weighs 1 + boost, the rest 1. Why: the clip weights come from starts
    # at each clip's first frame and its first 300 frames, so a clip held from its start weighs 1
    # however often it is lost later (humanoid3d_stealthy_walk0: held 295 of its first 300 frames,
    # yet 33 of its 66 starts fail), and within a clip every frame is as likely; the spots a policy
    # loses are few and alike (stops, turns, changes of pace; docs/MEASUREMENTS.md, "Where in a clip
    # the policy loses it"). Mirrors and retimed copies take their clip's frames (a copy at speed v
    # shows frame k*v at its frame k). "" = off (every policy so far).
    c.data.hard_frames = ConfigDict()
    c.data.hard_frames.eval = ""
    c.data.hard_frames.split = "train"
    c.data.hard_frames.lead_s = 1.0
    c.data.hard_frames.boost = 0.0
    c.network = ConfigDict()
    c.network.policy_hidden = (512, 512, 256)
    c.network.value_hidden = (512, 512, 256)
    c.network.init_std = 0.3  # x action_scale 0.5 = 0.15 rad exploration
    c.ppo = ConfigDict()
    c.ppo.num_timesteps = 2_000_000
    c.ppo.num_envs = 1024
    c.ppo.episode_length = 300
    c.ppo.unroll_length = 20
    c.ppo.batch_size = 512
    c.ppo.num_minibatches = 16
    c.ppo.num_updates_per_batch = 4
    c.ppo.learning_rate = 3e-4
    # How the step size moves: "fixed" keeps learning_rate; "adaptive_kl" is
    # Brax's rule (the legged-robot PPO recipe): after each minibatch whose
    # KL to the collecting policy passes 2 x desired_kl the rate is divided
    # by 1.5, below desired_kl / 2 multiplied by 1.5, within [lr_min, lr_max];
    # learning_rate is where it starts. The KL is Brax's kl_mean, summed over
    # the action's dimensions (the history's episode/kl_mean).
    c.ppo.lr_schedule = "fixed"
    c.ppo.desired_kl = 0.02
    c.ppo.lr_min = 1e-6
    c.ppo.lr_max = 3e-4
    c.ppo.entropy_cost = 1e-3
    c.ppo.discounting = 0.97
    c.ppo.gae_lambda = 0.95
    c.ppo.clipping_epsilon = 0.2
    c.ppo.reward_scaling = 1.0
    c.ppo.max_grad_norm = 1.0
    c.ppo.num_evals = 10
    c.ppo.num_eval_envs = 128
    # The separate eval rollout costs a compile of its own (173 s on the H100
    # for 512 envs x 300 steps); training-episode metrics come for free.
    c.ppo.run_evals = True
    c.ppo.log_training_metrics = False
    c.ppo.training_metrics_steps = 1_000_000
    # Data parallel over devices is Brax PPO's own: pmap over each host's
    # devices (0 = all of them) x every process of a jax.distributed launch;
    # envs and minibatches are split across them, gradients averaged.
    c.ppo.max_devices_per_host = 0
    # Pushes in training (PushWrapper; off at prob 0, as every policy so far trained): per control
    # step, the chance that the root's horizontal velocity changes by U(speed_min, speed_max) m/s in
    # a random direction. What they do to the 330.1 M policy (physics.evaluate --push, MuJoCo C,
    # 300 frames; training clips held 88.3 frames without): 1/60 at 0.1-0.4 m/s 87.9 (it shrugs
    # them off), 1/30 at 0.3-0.8 m/s 49.7 (knocks it over); the push recipe sits between.
    c.push = ConfigDict()
    c.push.prob = 0.0
    c.push.speed_min = 0.2
    c.push.speed_max = 0.6
    c.seed = 0  # a resumed run mixes in its prior env steps (run_seed)
    return c.lock()


def load_clips(cfg: ConfigDict, spec: hu.HumanoidSpec | None = None):
    """(root_trans, rotmats) at 30 fps for the config's split, with mirrors.

    Converts every frame of the bank at once (one compile) rather than clip
    by clip. Mirroring: M = diag(1, -1, 1) on positions, M R M on rotations,
    left/right joints swapped (kinematics.mirror_motion, tested there).
    With ``data.max_unsupported_s`` > 0 a clip with unsupported stretches
    comes back as its trackable segments, named ``clip[start:stop]`` (frames
    of the bank clip), each with ``segment`` in its info.
    """
    from mjxmocap.body import rotations as rot
    from mjxmocap.body import skeleton as sk
    from mjxmocap.motion import bank as bank_lib

    bank = bank_lib.MotionBank.load(cfg.data.bank or None)
    arrays, infos = bank.arrays, bank.manifest["clips"]
    rm_all = np.asarray(jax.jit(rot.quat_to_matrix)(jnp.asarray(arrays["quat"], jnp.float32)))
    m = np.array([1.0, -1.0, 1.0], np.float32)
    clips, names = [], []
    lim = cfg.data.max_stance_height_mm
    if cfg.data.max_unsupported_s > 0:
        from mjxmocap.body import kinematics as kin

        spec = spec or hu.build(cfg.env.humanoid)
        offsets = jnp.asarray(sk.scaled_offsets(spec.shape), jnp.float32)
        root_all = jnp.asarray(arrays["root_trans"], jnp.float32)
        pos, grot = jax.jit(kin.forward_kinematics)(jnp.asarray(rm_all), root_all, offsets)
        low = reflib.lowest_support(spec, pos, grot)  # every frame of the bank at once
        fps = float(cfg.env.control_hz)
        max_run, margin = int(round(cfg.data.max_unsupported_s * fps)), int(round(cfg.data.unsupported_margin_s * fps))
    for i, info in enumerate(infos):
        if cfg.data.split != "all" and info["split"] != cfg.data.split:
            continue
        # Clips whose feet stand on props (CMU subject 01 climbs a playground
        # structure) cannot be tracked on a flat floor; the bank's stance
        # height tells them apart.
        if abs(info.get("stance_foot_height_mm", 0.0)) > lim:
            continue
        if cfg.data.include and info["name"] not in cfg.data.include:
            continue
        s0, n = int(arrays["clip_start"][i]), int(arrays["clip_len"][i])
        segs = [(0, n)]
        if cfg.data.max_unsupported_s > 0:
            bad = reflib.unsupported_runs(low[s0 : s0 + n], float(cfg.data.support_height_m), max_run)
            if bad.any():
                segs = reflib.trackable_segments(bad, margin, int(cfg.data.min_segment_frames))
        for a, b in segs:
            root = np.asarray(arrays["root_trans"][s0 + a : s0 + b], np.float32)
            rm = rm_all[s0 + a : s0 + b]
            seg = {} if (a, b) == (0, n) else {"name": f"{info['name']}[{a}:{b}]", "segment": [a, b]}
            clips.append((root, rm))
            names.append({**info, **seg, "mirrored": False})
            if cfg.data.mirror:
                rmm = (rm * m[:, None] * m[None, :])[:, sk.MIRROR_PERM]
                clips.append((root * m, rmm))
                names.append({**info, **seg, "name": seg.get("name", info["name"]) + "@mirrored", "mirrored": True})
    speeds = tuple(float(v) for v in cfg.data.speeds)
    if not speeds or any(not v > 0 for v in speeds):
        raise ValueError(f"data.speeds must be positive playback speeds, got {speeds}")
    if speeds != (1.0,):
        timed, timed_names = [], []
        for (root, rm), info in zip(clips, names, strict=True):
            for v in speeds:
                timed.append(reflib.retime_clip(root, rm, v))
                timed_names.append(info if v == 1.0 else {**info, "name": f"{info['name']}@x{v:g}", "speed": v})
        clips, names = timed, timed_names
    if cfg.data.max_clips:
        clips, names = clips[: cfg.data.max_clips], names[: cfg.data.max_clips]
    if not clips:
        raise ValueError(f"no clips in split {cfg.data.split!r}")
    return clips, names


def hard_clip_weights(names, evaluation: dict, split: str = "train_clean", boost: float = 2.0) -> np.ndarray:
    """Reset weight of each training clip: 1 + boost x the share of its judged frames it lost.

    ``names``: the training clips' names (``load_clips``' infos); a mirror
    (``@mirrored``) or retimed copy (``@x0.8``) takes the weight of the clip it
    was made from. ``evaluation``: a ``physics.evaluate`` JSON, whose
    ``splits[split]["clips"]`` give each clip's ``frames`` judged and
    ``frames_before_failure``. A clip tracked to the end weighs 1, one lost at
    its first frame 1 + boost. ValueError for a split or clip the evaluation
    lacks, or a negative boost.
    """
    if not float(boost) >= 0:
        raise ValueError(f"data.hard_clips.boost must be >= 0, got {boost}")
    splits = evaluation.get("splits", {})
    if split not in splits:
        raise ValueError(f"the evaluation has no split {split!r} (it has {sorted(splits)})")
    lost = {}
    try:
        for c in splits[split]["clips"]:
            n = max(int(c["frames"]), 1)
            lost[c["clip"]] = 0.0 if c["success"] else float(np.clip(1 - c["frames_before_failure"] / n, 0, 1))
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"the evaluation's {split!r} is not a physics.evaluate result (per clip: clip, frames, "
                         f"success, frames_before_failure): {e!r}") from None  # fmt: skip
    base = [n.split("@")[0] for n in names]
    missing = sorted({b for b in base if b not in lost})
    if missing:
        raise ValueError(f"the evaluation's {split!r} has no result for {len(missing)} training clip(s), e.g. "
                         f"{missing[:3]}: evaluate the resumed policy on the same split and data settings")  # fmt: skip
    return np.array([1.0 + float(boost) * lost[b] for b in base])


def _read_json(path: str, what: str):
    """A JSON file's content; ValueError naming ``what`` (the config key) when it cannot be read."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{what}: cannot read {path!r}: {e}") from None


def _read_hard_clip_eval(h: ConfigDict) -> dict:
    evaluation = _read_json(h.eval, "data.hard_clips.eval")
    if not isinstance(evaluation, dict):
        raise ValueError(f"data.hard_clips.eval: {h.eval!r} is not a physics.evaluate result")
    return evaluation


def hard_frame_weights(infos, lengths, result: dict, split: str = "train", lead_frames: int = 30,
                       boost: float = 2.0) -> list[np.ndarray]:  # fmt: skip
    """Per training clip, a weight per frame: 1 + boost within ``lead_frames`` (of the clip as
    recorded) before any failure frame of ``result`` (an ``experiments.failure_points`` JSON,
    ``splits[split]["clips"]``: clip, frames, failure_frame), else 1. ``infos``: the training clips'
    infos (``load_clips``; name, optional ``speed``), ``lengths`` their frame counts. A mirror
    (``@mirrored``) or retimed copy (``@x0.8``, info ``speed``) takes the frames of the clip it was
    made from: its frame k shows that clip's frame k * speed. ValueError for a split or clip the
    result lacks, a clip of another length, a negative boost or lead."""
    if not float(boost) >= 0 or int(lead_frames) < 0:
        raise ValueError(f"data.hard_frames needs boost >= 0 and lead_s >= 0, got {boost}, {lead_frames} frames")
    splits = result.get("splits", {}) if isinstance(result, dict) else {}
    if split not in splits:
        raise ValueError(f"the failure_points result has no split {split!r} (it has {sorted(splits)})")
    fails, frames = {}, {}
    try:
        for c in splits[split]["clips"]:
            fails[c["clip"]] = np.array([int(f) for f in c["failure_frame"] if int(f) >= 0], np.int64)
            frames[c["clip"]] = int(c["frames"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"the result's {split!r} is not an experiments.failure_points result (per clip: clip, "
                         f"frames, failure_frame): {e!r}") from None  # fmt: skip
    out, missing = [], []
    for info, n in zip(infos, lengths, strict=True):
        base = info.get("name", "").split("@")[0]
        if base not in fails:
            missing.append(base)
            continue
        speed = float(info.get("speed", 1.0))
        t = np.arange(int(n)) * speed  # frames of the clip as recorded
        if int(np.floor(t[-1] + 1e-6)) >= frames[base]:
            raise ValueError(f"clip {base!r}: {n} frames at speed {speed:g} do not fit the result's {frames[base]}")
        f = fails[base]
        ahead = f[None, :] - t[:, None]  # frames until each failure
        hot = ((ahead >= 0) & (ahead <= int(lead_frames))).any(-1) if len(f) else np.zeros(len(t), bool)
        out.append(1.0 + float(boost) * hot)
    if missing:
        missing = sorted(set(missing))
        raise ValueError(f"the failure_points result's {split!r} has no clip {missing[:3]} ({len(missing)} in all): "
                         f"run it on the same split and data settings")  # fmt: skip
    return out


def _read_hard_frames(h: ConfigDict) -> dict:
    return _read_json(h.eval, "data.hard_frames.eval")


def _lead_frames(cfg: ConfigDict) -> int:
    """``data.hard_frames.lead_s`` in control frames."""
    return int(round(float(cfg.data.hard_frames.lead_s) * float(cfg.env.control_hz)))


def load_hard_frame_weights(cfg: ConfigDict, infos, lengths) -> np.ndarray | None:
    """``hard_frame_weights`` from ``data.hard_frames``, concatenated over the clips as the reference
    lays them out ([num_frames]); None when its eval is ""."""
    h = cfg.data.hard_frames
    if not h.eval:
        return None
    w = hard_frame_weights(infos, lengths, _read_hard_frames(h), h.split, _lead_frames(cfg), float(h.boost))
    return np.concatenate(w)


def check_hard_clips(cfg: ConfigDict) -> None:
    """Before any clip loads: ``data.hard_clips``' and ``data.hard_frames``' files read, have their
    split, and boost and lead are >= 0."""
    h = cfg.data.hard_clips
    if h.eval:
        hard_clip_weights([], _read_hard_clip_eval(h), h.split, float(h.boost))
    f = cfg.data.hard_frames
    if f.eval:
        hard_frame_weights([], [], _read_hard_frames(f), f.split, _lead_frames(cfg), float(f.boost))


def load_hard_clip_weights(cfg: ConfigDict, names) -> np.ndarray | None:
    """``hard_clip_weights`` from ``data.hard_clips`` (None when its eval is ""); clear errors for a bad file."""
    h = cfg.data.hard_clips
    if not h.eval:
        return None
    return hard_clip_weights(names, _read_hard_clip_eval(h), h.split, float(h.boost))


def network_factory(cfg: ConfigDict):
    """Brax PPO networks: gaussian policy with a learned, state-independent
    log-std starting at ``init_std`` (PHC-style small exploration noise: a
    tanh-squashed unit-std start shakes the humanoid off its feet within a
    few frames) and a near-zero initial mean (start from the reference)."""
    return functools.partial(
        ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=tuple(cfg.network.policy_hidden),
        value_hidden_layer_sizes=tuple(cfg.network.value_hidden), distribution_type="normal",
        noise_std_type="log", init_noise_std=float(cfg.network.init_std),
        mean_kernel_init_fn=jax.nn.initializers.variance_scaling,
        mean_kernel_init_kwargs={"scale": 0.01, "mode": "fan_in", "distribution": "uniform"},
    )  # fmt: skip


def make_networks(cfg: ConfigDict, obs_size: int, action_size: int):
    return network_factory(cfg)(obs_size, action_size, preprocess_observations_fn=running_statistics.normalize)


def save_params(path: str, params, meta: dict) -> None:
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    state = serialization.to_state_dict(jax.device_get(params))
    with open(path + ".tmp", "wb") as f:
        f.write(serialization.msgpack_serialize(state))
    os.replace(path + ".tmp", path)
    with open(os.path.splitext(path)[0] + ".json", "w") as f:
        json.dump(meta, f, indent=2, default=str)


def widen_observation(state: dict, new_obs: int, mean, std) -> dict:
    """A checkpoint's state dict for an observation with ``new_obs - old`` inputs appended (more
    reference frames: env ``ref_lookahead_extra``). The normaliser takes ``mean`` / ``std`` for the
    new inputs (their own statistics, e.g. over reset states); the first layer of the policy and of
    the value network gets zero weights for them, so the policy acts exactly as before until it
    learns to use them. ValueError for a smaller observation or statistics of the wrong size."""
    norm = state["0"]
    old = int(np.asarray(norm["mean"]).shape[0])
    add = int(new_obs) - old
    mean, std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
    if add <= 0:
        raise ValueError(f"widen_observation: the new observation ({new_obs}) must be larger than {old}")
    if mean.shape != (add,) or std.shape != (add,) or not np.all(std > 0):
        raise ValueError(f"widen_observation: need {add} means and positive stds, got {mean.shape}, {std.shape}")
    count = float(np.asarray(norm["count"]["hi"])) * 2.0**32 + float(np.asarray(norm["count"]["lo"])) \
        if isinstance(norm["count"], dict) else float(np.asarray(norm["count"]))  # fmt: skip
    var_sum = (std.astype(np.float64) ** 2 * count).astype(np.float32)  # Brax: std = sqrt(summed_variance / count)
    new_norm = {**norm,
                "mean": np.concatenate([np.asarray(norm["mean"]), mean]),
                "std": np.concatenate([np.asarray(norm["std"]), std]),
                "summed_variance": np.concatenate([np.asarray(norm["summed_variance"]), var_sum])}  # fmt: skip

    def pad_first(net: dict) -> dict:
        net = jax.tree.map(lambda a: a, net)  # a copy of the nesting
        layers = net["params"]["MLP_0"] if "MLP_0" in net["params"] else net["params"]
        k = np.asarray(layers["hidden_0"]["kernel"])
        if k.shape[0] != old:
            raise ValueError(f"widen_observation: first layer takes {k.shape[0]} inputs, the normaliser {old}")
        layers["hidden_0"] = {**layers["hidden_0"], "kernel": np.concatenate([k, np.zeros((add, k.shape[1]), k.dtype)])}
        return net

    out = {**state, "0": new_norm, "1": pad_first(state["1"])}
    if "2" in state:
        out["2"] = pad_first(state["2"])
    return out


def load_params(path: str, template, state: dict | None = None):
    """(normaliser, policy, value) params; a policy-only export (no "2") keeps the template's value net
    (zeros if the template is abstract: ``params_template(..., abstract=True)``). ``state``: the
    file's state dict, already read (and e.g. widened), instead of reading ``path``."""
    if state is None:
        with open(path, "rb") as f:
            state = serialization.msgpack_restore(f.read())
    if "2" not in state:
        value = jax.tree.map(lambda a: np.zeros(a.shape, a.dtype) if isinstance(a, jax.ShapeDtypeStruct) else a,
                             template[2])  # fmt: skip
        state = {**state, "2": serialization.to_state_dict(value)}
    params = serialization.from_state_dict(template, state)
    return jax.tree.map(lambda a: np.asarray(a, np.float32) if np.asarray(a).dtype == np.float16 else a, params)


def export_policy(src: str, dst: str, extra_meta: dict | None = None, with_value: bool = False) -> None:
    """Ship a checkpoint: normaliser (float32) + policy (float16), no value network; JSON beside it.

    ``with_value``: keep the value network too (float16), for a training
    state that the next run resumes from with a trained critic.
    """
    with open(src, "rb") as f:
        state = serialization.msgpack_restore(f.read())
    def half(t):
        return jax.tree.map(lambda a: np.asarray(a).astype(np.float16) if np.asarray(a).dtype == np.float32 else a, t)

    out = {"0": state["0"], "1": half(state["1"])}
    if with_value:
        out["2"] = half(state["2"])
    os.makedirs(os.path.dirname(dst) or ".", exist_ok=True)
    with open(dst, "wb") as f:
        f.write(serialization.msgpack_serialize(out))
    with open(os.path.splitext(src)[0] + ".json") as f:
        meta = json.load(f)
    meta.update({"exported_from": src, "policy_dtype": "float16",
                 "value_network": "float16" if with_value else "not shipped"}, **(extra_meta or {}))  # fmt: skip
    with open(os.path.splitext(dst)[0] + ".json", "w") as f:
        json.dump(meta, f, indent=2, default=str)


def params_template(cfg: ConfigDict, obs_size: int, action_size: int, abstract: bool = False):
    """(normaliser, policy, value) at their initial values; ``abstract``: shapes only.

    An abstract template (``jax.ShapeDtypeStruct`` leaves) is enough to load a
    checkpoint for evaluation and skips the networks' eager initialisation
    (about 9 s on a CPU); ``load_params`` gives its value net zeros if the
    file has none.
    """
    nets = make_networks(cfg, obs_size, action_size)
    key = jax.random.PRNGKey(0)
    spec = jax.ShapeDtypeStruct((obs_size,), jnp.float32)
    norm = running_statistics.init_state(spec)
    if abstract:
        return (norm, jax.eval_shape(nets.policy_network.init, key), jax.eval_shape(nets.value_network.init, key))
    return (norm, nets.policy_network.init(key), nets.value_network.init(key))


def make_policy_fn(cfg: ConfigDict, params, obs_size: int, action_size: int, deterministic: bool = True):
    nets = make_networks(cfg, obs_size, action_size)
    return ppo_networks.make_inference_fn(nets)(params[:2], deterministic=deterministic)


def check_devices(cfg: ConfigDict) -> int:
    """Devices Brax PPO will train on (this host's, capped, x processes); clear errors for bad splits."""
    p = cfg.ppo
    local = jax.local_device_count()
    if int(p.max_devices_per_host) > 0:
        local = min(local, int(p.max_devices_per_host))
    n = local * jax.process_count()
    if int(p.num_envs) % n:
        raise ValueError(f"ppo.num_envs={p.num_envs} must be a multiple of the {n} training devices")
    if int(p.batch_size) * int(p.num_minibatches) % int(p.num_envs):
        raise ValueError(f"ppo.batch_size x ppo.num_minibatches = {int(p.batch_size) * int(p.num_minibatches)} "
                         f"must be a multiple of ppo.num_envs={p.num_envs}")  # fmt: skip
    if int(p.batch_size) % n:
        raise ValueError(f"ppo.batch_size={p.batch_size} must be a multiple of the {n} training devices")
    return n


def has_value_network(path: str) -> bool:
    with open(path, "rb") as f:
        return "2" in serialization.msgpack_restore(f.read())


def _read_state(path: str, obs_size: int, widen_stats=None) -> dict:
    """A checkpoint's state dict, widened to ``obs_size`` inputs when it has fewer and ``widen_stats``
    (old size -> (mean, std) of the new inputs) is given; ValueError otherwise."""
    with open(path, "rb") as f:
        state = serialization.msgpack_restore(f.read())
    old = int(np.asarray(state["0"]["mean"]).shape[0])
    if old == obs_size:
        return state
    if old > obs_size or widen_stats is None:
        raise ValueError(f"{path!r} takes {old} observation inputs, the env gives {obs_size}: a policy "
                         f"resumes with more reference frames (env.ref_lookahead_extra), never fewer")  # fmt: skip
    return widen_observation(state, obs_size, *widen_stats(old))


def restore_params(cfg: ConfigDict, obs_size: int, action_size: int, resume: str, value_from: str | None = None,
                   widen_stats=None):  # fmt: skip
    """(normaliser, policy, value) to continue from: all from ``resume``, or the
    policy from ``resume`` and normaliser + value network from ``value_from``.
    ``widen_stats`` (old size -> (mean, std) of the added inputs): lets a checkpoint
    with a smaller observation resume (``widen_observation``)."""
    tmpl = params_template(cfg, obs_size, action_size)
    params = load_params(resume, tmpl, _read_state(resume, obs_size, widen_stats))
    if value_from:
        if not has_value_network(value_from):
            raise ValueError(f"--value-from {value_from!r} holds no value network (a policy-only export)")
        other = load_params(value_from, tmpl, _read_state(value_from, obs_size, widen_stats))
        params = (other[0], params[1], other[2])
    return params


def observation_stats(env, first: int, num: int = 1024, seed: int = 0):
    """(mean, std) of observation inputs [first:] over ``num`` reset states of ``env`` (random
    frames, the training noise): the normaliser's start for inputs a resumed policy never saw."""
    keys = jax.random.split(jax.random.PRNGKey(seed), num)
    obs = np.asarray(jax.jit(jax.vmap(env.reset))(keys).obs, np.float64)[:, first:]
    return obs.mean(0), np.maximum(obs.std(0), 1e-3)


LR_SCHEDULES = {"fixed": "NONE", "adaptive_kl": "ADAPTIVE_KL"}


def run_seed(seed: int, prior_steps: int) -> int:
    """PPO's seed for a run that resumes after ``prior_steps`` env steps: ``seed`` itself for a fresh run.

    Brax PPO draws every random number of a run (the envs' first states and
    their reset keys, the action noise, the minibatch shuffles) from its
    seed. With one fixed seed, each resumed GPU call replayed the first
    call's draws; mixing in the steps gives each call its own, while two
    arms of an A/B that resume one checkpoint still share theirs (common
    random numbers). A 31-bit value, deterministic.
    """
    if prior_steps <= 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(prior_steps)]).generate_state(1)[0] >> 1)


def lr_schedule(p: ConfigDict) -> str:
    """Brax's name for ``ppo.lr_schedule``, checked with the rate bounds; ValueError if bad."""
    if p.lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"ppo.lr_schedule {p.lr_schedule!r}: expected one of {sorted(LR_SCHEDULES)}")
    if p.lr_schedule == "adaptive_kl":
        if not 0 < float(p.lr_min) <= float(p.learning_rate) <= float(p.lr_max):
            raise ValueError(f"ppo.lr_schedule adaptive_kl needs 0 < lr_min <= learning_rate <= lr_max, got "
                             f"{p.lr_min}, {p.learning_rate}, {p.lr_max}")  # fmt: skip
        if not float(p.desired_kl) > 0:
            raise ValueError(f"ppo.desired_kl must be > 0, got {p.desired_kl}")
    return LR_SCHEDULES[p.lr_schedule]


def train(cfg: ConfigDict, out_dir: str, resume: str | None = None, log=print, clips=None, env=None,
          value_from: str | None = None):  # fmt: skip
    """Run PPO; returns (params, summary dict). Checkpoints go to out_dir.

    ``clips`` (list of (root_trans, rotmats)) replaces the bank; ``env`` (any
    Brax Env keeping a PRNG key in ``info['rng']``) replaces the tracking env.
    """
    _ensure_device_put_replicated()
    num_devices = check_devices(cfg)
    check_push(cfg.push)
    if env is None:
        spec = hu.build(cfg.env.humanoid)
        if clips is None:
            clips, infos = load_clips(cfg, spec)
        else:
            infos = [{"name": f"clip{i}"} for i in range(len(clips))]
        ref = reflib.build_reference(spec, clips, fps=cfg.env.control_hz, ground_feet=cfg.data.ground_feet)
        weights = load_hard_clip_weights(cfg, [i.get("name", "") for i in infos])
        fweights = load_hard_frame_weights(cfg, infos, [len(r) for r, _ in clips])
        env = envlib.TrackingEnv(ref, cfg.env, spec, clip_weights=weights, frame_weights=fweights)
        log(f"{len(clips)} clips, {ref.num_frames} frames")
        if fweights is not None:
            hot = fweights > 1.0
            p = envlib.reset_frame_probs(ref, fweights, weights)
            p0 = envlib.reset_frame_probs(ref, np.ones_like(fweights), weights)
            log(f"hard frames ({cfg.data.hard_frames.eval}, boost {float(cfg.data.hard_frames.boost):g}, lead "
                f"{float(cfg.data.hard_frames.lead_s):g} s): {hot.mean():.0%} of the frames; resets there "
                f"{p[hot].sum():.0%} (without: {p0[hot].sum():.0%})")  # fmt: skip
        if weights is not None:
            hard = weights > 1.0
            now = envlib.reset_probs(ref, weights)[hard].sum()
            before = envlib.reset_probs(ref, np.ones_like(weights))[hard].sum()
            log(f"hard clips ({cfg.data.hard_clips.eval}, boost {float(cfg.data.hard_clips.boost):g}): "
                f"weights {weights.min():.2f}-{weights.max():.2f}; resets on clips the policy lost: "
                f"{now:.0%} (uniform: {before:.0%})")  # fmt: skip
        if float(cfg.push.prob) > 0:
            env = PushWrapper(env, cfg.push)
            log(f"pushes: p {float(cfg.push.prob):.4f} per control step, "
                f"{float(cfg.push.speed_min)}-{float(cfg.push.speed_max)} m/s")
    else:
        infos, weights, fweights = [], None, None
    obs_size, act_size = env.observation_size, env.action_size
    prior_steps, restore = 0, None
    if resume:
        widened = {}

        def widen_stats(old):  # once, though resume and value_from may both need it
            if old not in widened:
                widened[old] = observation_stats(env, old)
            return widened[old]

        restore = restore_params(cfg, obs_size, act_size, resume, value_from, widen_stats)
        if widened:
            log(f"observation widened from {min(widened)} to {obs_size} inputs (reference frames "
                f"{envlib.lookahead_offsets(cfg.env)}): the new ones start at zero weight, normalised by "
                f"their statistics over 1024 reset states")  # fmt: skip
        with open(os.path.splitext(resume)[0] + ".json") as f:
            prior_steps = int(json.load(f).get("total_env_steps", 0))
        log(f"resuming from {resume} ({prior_steps} env steps so far)"
            + (f"; normaliser and value network from {value_from}" if value_from else ""))
    seed = run_seed(int(cfg.seed), prior_steps)
    log(f"obs {obs_size}, act {act_size}; {num_devices} x {jax.devices()[0].device_kind}; seed {seed}")
    t0 = time.time()
    history = []
    meta_base = {
        "config": cfg.to_dict(), "clips": [i.get("name", "") for i in infos], "device": str(jax.devices()[0]),
        "devices": num_devices, "processes": jax.process_count(), "host": platform.node(),
        "obs_size": obs_size, "action_size": act_size, "seed": seed,
        "reset_weights": None if weights is None else [round(float(w), 4) for w in weights],
        "hard_frames_share": None if fweights is None else round(float((fweights > 1.0).mean()), 4),
    }  # fmt: skip

    def progress(step, metrics):
        el = time.time() - t0
        row = {"step": int(step) + prior_steps, "wall_s": el,
               **{k: float(v) for k, v in metrics.items() if np.ndim(v) == 0}}  # fmt: skip
        # Evaluation rows carry eval/*; training-episode rows (when evals are
        # off to save their compile) carry episode/*.
        src = "eval" if "eval/episode_reward" in row else "episode"
        if src == "episode" and "episode/sum_reward" not in row:
            return  # an evaluation slot with evals switched off: nothing to show
        history.append(row)
        ep_len = row.get("eval/avg_episode_length", row.get("episode/length", float("nan")))
        reward = row.get("eval/episode_reward", row.get("episode/sum_reward", float("nan")))
        err_mm = 1000 * row.get(f"{src}/{'episode_' if src == 'eval' else ''}mean_err", float("nan")) / max(ep_len, 1)
        sps = row.get("training/sps", row.get("episode/sps", 0.0))
        # PPO's step, where the row has it (training-metric rows): KL per update and the rate it ran at
        kl = row.get("episode/kl_mean", row.get("training/kl_mean"))
        lr = row.get("episode/learning_rate", row.get("training/learning_rate"))
        step_size = (f"  kl {kl:6.3f}" if kl is not None else "") + (f"  lr {lr:.2e}" if lr is not None else "")
        log(f"[{el:7.1f}s] {src:7s} steps {row['step']:>11,}  sps {sps:9.0f}  reward {reward:8.2f}  "
            f"ep_len {ep_len:6.1f}  mean_err {err_mm:6.1f} mm{step_size}")  # fmt: skip

    trained = [0]  # env steps of this run so far, as PPO reports them with each checkpoint

    def on_params(step, make_policy, params):
        trained[0] = max(trained[0], int(step))
        meta = {**meta_base, "total_env_steps": int(step) + prior_steps, "wall_s": time.time() - t0,
                "history": history}  # fmt: skip
        save_params(os.path.join(out_dir, "policy_latest.msgpack"), params, meta)

    p = cfg.ppo
    schedule = lr_schedule(p)
    make_policy, params, _ = ppo.train(
        environment=env, num_timesteps=int(p.num_timesteps), num_envs=int(p.num_envs),
        episode_length=int(p.episode_length), wrap_env_fn=wrap_for_training, unroll_length=int(p.unroll_length),
        batch_size=int(p.batch_size), num_minibatches=int(p.num_minibatches),
        num_updates_per_batch=int(p.num_updates_per_batch), learning_rate=float(p.learning_rate),
        entropy_cost=float(p.entropy_cost), discounting=float(p.discounting), gae_lambda=float(p.gae_lambda),
        clipping_epsilon=float(p.clipping_epsilon), reward_scaling=float(p.reward_scaling),
        max_grad_norm=float(p.max_grad_norm), normalize_observations=True, num_evals=int(p.num_evals),
        num_eval_envs=int(p.num_eval_envs), network_factory=network_factory(cfg), seed=seed,
        progress_fn=progress, policy_params_fn=on_params, restore_params=restore, run_evals=bool(p.run_evals),
        log_training_metrics=bool(p.log_training_metrics), training_metrics_steps=int(p.training_metrics_steps),
        max_devices_per_host=int(p.max_devices_per_host) or None, learning_rate_schedule=schedule,
        desired_kl=float(p.desired_kl), learning_rate_schedule_min_lr=float(p.lr_min),
        learning_rate_schedule_max_lr=float(p.lr_max),
    )  # fmt: skip
    # the steps PPO ran, not the last logged row: a short run may log no row (training metrics every
    # ppo.training_metrics_steps), and its checkpoint must still count what it trained
    steps = max(history[-1]["step"] if history else prior_steps, prior_steps + trained[0])
    summary = {**meta_base, "total_env_steps": steps,
               "wall_s": time.time() - t0, "history": history}  # fmt: skip
    save_params(os.path.join(out_dir, "policy_latest.msgpack"), params, summary)
    return params, summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=os.path.join("experiments", "train_policy_cpu.py"))
    ap.add_argument("--out", default=os.path.join("runs", "policy"))
    ap.add_argument("--resume", default=None, help="a policy_latest.msgpack to continue from")
    ap.add_argument("--value-from", default=None, help="take normaliser + value network from this checkpoint")
    ap.add_argument("--set", nargs="*", default=[], help="config overrides key.sub=value")
    a = ap.parse_args(argv)
    from mjxmocap import parallel

    parallel.initialize_distributed()  # several processes (JAX_COORDINATOR_ADDRESS, SLURM, MPI); else nothing
    try:
        cfg = apply_overrides(load_config_file(a.config), a.set)
        check_devices(cfg)
        lr_schedule(cfg.ppo)
        check_hard_clips(cfg)
        if a.resume and not os.path.exists(a.resume):
            raise ValueError(f"--resume {a.resume!r} does not exist")
        if a.value_from and (not a.resume or not os.path.exists(a.value_from)):
            raise ValueError("--value-from needs --resume and an existing checkpoint")
        if a.value_from and not has_value_network(a.value_from):
            raise ValueError(f"--value-from {a.value_from!r} holds no value network (a policy-only export)")
    except (ValueError, KeyError, AttributeError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from mjxmocap.physics import cphysics

    # env.physics=mujoco_c: a diverging env is counted, not one MuJoCo line per env and step
    with cphysics.collect_warnings() as warned:
        train(cfg, a.out, a.resume, value_from=a.value_from)
    if warned:
        print(cphysics.warnings_line(warned))
    return 0


if __name__ == "__main__":
    sys.exit(main())
