"""Evaluate a tracking policy on every clip of the train and held-out splits.

    python -m mjxmocap.physics.evaluate [--policy assets/policy/tracking_policy.msgpack]
        [--splits train,heldout] [--max-frames 0] [--pd-only] [--physics mjx|mujoco_c]
        [--speed 1.0] [--push 0] [--out experiments/results/policy_eval.json]

Each clip is tracked from its first frame to its last with the deterministic
policy, once with the clean reference and once with the documented reference
noise (physics/noise.py, every episode noisy), all clips in one jitted,
vmapped rollout (clean and noisy share its compiled program: the noise
switch is an argument). Per clip and overall it reports: success (UHC/PHC rule: the
clip fails as soon as the mean body distance to the clean reference exceeds
0.5 m), the frames tracked before that failure (the clip's steps, length - 1, when
none), mean body-position error (mm, over the frames before a failure;
per clip also its median, the pelvis's error and the pose's about the
pelvis, and overall each weighted by the frames scored as well as per clip),
foot sliding (mm/frame where the reference foot is planted) and ground
penetration of the foot soles (mean depth mm, share of frames > 5 mm).
No helper forces exist in the env; every result says so. ``--speed`` plays
every clip that many times as fast (reference.retime_clip) before it is
tracked: what a policy does with a tempo it did not see.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.body import humanoid as hu
from mjxmocap.config import apply_overrides
from mjxmocap.eval import metrics as M
from mjxmocap.jsonio import dump_json
from mjxmocap.physics import cphysics
from mjxmocap.physics import env as envlib
from mjxmocap.physics import noise as noise_lib
from mjxmocap.physics import reference as reflib
from mjxmocap.physics import train as trainlib

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_POLICY = os.path.join(REPO, "assets", "policy", "tracking_policy.msgpack")
SUCCESS_DISTANCE = 0.5


def check_checkpoint_files(path: str, what: str = "model file") -> None:
    """Raise a ValueError naming what is missing: the checkpoint or the JSON beside it (its config)."""
    meta_path = os.path.splitext(path)[0] + ".json"
    if not os.path.exists(path):
        raise ValueError(f"{what} {path!r} not found")
    if not os.path.exists(meta_path):
        raise ValueError(f"{what} {path!r} has no {os.path.basename(meta_path)!r} beside it: that JSON holds "
                         "its config (network sizes, training data); copy it along with the .msgpack")


def load_policy(path: str):
    """(config, params, obs_size, action_size) of a saved policy (msgpack + json)."""
    meta_path = os.path.splitext(path)[0] + ".json"
    check_checkpoint_files(path, "policy")
    with open(meta_path) as f:
        meta = json.load(f)
    cfg = trainlib.default_config().copy_and_resolve_references()
    _merge(cfg, meta["config"])
    if "ground_feet" not in meta["config"].get("data", {}):
        cfg.data.ground_feet = False  # trained before references were grounded: as it was trained
    if "max_unsupported_s" not in meta["config"].get("data", {}):
        cfg.data.max_unsupported_s = 0.0  # trained on whole clips: judged on them, as before
    obs, act = int(meta["obs_size"]), int(meta["action_size"])
    params = trainlib.load_params(path, trainlib.params_template(cfg, obs, act, abstract=True))
    return cfg, params, obs, act, meta


def _merge(cfg, d):
    """Write a saved config dict into a (default) ConfigDict, keeping types."""
    for k, v in d.items():
        if k not in cfg:
            continue
        if isinstance(v, dict):
            _merge(cfg[k], v)
        else:
            cur = cfg[k]
            cfg[k] = tuple(v) if isinstance(cur, tuple) else type(cur)(v) if cur is not None else v


def make_rollout(env: envlib.TrackingEnv, policy, num_steps: int, push=None):
    """Jitted ``f(noisy, seed) -> (pos, sole, frame)``: every clip of env.ref
    tracked from its frame 0 for num_steps steps (vmapped over clips).

    ``noisy`` is traced (the episode's noise switch, ``noise_params[0]``; 0
    leaves the reference untouched), so the clean and the noisy evaluation
    run one compiled program. ``push`` (a ``push`` config of physics.train,
    or None): shove the humanoid as training does (train.PushWrapper); the
    shoves are a function of (seed, clip, frame), so the clean and the noisy
    run get the same ones.
    """
    ref = env.ref
    n = ref.num_clips
    step = trainlib.PushWrapper(env, push).step if push is not None else env.step

    def start(c, key, noisy):
        s = env.reset(key)
        f = ref.clip_start[c]
        data = env.data_at(ref.qpos[f], ref.qvel[f])
        info = {**s.info, "frame": f.astype(jnp.int32), "clip": c.astype(jnp.int32)}
        info["noise_params"] = info["noise_params"].at[0].set(noisy)
        return s.replace(pipeline_state=data, info=info, obs=env._observe(data, info))

    def one(c, key, noisy):
        s0 = start(c, key, noisy)

        def body(s, k):
            a, _ = policy(s.obs, k)
            s = step(s, a)
            d = s.pipeline_state
            out = (d.xpos[env._body], envlib.sole_lowest(env.spec, d.xpos, d.xmat), s.info["frame"])
            return s, out

        keys = jax.random.split(key, num_steps)
        _, (pos, sole, frame) = jax.lax.scan(body, s0, keys)
        return pos, sole, frame

    @jax.jit
    def run(noisy, seed):
        keys = jax.random.split(jax.random.PRNGKey(seed), n)
        return jax.vmap(one, in_axes=(0, 0, None))(jnp.arange(n), keys, jnp.float32(noisy))

    return run


def summarize(ref: reflib.Reference, pos, sole, frame, names) -> list[dict]:
    pos, sole, frame = np.asarray(pos), np.asarray(sole), np.asarray(frame)
    rows = []
    for c, name in enumerate(names):
        n = int(ref.clip_len[c])
        steps = n - 1
        p = pos[c, :steps]
        fr = frame[c, :steps]
        r = np.asarray(ref.body_pos)[fr]
        dist = np.linalg.norm(p - r, axis=-1).mean(-1)  # [steps]
        over = np.nonzero(dist > SUCCESS_DISTANCE)[0]
        fail = int(over[0]) if len(over) else steps
        ok = slice(0, max(fail, 1))
        # the pose alone: every body relative to the pelvis (body 0), in the world's axes
        local = np.linalg.norm((p[ok] - p[ok, :1]) - (r[ok] - r[ok, :1]), axis=-1).mean(-1)
        slide = float(M.foot_sliding(jnp.asarray(p[ok]), jnp.asarray(r[ok])))
        depth = np.maximum(-sole[c, :steps][ok], 0.0)
        rows.append({
            "clip": name, "frames": n, "success": bool(len(over) == 0),
            "failed_at_frame": None if not len(over) else fail,
            "frames_before_failure": fail,  # the clip's steps when it never fails
            "mean_body_error_mm": float(1000 * dist[ok].mean()),
            "median_body_error_mm": float(1000 * np.median(dist[ok])),
            "root_error_mm": float(1000 * np.linalg.norm(p[ok, 0] - r[ok, 0], axis=-1).mean()),
            "root_aligned_error_mm": float(1000 * local.mean()),
            "frames_scored": int(max(fail, 1)),
            "foot_sliding_mm": slide,
            "penetration_mm": float(1000 * depth.max(-1).mean()),
            "penetration_freq": float((depth.max(-1) > 0.005).mean()),
        })  # fmt: skip
    return rows


def overall(rows):
    """Means over clips; the ``*_by_frames_mm`` errors weigh each clip by the frames it was scored
    on (those before its failure), so a short clip that drifts off counts for its few frames."""
    if not rows:
        return {}
    n = np.array([r["frames_scored"] for r in rows], float)
    by_frames = lambda k: float(np.sum(n * [r[k] for r in rows]) / n.sum())  # noqa: E731
    return {
        "clips": len(rows),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "mean_frames_before_failure": float(np.mean([r["frames_before_failure"] for r in rows])),
        "mean_body_error_mm": float(np.mean([r["mean_body_error_mm"] for r in rows])),
        "body_error_by_frames_mm": by_frames("mean_body_error_mm"),
        "root_error_by_frames_mm": by_frames("root_error_mm"),
        "root_aligned_error_by_frames_mm": by_frames("root_aligned_error_mm"),
        "foot_sliding_mm": float(np.mean([r["foot_sliding_mm"] for r in rows])),
        "penetration_mm": float(np.mean([r["penetration_mm"] for r in rows])),
        "penetration_freq": float(np.mean([r["penetration_freq"] for r in rows])),
    }


def judged_reference(cfg, spec, split: str, speed: float = 1.0, max_frames: int = 0):
    """(Reference, clip names) of a split as the evaluation judges it: every clip, no mirrors, one
    speed, grounded and cut as the policy's config says, each clip capped at max_frames (0 = whole)."""
    dcfg = cfg.copy_and_resolve_references()
    dcfg.data.split = split
    dcfg.data.mirror = False
    dcfg.data.max_clips = 0
    dcfg.data.speeds = (float(speed),)
    clips, infos = trainlib.load_clips(dcfg, spec)
    if max_frames:
        clips = [(r[:max_frames], m[:max_frames]) for r, m in clips]
    ref = reflib.build_reference(spec, clips, fps=cfg.env.control_hz, ground_feet=dcfg.data.ground_feet)
    return ref, [i["name"] for i in infos]


