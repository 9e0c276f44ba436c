"""Speed of the compiled capture (T = 5, s = 2 by default).

    python -m experiments.bench_capture [--batches 1,16,64] [--clip-seconds 10] [--physics mjx,mujoco_c] [--out JSON]

Two figures, as in the capture issue:
- frames/s of the capture at growing batch sizes (clips of 10 s = 300
  frames at 30 fps on the batch axis, windows in the scan); the first call
  of each batch size is timed as compile + run, then ``--repeats`` calls;
- the time for one 10-s clip (batch 1) after compile, and its compile time.

``--physics`` takes one engine or several (comma-separated), measured one
after the other in the same process, so their ratio is fair on a noisy
machine (default: auto, what the CLI uses on this backend).

Inputs are synthetic detections of a held-out motion-bank clip (the capture
does the same work on any input). Writes
``experiments/results/bench_capture_<platform>.json`` with the machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.jsonio import dump_json  # noqa: E402
from mjxmocap.motion.bank import MotionBank  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402
from mjxmocap.vision import synthetic as syn  # noqa: E402


def synthetic_windows(models, T: int, stride: int):
    """Windows (kp2d [NW, W, L, 2], conf [NW, W, L]) and camera of T frames of a held-out clip, synthetic detections."""
    clip = next(m for m, info in MotionBank.load().clips("heldout", mirror=False) if m.num_frames >= T)
    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    s = jax.jit(lambda k: syn.synthesize(k, clip.root_trans[:T], clip.rot6d[:T], off, lm, models.dn_cfg.obs))(
        jax.random.PRNGKey(0)
    )
    kw, cw = P.window_batch(np.asarray(s.kp2d), np.asarray(s.conf), models.window, stride)
    return kw, cw, jax.tree.map(np.asarray, s.camera)


def main(argv=None) -> int:
    on_gpu = jax.default_backend() == "gpu"
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", default="1,64,256,1024" if on_gpu else "1,4")
    ap.add_argument("--clip-seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--physics-steps", type=int, default=2)
    ap.add_argument("--hypotheses", type=int, default=1, help="captures per window, best kept")
    ap.add_argument("--smooth", type=float, default=None,
                    help="temporal filter sigma in frames (default: the capture config's; 0 = off)")
    ap.add_argument("--physics", default="auto",
                    help="engine(s), comma-separated: auto, mjx, mujoco_c (each measured in turn)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    try:
        engines = [P.resolve_physics(e) for e in a.physics.split(",")]
    except ValueError as e:
        print(f"error: --physics: {e}", file=sys.stderr)
        return 2
    models, params = P.load_models(**P.default_model_paths())
    cfg = P.default_config().copy_and_resolve_references()
    cfg.num_steps, cfg.physics_steps, cfg.hypotheses = a.steps, a.physics_steps, a.hypotheses
    if a.smooth is not None:
        cfg.smooth_sigma = a.smooth
    T = int(round(a.clip_seconds * 30))
    kw, cw, camera = synthetic_windows(models, T, int(cfg.stride))
    rows = []
    write = _writer(a, argv, models, T, float(cfg.smooth_sigma))
    for engine, b in [(e, int(x)) for e in engines for x in a.batches.split(",")]:
        cfg.physics = engine
        capture = jax.jit(P.make_capture(models, cfg))
        kp = jnp.asarray(np.repeat(kw[None], b, 0))
        cf = jnp.asarray(np.repeat(cw[None], b, 0))
        cam = jax.tree.map(lambda x, b=b: jnp.repeat(jnp.asarray(x)[None], b, 0), camera)
        t = time.time()
        lowered = capture.lower(params, jax.random.PRNGKey(0), kp, cf, cam)
        compiled = lowered.compile()
        t_compile = time.time() - t
        times = []
        for r in range(a.repeats + 1):
            t = time.time()
            jax.block_until_ready(compiled(params, jax.random.PRNGKey(r), kp, cf, cam))
            times.append(time.time() - t)
        run = float(np.median(times[1:])) if len(times) > 1 else times[0]
        row = {"physics": engine, "batch": b, "frames_per_call": b * T, "compile_s": t_compile,
               "first_run_s": times[0], "run_s": run, "frames_per_s": b * T / run,
               "windows": int(kw.shape[0])}  # fmt: skip
        rows.append(row)
        print(f"{engine:>8} batch {b:5d}: compile {t_compile:6.1f} s, run {run:7.2f} s -> "
              f"{row['frames_per_s']:9.1f} frames/s", flush=True)  # fmt: skip
        write(rows)  # after every row: a run cut short keeps what it measured
    write(rows)
    return 0


def _writer(a, argv, models, T, smooth_sigma: float):
    def write(rows):
        res = {
            "command": " ".join(["python -m experiments.bench_capture", *(argv if argv is not None else sys.argv[1:])]),
            "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(), "host": platform.node(),
            "cpus": os.cpu_count(), "clip_frames": T, "num_steps": a.steps, "physics_steps": a.physics_steps,
            "hypotheses": a.hypotheses, "smooth_sigma": smooth_sigma,
            "weights": {k: os.path.relpath(v, P.REPO) for k, v in models.paths.items()}, "rows": rows,
            "clip_10s_after_compile_s": next((r["run_s"] for r in rows if r["batch"] == 1), None),
            "clip_10s_compile_s": next((r["compile_s"] for r in rows if r["batch"] == 1), None),
            "clip_10s_by_physics": {r["physics"]: {"run_s": r["run_s"], "compile_s": r["compile_s"]}
                                    for r in rows if r["batch"] == 1},
        }  # fmt: skip
        out = a.out or os.path.join(P.REPO, "experiments", "results", f"bench_capture_{jax.default_backend()}.json")
        dump_json(out, res)
        print("wrote", out, flush=True)

    return write


if __name__ == "__main__":
    sys.exit(main())
