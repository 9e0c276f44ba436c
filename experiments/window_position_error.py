"""Where the whole-clip lifting error comes from: frame position in the window, and the clip camera.

    python -m experiments.window_position_error [--stride 24] [--out experiments/results/window_position_error.json]

The capture's kinematic output is worse on whole held-out clips (denoise
mode, 62.8 mm PA-MPJPE averaged over clips) than on the lifting table's
48-frame windows (40.8 mm). Two candidates are measured here, with the
shipped VAE and denoiser and synthetic detections:

1. Stitching. The capture keeps frames [0, stride) of each window (the
   physical state is carried from one window to the next, so its output
   starts where its simulation starts). Those frames see less context in
   the bidirectional GRU than the middle of the window. Held-out windows
   (every ``--stride`` frames, a camera aimed at each window, as in
   ``mjxmocap.models.evaluate``): PA-MPJPE / MPJPE per frame position for
   ``vae_mean`` and ``denoise_5`` (VAE sample + 5 steps, no guidance), and
   the mean over frames [0, 32), [8, 40), [16, 48).
2. The clip camera. ``mjxmocap.evaluate`` aims one static camera at a
   whole clip's mean pelvis (``bank_clips``). Per clip: depth range of the
   joints and the share of joints and of frames inside the image.

Writes the JSON and a plot beside it (.png).
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np

from experiments import _heldout as H
from mjxmocap import evaluate as capeval
from mjxmocap.capture import pipeline as P
from mjxmocap.eval import metrics as mt
from mjxmocap.vision import features as feat

VARIANTS = ("vae_mean", "denoise_5")
SPANS = ((0, 32), (8, 40), (16, 48))


def position_errors(stride: int, batch: int = 64, seed: int = 7) -> dict:
    ctx = H.heldout_windows(stride, batch)
    off = ctx.off

    @jax.jit
    def per_frame(x, x_gt):  # [B, W] mm: the metrics with each frame as a clip of one frame
        jp, _ = feat.camera_joints(x, off)
        jg, _ = feat.camera_joints(x_gt, off)
        jp, jg = jp[..., None, :, :], jg[..., None, :, :]
        return mt.pa_mpjpe(jp, jg), mt.mpjpe(jp, jg)

    n = ctx.n
    acc = {k: ([], []) for k in VARIANTS}
    for b, ks in H.batches(ctx, seed):
        for k in VARIANTS:
            pa, mp = per_frame(ctx.variants[k](ctx.dn_params, ctx.vae_params, b, ks), b["x"])
            acc[k][0].append(np.asarray(pa))
            acc[k][1].append(np.asarray(mp))
    out = {"windows": n, "window": int(ctx.cfg.model.window), "stride": stride, "variants": {}}
    for k in VARIANTS:
        pa, mp = (np.concatenate(a)[:n] for a in acc[k])
        out["variants"][k] = {
            "pa_mpjpe_by_position_mm": [round(float(v), 2) for v in pa.mean(0)],
            "mpjpe_by_position_mm": [round(float(v), 2) for v in mp.mean(0)],
            "spans": {f"{a}-{b}": {"pa_mpjpe_mm": float(pa[:, a:b].mean()), "mpjpe_mm": float(mp[:, a:b].mean())}
                      for a, b in SPANS},  # fmt: skip
            "all_frames": {"pa_mpjpe_mm": float(pa.mean()), "mpjpe_mm": float(mp.mean())},
        }
    return out


def clip_visibility(max_frames: int = 300) -> list[dict]:
    models, _ = P.load_models(**P.default_model_paths())
    rows = []
    for c in capeval.bank_clips(models, max_frames):
        cam = c["camera"]
        xc = np.einsum("ij,tnj->tni", np.asarray(cam.R), c["gt"]) + np.asarray(cam.t)
        z = xc[..., 2]
        zs = np.maximum(z, 1e-3)
        u = float(cam.fx) * xc[..., 0] / zs + float(cam.cx)
        v = float(cam.fy) * xc[..., 1] / zs + float(cam.cy)
        inside = (z > 0.1) & (u >= 0) & (u < float(cam.width)) & (v >= 0) & (v < float(cam.height))
        rows.append({"clip": c["name"], "frames": int(len(z)), "depth_min_m": float(z.min()),
                     "depth_max_m": float(z.max()), "joints_in_image": float(inside.mean()),
                     "frames_all_joints_in_image": float(inside.all(-1).mean())})  # fmt: skip
    return rows


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for k, d in res["positions"]["variants"].items():
        ax[0].plot(d["pa_mpjpe_by_position_mm"], label=k)
        ax[1].plot(d["mpjpe_by_position_mm"], label=k)
    S = 32
    for a, title in zip(ax, ("PA-MPJPE (mm)", "MPJPE (mm)"), strict=True):
        a.axvspan(0, S - 1, color="0.9", label=f"frames the capture keeps [0, {S})")
        a.set_xlabel("frame in the 48-frame window")
        a.set_title(title)
    ax[0].legend(fontsize=8)
    fig.suptitle(f"held-out windows, synthetic detections ({res['positions']['windows']} windows)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stride", type=int, default=24, help="frames between held-out window starts")
    ap.add_argument("--out", default="experiments/results/window_position_error.json")
    a = ap.parse_args(argv)
    t0 = time.time()
    res = {"positions": position_errors(a.stride), "clip_cameras": clip_visibility()}
    for k, d in res["positions"]["variants"].items():
        spans = ", ".join(f"[{s}): {v['pa_mpjpe_mm']:.1f}" for s, v in d["spans"].items())
        first, whole = d["pa_mpjpe_by_position_mm"][0], d["all_frames"]["pa_mpjpe_mm"]
        print(f"{k}: PA-MPJPE {spans}; frame 0 {first:.1f}, all {whole:.1f} mm")
    for r in res["clip_cameras"]:
        seen, whole = 100 * r["joints_in_image"], 100 * r["frames_all_joints_in_image"]
        print(f"{r['clip']:<30} depth {r['depth_min_m']:5.2f}-{r['depth_max_m']:5.2f} m, "
              f"joints in image {seen:5.1f} %, frames all in {whole:5.1f} %")  # fmt: skip
    H.write_result(res, a.out, "experiments.window_position_error", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
