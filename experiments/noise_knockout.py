"""Which part of the reference noise a tracking policy loses clips to: the noise taken apart.

    python -m experiments.noise_knockout --policies A.msgpack,B.msgpack [--names a,b]
        [--splits heldout,train] [--seeds 0,1,2] [--max-frames 300] [--physics mujoco_c]
        [--variants all] [--out experiments/results/noise_knockout.json]

``physics.evaluate`` judges a policy on clean references and on the documented
noise (``physics.noise.default_noise_config``) with one noise draw per clip.
Here each policy tracks every clip of each split under the whole noise and
with one part of it switched off at a time, over several noise draws
(``--seeds``), MuJoCo C by default:

- ``full``: the documented noise;
- ``no_jitter``: without the per-frame jitter (``joint_sigma``, ``root_rot_sigma``,
  ``root_pos_sigma`` = 0);
- ``no_outliers``: without the occasional frames of large error (``outlier_prob`` = 0);
- ``no_root_drift``: without the slow root drift (floating / sinking, sliding:
  ``height_drift_m``, ``slide_m`` = 0);
- ``only_jitter``, ``only_outliers``, ``only_root_drift``: that part alone.

Per policy, split and variant it gives the frames held before the 0.5 m
failure (mean over clips and draws), the share of clips held to the end and
the body error weighted by frames; per variant, the pairs (clip, draw) on
which the second policy holds longer or shorter than the first, with a sign
test. A policy whose noisy clips improve when a part is taken away loses
them to that part; two policies that differ under one part and not under
the others differ in how they take that part. Every draw of a variant is
the same for both policies (the noise is a function of the seed and the clip).
"""

import argparse
import json
import os
import platform
import sys
import time

import jax
import numpy as np

from experiments.failure_points import sign_test
from mjxmocap.body import humanoid as hu
from mjxmocap.physics import evaluate as ev
from mjxmocap.physics import train as trainlib

VARIANTS = {
    "full": (),
    "no_jitter": ("noise.joint_sigma=0", "noise.root_rot_sigma=0", "noise.root_pos_sigma=0"),
    "no_outliers": ("noise.outlier_prob=0",),
    "no_root_drift": ("noise.height_drift_m=0", "noise.slide_m=0"),
    "only_jitter": ("noise.outlier_prob=0", "noise.height_drift_m=0", "noise.slide_m=0"),
    "only_outliers": ("noise.joint_sigma=0", "noise.root_rot_sigma=0", "noise.root_pos_sigma=0",
                      "noise.height_drift_m=0", "noise.slide_m=0"),  # fmt: skip
    "only_root_drift": ("noise.joint_sigma=0", "noise.root_rot_sigma=0", "noise.root_pos_sigma=0",
                        "noise.outlier_prob=0"),  # fmt: skip
}


class KnockoutError(ValueError):
    pass


def run_policy(path: str, splits, variants, seeds, max_frames: int, physics: str, log=print) -> dict:
    """{split: {variant: [per seed: summarize rows]}} for one policy."""
    cfg, params, obs_size, act_size, _ = ev.load_policy(path)
    policy = trainlib.make_policy_fn(cfg, params, obs_size, act_size, deterministic=True)
    spec = hu.build(cfg.env.humanoid)
    out = {}
    for split in splits:
        ref, names = ev.judged_reference(cfg, spec, split, 1.0, max_frames)
        out[split] = {}
        for v in variants:
            env = ev.judged_env(ref, ev.judged_env_config(cfg.env, VARIANTS[v]), spec, physics)
            run = ev.make_rollout(env, policy, int(np.max(np.asarray(ref.clip_len))) - 1)
            t = time.time()
            rows = []
            for s in seeds:
                o = run(1.0, int(s))
                jax.block_until_ready(o)
                rows.append(ev.summarize(ref, *o, names))
            held = np.mean([[r["frames_before_failure"] for r in rs] for rs in rows])
            log(f"  {os.path.basename(path)} {split:8s} {v:16s} frames held {held:6.1f}  ({time.time() - t:.0f} s)")
            out[split][v] = rows
    return out


def summary(rows_by_seed) -> dict:
    """physics.evaluate's overall figures over every (clip, draw), under this table's names."""
    o = ev.overall([r for rs in rows_by_seed for r in rs])
    return {"clip_draws": o["clips"], "mean_frames_held": o["mean_frames_before_failure"],
            "held_to_end": o["success_rate"], "body_error_by_frames_mm": o["body_error_by_frames_mm"]}  # fmt: skip


