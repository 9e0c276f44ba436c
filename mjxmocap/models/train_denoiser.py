"""Train the reverse-diffusion denoiser on top of a frozen lifting VAE.

    python -m mjxmocap.models.train_denoiser --config experiments/denoiser_cpu.py \
        --vae runs/vae_cpu/vae_latest.msgpack --out runs/denoiser [--resume] [--set k=v ...]

Each jitted step draws ``train.batch`` bank train windows, a random camera
and detector noise per window (``vision.synthetic``), encodes the features
with the frozen VAE (mu, sigma), and then per window:

- a time u in (0, 1]: with prob. ``train.grid_prob`` on the training grid
  {1..K}/K (K = ``model.steps``), else uniform, and x_t = sqrt(a(u)) x0 +
  sqrt(1 - a(u)) eps, eps ~ N(mu, sigma) (``denoiser.q_sample``);
- the gradient condition: the projection gradient (``denoiser.
  projection_gradient``, noisy detections) of an estimate standing in for
  the sampler's previous prediction, est = x0 + lam (z - x0), lam ~ U(0, 1),
  z ~ N(mu, sigma) a VAE sample: from perfect to VAE-sample quality. With
  prob. ``train.p_zero_grad`` the whole window's gradient is zero (steps
  without physics), and each frame independently with prob.
  ``train.p_frame_mask`` (frames whose tracking failed), so both regimes
  are learnt;
- loss on x0_hat: 6D rotation + camera-frame translation + root-relative FK
  joints + 2D reprojection (``vae.reconstruction_terms``, weights in
  ``model.loss``).

The VAE config is read from the JSON written beside its checkpoint.
Checkpoints: flax msgpack at ``<out>/denoiser_latest.msgpack`` (+ JSON with
config, VAE path, history), resumable with ``--resume``.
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
from flax import serialization

from mjxmocap.config import apply_overrides, load_config_file
from mjxmocap.models import denoiser as dn
from mjxmocap.models import train_vae as tv
from mjxmocap.models import vae as vaelib
from mjxmocap.vision import features as feat
from mjxmocap.vision import synthetic as syn

CKPT_NAME = "denoiser_latest.msgpack"


def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    c.model = dn.default_config().copy_and_resolve_references()
    c.obs = syn.default_obs_config().copy_and_resolve_references()
    c.data = ml_collections.ConfigDict()
    c.data.mirror = True
    c.data.max_clips = 0
    c.train = ml_collections.ConfigDict()
    c.train.seed = 0
    c.train.batch = 64
    c.train.steps = 20_000
    c.train.lr = 1e-3
    c.train.lr_final_factor = 0.1
    c.train.warmup = 200
    c.train.grad_clip = 1.0
    c.train.log_every = 100
    c.train.ckpt_every = 1000
    c.train.grid_prob = 0.5
    c.train.p_zero_grad = 0.5
    c.train.p_frame_mask = 0.1
    # Physics-in-the-loop fine-tuning (models/tracked.py): windows whose motion
    # the policy tracked in MJX. When ``tracked`` names such a file, a fraction
    # ``p_tracked`` of every batch comes from it: x_t is the TRACKED motion
    # noised to one of the last ``tracked_levels`` grid levels (the capture's
    # guided steps, s = 2), the condition is the gradient of the simulated
    # landmarks with failed frames masked, the target the ground truth.
    c.train.tracked = ""  # one or more comma-separated models.tracked files
    c.train.p_tracked = 0.5
    c.train.tracked_levels = 2
    # Start from these denoiser weights (fine-tuning; fresh optimiser).
    c.train.init = ""
    c.eval = ml_collections.ConfigDict()
    c.eval.batch = 32
    c.eval.max_windows = 256
    c.eval.seed = 1234
    c.eval.steps = (1, 3, 5, 10)
    c.eval.guidance_steps = 2
    c.lock()
    return c


def load_vae(path: str) -> tuple[ml_collections.ConfigDict, dict]:
    """(VAE model config, params) from a train_vae checkpoint and its JSON."""
    with open(os.path.splitext(path)[0] + ".json") as f:
        mc = json.load(f)["config"]["model"]
    cfg = vaelib.default_config().copy_and_resolve_references()
    cfg.unlock()
    for k, v in mc.items():
        if k == "loss":
            for kk, vv in v.items():
                cfg.loss[kk] = vv
        else:
            cfg[k] = tuple(v) if isinstance(v, list) else v
    cfg.lock()
    return cfg, tv.load_params(path, cfg)


def make_batch_fn(cfg: ml_collections.ConfigDict, offsets, landmark_offsets, batch: int) -> Callable:
    """batch_fn(data, key, starts=None) -> synthetic batch: feats, x, kp2d (noisy), kp2d_clean, conf, camera.

    The VAE's batches (``train_vae.make_batch_fn``) with the noisy detections as ``kp2d``.
    """
    return tv.make_batch_fn(cfg, offsets, landmark_offsets, batch, detections=True)


def box_px(batch) -> jax.Array:
    """Person box size in pixels [B, T] (the 2D error's normaliser), from the features."""
    return batch["feats"][..., feat.FEATURE_SLICES["bbox"]][..., 2] * batch["camera"].fx[:, None]


def loss_weights(lc: ml_collections.ConfigDict) -> dict:
    """Weights of the reconstruction terms (``model.loss``)."""
    return {"rot": lc.w_rot, "trans": lc.w_trans, "joints": lc.w_joints, "reproj": lc.w_2d}


def make_loss(cfg, vae_cfg: ml_collections.ConfigDict, offsets, landmark_offsets) -> Callable:
    """loss(params, vae_params, batch, key) -> (total, metrics); the VAE is frozen."""
    mc, tc = cfg.model, cfg.train
    _, apply = dn.make_denoiser(mc)
    _, encode, _ = vaelib.make_vae(vae_cfg)
    offsets = np.asarray(offsets, np.float32)
    landmark_offsets = np.asarray(landmark_offsets, np.float32)
    K = int(mc.steps)
    lc = mc.loss
    weights = loss_weights(lc)

    def loss(params, vae_params, batch, key):
        mu, sigma = jax.lax.stop_gradient(encode(vae_params, batch["feats"]))
        x0 = batch["x"]
        B, T = x0.shape[:2]
        ku, kg, kq, kz, kl, kk, km = jax.random.split(key, 7)
        # u: half on the K-step grid (what the default sampler visits), half continuous.
        u_grid = jax.random.randint(kg, (B,), 1, K + 1) / K
        u_cont = jax.random.uniform(ku, (B,), minval=1e-3, maxval=1.0)
        u = jnp.where(jax.random.uniform(kk, (B,)) < tc.grid_prob, u_grid, u_cont)
        x_t = dn.q_sample(kq, x0, mu, sigma, dn.cosine_alpha_bar(u))
        lam = jax.random.uniform(kl, (B, 1, 1))
        est = x0 + lam * (vaelib.sample(kz, mu, sigma) - x0)
        g = dn.projection_gradient(est, batch["kp2d"], batch["conf"], batch["camera"], offsets, landmark_offsets)
        km1, km2 = jax.random.split(km)
        # Whole window without gradient (no physics) or single frames (tracking failed).
        no_grad = jax.random.uniform(km1, (B, 1)) < tc.p_zero_grad
        keep = ~no_grad & (jax.random.uniform(km2, (B, T)) >= tc.p_frame_mask)
        g = g.reshape(B, T, -1) * keep[..., None]
        x0_hat = apply(params, x_t, u * K, batch["feats"], jax.lax.stop_gradient(g), mu)
        terms = vaelib.reconstruction_terms(
            x0_hat, x0, batch["kp2d_clean"], batch["conf"], batch["camera"], box_px(batch), offsets,
            landmark_offsets, lc.min_depth,
        )  # fmt: skip
        terms = {k: jnp.mean(v) for k, v in terms.items()}
        total = sum(weights[k] * terms[k] for k in weights)
        metrics = dict(terms, loss=total, grad_abs=jnp.mean(jnp.abs(g)))
        return total, metrics

    return loss


def tracked_batch_size(cfg) -> int:
    """Windows per batch from the tracked file (0 without one)."""
    if not cfg.train.tracked:
        return 0
    p, B = float(cfg.train.p_tracked), int(cfg.train.batch)
    if not 0.0 < p < 1.0 or B < 2:
        raise ValueError(f"train.p_tracked must be in (0, 1) and train.batch >= 2, got {p} and {B}")
    return min(B - 1, max(1, int(round(p * B))))


def make_tracked_loss(cfg, vae_cfg: ml_collections.ConfigDict, offsets, landmark_offsets) -> Callable:
    """loss(params, vae_params, tb, key) -> (total, metrics) on tracked windows (``models.tracked``).

    As at the capture's guided step k (k = 1..tracked_levels): x_t =
    sqrt(a_k) x_sim + sqrt(1 - a_k) eps, eps ~ N(mu, sigma); the condition
    is the projection gradient of the simulated motion, zero where the
    tracking failed; the target is the ground-truth x.
    """
    mc, tc = cfg.model, cfg.train
    _, apply = dn.make_denoiser(mc)
    _, encode, _ = vaelib.make_vae(vae_cfg)
    offsets = np.asarray(offsets, np.float32)
    landmark_offsets = np.asarray(landmark_offsets, np.float32)
    K, levels = int(mc.steps), int(tc.tracked_levels)
    if not 1 <= levels <= K:
        raise ValueError(f"train.tracked_levels must be in [1, {K}], got {levels}")
    lc = mc.loss
    weights = loss_weights(lc)

    def loss(params, vae_params, tb, key):
        feats = jax.vmap(feat.make_features)(tb["kp2d"], tb["conf"], tb["camera"])
        mu, sigma = jax.lax.stop_gradient(encode(vae_params, feats))
        B, T = tb["x"].shape[:2]
        kk, kq = jax.random.split(key)
        u = jax.random.randint(kk, (B,), 1, levels + 1) / K
        x_t = dn.q_sample(kq, tb["x_sim"], mu, sigma, dn.cosine_alpha_bar(u))
        g = dn.projection_gradient(tb["x_sim"], tb["kp2d"], tb["conf"], tb["camera"], offsets, landmark_offsets)
        g = g.reshape(B, T, -1) * tb["success"][..., None]
        x0_hat = apply(params, x_t, u * K, feats, jax.lax.stop_gradient(g), mu)
        box = box_px({"feats": feats, "camera": tb["camera"]})
        terms = vaelib.reconstruction_terms(
            x0_hat, tb["x"], tb["kp2d_clean"], tb["conf"], tb["camera"], box, offsets, landmark_offsets, lc.min_depth,
        )  # fmt: skip
        terms = {k: jnp.mean(v) for k, v in terms.items()}
        total = sum(weights[k] * terms[k] for k in weights)
        metrics = {"tracked_loss": total, "tracked_joints": terms["joints"], "tracked_grad_abs": jnp.mean(jnp.abs(g))}
        return total, metrics

    return loss


def take_tracked(tracked: dict, idx: jax.Array) -> dict:
    return {k: (jax.tree.map(lambda a: a[idx], v) if k == "camera" else v[idx]) for k, v in tracked.items()}


def make_train_step(cfg, vae_cfg, offsets, landmark_offsets) -> tuple[Callable, Callable]:
    """(init_state(key) -> TrainState, step(state, vae_params, data, key, tracked=None) -> (state, metrics)), jitted.

    ``tracked``: device arrays of a ``models.tracked`` file (x, x_sim, success,
    kp2d, kp2d_clean, conf, camera); needed when ``train.tracked`` is set.
    """
    init_dn, _ = dn.make_denoiser(cfg.model)
    loss_fn = make_loss(cfg, vae_cfg, offsets, landmark_offsets)
    B = int(cfg.train.batch)
    Bt = tracked_batch_size(cfg)
    batch_fn = make_batch_fn(cfg, offsets, landmark_offsets, B - Bt)
    tracked_fn = make_tracked_loss(cfg, vae_cfg, offsets, landmark_offsets) if Bt else None
    opt = tv.make_optimizer(cfg)

    @jax.jit
    def init_state(key):
        params = init_dn(key)
        return tv.TrainState(params=params, opt_state=opt.init(params), step=jnp.zeros((), jnp.int32))

    def total_loss(params, vae_params, batch, tb, key):
        kl, kt = jax.random.split(key)
        reg, metrics = loss_fn(params, vae_params, batch, kl)
        if not Bt:
            return reg, metrics
        tr, tm = tracked_fn(params, vae_params, tb, kt)
        total = ((B - Bt) * reg + Bt * tr) / B  # weighted by window counts: the mean over the whole batch
        return total, {**metrics, **tm, "loss": total}

    @jax.jit
    def step(state: tv.TrainState, vae_params, data: tv.WindowData, key: jax.Array, tracked=None):
        kb, kl, kt = jax.random.split(key, 3)
        batch = batch_fn(data, kb)
        tb = None
        if Bt:
            if tracked is None:
                raise ValueError("train.tracked is set: pass the tracked windows to step()")
            tb = take_tracked(tracked, jax.random.randint(kt, (Bt,), 0, tracked["x"].shape[0]))
        (_, metrics), grads = jax.value_and_grad(total_loss, has_aux=True)(state.params, vae_params, batch, tb, kl)
        updates, opt_state = opt.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        metrics["grad_norm"] = optax.tree.norm(grads)
        return tv.TrainState(params=params, opt_state=opt_state, step=state.step + 1), metrics

    return init_state, step


def load_denoiser(path: str) -> tuple[ml_collections.ConfigDict, dict, str]:
    """(training config, denoiser params, VAE checkpoint path) from a checkpoint and its JSON."""
    with open(os.path.splitext(path)[0] + ".json") as f:
        meta = json.load(f)
    cfg = default_config().copy_and_resolve_references()
    for group, vals in meta["config"].items():
        for k, v in vals.items():
            if isinstance(v, dict):
                for kk, vv in v.items():
                    cfg[group][k][kk] = tuple(vv) if isinstance(vv, list) else vv
            else:
                cfg[group][k] = tuple(v) if isinstance(v, list) else v
    with open(path, "rb") as f:
        blob = serialization.msgpack_restore(f.read())
    template = jax.eval_shape(dn.make_denoiser(cfg.model)[0], jax.random.PRNGKey(0))  # shapes: every leaf is loaded
    params = tv.tv_float32(serialization.from_state_dict(template, blob["state"]["params"]))
    return cfg, params, meta.get("vae", "")


def train(cfg, vae_path: str, out_dir: str, resume: bool = False, log=print, data=None, shape=None):
    """Run training; returns (state, history)."""
    vae_cfg, vae_params = load_vae(vae_path)
    if int(vae_cfg.window) != int(cfg.model.window):
        raise ValueError(f"VAE window {vae_cfg.window} != denoiser window {cfg.model.window}")
    if data is None:
        data, shape = tv.load_windows(cfg, "train")
    offsets, lm = feat.default_offsets(np.asarray(shape))
    init_state, step = make_train_step(cfg, vae_cfg, offsets, lm)
    key = jax.random.PRNGKey(cfg.train.seed)
    key, kinit = jax.random.split(key)
    state = init_state(kinit)
    if cfg.train.init:
        init_cfg, init_params, _ = load_denoiser(cfg.train.init)
        if init_cfg.model.to_dict() != cfg.model.to_dict():
            raise ValueError(f"train.init {cfg.train.init}: its model config differs from this run's")
        state = state.replace(params=init_params, opt_state=tv.make_optimizer(cfg).init(init_params))
        log(f"starting from the weights of {cfg.train.init}")
    tracked = None
    if cfg.train.tracked:
        from mjxmocap.models import tracked as trk

        td_ = trk.load_many(str(cfg.train.tracked).split(","))
        info = td_.pop("info")
        tracked = jax.tree.map(jnp.asarray, td_)
        log(f"tracked windows: {tracked['x'].shape[0]} from {cfg.train.tracked} ({info.get('mode', '?')} mode, "
            f"tracking held on {100 * float(np.mean(td_['success'])):.1f}% of frames), "
            f"{tracked_batch_size(cfg)} of every {cfg.train.batch}")  # fmt: skip
    path = os.path.join(out_dir, CKPT_NAME)
    if resume and os.path.exists(path):
        state, key = tv.load_checkpoint(path, state)
        log(f"resumed from {path} at step {int(state.step)}")
    n_params = sum(x.size for x in jax.tree.leaves(state.params))
    log(f"windows {int(data.starts.shape[0])} x {cfg.model.window} frames, params {n_params}, batch {cfg.train.batch}")
    history: list[dict] = []
    t0, s0, total = time.time(), int(state.step), int(cfg.train.steps)

    def meta():
        return {"config": cfg.to_dict(), "vae": vae_path, "step": int(state.step), "history": history}

    while int(state.step) < total:
        key, k = jax.random.split(key)
        state, m = step(state, vae_params, data, k, tracked)
        s = int(state.step)
        if s % cfg.train.log_every == 0 or s == total:
            m = {k_: float(v) for k_, v in m.items()}
            dt = time.time() - t0
            m.update(step=s, steps_per_s=(s - s0) / max(dt, 1e-9), elapsed_s=dt)
            history.append(m)
            log(
                f"step {s:6d} loss {m['loss']:.4f} rot {m['rot']:.4f} trans {m['trans']:.4f} "
                f"joints {m['joints'] * 1e4:.1f}cm2 2d {m['reproj']:.4f} |g| {m['grad_abs']:.3f} "
                + (f"tracked {m['tracked_loss']:.4f} " if "tracked_loss" in m else "")
                + f"| {m['steps_per_s']:.2f} steps/s"
            )
        if s % cfg.train.ckpt_every == 0 or s == total:
            tv.save_checkpoint(path, state, key, meta())
    return state, history


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="experiments/*.py with get_config()")
    ap.add_argument("--vae", required=True, help="train_vae checkpoint (.msgpack, JSON beside it)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--resume", action="store_true", help=f"continue from <out>/{CKPT_NAME}")
    ap.add_argument("--set", nargs="*", default=[], help="config overrides key.sub=value")
    a = ap.parse_args(argv)
    cfg = apply_overrides(load_config_file(a.config), a.set)
    train(cfg, a.vae, a.out, resume=a.resume, log=lambda s: print(s, flush=True))


if __name__ == "__main__":
    main()
