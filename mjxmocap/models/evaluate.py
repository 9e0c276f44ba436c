"""Held-out evaluation of the probabilistic lifting: VAE vs VAE + denoiser.

    python -m mjxmocap.models.evaluate --vae runs/vae_cpu/vae_latest.msgpack \
        --denoiser runs/denoiser_cpu/denoiser_latest.msgpack \
        [--out experiments/results/lifting_eval_cpu.json] [--max-windows 128]

Non-overlapping held-out windows (not mirrored) with synthetic detections
(fixed seed: every variant sees the same observations), camera-frame joints
of the predicted motion against the truth: PA-MPJPE, MPJPE, e_s, sigma_s (mm).

Variants (the VAE's raw outputs are what the denoiser starts from):
- ``vae_mean``: mu; ``vae_mean_dec``: decode(mu) (the VAE's own best);
- ``vae_sample``: one sample mu + sigma n;
- ``denoise_K``: VAE sample + K reverse steps (K = 1, 3, 5, 10), no guidance.
  The network was trained for the 5-step grid plus continuous times; other
  K rebuild ``make_schedule(K)`` and feed t = k * 5 / K (see denoiser's
  "Continuous time");
- ``denoise_5_kin``: K = 5 with the KINEMATIC projection gradient of the
  current estimate (against the noisy detections) at the last
  ``eval.guidance_steps`` steps: what the condition is worth without physics;
- ``prior_K``: start from N(0, I) and re-noise with N(0, I), same K. This
  network was trained only with VAE noise, so this measures the start
  distribution's share with THIS network, not a separately trained N(0, I)
  model as in the paper's ablation.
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

from mjxmocap.eval import metrics as mt
from mjxmocap.jsonio import dump_json
from mjxmocap.models import denoiser as dn
from mjxmocap.models import train_denoiser as td
from mjxmocap.models import train_vae as tv
from mjxmocap.models import vae as vaelib
from mjxmocap.vision import features as feat

DEFAULT_OUT = "experiments/results/lifting_eval_cpu.json"
METRICS = ("pa_mpjpe", "mpjpe", "e_s", "sigma_s")


def make_variants(cfg, vae_cfg, offsets, lm) -> dict:
    """{name: fn(dn_params, vae_params, batch, key) -> x [B, T, 147]}, each jitted on its own."""
    _, apply = dn.make_denoiser(cfg.model)
    _, encode, decode = vaelib.make_vae(vae_cfg)
    K_train = int(cfg.model.steps)
    s = int(cfg.eval.guidance_steps)

    def with_sampler(K, guidance=0, prior_noise=False):
        sampler = dn.make_sampler(apply, dn.make_schedule(K), K, guidance, K_train, prior_noise=prior_noise)

        def fn(p, vp, b, key):
            mu, sigma = encode(vp, b["feats"])
            grad_fn = None
            if guidance:
                grad_fn = lambda x: dn.projection_gradient(x, b["kp2d"], b["conf"], b["camera"], offsets, lm)
            return sampler(p, key, mu, sigma, b["feats"], grad_fn)[0]

        return fn

    def vae_fn(kind):
        def fn(p, vp, b, key):
            mu, sigma = encode(vp, b["feats"])
            if kind == "mean":
                return mu
            if kind == "mean_dec":
                return decode(vp, mu, b["feats"])
            return vaelib.sample(key, mu, sigma)

        return fn

    v = {"vae_mean": vae_fn("mean"), "vae_mean_dec": vae_fn("mean_dec"), "vae_sample": vae_fn("sample")}
    for K in cfg.eval.steps:
        v[f"denoise_{K}"] = with_sampler(int(K))
    v[f"denoise_{K_train}_kin_s{s}"] = with_sampler(K_train, guidance=s)
    for K in cfg.eval.steps:
        v[f"prior_{K}"] = with_sampler(int(K), prior_noise=True)
    return {k: jax.jit(f) for k, f in v.items()}


def evaluate(dn_params, vae_params, cfg, vae_cfg, log=print) -> dict:
    """Means over held-out windows {variant: {metric: mm}} plus num_windows."""
    data, shape = tv.load_windows(cfg, "heldout", mirror=False, stride=int(cfg.model.window))
    offsets, lm = feat.default_offsets(np.asarray(shape))
    B = int(cfg.eval.batch)
    batch_fn = jax.jit(td.make_batch_fn(cfg, offsets, lm, B))
    variants = make_variants(cfg, vae_cfg, offsets, lm)

    @jax.jit
    def score(x, x_gt):
        jp, _ = feat.camera_joints(x, offsets)
        jg, _ = feat.camera_joints(x_gt, offsets)
        es, ss = mt.speed_error(jp, jg)
        return {"pa_mpjpe": mt.pa_mpjpe(jp, jg), "mpjpe": mt.mpjpe(jp, jg), "e_s": es, "sigma_s": ss}

    starts = np.asarray(data.starts)
    if cfg.eval.max_windows and starts.size > cfg.eval.max_windows:
        starts = starts[np.linspace(0, starts.size - 1, int(cfg.eval.max_windows)).astype(int)]
    n = starts.size
    starts = np.concatenate([starts, np.repeat(starts[-1:], (-n) % B)])
    key = jax.random.PRNGKey(cfg.eval.seed)
    acc: dict = {}
    for i in range(0, starts.size, B):
        kb = jax.random.fold_in(key, i)
        b = batch_fn(data, kb, jnp.asarray(starts[i : i + B]))
        ks = jax.random.fold_in(kb, 1)  # the same key for every variant of a batch
        for name, fn in variants.items():
            t0 = time.time()
            sc = score(fn(dn_params, vae_params, b, ks), b["x"])
            if i == 0:
                log(f"  {name}: first batch {time.time() - t0:.1f} s (compile included)")
            for m, v in sc.items():
                acc.setdefault(name, {}).setdefault(m, []).append(np.asarray(v))
    res = {name: {m: float(np.mean(np.concatenate(v)[:n])) for m, v in d.items()} for name, d in acc.items()}
    return {"num_windows": int(n), "variants": res}


def format_table(res: dict) -> str:
    lines = [f"{'variant':<22}" + "".join(f"{m:>10}" for m in METRICS)]
    for name, d in res["variants"].items():
        lines.append(f"{name:<22}" + "".join(f"{d[m]:10.1f}" for m in METRICS))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vae", required=True)
    ap.add_argument("--denoiser", required=True)
    ap.add_argument("--out", default=DEFAULT_OUT)
    ap.add_argument("--max-windows", type=int, default=None, help="override eval.max_windows")
    a = ap.parse_args(argv)
    cfg, dn_params, _ = td.load_denoiser(a.denoiser)
    if a.max_windows is not None:
        cfg.eval.max_windows = a.max_windows
    vae_cfg, vae_params = td.load_vae(a.vae)
    t0 = time.time()
    res = evaluate(dn_params, vae_params, cfg, vae_cfg, log=lambda s: print(s, flush=True))
    print(f"held-out windows: {res['num_windows']} x {cfg.model.window} frames (mm)")
    print(format_table(res))
    with open(os.path.splitext(a.denoiser)[0] + ".json") as f:
        dn_step = json.load(f).get("step")
    with open(os.path.splitext(a.vae)[0] + ".json") as f:
        vae_step = json.load(f).get("step")
    res.update(
        command="python -m mjxmocap.models.evaluate " + " ".join(sys.argv[1:] if argv is None else argv),
        machine={
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "devices": [str(d) for d in jax.devices()],
        },
        vae={"path": a.vae, "step": vae_step},
        denoiser={"path": a.denoiser, "step": dn_step, "model": cfg.model.to_dict()},
        wall_s=time.time() - t0,
        notes=(
            "Synthetic detections of bank held-out windows, camera-frame joints. denoise_K: VAE sample + K "
            "steps, no guidance; K != 5 uses the continuous-time network (t = k * 5 / K). *_kin_s*: kinematic "
            "projection gradient at the last s steps. prior_K: N(0, I) start and noise with the VAE-noise-trained "
            "network (not a separately trained model)."
        ),
    )
    dump_json(a.out, res)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