def judged_env_config(env_cfg, env_set=()):
    """The env config a policy is judged with: its own, with the documented noise
    (noise.default_noise_config) whatever noise it trained with (e.g. noise.pose_drift_rad),
    so that every policy's noisy splits follow the same references; then the ``key=value``
    overrides (``--set``; noise.KEY=VALUE still changes the noise). ValueError for a bad one."""
    env_cfg = env_cfg.copy_and_resolve_references()
    env_cfg.noise = noise_lib.default_noise_config()
    if not env_set:
        return env_cfg
    try:
        return apply_overrides(env_cfg, list(env_set))
    except (KeyError, AttributeError) as e:
        raise ValueError(f"--set: the env config (physics.env.default_config) has no key {e.args[0]!s}") from None
    except ValueError as e:
        raise ValueError(f"--set: {e}") from None


def judged_env(ref: reflib.Reference, env_cfg, spec, physics: str) -> envlib.TrackingEnv:
    """The env a policy is judged in on ``ref``: ``env_cfg`` (a ``judged_env_config``) with the noise
    switched per episode (``noise_params[0]``: 0 clean, 1 noisy), no reset noise, on ``physics``."""
    ecfg = env_cfg.copy_and_resolve_references()
    ecfg.noise.enabled = True
    ecfg.init_hinge_noise = 0.0
    ecfg.physics = physics
    return envlib.TrackingEnv(ref, ecfg, spec)


