"""How far is the reference the policy follows from the truth? The training noise model against the capture.

    python -m experiments.reference_error [--seeds 0,1 | none] [--draws 4] [--drift 0,0.1,0.2]
        [--set KEY=VALUE ...] [--max-frames 300] [--out experiments/results/reference_error.json]

The tracking policy trains on references corrupted by ``physics.noise``
(per-hinge jitter of 0.04 rad, slow root drift of a few cm, rare outlier
frames: the "documented noise" of the judge's noisy splits), while the
reward compares the simulation with the clean reference. In a capture it
follows the kinematic estimate instead (the ``kin`` output of
``mjxmocap.evaluate``: filtered, at the last denoising step). If the two
differ in size or in kind, the noisy training teaches the policy to hold
against something other than what it meets.

On the 8 held-out bank clips (300 frames):

- **noise model**: each clip's judged reference (``physics.evaluate.judged_reference``,
  the shipped policy's config), corrupted by ``noise.corrupt_qpos`` as in a
  noisy training episode (the episode switch on), ``--draws`` episodes per
  clip, the 24 joints by the skeleton's FK, against the clean reference's;
  ``--drift`` also measures it with ``noise.pose_drift_rad`` at those values
  (slow per-hinge offsets, off in every policy trained so far), and ``--set``
  changes other keys of the noise config for every value measured (e.g.
  ``joint_sigma=0.02``, half the jitter);
- **capture**: ``mjxmocap.evaluate``'s bank capture (full mode, the true
  camera, shipped weights, the CPU's default engine), its kinematic output
  against the ground truth, one run per seed (``--seeds none``: the noise
  model alone, in seconds).

Figures, pooled over every clip's frames:

- ``mean_joint_distance_mm``: mean over joints of the distance (MPJPE in the
  world: the root's error included); ``share_over_0.1m`` / ``_0.2m``: frames
  whose mean distance is over 0.1 m / 0.2 m (0.2 m is the capture's reset
  distance);
- ``pose_error_mm``: the same with both poses moved to a common pelvis
  (the pose's error without the root's);
- ``root_xy_mm`` / ``root_z_mm``: the pelvis's horizontal and vertical offset;
- ``speed_error_mm``: e_s, mean over joints of | |p[t+1]-p[t]| - |g[t+1]-g[t]| | per frame;
- ``foot_sliding_mm``: how far the followed reference's feet travel (xy) per
  frame where the true feet are planted (``eval.metrics.foot_sliding``'s rule);
- ``pose_error_lag{1,5,15}_corr``: how long a pose error lasts, the
  correlation of the pelvis-relative error vectors with themselves k frames
  later (0 for errors that change every frame, 1 for a fixed offset).

Nothing here trains or judges a policy; it says what the noise model would
have to look like to resemble the estimates. Writes the JSON and a plot
beside it (.png).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap.eval import metrics as M  # noqa: E402

LAGS = (1, 5, 15)


def clip_errors(pred: np.ndarray, gt: np.ndarray) -> dict:
    """Per-frame error arrays of one clip: pred, gt [T, J, 3] m (joint 0 the pelvis)."""
    pred, gt = np.asarray(pred, np.float64), np.asarray(gt, np.float64)
    if pred.shape != gt.shape or pred.ndim != 3 or pred.shape[-1] != 3:
        raise ValueError(f"pred and gt must both be [T, J, 3], got {pred.shape} and {gt.shape}")
    dist = np.linalg.norm(pred - gt, axis=-1).mean(-1)
    rel = (pred - pred[:, :1]) - (gt - gt[:, :1])  # the pose's error, pelvis on pelvis
    root = pred[:, 0] - gt[:, 0]
    sp = lambda x: np.linalg.norm(np.diff(x, axis=0), axis=-1)  # noqa: E731
    # foot sliding as eval.metrics.foot_sliding counts it: the followed foot's xy travel over the frame
    # pairs where the true foot moves under 1 cm (planted); one value per planted (pair, foot)
    feet = list(M.FOOT_JOINTS)
    still = sp(gt[:, feet]) < 0.01
    slide = np.linalg.norm(np.diff(pred[:, feet, :2], axis=0), axis=-1)[still]
    return {"dist": dist, "pose": np.linalg.norm(rel, axis=-1).mean(-1),
            "root_xy": np.linalg.norm(root[:, :2], axis=-1), "root_z": np.abs(root[:, 2]),
            "speed": np.abs(sp(pred) - sp(gt)).mean(-1), "slide": slide, "rel": rel}  # fmt: skip


def lag_correlation(rels: list[np.ndarray], lag: int) -> float:
    """Pooled correlation of error vectors [T, J, 3] with themselves ``lag`` frames later."""
    num = a2 = b2 = 0.0
    for r in rels:
        if len(r) <= lag:
            continue
        a, b = r[:-lag].reshape(len(r) - lag, -1), r[lag:].reshape(len(r) - lag, -1)
        num += float((a * b).sum())
        a2 += float((a * a).sum())
        b2 += float((b * b).sum())
    return num / np.sqrt(a2 * b2) if a2 > 0 and b2 > 0 else float("nan")


def summarise(errs: list[dict]) -> dict:
    """Pooled figures (mm, shares) over the per-clip error arrays of ``clip_errors``."""
    cat = lambda k: np.concatenate([e[k] for e in errs])  # noqa: E731
    d = cat("dist")
    out = {"frames": int(d.size), "mean_joint_distance_mm": 1000 * float(d.mean()),
           "median_joint_distance_mm": 1000 * float(np.median(d)),
           "share_over_0.1m": float((d > 0.1).mean()), "share_over_0.2m": float((d > 0.2).mean()),
           "pose_error_mm": 1000 * float(cat("pose").mean()), "root_xy_mm": 1000 * float(cat("root_xy").mean()),
           "root_z_mm": 1000 * float(cat("root_z").mean()),
           "speed_error_mm": 1000 * float(cat("speed").mean()),
           "foot_sliding_mm": 1000 * float(cat("slide").mean()) if cat("slide").size else float("nan")}  # fmt: skip
    for k in LAGS:
        out[f"pose_error_lag{k}_corr"] = lag_correlation([e["rel"] for e in errs], k)
    return out


def noise_model_errors(max_frames: int, draws: int, seed: int = 0, pose_drift_rad: float = 0.0,
                       noise_set=()):  # fmt: skip
    """(per-clip errors, clip names, noise config) of the training noise model on the held-out clips
    (the shipped policy's config; ``pose_drift_rad`` sets ``noise.pose_drift_rad``, then ``noise_set``,
    ``KEY=VALUE`` strings, the noise config's other keys; ValueError for a bad one)."""
    from mjxmocap.body import humanoid as hu
    from mjxmocap.body import kinematics as kin
    from mjxmocap.body import skeleton as sk
    from mjxmocap.physics import evaluate as ev
    from mjxmocap.physics import noise as noise_lib

    cfg = ev.load_policy(ev.DEFAULT_POLICY)[0]
    spec = hu.build(cfg.env.humanoid)
    # the documented noise, as judged, with the drift and the --set keys (env-level noise.KEY=VALUE)
    keys = (kv.removeprefix("noise.") for kv in noise_set)  # joint_sigma=0.02 or noise.joint_sigma=0.02
    env_set = (f"noise.pose_drift_rad={float(pose_drift_rad)}", *(f"noise.{kv}" for kv in keys))
    ncfg = ev.judged_env_config(cfg.env, env_set).noise
    ref, names = ev.judged_reference(cfg, spec, "heldout", 1.0, max_frames)
    hinge = np.asarray(spec.hinge_qpos_adr).reshape(-1)
    offsets = jnp.asarray(sk.scaled_offsets(spec.shape), jnp.float32)

    def bodies(q):  # [T, 76] -> [T, 24, 3]
        return jax.vmap(lambda x: kin.forward_kinematics(*hu.pose_from_qpos(spec, x), offsets)[0])(q)

    @jax.jit
    def corrupt(key, q):  # a noisy training episode over one clip's qpos [T, 76]
        params = noise_lib.episode_params(ncfg, key).at[0].set(1.0)  # the switch on: a noisy episode
        frames = jnp.arange(q.shape[0])
        noisy = jax.vmap(lambda x, f: noise_lib.corrupt_qpos(ncfg, key, params, x, f, hinge, float(ref.fps)))(q, frames)
        return bodies(noisy), bodies(q)

    errs, key = [], jax.random.PRNGKey(seed)
    for c in range(len(names)):
        s, n = int(ref.clip_start[c]), int(ref.clip_len[c])
        q = jnp.asarray(ref.qpos[s : s + n])
        for d in range(draws):
            noisy, clean = corrupt(jax.random.fold_in(key, c * 1000 + d), q)
            errs.append(clip_errors(np.asarray(noisy), np.asarray(clean)))
    return errs, names, ncfg.to_dict()


def capture_errors(seeds, max_frames: int) -> tuple[dict[int, list[dict]], dict]:
    """Per seed, the per-clip errors of the capture's kinematic output against the ground truth."""
    from mjxmocap.capture import pipeline as P

    reset = float(P.default_config().fail_distance)  # the capture's defaults, as make demo runs it
    out = H.capture_sweep("fail_distance", "reset_distance", [reset], ["full"], seeds, max_frames, 16, per_frame=True)
    by_seed, overall = {}, {}
    for r in out["runs"].values():
        errs = []
        for c in r["clips"]:
            f = c.pop("frames_out")
            errs.append(clip_errors(f["kin"], f["gt"]))
        by_seed[r["seed"]] = errs
        overall[r["seed"]] = {"kin": r["overall"]["kin"], "sim_success_frames": r["overall"]["sim"]["success_frames"]}
    return by_seed, overall


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    noise_set = res.get("noise_set") or []
    rows = [(f"noise model, drift {d} rad" if float(d) or noise_set else "noise model (trained on)", v)
            for d, v in res["noise_model"].items()]
    rows += [(f"capture, seed {s}", v) for s, v in res["capture"].items()]
    keys = [("mean_joint_distance_mm", "joint distance"), ("pose_error_mm", "pose (pelvis-aligned)"),
            ("root_xy_mm", "pelvis xy"), ("root_z_mm", "pelvis z"),
            ("speed_error_mm", "speed error / frame"), ("foot_sliding_mm", "planted feet slide / frame")]  # fmt: skip
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    w = 0.8 / len(rows)
    for i, (name, v) in enumerate(rows):
        ax[0].bar(np.arange(len(keys)) + i * w, [v[k] for k, _ in keys], w, label=name)
        ax[1].plot(LAGS, [v[f"pose_error_lag{k}_corr"] for k in LAGS], "o-", label=name)
    ax[0].set_xticks(np.arange(len(keys)) + 0.4 - w / 2, [t for _, t in keys], rotation=20, ha="right")
    ax[0].set_ylabel("mm")
    ax[0].set_title("the followed reference's error (held-out clips)")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("lag (frames, 30 fps)")
    ax[1].set_ylabel("correlation of the pose error with itself")
    ax[1].set_ylim(-0.1, 1.05)
    ax[1].set_title("how long an error lasts")
    ax[1].legend(fontsize=8)
    if noise_set:
        fig.suptitle("noise model with " + ", ".join(noise_set), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.reference_error", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--seeds", default="0,1", help="capture seeds (observations and the capture's key); "
                    "'none': the noise model alone")
    ap.add_argument("--draws", type=int, default=4, help="noisy episodes per clip for the noise model")
    ap.add_argument("--drift", default="0", help="noise.pose_drift_rad values to measure the noise model at "
                    "(0 = the noise every policy so far trained with)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="other noise config keys for every measured value, e.g. joint_sigma=0.02")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--out", default=os.path.join("experiments", "results", "reference_error.json"))
    a = ap.parse_args(argv)
    try:
        seeds = [] if a.seeds.strip().lower() == "none" else H.parse_list(a.seeds, int)
        drifts = H.parse_list(a.drift, float)
        if (not seeds and a.seeds.strip().lower() != "none") or not drifts or min(drifts) < 0 or a.draws < 1 \
                or a.max_frames < 2:  # fmt: skip
            raise ValueError("need at least one seed (or 'none') and one --drift >= 0, --draws >= 1 "
                             "and --max-frames >= 2")
        for kv in a.set:
            if "=" not in kv:
                raise ValueError(f"--set {kv!r}: expected KEY=VALUE")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    res = {"max_frames": a.max_frames, "draws": a.draws, "noise_set": list(a.set), "noise_model": {}}
    for d in drifts:
        try:
            nerrs, names, ncfg = noise_model_errors(a.max_frames, a.draws, pose_drift_rad=d, noise_set=a.set)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        res["noise_model"][str(d)] = {**summarise(nerrs), "noise_config": ncfg}
        print(f"noise model, pose drift {d} rad ({len(names)} clips x {a.draws} episodes):", res["noise_model"][str(d)])
    res["clips"] = names
    by_seed, overall = capture_errors(seeds, a.max_frames) if seeds else ({}, {})
    res["capture"] = {s: summarise(e) for s, e in by_seed.items()}
    res["capture_overall"] = overall
    for s, v in res["capture"].items():
        print(f"capture, seed {s}: {v}")
    H.write_result(res, a.out, "experiments.reference_error", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
