"""Does the lifting lose accuracy when the person is off the image centre, or only when out of frame?

    python -m experiments.lifting_camera_aim [--jitter 3,8,15] [--out experiments/results/lifting_camera_aim.json]

The lifting models were trained, and ``mjxmocap.models.evaluate`` scores
them, on windows whose synthetic camera looks at the window's mean pelvis,
with the look-at direction jittered by N(0, 3 deg) in yaw (clipped at 2 sd).
A static camera over a whole clip (``mjxmocap.evaluate``, and most user
videos) sees the person away from the centre and at times partly out of
frame. This re-runs the held-out lifting evaluation (same windows, same
seed, shipped weights) with a wider yaw jitter (pitch jitter half of it,
at least 3 deg), and reports for each setting the share of the clean 2D
landmarks inside the image and how far the person's box centre sits from
the image centre, so the two effects can be told apart.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments import _heldout as H
from mjxmocap.camera import in_rectangle
from mjxmocap.models import evaluate as ev
from mjxmocap.models import train_denoiser as td
from mjxmocap.models import train_vae as tv
from mjxmocap.vision import features as feat

VARIANTS = ("vae_mean", "denoise_5")


def with_jitter(cfg, yaw_deg: float):
    c = cfg.copy_and_resolve_references()
    with c.unlocked():
        c.obs.camera.unlock()
        c.obs.camera.yaw_jitter_deg = float(yaw_deg)
        c.obs.camera.pitch_jitter_deg = max(3.0, float(yaw_deg) / 2)
        c.obs.camera.lock()
    return c


def view_stats(cfg) -> dict:
    """Over the held-out windows of ``evaluate``: clean landmarks in the image, box centre offset."""
    data, shape = tv.load_windows(cfg, "heldout", mirror=False, stride=int(cfg.model.window))
    off, lm = feat.default_offsets(np.asarray(shape))
    B = int(cfg.eval.batch)
    batch_fn = jax.jit(td.make_batch_fn(cfg, off, lm, B))
    starts = np.asarray(data.starts)
    if cfg.eval.max_windows and starts.size > cfg.eval.max_windows:
        starts = starts[np.linspace(0, starts.size - 1, int(cfg.eval.max_windows)).astype(int)]
    n = starts.size
    starts = np.concatenate([starts, np.repeat(starts[-1:], (-n) % B)])
    key = jax.random.PRNGKey(cfg.eval.seed)  # the keys evaluate() uses: the same observations
    inside, offc, whole = [], [], []
    for i in range(0, starts.size, B):
        b = batch_fn(data, jax.random.fold_in(key, i), jnp.asarray(starts[i : i + B]))
        kp, cam = np.asarray(b["kp2d_clean"]), b["camera"]
        w, h = np.asarray(cam.width)[:, None, None], np.asarray(cam.height)[:, None, None]
        ok = in_rectangle(kp, w, h)  # [B, T, L]
        centre = 0.5 * (kp.min(-2) + kp.max(-2))  # [B, T, 2]
        half = 0.5 * np.stack([np.asarray(cam.width), np.asarray(cam.height)], -1)[:, None]
        inside.append(ok.mean((1, 2)))
        whole.append(ok.all(-1).mean(1))
        offc.append(np.abs(centre - half).max(-1).mean(1) / half.min(-1).mean(1))
    cat = lambda v: np.concatenate(v)[:n]  # noqa: E731
    return {"landmarks_in_image": float(cat(inside).mean()), "frames_whole_body_in_image": float(cat(whole).mean()),
            "box_centre_offset_of_half_image": float(cat(offc).mean())}  # fmt: skip


def plot(res: dict, path: str) -> None:
    from matplotlib.figure import Figure

    rows = res["rows"]
    x = [r["yaw_jitter_deg"] for r in rows]
    fig = Figure(figsize=(6, 3.4))
    ax = fig.add_subplot(1, 1, 1)
    for k in VARIANTS:
        ax.plot(x, [r["variants"][k]["pa_mpjpe"] for r in rows], "o-", label=f"{k} PA-MPJPE")
    ax.set_xlabel("look-at yaw jitter sd (deg; trained: 3)")
    ax.set_ylabel("mm")
    ax2 = ax.twinx()
    ax2.plot(x, [100 * r["landmarks_in_image"] for r in rows], "s--", color="0.4", label="landmarks in image")
    ax2.set_ylabel("% in image")
    ax.legend(loc="lower right", fontsize=8)
    ax2.legend(loc="center left", fontsize=8)
    ax.set_title("held-out lifting windows vs camera aim", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jitter", default="3,8,15", help="yaw jitter sd values, degrees (3 = the trained one)")
    ap.add_argument("--vae", default="assets/models/vae.msgpack")
    ap.add_argument("--denoiser", default="assets/models/denoiser.msgpack")
    ap.add_argument("--out", default="experiments/results/lifting_camera_aim.json")
    a = ap.parse_args(argv)
    t0 = time.time()
    cfg, dn_params, _ = td.load_denoiser(a.denoiser)
    vae_cfg, vae_params = td.load_vae(a.vae)
    rows = []
    for yaw in H.parse_list(a.jitter, float):
        c = with_jitter(cfg, yaw)
        r = ev.evaluate(dn_params, vae_params, c, vae_cfg, log=lambda s: None)
        row = {"yaw_jitter_deg": yaw, "pitch_jitter_deg": float(c.obs.camera.pitch_jitter_deg), **view_stats(c),
               "num_windows": r["num_windows"], "variants": {k: r["variants"][k] for k in VARIANTS}}  # fmt: skip
        rows.append(row)
        d = row["variants"]["denoise_5"]
        print(f"yaw jitter {yaw:4.1f} deg: landmarks in image {100 * row['landmarks_in_image']:5.1f} %, "
              f"whole body {100 * row['frames_whole_body_in_image']:5.1f} % of frames, box centre "
              f"{row['box_centre_offset_of_half_image']:.2f} of the half image; denoise_5 PA-MPJPE "
              f"{d['pa_mpjpe']:.1f}, MPJPE {d['mpjpe']:.1f}, e_s {d['e_s']:.1f} mm", flush=True)  # fmt: skip
    H.write_result({"rows": rows, "vae": a.vae, "denoiser": a.denoiser}, a.out, "experiments.lifting_camera_aim",
                   argv, t0, plot)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