def evaluate(policy_path: str, splits=("train", "heldout"), max_frames: int = 0, log=print,
             pd_only: bool = False, physics: str = "mjx", ground_feet: bool | None = None,
             cut_unsupported: bool | None = None, speed: float = 1.0, env_set: tuple = (),
             push: float = 0.0, push_speed: tuple = ()) -> dict:  # fmt: skip
    """pd_only: zero residual (PD servos on the reference alone, the policy's
    env config): the baseline that shows what the policy adds. physics: the
    engine the humanoid runs on, "mjx" (what the capture uses; the default
    whatever the policy trained on) or "mujoco_c" (same model, MuJoCo C).
    ground_feet: lift reference frames whose soles dip under the floor
    (reference.build_reference); None = as the policy's config says.
    cut_unsupported: judge the trackable segments of clips with stretches no
    flat floor holds (train.load_clips, data.max_unsupported_s) or whole
    clips; None = as the policy was trained. speed: every clip played that
    many times as fast (1 = as recorded, whatever the policy trained on).
    env_set: overrides ``key=value`` of the env config the policy trained
    with (e.g. ``velocity_feedforward=1`` with pd_only: what a servo change
    does before any policy trains on it). push: the chance per control step
    of a shove of the root (physics.train.PushWrapper, at the training
    config's push.speed_min-speed_max, 0.2-0.6 m/s): how a policy recovers from being knocked off its
    reference; 0 (the default) = no shoves, as the capture runs. push_speed:
    (lo, hi) m/s of the shoves instead of the training default."""
    if not speed > 0:
        raise ValueError(f"--speed must be > 0, got {speed}")
    if not 0.0 <= push <= 1.0:
        raise ValueError(f"--push is a probability per control step, in [0, 1]; got {push}")
    push_cfg = None
    if push > 0:
        push_cfg = trainlib.default_config().push.copy_and_resolve_references()
        push_cfg.prob = float(push)
        if push_speed:
            lo, hi = (float(v) for v in push_speed)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"--push-speed needs 0 <= LO <= HI, got {lo},{hi}")
            push_cfg.speed_min, push_cfg.speed_max = lo, hi
    cfg, params, obs_size, act_size, meta = load_policy(policy_path)
    cfg.env = judged_env_config(cfg.env, env_set)
    policy = trainlib.make_policy_fn(cfg, params, obs_size, act_size, deterministic=True)
    if pd_only:
        policy = lambda obs, key: (jnp.zeros(obs.shape[:-1] + (act_size,)), {})  # noqa: E731
    spec = hu.build(cfg.env.humanoid)
    if ground_feet is not None:
        cfg.data.ground_feet = bool(ground_feet)
    if cut_unsupported is not None:
        default = trainlib.default_config().data.max_unsupported_s
        cfg.data.max_unsupported_s = (cfg.data.max_unsupported_s or default) if cut_unsupported else 0.0
    results = {"policy": "none: zero residual, PD on the reference" if pd_only else os.path.relpath(policy_path, REPO),
               "policy_env_steps": None if pd_only else meta.get("total_env_steps"),
               "physics": physics, "policy_trained_on": cfg.env.physics,
               "reference_ground_feet": bool(cfg.data.ground_feet),
               "cut_unsupported_s": float(cfg.data.max_unsupported_s), "speed": float(speed),
               "helper_forces": "none (the env has no residual root force)", "device": str(jax.devices()[0]),
               "host": platform.node(), "success_rule": f"mean body distance <= {SUCCESS_DISTANCE} m on every frame",
               "env_overrides": list(env_set),
               "pushes": None if push_cfg is None else push_cfg.to_dict(),
               "noisy_reference": "physics.noise.default_noise_config (the documented noise) with env_overrides, "
                                  "every episode noisy",
               "splits": {}}  # fmt: skip
    for split in splits:
        ref, names = judged_reference(cfg, spec, split, speed, max_frames)
        env = judged_env(ref, cfg.env, spec, physics)
        run = make_rollout(env, policy, int(np.max(np.asarray(ref.clip_len))) - 1, push_cfg)
        for noisy in (False, True):
            t = time.time()
            out = run(float(noisy), 0)
            jax.block_until_ready(out)
            rows = summarize(ref, *out, names)
            key = f"{split}_{'noisy' if noisy else 'clean'}"
            results["splits"][key] = {"overall": overall(rows), "clips": rows, "wall_s": time.time() - t}
            log(f"\n== {key}: {len(rows)} clips, {time.time() - t:.1f} s")
            log(f"{'clip':34s} {'frames':>6s} {'ok':>3s} {'err mm':>8s} {'slide':>7s} {'pen mm':>7s}")
            for r in rows:
                log(f"{r['clip']:34s} {r['frames']:6d} {'yes' if r['success'] else 'NO':>3s} "
                    f"{r['mean_body_error_mm']:8.1f} {r['foot_sliding_mm']:7.2f} {r['penetration_mm']:7.2f}")
            o = results["splits"][key]["overall"]
            log(f"{'overall':34s} success {100 * o['success_rate']:.1f}%  "
                f"frames {o['mean_frames_before_failure']:.1f}  err {o['mean_body_error_mm']:.1f} mm  "
                f"slide {o['foot_sliding_mm']:.2f} mm  pen {o['penetration_mm']:.2f} mm")  # fmt: skip
            log(f"{'':34s} weighted by frames: err {o['body_error_by_frames_mm']:.1f} mm; pelvis "
                f"{o['root_error_by_frames_mm']:.1f} mm, pose about the pelvis "
                f"{o['root_aligned_error_by_frames_mm']:.1f} mm")  # fmt: skip
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=DEFAULT_POLICY)
    ap.add_argument("--splits", default="train,heldout")
    ap.add_argument("--max-frames", type=int, default=0, help="cap each clip (0 = whole clips)")
    ap.add_argument("--pd-only", action="store_true", help="baseline: zero residual, PD servos on the reference")
    ap.add_argument("--physics", default="mjx", choices=("mjx", "mujoco_c"),
                    help="engine: mjx (the capture's; default) or mujoco_c (same model, MuJoCo C, faster on CPUs)")
    ap.add_argument("--ground-feet", default=None, action=argparse.BooleanOptionalAction,
                    help="lift reference frames whose soles dip under the floor (default: the policy's config)")
    ap.add_argument("--cut-unsupported", default=None, action=argparse.BooleanOptionalAction,
                    help="judge the segments of clips left after cutting stretches no flat floor holds "
                         "(train.load_clips; default: as the policy was trained)")  # fmt: skip
    ap.add_argument("--speed", type=float, default=1.0,
                    help="play every clip this many times as fast (e.g. 1.25; default 1: as recorded)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="override the policy's env config, e.g. velocity_feedforward=1 (env.default_config)")
    ap.add_argument("--push", type=float, default=0.0, metavar="P",
                    help="shove the humanoid with chance P per control step, 0.2-0.6 m/s as in training "
                         "(physics.train.PushWrapper; default 0: none, as the capture runs)")  # fmt: skip
    ap.add_argument("--push-speed", default="", metavar="LO,HI",
                    help="the shoves' speed range in m/s (default: training's, physics.train push.speed_min/max)")
    ap.add_argument("--out", default=None, help="default experiments/results/policy_eval[_pd_only].json")
    a = ap.parse_args(argv)
    if a.out is None:
        a.out = os.path.join(REPO, "experiments", "results", f"policy_eval{'_pd_only' if a.pd_only else ''}.json")
    try:
        try:
            push_speed = tuple(float(v) for v in a.push_speed.split(",")) if a.push_speed else ()
        except ValueError:
            raise ValueError(f"--push-speed takes LO,HI in m/s, got {a.push_speed!r}") from None
        if len(push_speed) not in (0, 2):
            raise ValueError(f"--push-speed takes LO,HI in m/s, got {a.push_speed!r}")
        with cphysics.collect_warnings() as warned:
            res = evaluate(a.policy, tuple(a.splits.split(",")), a.max_frames, pd_only=a.pd_only, physics=a.physics,
                           ground_feet=a.ground_feet, cut_unsupported=a.cut_unsupported, speed=a.speed,
                           env_set=tuple(a.set), push=a.push, push_speed=push_speed)  # fmt: skip
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res["mujoco_warnings"] = dict(warned)
    if warned:
        print(cphysics.warnings_line(warned) + " (the 0.25 m rule then ends that episode)")
    args = argv if argv is not None else sys.argv[1:]
    res["command"] = " ".join(["python -m mjxmocap.physics.evaluate", *args])
    dump_json(a.out, res)
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
