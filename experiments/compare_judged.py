"""Side by side: two policies judged by ``experiments/gpu/judge_candidate.sh`` on one machine.

    python -m experiments.compare_judged runs/judge_shipped runs/judge_candidate \
        [--names shipped,candidate] [--out experiments/results/policy_candidate_ab.json]

Reads what the judge script wrote in each folder (the tracking evaluation at
each speed, the capture per seed, the demo clip per seed with and without
``--calib``) and prints, for each figure, A, B and the ratio B / A. Capture
and demo figures are compared seed by seed: the mean ratio over the seeds
both folders have, and on how many of them B is lower. Tracking is also
compared clip by clip (clips matched by name): on how many B holds longer
or shorter, on how many its body error is lower, and the median of the
clips' error ratios. A split's mean over its 8 held-out clips moves with
one clip (GPU round 13: one 51-frame clip took a candidate's mean from
122.9 to 142.0 mm); the paired counts do not. Lower is better for
every figure except frames held or tracked and success, which the table
marks with "+". Writes the JSON with both sides, the ratios and the machine.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import re
import sys

import numpy as np

from mjxmocap.jsonio import dump_json

# (figure, higher is better)
TRACKING = (("success_rate", True), ("mean_frames_before_failure", True), ("mean_body_error_mm", False))
CAPTURE = (("mpjpe_mm", False), ("pa_mpjpe_mm", False), ("e_s_mm", False), ("foot_sliding_mm", False),
           ("jitter_m_s3", False), ("success_frames", True))  # fmt: skip
# foot_sliding_tracked_mm: the sliding over the frames the humanoid tracked; failure_runs: how many
# times tracking failed (runs of failed frames, from motion.npz), each a reset onto the estimate, a jump
# that adds sliding and jitter (docs/MEASUREMENTS.md, "Where the calibrated demo's extra sliding comes from")
DEMO = (("success_share", True), ("foot_sliding_mm", False), ("foot_sliding_tracked_mm", False),
        ("failure_runs", False), ("floating_mm", False), ("penetration_mean_mm", False),
        ("jitter_m_s3", False))  # fmt: skip


def _load(path: str) -> dict:
    with open(path) as f:
        return json.load(f)


def count_failure_runs(success) -> np.ndarray:
    """Runs of failed frames in per-frame ``success`` [..., frames] (bool): one count per leading index."""
    failed = ~np.asarray(success, bool)
    if failed.shape[-1] == 0:
        return np.zeros(failed.shape[:-1], int)
    return failed[..., 0].astype(int) + np.sum(failed[..., 1:] & ~failed[..., :-1], axis=-1)


def failure_runs(motion_npz: str) -> int | None:
    """How many runs of failed frames a capture's per-frame ``success`` holds (None without the file)."""
    if not os.path.isfile(motion_npz):
        return None
    with np.load(motion_npz) as z:
        if "success" not in z.files:
            return None
        return int(count_failure_runs(z["success"]))


def read_judged(folder: str) -> dict:
    """What one judge folder holds: {"tracking": {speed: {split: overall}}, "capture": {seed: sim},
    "demo": {seed: quality}, "calib": {seed: quality}}; missing parts are empty."""
    if not os.path.isdir(folder):
        raise ValueError(f"no such folder: {folder}")
    out: dict = {"tracking": {}, "tracking_clips": {}, "capture": {}, "demo": {}, "calib": {}}
    for p in glob.glob(os.path.join(folder, "policy_eval_mujoco_c_speed*.json")):
        speed = re.search(r"speed([0-9.]+)\.json$", p).group(1)
        splits = _load(p)["splits"]
        out["tracking"][speed] = {k: v["overall"] for k, v in splits.items()}
        out["tracking_clips"][speed] = {k: {c["clip"]: c for c in v.get("clips", [])} for k, v in splits.items()}
    for p in glob.glob(os.path.join(folder, "capture_s*.json")):
        seed = re.search(r"capture_s(\d+)\.json$", p).group(1)
        out["capture"][seed] = _load(p)["modes"]["full"]["overall"]["sim"]
    for kind in ("demo", "calib"):
        for p in glob.glob(os.path.join(folder, f"{kind}_s*", "summary.json")):
            seed = re.search(rf"{kind}_s(\d+)", p).group(1)
            out[kind][seed] = dict(_load(p)["quality"])
            runs = failure_runs(os.path.join(os.path.dirname(p), "motion.npz"))
            if runs is not None:
                out[kind][seed]["failure_runs"] = runs
    if not any(out.values()):
        raise ValueError(f"{folder} holds nothing judge_candidate.sh writes")
    return out


def _per_seed(a: dict, b: dict, figures) -> dict:
    seeds = sorted(set(a) & set(b), key=int)
    rows = {}
    for name, higher in figures:
        pairs = [(float(a[s][name]), float(b[s][name])) for s in seeds if name in a[s] and name in b[s]]
        if not pairs:
            continue
        ratios = [y / x if x else float("nan") for x, y in pairs]
        rows[name] = {"higher_is_better": higher, "seeds": seeds,
                      "a_mean": sum(x for x, _ in pairs) / len(pairs), "b_mean": sum(y for _, y in pairs) / len(pairs),
                      "ratio_mean": sum(ratios) / len(ratios), "b_lower_on": sum(r < 1 for r in ratios)}  # fmt: skip
    return rows


