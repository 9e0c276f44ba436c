"""Physically plausible 3D motion from one video.

    python -m mjxmocap.infer --video clip.mp4 [--out DIR] [--calib calib.toml | --focal PX]
        [--person-box x0,y0,x1,y1] [--start-frame N] [--max-frames N] [--mode full]
        [--steps 5] [--physics-steps 2] [--seed 0] [--no-render] [--no-overlay]

Stages (each prints its time): decode + 2D pose (MediaPipe, offline, one
followed person; frames without a detection are interpolated and flagged;
where the person is lost for longer than 0.5 s the clip is split, each
segment is captured on its own and the frames between hold the last pose,
flagged ``observed`` = False), resampling to the models' 30 fps, camera intrinsics (``--calib`` TOML of
Pose2Sim / Sports2D / anipose, ``--focal`` in pixels, or a 55 deg horizontal
field of view), the floor and camera height / pitch from the kinematic
estimate's feet (``capture.world``; ``--calib-extrinsics`` uses the
calibration's instead, which must then have z up and the floor at z = 0),
the compiled physics-guided capture (``capture.pipeline``: one XLA program
over all windows), optionally easing each reset jump out (``--ease-resets``,
``capture.ease``) and holding planted feet still (``--foot-lock``,
``capture.footlock``), resampling back to the video's frame rate, and the
outputs in ``--out``:

- ``motion.npz``: joint rotations (AMASS/SMPL-style ``poses``, ``trans``,
  ``mocap_framerate``), 3D joints, per-frame success, contacts,
  ``observed`` (the person detected), ``eased`` (not simulated) and
  ``foot_locked`` (per foot, held still: not simulated);
- ``motion.bvh``: Blender-ready (Y up, metres; tick "Update Scene FPS");
- ``qpos.npy``: MuJoCo qpos of the humanoid (``mjxmocap.body.humanoid``);
- ``overlay.mp4``: the video with the projected physics skeleton and the 2D;
- ``render.mp4``: the simulated humanoid on the floor from the side;
- ``plots.png``: foot heights / contacts, joint speeds, success over time;
- ``summary.json``: timings per stage, the segments, success rate,
  penetration, sliding, floating (over the observed frames), camera
  estimate, warnings; ``detections.npz``: the 2D (reused by a re-run with
  ``--reuse-detections``).

Exit codes: 0 done, 2 bad input (missing / unreadable video, bad calib,
bad arguments), 3 no usable person (none found, or too few frames).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

MIN_FRAMES = 15  # 0.5 s at 30 fps
# below this share of detected frames with every landmark in the image, warn: with 10 % of the
# landmarks out of frame the lifting's held-out PA-MPJPE was 55.5 mm, not 40.8 (lifting_camera_aim.json)
WHOLE_BODY_WARN = 0.9
# below this many frames with a foot at rest, warn that the fitted floor may be tilted: on the held-out
# 10-s clips such fits were tilted 10.3 degrees on average and the floor under the person was 38 mm off
# (median), against 1.9 degrees and 19 mm with more (9 of 24 fits: the jog, the dance, the get-up, the
# zombie walk; floor_estimate.json of 2026-12-19)
FLOOR_STANCE_WARN = 20
# summary.json and the log suggest --foot-lock above this foot sliding (mm per frame, export.motion_quality):
# with the shipped policy make demo's feet slide 27 mm per frame, 17 with --foot-lock (README, "Getting a good capture")
SLIDE_HINT_MM = 10.0
# a clip this many windows (of 32 frames) shorter than the video promised reuses the
# program compiled beside the detection, padded: on the 2-core CPU a window costs ~0.3 s
# to capture and a compile ~25 s
EARLY_SLACK_WINDOWS = 8
# 2D detection in chunks at once (``video.detect.detect_video(workers=)``): each worker process
# holds a MediaPipe (peak 0.35 GB at 1768x994: experiments/results/bench_detect.json); clips
# shorter than two chunks stay one pass
MAX_DETECT_WORKERS = 8


class InputError(ValueError):
    """A user mistake: printed as one line, exit code 2."""


@contextlib.contextmanager
def stage(name: str, timings: dict, log=print):
    t = time.time()
    log(f"[{name}] ...", flush=True)
    yield
    timings[name] = round(time.time() - t, 3)
    log(f"[{name}] {timings[name]:.1f} s", flush=True)


def _parse_box(s: str | None):
    if not s:
        return None
    try:
        box = tuple(float(v) for v in s.split(","))
    except ValueError:
        raise InputError(f"--person-box must be x0,y0,x1,y1 in pixels, got {s!r}") from None
    if len(box) != 4 or box[2] <= box[0] or box[3] <= box[1]:
        raise InputError(f"--person-box must be x0,y0,x1,y1 with x1 > x0 and y1 > y0, got {s!r}")
    return box


def _prepare_out(out: str) -> None:
    """Create ``--out`` (and its parents) and check it takes files, before any long stage."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--out {out!r} is a file, not a directory")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {out!r} cannot be created ({e.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"--out {out!r} is not writable")


def intrinsics(args, width: int, height: int):
    """The full image's camera (intrinsics; extrinsics identity) and a description."""
    from mjxmocap.camera import camera_from_fov, load_calib_toml, make_camera

    if args.calib:
        if not os.path.exists(args.calib):
            raise InputError(f"--calib {args.calib!r} does not exist")
        try:
            cams = load_calib_toml(args.calib)
        except (ValueError, OSError) as e:
            raise InputError(str(e)) from None
        cam = cams[0]
        w, h = int(cam.width), int(cam.height)
        if (w, h) != (width, height):
            raise InputError(f"--calib camera size {w}x{h} does not match the video's {width}x{height}")
        if args.calib_extrinsics:
            return cam, f"calib {args.calib} (intrinsics and extrinsics)"
        import jax.numpy as jnp

        return cam.replace(R=jnp.eye(3), t=jnp.zeros(3)), f"calib {args.calib} (intrinsics)"
    if args.focal:
        if args.focal <= 0:
            raise InputError("--focal must be > 0 (pixels)")
        return make_camera(args.focal, args.focal, width / 2, height / 2, width, height), f"--focal {args.focal} px"
    return camera_from_fov(width, height), "default guess: 55 deg horizontal field of view"


def run(args, log=print) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mjxmocap import export
    from mjxmocap.body import humanoid as hu
    from mjxmocap.body import rotations as rot
    from mjxmocap.capture import pipeline as P
    from mjxmocap.capture import post, world
    from mjxmocap.physics import cphysics
    from mjxmocap.video import detect as vdet
    from mjxmocap.video import io as vio
    from mjxmocap.vision import features as feat

    timings: dict = {}
    warnings: list[str] = []  # also in summary.json
    _prepare_out(args.out)
    if not args.no_compile_cache:
        log(f"compile cache: {P.enable_compile_cache()}")
    info = vio.read_video_info(args.video)
    log(f"video {args.video}: {info.width}x{info.height}, {info.fps:.2f} fps, {info.num_frames} frames")
    cam0, cam_desc = intrinsics(args, info.width, info.height)  # bad calib fails before the long stages
    person_box = _parse_box(args.person_box)

    with stage("load models", timings, log):
        paths = P.default_model_paths()
        for k in ("vae", "denoiser", "policy"):
            if getattr(args, k):
                paths[k] = getattr(args, k)
        try:
            models, params = P.load_models(paths["vae"], paths["denoiser"], paths["policy"])
        except (ValueError, KeyError, TypeError, OSError) as e:  # a wrong or damaged --vae / --denoiser / --policy
            raise InputError(f"cannot load the models: {e}") from None
    cfg = P.default_config().copy_and_resolve_references()
    cfg.mode, cfg.num_steps, cfg.physics_steps = args.mode, args.steps, args.physics_steps
    cfg.hypotheses, cfg.physics = args.hypotheses, args.physics
    if args.smooth is not None:
        cfg.smooth_sigma = args.smooth
    if args.depth_smooth is not None:
        cfg.depth_sigma = args.depth_smooth
    if args.reset_distance is not None:
        cfg.fail_distance = args.reset_distance
    cfg.blend_seams = not args.no_blend_seams
    if args.ease_resets is not None:
        cfg.ease_frames = args.ease_resets
    if args.ease_side is not None:
        cfg.ease_side = args.ease_side
    if args.foot_lock:
        cfg.foot_lock = True
    if args.foot_lock_blend is not None:
        cfg.foot_lock_blend = args.foot_lock_blend
    W, S = models.window, int(cfg.stride)
    capture_fn = P.make_capture(models, cfg)
    joints_fn = P.make_kinematic_joints(models)
    use_extrinsics = bool(args.calib and args.calib_extrinsics)

    def capture_inputs(kpw, cfw, cam):
        """kpw [B, NW, W, L, 2], cfw [B, NW, W, L]: one clip per segment, one camera for all."""
        camb = jax.tree.map(lambda a: jnp.broadcast_to(jnp.asarray(a), (kpw.shape[0], *jnp.shape(a))), cam)
        return (params, jax.random.PRNGKey(args.seed), jnp.asarray(kpw), jnp.asarray(cfw), camb)

    def floor_inputs(kpw, cfw):
        """Every segment's windows in one run of the VAE mean: [B * NW, W, ...]."""
        flat = lambda a: jnp.asarray(a).reshape(-1, *a.shape[2:])  # noqa: E731
        return (params["vae"], flat(kpw), flat(cfw), cam0)

    # XLA compiles on one core and MediaPipe detects on one: the programs for
    # the clip length the video promises compile beside the detection. A
    # person seen in only part of the video gives a shorter clip: up to
    # EARLY_SLACK_WINDOWS fewer windows, it is padded to the early programs'
    # count (padding windows come after the clip's: its frames are the same);
    # fewer still, the programs compile again after detection.
    early, nw_early = {}, None
    n_video = info.num_frames - args.start_frame
    if args.max_frames is not None:
        n_video = min(n_video, args.max_frames)
    t30 = len(vio.resample_indices(n_video, info.fps, vio.MODEL_FPS)[0]) if n_video >= 1 else 0
    if t30 >= MIN_FRAMES:
        nw_early = P.padded_windows(t30, W, S)
        kpw0 = np.zeros((1, nw_early, W, feat.NUM_LANDMARKS, 2), np.float32)
        cfw0 = np.zeros((1, nw_early, W, feat.NUM_LANDMARKS), np.float32)
        early["capture"] = P.compile_async(capture_fn, *P.abstract(capture_inputs(kpw0, cfw0, cam0)))
        if not use_extrinsics:
            early["joints"] = P.compile_async(joints_fn, *P.abstract(floor_inputs(kpw0, cfw0)))
        log(f"  compiling the capture for {nw_early} windows beside the detection")

    def compiled(name, fn, inputs, nw, segments):
        """The early program if it was built for ``nw`` windows of one segment, else a compile now."""
        if name in early and nw == nw_early and segments == 1:
            exe = early[name].result()
            if name == "capture":
                timings["compile capture (beside detection)"] = round(early[name].wall_s, 3)
            return exe
        return jax.jit(fn).lower(*inputs).compile()

    with stage("detect 2D", timings, log):
        cache = os.path.join(args.out, "detections.npz")
        if args.reuse_detections and os.path.exists(cache):
            det = vdet.load_detections(cache)
            log(f"  reused {cache}")
        else:
            workers = args.detect_workers or min(os.cpu_count() or 1, MAX_DETECT_WORKERS)
            det = vdet.detect_video(args.video, max_frames=args.max_frames, start_frame=args.start_frame,
                                    person_box=person_box, progress=not args.quiet, workers=workers)  # fmt: skip
            vdet.save_detections(cache, det)
        det = vdet.trim(det)
        n_det = int(det.detected.sum())
        log(f"  person in {n_det} of {det.num_frames} frames (after trimming to the detected span)")
        whole_body = float(det.in_image().all(-1)[det.detected].mean()) if n_det else 0.0
        if whole_body < WHOLE_BODY_WARN:
            warnings.append(f"part of the body is outside the image in {100 * (1 - whole_body):.0f} % of the "
                            "detected frames")
            log(f"  warning: part of the body is outside the image in {100 * (1 - whole_body):.0f} % of the "
                "detected frames; the 3D estimate is weaker there (README: 'Getting a good capture')")
    det30 = vdet.resample_detections(det, vio.MODEL_FPS)
    if det30.num_frames < MIN_FRAMES:
        raise vdet.NoPersonError(f"only {det30.num_frames} frames with the person (at 30 fps); need {MIN_FRAMES}")
    log(f"  camera: {cam_desc}")
    kp2d, conf = np.asarray(det30.kp2d, np.float32), np.asarray(det30.conf, np.float32)
    T = kp2d.shape[0]
    # stretches where the person is not seen for longer than fill_missing bridges split the clip:
    # each segment is captured on its own (a clip of the batch), the frames between hold a pose
    segs = P.observed_segments(vdet.observed(det30, max_gap_s=vdet.default_config().max_gap_s), MIN_FRAMES)
    if not segs:
        raise vdet.NoPersonError(f"no stretch of {MIN_FRAMES} frames (at 30 fps) with the person detected")
    if segs != [(0, T)]:
        unseen = T - sum(b - a for a, b in segs)
        log(f"  {len(segs)} segment(s) with the person detected, {unseen} frames ({unseen / vio.MODEL_FPS:.1f} s) "
            "without: each segment is captured on its own; the frames between hold the last pose "
            "(motion.npz 'observed' is False there)")
    nw = P.padded_windows(max(b - a for a, b in segs), W, S)
    if len(segs) == 1 and nw_early is not None and nw <= nw_early <= nw + EARLY_SLACK_WINDOWS:
        nw = nw_early
    elif nw_early is not None:
        log(f"  {len(segs)} x {nw} windows, not 1 x {nw_early}: compiling again")
    kpw, cfw = P.segment_batch(kp2d, conf, segs, W, S, nw)

    with stage("floor and camera", timings, log):
        if use_extrinsics:
            cam, cam_info = cam0, {"source": "calibration extrinsics"}
        else:
            fi = floor_inputs(kpw, cfw)
            JL = compiled("joints", joints_fn, fi, nw, len(segs))(*fi)
            JL, seen = P.unsegment({k: np.asarray(a).reshape(len(segs), nw, *a.shape[1:])
                                    for k, a in zip("JL", JL, strict=True)}, segs, T, S)  # fmt: skip
            J, L = JL["J"], JL["L"]
            valid = seen & (np.asarray(det30.detected) | (conf.max(-1) > 0.3))
            cam, cam_info, _ = world.fitted_camera(cam0, J, L, vio.MODEL_FPS, valid=valid)
            if cam_info["stance_frames"] < FLOOR_STANCE_WARN:
                warnings.append(f"the floor was fitted to only {cam_info['stance_frames']} frames with a foot at "
                                "rest: it may be tilted (README: 'Getting a good capture')")
                log(f"  warning: {warnings[-1]}; with a calibration, --calib-extrinsics takes its floor")
        log("  " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in cam_info.items()))

    inputs = capture_inputs(kpw, cfw, cam)
    with stage("compile capture", timings, log):
        exe = compiled("capture", capture_fn, inputs, nw, len(segs))
    with stage("capture (physics-guided diffusion)", timings, log):
        # MuJoCo's own warnings (a humanoid that diverges) are counted, not printed one per env and
        # step, nor logged to MUJOCO_LOG.TXT in the user's folder; summary.json keeps the count
        with cphysics.collect_warnings() as warned:
            out = jax.block_until_ready(exe(*inputs))
        n_win = sum(P.num_windows(b - a, W, S) for a, b in segs)
        log(f"  {n_win} windows (padded to {kpw.shape[0]} x {kpw.shape[1]}) of {W} frames, mode {cfg.mode}, "
            f"T = {cfg.num_steps}, s = {cfg.physics_steps}, hypotheses {cfg.hypotheses}, "
            f"physics {P.resolve_physics(cfg.physics)}")
    if warned:
        warnings.append(cphysics.warnings_line(warned))
        log(f"  warning: {warnings[-1]}")
    o, seen30 = P.unsegment({k: np.asarray(v) for k, v in out.items()}, segs, T, S)
    eased30 = np.zeros(T, bool)
    ease, lock = post.make_stages(models.spec, cfg)  # each compiles when it first runs, in its stage
    if ease is not None:
        with stage("ease reset jumps", timings, log):
            o, eased30, n_jumps = ease(o, seen30)
            log(f"  {n_jumps} resets eased over {int(cfg.ease_frames)} frames {cfg.ease_side} each: "
                f"{100 * eased30[seen30].mean():.1f} % of the frames are eased, not simulated")  # fmt: skip
    locked30, lock_left = np.zeros((T, 2), bool), None
    if lock is not None:
        with stage("lock planted feet", timings, log):
            o, locked30, lock_left = lock(o, seen30)
            log(f"  {100 * locked30.any(-1)[seen30].mean():.1f} % of the frames have a foot locked (not simulated "
                f"there); left over where the legs could not reach: mean {lock_left['mean_mm']:.1f} mm, "
                f"max {lock_left['max_mm']:.0f} mm")  # fmt: skip

    with stage("resample to video fps", timings, log):
        spec = models.spec
        t_src = np.asarray(det30.frame_time) - det30.frame_time[0]
        t_dst = np.asarray(det.frame_time) - det.frame_time[0]
        i1 = np.clip(np.searchsorted(t_src, t_dst, side="right"), 1, T - 1)
        i0 = i1 - 1
        w = np.clip((t_dst - t_src[i0]) / np.maximum(t_src[i1] - t_src[i0], 1e-9), 0.0, 1.0)
        lerp = lambda a: a[i0] + (a[i1] - a[i0]) * w.reshape(-1, *([1] * (a.ndim - 1)))  # noqa: E731
        near = lambda a: a[np.where(w < 0.5, i0, i1)]  # noqa: E731
        # jitted: op-by-op these took 7 s on a 2-core CPU, mostly compiling each op
        to_pose = jax.jit(lambda q: (lambda rm, t: (rot.matrix_to_rot6d(rm), t))(*hu.pose_from_qpos(spec, q)))
        to_qpos = jax.jit(lambda r6, t: (lambda rm: (rm, hu.qpos_from_pose(spec, rm, t)))(rot.rot6d_to_matrix(r6)))
        r6_30, root30 = (np.asarray(a) for a in to_pose(jnp.asarray(o["qpos"])))
        root = lerp(root30)
        rotmats, qpos = (np.asarray(a) for a in to_qpos(jnp.asarray(lerp(r6_30)), jnp.asarray(root)))
        joints = lerp(o["joints"])
        success, contacts = near(o["success"]).astype(bool), near(o["contacts"]).astype(bool)
        seen = near(seen30)
        eased = near(eased30)
        foot_locked = near(locked30)
        frames = np.rint(np.asarray(det.frame_time) * info.fps).astype(int)

    fps = float(info.fps)
    shape = np.asarray(spec.shape)
    with stage("write motion", timings, log):
        export.write_motion_npz(os.path.join(args.out, "motion.npz"), rotmats, root, joints, shape, fps,
                                success=success, contacts=contacts, observed=seen, eased=eased,
                                foot_locked=foot_locked)  # fmt: skip
        export.write_bvh(os.path.join(args.out, "motion.bvh"), rotmats, root, shape, fps)
        export.write_qpos(os.path.join(args.out, "qpos.npy"), qpos)
        export.plot_summary(os.path.join(args.out, "plots.png"), joints, fps, contacts, success, shape=shape,
                            observed=seen, foot_locked=foot_locked if bool(cfg.foot_lock) else None)  # fmt: skip
    if not args.no_overlay:
        with stage("overlay video", timings, log):
            export.write_overlay(args.video, os.path.join(args.out, "overlay.mp4"), joints, cam,
                                 np.asarray(det.kp2d), np.asarray(det.conf), success=success,
                                 frame_indices=frames, progress=not args.quiet, observed=seen)  # fmt: skip
    render_backend = None
    if not args.no_render:
        with stage("render side view", timings, log):
            render_backend = export.render_side_view(os.path.join(args.out, "render.mp4"), qpos, fps, spec=spec,
                                                     progress=not args.quiet, observed=seen)  # fmt: skip

    quality = export.motion_quality(joints, fps, contacts, shape=shape, success=success, observed=seen)
    if not bool(cfg.foot_lock) and quality["foot_sliding_mm"] > SLIDE_HINT_MM:
        warnings.append(f"planted feet slide {quality['foot_sliding_mm']:.0f} mm per frame in the simulation; "
                        "--foot-lock holds them still after the capture (those frames are then kinematic)")
        log(f"  warning: {warnings[-1]} (README: 'Getting a good capture')")
    # the segments in video frames: [first, last] of each run of seen rows
    segments = [{"first_frame": int(frames[a]), "last_frame": int(frames[b - 1]), "frames": int(b - a)}
                for a, b in P.observed_segments(seen)]  # fmt: skip
    summary = {
        "video": os.path.abspath(args.video), "frames": int(len(frames)), "fps": fps,
        "first_frame": int(frames[0]), "last_frame": int(frames[-1]),
        "detected_share": float(np.mean(det.detected)), "whole_body_in_image_share": whole_body,
        "success_rate": float(np.mean(success[seen])),
        "eased_share": float(np.mean(eased[seen])),
        "foot_locked_share": float(np.mean(foot_locked.any(-1)[seen])),
        **({"foot_lock_left_mm": lock_left} if lock_left is not None else {}),
        "observed_share": float(np.mean(seen)), "segments": segments,
        "quality": quality, "camera": {"intrinsics": cam_desc, **cam_info},
        "capture": {**cfg.to_dict(), "physics_engine": P.resolve_physics(cfg.physics), "windows": int(kpw.shape[1]),
                    "clips": len(segs),  # one per segment, each of "windows" windows
                    "window": W,
                    "kept_hypothesis": np.asarray(out["hypothesis"]).reshape(-1).tolist()},
        "weights": {k: os.path.relpath(v) for k, v in models.paths.items()},
        "render_backend": render_backend, "timings_s": timings,
        "machine": {"host": platform.node(), "device": str(jax.devices()[0]), "cpus": os.cpu_count()},
        "helper_forces": "none", "warnings": warnings,
    }  # fmt: skip
    export.write_summary(os.path.join(args.out, "summary.json"), summary)
    log(f"success {100 * summary['success_rate']:.1f}% of frames; outputs in {args.out}")
    return summary


