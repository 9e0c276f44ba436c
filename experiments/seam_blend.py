"""Do the capture's window seams cost tracking? The seam blend on and off, side by side.

    python -m experiments.seam_blend [--seeds 0,1,2] [--modes full,denoise]
        [--out experiments/results/seam_blend.json]

The capture runs 48-frame windows 32 frames apart, in order, and carries
the humanoid's physical state from one window to the next. Each window's
estimate comes from its own denoising, so where a window starts the
reference the humanoid follows can jump away from where the previous
window's estimate had it. ``config.blend_seams`` cross-fades each window's
estimate over the 16 frames it shares with the previous window, from that
window's final estimate to its own (``pipeline.seam_blend``).

This runs ``mjxmocap.evaluate``'s bank evaluation (held-out flat-floor
clips, 300 frames, true camera, shipped weights, the CPU's default engine)
with the blend off and on for every seed and mode, in one process, and
reports the table plus what happens at the seams, by the frame's position
in its window (frame 0 = the first frame a window contributes):

- ``failed_share_by_position``: share of frames whose tracking failed;
- ``kin_speed_error_by_position_mm``: speed error (PhysCap's e_s term) of
  the kinematic output, the estimate the humanoid followed;
- ``sim_speed_error_by_position_mm``: the same for the simulated output.

``--demo-seeds 0,1,2,3`` also captures the bundled demo clip (no ground
truth; ``mjxmocap.infer`` with its calibration, as ``make demo``) with the
blend off and on for each seed, detecting the 2D once, and records each
run's ``summary.json`` figures (frames tracked, sliding, floating,
penetration, jitter) under "demo".

Writes the JSON and a plot beside it (.png).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "foot_sliding_mm", "penetration_mm",
        "success_frames")  # fmt: skip


def _speed_error(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """[T - 1] mean over joints of | |p[t+1] - p[t]| - |g[t+1] - g[t]| |, mm (metrics.speed_error's term)."""
    sp = lambda x: np.linalg.norm(np.diff(x, axis=0), axis=-1)  # noqa: E731
    return 1000.0 * np.abs(sp(p) - sp(g)).mean(-1)


def by_position(clips: list[dict], stride: int) -> dict:
    """Per position in the window (frame index mod ``stride``), over all clips' frames 1 .. T-1."""
    fail, kin, sim, n = (np.zeros(stride) for _ in range(4))
    for c in clips:
        f = c.pop("frames_out")
        T = len(f["gt"])
        pos = np.arange(1, T) % stride  # the pair (t-1, t) is charged to frame t
        np.add.at(fail, pos, 1.0 - f["success"][1:].astype(float))
        np.add.at(kin, pos, _speed_error(f["kin"], f["gt"]))
        np.add.at(sim, pos, _speed_error(f["sim"], f["gt"]))
        np.add.at(n, pos, 1.0)
    n = np.maximum(n, 1)
    return {"failed_share_by_position": (fail / n).tolist(), "kin_speed_error_by_position_mm": (kin / n).tolist(),
            "sim_speed_error_by_position_mm": (sim / n).tolist()}  # fmt: skip


def run(seeds, modes, max_frames: int = 300, batch: int = 16) -> dict:
    stride = int(P.default_config().stride)
    out = H.capture_sweep("blend_seams", "blend", ["off", "on"], modes, seeds, max_frames, batch,
                          conv=lambda v: v == "on", per_frame=True)  # fmt: skip
    for r in out["runs"].values():
        r["blend_seams"] = r.pop("blend")
        r["seams"] = by_position(r["clips"], stride)
    out["mean_over_seeds"] = summarise(out["runs"], modes)
    return out


def summarise(runs: dict, modes) -> dict:
    """Means over the seeds per (mode, blend): the table, and the seam against the other frames.

    Position 0 holds the speed of the pair (last frame of window j - 1, first
    of window j): the seam itself. A window's first frame starts from the
    carried state and is never judged, so a failure the seam causes shows at
    position 1. "elsewhere" = positions 2 .. stride - 1.
    """
    res = {}
    for mode in modes:
        for v in (False, True):
            rs = [r for r in runs.values() if r["mode"] == mode and r["blend_seams"] == v]
            m = {f: float(np.mean([r["overall"]["sim"][f] for r in rs])) for f in FIGS}
            m["kin_pa_mpjpe_mm"] = float(np.mean([r["overall"]["kin"]["pa_mpjpe_mm"] for r in rs]))
            m["kin_e_s_mm"] = float(np.mean([r["overall"]["kin"]["e_s_mm"] for r in rs]))
            prof = {k: np.mean([r["seams"][k] for r in rs], axis=0) for k in rs[0]["seams"]}
            m["failed_share_after_seam"] = float(prof["failed_share_by_position"][1])
            m["failed_share_elsewhere"] = float(np.mean(prof["failed_share_by_position"][2:]))
            for tag in ("kin", "sim"):
                p = prof[f"{tag}_speed_error_by_position_mm"]
                m[f"{tag}_speed_error_at_seam_mm"] = float(p[0])
                m[f"{tag}_speed_error_elsewhere_mm"] = float(np.mean(p[2:]))
            res[f"{mode}/blend_seams={'on' if v else 'off'}"] = m
    return res


DEMO_FIGS = ("foot_sliding_mm", "foot_sliding_tracked_mm", "floating_mm", "penetration_mean_mm", "jitter_m_s3")
DEMO_VIDEO = os.path.join(P.REPO, "assets", "video", "sports2d_demo.mp4")
DEMO_CALIB = os.path.join(P.REPO, "assets", "video", "sports2d_demo_calib.toml")


def _infer(argv) -> None:
    from mjxmocap import infer

    if infer.main(argv) != 0:
        raise RuntimeError(f"python -m mjxmocap.infer {' '.join(argv)} failed")


def demo_runs(seeds, out_dir: str) -> dict:
    """``make demo``'s capture (in ``out_dir``) for every seed, blend off and on (the 2D detected once)."""
    import json

    base = ["--video", DEMO_VIDEO, "--calib", DEMO_CALIB, "--out", out_dir, "--no-render", "--no-overlay", "--quiet"]
    _infer(base)  # detect once: every run below reuses the detections
    runs = {}
    for seed in seeds:
        for v in (False, True):
            _infer([*base, "--reuse-detections", "--seed", str(seed), *([] if v else ["--no-blend-seams"])])
            with open(os.path.join(out_dir, "summary.json")) as f:
                q = json.load(f)
            runs[f"seed={seed}/blend={'on' if v else 'off'}"] = {
                "seed": seed, "blend_seams": v, "success_share": q["success_rate"],
                **{k: q["quality"][k] for k in DEMO_FIGS}}  # fmt: skip
    mean = {}
    for v in (False, True):
        rs = [r for r in runs.values() if r["blend_seams"] == v]
        mean[f"blend_seams={'on' if v else 'off'}"] = {k: float(np.mean([r[k] for r in rs]))
                                                      for k in ("success_share", *DEMO_FIGS)}  # fmt: skip
    return {"runs": runs, "mean_over_seeds": mean, "frames": q["frames"]}


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = list(res["runs"].values())
    panels = (("failed_share_by_position", "share of frames failed"),
              ("kin_speed_error_by_position_mm", "estimate followed: speed error (mm / frame)"),
              ("sim_speed_error_by_position_mm", "simulated output: speed error (mm / frame)"))  # fmt: skip
    fig, ax = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 3.4))
    for a, (k, title) in zip(ax, panels, strict=True):
        for mode in sorted({r["mode"] for r in runs}):
            for v, style in ((False, "--"), (True, "-")):
                rs = [r for r in runs if r["mode"] == mode and r["blend_seams"] == v]
                prof = np.mean([r["seams"][k] for r in rs], axis=0)
                a.plot(np.arange(len(prof)), prof, style, marker=".",
                       label=f"{mode}, blend {'on' if v else 'off'}")  # fmt: skip
        a.set_title(title, fontsize=10)
        a.set_xlabel("frame in its window (0 = where a window starts)")
    ax[0].legend(fontsize=8)
    seeds = sorted({r["seed"] for r in runs})
    fig.suptitle(f"capture of {len(res['clips'])} held-out clips ({res['frames']} frames), "
                 f"synthetic detections, mean over seeds {seeds}")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modes", default="full,denoise", help="capture modes to evaluate")
    ap.add_argument("--seeds", default="0,1,2", help="seeds (observations and key), each with the blend off and on")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--demo-seeds", default="", help="also capture the demo clip with these seeds (e.g. 0,1,2,3)")
    ap.add_argument("--demo-only", action="store_true", help="only the demo runs, added to an existing --out JSON")
    ap.add_argument("--out", default="experiments/results/seam_blend.json")
    a = ap.parse_args(argv)
    try:
        modes, seeds = H.modes_and_seeds(a.modes, a.seeds)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        demo_seeds = H.parse_list(a.demo_seeds, int)
    except ValueError as e:
        print(f"error: --demo-seeds: {e}", file=sys.stderr)
        return 2
    if a.demo_only and not (demo_seeds and os.path.exists(a.out)):
        print("error: --demo-only needs --demo-seeds and an existing --out JSON", file=sys.stderr)
        return 2
    t0 = time.time()
    if a.demo_only:
        res = H.read_result(a.out)
    else:
        res = run(seeds, modes, a.max_frames)
        for name, r in res["runs"].items():
            o = r["overall"]["sim"]
            print(f"{name}: " + ", ".join(f"{f} {o[f]:.3g}" for f in FIGS))
        for name, o in res["mean_over_seeds"].items():
            print(f"mean {name}: " + ", ".join(f"{f} {v:.3g}" for f, v in o.items()))
    if demo_seeds:
        H.demo_part(res, "demo", lambda d: demo_runs(demo_seeds, d), "experiments.seam_blend", argv, t0)
        for name, o in res["demo"]["mean_over_seeds"].items():
            print(f"demo mean {name}: " + ", ".join(f"{f} {v:.4g}" for f, v in o.items()))
    if a.demo_only:
        H.write_updated(res, a.out)
    else:
        H.write_result(res, a.out, "experiments.seam_blend", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
