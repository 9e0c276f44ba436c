"""Batch evaluation of the compiled capture: motion-bank held-out clips or Human3.6M S9/S11.

    python -m mjxmocap.evaluate [--dataset bank] [--modes full,no_grad,denoise,vae]
        [--steps 5] [--physics-steps 2] [--max-frames 300] [--batch 16] [--world true|estimated] [--out JSON]
    python -m mjxmocap.evaluate --dataset h36m --h36m-3d data_3d_h36m.npz \
        --h36m-2d data_2d_h36m_cpn_ft_h36m_dbb.npz --h36m-cameras camera-parameters.json

``bank`` (no licence needed): every flat-floor held-out clip of the shipped
motion bank (not mirrored), observed by a random static camera (fixed seed)
through the synthetic detector model (``vision.synthetic``); the capture
gets the true camera (intrinsics and extrinsics), so this measures lifting +
physics, not the floor estimate; ``--world estimated`` gives it only the
intrinsics and the floor it estimates from the clip, as ``mjxmocap.infer``
does without a calibration (``with_estimated_world``; metrics in the true
world). ``h36m``: the files of a user who has
Human3.6M (``datasets.h36m``: layouts, cameras, joint mapping); metrics on
the 14 joints both skeletons share.

All clips of a batch run through ONE jitted capture call (clips on the
batch axis, windows in its scan); clips are padded to the batch's longest
by holding their last frame (``--end-padding``), and the padding is left out
of every metric. Per mode it
prints the paper's table (Table 1 / ablation columns):

- ``sim``: the simulated output (what the capture returns): MPJPE,
  PA-MPJPE, PCK@150, e_s, sigma_s, e_s_tracked (e_s over the frame pairs
  the simulation stepped through, so without the jumps where a failed
  frame was reset onto the reference), e_fz (mm), success (clips whose
  tracking never failed, and share of frames tracked), penetration,
  floating, foot sliding;
- ``kin``: the final kinematic estimate (before the last tracking).

Modes (the ablations): ``full`` (physics + gradient condition),
``no_grad`` (physics without the gradient), ``denoise`` (T kinematic steps +
post-hoc tracking), ``vae`` (VAE sample + post-hoc tracking).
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

from mjxmocap import parallel  # noqa: E402
from mjxmocap.camera import camera_to_world  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.capture import post  # noqa: E402
from mjxmocap.config import EASE_SIDES  # noqa: E402
from mjxmocap.eval import metrics as M  # noqa: E402
from mjxmocap.jsonio import dump_json  # noqa: E402
from mjxmocap.physics import cphysics  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402

REPO = P.REPO
COLUMNS = ("mpjpe_mm", "pa_mpjpe_mm", "pck150", "e_s_mm", "sigma_s_mm", "e_s_tracked_mm", "e_fz_mm", "success_clips",
           "success_frames", "penetration_mm", "floating_mm", "foot_sliding_mm")  # fmt: skip


def select_bank_clips(names=None) -> list[tuple[int, object, dict]]:
    """(index, Motion, info) of the held-out clips evaluated: those on the flat floor, or ``names``.

    The index fixes a clip's observation noise, so a clip picked by name gets
    the noise it gets in the full run.
    """
    from mjxmocap.motion.bank import MotionBank

    held = MotionBank.load().clips("heldout", mirror=False)
    if names:
        unknown = sorted(set(names) - {info["name"] for _, info in held})
        if unknown:
            raise ValueError(f"--clips: {', '.join(unknown)} not among the held-out clips "
                             f"({', '.join(info['name'] for _, info in held)})")  # fmt: skip
    out = []
    for i, (m, info) in enumerate(held):
        if names and info["name"] not in names:
            continue
        if abs(info.get("stance_foot_height_mm", 0.0)) > 40.0 or m.num_frames < 16:
            if names:
                raise ValueError(f"--clips: {info['name']} is not evaluated (its feet are not on a flat floor "
                                 f"at z = 0, or it has under 16 frames)")  # fmt: skip
            continue
        out.append((i, m, info))
    return out


def bank_clips(models, max_frames: int, seed: int = 0, max_clips: int = 0, selected=None) -> list[dict]:
    """Held-out flat-floor clips with synthetic detections: {name, kp2d, conf, camera, gt [T, 24, 3] world}.

    ``selected``: what ``select_bank_clips`` returned (default: all it selects).
    """
    from mjxmocap.body import kinematics as kin
    from mjxmocap.body import rotations as rot
    from mjxmocap.vision import synthetic as syn

    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    synth = jax.jit(lambda k, r, q: syn.synthesize(k, r, q, off, lm, models.dn_cfg.obs))
    out = []
    for i, m, info in select_bank_clips() if selected is None else selected:
        T = min(int(m.num_frames), max_frames) if max_frames else int(m.num_frames)
        s = synth(jax.random.fold_in(jax.random.PRNGKey(seed), i), m.root_trans[:T], m.rot6d[:T])
        gt, _ = kin.forward_kinematics(rot.rot6d_to_matrix(m.rot6d[:T]), m.root_trans[:T], jnp.asarray(off))
        out.append({"name": info["name"], "kp2d": np.asarray(s.kp2d), "conf": np.asarray(s.conf),
                    "camera": s.camera, "gt": np.asarray(gt), "eval": None})  # fmt: skip
        if max_clips and len(out) >= max_clips:
            break
    return out


def with_estimated_world(models, params, clips, **floor_kw) -> list[dict]:
    """The clips with the world a user without a calibration gets, as ``mjxmocap.infer`` makes it.

    Each clip keeps its camera's intrinsics; its extrinsics come from the floor that
    ``capture.world.fitted_camera`` (``estimate_floor`` keywords ``floor_kw``) fits to the VAE
    mean's feet, with the world origin under the first frame's pelvis, as ``infer`` does.
    ``to_true`` (R [3, 3], b [3]) maps a point of that world to the true one (p_true = R p + b),
    so the metrics stay in the truth's frame;
    ``floor`` records the fit against the truth (tilt, camera height)."""
    from mjxmocap.camera import camera_center
    from mjxmocap.capture import world

    joints_fn = jax.jit(P.make_kinematic_joints(models))
    W, S = models.window, int(P.default_config().stride)
    out = []
    for c in clips:
        cam = c["camera"]
        T = len(c["kp2d"])
        kw, cw = P.window_batch(np.asarray(c["kp2d"]), np.asarray(c["conf"]), W, S, P.padded_windows(T, W, S))
        J, L = (P.stitch(np.asarray(a), T, S) for a in joints_fn(params["vae"], kw, cw, cam))
        est, info, fit = world.fitted_camera(cam, J, L, 30.0, valid=np.asarray(c["conf"]).max(-1) > 0.3, **floor_kw)
        Rt, tt = np.asarray(cam.R, np.float64), np.asarray(cam.t, np.float64)
        Re, te = np.asarray(est.R, np.float64), np.asarray(est.t, np.float64)
        tilt = float(np.degrees(np.arccos(np.clip(np.asarray(fit["normal"]) @ Rt[:, 2], -1.0, 1.0))))
        floor = {"tilt_deg": tilt, "camera_height_m": info["height_m"], "stance_frames": fit["stance_frames"],
                 "true_camera_height_m": float(camera_center(cam)[2])}  # fmt: skip
        out.append({**c, "camera": est, "to_true": (Rt.T @ Re, Rt.T @ (te - tt)), "floor": floor})
    return out


def h36m_clips(args, max_frames: int) -> list[dict]:
    from mjxmocap.datasets import h36m

    seqs = h36m.load_sequences(args.h36m_3d, args.h36m_2d, args.h36m_cameras,
                               subjects=tuple(args.subjects.split(",")), fps_out=30.0)  # fmt: skip
    out = []
    for s in seqs:
        T = min(s.kp2d.shape[0], max_frames) if max_frames else s.kp2d.shape[0]
        out.append({"name": f"{s.subject}/{s.action}/cam{s.camera_index}", "kp2d": s.kp2d[:T], "conf": s.conf[:T],
                    "camera": s.camera, "gt": np.asarray(h36m.h36m17_to_eval(jnp.asarray(s.joints3d[:T]))),
                    "eval": h36m.smpl24_to_eval})  # fmt: skip
    return out


def _batch_inputs(clips, window: int, stride: int, pad: str = "hold"):
    """Every clip windowed to the batch's longest, its end padded as ``pipeline.window_batch(pad=...)``."""
    nw = max(P.num_windows(len(c["kp2d"]), window, stride) for c in clips)
    kps, cfs = [], []
    for c in clips:
        kw, cw = P.window_batch(np.asarray(c["kp2d"]), np.asarray(c["conf"]), window, stride, nw, pad)
        kps.append(kw)
        cfs.append(cw)
    cams = jax.tree.map(lambda *a: np.stack([np.asarray(x) for x in a]), *[c["camera"] for c in clips])
    return np.stack(kps).astype(np.float32), np.stack(cfs).astype(np.float32), cams


