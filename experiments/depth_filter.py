"""A filter on the estimate's distance from the camera alone (``config.depth_sigma``), side by side.

    python -m experiments.depth_filter [--depth-sigmas 0,2,4] [--seeds 0,1] [--modes full]
        [--demo] [--demo-seeds 0,1,2,3] [--out experiments/results/depth_filter.json]

A single camera sees where a body is across the image much better than how
far away it is. On the demo clip the final estimate's pelvis steps 0.2-0.4 m
along the camera axis from one frame to the next, and the humanoid, which
follows its reference with momentum, fails right there (``motion.npz``:
the sim overshoots the step, is 0.2 m off a few frames later and is reset).
``pipeline.smooth_depth`` filters the root's distance from the camera over
frames with a Gaussian of ``depth_sigma`` frames, after the whole-motion
filter (``smooth_sigma``), and leaves the ray the root projects along alone.

Three measurements, with the shipped weights:

1. Kinematic: held-out 48-frame windows (stride 24, synthetic detections),
   ``vae_mean`` and ``denoise_5`` filtered as the capture's reference is
   (``smooth_sigma``, then each depth sigma): MPJPE, PA-MPJPE, e_s and the
   root's camera-distance error against the truth.
2. Capture: ``mjxmocap.evaluate``'s bank evaluation (held-out flat-floor
   clips, 300 frames, true camera, the CPU's default engine) for every depth
   sigma and seed, one after the other in one process.
3. ``--demo``: the bundled clip (``mjxmocap.infer`` with and without ``make
   demo``'s calibration, the 2D detected once) for every depth sigma and
   ``--demo-seeds``: its ``summary.json`` quality figures, frames tracked and
   the number of failures (runs of failed frames, from ``motion.npz``).
   ``--demo-only`` adds that to an existing ``--out`` JSON.

Writes the JSON (no plot: the figures are a table).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from experiments.compare_judged import count_failure_runs  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.eval import metrics as mt  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402

VARIANTS = ("vae_mean", "denoise_5")
KIN_FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "e_s_mm", "depth_err_mm")
FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "foot_sliding_mm", "success_frames")
DEMO_FIGS = ("foot_sliding_mm", "foot_sliding_tracked_mm", "floating_mm", "penetration_mean_mm", "jitter_m_s3")
DEMO_VIDEO = os.path.join(P.REPO, "assets", "video", "sports2d_demo.mp4")
DEMO_CALIB = os.path.join(P.REPO, "assets", "video", "sports2d_demo_calib.toml")


def kinematic_windows(depth_sigmas, stride: int = 24, batch: int = 64, seed: int = 7) -> dict:
    ctx = H.heldout_windows(stride, batch)
    off = ctx.off
    sig = float(P.default_config().smooth_sigma)

    @jax.jit
    def figures(x, x_gt):
        jg, _ = feat.camera_joints(x_gt, off)
        dg = jnp.linalg.norm(x_gt[..., feat.MOTION_ROT_DIM:], axis=-1)
        rows = []
        for d in depth_sigmas:
            xf = P.reference_filter(x, sig, d)
            jp, _ = feat.camera_joints(xf, off)
            dp = jnp.linalg.norm(xf[..., feat.MOTION_ROT_DIM:], axis=-1)
            rows.append((mt.mpjpe(jp, jg), mt.pa_mpjpe(jp, jg), mt.speed_error(jp, jg)[0],
                         1000.0 * jnp.mean(jnp.abs(dp - dg), axis=-1)))  # fmt: skip
        return rows

    acc = {k: [] for k in VARIANTS}
    for b, ks in H.batches(ctx, seed):
        for k in VARIANTS:
            x = ctx.variants[k](ctx.dn_params, ctx.vae_params, b, ks)
            acc[k].append(jax.tree.map(np.asarray, figures(x, b["x"])))
    out = {"windows": ctx.n, "window": int(ctx.cfg.model.window), "stride": stride, "smooth_sigma": sig,
           "variants": {}}  # fmt: skip
    for k in VARIANTS:
        cols = [[np.concatenate([a[j][q] for a in acc[k]])[: ctx.n] for q in range(len(KIN_FIGS))]
                for j in range(len(depth_sigmas))]  # fmt: skip
        out["variants"][k] = {str(d): {f: float(cols[j][q].mean()) for q, f in enumerate(KIN_FIGS)}
                              for j, d in enumerate(depth_sigmas)}  # fmt: skip
    return out


def capture_bank(depth_sigmas, modes, seeds, max_frames: int = 300, batch: int = 16) -> dict:
    out = H.capture_sweep("depth_sigma", "depth_sigma", depth_sigmas, modes, seeds, max_frames, batch)
    out["mean_over_seeds"] = {}
    for mode in modes:
        for d in depth_sigmas:
            rs = [out["runs"][f"seed={s}/{mode}/depth_sigma={d}"]["overall"] for s in seeds]
            m = {f: float(np.mean([r["sim"][f] for r in rs])) for f in FIGS}
            m["kin_mpjpe_mm"] = float(np.mean([r["kin"]["mpjpe_mm"] for r in rs]))
            out["mean_over_seeds"][f"{mode}/depth_sigma={d}"] = m
    return out


def demo_runs(depth_sigmas, seeds, out_dir: str, detections: str | None = None) -> dict:
    """The demo clip for every (calibrated or not, depth sigma, seed); the 2D detected once."""
    from mjxmocap import infer

    runs = {}
    det = os.path.join(out_dir, "detections.npz")
    if detections:
        shutil.copy(detections, det)
    for calib in (True, False):
        for d in depth_sigmas:
            rows = []
            for s in seeds:
                args = ["--video", DEMO_VIDEO, "--out", out_dir, "--no-render", "--no-overlay", "--quiet",
                        "--seed", str(s), "--depth-smooth", str(d)]  # fmt: skip
                args += ["--calib", DEMO_CALIB] if calib else []
                args += ["--reuse-detections"] if os.path.exists(det) else []
                if infer.main(args) != 0:
                    raise RuntimeError(f"mjxmocap.infer {' '.join(args)} failed")
                with open(os.path.join(out_dir, "summary.json")) as f:
                    q = json.load(f)
                with np.load(os.path.join(out_dir, "motion.npz")) as z:
                    fails = int(count_failure_runs(z["success"]))
                rows.append({"seed": s, "success_share": q["success_rate"], "failure_runs": fails,
                             **{f: q["quality"][f] for f in DEMO_FIGS}})  # fmt: skip
            key = f"{'calib' if calib else 'no_calib'}/depth_sigma={d}"
            mean = {f: float(np.mean([r[f] for r in rows])) for f in rows[0] if f != "seed"}
            runs[key] = {"calib": calib, "depth_sigma": d, "seeds": rows, "mean": mean}
    return {"runs": runs, "seeds": list(seeds)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--depth-sigmas", default="0,2,4", help="depth filter sigmas (frames) to compare")
    ap.add_argument("--seeds", default="0,1", help="bank-capture seeds (observations and key)")
    ap.add_argument("--modes", default="full", help="capture modes to evaluate")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--no-kinematic", action="store_true", help="skip the kinematic windows")
    ap.add_argument("--no-capture", action="store_true", help="skip the bank capture")
    ap.add_argument("--demo", action="store_true", help="also capture the demo clip with every depth sigma")
    ap.add_argument("--demo-only", action="store_true", help="only the demo runs, added to an existing --out JSON")
    ap.add_argument("--demo-seeds", default="0,1,2,3", help="seeds of the demo runs")
    ap.add_argument("--detections", default=None, help="a detections.npz of the demo clip to reuse (make demo's)")
    ap.add_argument("--out", default="experiments/results/depth_filter.json")
    a = ap.parse_args(argv)
    try:
        dsig = H.parse_list(a.depth_sigmas, float)
        modes, seeds = H.modes_and_seeds(a.modes, a.seeds)
        demo_seeds = H.parse_list(a.demo_seeds, int)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not dsig or any(d < 0 for d in dsig) or not demo_seeds:
        print("error: depth sigmas must be >= 0, with at least one sigma and one demo seed", file=sys.stderr)
        return 2
    if a.detections and not os.path.isfile(a.detections):
        print(f"error: no detections file {a.detections!r}", file=sys.stderr)
        return 2
    t0 = time.time()
    if a.demo_only:
        if not os.path.exists(a.out):
            print("error: --demo-only needs an existing --out JSON", file=sys.stderr)
            return 2
        res = H.read_result(a.out)
    else:
        res = {}
        if not a.no_kinematic:
            res["kinematic"] = kinematic_windows(dsig)
            for k, d in res["kinematic"]["variants"].items():
                for s, v in d.items():
                    print(f"{k:<10} depth sigma {s:>4}: " + ", ".join(f"{f} {x:.2f}" for f, x in v.items()))
        if not a.no_capture:
            P.enable_compile_cache()
            res["capture"] = capture_bank(dsig, modes, seeds, a.max_frames)
            for key, o in res["capture"]["mean_over_seeds"].items():
                print(f"mean {key}: " + ", ".join(f"{f} {v:.4g}" for f, v in o.items()))
        H.write_result(res, a.out, "experiments.depth_filter", argv, t0, lambda res, png: None)
    if a.demo or a.demo_only:
        H.demo_part(res, "demo", lambda d: demo_runs(dsig, demo_seeds, d, a.detections), "experiments.depth_filter",
                    argv, t0)  # fmt: skip
        for key, o in res["demo"]["runs"].items():
            print(f"demo {key}: " + ", ".join(f"{f} {v:.4g}" for f, v in o["mean"].items()))
        H.write_updated(res, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
