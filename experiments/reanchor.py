"""Are the capture's resets sideways drift or lost poses? Reset jumps taken apart, and re-anchoring tried.

    python -m experiments.reanchor [--seed 0] [--out experiments/results/reanchor.json]

1. Jumps. One capture of the held-out bank clips (full mode, shipped
   weights, the default config: reset at 0.2 m). At each reset frame f the
   output jumps from the simulated bodies at f-1 to the estimate at f. The
   jump's mean body distance is split: what is left once the pelvis's xy
   shift is removed, then also the heading (a 2D Procrustes fit about the
   pelvis), then also the pelvis height.
2. Re-anchoring (``config.reanchor_max`` > 0, ``capture.track``): a failed
   frame whose pose still holds once the followed reference is shifted
   sideways onto the humanoid keeps the simulation going (no jump); the
   shift eases back. ``mjxmocap.evaluate``'s bank table for re-anchoring off
   and for the (reanchor_pose, reanchor_speed) pairs of ``--variants``.

Writes the JSON (no plot: two tables).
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
from mjxmocap import parallel  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402

FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "sigma_s_mm", "foot_sliding_mm",
        "success_frames", "reanchored_frames", "offset_mm")  # fmt: skip


def jump_parts(joints: np.ndarray, success: np.ndarray) -> dict:
    """Per reset frame f > 0: mean body distance of the jump f-1 -> f, whole and with parts removed (m)."""
    out = {"whole": [], "less_pelvis_xy": [], "less_xy_heading": [], "less_xy_heading_height": []}
    for f in np.flatnonzero(~success.astype(bool)):
        if f == 0:
            continue
        a, b = joints[f - 1], joints[f]
        dist = lambda x, b=b: float(np.mean(np.linalg.norm(b - x, axis=-1)))  # noqa: E731
        out["whole"].append(dist(a))
        t = np.zeros(3)
        t[:2] = b[0, :2] - a[0, :2]
        out["less_pelvis_xy"].append(dist(a + t))
        A, B = a[:, :2] - a[0, :2], b[:, :2] - b[0, :2]
        U, _, Vt = np.linalg.svd(A.T @ B)
        R = (U @ Vt).T
        if np.linalg.det(R) < 0:
            Vt[-1] *= -1
            R = (U @ Vt).T
        a2 = a.copy()
        a2[:, :2] = A @ R.T + b[0, :2]
        out["less_xy_heading"].append(dist(a2))
        a2[:, 2] += b[0, 2] - a[0, 2]
        out["less_xy_heading_height"].append(dist(a2))
    return out


def jumps(models, params, clips, seed: int) -> dict:
    cfg = P.default_config()
    mesh = parallel.batch_mesh()
    capture = parallel.shard_batched(P.make_capture(models, cfg), mesh, batched=(2, 3, 4))
    W, S = models.window, int(cfg.stride)
    kp, cf, cams = capeval._batch_inputs(clips, W, S)
    dev_in = parallel.put_batch(parallel.pad_batch((kp, cf, cams), parallel.padded_size(len(clips), mesh)), mesh)
    out = parallel.to_host(jax.block_until_ready(
        capture(parallel.put_replicated(params, mesh), jax.random.PRNGKey(seed), *dev_in)))  # fmt: skip
    parts: dict = {}
    for i, c in enumerate(clips):
        T = len(c["kp2d"])
        o = {k: P.stitch(np.asarray(out[k][i]), T, S) for k in ("joints", "success")}
        for k, v in jump_parts(o["joints"], o["success"]).items():
            parts.setdefault(k, []).extend(v)
    return {"resets": len(parts["whole"]),
            "mean_m": {k: float(np.mean(v)) for k, v in parts.items()},
            "median_m": {k: float(np.median(v)) for k, v in parts.items()}}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reanchor-max", type=float, default=0.5, help="m, largest shift tried")
    ap.add_argument("--variants", default="0.2/0.01,0.1/0.01,0.07/0.005",
                    help="reanchor_pose/reanchor_speed pairs (m, m per frame)")  # fmt: skip
    ap.add_argument("--out", default="experiments/results/reanchor.json")
    a = ap.parse_args(argv)
    try:
        variants = [tuple(float(x) for x in v.split("/")) for v in H.parse_list(a.variants)]
        if any(len(v) != 2 or min(v) < 0 for v in variants) or not a.reanchor_max > 0:
            raise ValueError("--variants takes pose/speed pairs >= 0 and --reanchor-max must be > 0")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    P.enable_compile_cache()
    models, params = P.load_models(**P.default_model_paths())
    clips = capeval.bank_clips(models, 300, a.seed)
    res = {"seed": a.seed, "clips": [c["name"] for c in clips], "jumps": jumps(models, params, clips, a.seed),
           "runs": {}}  # fmt: skip
    print("reset jumps:", res["jumps"])
    for pose, speed in [(None, None), *variants]:
        cfg = P.default_config().copy_and_resolve_references()
        name = "off"
        if pose is not None:
            cfg.reanchor_max, cfg.reanchor_pose, cfg.reanchor_speed = a.reanchor_max, pose, speed
            name = f"max={a.reanchor_max}/pose={pose}/speed={speed}"
        t = time.time()
        r = capeval.evaluate_mode(models, params, clips, cfg, 16, a.seed, log=lambda *_: None)
        res["runs"][name] = {"overall": r["overall"], "clips": r["clips"], "wall_s": time.time() - t}
        o = r["overall"]["sim"]
        print(f"{name}: " + ", ".join(f"{f} {o[f]:.3g}" for f in FIGS), flush=True)
    H.write_result(res, a.out, "experiments.reanchor", argv, t0, lambda *_: None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