def evaluate_mode(models, params, clips, cfg, batch: int, seed: int = 0, log=print, mesh=None,
                  per_frame: bool = False, end_padding: str = "hold") -> dict:  # fmt: skip
    """One jitted capture call per batch of clips, split over ``mesh`` (all devices by default).

    ``per_frame``: each clip's row also gets ``frames_out`` = {sim, kin (world joints
    [T, J, 3]), gt, success [T]} (numpy; not JSON), for experiments that look inside a clip.
    """
    mesh = parallel.batch_mesh() if mesh is None else mesh
    capture = parallel.shard_batched(P.make_capture(models, cfg), mesh, batched=(2, 3, 4))
    params = parallel.put_replicated(params, mesh)
    off, _ = feat.default_offsets(np.asarray(models.spec.shape))
    W, S = models.window, int(cfg.stride)
    rows, t_compile, t_run, frames = [], None, 0.0, 0
    # the output eased across reset jumps and planted feet held (capture.post), scored as a user gets it
    ease, lock = post.make_stages(models.spec, cfg)
    for b0 in range(0, len(clips), batch):
        group = clips[b0 : b0 + batch]
        kp, cf, cams = _batch_inputs(group, W, S, end_padding)
        # the clip count is padded to a multiple of the devices (repeats of the last clip, dropped after)
        dev_in = parallel.put_batch(parallel.pad_batch((kp, cf, cams), parallel.padded_size(len(group), mesh)), mesh)
        t = time.time()
        out = jax.block_until_ready(capture(params, jax.random.PRNGKey(seed + b0), *dev_in))
        dt = time.time() - t
        out = parallel.to_host(out)
        if t_compile is None:
            t_compile = dt  # first call: compile + run
        else:
            t_run += dt
        for i, c in enumerate(group):
            T = len(c["kp2d"])
            o = {k: P.stitch(np.asarray(v[i]), T, S) for k, v in out.items() if k not in P.PER_WINDOW}
            eased, locked = np.zeros(T, bool), np.zeros((T, 2), bool)
            if ease is not None:
                o, eased, _ = ease(o, np.ones(T, bool))
            if lock is not None:
                o, locked, _ = lock(o, np.ones(T, bool))
            cam = jax.tree.map(lambda a, i=i: a[i], cams)
            kin_cam, _ = feat.camera_joints(jnp.asarray(o["x_kin"]), off)
            kin_w = np.asarray(camera_to_world(cam, kin_cam))
            sim_w = o["joints"]
            if c.get("to_true") is not None:  # the capture ran in an estimated world: back to the truth's
                Rw, bw = c["to_true"]
                sim_w, kin_w = (np.asarray(p, np.float64) @ Rw.T + bw for p in (sim_w, kin_w))
            if c["eval"] is not None:
                sim_w, kin_w = np.asarray(c["eval"](jnp.asarray(sim_w))), np.asarray(c["eval"](jnp.asarray(kin_w)))
            row = {"clip": c["name"], "frames": T, **({"floor": c["floor"]} if "floor" in c else {})}
            for tag, pred in (("sim", sim_w), ("kin", kin_w)):
                mm = M.motion_metrics(jnp.asarray(pred), jnp.asarray(c["gt"]), fps=30.0)
                row[tag] = {k: float(v) for k, v in mm.items()}
            ok = o["success"].astype(bool)
            sole = o["sole_height"].min(-1)
            # e_s over the frame pairs the simulation stepped through: without the jumps of reset frames
            e_s_tracked = M.speed_error(jnp.asarray(sim_w), jnp.asarray(c["gt"]), jnp.asarray(ok))[0]
            row["sim"].update(success_clips=float(ok.all()), success_frames=float(ok.mean()),
                              eased_frames=float(eased.mean()),
                              foot_locked_frames=float(locked.any(-1).mean()),
                              e_s_tracked_mm=float(e_s_tracked),
                              penetration_mm=float(1000 * np.maximum(-sole, 0).mean()),
                              floating_mm=float(1000 * np.maximum(sole[o["contacts"].any(-1)], 0).mean())
                              if o["contacts"].any() else float("nan"))  # fmt: skip
            if per_frame:
                row["frames_out"] = {"sim": np.asarray(sim_w), "kin": kin_w, "gt": np.asarray(c["gt"]), "success": ok}
            rows.append(row)
            frames += T
        log(f"  {cfg.mode}: clips {b0 + len(group)}/{len(clips)}, batch {dt:.1f} s")
    overall = {}
    for tag in ("sim", "kin"):
        keys = rows[0][tag].keys()
        overall[tag] = {k: float(np.nanmean([r[tag][k] for r in rows])) for k in keys}
    timing = {"first_call_s (compile + run)": t_compile, "later_calls_s": t_run, "frames": frames}
    return {"overall": overall, "clips": rows, "timing": timing}


