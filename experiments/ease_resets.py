"""Easing the output across reset jumps (``capture.ease``), side by side with the simulated output.

    python -m experiments.ease_resets [--frames 0,4,8] [--sides after,before] [--seeds 0,1] [--modes full] [--demo]
        [--out experiments/results/ease_resets.json]

Where tracking fails the capture resets the humanoid onto the estimate: a
jump of up to ``config.fail_distance`` in one frame. ``config.ease_frames``
= k > 0 fades that jump out over k frames after it (an offset from the
motion's continuation; ``capture.ease``). This runs ``mjxmocap.evaluate``'s
bank evaluation (held-out flat-floor clips, 300 frames, true camera, shipped
weights, the CPU's default engine) for every k, seed and mode, in one
process, and reports the table: pose errors, e_s (all frame pairs, and over
the pairs the simulation stepped through), sigma_s, jitter, foot sliding,
penetration and floating (from the eased soles), and the share of frames
the easing changed. k = 0 is the capture as it is.

``--demo`` also captures the bundled demo clip (no ground truth;
``mjxmocap.infer`` with its calibration, as ``make demo``, the 2D detected
once) with every k, and records its ``summary.json`` quality figures and the
pelvis's fastest frame-to-frame speed under "demo"; ``--demo-only`` adds
just that to an existing ``--out`` JSON.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.config import EASE_SIDES  # noqa: E402

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "sigma_s_mm", "jitter_m_s3", "foot_sliding_mm",
        "penetration_mm", "floating_mm", "success_frames", "eased_frames")  # fmt: skip


def settings(frames, sides) -> list[tuple[int, str]]:
    """(ease_frames, ease_side) pairs: k = 0 once (nothing is eased), every other k on every side."""
    return [(k, s) for k in frames for s in ((sides[0],) if k == 0 else sides)]


def name(k: int, side: str) -> str:
    return "ease_frames=0" if k == 0 else f"ease_frames={k}/{side}"


def run(frames, sides, seeds, modes, max_frames: int = 300, batch: int = 16) -> dict:
    pairs = settings(frames, sides)
    out = H.capture_sweep(("ease_frames", "ease_side"), "ease", pairs, modes, seeds, max_frames, batch)
    out["mean_over_seeds"] = {}
    for mode in modes:
        for k, side in pairs:
            rs = [r for r in out["runs"].values() if r["mode"] == mode and tuple(r["ease"]) == (k, side)]
            out["mean_over_seeds"][f"{mode}/{name(k, side)}"] = {
                f: float(np.mean([r["overall"]["sim"][f] for r in rs])) for f in FIGS
            }
    return out


DEMO_VIDEO = os.path.join(P.REPO, "assets", "video", "sports2d_demo.mp4")
DEMO_CALIB = os.path.join(P.REPO, "assets", "video", "sports2d_demo_calib.toml")
DEMO_FIGS = ("foot_sliding_mm", "foot_sliding_tracked_mm", "floating_mm", "penetration_mean_mm",
             "penetration_max_mm", "jitter_m_s3")  # fmt: skip


def demo_runs(frames, sides, out_dir: str) -> dict:
    """``make demo``'s capture (in ``out_dir``) eased for every (k, side) (the 2D detected once)."""
    import json

    from mjxmocap import infer
    from mjxmocap.export.motion_npz import read_motion_npz

    base = ["--video", DEMO_VIDEO, "--calib", DEMO_CALIB, "--out", out_dir, "--no-render", "--no-overlay", "--quiet"]
    runs = {}
    for i, (k, side) in enumerate(settings(frames, sides)):
        ease = ["--ease-resets", str(k), "--ease-side", side]
        if infer.main([*base, *(["--reuse-detections"] if i else []), *ease]) != 0:
            raise RuntimeError(f"mjxmocap.infer with {' '.join(ease)} failed")
        with open(os.path.join(out_dir, "summary.json")) as f:
            q = json.load(f)
        m = read_motion_npz(os.path.join(out_dir, "motion.npz"))
        pelvis = np.linalg.norm(np.diff(m["joints"][:, 0], axis=0), axis=-1) * m["fps"]
        runs[name(k, side)] = {"ease_frames": k, "ease_side": side, "success_share": q["success_rate"],
                                    "eased_share": q["eased_share"], "pelvis_peak_speed_m_s": float(pelvis.max()),
                                    **{f: q["quality"][f] for f in DEMO_FIGS}}  # fmt: skip
    return {"runs": runs, "frames": q["frames"]}


def _plot(res: dict, png: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["mean_over_seeds"]
    ks, sides = res["frames"], res["sides"]
    modes = sorted({n.split("/")[0] for n in rows})
    figs = ("e_s_mm", "jitter_m_s3", "foot_sliding_mm", "penetration_mm", "mpjpe_mm", "pa_mpjpe_mm")
    fig, axes = plt.subplots(1, len(figs), figsize=(3.2 * len(figs), 3.0))
    for ax, f in zip(axes, figs, strict=True):
        for m in modes:
            for side in sides:
                ax.plot(ks, [rows[f"{m}/{name(k, side)}"][f] for k in ks], "o-", label=f"{m}, {side}")
        ax.set_title(f.replace("_", " "), fontsize=9)
        ax.set_xlabel("ease frames (0 = simulated as is)", fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"easing the reset jumps, held-out clips, means over seeds {res['seeds']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", default="0,4,8", help="ease_frames values (0 = the capture as it is)")
    ap.add_argument("--sides", default="after,before", help="ease_side values (after, before) for every k > 0")
    H.add_sweep_args(ap, "experiments/results/ease_resets.json", "value")
    a = ap.parse_args(argv)
    try:
        modes, seeds = H.modes_and_seeds(a.modes, a.seeds)
        frames, sides = H.parse_list(a.frames, int), H.parse_list(a.sides)
        if not frames or min(frames) < 0:
            raise ValueError("--frames: values >= 0")
        if not sides or any(x not in EASE_SIDES for x in sides):
            raise ValueError(f"--sides: among {EASE_SIDES}")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    def sweep():
        res = run(frames, sides, seeds, modes, a.max_frames)
        res.update(seeds=seeds, frames=frames, sides=sides)
        return res

    return H.sweep_main(a, "experiments.ease_resets", argv, sweep, lambda d: demo_runs(frames, sides, d), _plot)

if __name__ == "__main__":
    sys.exit(main())
