"""Where in a clip a tracking policy loses it, and what the reference does there.

    python -m experiments.failure_points [--policy assets/policy/tracking_policy.msgpack]
        [--splits heldout,train] [--stride 30] [--window 150] [--physics mujoco_c|mjx]
        [--out experiments/results/failure_points.json]
    python -m experiments.failure_points --compare BASE.json CANDIDATE.json [--out JSON]
    python -m experiments.failure_points --trend RESULT.json ... [--out JSON]   (+ a .png beside it)

``physics.evaluate`` starts every clip at its first frame, so a clip lost at
frame 83 says nothing about frames 84 on. Here the deterministic policy
starts at every ``stride``-th frame of every clip of each split that leaves a
second of reference after it (no mirrors, 1x, grounded and cut as it was
trained: the evaluation's clips), on clean references, and tracks
``window`` frames from each start. Each start that
fails (mean body distance past 0.5 m, the evaluation's rule) gives a
failure frame of the clip. Starts that fail at the same place mark a spot of
the clip the policy cannot pass, wherever it comes from.

What the reference does in the second before each failure, against every
second of the split: the pelvis's horizontal speed (low = standing or
stopping), its horizontal acceleration (speeding up, slowing down and
turning alike), the heading's turn rate and the lowest body's height (the
body near the floor). For each, the statistic over the second before a
failure is ranked among the same statistic over the seconds ending at every
frame of the split: a mean rank of 0.5 means failures do not care about it;
the share of failure seconds in the split's top fifth (0.2 when they do not
care) says how much more often failures come where it is extreme. A
picture (``_<split>.png`` beside the JSON, for splits of at most 12 clips:
the held-out one) draws each clip's speed with its failure frames. MuJoCo
C is the default engine (same model, ~12x faster than MJX on a CPU).

``--compare`` pairs two such files start by start (same clips, stride and
window): how many starts the candidate holds longer, shorter or as long,
the ratio of frames held, and a two-sided sign test. With about 116
held-out starts instead of 8 held-out clips it tells policies apart that
``physics.evaluate``'s 1 / 8 cannot. ``--trend`` puts several results
(one policy's checkpoints) in one small table by env steps, with a
picture of frames held against steps.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap.body import humanoid as hu  # noqa: E402
from mjxmocap.jsonio import dump_json  # noqa: E402
from mjxmocap.physics import cphysics  # noqa: E402
from mjxmocap.physics import env as envlib  # noqa: E402
from mjxmocap.physics import evaluate as ev  # noqa: E402
from mjxmocap.physics import reference as reflib  # noqa: E402
from mjxmocap.physics import train as trainlib  # noqa: E402

OUT = os.path.join(ev.REPO, "experiments", "results", "failure_points.json")
FEATURES = ("speed_m_s", "accel_m_s2", "turn_deg_s", "low_body_m")
# which end of each feature is the "extreme" one: a low speed (a stop) or a low body, a high rest
MAX_PLOT_CLIPS = 12  # a split with more clips (train: 55) gets no picture: a row per clip gets unreadable
LOW_IS_EXTREME = {"speed_m_s": True, "accel_m_s2": False, "turn_deg_s": False, "low_body_m": True}


def _smooth(x: np.ndarray, k: int) -> np.ndarray:
    """Centred moving average over the first axis, edges padded with the end values."""
    if k <= 1 or len(x) < 2:
        return x.astype(np.float64)
    pad = [(k // 2, k - 1 - k // 2)] + [(0, 0)] * (x.ndim - 1)
    xp = np.pad(x.astype(np.float64), pad, mode="edge")
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), xp]), axis=0)
    return (c[k:] - c[:-k]) / k


def reference_features(body_pos: np.ndarray, body_rot: np.ndarray, fps: float, smooth: int = 9) -> dict:
    """Per-frame features of one clip's reference: body_pos [T, B, 3] (body 0 the pelvis), body_rot
    [T, B, 3, 3] world rotations. Speed and acceleration of the pelvis in the floor plane (m/s,
    m/s^2; velocities smoothed over ``smooth`` frames), the pelvis heading's turn rate (deg/s,
    absolute) and the lowest body's height (m). Arrays [T]."""
    body_pos, body_rot = np.asarray(body_pos, np.float64), np.asarray(body_rot, np.float64)
    T = len(body_pos)
    if T < 2:
        raise ValueError(f"a clip needs at least 2 frames, got {T}")
    xy = body_pos[:, 0, :2]
    v = _smooth(np.gradient(xy, axis=0) * fps, smooth)
    acc = _smooth(np.gradient(v, axis=0) * fps, smooth)
    fwd = body_rot[:, 0, :2, 0]  # the pelvis's x axis (forward) in the floor plane
    yaw = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    turn = np.abs(_smooth(np.gradient(yaw) * fps, smooth))
    return {
        "speed_m_s": np.linalg.norm(v, axis=-1),
        "accel_m_s2": np.linalg.norm(acc, axis=-1),
        "turn_deg_s": np.degrees(turn),
        "low_body_m": body_pos[:, :, 2].min(-1),
    }