def _per_clip(a: dict, b: dict) -> dict | None:
    """Clip-by-clip counts of one split: {clip: evaluate's row} for A and B (clips both hold)."""
    names = sorted(set(a) & set(b))
    if not names:
        return None
    fa = [float(a[n]["frames_before_failure"]) for n in names]
    fb = [float(b[n]["frames_before_failure"]) for n in names]
    ea = [float(a[n]["mean_body_error_mm"]) for n in names]
    eb = [float(b[n]["mean_body_error_mm"]) for n in names]
    ratios = sorted(y / x for x, y in zip(ea, eb, strict=True) if x)
    mid = len(ratios) // 2
    median = (ratios[mid] if len(ratios) % 2 else (ratios[mid - 1] + ratios[mid]) / 2) if ratios else float("nan")
    frames, errors = list(zip(fa, fb, strict=True)), list(zip(ea, eb, strict=True))
    return {"clips": len(names), "b_longer": sum(y > x for x, y in frames), "b_shorter": sum(y < x for x, y in frames),
            "b_lower_error": sum(y < x for x, y in errors), "error_ratio_median": median}  # fmt: skip


def compare(a: dict, b: dict) -> dict:
    """Ratios B / A of everything both judged folders hold."""
    res: dict = {"tracking": {}, "tracking_clips": {}, "capture": _per_seed(a["capture"], b["capture"], CAPTURE)}
    for speed in sorted(set(a["tracking"]) & set(b["tracking"]), key=float):
        for split in sorted(set(a["tracking"][speed]) & set(b["tracking"][speed])):
            x, y = a["tracking"][speed][split], b["tracking"][speed][split]
            res["tracking"][f"{split}@{speed}x"] = {
                n: {"a": float(x[n]), "b": float(y[n]), "ratio": float(y[n]) / float(x[n]) if x[n] else float("nan"),
                    "higher_is_better": h}
                for n, h in TRACKING if n in x and n in y}  # fmt: skip
            ca, cb = a.get("tracking_clips", {}).get(speed, {}), b.get("tracking_clips", {}).get(speed, {})
            paired = _per_clip(ca.get(split, {}), cb.get(split, {}))
            if paired:
                res["tracking_clips"][f"{split}@{speed}x"] = paired
    for kind in ("demo", "calib"):
        res[kind] = _per_seed(a[kind], b[kind], DEMO)
    return res


def _print(res: dict, names, log=print) -> None:
    log(f"B / A, A = {names[0]}, B = {names[1]}; '+' marks figures where higher is better")
    for key, rows in res["tracking"].items():
        cells = ", ".join(f"{n}{'+' if r['higher_is_better'] else ''} {r['a']:.4g} -> {r['b']:.4g} ({r['ratio']:.3f})"
                          for n, r in rows.items())  # fmt: skip
        log(f"  tracking {key}: {cells}")
        c = res.get("tracking_clips", {}).get(key)
        if c:
            log(f"    per clip: B holds longer on {c['b_longer']}, shorter on {c['b_shorter']} of {c['clips']}; "
                f"lower error on {c['b_lower_error']}, median error ratio {c['error_ratio_median']:.3f}")  # fmt: skip
    for kind in ("capture", "demo", "calib"):
        for n, r in res[kind].items():
            mark = "+" if r["higher_is_better"] else ""
            log(f"  {kind:7s} {n}{mark}: {r['a_mean']:.4g} -> {r['b_mean']:.4g}, mean ratio {r['ratio_mean']:.3f}, "
                f"B lower on {r['b_lower_on']} of {len(r['seeds'])} seeds")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.compare_judged", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("a", help="the judge folder of the baseline (e.g. the shipped policy)")
    ap.add_argument("b", help="the judge folder of the candidate")
    ap.add_argument("--names", default="A,B", help="two names for the table and the JSON")
    ap.add_argument("--out", default=None, help="write the JSON here")
    args = ap.parse_args(argv)
    given = argv if argv is not None else sys.argv[1:]
    names = args.names.split(",")
    if len(names) != 2:
        print("error: --names takes two names, e.g. shipped,candidate", file=sys.stderr)
        return 2
    try:
        a, b = read_judged(args.a), read_judged(args.b)
    except (ValueError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res = compare(a, b)
    _print(res, names)
    if args.out:
        doc = {"what": f"{names[1]} (B) against {names[0]} (A), judged on one machine by judge_candidate.sh",
               "a": {"name": names[0], "folder": args.a}, "b": {"name": names[1], "folder": args.b},
               "machine": {"host": platform.node(), "cpus": os.cpu_count(), "processor": platform.processor()},
               "command": " ".join(["python -m experiments.compare_judged", *given]),
               "comparison": res,
               # the clips' rows stay in the tracking files (evaluate's JSONs); the overall figures come along
               "raw": {k: {n: v for n, v in side.items() if n != "tracking_clips"}
                       for k, side in (("a", a), ("b", b))}}  # fmt: skip
        dump_json(args.out, doc, indent=1)  # a ratio to zero is null, not NaN
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
