"""The input video with the physics skeleton projected on it and the 2D detections, as mp4.

Per output frame: bones (``skeleton.PARENTS``) of the simulated body projected
with the capture's camera, green where physics tracking held (``success``) and
red where it failed; the detected 2D landmarks as yellow dots whose opacity is
the detector's confidence. A two-line legend sits at the top-left. On frames
between the capture's segments (``observed`` False: the person was not seen
and the output holds a pose) no body is drawn and the legend says so.
"""

from __future__ import annotations

import cv2
import jax
import numpy as np
from tqdm import tqdm

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import pinhole
from mjxmocap.export import _checks, _video

# BGR colours.
OK_BGR = (40, 220, 40)
FAIL_BGR = (40, 40, 235)
DOT_BGR = (0, 230, 255)
LEGEND = ("physics body: green = tracked, red = failed", "dots: 2D detections, opacity = confidence")
UNSEEN = "person not detected here: no capture (the output holds the last pose)"


def project_joints(camera: pinhole.Camera, joints_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels [T, J, 2] and depths [T, J] of world joints [T, J, 3].

    ``camera`` is one static camera (scalar fields) or one per frame (fields
    with a leading T axis).
    """
    j = np.asarray(joints_world, np.float32)
    if np.ndim(camera.fx) == 0:
        pix, depth = pinhole.project(camera, j)
    elif np.shape(camera.fx) == (j.shape[0],):
        pix, depth = jax.vmap(pinhole.project)(camera, j)
    else:
        raise ValueError(f"camera fields must be scalars or [T={j.shape[0]}], got fx of shape {np.shape(camera.fx)}")
    return np.asarray(pix, np.float64), np.asarray(depth, np.float64)


def _pt(p: np.ndarray, limit: float) -> tuple[int, int]:
    q = np.clip(np.round(p), -limit, limit)
    return int(q[0]), int(q[1])


def draw_overlay_frame(
    frame_bgr: np.ndarray,
    pixels: np.ndarray,
    depth: np.ndarray,
    ok: bool,
    kp2d: np.ndarray,
    conf: np.ndarray,
    legend: bool = True,
    observed: bool = True,
) -> np.ndarray:
    """A new BGR frame: skeleton ``pixels`` [24, 2] (bones with both ends in front of the camera) and dots.

    ``kp2d`` [L, 2] / ``conf`` [L]: a dot is skipped where either is not finite
    or conf <= 0; opacity = clip(conf, 0, 1). ``observed`` False: no skeleton, and
    the legend says that the person was not seen.
    """
    h, w = frame_bgr.shape[:2]
    out = frame_bgr.copy()
    thick = max(2, round(min(h, w) / 240))
    limit = 8.0 * max(h, w)  # keeps cv2's integer coordinates in range for points near the camera plane
    colour = OK_BGR if ok else FAIL_BGR
    for j in range(1, sk.NUM_JOINTS if observed else 0):
        p = int(sk.PARENTS[j])
        if depth[j] > 0 and depth[p] > 0:
            cv2.line(out, _pt(pixels[p], limit), _pt(pixels[j], limit), colour, thick, cv2.LINE_AA)
    for j in range(sk.NUM_JOINTS if observed else 0):
        if depth[j] > 0:
            cv2.circle(out, _pt(pixels[j], limit), thick + 1, colour, -1, cv2.LINE_AA)

    valid = np.all(np.isfinite(kp2d), axis=-1) & np.isfinite(conf) & (conf > 0)
    if np.any(valid):
        r = max(3, round(min(h, w) / 160))
        pts = np.clip(kp2d[valid], -limit, limit)
        x0, y0 = np.maximum(np.floor(pts.min(0)).astype(int) - r - 1, 0)
        x1, y1 = np.minimum(np.ceil(pts.max(0)).astype(int) + r + 2, [w, h])
        if x1 > x0 and y1 > y0:
            alpha = np.zeros((y1 - y0, x1 - x0), np.uint8)
            for (u, v), c in zip(pts, np.clip(conf[valid], 0.0, 1.0), strict=True):
                cv2.circle(alpha, (int(round(u)) - x0, int(round(v)) - y0), r, int(round(255 * c)), -1, cv2.LINE_AA)
            a = alpha[..., None].astype(np.float32) / 255.0
            roi = out[y0:y1, x0:x1].astype(np.float32)
            out[y0:y1, x0:x1] = np.round(roi * (1 - a) + np.array(DOT_BGR, np.float32) * a).astype(np.uint8)
    if legend:
        _video.put_label(out, LEGEND if observed else (*LEGEND, UNSEEN))
    return out


def _frame_indices(frame_indices, t: int) -> np.ndarray:
    if frame_indices is None:
        return np.arange(t)
    idx = np.asarray(frame_indices)
    if idx.shape != (t,) or idx.dtype.kind not in "iu":
        raise ValueError(f"frame_indices must be [T={t}] integers, got {idx.dtype} array of shape {idx.shape}")
    if t and (idx[0] < 0 or np.any(np.diff(idx) <= 0)):
        raise ValueError("frame_indices must be non-negative and strictly increasing")
    return idx


def write_overlay(
    video_path,
    out_path,
    joints_world,
    camera: pinhole.Camera,
    kp2d,
    conf,
    success=None,
    frame_indices=None,
    progress: bool = True,
    observed=None,
) -> str:
    """Write the overlay video; returns the fourcc used ('avc1' or 'mp4v', see ``_video``).

    Args:
      video_path: the input video.
      out_path: the mp4 to write.
      joints_world: [T, 24, 3] world joint positions (physics result).
      camera: world -> camera, OpenCV convention; its image size must be the video's.
      kp2d: [T, 23, 2] detected landmarks, px (NaN where missing); conf: [T, 23].
      success: [T] bool, or None for all frames tracked.
      frame_indices: [T] video frame of each row (strictly increasing), default
        0..T-1. The output has one frame per row, at the video's rate divided by
        the median step, so it plays in real time.
      progress: show a tqdm bar.
      observed: [T] bool, the person was seen (default: every row); no body is
        drawn on the other rows.
    """
    joints = _checks.frames_array("joints_world", joints_world, (sk.NUM_JOINTS, 3))
    t = joints.shape[0]
    kp = np.asarray(kp2d, np.float64)
    cf = np.asarray(conf, np.float64)
    if kp.shape != (t, sk.NUM_LANDMARKS, 2) or cf.shape != (t, sk.NUM_LANDMARKS):
        raise ValueError(f"kp2d / conf must be [T={t}, {sk.NUM_LANDMARKS}, 2] / [T, {sk.NUM_LANDMARKS}], "
                         f"got {kp.shape} / {cf.shape}")  # fmt: skip
    ok = np.ones(t, bool) if success is None else _checks.bool_frames("success", success, (), t)
    seen = np.ones(t, bool) if observed is None else _checks.bool_frames("observed", observed, (), t)
    idx = _frame_indices(frame_indices, t)

    fps, count, width, height = _video.video_info(video_path)
    cam_w, cam_h = (int(round(float(np.ravel(v)[0]))) for v in (camera.width, camera.height))
    if (cam_w, cam_h) != (width, height):
        raise ValueError(f"camera is {cam_w}x{cam_h} px but {video_path} is {width}x{height}")
    if fps <= 0:
        raise ValueError(f"{video_path}: the video reports no frame rate")
    if t and count > 0 and idx[-1] >= count:
        raise ValueError(f"{video_path} has {count} frames; rows need frame {idx[-1]}")
    step = float(np.median(np.diff(idx))) if t > 1 else 1.0

    pixels, depth = project_joints(camera, joints)
    cap = cv2.VideoCapture(str(video_path))
    writer, fourcc = _video.open_writer(out_path, fps / step, width, height)
    try:
        current = -1  # index of the last frame read
        for i in tqdm(range(t), desc="overlay", unit="frame", disable=not progress):
            while current < idx[i] - 1:
                if not cap.grab():
                    raise ValueError(f"{video_path}: video ended at frame {current + 1}, rows need {idx[i]}")
                current += 1
            got, frame = cap.read()
            if not got:
                raise ValueError(f"{video_path}: cannot read frame {idx[i]}")
            current += 1
            writer.write(draw_overlay_frame(frame, pixels[i], depth[i], bool(ok[i]), kp[i], cf[i],
                                            observed=bool(seen[i])))
    finally:
        cap.release()
        writer.release()
    return fourcc


__all__ = ["write_overlay", "draw_overlay_frame", "project_joints"]
