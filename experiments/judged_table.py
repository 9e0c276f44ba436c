"""Every judged candidate policy in one table, from the comparison JSONs ``compare_judged`` wrote.

    python -m experiments.judged_table [--glob 'experiments/results/*_judged.json']
        [--out experiments/results/judged_table.json]

Each ``*_judged.json`` holds one candidate (B) against a baseline (A, the
shipped policy in every file so far) judged on one machine by
``experiments/gpu/judge_candidate.sh``. This reads them all and prints one
markdown row per candidate, sorted by env steps (parsed from the file name,
e.g. ``policy_drift_317.3M_judged.json``), with the figures a ship decision
rests on:
- whole held-out clips tracked at their recorded tempo (MuJoCo C, 300
  frames): success, frames held and body error, clean and with the
  documented noise, the candidate's own values;
- the capture on the held-out bank clips: MPJPE, B / A averaged over the
  seeds, and on how many seeds B is lower;
- the demo clip as ``make demo`` runs it (with ``--calib``): foot sliding,
  B / A over the seeds, and on how many seeds B is lower.
A first row gives the baseline as the newest file judged it. Files whose
baseline judged other figures (another policy, or the same on another
machine where it did not reproduce) are left out of that table, because
their ratios are to other numbers: each such group gets a table of its
own below it, newest first. Writes the tables as JSON too.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys

from mjxmocap.jsonio import dump_json

DEFAULT_GLOB = "experiments/results/*_judged.json"


def _steps(path: str) -> float | None:
    m = re.search(r"_(\d+(?:\.\d+)?)M_", os.path.basename(path))
    return float(m.group(1)) if m else None


def _side(doc: dict, side: str) -> dict:
    """One side's ("a" or "b") whole-clip tracking at 1x, from the file's raw figures:
    {"clean" | "noisy": {clips, success_rate, frames_held, body_error_mm}, "train_clean_frames_held"}."""
    t = doc.get("raw", {}).get(side, {}).get("tracking", {}).get("1", {})
    out = {}
    for kind in ("clean", "noisy"):
        o = t.get(f"heldout_{kind}")
        if o:
            out[kind] = {"clips": o["clips"], "success_rate": o["success_rate"],
                         "frames_held": o["mean_frames_before_failure"],
                         "body_error_mm": o["mean_body_error_mm"]}  # fmt: skip
    if t.get("train_clean"):
        out["train_clean_frames_held"] = t["train_clean"]["mean_frames_before_failure"]
    return out


def _seeded(block: dict, figure: str) -> dict | None:
    r = block.get(figure)
    if not r:
        return None
    return {"a_mean": r["a_mean"], "b_mean": r["b_mean"], "ratio_mean": r["ratio_mean"],
            "b_lower_on": r["b_lower_on"], "seeds": len(r["seeds"])}  # fmt: skip


def row(doc: dict, path: str) -> dict:
    """The table's figures of one comparison file."""
    c = doc["comparison"]
    return {"file": os.path.basename(path), "candidate": doc["b"]["name"], "baseline": doc["a"]["name"],
            "env_steps_M": _steps(path), "heldout": _side(doc, "b"),
            "capture_mpjpe": _seeded(c.get("capture", {}), "mpjpe_mm"),
            "demo_calib_sliding": _seeded(c.get("calib", {}), "foot_sliding_mm")}  # fmt: skip


def _signature(doc: dict) -> str:
    """The baseline's figures the table reads, as text: two files whose baselines judged the same
    (the same policy judged again in another folder reproduces to every digit) share one."""
    a = doc.get("raw", {}).get("a", {})
    sig = {"tracking": _side(doc, "a"),
           "capture": {k: v.get("mpjpe_mm") for k, v in a.get("capture", {}).items()},
           "calib": {k: v.get("foot_sliding_mm") for k, v in a.get("calib", {}).items()}}  # fmt: skip
    return json.dumps(sig, sort_keys=True)


def _baseline(newest: dict) -> dict:
    """The baseline's own figures, as the newest file of its group judged them."""
    return {"name": newest["a"]["name"], "folder": newest["a"]["folder"],
            "heldout": _side(newest, "a"),
            "capture_mpjpe_mm": (_seeded(newest["comparison"].get("capture", {}), "mpjpe_mm") or {}).get("a_mean"),
            "demo_calib_sliding_mm": (_seeded(newest["comparison"].get("calib", {}), "foot_sliding_mm")
                                      or {}).get("a_mean")}  # fmt: skip