def window_stat(x: np.ndarray, end: np.ndarray, length: int, low: bool) -> np.ndarray:
    """The most extreme value of x over frames [end - length + 1, end] (clipped at 0), per end:
    the minimum where ``low``, else the maximum."""
    x = np.asarray(x, np.float64)
    out = np.empty(len(end))
    for i, e in enumerate(np.asarray(end, int)):
        seg = x[max(e - length + 1, 0) : e + 1]
        out[i] = seg.min() if low else seg.max()
    return out


def failure_frames(dist: np.ndarray, starts, threshold: float = ev.SUCCESS_DISTANCE) -> np.ndarray:
    """dist [S, L] mean body distance of each start's rollout, frame k of it = clip frame start + k + 1
    (a step's result shows the next frame). The clip frame of each start's first failure, -1 if none."""
    dist = np.asarray(dist)
    out = np.full(len(dist), -1, int)
    for i, (d, s) in enumerate(zip(dist, starts, strict=True)):
        over = np.nonzero(d > threshold)[0]
        if len(over):
            out[i] = int(s) + int(over[0]) + 1
    return out


def hot_spots(fails: np.ndarray, gap: int = 10) -> list[dict]:
    """Failure frames (>= 0) grouped where consecutive sorted ones are at most ``gap`` frames apart:
    [{first, last, starts}], most starts first."""
    f = np.sort(np.asarray(fails)[np.asarray(fails) >= 0])
    if not len(f):
        return []
    groups, cur = [], [int(f[0])]
    for x in f[1:]:
        if x - cur[-1] <= gap:
            cur.append(int(x))
        else:
            groups.append(cur)
            cur = [int(x)]
    groups.append(cur)
    return sorted(({"first": g[0], "last": g[-1], "starts": len(g)} for g in groups), key=lambda g: -g["starts"])


