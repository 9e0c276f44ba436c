"""Train the lifting VAE on bank windows with synthetic detections made on the fly.

    python -m mjxmocap.models.train_vae --config experiments/vae_cpu.py --out runs/vae \
        [--resume] [--set train.steps=2000]

Data: every window of ``model.window`` frames of the bank's train split
(plus mirrored copies) is a candidate; each step draws ``train.batch``
windows uniformly, a random camera and detector noise per window
(``vision.synthetic``), all inside the jitted step, so one compiled step
does data and update. Checkpoints are flax msgpack (no pickle) of params,
optimiser state, step and key, written every ``train.ckpt_every`` steps and
at the end to ``<out>/vae_latest.msgpack`` (+ a JSON with config and
metrics); ``--resume`` continues from it with the same data stream.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from flax import serialization, struct

from mjxmocap.config import apply_overrides, load_config_file  # noqa: F401 (re-exported)
from mjxmocap.eval import metrics as mt
from mjxmocap.models import vae as vaelib
from mjxmocap.motion.bank import MotionBank
from mjxmocap.vision import features as feat
from mjxmocap.vision import synthetic as syn

CKPT_NAME = "vae_latest.msgpack"


# Same file / override conventions as physics.train, kept here so this entry
# point does not import brax and MJX.
def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    c.model = vaelib.default_config().copy_and_resolve_references()
    c.obs = syn.default_obs_config().copy_and_resolve_references()
    c.data = ml_collections.ConfigDict()
    c.data.mirror = True
    c.data.max_clips = 0  # 0: all train clips
    c.train = ml_collections.ConfigDict()
    c.train.seed = 0
    c.train.batch = 64
    c.train.steps = 20_000
    c.train.lr = 1e-3
    c.train.lr_final_factor = 0.1  # cosine decay to lr x this
    c.train.warmup = 200
    c.train.grad_clip = 1.0
    c.train.log_every = 100
    c.train.ckpt_every = 1000
    c.eval = ml_collections.ConfigDict()
    c.eval.batch = 32
    c.eval.max_windows = 256  # non-overlapping held-out windows (0: all)
    c.eval.seed = 1234
    c.lock()
    return c


@struct.dataclass
class WindowData:
    """Concatenated clips: root_trans [N, 3], rot6d [N, 24, 6]; starts [M] of valid windows."""

    root_trans: jax.Array
    rot6d: jax.Array
    starts: jax.Array


@struct.dataclass
class TrainState:
    params: dict
    opt_state: optax.OptState
    step: jax.Array


def window_data(clips, window: int, stride: int = 1) -> WindowData:
    """Every window of ``window`` frames (every ``stride``) that stays inside one clip."""
    rts, r6s, starts, off = [], [], [], 0
    for m, _ in clips:
        n = int(m.num_frames)
        rts.append(np.asarray(m.root_trans))
        r6s.append(np.asarray(m.rot6d))
        if n >= window:
            starts.append(off + np.arange(0, n - window + 1, stride))
        off += n
    if not starts:
        raise ValueError(f"no clip has {window} frames")
    return WindowData(
        root_trans=jnp.asarray(np.concatenate(rts), jnp.float32),
        rot6d=jnp.asarray(np.concatenate(r6s), jnp.float32),
        starts=jnp.asarray(np.concatenate(starts), jnp.int32),
    )


def load_windows(cfg: ml_collections.ConfigDict, split: str = "train", mirror: bool | None = None, stride: int = 1):
    clips = MotionBank.load().clips(split, mirror=cfg.data.mirror if mirror is None else mirror)
    if cfg.data.max_clips and split == "train":
        clips = clips[: cfg.data.max_clips]
    shape = np.asarray(clips[0][0].shape)
    return window_data(clips, cfg.model.window, stride), shape


def make_batch_fn(cfg: ml_collections.ConfigDict, offsets, landmark_offsets, batch: int, *,
                  detections: bool = False) -> Callable:  # fmt: skip
    """batch_fn(data, key, starts=None) -> dict of a synthetic batch (pure; jit inside the step).

    Keys: feats, x, kp2d, kp2d_clean, conf, camera, root_trans_world. ``kp2d``
    is the clean projection (the VAE's reprojection target) or, with
    ``detections``, the noisy synthetic detections (the denoiser's
    projection-gradient input); ``kp2d_clean`` is always the clean one.
    ``starts`` picks the windows (default: ``batch`` random ones).
    """
    T = int(cfg.model.window)
    obs = cfg.obs

    def one(key, root_trans, rot6d):
        s = syn.synthesize(key, root_trans, rot6d, offsets, landmark_offsets, obs)
        return {
            "feats": feat.make_features(s.kp2d, s.conf, s.camera),
            "x": s.x,
            "kp2d": s.kp2d if detections else s.kp2d_clean,
            "kp2d_clean": s.kp2d_clean,
            "conf": s.conf,
            "camera": s.camera,
        }

    def windows(data: WindowData, starts):
        rt = jax.vmap(lambda s: jax.lax.dynamic_slice_in_dim(data.root_trans, s, T))(starts)
        r6 = jax.vmap(lambda s: jax.lax.dynamic_slice_in_dim(data.rot6d, s, T))(starts)
        return rt, r6

    def batch_fn(data: WindowData, key: jax.Array, starts=None):
        ki, ks = jax.random.split(key)
        if starts is None:
            starts = data.starts[jax.random.randint(ki, (batch,), 0, data.starts.shape[0])]
        rt, r6 = windows(data, starts)
        out = jax.vmap(one)(jax.random.split(ks, starts.shape[0]), rt, r6)
        out["root_trans_world"] = rt
        return out

    return batch_fn


def make_optimizer(cfg: ml_collections.ConfigDict) -> optax.GradientTransformation:
    t = cfg.train
    sched = optax.warmup_cosine_decay_schedule(
        0.0, t.lr, max(int(t.warmup), 1), max(int(t.steps), int(t.warmup) + 1), t.lr * t.lr_final_factor
    )
    return optax.chain(optax.clip_by_global_norm(t.grad_clip), optax.adam(sched))


def make_train_step(cfg: ml_collections.ConfigDict, offsets, landmark_offsets) -> tuple[Callable, Callable]:
    """(init_state(key) -> TrainState, step(state, data, key) -> (state, metrics)), step jitted."""
    init_vae, _, _ = vaelib.make_vae(cfg.model)
    loss_fn = vaelib.make_loss(cfg.model, offsets, landmark_offsets)
    batch_fn = make_batch_fn(cfg, offsets, landmark_offsets, int(cfg.train.batch))
    opt = make_optimizer(cfg)

    @jax.jit
    def init_state(key):
        params = init_vae(key)
        return TrainState(params=params, opt_state=opt.init(params), step=jnp.zeros((), jnp.int32))

    @jax.jit
    def step(state: TrainState, data: WindowData, key: jax.Array):
        kb, kl = jax.random.split(key)
        batch = batch_fn(data, kb)
        (_, metrics), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, batch, kl)
        updates, opt_state = opt.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        metrics["grad_norm"] = optax.tree.norm(grads)
        return TrainState(params=params, opt_state=opt_state, step=state.step + 1), metrics

    return init_state, step


# ---------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------
def make_eval_fn(cfg: ml_collections.ConfigDict, offsets, landmark_offsets) -> Callable:
    """eval_fn(params, data, starts [B], key) -> per-window metrics {name: [B]} (jitted).

    Variants: ``mean`` = decode(mu), ``sample`` = decode(one sample),
    ``raw_mean`` = mu itself. Metrics in the camera frame (root-aligned and
    Procrustes errors and speed errors are invariant to the camera's rigid
    transform): mpjpe, pa_mpjpe, e_s, sigma_s (mm), plus root_err (mm, pelvis
    position in the camera frame, depth included).
    """
    _, encode, decode = vaelib.make_vae(cfg.model)
    batch_fn = make_batch_fn(cfg, offsets, landmark_offsets, int(cfg.eval.batch))

    @jax.jit
    def eval_fn(params, data: WindowData, starts: jax.Array, key: jax.Array):
        kb, ks = jax.random.split(key)
        b = batch_fn(data, kb, starts)
        mu, sigma = encode(params, b["feats"])
        variants = {
            "mean": decode(params, mu, b["feats"]),
            "sample": decode(params, vaelib.sample(ks, mu, sigma), b["feats"]),
            "raw_mean": mu,
        }
        jg, _ = feat.camera_joints(b["x"], offsets)
        out = {}
        for name, x in variants.items():
            jp, _ = feat.camera_joints(x, offsets)
            es, ss = mt.speed_error(jp, jg)
            out[f"{name}/mpjpe"] = mt.mpjpe(jp, jg)
            out[f"{name}/pa_mpjpe"] = mt.pa_mpjpe(jp, jg)
            out[f"{name}/e_s"] = es
            out[f"{name}/sigma_s"] = ss
            out[f"{name}/root_err"] = mt.MM * jnp.mean(jnp.linalg.norm(x[..., -3:] - b["x"][..., -3:], axis=-1), -1)
        out["sigma_rot"] = jnp.mean(sigma[..., : feat.MOTION_ROT_DIM], (-1, -2))
        out["sigma_trans"] = jnp.mean(sigma[..., feat.MOTION_ROT_DIM :], (-1, -2))
        return out

    return eval_fn


def evaluate(params, cfg: ml_collections.ConfigDict, data: WindowData | None = None, shape=None) -> dict[str, float]:
    """Held-out metrics of the VAE with synthetic observations (fixed seed), means over windows.

    Windows are non-overlapping (stride = window) over the held-out clips,
    not mirrored; ``eval.max_windows`` caps their number (evenly spaced).
    """
    if data is None:
        data, shape = load_windows(cfg, "heldout", mirror=False, stride=int(cfg.model.window))
    offsets, lm = feat.default_offsets(np.asarray(shape))
    eval_fn = make_eval_fn(cfg, offsets, lm)
    starts = np.asarray(data.starts)
    if cfg.eval.max_windows and starts.size > cfg.eval.max_windows:
        starts = starts[np.linspace(0, starts.size - 1, int(cfg.eval.max_windows)).astype(int)]
    B = int(cfg.eval.batch)
    n = starts.size
    pad = (-n) % B
    starts = np.concatenate([starts, np.repeat(starts[-1:], pad)])
    key = jax.random.PRNGKey(cfg.eval.seed)
    acc: dict[str, list] = {}
    for i in range(0, starts.size, B):
        out = eval_fn(params, data, jnp.asarray(starts[i : i + B]), jax.random.fold_in(key, i))
        for k, v in out.items():
            acc.setdefault(k, []).append(np.asarray(v))
    res = {k: float(np.mean(np.concatenate(v)[:n])) for k, v in acc.items()}
    res["num_windows"] = n
    return res


# ---------------------------------------------------------------------------
# Checkpoints and the loop
# ---------------------------------------------------------------------------
def save_checkpoint(path: str, state: TrainState, key: jax.Array, meta: dict) -> None:
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    blob = {"state": serialization.to_state_dict(jax.device_get(state)), "key": np.asarray(key)}
    with open(path + ".tmp", "wb") as f:
        f.write(serialization.msgpack_serialize(blob))
    os.replace(path + ".tmp", path)
    with open(os.path.splitext(path)[0] + ".json", "w") as f:
        json.dump(meta, f, indent=2, default=str)


def load_checkpoint(path: str, template: TrainState) -> tuple[TrainState, jax.Array]:
    with open(path, "rb") as f:
        blob = serialization.msgpack_restore(f.read())
    state = serialization.from_state_dict(template, blob["state"])
    return state, jnp.asarray(blob["key"], jnp.uint32)


def tv_float32(params):
    """Cast float16 leaves (half-precision exports) to float32."""
    return jax.tree.map(lambda a: np.asarray(a, np.float32) if np.asarray(a).dtype == np.float16 else a, params)


def load_params(path: str, model_config: ml_collections.ConfigDict):
    """VAE params from a training checkpoint (for the denoiser and the capture pipeline)."""
    with open(path, "rb") as f:
        blob = serialization.msgpack_restore(f.read())
    template = jax.eval_shape(vaelib.make_vae(model_config)[0], jax.random.PRNGKey(0))  # shapes: every leaf is loaded
    # Shipped weights may be float16 (experiments/gpu/export_params.py): compute in float32.
    return tv_float32(serialization.from_state_dict(template, blob["state"]["params"]))


def train(cfg: ml_collections.ConfigDict, out_dir: str, resume: bool = False, log=print, data=None, shape=None):
    """Run training; returns (state, history [dict per log line], eval metrics)."""
    if data is None:
        data, shape = load_windows(cfg, "train")
    offsets, lm = feat.default_offsets(np.asarray(shape))
    init_state, step = make_train_step(cfg, offsets, lm)
    key = jax.random.PRNGKey(cfg.train.seed)
    key, kinit = jax.random.split(key)
    state = init_state(kinit)
    path = os.path.join(out_dir, CKPT_NAME)
    if resume and os.path.exists(path):
        state, key = load_checkpoint(path, state)
        log(f"resumed from {path} at step {int(state.step)}")
    n_params = sum(x.size for x in jax.tree.leaves(state.params))
    log(f"windows {int(data.starts.shape[0])} x {cfg.model.window} frames, params {n_params}, batch {cfg.train.batch}")
    history = []
    t0, s0 = time.time(), int(state.step)
    total = int(cfg.train.steps)

    def meta(extra=None):
        return {"config": cfg.to_dict(), "step": int(state.step), "history": history, **(extra or {})}

    while int(state.step) < total:
        key, k = jax.random.split(key)
        state, m = step(state, data, k)
        s = int(state.step)
        if s % cfg.train.log_every == 0 or s == total:
            m = {k_: float(v) for k_, v in m.items()}
            dt = time.time() - t0
            m.update(step=s, steps_per_s=(s - s0) / max(dt, 1e-9), elapsed_s=dt)
            history.append(m)
            log(
                f"step {s:6d} loss {m['loss']:.4f} rot {m['dec_rot']:.4f} trans {m['dec_trans']:.4f} "
                f"joints {m['dec_joints'] * 1e4:.1f}cm2 2d {m['dec_reproj']:.4f} kl {m['kl']:.1f} "
                f"sigma {m['sigma']:.3f} | {m['steps_per_s']:.2f} steps/s"
            )
        if s % cfg.train.ckpt_every == 0 or s == total:
            save_checkpoint(path, state, key, meta())
    res = evaluate(state.params, cfg)
    log("heldout " + " ".join(f"{k} {v:.1f}" for k, v in res.items() if "/" in k or k == "num_windows"))
    save_checkpoint(path, state, key, meta({"heldout": res}))
    return state, history, res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="experiments/*.py with get_config()")
    ap.add_argument("--out", required=True)
    ap.add_argument("--resume", action="store_true", help=f"continue from <out>/{CKPT_NAME}")
    ap.add_argument("--set", nargs="*", default=[], help="config overrides key.sub=value")
    a = ap.parse_args(argv)
    cfg = apply_overrides(load_config_file(a.config), a.set)
    train(cfg, a.out, resume=a.resume, log=lambda s: print(s, flush=True))


if __name__ == "__main__":
    main()