def build(paths: list[str]) -> dict:
    """{"baseline": row-like figures of A, "rows": [...], "left_out": [...], "earlier": [...]} over
    the files given. The files are grouped by their baseline's figures; "baseline" / "rows" are the
    group of the newest file (most steps), "left_out" names the files of the other groups, and
    "earlier" holds those groups as {"baseline", "rows"}, newest group first: their ratios are to
    another policy (or machine), so they get a table of their own, never a row in this one."""
    docs = []
    for p in paths:
        with open(p) as f:
            d = json.load(f)
        if "comparison" not in d or "a" not in d or "b" not in d:
            raise ValueError(f"{p} is not a compare_judged JSON (no comparison / a / b)")
        docs.append((p, d))
    if not docs:
        raise ValueError("no comparison files matched")
    docs.sort(key=lambda pd: (_steps(pd[0]) is None, _steps(pd[0]) or 0.0, pd[0]))
    groups: dict[str, list] = {}  # signature -> [(position, path, doc)], each in step order
    for i, (p, d) in enumerate(docs):
        groups.setdefault(_signature(d), []).append((i, p, d))
    # newest group first: the one holding the file with the most steps
    order = [[(p, d) for _, p, d in g] for g in sorted(groups.values(), key=lambda g: g[-1][0], reverse=True)]
    tables = [{"baseline": _baseline(g[-1][1]), "rows": [row(d, p) for p, d in g]} for g in order]
    left_out = [os.path.basename(p) for g in order[1:] for p, _ in g]
    return {**tables[0], "left_out": sorted(left_out), "earlier": tables[1:]}


def _f(x, fmt="{:.1f}") -> str:
    return "" if x is None else fmt.format(x)


def _track(h: dict, kind: str) -> str:
    t = h.get(kind)
    if not t:
        return ""
    n = int(t["clips"])
    return f"{round(t['success_rate'] * n)}/{n}, {t['frames_held']:.1f}, {t['body_error_mm']:.1f}"


def markdown(table: dict) -> str:
    lines = ["| policy | env steps | held-out clean: clips to the end, frames held, error mm | noisy | "
             "train clean frames held | capture MPJPE B / A (lower on) | demo --calib sliding B / A (lower on) |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    b = table["baseline"]
    lines.append(f"| {b['name']} (baseline) | | {_track(b['heldout'], 'clean')} | {_track(b['heldout'], 'noisy')} | "
                 f"{_f(b['heldout'].get('train_clean_frames_held'))} | {_f(b['capture_mpjpe_mm'])} mm | "
                 f"{_f(b['demo_calib_sliding_mm'])} mm |")  # fmt: skip
    for r in table["rows"]:
        cap, dem = r["capture_mpjpe"], r["demo_calib_sliding"]
        cap_s = f"{cap['ratio_mean']:.3f} ({cap['b_lower_on']}/{cap['seeds']})" if cap else ""
        dem_s = f"{dem['ratio_mean']:.2f} ({dem['b_lower_on']}/{dem['seeds']})" if dem else ""
        lines.append(f"| {r['candidate']} | {_f(r['env_steps_M'])} M | {_track(r['heldout'], 'clean')} | "
                     f"{_track(r['heldout'], 'noisy')} | {_f(r['heldout'].get('train_clean_frames_held'))} | "
                     f"{cap_s} | {dem_s} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.judged_table", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--glob", default=DEFAULT_GLOB, help="the comparison files to read")
    ap.add_argument("--out", default=None, help="write the table as JSON here")
    args = ap.parse_args(argv)
    given = argv if argv is not None else sys.argv[1:]
    try:
        table = build(sorted(glob.glob(args.glob)))
    except (ValueError, KeyError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(markdown(table))
    for t in table["earlier"]:
        print(f"\nagainst another baseline ({t['baseline']['name']}, {t['baseline']['folder']}):")
        print(markdown(t))
    if args.out:
        dump_json(args.out, {"what": "every judged candidate against the baseline, from the *_judged.json files",
                             "command": " ".join(["python -m experiments.judged_table", *given]), **table})  # fmt: skip
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
