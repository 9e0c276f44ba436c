"""A person lost to the detector in mid-clip: one capture across the gap, or one per segment.

    python -m experiments.detection_gaps [--seeds 0,1] [--gaps 1,2] [--out experiments/results/detection_gaps.json]

MediaPipe loses people behind a tree, at the image's edge or in a crowd.
``video.detect.fill_missing`` bridges gaps of up to 0.5 s (interpolated, at
half confidence) and gives the frames of longer ones zero confidence. Until
2026-12-19 the capture then ran across such a gap as if it were one clip: the
VAE saw windows with nothing in them, and on a 74-s clip with 2-s gaps the
humanoid was put 22 m up. Since then ``mjxmocap.infer`` splits the clip there
(``capture.pipeline.observed_segments`` / ``segment_batch``) and captures each
segment as a clip of one batch; the frames between hold the last pose and are
flagged (``observed``).

Here, for every flat-floor held-out clip of the bank with synthetic detections
(``mjxmocap.evaluate``'s bank table: the seed draws camera and detector noise),
the first 300 frames, a gap of ``g`` seconds in the middle (zero confidence,
the 2D linearly interpolated across it, as ``fill_missing`` leaves it), full
mode with the capture's defaults, MuJoCo C or MJX as ``--physics auto`` picks:

- ``no_gap``: the clip without a gap (the reference);
- ``one_clip``: the clip with the gap, captured across it (before);
- ``segments``: the two stretches on either side, each its own clip (now).

Figures on the frames outside the gap (the same frames for all three): the
bank table's metrics (MPJPE, PA-MPJPE, e_s, ...: ``eval.metrics.motion_metrics``
with the gap masked out, so no frame pair reaches across it), frames tracked,
and the MPJPE of the 15 frames on each side of the gap. For ``one_clip`` also
what it puts in the gap: the MPJPE there and the highest pelvis. Clips too
short to leave 30 frames on each side of a gap are left out of that gap
length (listed). Writes the JSON and a plot beside it (.png).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap import evaluate as capeval  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.eval import metrics as M  # noqa: E402

OUT = os.path.join(P.REPO, "experiments", "results", "detection_gaps.json")
METHODS = ("no_gap", "one_clip", "segments")
EDGE = 15  # frames on each side of the gap for the "near the gap" figure
MIN_SIDE = 30  # frames a clip must keep on each side of a gap
FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "jitter_m_s3", "foot_sliding_mm")


def gap_span(T: int, gap_frames: int) -> tuple[int, int] | None:
    """[a, b): a gap of ``gap_frames`` in the middle of T frames, or None if a side keeps < MIN_SIDE."""
    a = (T - gap_frames) // 2
    b = a + gap_frames
    return (a, b) if a >= MIN_SIDE and T - b >= MIN_SIDE else None


def with_gap(clip: dict, a: int, b: int) -> dict:
    """The clip with frames [a, b) undetected: zero confidence, the 2D interpolated from a - 1 to b."""
    kp, cf = np.array(clip["kp2d"], np.float32), np.array(clip["conf"], np.float32)
    w = ((np.arange(a, b) - (a - 1)) / (b - (a - 1)))[:, None, None]
    kp[a:b] = (1 - w) * kp[a - 1] + w * kp[b]
    cf[a:b] = 0.0
    return {**clip, "kp2d": kp, "conf": cf}


def part(clip: dict, a: int, b: int, tag: str) -> dict:
    return {**clip, "name": f"{clip['name']}[{tag}]", "kp2d": clip["kp2d"][a:b], "conf": clip["conf"][a:b],
            "gt": clip["gt"][a:b]}  # fmt: skip


def scores(sim: np.ndarray, ok: np.ndarray, gt: np.ndarray, a: int, b: int) -> dict:
    """The figures on the frames outside [a, b) (module doc)."""
    T = len(gt)
    seen = np.ones(T, bool)
    seen[a:b] = False
    mm = M.motion_metrics(jnp.asarray(sim), jnp.asarray(gt), fps=30.0, mask=jnp.asarray(seen))
    out = {k: float(mm[k]) for k in FIGS}
    near = np.zeros(T, bool)
    near[max(a - EDGE, 0) : a] = near[b : b + EDGE] = True
    out["mpjpe_near_gap_mm"] = float(M.mpjpe(jnp.asarray(sim), jnp.asarray(gt), jnp.asarray(near)))
    out["success_frames"] = float(ok[seen].mean())
    out["frames"] = int(seen.sum())
    return out


def run(seeds, gaps, batch: int = 16) -> dict:
    models, params = P.load_models(**P.default_model_paths())
    cfg = P.default_config().copy_and_resolve_references()
    rows, skipped = [], []
    for seed in seeds:
        clips = capeval.bank_clips(models, 300, seed)
        base = capeval.evaluate_mode(models, params, clips, cfg, batch, seed, per_frame=True, log=lambda *_: None)
        base = {r["clip"]: r["frames_out"] for r in base["clips"]}
        for g in gaps:
            spans = {c["name"]: gap_span(len(c["kp2d"]), int(round(30 * g))) for c in clips}
            skipped += [{"seed": seed, "gap_s": g, "clip": n} for n, s in spans.items() if s is None]
            use = [c for c in clips if spans[c["name"]] is not None]
            t = time.time()
            one = capeval.evaluate_mode(models, params, [with_gap(c, *spans[c["name"]]) for c in use], cfg, batch,
                                        seed, per_frame=True, log=lambda *_: None)  # fmt: skip
            t_one = time.time() - t
            parts = []
            for c in use:
                a, b = spans[c["name"]]
                parts += [part(c, 0, a, "before"), part(c, b, len(c["kp2d"]), "after")]
            t = time.time()
            seg = capeval.evaluate_mode(models, params, parts, cfg, batch, seed, per_frame=True, log=lambda *_: None)
            t_seg = time.time() - t
            seg = {r["clip"]: r["frames_out"] for r in seg["clips"]}
            for c, r1 in zip(use, one["clips"], strict=True):
                a, b = spans[c["name"]]
                gt, T = c["gt"], len(c["gt"])
                # the segments' outputs on the clip's timeline (the gap's frames: any value, masked out)
                s_sim = np.zeros_like(gt)
                s_ok = np.zeros(T, bool)
                for tag, (lo, hi) in (("before", (0, a)), ("after", (b, T))):
                    f = seg[f"{c['name']}[{tag}]"]
                    s_sim[lo:hi], s_ok[lo:hi] = f["sim"], f["success"]
                s_sim[a:b] = s_sim[a - 1]
                f1, f0 = r1["frames_out"], base[c["name"]]
                row = {"seed": seed, "gap_s": g, "clip": c["name"], "frames": T, "gap": [a, b],
                       "no_gap": scores(f0["sim"], f0["success"], gt, a, b),
                       "one_clip": scores(f1["sim"], f1["success"], gt, a, b),
                       "segments": scores(s_sim, s_ok, gt, a, b)}  # fmt: skip
                err_gap = np.linalg.norm(f1["sim"][a:b] - gt[a:b], axis=-1)
                row["one_clip"]["mpjpe_in_gap_mm"] = float(1000 * err_gap.mean())
                row["one_clip"]["max_pelvis_z_in_gap_m"] = float(f1["sim"][a:b, 0, 2].max())
                row["true_max_pelvis_z_in_gap_m"] = float(gt[a:b, 0, 2].max())
                rows.append(row)
            print(f"  seed {seed}, gap {g} s ({len(use)} clips; {t_one:.0f} s one clip, {t_seg:.0f} s segments): "
                  + ", ".join(f"{m} MPJPE {np.mean([r[m]['mpjpe_mm'] for r in rows[-len(use):]]):.1f}"
                              for m in METHODS), flush=True)  # fmt: skip
    summary = {}
    for g in gaps:
        rs = [r for r in rows if r["gap_s"] == g]
        s = {}
        for m in METHODS:
            keys = rs[0][m].keys() - {"frames"}
            s[m] = {k: float(np.mean([r[m][k] for r in rs])) for k in sorted(keys)}
        s["fits"] = len(rs)
        summary[f"gap={g}s"] = s
    return {"rows": rows, "summary": summary, "skipped": skipped, "seeds": list(seeds), "gaps_s": list(gaps),
            "physics": P.resolve_physics(cfg.physics), "note": "means over clips and seeds"}  # fmt: skip


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("mpjpe_mm", "MPJPE outside the gap (mm)"), ("mpjpe_near_gap_mm", "MPJPE, 15 frames each side (mm)"),
              ("success_frames", "frames tracked outside the gap"))  # fmt: skip
    fig, ax = plt.subplots(1, len(panels) + 1, figsize=(4.0 * (len(panels) + 1), 3.6))
    gaps = res["gaps_s"]
    x = np.arange(len(gaps))
    for a, (f, title) in zip(ax, panels, strict=False):
        for i, m in enumerate(METHODS):
            a.bar(x + (i - 1) * 0.27, [res["summary"][f"gap={g}s"][m][f] for g in gaps], 0.27, label=m)
        a.set_xticks(x, [f"gap {g} s" for g in gaps])
        a.set_title(title, fontsize=10)
    ax[0].legend(fontsize=8)
    a = ax[-1]
    for g in gaps:
        rs = [r for r in res["rows"] if r["gap_s"] == g]
        a.scatter([r["true_max_pelvis_z_in_gap_m"] for r in rs], [r["one_clip"]["max_pelvis_z_in_gap_m"] for r in rs],
                  label=f"gap {g} s", s=14)  # fmt: skip
    a.set_yscale("symlog", linthresh=2.0)
    a.set_xlabel("true highest pelvis in the gap (m)")
    a.set_ylabel("one_clip: its highest pelvis there (m)")
    a.set_title("what one capture across the gap puts there", fontsize=10)
    a.legend(fontsize=8)
    fig.suptitle("a person lost to the detector in mid-clip: held-out clips, synthetic detections, full mode")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--gaps", default="1,2", help="gap lengths in seconds (longer than fill_missing's 0.5 s)")
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args(argv)
    t0 = time.time()
    try:
        seeds, gaps = H.parse_list(a.seeds, int), H.parse_list(a.gaps, float)
        if not seeds or not gaps or min(gaps) <= 0.5 or max(gaps) > 8:
            raise ValueError("at least one seed, gaps in (0.5, 8] s")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res = run(seeds, gaps)
    for k, s in res["summary"].items():
        for m in METHODS:
            print(f"{k} {m}: " + ", ".join(f"{f} {v:.3f}" for f, v in s[m].items()))
    H.write_result(res, a.out, "experiments.detection_gaps", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
