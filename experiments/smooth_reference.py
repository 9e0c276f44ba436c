"""Does a temporal filter on the estimate help the capture? Kinematic windows and the whole capture, side by side.

    python -m experiments.smooth_reference [--sigmas 0,1,1.5,2,3] [--capture-sigmas 0,1.5]
        [--modes full] [--out experiments/results/smooth_reference.json]

The capture turns each estimate into a tracking reference
(``capture.pipeline``); ``config.smooth_sigma`` filters it first with a
Gaussian over frames (``pipeline.smooth_motion``). Two measurements, with
the shipped VAE, denoiser and policy and synthetic detections:

1. Kinematic: held-out 48-frame windows (stride 24), ``vae_mean`` and
   ``denoise_5`` (VAE sample + 5 steps, no guidance) filtered with each of
   ``--sigmas``: PA-MPJPE, MPJPE and the speed error e_s (PhysCap), with
   each window as a clip (so e_s has no window seams).
2. Capture: ``mjxmocap.evaluate``'s bank evaluation (held-out flat-floor
   clips, 300 frames, true camera) for each of ``--capture-sigmas`` and
   ``--seeds``, in the same process one after the other: the simulated
   output's table and the final kinematic estimate's. The simulation is
   chaotic (a different draw moves single clips a lot), hence two seeds.
   ``--capture-sigmas ''`` skips it.

Writes the JSON and a plot beside it (.png).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap import evaluate as capeval  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.eval import metrics as mt  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402

VARIANTS = ("vae_mean", "denoise_5")
FIGS = ("pa_mpjpe_mm", "mpjpe_mm", "e_s_mm")


def kinematic_windows(sigmas, stride: int = 24, batch: int = 64, seed: int = 7) -> dict:
    ctx = H.heldout_windows(stride, batch)
    off = ctx.off

    @jax.jit
    def figures(x, x_gt):  # per window [B] for each sigma
        jg, _ = feat.camera_joints(x_gt, off)
        rows = []
        for s in sigmas:
            jp, _ = feat.camera_joints(P.smooth_motion(x, s), off)
            rows.append((mt.pa_mpjpe(jp, jg), mt.mpjpe(jp, jg), mt.speed_error(jp, jg)[0]))
        return rows

    n = ctx.n
    acc = {k: [] for k in VARIANTS}
    for b, ks in H.batches(ctx, seed):
        for k in VARIANTS:
            x = ctx.variants[k](ctx.dn_params, ctx.vae_params, b, ks)
            acc[k].append(jax.tree.map(np.asarray, figures(x, b["x"])))
    out = {"windows": n, "window": int(ctx.cfg.model.window), "stride": stride, "variants": {}}
    for k in VARIANTS:
        out["variants"][k] = {
            str(s): {f: float(np.concatenate([a[j][q] for a in acc[k]])[:n].mean()) for q, f in enumerate(FIGS)}
            for j, s in enumerate(sigmas)
        }
    return out


def capture_bank(sigmas, modes, seeds, max_frames: int = 300, batch: int = 16) -> dict:
    """``mjxmocap.evaluate``'s bank table for every (seed, mode, sigma); a seed draws the observations and the key."""
    return H.capture_sweep("smooth_sigma", "sigma", sigmas, modes, seeds, max_frames, batch)


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kin = res["kinematic"]["variants"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for k, d in kin.items():
        sig = [float(s) for s in d]
        ax[0].plot(sig, [v["e_s_mm"] for v in d.values()], "o-", label=k)
        ax[1].plot(sig, [v["pa_mpjpe_mm"] for v in d.values()], "o-", label=k)
    ax[0].set_title("speed error e_s (mm / frame)")
    ax[1].set_title("PA-MPJPE (mm)")
    for a in ax:
        a.set_xlabel("filter sigma (frames)")
        a.legend(fontsize=8)
    fig.suptitle(f"held-out windows, synthetic detections ({res['kinematic']['windows']} windows)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sigmas", default="0,1,1.5,2,3", help="filter sigmas (frames) for the kinematic windows")
    ap.add_argument("--capture-sigmas", default="0,1.5", help="sigmas for the capture evaluation ('' = skip)")
    ap.add_argument("--modes", default="full", help="capture modes to evaluate")
    ap.add_argument("--seeds", default="0,1", help="capture seeds (observation noise and key), each with every sigma")
    ap.add_argument("--out", default="experiments/results/smooth_reference.json")
    a = ap.parse_args(argv)
    try:
        sig, csig = H.parse_list(a.sigmas, float), H.parse_list(a.capture_sigmas, float)
        modes, seeds = H.parse_list(a.modes), H.parse_list(a.seeds, int)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if any(s < 0 for s in sig + csig) or any(m not in P.MODES for m in modes):
        print(f"error: sigmas must be >= 0 and modes among {P.MODES}", file=sys.stderr)
        return 2
    t0 = time.time()
    res = {"kinematic": kinematic_windows(sig)}
    for k, d in res["kinematic"]["variants"].items():
        for s, v in d.items():
            print(f"{k:<10} sigma {s:>4}: PA-MPJPE {v['pa_mpjpe_mm']:.1f}, MPJPE {v['mpjpe_mm']:.1f}, "
                  f"e_s {v['e_s_mm']:.2f} mm")  # fmt: skip
    if csig:
        P.enable_compile_cache()  # one program per (mode, sigma): the second seed loads it
        res["capture"] = capture_bank(csig, modes, seeds)
        for name, r in res["capture"]["runs"].items():
            o = r["overall"]
            print(f"{name}: sim " + ", ".join(f"{c} {o['sim'][c]:.3g}" for c in capeval.COLUMNS)
                  + f"; kin PA-MPJPE {o['kin']['pa_mpjpe_mm']:.1f}, e_s {o['kin']['e_s_mm']:.1f}")  # fmt: skip
    H.write_result(res, a.out, "experiments.smooth_reference", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
