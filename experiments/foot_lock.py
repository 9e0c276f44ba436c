"""Foot locking (``capture.footlock``) side by side with the simulated output.

    python -m experiments.foot_lock [--settings off,3,6] [--ease 0] [--seeds 0,1] [--modes full] [--demo]
        [--out experiments/results/foot_lock.json]

A weak policy lets planted feet skate. ``config.foot_lock`` holds each
stance's heel and toe at their mean floor position by solving the legs after
the capture, fading in and out over ``config.foot_lock_blend`` frames. This
runs ``mjxmocap.evaluate``'s bank evaluation (held-out flat-floor clips, 300
frames, true camera, shipped weights, the CPU's default engine) for every
setting ("off", or a blend in frames), seed and mode in one process, and
reports pose errors, e_s, jitter, penetration, floating and the foot sliding
*of the ground truth's planted feet* (``eval.metrics.foot_sliding``: the
frames where the true foot moves under 1 cm), which the lock does not see:
it locks on the simulator's contacts. ``--ease K`` eases reset jumps over K
frames first (``--ease-resets``), in every setting.

``--demo`` also captures the bundled demo clip (``mjxmocap.infer`` with its
calibration, as ``make demo``, the 2D detected once) in every setting and
records its ``summary.json`` figures. There the sliding is measured over the
simulator's contacts, the same ones the lock holds, so it shows what a user
sees, not an independent check; the bank's figure is that.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "sigma_s_mm", "jitter_m_s3", "foot_sliding_mm",
        "e_fz_mm", "penetration_mm", "floating_mm", "success_frames", "foot_locked_frames")  # fmt: skip
DEMO_VIDEO = os.path.join(P.REPO, "assets", "video", "sports2d_demo.mp4")
DEMO_CALIB = os.path.join(P.REPO, "assets", "video", "sports2d_demo_calib.toml")
DEMO_FIGS = ("foot_sliding_mm", "foot_sliding_tracked_mm", "floating_mm", "penetration_mean_mm",
             "penetration_max_mm", "jitter_m_s3")  # fmt: skip


def parse_settings(text: str) -> list[str]:
    """"off" or a blend (frames, >= 0) per item."""
    out = H.parse_list(text)
    for s in out:
        if s != "off" and not (s.isdigit() and int(s) >= 0):
            raise ValueError(f"--settings: 'off' or a blend in frames (>= 0), got {s!r}")
    if not out:
        raise ValueError("--settings: at least one")
    return out


def config_of(setting: str, ease: int) -> tuple:
    """(foot_lock, foot_lock_blend, ease_frames) for one setting."""
    return (False, P.default_config().foot_lock_blend, ease) if setting == "off" else (True, int(setting), ease)


def name(setting: str) -> str:
    return "foot_lock=off" if setting == "off" else f"foot_lock=blend{setting}"


def run(settings, ease, seeds, modes, max_frames: int = 300, batch: int = 16) -> dict:
    values = [config_of(s, ease) for s in settings]
    out = H.capture_sweep(("foot_lock", "foot_lock_blend", "ease_frames"), "foot_lock", values, modes, seeds,
                          max_frames, batch)  # fmt: skip
    out["mean_over_seeds"] = {}
    for mode in modes:
        for s, v in zip(settings, values, strict=True):
            rs = [r for r in out["runs"].values() if r["mode"] == mode and tuple(r["foot_lock"]) == v]
            out["mean_over_seeds"][f"{mode}/{name(s)}"] = {
                f: float(np.mean([r["overall"]["sim"][f] for r in rs])) for f in FIGS
            }
    return out


def demo_runs(settings, ease: int, out_dir: str) -> dict:
    """``make demo``'s capture (in ``out_dir``) in every setting (the 2D detected once)."""
    import json

    from mjxmocap import infer
    from mjxmocap.export.motion_npz import read_motion_npz

    base = ["--video", DEMO_VIDEO, "--calib", DEMO_CALIB, "--out", out_dir, "--no-render", "--no-overlay", "--quiet",
            "--ease-resets", str(ease)]  # fmt: skip
    runs = {}
    for i, s in enumerate(settings):
        lock = [] if s == "off" else ["--foot-lock", "--foot-lock-blend", s]
        if infer.main([*base, *(["--reuse-detections"] if i else []), *lock]) != 0:
            raise RuntimeError(f"mjxmocap.infer with {' '.join(lock)} failed")
        with open(os.path.join(out_dir, "summary.json")) as f:
            q = json.load(f)
        m = read_motion_npz(os.path.join(out_dir, "motion.npz"))
        pelvis = np.linalg.norm(np.diff(m["joints"][:, 0], axis=0), axis=-1) * m["fps"]
        runs[name(s)] = {"setting": s, "success_share": q["success_rate"],
                         "foot_locked_share": q["foot_locked_share"], "pelvis_peak_speed_m_s": float(pelvis.max()),
                         "lock_s": q["timings_s"].get("lock planted feet", 0.0),
                         **{f: q["quality"][f] for f in DEMO_FIGS}}  # fmt: skip
    return {"runs": runs, "frames": q["frames"], "ease_frames": ease}


def _plot(res: dict, png: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["mean_over_seeds"]
    figs = ("foot_sliding_mm", "e_s_mm", "jitter_m_s3", "penetration_mm", "mpjpe_mm", "pa_mpjpe_mm")
    modes = sorted({n.split("/")[0] for n in rows})
    fig, axes = plt.subplots(1, len(figs), figsize=(3.2 * len(figs), 3.0))
    for ax, f in zip(axes, figs, strict=True):
        for m in modes:
            ax.bar([f"{m}\n{s}" for s in res["settings"]], [rows[f"{m}/{name(s)}"][f] for s in res["settings"]])
        ax.set_title(f.replace("_", " "), fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"foot lock (blend frames), held-out clips, means over seeds {res['seeds']}; "
                 f"reset easing {res['ease']} frames", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--settings", default="off,3,6", help="'off' or a blend in frames, comma-separated")
    ap.add_argument("--ease", type=int, default=0, help="ease reset jumps over this many frames first (0 = off)")
    H.add_sweep_args(ap, "experiments/results/foot_lock.json", "setting")
    a = ap.parse_args(argv)
    try:
        modes, seeds = H.modes_and_seeds(a.modes, a.seeds)
        settings = parse_settings(a.settings)
        if a.ease < 0:
            raise ValueError("--ease: frames >= 0")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    def sweep():
        res = run(settings, a.ease, seeds, modes, a.max_frames)
        res.update(seeds=seeds, settings=settings, ease=a.ease)
        return res

    return H.sweep_main(a, "experiments.foot_lock", argv, sweep, lambda d: demo_runs(settings, a.ease, d), _plot)

if __name__ == "__main__":
    sys.exit(main())