def paired(a_rows, b_rows) -> dict:
    fa = np.array([[r["frames_before_failure"] for r in rs] for rs in a_rows], float).ravel()
    fb = np.array([[r["frames_before_failure"] for r in rs] for rs in b_rows], float).ravel()
    longer, shorter = int(np.sum(fb > fa)), int(np.sum(fb < fa))
    return {"longer": longer, "shorter": shorter, "same": int(fa.size - longer - shorter),
            "ratio": float(fb.mean() / max(fa.mean(), 1e-9)), "sign_test_p": sign_test(longer, shorter)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", required=True, help="one or two policy files, comma-separated")
    ap.add_argument("--names", default="", help="their names in the table (default: the file names)")
    ap.add_argument("--splits", default="heldout,train")
    ap.add_argument("--seeds", default="0,1,2", help="noise draws, comma-separated")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--physics", choices=("mjx", "mujoco_c"), default="mujoco_c")
    ap.add_argument("--variants", default="all", help=f"comma-separated of {', '.join(VARIANTS)} (default all)")
    ap.add_argument("--out", default="experiments/results/noise_knockout.json")
    a = ap.parse_args(argv)
    try:
        paths = [p for p in a.policies.split(",") if p]
        if not 1 <= len(paths) <= 2:
            raise KnockoutError(f"--policies takes one or two files, got {len(paths)}")
        for p in paths:
            ev.check_checkpoint_files(p, "policy file")
        names = [n for n in a.names.split(",") if n] or [os.path.basename(os.path.dirname(p)) or p for p in paths]
        if len(names) != len(paths):
            raise KnockoutError(f"{len(names)} names for {len(paths)} policies")
        variants = list(VARIANTS) if a.variants == "all" else [v for v in a.variants.split(",") if v]
        bad = [v for v in variants if v not in VARIANTS]
        if bad:
            raise KnockoutError(f"unknown variants {bad}; known: {', '.join(VARIANTS)}")
        seeds = [int(s) for s in a.seeds.split(",") if s]
        splits = [s for s in a.splits.split(",") if s]
        if not seeds or not splits:
            raise KnockoutError("--seeds and --splits need at least one entry each")
    except (KnockoutError, ValueError, OSError) as e:
        print(f"noise_knockout: {e}", file=sys.stderr)
        return 2
    t0 = time.time()
    pols = dict(zip(names, paths, strict=True))
    runs = {n: run_policy(p, splits, variants, seeds, a.max_frames, a.physics) for n, p in pols.items()}
    res = {"command": "python -m experiments.noise_knockout " + " ".join(argv if argv is not None else sys.argv[1:]),
           "policies": pols, "physics": a.physics, "seeds": seeds, "max_frames": a.max_frames,
           "variants": {v: list(VARIANTS[v]) for v in variants}, "host": platform.node(),
           "cpus": os.cpu_count(), "device": str(jax.devices()[0]), "splits": {}}  # fmt: skip
    print(f"\nframes held of each clip ({len(seeds)} noise draws; 0.5 m rule), by policy and noise variant")
    for split in splits:
        res["splits"][split] = {}
        for v in variants:
            row = {n: summary(runs[n][split][v]) for n in names}
            if len(names) == 2:
                row["paired"] = paired(runs[names[0]][split][v], runs[names[1]][split][v])
            row["clips"] = {n: [[r["frames_before_failure"] for r in rs] for rs in runs[n][split][v]] for n in names}
            res["splits"][split][v] = row
            line = "  ".join(f"{n} {row[n]['mean_frames_held']:6.1f} ({100 * row[n]['held_to_end']:.0f} % to the end, "
                             f"{row[n]['body_error_by_frames_mm']:.0f} mm)" for n in names)  # fmt: skip
            if "paired" in row:
                pr = row["paired"]
                line += (f"  B/A {pr['ratio']:.3f}, {pr['longer']} longer / {pr['shorter']} shorter, "
                         f"p = {pr['sign_test_p']:.2g}")
            print(f"{split:8s} {v:16s} {line}")
    res["wall_s"] = round(time.time() - t0, 1)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(res, f, indent=1)
    print(f"wrote {a.out} ({res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
