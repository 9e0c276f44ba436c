"""Merge one GPU round's checkpoint JSONs into the training state's metadata.

A round is several device calls on one machine, each resuming the one before;
each call's ``policy_latest.json`` holds only that call's history. The
committed training state's JSON keeps every round's history and a per-call
record. This writes that JSON for the round's last checkpoint:

    python -m experiments.gpu.merge_round --base assets/policy/training_state.json \\
        --calls runs/gpu_s39/call{1,2,3}/policy_b/policy_latest.json \\
        --key gpu_rounds_2026_12_22_c --timeouts 530,570,585 \\
        --notes "cold (H100): 255 s to the first 2 M steps" "warm" "warm" \\
        --set note="..." --out runs/gpu_s39/state_speeds_root_merged.json

The last call's config, clips and steps are kept (it is the checkpoint's own
JSON); the base's extra keys (earlier rounds, scores, notes) come along unless
``--set`` replaces them. Calls must continue one another: each call's first
history step must come after the one before's last (else a call was left out
or given twice), and the first call must come after the base.
"""

import argparse
import json
import sys


class MergeError(ValueError):
    pass


def merge_round(base: dict, calls: list[dict], key: str, timeouts=None, notes=None, extra=None) -> dict:
    """The merged metadata (a new dict; the inputs are left alone)."""
    if not calls:
        raise MergeError("no call JSONs given")
    if key in base:
        raise MergeError(f"the base already has {key!r}: pick a new key for this round")
    for name, seq in (("timeouts", timeouts), ("notes", notes)):
        if seq is not None and len(seq) != len(calls):
            raise MergeError(f"{len(seq)} {name} for {len(calls)} calls")
    history = list(base.get("history", []))
    last = history[-1]["step"] if history else -1
    rounds = []
    for i, c in enumerate(calls):
        h = c.get("history", [])
        if not h:
            raise MergeError(f"call {i + 1} has no history: did it train?")
        if h[0]["step"] <= last:
            raise MergeError(f"call {i + 1} starts at step {h[0]['step']}, not after {last}: out of order or repeated")
        if c["total_env_steps"] < h[-1]["step"]:  # more is fine: steps trained after the last logged row
            raise MergeError(f"call {i + 1}: total_env_steps {c['total_env_steps']} < its last step {h[-1]['step']}")
        history += h
        last = c["total_env_steps"]
        r = {"total_env_steps_after": c["total_env_steps"], "wall_s": round(float(c["wall_s"]), 1),
             "device": c.get("device"), "history_points": len(h)}  # fmt: skip
        if timeouts is not None:
            r["timeout_s"] = timeouts[i]
        if notes is not None and notes[i]:
            r["note"] = notes[i]
        rounds.append(r)
    out = {k: v for k, v in base.items() if k not in calls[-1]}
    out.update(calls[-1])
    out["history"] = history
    out[key] = rounds
    out.update(extra or {})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True, help="the training state's JSON the round resumed from")
    p.add_argument("--calls", nargs="+", required=True, help="each call's policy_latest.json, in order")
    p.add_argument("--key", required=True, help="the new per-call record's key, e.g. gpu_rounds_2026_12_22_c")
    p.add_argument("--timeouts", default=None, help="comma-separated S of each call")
    p.add_argument("--notes", nargs="*", default=None, help="one note per call")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="top-level string fields to set")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    try:
        base = json.load(open(a.base))
        calls = [json.load(open(f)) for f in a.calls]
        timeouts = [int(t) for t in a.timeouts.split(",")] if a.timeouts else None
        extra = {}
        for kv in a.set:
            if "=" not in kv:
                raise MergeError(f"--set {kv!r}: expected KEY=VALUE")
            k, v = kv.split("=", 1)
            extra[k] = v
        out = merge_round(base, calls, a.key, timeouts, a.notes, extra)
    except (OSError, json.JSONDecodeError, MergeError, KeyError, ValueError) as e:
        print(f"merge_round: {e}", file=sys.stderr)
        return 2
    with open(a.out, "w") as f:
        json.dump(out, f, indent=2, default=str)
    print(f"wrote {a.out}: {len(out['history'])} history points, {out['total_env_steps']:,} env steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
