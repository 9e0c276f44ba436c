"""2D detection of a long clip: one pass against chunks detected at once (``detect_video(workers=N)``).

    python -m experiments.bench_detect [--video clip.mp4] [--passes 10] [--workers 2] [--repeat 2]
        [--out experiments/results/bench_detect.json]

MediaPipe detects on one core (about 110 % CPU on the 2-core VM), so on a
long clip the other cores wait. With ``workers`` > 1, ``video.detect``
cuts the forward pass into chunks of at least ``CHUNK_MIN_FRAMES`` and
tracks them at once, each in a process with its own MediaPipe; each later
chunk picks its person on its own and is kept only where it follows the
person the previous chunk ends with (else it is tracked again in sequence).

Without ``--video`` the clip is the bundled demo (``assets/video``) played
forward and backward in turn, ``--passes`` times (10: 77 s at 30 fps; the
walker crosses behind the tree at each turn), written to a temporary file.
In the same run, for the single pass (``workers=1``) and each ``--workers``
value, ``--repeat`` times in turn: wall time (and the medians' frames/s and
speed-up), how many chunks did not join at their start and how many frames
were tracked again for them, frames detected, and how far the landmarks are
from the single pass's; and the peak memory of one worker process. Those
differences come from MediaPipe's answer depending on its crop, whose history
differs in a chunk that starts on its own; for scale, the same figures for a
single pass started ``--shift`` frames later (other crops, same method).
Writes the JSON.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing
import os
import platform
import sys
import tempfile
import time

import numpy as np

from mjxmocap.jsonio import dump_json
from mjxmocap.video import detect as vdet
from mjxmocap.video import io as vio

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEMO = os.path.join(REPO, "assets", "video", "sports2d_demo.mp4")
OUT = os.path.join(REPO, "experiments", "results", "bench_detect.json")


def back_and_forth(src: str, dst: str, passes: int) -> str:
    """Write ``src`` played forward, backward, forward, ... ``passes`` times to ``dst`` (MJPG avi)."""
    import cv2

    frames = [f[..., ::-1] for f in vio.read_frames(src)]  # RGB -> BGR for the writer
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(dst, cv2.VideoWriter_fourcc(*"MJPG"), vio.read_video_info(src).fps, (w, h))
    for k in range(passes):
        for f in frames if k % 2 == 0 else frames[::-1]:
            out.write(np.ascontiguousarray(f))
    out.release()
    return dst


def difference(a: vdet.Detections, b: vdet.Detections, shift: int = 0) -> dict:
    """How far b's 23 landmarks are from a's (a's frames from ``shift`` on), over frames both detect."""
    da, ka = a.detected[shift:], a.kp2d[shift:]
    n = min(len(da), len(b.detected))
    both = da[:n] & b.detected[:n]
    d = np.linalg.norm(ka[:n][both] - b.kp2d[:n][both], axis=-1)  # [frames, 23] px
    worst = d.max(1) if len(d) else np.zeros(0)
    return {"frames_both_detected": int(both.sum()), "detected_only_in_one": int((da[:n] ^ b.detected[:n]).sum()),
            "frames_over_1px": int((worst > 1).sum()), "mean_px": float(d.mean()) if d.size else 0.0,
            "p95_px": float(np.percentile(d, 95)) if d.size else 0.0,
            "max_px": float(worst.max(initial=0.0))}  # fmt: skip


def _worker_rss(video: str, frames: int) -> float | None:
    """Peak RSS (MB) of a worker process that tracks the first ``frames`` frames as a chunk."""
    p = vdet._check_params(**{k: v for k, v in vdet.default_config().items() if k in vdet._Params.__annotations__},
                           fps=vio.read_video_info(video).fps)  # fmt: skip
    vdet._chunk_process(video, 0, frames, 0, p, 60, 10, 1, 0.5)
    # VmHWM: this process image's peak (ru_maxrss would include the parent's, copied by the fork before exec)
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024
    except (OSError, StopIteration):  # not Linux
        return None


def timed(video: str, **kw) -> tuple[vdet.Detections, float]:
    t = time.perf_counter()
    det = vdet.detect_video(video, progress=False, **kw)
    return det, time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--video", help="a clip (default: the bundled demo back and forth)")
    ap.add_argument("--passes", type=int, default=10)
    ap.add_argument("--workers", default="2", help="comma-separated worker counts to compare with one pass")
    ap.add_argument("--shift", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each, in turn (medians)")
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args(argv)
    t_all = time.time()
    workers = [int(x) for x in a.workers.split(",")]
    joins: list = []  # (chunks not joined at their start, frames tracked again) of each chunked run
    real = vdet._track_chunks

    def recorded(*args, **kw):
        joins.append(real(*args, **kw))
        return joins[-1]

    vdet._track_chunks = recorded
    with tempfile.TemporaryDirectory() as tmp:
        video = a.video or back_and_forth(DEMO, os.path.join(tmp, "demo_back_and_forth.avi"), a.passes)
        info = vio.read_video_info(video)
        print(f"{video}: {info.num_frames} frames, {info.num_frames / info.fps:.1f} s at {info.fps:g} fps, "
              f"{info.width}x{info.height}", flush=True)  # fmt: skip
        walls = {w: [] for w in [1, *workers]}
        dets = {}
        for r in range(a.repeat):  # one pass and the chunked runs in turn: the VM's drift hits them alike
            for w in walls:
                dets[w], t = timed(video, workers=w)
                walls[w].append(t)
                extra = "" if w == 1 else f", chunks not joined at their start / frames again: {joins[-1]}"
                print(f"  run {r}, workers={w}: {t:.1f} s ({info.num_frames / t:.1f} frames/s){extra}", flush=True)
        t1 = float(np.median(walls[1]))
        rows = []
        for k, w in enumerate(walls):
            t = float(np.median(walls[w]))
            row = {"workers": w, "chunks": len(vdet._chunk_bounds(0, info.num_frames, w)) - 1, "wall_s": walls[w],
                   "median_wall_s": t, "frames_per_s": info.num_frames / t, "speedup": t1 / t,
                   "detected": int(dets[w].detected.sum())}  # fmt: skip
            if w != 1:
                row["not_joined_at_start_and_frames_again"] = joins[(k - 1) :: len(workers)]
                row["against_one_pass"] = difference(dets[1], dets[w])
            rows.append(row)
            print(f"  workers={w}: median {t:.1f} s, {t1 / t:.2f}x one pass", flush=True)
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(1, mp_context=ctx) as pool:
            worker_rss = pool.submit(_worker_rss, video, 100).result()
        print(f"  a worker's peak RSS: {worker_rss} MB", flush=True)
        later, _ = timed(video, start_frame=a.shift)
        baseline = difference(dets[1], later, a.shift)
        print(f"  one pass from frame {a.shift}, against one pass: {baseline}", flush=True)
        for row in rows[1:]:
            print(f"  workers={row['workers']}, against one pass: {row['against_one_pass']}", flush=True)
    res = {
        "video": a.video or f"assets/video/sports2d_demo.mp4 back and forth, {a.passes} passes",
        "frames": info.num_frames, "fps": info.fps, "size": [info.width, info.height],
        "chunk_min_frames": vdet.CHUNK_MIN_FRAMES, "chunk_overlap_s": vdet.CHUNK_OVERLAP_S, "rows": rows,
        "one_pass_shifted": {"shift_frames": a.shift, "against_one_pass": baseline},
        "worker_peak_rss_mb": worker_rss,
        "command": "python -m experiments.bench_detect " + " ".join(sys.argv[1:] if argv is None else argv),
        "machine": {"platform": platform.platform(), "host": platform.node(), "cpu_count": os.cpu_count()},
        "wall_s": time.time() - t_all,
    }  # fmt: skip
    dump_json(a.out, res, indent=1)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