def build_parser() -> argparse.ArgumentParser:
    from mjxmocap.config import CAPTURE_PHYSICS, EASE_SIDES
    ap = argparse.ArgumentParser(prog="python -m mjxmocap.infer", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--video", required=True, help="input video (anything OpenCV decodes)")
    ap.add_argument("--out", default="capture_out", help="output folder")
    ap.add_argument("--calib", help="Pose2Sim / Sports2D / anipose calibration TOML (first camera)")
    ap.add_argument("--calib-extrinsics", action="store_true", help="trust the calib's world frame (z up, floor z=0)")
    ap.add_argument("--focal", type=float, help="focal length in pixels (no --calib)")
    ap.add_argument("--person-box", help="x0,y0,x1,y1 px around the person to follow (first detected frame)")
    ap.add_argument("--start-frame", type=int, default=0)
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--mode", default="full", choices=["full", "no_grad", "denoise", "vae"])
    ap.add_argument("--steps", type=int, default=5, help="reverse-diffusion steps T")
    ap.add_argument("--physics-steps", type=int, default=2, help="steps with physics s (< T)")
    ap.add_argument("--hypotheses", type=int, default=1,
                    help="captures per window, the one that tracks and reprojects best is kept (cost ~x H)")
    ap.add_argument("--smooth", type=float, default=None,
                    help="Gaussian sigma (frames) of the filter on each estimate before tracking "
                         "(0 = off; default: the capture config's smooth_sigma)")
    ap.add_argument("--depth-smooth", type=float, default=None,
                    help="Gaussian sigma (frames) on the estimate's distance from the camera alone, after --smooth "
                         "(0 = off; default: the capture config's depth_sigma)")
    ap.add_argument("--reset-distance", type=float, default=None,
                    help="m, mean body distance to the estimate at which a frame fails and the humanoid is "
                         "re-initialised there (default: the capture config's fail_distance)")
    ap.add_argument("--no-blend-seams", action="store_true",
                    help="do not cross-fade each window's estimate from the previous window's over the frames "
                         "they share (the reference then jumps where a window starts)")
    ap.add_argument("--ease-resets", type=int, default=None, metavar="FRAMES",
                    help="fade each reset jump out over this many frames after it (capture.ease; the eased "
                         "frames are then no longer simulated; 0 = the simulated motion as it is; default: the "
                         "capture config's ease_frames)")
    ap.add_argument("--foot-lock", action="store_true",
                    help="hold planted feet still after the capture, for animation: the legs are solved so that "
                         "each stance's heel and toe stay put (capture.footlock; those frames are then not "
                         "simulated, flagged foot_locked in motion.npz)")
    ap.add_argument("--foot-lock-blend", type=int, default=None, metavar="FRAMES",
                    help="with --foot-lock: frames over which each lock fades in and out (default: the capture "
                         "config's foot_lock_blend, 3)")
    ap.add_argument("--ease-side", default=None, choices=EASE_SIDES,
                    help="with --ease-resets: the frames before each jump carry the fading offset, led into "
                         "the reset, or those after it (default: the capture config's ease_side, before)")
    ap.add_argument("--physics", default="auto", choices=CAPTURE_PHYSICS,
                    help="simulator of the humanoid: auto (MuJoCo C on a CPU, MJX on a GPU), mjx, or mujoco_c "
                         "(CPU only); the same model and policy either way")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vae", help="VAE weights (default: assets/weights.json)")
    ap.add_argument("--denoiser", help="denoiser weights")
    ap.add_argument("--policy", help="tracking policy weights")
    ap.add_argument("--reuse-detections", action="store_true", help="reuse OUT/detections.npz if present")
    from mjxmocap.video.detect import CHUNK_MIN_FRAMES

    ap.add_argument("--detect-workers", type=int, default=None,
                    help="processes that detect the 2D pose at once, each over its own chunk of at least "
                         f"{CHUNK_MIN_FRAMES} frames (default: the CPU count, at most {MAX_DETECT_WORKERS}; "
                         "1: one pass)")  # fmt: skip
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--no-overlay", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    ap.add_argument("--no-compile-cache", action="store_true", help="do not read / write the XLA compile cache")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from mjxmocap.video.detect import NoPersonError
    from mjxmocap.video.io import VideoError

    try:
        if args.start_frame < 0:
            raise InputError(f"--start-frame must be >= 0, got {args.start_frame}")
        if args.max_frames is not None and args.max_frames < 1:
            raise InputError("--max-frames must be >= 1")
        if args.detect_workers is not None and args.detect_workers < 1:
            raise InputError(f"--detect-workers must be >= 1, got {args.detect_workers}")
        if args.hypotheses < 1:
            raise InputError(f"--hypotheses must be >= 1, got {args.hypotheses}")
        if args.smooth is not None and args.smooth < 0:
            raise InputError(f"--smooth must be >= 0, got {args.smooth}")
        if args.depth_smooth is not None and args.depth_smooth < 0:
            raise InputError(f"--depth-smooth must be >= 0, got {args.depth_smooth}")
        if args.foot_lock_blend is not None and args.foot_lock_blend < 0:
            raise InputError(f"--foot-lock-blend must be >= 0 (frames), got {args.foot_lock_blend}")
        if args.ease_resets is not None and args.ease_resets < 0:
            raise InputError(f"--ease-resets must be >= 0 (frames), got {args.ease_resets}")
        if args.reset_distance is not None and not args.reset_distance > 0:
            raise InputError(f"--reset-distance must be > 0 (metres), got {args.reset_distance}")
        if not 0 <= args.physics_steps < args.steps:
            raise InputError(f"--physics-steps must be in [0, --steps), got {args.physics_steps} with {args.steps}")
        from mjxmocap.capture import pipeline as P

        try:
            P.resolve_physics(args.physics)
        except ValueError as e:
            raise InputError(f"--physics: {e}") from None
        run(args)
    except NoPersonError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except (InputError, VideoError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
