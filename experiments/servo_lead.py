"""How much of the policy's residual range the servos' lag takes, clip by clip.

    python -m experiments.servo_lead [--policy assets/policy/tracking_policy.msgpack]
        [--eval experiments/results/policy_eval_mujoco_c_174.1M.json] [--out JSON]

A position servo's torque is kp (target - q) - kv qdot: it damps towards
standing still, so following a joint that moves at qdot_ref costs a target
lead of about (kv / kp) qdot_ref (0.1 s for every joint of the humanoid).
With ``env.velocity_feedforward = 0`` the policy's residual has to supply
that lead, and the residual is action_scale (0.5 rad) at most. For every
clip of the train and held-out splits (no mirrors, grounded references, at
the recorded speed, as ``physics.evaluate`` judges them) this counts the
frames where some hinge needs more lead than the residual can give, and the
median over frames of the largest lead. Beside it, from a committed
evaluation (``--eval``, MuJoCo C, 300 frames), the share of each clip the
policy held before it failed, and the rank correlation of the two over
clips. Reads the references only: no physics, a few seconds on a CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LONG = 100  # frames: the clips whose length caps the frame of failure least


def _ranks(x: np.ndarray) -> np.ndarray:
    """Average ranks (ties share their mean rank), for Spearman's rho."""
    order = np.argsort(x, kind="stable")
    r = np.empty(len(x))
    r[order] = np.arange(len(x), dtype=float)
    for v in np.unique(x):
        tie = x == v
        r[tie] = r[tie].mean()
    return r


def spearman(x, y) -> float:
    rx, ry = _ranks(np.asarray(x, float)), _ranks(np.asarray(y, float))
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def lead_by_clip(qvel_hinge: np.ndarray, lead_s: np.ndarray, clip_start, clip_len, limit: float) -> list[dict]:
    """Per clip: share of frames where some hinge needs a lead over ``limit`` rad, and the median largest lead.

    qvel_hinge: [N, H] reference hinge speeds (rad/s); lead_s: [H] kv / kp of each hinge's servo (s)."""
    need = np.abs(qvel_hinge) * lead_s[None]
    worst = need.max(1)
    out = []
    for s, n in zip(np.asarray(clip_start), np.asarray(clip_len), strict=True):
        w = worst[s : s + n]
        out.append({"frames": int(n), "share_over_limit": float((w > limit).mean()),
                    "median_max_lead_rad": float(np.median(w))})  # fmt: skip
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.servo_lead", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--policy", default=os.path.join(REPO, "assets", "policy", "tracking_policy.msgpack"))
    ap.add_argument("--eval", default=os.path.join(REPO, "experiments", "results", "policy_eval_mujoco_c_174.1M.json"),
                    help="a physics.evaluate JSON whose clean splits give the frames held per clip")  # fmt: skip
    ap.add_argument("--out", default=os.path.join(REPO, "experiments", "results", "servo_lead.json"))
    args = ap.parse_args(argv)
    from mjxmocap.body import humanoid as hu
    from mjxmocap.jsonio import dump_json
    from mjxmocap.physics import evaluate as ev

    try:
        cfg, *_ = ev.load_policy(args.policy)
        with open(args.eval) as f:
            held = json.load(f)["splits"]
    except (ValueError, OSError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    spec = hu.build(cfg.env.humanoid)
    lead_s = hu.servo_lead_s(spec)
    limit = float(cfg.env.action_scale)
    doc = {"what": __doc__.split("\n")[0], "policy": os.path.relpath(args.policy, REPO),
           "eval": os.path.relpath(args.eval, REPO), "residual_limit_rad": limit,
           "servo_lead_s": sorted({round(float(v), 6) for v in lead_s}),
           "command": " ".join(["python -m experiments.servo_lead", *(argv if argv is not None else sys.argv[1:])]),
           "machine": {"host": platform.node(), "cpus": os.cpu_count()}, "splits": {}}  # fmt: skip
    for split in ("train", "heldout"):
        ref, names = ev.judged_reference(cfg, spec, split)
        qv = np.asarray(ref.qvel)[:, np.asarray(spec.hinge_dof_adr).reshape(-1)]
        rows = lead_by_clip(qv, lead_s, ref.clip_start, ref.clip_len, limit)
        by_name = {c["clip"]: c for c in held.get(f"{split}_clean", {}).get("clips", [])}
        for name, r in zip(names, rows, strict=True):
            r["clip"] = name
            e = by_name.get(name)
            if e:
                r["held_share"] = e["frames_before_failure"] / max(e["frames"], 1)
                r["failed_at_frame"] = None if e["success"] else int(e["frames_before_failure"])
        paired = [r for r in rows if "held_share" in r]
        rho = spearman([r["share_over_limit"] for r in paired], [r["held_share"] for r in paired])
        # among the clips lost, the frames to the failure: a hazard that clip length does not cap
        lost = [r for r in paired if r["failed_at_frame"] is not None]
        rho_lost = spearman([r["share_over_limit"] for r in lost], [r["failed_at_frame"] for r in lost])
        # short clips are both the fast ones and the ones lost early (a 25-frame run cannot fail at 60):
        # the same over the lost clips of at least LONG frames, where the length caps the failure less
        long_ = [r for r in lost if r["frames"] >= LONG]
        rho_long = spearman([r["share_over_limit"] for r in long_], [r["failed_at_frame"] for r in long_])
        frames = np.concatenate([[r["share_over_limit"]] * r["frames"] for r in rows])
        doc["splits"][split] = {"clips": rows, "frames_share_over_limit": float(frames.mean()),
                                "spearman_lead_vs_held": rho, "paired_clips": len(paired),
                                "spearman_lead_vs_frames_to_failure": rho_lost, "lost_clips": len(lost),
                                f"spearman_lead_vs_frames_to_failure_clips_of_{LONG}_frames_or_more": rho_long,
                                f"lost_clips_of_{LONG}_frames_or_more": len(long_)}  # fmt: skip
        print(f"{split}: {len(rows)} clips; frames where some hinge needs more lead than the residual's "
              f"{limit} rad: {100 * frames.mean():.1f} %; Spearman with the share held {rho:.2f} "
              f"({len(paired)} clips), with the frames to failure {rho_lost:.2f} ({len(lost)} clips lost; "
              f"{rho_long:.2f} over the {len(long_)} of them of {LONG} frames or more)")  # fmt: skip
        for r in sorted(rows, key=lambda r: -r["share_over_limit"])[:6]:
            held_pc = 100 * r.get("held_share", float("nan"))
            print(f"  {r['clip']:34s} over {100 * r['share_over_limit']:5.1f} %  median lead "
                  f"{r['median_max_lead_rad']:.2f} rad  held {held_pc:5.1f} %")  # fmt: skip
    dump_json(args.out, doc, indent=1)
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
