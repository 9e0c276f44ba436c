"""When should the capture reset a failing humanoid? The reset distance, side by side.

    python -m experiments.reset_distance [--distances 0.2,0.3,0.4,0.5] [--seeds 0,1]
        [--modes full] [--out experiments/results/reset_distance.json]

Inside the capture a frame fails when the simulated bodies are on average
further than ``config.fail_distance`` from the reference (the estimate);
the humanoid is then put back onto the reference at that frame
(``capture.track``, PhysDiff's reset) and the frame is flagged. A reset is
a jump: the further the humanoid has drifted, the bigger the jump, but a
tighter distance resets more often. This runs ``mjxmocap.evaluate``'s bank
evaluation (held-out flat-floor clips, 300 frames, true camera, shipped
weights) for every distance and seed, one after the other in one process,
and reports the simulated output's table, including e_s over the frame
pairs the simulation stepped through (``e_s_tracked_mm``) next to e_s over
all pairs. Frames tracked (``success_frames``) are judged by the distance
used, so a tighter distance is a stricter judge too.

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

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "foot_sliding_mm", "success_frames")


def run(distances, seeds, modes, max_frames: int = 300, batch: int = 16) -> dict:
    out = H.capture_sweep("fail_distance", "distance", distances, modes, seeds, max_frames, batch)
    for r in out["runs"].values():
        r["fail_distance_m"] = r.pop("distance")
    # means over the seeds, per (mode, distance)
    out["mean_over_seeds"] = {}
    for mode in modes:
        for d in distances:
            rs = [out["runs"][f"seed={s}/{mode}/distance={d}"]["overall"]["sim"] for s in seeds]
            out["mean_over_seeds"][f"{mode}/distance={d}"] = {f: float(np.mean([r[f] for r in rs])) for f in FIGS}
    return out


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = res["runs"].values()
    modes = sorted({r["mode"] for r in runs})
    seeds = sorted({r["seed"] for r in runs})
    panels = (("mpjpe_mm", "MPJPE (mm)"), ("pa_mpjpe_mm", "PA-MPJPE (mm)"), ("e_s_mm", "e_s, all pairs (mm / frame)"),
              ("e_s_tracked_mm", "e_s, tracked pairs (mm / frame)"), ("success_frames", "frames tracked"))  # fmt: skip
    fig, ax = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4))
    for a, (f, title) in zip(ax, panels, strict=True):
        for mode in modes:
            for s in seeds:
                rr = [r for r in runs if r["mode"] == mode and r["seed"] == s]
                rr.sort(key=lambda r: r["fail_distance_m"])
                a.plot([r["fail_distance_m"] for r in rr], [r["overall"]["sim"][f] for r in rr], "o-",
                       label=f"{mode}, seed {s}")  # fmt: skip
        a.set_title(title, fontsize=10)
        a.set_xlabel("reset distance (m, mean over bodies)")
    ax[0].legend(fontsize=8)
    fig.suptitle(f"capture of {len(res['clips'])} held-out clips ({res['frames']} frames), synthetic detections")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--distances", default="0.2,0.3,0.4,0.5", help="reset distances (m) to compare")
    ap.add_argument("--modes", default="full", help="capture modes to evaluate")
    ap.add_argument("--seeds", default="0,1", help="seeds (observation noise and key), each with every distance")
    ap.add_argument("--out", default="experiments/results/reset_distance.json")
    a = ap.parse_args(argv)
    try:
        dist, modes, seeds = H.parse_list(a.distances, float), H.parse_list(a.modes), H.parse_list(a.seeds, int)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not dist or any(d <= 0 for d in dist) or any(m not in P.MODES for m in modes) or not seeds:
        print(f"error: distances must be > 0, modes among {P.MODES}, and at least one seed", file=sys.stderr)
        return 2
    t0 = time.time()
    P.enable_compile_cache()  # one program per (mode, distance): the second seed loads it
    res = run(dist, seeds, modes)
    for name, r in res["runs"].items():
        o = r["overall"]["sim"]
        print(f"{name}: " + ", ".join(f"{f} {o[f]:.3g}" for f in FIGS))
    for name, o in res["mean_over_seeds"].items():
        print(f"mean {name}: " + ", ".join(f"{f} {o[f]:.3g}" for f in FIGS))
    H.write_result(res, a.out, "experiments.reset_distance", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
