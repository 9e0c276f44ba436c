"""Tracked training windows: the inputs of physics-in-the-loop fine-tuning.

    python -m mjxmocap.models.tracked --out runs/tracked/train.npz [--split train]
        [--segment-frames 144] [--mode denoise] [--batch 16] [--seed 0] [--devices 0]

At the capture's guided steps the denoiser does not see a noised version of
its own kinematic estimate but of the motion the humanoid actually performed
when the policy tracked that estimate: contacts, balance and tracking errors
move it. Training only on kinematic inputs leaves the network unused to
that. This module runs the compiled capture (``capture.pipeline``,
``mode='denoise'``: the kinematic estimate tracked by the shipped policy in
MJX; or ``'vae'``: a VAE sample tracked) over bank clips with synthetic
detections, and stores per full window:

- ``x`` [N, W, 147]: the ground-truth camera-frame motion (the target);
- ``x_sim`` [N, W, 147]: the tracked (simulated) motion, camera frame;
- ``success`` [N, W]: frames where the tracking held (0.5 m rule);
- ``kp2d``, ``kp2d_clean`` [N, W, L, 2], ``conf`` [N, W, L] and the camera:
  the observations, to rebuild features and projection gradients.

``train_denoiser`` mixes these windows into its batches when
``train.tracked`` names the file (``train.p_tracked`` of each batch): x_t is
the tracked motion noised to a guided step's level and the gradient
condition is that of the simulated landmarks, masked where tracking failed,
as in the capture. Files are plain npz (no pickle).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap import parallel  # noqa: E402
from mjxmocap.camera import Camera  # noqa: E402

KEYS = ("x", "x_sim", "success", "kp2d", "kp2d_clean", "conf")


def build(models, params, *, split: str = "train", segment_frames: int = 144, segments_per_clip: int = 4,
          batch: int = 16, seed: int = 0,
          mode: str = "denoise", mirror: bool = False, max_clips: int = 0, mesh=None, log=print) -> dict:  # fmt: skip
    """Run the capture over ``split`` clips; returns the arrays of every full window (see module doc)."""
    from mjxmocap.capture import pipeline as P
    from mjxmocap.motion.bank import MotionBank
    from mjxmocap.vision import features as feat
    from mjxmocap.vision import synthetic as syn

    cfg = P.default_config().copy_and_resolve_references()
    cfg.mode = mode
    mesh = parallel.batch_mesh() if mesh is None else mesh
    capture = parallel.shard_batched(P.make_capture(models, cfg), mesh, batched=(2, 3, 4))
    dparams = parallel.put_replicated(params, mesh)
    W, S = models.window, int(cfg.stride)
    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    synth = jax.jit(lambda k, r, q: syn.synthesize(k, r, q, off, lm, models.dn_cfg.obs))
    nw = max(1, (int(segment_frames) - W) // S + 1)  # full windows per segment
    T = (nw - 1) * S + W
    clips = [m for m, _ in MotionBank.load().clips(split, mirror=mirror) if m.num_frames >= T]
    if max_clips:
        clips = clips[:max_clips]
    if not clips:
        raise ValueError(f"no {split} clips of at least {T} frames")
    # non-overlapping segments of T frames, a random phase per clip, at most segments_per_clip of each
    rng = np.random.default_rng(seed)
    segs = []
    for ci, m in enumerate(clips):
        n = int(m.num_frames) // T
        f0 = int(rng.integers(0, int(m.num_frames) - n * T + 1))
        segs += [(ci, f0 + j * T) for j in range(min(n, int(segments_per_clip)))]
    out = {k: [] for k in KEYS}
    cams = []
    t0 = time.time()
    for b0 in range(0, len(segs), batch):
        group = segs[b0 : b0 + batch]
        per = []
        for i, (ci, f0) in enumerate(group):
            m = clips[ci]
            s = synth(jax.random.fold_in(jax.random.PRNGKey(seed), b0 + i), m.root_trans[f0 : f0 + T],
                      m.rot6d[f0 : f0 + T])  # fmt: skip
            per.append(jax.tree.map(np.asarray, s))
        win = {k: np.stack([P.window_batch(getattr(s, k), np.asarray(s.conf), W, S)[0][:nw] for s in per])
               for k in ("kp2d", "kp2d_clean", "x")}  # fmt: skip
        win["conf"] = np.stack([P.window_batch(s.kp2d, s.conf, W, S)[1][:nw] for s in per])
        cam = jax.tree.map(lambda *a: np.stack(a), *[s.camera for s in per])
        n = parallel.padded_size(min(batch, len(segs)), mesh)  # every call the same shape: one compile
        dev = parallel.put_batch(parallel.pad_batch((win["kp2d"], win["conf"], cam), n), mesh)
        res = parallel.to_host(capture(dparams, jax.random.PRNGKey(seed + 7919 * b0), *dev))
        res = {k: v[: len(group)] for k, v in res.items()}
        for k in ("x", "kp2d", "kp2d_clean", "conf"):
            out[k].append(win[k].reshape(-1, *win[k].shape[2:]))
        out["x_sim"].append(res["x_sim"].reshape(-1, *res["x_sim"].shape[2:]))
        out["success"].append(res["success"].reshape(-1, W))
        cams.append(jax.tree.map(lambda a: np.repeat(a, nw, 0), cam))
        log(f"  tracked {min(b0 + batch, len(segs))}/{len(segs)} segments of {T} frames ({time.time() - t0:.0f} s)")
    d = {k: np.concatenate(v).astype(np.bool_ if k == "success" else np.float32) for k, v in out.items()}
    d["camera"] = jax.tree.map(lambda *a: np.concatenate(a).astype(np.float32), *cams)
    d["info"] = {"split": split, "mode": mode, "clips": len(clips), "segments": len(segs), "segment_frames": T,
                 "windows": int(len(d["x"])),
                 "success_frames": float(d["success"].mean()), "seed": seed, "weights": dict(models.paths)}  # fmt: skip
    return d


def save(path: str, d: dict) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    arrays = {k: d[k] for k in KEYS}
    arrays.update({f"camera.{f.name}": getattr(d["camera"], f.name) for f in dataclasses.fields(Camera)})
    arrays["info"] = np.asarray(json.dumps(d.get("info", {})))
    np.savez_compressed(path, **arrays)


def load(path: str) -> dict:
    """The arrays of ``save`` (npz, no pickle); raises ValueError for a file of another layout."""
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in (*KEYS, *(f"camera.{f.name}" for f in dataclasses.fields(Camera))) if k not in z]
        if missing:
            raise ValueError(f"{path}: not a tracked-windows file (missing {missing})")
        d = {k: z[k] for k in KEYS}
        d["camera"] = Camera(**{f.name: z[f"camera.{f.name}"] for f in dataclasses.fields(Camera)})
        d["info"] = json.loads(str(z["info"])) if "info" in z else {}
    n = len(d["x"])
    if any(len(d[k]) != n for k in KEYS):
        raise ValueError(f"{path}: arrays of different lengths")
    return d


def load_many(paths) -> dict:
    """Several ``load`` files concatenated (``info`` is the first file's, with ``files`` added)."""
    ds = [load(p) for p in paths]
    out = {k: np.concatenate([d[k] for d in ds]) for k in KEYS}
    out["camera"] = jax.tree.map(lambda *a: np.concatenate(a), *[d["camera"] for d in ds])
    out["info"] = {**ds[0]["info"], "files": list(paths)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjxmocap.models.tracked", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--out", required=True)
    ap.add_argument("--split", default="train")
    ap.add_argument("--mode", default="denoise", choices=["denoise", "vae", "full", "no_grad"])
    ap.add_argument("--segment-frames", type=int, default=144, help="frames per tracked segment")
    ap.add_argument("--segments-per-clip", type=int, default=4)
    ap.add_argument("--max-clips", type=int, default=0)
    ap.add_argument("--mirror", action="store_true")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--devices", type=int, default=0)
    ap.add_argument("--vae")
    ap.add_argument("--denoiser")
    ap.add_argument("--policy")
    a = ap.parse_args(argv)
    from mjxmocap.capture import pipeline as P
    from mjxmocap.physics import cphysics

    parallel.initialize_distributed()
    try:
        paths = P.default_model_paths()
        for k in ("vae", "denoiser", "policy"):
            paths[k] = getattr(a, k) or paths[k]
        models, params = P.load_models(paths["vae"], paths["denoiser"], paths["policy"])
        with cphysics.collect_warnings() as warned:  # counted, not one MuJoCo line per env and step
            d = build(models, params, split=a.split, segment_frames=a.segment_frames,
                      segments_per_clip=a.segments_per_clip, batch=a.batch, seed=a.seed, mode=a.mode,
                      mirror=a.mirror, max_clips=a.max_clips, mesh=parallel.batch_mesh(a.devices or None))  # fmt: skip
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if warned:
        print(cphysics.warnings_line(warned))
        d["info"]["mujoco_warnings"] = dict(warned)
    save(a.out, d)
    print(f"wrote {a.out}: {d['info']['windows']} windows, tracking held on {100 * d['info']['success_frames']:.1f}% "
          "of frames")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
