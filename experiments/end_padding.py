"""What the capture puts past a clip's end, side by side: the last frame held, or undetected frames.

    python -m experiments.end_padding [--seeds 0,1] [--modes full]
        [--out experiments/results/end_padding.json]

A clip rarely fills its last 48-frame window, and a batch of clips is
padded to its longest. The padding's output is dropped, but the VAE's
bidirectional GRU and the denoiser read it as context for the clip's last
frames. ``pipeline.window_batch(pad=...)``: "hold" repeats the last frame
with its confidence (the default since 2026-12-18), "undetected" repeats
its keypoints with confidence 0 (the behaviour before).

This runs ``mjxmocap.evaluate``'s bank evaluation (held-out flat-floor
clips, 300 frames, true camera, shipped weights, the CPU's default engine)
with each padding for every seed and mode, in one process, and reports the
table plus the world-frame joint error over each clip's last 5 frames
(``last5_kin_mm``, ``last5_sim_mm``), against its other frames.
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

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "foot_sliding_mm", "success_frames")
LAST = 5


def _ends(rows: list[dict]) -> dict:
    """Mean world joint error (mm) over each clip's last LAST frames and over its others; drops frames_out."""
    err = lambda a, b: 1000.0 * np.linalg.norm(a - b, axis=-1).mean(-1)  # noqa: E731  [T]
    out = {"last5_kin_mm": [], "last5_sim_mm": [], "others_kin_mm": [], "others_sim_mm": []}
    for r in rows:
        f = r.pop("frames_out")
        for tag in ("kin", "sim"):
            e = err(f[tag], f["gt"])
            out[f"last5_{tag}_mm"].append(float(e[-LAST:].mean()))
            out[f"others_{tag}_mm"].append(float(e[:-LAST].mean()))
    return {k: float(np.mean(v)) for k, v in out.items()}


def run(seeds, modes, max_frames: int = 300, batch: int = 16) -> dict:
    out = H.capture_sweep("end_padding", "pad", P.END_PADDING, modes, seeds, max_frames, batch, conv=str,
                          per_frame=True, argument=True)  # fmt: skip
    for r in out["runs"].values():
        r["end_padding"] = r.pop("pad")
        r["ends"] = _ends(r["clips"])
    out["mean_over_seeds"] = {}
    for mode in modes:
        for pad in P.END_PADDING:
            rs = [r for r in out["runs"].values() if r["mode"] == mode and r["end_padding"] == pad]
            m = {f: float(np.mean([r["overall"]["sim"][f] for r in rs])) for f in FIGS}
            m["kin_pa_mpjpe_mm"] = float(np.mean([r["overall"]["kin"]["pa_mpjpe_mm"] for r in rs]))
            m.update({k: float(np.mean([r["ends"][k] for r in rs])) for k in rs[0]["ends"]})
            out["mean_over_seeds"][f"{mode}/pad={pad}"] = m
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modes", default="full", help="capture modes to evaluate")
    ap.add_argument("--seeds", default="0,1", help="seeds (observations and key), each with both paddings")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--out", default="experiments/results/end_padding.json")
    a = ap.parse_args(argv)
    try:
        modes, seeds = H.modes_and_seeds(a.modes, a.seeds)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    res = run(seeds, modes, a.max_frames)
    for name, o in res["mean_over_seeds"].items():
        print(f"mean {name}: " + ", ".join(f"{f} {v:.4g}" for f, v in o.items()))
    H.write_result(res, a.out, "experiments.end_padding", argv, t0, lambda res, png: None)  # a table, no plot
    return 0


if __name__ == "__main__":
    sys.exit(main())