def format_table(results: dict) -> str:
    head = f"{'mode':<10} {'out':<4}" + "".join(f"{c.replace('_mm', ''):>15}" for c in COLUMNS)
    lines = [head]
    for mode, r in results.items():
        for tag in ("sim", "kin"):
            d = r["overall"][tag]
            cells = []
            for c in COLUMNS:
                v = d.get(c)
                cells.append(f"{'-':>15}" if v is None else f"{100 * v:14.1f}%" if c.startswith("success") or
                             c == "pck150" else f"{v:15.1f}")  # fmt: skip
            lines.append(f"{mode:<10} {tag:<4}" + "".join(cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjxmocap.evaluate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--dataset", default="bank", choices=["bank", "h36m"])
    ap.add_argument("--modes", default="full,no_grad,denoise,vae")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--physics-steps", type=int, default=2)
    ap.add_argument("--hypotheses", type=int, default=1, help="captures per window, best kept (cost ~x H)")
    ap.add_argument("--smooth", type=float, default=P.default_config().smooth_sigma,
                    help="Gaussian sigma (frames) on each estimate before tracking (0 = off)")
    ap.add_argument("--depth-smooth", type=float, default=P.default_config().depth_sigma,
                    help="Gaussian sigma (frames) on the estimate's distance from the camera alone (0 = off)")
    ap.add_argument("--reset-distance", type=float, default=P.default_config().fail_distance,
                    help="m, mean body distance at which a frame fails and the humanoid is re-initialised")
    ap.add_argument("--no-blend-seams", action="store_true",
                    help="no cross-fade of each window's estimate from the previous window's (config.blend_seams)")
    ap.add_argument("--ease-resets", type=int, default=P.default_config().ease_frames,
                    help="frames over which the output is eased across each reset jump (capture.ease; 0 = off)")
    ap.add_argument("--ease-side", default=P.default_config().ease_side, choices=EASE_SIDES,
                    help="with --ease-resets: the frames before each jump carry the fading offset, or those after")
    ap.add_argument("--foot-lock", action="store_true",
                    help="hold planted feet still after the capture (capture.footlock; config.foot_lock)")
    ap.add_argument("--foot-lock-blend", type=int, default=P.default_config().foot_lock_blend,
                    help="with --foot-lock: frames over which each lock fades in and out")
    ap.add_argument("--end-padding", default="hold", choices=P.END_PADDING,
                    help="frames past a clip's end: its last frame held, or undetected (pipeline.window_batch)")
    ap.add_argument("--world", default="true", choices=("true", "estimated"),
                    help="bank: the capture gets the true camera, or the floor and camera height it estimates "
                         "from the clip, as mjxmocap.infer without --calib-extrinsics (metrics in the true world)")
    ap.add_argument("--max-frames", type=int, default=300, help="per clip (0 = whole clips)")
    ap.add_argument("--max-clips", type=int, default=0)
    ap.add_argument("--clips", default="", help="comma-separated held-out clip names (bank dataset; default all)")
    ap.add_argument("--batch", type=int, default=16, help="clips per compiled call")
    ap.add_argument("--physics", default="auto", choices=P.PHYSICS,
                    help="simulator of the humanoids: auto (MuJoCo C on a CPU, MJX on a GPU), mjx or mujoco_c")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--devices", type=int, default=0, help="devices to split the batch over (0 = all)")
    ap.add_argument("--vae")
    ap.add_argument("--denoiser")
    ap.add_argument("--policy")
    ap.add_argument("--h36m-3d")
    ap.add_argument("--h36m-2d")
    ap.add_argument("--h36m-cameras")
    ap.add_argument("--subjects", default="S9,S11")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    parallel.initialize_distributed()  # several processes (JAX_COORDINATOR_ADDRESS, SLURM, MPI); else nothing
    try:
        mesh = parallel.batch_mesh(a.devices or None)
        modes = a.modes.split(",")
        if a.hypotheses < 1:
            raise ValueError(f"--hypotheses must be >= 1, got {a.hypotheses}")
        if a.smooth < 0:
            raise ValueError(f"--smooth must be >= 0, got {a.smooth}")
        if a.depth_smooth < 0:
            raise ValueError(f"--depth-smooth must be >= 0, got {a.depth_smooth}")
        if a.ease_resets < 0:
            raise ValueError(f"--ease-resets must be >= 0 (frames), got {a.ease_resets}")
        if a.foot_lock_blend < 0:
            raise ValueError(f"--foot-lock-blend must be >= 0 (frames), got {a.foot_lock_blend}")
        if not a.reset_distance > 0:
            raise ValueError(f"--reset-distance must be > 0 (metres), got {a.reset_distance}")
        engine = P.resolve_physics(a.physics)
        if a.world == "estimated" and a.dataset != "bank":
            raise ValueError("--world estimated is for --dataset bank (Human3.6M has its cameras)")
        for m in modes:
            if m not in P.MODES:
                raise ValueError(f"--modes: {m!r} is not one of {P.MODES}")
        # the bank's clips are chosen (and bad --clips names fail) before the models load
        selected = select_bank_clips([n for n in a.clips.split(",") if n]) if a.dataset == "bank" else None
        paths = P.default_model_paths()
        for k in ("vae", "denoiser", "policy"):
            paths[k] = getattr(a, k) or paths[k]
        models, params = P.load_models(paths["vae"], paths["denoiser"], paths["policy"])
        if a.dataset == "h36m":
            if not (a.h36m_3d and a.h36m_2d and a.h36m_cameras):
                raise ValueError("--dataset h36m needs --h36m-3d, --h36m-2d and --h36m-cameras")
            clips = h36m_clips(a, a.max_frames)
        else:
            clips = bank_clips(models, a.max_frames, a.seed, a.max_clips, selected)
            if a.world == "estimated":
                clips = with_estimated_world(models, params, clips)
        if not clips:
            raise ValueError("no clips to evaluate")
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{len(clips)} clips, {sum(len(c['kp2d']) for c in clips)} frames; "
          f"{mesh.devices.size} x {jax.devices()[0].device_kind}; physics {engine}")
    results = {}
    with cphysics.collect_warnings() as warned:  # a diverging humanoid: counted, not one line per env and step
        for mode in modes:
            cfg = P.default_config().copy_and_resolve_references()
            cfg.mode, cfg.num_steps, cfg.physics_steps = mode, a.steps, a.physics_steps
            cfg.hypotheses, cfg.smooth_sigma, cfg.fail_distance = a.hypotheses, a.smooth, a.reset_distance
            cfg.depth_sigma = a.depth_smooth
            cfg.physics, cfg.blend_seams, cfg.ease_frames = engine, not a.no_blend_seams, a.ease_resets
            cfg.ease_side, cfg.foot_lock, cfg.foot_lock_blend = a.ease_side, a.foot_lock, a.foot_lock_blend
            results[mode] = evaluate_mode(models, params, clips, cfg, a.batch, a.seed, mesh=mesh,
                                          end_padding=a.end_padding)  # fmt: skip
    print(format_table(results))
    if warned:
        print(cphysics.warnings_line(warned))
    out = a.out or os.path.join(REPO, "experiments", "results", f"capture_eval_{a.dataset}.json")
    doc = {"command": " ".join(["python -m mjxmocap.evaluate", *(argv if argv is not None else sys.argv[1:])]),
           "device": str(jax.devices()[0].device_kind), "devices": int(mesh.devices.size),
           "host": platform.node(), "cpus": os.cpu_count(),
           "weights": {k: os.path.relpath(v, REPO) for k, v in models.paths.items()},
           "camera": ("true camera (synthetic)" if a.world == "true" else "true intrinsics, floor and extrinsics "
                      "estimated from the clip (capture.world.estimate_floor)") if a.dataset == "bank"
                     else "dataset cameras",  # fmt: skip
           "helper_forces": "none", "physics": engine, "steps": a.steps, "physics_steps": a.physics_steps,
           "hypotheses": a.hypotheses, "smooth_sigma": a.smooth, "depth_sigma": a.depth_smooth,
           "reset_distance_m": a.reset_distance,
           "blend_seams": not a.no_blend_seams, "ease_frames": a.ease_resets, "ease_side": a.ease_side,
           "foot_lock": a.foot_lock, "foot_lock_blend": a.foot_lock_blend,
           "end_padding": a.end_padding, "mujoco_warnings": dict(warned),
           "modes": results}  # fmt: skip
    dump_json(out, doc)
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
