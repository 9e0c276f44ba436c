"""Where the foot sliding left after ``--foot-lock`` comes from, on the held-out clips.

    python -m experiments.foot_lock_breakdown [--seeds 0,1] [--blend 3] [--max-frames 300]
        [--out experiments/results/foot_lock_breakdown.json]

Runs the bank capture (``mjxmocap.evaluate``'s clips, true camera, full mode,
the CPU's default engine) once per seed, locks its output
(``capture.footlock``), and splits the sliding of the ground truth's planted
feet (frame pairs where the true foot point moves under 1 cm) by what the
lock did on that pair of each point:
- ``held``: both frames in one stance (the point is held);
- ``blend``: the lock fading in or out, or between stances;
- ``jump``: the second frame is a reset (the humanoid put back onto the
  estimate);
- ``free``: neither frame locked (the simulation had the foot off the floor).
For each: the pairs, their mean sliding (mm per frame) and their share of
the total, before and after the lock.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402

CATS = ("held", "blend", "jump", "free")


def breakdown(seeds, blend: int, max_frames: int) -> dict:
    from mjxmocap import evaluate as ev
    from mjxmocap.capture import ease as E
    from mjxmocap.capture import footlock as FL
    from mjxmocap.eval import metrics as M

    models, params = P.load_models(**P.default_model_paths())
    cfg = P.default_config().copy_and_resolve_references()
    cfg.mode = "full"
    capture = jax.jit(P.make_capture(models, cfg))
    lock = jax.jit(FL.make_foot_lock(models.spec, blend))
    points = jax.jit(FL.make_points(models.spec))
    bodies = jax.jit(E.make_bodies(models.spec))
    fj, side, S = np.asarray(M.FOOT_JOINTS), np.asarray(FL.POINT_SIDE), int(cfg.stride)
    sums = {f"{c}/{w}": 0.0 for c in CATS for w in ("before", "after")}
    pairs = dict.fromkeys(CATS, 0)
    per_seed = {}
    for seed in seeds:
        clips = ev.bank_clips(models, max_frames, seed)
        kp, cf, cams = ev._batch_inputs(clips, models.window, S)
        out = jax.device_get(capture(params, jax.random.PRNGKey(seed), kp, cf, cams))
        seed_sum = {"before": 0.0, "after": 0.0, "pairs": 0}
        for i, c in enumerate(clips):
            T = len(c["kp2d"])
            o = {k: P.stitch(np.asarray(v[i]), T, S) for k, v in out.items() if k not in P.PER_WINDOW}
            seen, ok = np.ones(T, bool), o["success"].astype(bool)
            jumps = E.reset_jumps(ok, seen)
            contacts = o["contacts"].astype(bool)
            q, locked, _ = (np.asarray(a) for a in lock(o["qpos"], contacts, seen, jumps))
            low = np.asarray(points(jnp.asarray(o["qpos"]))[1])
            planted = np.asarray(FL.fill_gaps(contacts[:, side] & (low < 0.02), jumps, seen, 2))
            ids = np.asarray(FL.stances(planted, jumps))
            gt = np.asarray(c["gt"])
            still = np.linalg.norm(np.diff(gt[:, fj], axis=0), axis=-1) < 0.01  # [T-1, 4]
            slide = {w: np.linalg.norm(np.diff(j[:, fj, :2], axis=0), axis=-1)
                     for w, j in (("before", o["joints"]), ("after", np.asarray(bodies(q)[0])))}  # fmt: skip
            held = (ids[1:] == ids[:-1]) & (ids[1:] > 0)
            jump = np.broadcast_to(jumps[1:, None], held.shape)
            lk = locked[:, side]
            blend_m = (lk[1:] | lk[:-1]) & ~held & ~jump
            cat = {"held": held & ~jump, "blend": blend_m, "jump": jump, "free": ~held & ~jump & ~blend_m}
            for k, m in cat.items():
                pairs[k] += int((still & m).sum())
                for w in ("before", "after"):
                    sums[f"{k}/{w}"] += float(slide[w][still & m].sum())
            for w in ("before", "after"):
                seed_sum[w] += float(slide[w][still].sum())
            seed_sum["pairs"] += int(still.sum())
        per_seed[str(seed)] = {w: 1000 * seed_sum[w] / max(seed_sum["pairs"], 1) for w in ("before", "after")}
    total = {w: sum(sums[f"{c}/{w}"] for c in CATS) for w in ("before", "after")}
    n = sum(pairs.values())
    rows = {c: {"pairs": pairs[c], "share_of_pairs": pairs[c] / max(n, 1),
                **{f"slide_{w}_mm": 1000 * sums[f"{c}/{w}"] / max(pairs[c], 1) for w in ("before", "after")},
                **{f"share_of_slide_{w}": sums[f"{c}/{w}"] / max(total[w], 1e-12) for w in ("before", "after")}}
            for c in CATS}  # fmt: skip
    return {"categories": rows, "pairs": n, "clips": [c["name"] for c in clips],
            "overall_mm": {w: 1000 * total[w] / max(n, 1) for w in ("before", "after")}, "per_seed_mm": per_seed}


def _plot(res: dict, png: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["categories"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    x = np.arange(len(CATS))
    for k, w in enumerate(("before", "after")):
        axes[0].bar(x + 0.4 * k - 0.2, [rows[c][f"slide_{w}_mm"] for c in CATS], 0.4, label=f"{w} the lock")
        axes[1].bar(x + 0.4 * k - 0.2, [rows[c][f"share_of_slide_{w}"] for c in CATS], 0.4, label=f"{w} the lock")
    for ax, t in zip(axes, ("mean sliding, mm per frame", "share of all sliding"), strict=True):
        ax.set_xticks(x, [f"{c}\n({rows[c]['pairs']} pairs)" for c in CATS], fontsize=8)
        ax.set_title(t, fontsize=9)
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"sliding of the true planted feet, held-out clips, seeds {res['seeds']}, blend {res['blend']}",
                 fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--blend", type=int, default=P.default_config().foot_lock_blend)
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--out", default="experiments/results/foot_lock_breakdown.json")
    a = ap.parse_args(argv)
    try:
        seeds = H.parse_list(a.seeds, int)
        if not seeds or a.blend < 0 or a.max_frames < 1:
            raise ValueError("--seeds: at least one; --blend >= 0; --max-frames >= 1")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    res = breakdown(seeds, a.blend, a.max_frames)
    res.update(seeds=seeds, blend=a.blend, max_frames=a.max_frames)
    for c, r in res["categories"].items():
        print(f"{c}: " + ", ".join(f"{k} {v:.3g}" for k, v in r.items()))
    print("overall mm:", res["overall_mm"])
    H.write_result(res, a.out, "experiments.foot_lock_breakdown", argv, t0, _plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
