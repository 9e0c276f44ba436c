"""Where on the demo clip tracking fails: per-frame failure shares over a judge's seeds.

``judge_candidate.sh`` writes one capture of the demo clip per seed (``demo_sN``,
and ``calib_sN`` with ``make demo``'s ``--calib``), each with a ``motion.npz``
whose ``success`` marks the frames the humanoid tracked. A failed frame is a
reset onto the estimate, a jump that adds foot sliding and jitter. This pools
the seeds of one or more folders per policy and prints, per run kind: the
failed frames and failure runs per capture, in the first window and after it,
the frames that fail in more than a given share of the captures, and the
pelvis's pace over tracked frames at the clip's start and after it.

    python -m experiments.demo_failures \\
        shipped=runs/judge_330_drift,runs/fresh_shipped330 \\
        hard379=runs/judge_379_hard,runs/fresh_hard379 --out experiments/results/X.json
"""

import argparse
import glob
import os
import sys

import numpy as np

from experiments.compare_judged import count_failure_runs
from mjxmocap.jsonio import dump_json

KINDS = ("calib", "demo")


def load_captures(folders, kind: str):
    """The ``{kind}_sN/motion.npz`` captures under the folders: per-frame success (captures, frames) bool,
    and the pelvis's horizontal speed (captures, frames - 1) in m/s (``joints`` z up, ``fps``)."""
    rows, speeds = [], []
    for d in folders:
        for p in sorted(glob.glob(os.path.join(d, f"{kind}_s*", "motion.npz"))):
            with np.load(p) as z:
                if "up_axis" in z.files and str(z["up_axis"]).upper() != "Z":
                    raise ValueError(f"{p}: up axis {z['up_axis']}, not Z")
                rows.append(np.asarray(z["success"], bool))
                j = np.asarray(z["joints"], float)
                speeds.append(np.linalg.norm(np.diff(j[:, 0, :2], axis=0), axis=1) * float(z["fps"]))
    if not rows:
        return np.zeros((0, 0), bool), np.zeros((0, 0))
    n = {len(r) for r in rows}
    if len(n) != 1:
        raise ValueError(f"{kind} captures of different lengths {sorted(n)} in {folders}: not the same clip")
    return np.stack(rows), np.stack(speeds)


def load_success(folders, kind: str) -> np.ndarray:
    """(captures, frames) bool: the per-frame success of every ``{kind}_sN/motion.npz`` under the folders."""
    return load_captures(folders, kind)[0]


def pelvis_pace(success: np.ndarray, speed: np.ndarray, start: int = 15) -> dict:
    """Mean pelvis horizontal speed over steps between two tracked frames: the first ``start`` steps and after.

    A reset's jump is left out (a step touching a failed frame), so this is the pace of the estimate the
    humanoid followed; a pace at the clip's start unlike the rest is an estimate that has not settled."""
    ok = success[:, 1:] & success[:, :-1]

    def mean(sl):
        v = [speed[i, sl][ok[i, sl]].mean() for i in range(len(speed)) if ok[i, sl].any()]
        return float(np.mean(v)) if v else None

    return {"first_steps": start, "pelvis_speed_start_m_s": mean(slice(0, start)),
            "pelvis_speed_after_m_s": mean(slice(start, None))}  # fmt: skip


def summarise(success: np.ndarray, window: int = 48, share: float = 0.2) -> dict:
    """Failure counts per capture (all, first window, after it), failure runs, and the frames failing often."""
    failed = ~success
    runs = count_failure_runs(success)
    rate = failed.mean(0)
    return {"captures": int(len(success)), "frames": int(success.shape[1]),
            "failed_frames_per_capture": float(failed.sum(1).mean()),
            "failed_in_first_window": float(failed[:, :window].sum(1).mean()),
            "failed_after_first_window": float(failed[:, window:].sum(1).mean()),
            "failure_runs_per_capture": float(runs.mean()), "first_window": window,
            "frames_failing_often": {int(i): float(rate[i]) for i in np.flatnonzero(rate > share)}}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policies", nargs="+", help="NAME=FOLDER[,FOLDER...] (judge or fresh-seed folders)")
    ap.add_argument("--window", type=int, default=48, help="the capture's window length (frames)")
    ap.add_argument("--share", type=float, default=0.2, help="list frames failing in more than this share")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    result = {}
    try:
        for item in args.policies:
            name, sep, folders = item.partition("=")
            if not sep or not name or not folders:
                raise ValueError(f"{item!r}: give NAME=FOLDER[,FOLDER...]")
            dirs = folders.split(",")
            missing = [d for d in dirs if not os.path.isdir(d)]
            if missing:
                raise ValueError(f"no such folder: {missing[0]}")
            result[name] = {}
            for k in KINDS:
                success, speed = load_captures(dirs, k)
                if success.size:
                    result[name][k] = {**summarise(success, args.window, args.share), **pelvis_pace(success, speed)}
            if not result[name]:
                raise ValueError(f"{folders}: no demo_sN/ or calib_sN/ captures with a motion.npz")
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for name, kinds in result.items():
        for k, r in kinds.items():
            often = ", ".join(f"{i} ({v:.0%})" for i, v in r["frames_failing_often"].items())
            print(f"{name:12s} {k:5s} {r['captures']:2d} captures: {r['failed_frames_per_capture']:5.2f} failed frames "
                  f"({r['failed_in_first_window']:.2f} in frames 0-{r['first_window'] - 1}, "
                  f"{r['failed_after_first_window']:.2f} after), {r['failure_runs_per_capture']:.2f} failure runs; "
                  f"failing in > {args.share:.0%}: {often or 'none'}")  # fmt: skip
            print(f"{'':18s} pelvis pace on tracked frames: {r['pelvis_speed_start_m_s'] or 0:.2f} m/s in the first "
                  f"{r['first_steps']} steps, {r['pelvis_speed_after_m_s'] or 0:.2f} after")  # fmt: skip
    if args.out:
        out = {"policies": result, "command": "python -m experiments.demo_failures " + " ".join(argv or sys.argv[1:])}
        dump_json(args.out, out)
        print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
