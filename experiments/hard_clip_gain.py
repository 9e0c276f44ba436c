"""Where hard-clip sampling moved tracking: training clips grouped by the reset weight they got.

``data.hard_clips`` weights a clip by 1 + boost x the share of its first 300
frames the resumed policy lost (``physics.train.hard_clip_weights``). This
groups the training clips by that share, as the weighting policy's
evaluation gave it: held to the end (weight 1), lost late (under half
lost), lost early (half or more lost), and prints, for each evaluation
given, the clips held to the end and the mean frames held in each group,
plus every held-out clip's frames. An arm that only trades easy clips for
hard ones shows the held group falling as the lost groups rise.

    python -m experiments.hard_clip_gain \\
        --weights-from experiments/results/policy_drift_366.3M_eval_mujoco_c_speed1.json \\
        shipped=runs/judge_330_drift/policy_eval_mujoco_c_speed1.json \\
        A=runs/judge_379_drift/policy_eval_mujoco_c_speed1.json \\
        B=runs/judge_379_hard/policy_eval_mujoco_c_speed1.json --out experiments/results/X.json
"""

import argparse
import json
import sys

import numpy as np

from mjxmocap.jsonio import dump_json

GROUPS = ("held (weight 1)", "lost late (< half lost)", "lost early (>= half lost)")


def lost_share(evaluation: dict, split: str = "train_clean") -> dict:
    """Clip -> share of its judged frames lost (0 for a clip held to the end): hard_clip_weights at boost 1, less 1."""
    from mjxmocap.physics.train import hard_clip_weights

    names = [c["clip"] for c in evaluation["splits"][split]["clips"]]
    return {n: float(w) - 1.0 for n, w in zip(names, hard_clip_weights(names, evaluation, split, 1.0), strict=True)}


def group_of(share: float) -> str:
    return GROUPS[0] if share == 0 else GROUPS[1] if share < 0.5 else GROUPS[2]


def gain_table(weights_from: dict, evaluations: dict, split: str = "train_clean") -> dict:
    """Per group and evaluation: clips, clips held to the end, mean frames held; and held-out frames per clip."""
    share = lost_share(weights_from, split)
    table = {}
    for g in GROUPS:
        clips = sorted(c for c, s in share.items() if group_of(s) == g)
        row = {"clips": len(clips)}
        for name, ev in evaluations.items():
            per = {c["clip"]: c for c in ev["splits"][split]["clips"]}
            missing = [c for c in clips if c not in per]
            if missing:
                raise ValueError(f"{name}: no {split} result for {missing[:3]}")
            row[name] = {"to_the_end": int(sum(per[c]["success"] for c in clips)),
                         "mean_frames_held": float(np.mean([per[c]["frames_before_failure"] for c in clips]))
                         if clips else None}  # fmt: skip
        table[g] = row
    heldout = {}
    for name, ev in evaluations.items():
        for c in ev["splits"].get("heldout_clean", {}).get("clips", []):
            heldout.setdefault(c["clip"], {"frames": c["frames"]})[name] = c["frames_before_failure"]
    return {"split": split, "groups": table, "heldout_clean_frames_held": heldout}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights-from", required=True, help="the evaluation the hard-clip config read")
    ap.add_argument("evaluations", nargs="+", help="NAME=physics.evaluate JSON")
    ap.add_argument("--split", default="train_clean")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    try:
        with open(args.weights_from) as f:
            base = json.load(f)
        evs = {}
        for item in args.evaluations:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise ValueError(f"{item!r}: give NAME=PATH")
            with open(path) as f:
                evs[name] = json.load(f)
        result = gain_table(base, evs, args.split)
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    names = list(evs)
    print(f"{'group (' + args.split + ')':34s} clips  " + "  ".join(f"{n:>18s}" for n in names))
    for g, row in result["groups"].items():
        cells = [f"{row[n]['to_the_end']:3d} to end, {row[n]['mean_frames_held'] or 0:5.1f} fr" for n in names]
        print(f"{g:34s} {row['clips']:5d}  " + "  ".join(f"{c:>18s}" for c in cells))
    print("held-out clean, frames held:")
    for clip, row in result["heldout_clean_frames_held"].items():
        print(f"  {clip:34s} of {row['frames']:3d}: " + "  ".join(f"{n} {row.get(n, '-')}" for n in names))
    if args.out:
        result.update(weights_from=args.weights_from, evaluations=dict(a.partition("=")[::2] for a in args.evaluations),
                      command="python -m experiments.hard_clip_gain " + " ".join(argv or sys.argv[1:]))  # fmt: skip
        dump_json(args.out, result)
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