def enrichment(per_clip: list[tuple[dict, np.ndarray]], length: int) -> dict:
    """per_clip: (features, failure frames) of each clip. For every feature, the second-before
    statistic at each failure ranked among the same statistic at every frame of every clip:
    {feature: {mean_rank, share_in_extreme_fifth, failures, at_failure_median, everywhere_median}}.
    Rank 0 = the most extreme end (a low speed, a high acceleration)."""
    out = {}
    n_fail = sum(int((f >= 0).sum()) for _, f in per_clip)
    for k in FEATURES:
        low = LOW_IS_EXTREME[k]
        every, at = [], []
        for feats, fails in per_clip:
            x = feats[k]
            every.append(window_stat(x, np.arange(len(x)), length, low))
            f = fails[fails >= 0]
            if len(f):
                at.append(window_stat(x, np.minimum(f, len(x) - 1), length, low))
        every = np.concatenate(every)
        if not n_fail:
            out[k] = {"failures": 0, "mean_rank": None, "share_in_extreme_fifth": None,
                      "at_failure_median": None, "everywhere_median": float(np.median(every))}  # fmt: skip
            continue
        at = np.concatenate(at)
        srt = np.sort(every)
        # share of every-frame statistics more extreme than this one (rank 0 = most extreme)
        if low:
            rank = np.searchsorted(srt, at, side="left") / len(srt)
        else:
            rank = 1.0 - np.searchsorted(srt, at, side="right") / len(srt)
        out[k] = {
            "failures": int(len(at)),
            "mean_rank": float(rank.mean()),
            "share_in_extreme_fifth": float((rank < 0.2).mean()),
            "at_failure_median": float(np.median(at)),
            "everywhere_median": float(np.median(every)),
        }
    return out


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact binomial sign test of wins against losses (ties left out): the p-value."""
    n = wins + losses
    if n == 0:
        return 1.0
    k = min(wins, losses)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return float(min(1.0, 2.0 * tail))


def _held(result: dict, split: str) -> dict:
    """{(clip, start): frames held} of one split of a ``failure_points`` result."""
    return {(c["clip"], s): h for c in result["splits"][split]["clips"]
            for s, h in zip(c["starts"], c["frames_held"], strict=True)}  # fmt: skip


def compare(base: dict, cand: dict) -> dict:
    """Start-by-start comparison of two ``failure_points`` results, per split both have:
    {split: {starts, longer, shorter, even, frames_held_ratio, sign_test_p, base_mean_frames_held,
    candidate_mean_frames_held}}. ValueError when their starts differ (other clips, stride or window)."""
    for k in ("stride_frames", "window_frames"):
        if base.get(k) != cand.get(k):
            raise ValueError(f"the two results differ in {k} ({base.get(k)} against {cand.get(k)}): run both alike")
    out = {}
    for split in base.get("splits", {}):
        if split not in cand.get("splits", {}):
            continue
        a, b = _held(base, split), _held(cand, split)
        if a.keys() != b.keys():
            raise ValueError(f"split {split!r}: the two results start at different clips or frames")
        keys = sorted(a)
        longer = sum(b[k] > a[k] for k in keys)
        shorter = sum(b[k] < a[k] for k in keys)
        ta, tb = sum(a.values()), sum(b.values())
        out[split] = {"starts": len(keys), "longer": longer, "shorter": shorter, "even": len(keys) - longer - shorter,
                      "frames_held_ratio": float(tb / ta) if ta else None, "sign_test_p": sign_test(longer, shorter),
                      "base_mean_frames_held": float(ta / max(len(keys), 1)),
                      "candidate_mean_frames_held": float(tb / max(len(keys), 1))}  # fmt: skip
    if not out:
        raise ValueError("the two results share no split")
    return out


def trend(results: list[tuple[str, dict]]) -> list[dict]:
    """(name, failure_points result) of several policies -> one row each, sorted by env steps:
    {name, policy, policy_env_steps, splits: {split: {starts, starts_failing, mean_frames_held}}}.
    ValueError when they differ in stride or window, or one lacks its env steps."""
    if not results:
        raise ValueError("--trend needs at least one result file")
    first = results[0][1]
    rows = []
    for name, r in results:
        for k in ("stride_frames", "window_frames"):
            if r.get(k) != first.get(k):
                raise ValueError(f"{name}: {k} {r.get(k)} differs from {results[0][0]}'s {first.get(k)}")
        if r.get("policy_env_steps") is None:
            raise ValueError(f"{name}: the result names no env steps (policy_env_steps)")
        rows.append({"name": name, "policy": r.get("policy"), "policy_env_steps": int(r["policy_env_steps"]),
                     "splits": {sp: {"starts": v["starts"], "starts_failing": v["starts_failing"],
                                     "mean_frames_held": v["mean_frames_held"]}
                                for sp, v in r["splits"].items()}})  # fmt: skip
    return sorted(rows, key=lambda x: x["policy_env_steps"])


def _plot_trend(path: str, rows: list[dict], window: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for split, color in (("train", "tab:blue"), ("heldout", "tab:red")):
        pts = [
            (r["policy_env_steps"] / 1e6, r["splits"][split]["mean_frames_held"]) for r in rows if split in r["splits"]
        ]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(x, y, "o-", color=color, label=f"{split} starts")
    ax.set_xlabel("policy env steps (M)")
    ax.set_ylabel(f"frames held of {window - 1}, mean over starts")
    ax.set_title("A start every 30 frames of every clip: how long the policy holds on", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _plot(path: str, split: str, clips: list[dict], fps: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(clips)
    fig, axes = plt.subplots(n, 1, figsize=(11, 1.5 * n + 0.6), squeeze=False)
    for ax, c in zip(axes[:, 0], clips, strict=True):
        t = np.arange(len(c["speed"])) / fps
        ax.plot(t, c["speed"], color="0.3", lw=1, label="reference pelvis speed (m/s)")
        for s in c["starts"]:
            ax.axvline(s / fps, color="0.85", lw=0.6, zorder=0)
        f = np.asarray(c["fails"])
        f = f[f >= 0]
        ax.plot(f / fps, np.interp(f, np.arange(len(c["speed"])), c["speed"]), "v", color="tab:red", ms=6,
                label="a start's failure")  # fmt: skip
        ax.set_ylabel("m/s")
        ax.set_title(f"{c['clip']}: {len(f)} of {len(c['starts'])} starts fail", fontsize=9, loc="left")
        ax.set_xlim(0, max(t[-1], 1e-3))
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("clip time (s); grey lines: starts")
    fig.suptitle(f"Where the policy loses the {split} clips (one start every few frames)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def analyse(policy_path: str, splits=("heldout", "train"), stride: int = 30, window: int = 150,
            physics: str = "mujoco_c", plot_prefix: str | None = None, log=print) -> dict:  # fmt: skip
    if stride < 1 or window < 2:
        raise ValueError(f"--stride must be >= 1 and --window >= 2, got {stride}, {window}")
    cfg, params, obs_size, act_size, meta = ev.load_policy(policy_path)
    cfg.env = ev.judged_env_config(cfg.env)
    policy = trainlib.make_policy_fn(cfg, params, obs_size, act_size, deterministic=True)
    spec = hu.build(cfg.env.humanoid)
    fps = float(cfg.env.control_hz)
    res = {"policy": os.path.relpath(policy_path, ev.REPO), "policy_env_steps": meta.get("total_env_steps"),
           "physics": physics, "stride_frames": stride, "window_frames": window,
           "success_distance_m": ev.SUCCESS_DISTANCE, "feature_window_frames": int(fps),
           "reference": "clean, grounded feet" if cfg.data.ground_feet else "clean",
           "splits": {}}  # fmt: skip
    for split in splits:
        t0 = time.time()
        dcfg = cfg.copy_and_resolve_references()  # the clips as the evaluation judges them
        dcfg.data.split, dcfg.data.mirror, dcfg.data.max_clips, dcfg.data.speeds = split, False, 0, (1.0,)
        clips, infos = trainlib.load_clips(dcfg, spec)
        whole = reflib.build_reference(spec, clips, fps=fps, ground_feet=dcfg.data.ground_feet)
        subs, owner = [], []
        for c, (root, rm) in enumerate(clips):
            n = len(root)
            for s in range(0, n, stride):
                # a start tracks at least a second of reference (or the whole of a shorter clip)
                if n - s >= max(min(int(fps), n, window), 3):
                    subs.append((root[s : s + window], rm[s : s + window]))
                    owner.append((c, s))
        ref = reflib.build_reference(spec, subs, fps=fps, ground_feet=dcfg.data.ground_feet)
        e = cfg.env.copy_and_resolve_references()
        e.noise.enabled, e.init_hinge_noise, e.physics = True, 0.0, physics
        env = envlib.TrackingEnv(ref, e, spec)
        run = ev.make_rollout(env, policy, int(np.max(np.asarray(ref.clip_len))) - 1)
        with cphysics.collect_warnings() as warned:
            pos, _, frame = (np.asarray(x) for x in jax.block_until_ready(run(0.0, 0)))
        R = np.asarray(ref.body_pos)
        lens = np.asarray(ref.clip_len)
        dist = np.linalg.norm(pos - R[frame], axis=-1).mean(-1)  # [S, L]
        for i, L in enumerate(lens):
            dist[i, L - 1 :] = 0.0  # steps past a short start's end (its last frame repeats) never fail
        starts = np.array([s for _, s in owner])
        fails_all = failure_frames(dist, starts)
        WP, WR = np.asarray(whole.body_pos), np.asarray(whole.body_rot)
        ws, wl = np.asarray(whole.clip_start), np.asarray(whole.clip_len)
        rows, per_clip, plot_rows = [], [], []
        for c, info in enumerate(infos):
            idx = [i for i, (o, _) in enumerate(owner) if o == c]
            sl = slice(int(ws[c]), int(ws[c] + wl[c]))
            feats = reference_features(WP[sl], WR[sl], fps)
            f = fails_all[idx]
            per_clip.append((feats, f))
            held = [int(fails_all[i] - starts[i]) if fails_all[i] >= 0 else int(lens[i] - 1) for i in idx]
            rows.append({"clip": info["name"], "frames": int(wl[c]), "starts": [int(starts[i]) for i in idx],
                         "failure_frame": [int(x) for x in f], "frames_held": held,
                         "starts_failing": int((f >= 0).sum()), "hot_spots": hot_spots(f)})  # fmt: skip
            plot_rows.append({"clip": info["name"], "speed": feats["speed_m_s"], "starts": rows[-1]["starts"],
                              "fails": f})  # fmt: skip
        enr = enrichment(per_clip, int(fps))
        n_starts, n_fail = len(starts), int((fails_all >= 0).sum())
        res["splits"][split] = {"clips": rows, "starts": n_starts, "starts_failing": n_fail,
                                "mean_frames_held": float(np.mean([h for r in rows for h in r["frames_held"]])),
                                "features_before_failure": enr, "wall_s": time.time() - t0,
                                "mujoco_warnings": dict(warned)}  # fmt: skip
        log(f"{split}: {len(rows)} clips, {n_starts} starts, {n_fail} fail within {window} frames "
            f"({time.time() - t0:.0f} s)")  # fmt: skip
        for k, v in enr.items():
            if v["failures"]:
                log(f"  {k:11s} the second before a failure: mean rank {v['mean_rank']:.2f} (0.5 = no matter), "
                    f"{100 * v['share_in_extreme_fifth']:.0f} % in the split's extreme fifth (20 % = no matter); "
                    f"median {v['at_failure_median']:.2f} against {v['everywhere_median']:.2f} everywhere")  # fmt: skip
        if plot_prefix and len(rows) <= MAX_PLOT_CLIPS:
            path = f"{plot_prefix}_{split}.png"
            _plot(path, split, plot_rows, fps)
            res["splits"][split]["picture"] = os.path.relpath(path, ev.REPO)
    return res


def _load_results(paths) -> list[tuple[str, dict]]:
    """(path relative to the repo, content) of result files of this script; ValueError for a file that
    cannot be read or is not such a result."""
    out = []
    for path in paths:
        try:
            with open(path) as f:
                r = json.load(f)
            r["splits"].items()
        except (OSError, json.JSONDecodeError, KeyError, TypeError, AttributeError) as e:
            raise ValueError(f"cannot read {path!r} as a failure_points result: {e!r}") from None
        out.append((os.path.relpath(path, ev.REPO), r))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=ev.DEFAULT_POLICY)
    ap.add_argument("--splits", default="heldout,train")
    ap.add_argument("--stride", type=int, default=30, help="frames between starts")
    ap.add_argument("--window", type=int, default=150, help="frames tracked from each start")
    ap.add_argument("--physics", default="mujoco_c", choices=("mjx", "mujoco_c"))
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument(
        "--compare",
        nargs=2,
        metavar=("BASE", "CANDIDATE"),
        help="pair two results of this script start by start instead of running",
    )
    ap.add_argument("--trend", nargs="+", metavar="RESULT", help="tabulate results of this script by env steps")
    ap.add_argument("--out", default=None, help=f"default {os.path.relpath(OUT, ev.REPO)} (none with --compare)")
    a = ap.parse_args(argv)
    args = argv if argv is not None else sys.argv[1:]
    if a.compare:
        try:
            res = compare(*(r for _, r in _load_results(a.compare)))
        except (ValueError, KeyError, TypeError) as e:
            print(f"error: {e if isinstance(e, ValueError) else 'not failure_points results: ' + repr(e)}",
                  file=sys.stderr)  # fmt: skip
            return 2
        for split, r in res.items():
            print(f"{split}: {r['starts']} starts; the candidate holds {r['longer']} longer, {r['shorter']} shorter, "
                  f"{r['even']} as long; frames held {r['frames_held_ratio']:.3f}x "
                  f"({r['base_mean_frames_held']:.1f} -> {r['candidate_mean_frames_held']:.1f}); "
                  f"sign test p = {r['sign_test_p']:.2g}")  # fmt: skip
        if a.out:
            dump_json(a.out, {"base": a.compare[0], "candidate": a.compare[1], "splits": res,
                              "command": " ".join(["python -m experiments.failure_points", *args])})  # fmt: skip
            print("wrote", a.out)
        return 0
    if a.trend:
        try:
            runs = _load_results(a.trend)
            rows = trend(runs)
        except (ValueError, KeyError, TypeError) as e:
            print(f"error: {e if isinstance(e, ValueError) else 'not failure_points results: ' + repr(e)}",
                  file=sys.stderr)  # fmt: skip
            return 2
        for r in rows:
            print(f"{r['policy_env_steps'] / 1e6:7.1f} M  " + "  ".join(
                f"{sp}: {v['starts_failing']}/{v['starts']} fail, held {v['mean_frames_held']:.1f}"
                for sp, v in r["splits"].items()))  # fmt: skip
        if a.out:
            window = int(runs[0][1]["window_frames"])
            dump_json(a.out, {"rows": rows, "stride_frames": runs[0][1]["stride_frames"], "window_frames": window,
                              "command": " ".join(["python -m experiments.failure_points", *args])})  # fmt: skip
            _plot_trend(os.path.splitext(a.out)[0] + ".png", rows, window)
            print("wrote", a.out)
        return 0
    a.out = a.out or OUT
    prefix = None if a.no_plot else os.path.splitext(a.out)[0]
    try:
        res = analyse(a.policy, tuple(a.splits.split(",")), a.stride, a.window, a.physics, prefix)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res.update(command=" ".join(["python -m experiments.failure_points", *args]),
               host=platform.node(), cpus=os.cpu_count(), device=str(jax.devices()[0]))  # fmt: skip
    dump_json(a.out, res)
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
