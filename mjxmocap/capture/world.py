"""Ground and gravity from a static monocular camera: the floor under the feet.

The lifting models predict motion in the CAMERA frame. Physics needs a world
frame with the floor at z = 0 and gravity along -z. Without a calibration
that has it, :func:`estimate_floor` fits the floor plane to the kinematic
estimate's feet:

1. the estimate is filtered over frames (Gaussian, ``smooth_sigma``
   frames): the per-frame VAE estimate jitters in depth, which hides
   stance and tilts the fit;
2. up direction prior ``u``: the median over frames of the pelvis -> neck
   direction, over the frames where it is within ``upright_deg`` of the
   image's up (people are mostly upright); if fewer than a fifth are (a
   person lying, as at the start of a get-up), the image's up. With
   ``roll_weight`` > 0 its roll is removed (a level camera);
3. candidate floor points: per frame and foot, the foot's lowest sole
   landmark (heel or toe) along ``u``; those moving slowly
   (< ``max_contact_speed``) are stance points;
4. plane normal: the smallest-eigenvalue direction of the stance points'
   covariance plus ``prior_weight`` x (I - u u^T) plus ``roll_weight`` x
   e_x e_x^T (e_x: the camera's x axis). The ``prior_weight`` term makes
   tilting the plane away from ``u`` cost something, so a walk along one
   line (whose points fix only one tilt axis) falls back to ``u`` for the
   other; the ``roll_weight`` term holds the camera level unless many
   stance points say otherwise. With fewer stance points than
   ``prior_points`` (running, dancing: few slow feet) both terms are scaled
   by ``prior_points / points``, so a handful of points cannot tilt the
   floor far from the prior. ``robust_iters`` re-fits weight the points
   by Tukey's biweight of their distance to the plane, so a few wrong
   depths do not tilt it;
5. plane offset: the median stance-point height minus the sole landmarks'
   rest height above the floor (about 1 cm, from the skeleton).

Measured on the held-out clips with synthetic detections and a known camera
(``python -m experiments.floor_estimate``, experiments/results/floor_estimate.json):
the filter, both feet, the level-camera prior, the upright frames and the
robust fit, against the single lowest point per frame of the unfiltered
estimate; README "Floor estimate".

:func:`world_camera` turns (normal, offset) into extrinsics: world z = the
floor normal, world x = the camera's viewing direction projected on the
floor, origin on the floor under the person's first frame. The camera then
sits at height ``offset`` above the floor, pitched by ``pitch_deg``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.ndimage import gaussian_filter1d

from mjxmocap.body import kinematics as kin
from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera

IMAGE_UP = np.array([0.0, -1.0, 0.0])  # camera frame: y points down in the image
SOLE_LANDMARKS = np.array([sk.LANDMARK_ID[n] for n in ("l_heel", "r_heel", "l_toe", "r_toe")], np.int32)


def sole_rest_height(shape=sk.DEFAULT_SHAPE) -> float:
    """Mean height of the sole landmarks above the floor in the rest pose (m)."""
    p = sk.rest_positions(shape)
    g = np.tile(np.eye(3), (sk.NUM_JOINTS, 1, 1))
    lm = np.asarray(kin.landmarks_from_joints(jnp.asarray(p), jnp.asarray(g), sk.landmark_offsets(shape)))
    return float(lm[SOLE_LANDMARKS, 2].mean())


def estimate_floor(joints_cam: np.ndarray, landmarks_cam: np.ndarray, fps: float = 30.0, valid=None, *,
                   max_contact_speed: float = 0.3, prior_weight: float = 0.003, roll_weight: float = 0.03,
                   upright_deg: float = 45.0, smooth_sigma: float = 2.0, robust_iters: int = 3,
                   per_foot: bool = True, prior_points: float = 20.0, shape=sk.DEFAULT_SHAPE) -> dict:  # fmt: skip
    """Floor plane {normal [3] (camera frame, pointing up), offset (m), ...} from camera-frame joints / landmarks.

    joints_cam [T, 24, 3], landmarks_cam [T, L, 3] (e.g. the VAE mean's FK);
    ``valid`` [T] bool marks frames with a real detection (others ignored: each run of
    valid frames is filtered and differentiated on its own, so invalid frames may hold
    anything finite).
    The plane is {p : normal . p + offset = 0}; the camera centre (origin)
    is ``offset`` metres above it. The steps and the measured choices of
    each keyword: module doc.
    """
    J = np.asarray(joints_cam, np.float64)
    L = np.asarray(landmarks_cam, np.float64)
    T = J.shape[0]
    valid = np.ones(T, bool) if valid is None else np.asarray(valid, bool)
    if valid.sum() < 2:
        raise ValueError("the floor estimate needs at least 2 frames with a detected person")
    # runs of valid frames: filtered and differentiated on their own, so the frames between
    # them (a person out of view: anything, however far off) never reach the fit
    edges = np.flatnonzero(np.diff(np.r_[0, valid.astype(np.int8), 0]))
    runs = list(zip(edges[::2], edges[1::2], strict=True))
    if smooth_sigma > 0:
        J, L = J.copy(), L.copy()
        for a, b in runs:
            J[a:b] = gaussian_filter1d(J[a:b], smooth_sigma, axis=0, mode="nearest")
            L[a:b] = gaussian_filter1d(L[a:b], smooth_sigma, axis=0, mode="nearest")
    up = J[:, sk.JOINT_ID["neck"]] - J[:, 0]
    up = up[valid] / np.linalg.norm(up[valid], axis=-1, keepdims=True)
    upright = up @ IMAGE_UP > np.cos(np.radians(upright_deg))
    prior = "body"
    if upright.sum() >= max(3, 0.2 * len(up)):
        up = up[upright]
    else:  # lying, or a camera rolled far: the image's up
        up, prior = IMAGE_UP[None], "image"
    u = np.median(up, axis=0)
    if roll_weight > 0:
        u[0] = 0.0  # a level camera: no roll
    u /= np.linalg.norm(u)
    soles = L[:, SOLE_LANDMARKS]  # [T, 4, 3]: l_heel, r_heel, l_toe, r_toe
    h = soles @ u
    if per_foot:  # [T, 2, 3]: each foot's lowest sole point
        feet = np.stack([np.where((h[:, a] < h[:, b])[:, None], soles[:, a], soles[:, b])
                         for a, b in ((0, 2), (1, 3))], axis=1)  # fmt: skip
    else:  # [T, 1, 3]: the lowest sole point of the frame
        feet = soles[np.arange(T), np.argmin(h, axis=1)][:, None]
    speed = np.full(feet.shape[:2], np.inf)
    for a, b in runs:  # central differences inside each run (its first and last frames: none)
        if b - a >= 3:
            speed[a + 1 : b - 1] = np.linalg.norm(feet[a + 2 : b] - feet[a : b - 2], axis=-1) * fps / 2
    stance = valid[:, None] & (speed < max_contact_speed)
    if stance.sum() < 3:  # no slow foot (e.g. running): the lower foot of the lowest third of frames
        low = (feet @ u).min(1)
        lowest = valid & (low <= np.quantile(low[valid], 1 / 3))
        stance = np.zeros_like(stance)
        stance[np.arange(T), np.argmin(feet @ u, axis=1)] = lowest
    pts = feet[stance]
    ex = np.array([1.0, 0.0, 0.0])
    # with fewer stance points than prior_points, the prior weighs more (as that many points would)
    boost = max(1.0, float(prior_points) / max(len(pts), 1))
    prior_A = boost * (prior_weight * (np.eye(3) - np.outer(u, u)) + roll_weight * np.outer(ex, ex))
    w, n, c = np.ones(len(pts)), u, pts.mean(0)
    for it in range(1 + int(robust_iters)):
        if it:  # Tukey's biweight on the last fit's residuals, scaled by their MAD (at least 5 mm)
            r = (pts - c) @ n
            scale = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 0.005)
            w_new = np.clip(1.0 - (r / (4.685 * scale)) ** 2, 0.0, None) ** 2
            if w_new.sum() < 3:
                break
            w = w_new
        c = (w[:, None] * pts).sum(0) / w.sum()
        d = pts - c
        cov = (w[:, None] * d).T @ d / max(w.sum() - 1.0, 1.0)  # np.cov's normalisation when w = 1
        _, V = np.linalg.eigh(cov + prior_A)
        n = V[:, 0] if V[:, 0] @ u > 0 else -V[:, 0]
    # plane through the stance points, lowered by the landmarks' rest height
    offset = float(-np.median(pts[w > 0] @ n)) + sole_rest_height(shape)
    tilt = float(np.degrees(np.arccos(np.clip(n @ u, -1.0, 1.0))))
    return {"normal": n, "offset": offset, "up_prior": u, "up_prior_from": prior,
            "stance_frames": int(stance.any(1).sum()), "tilt_from_prior_deg": tilt}  # fmt: skip


def world_camera(camera: Camera, normal, offset: float, origin_cam=None) -> tuple[Camera, dict]:
    """Camera with extrinsics of a z-up world whose floor is the given plane.

    ``normal`` (unit, camera frame, up) and ``offset`` as from
    :func:`estimate_floor`. ``origin_cam``: a camera-frame point (e.g. the
    pelvis at frame 0) whose floor projection becomes the world origin.
    Returns (camera, {height_m, pitch_deg, roll_deg}).
    """
    n = np.asarray(normal, np.float64)
    n /= np.linalg.norm(n)
    o = -offset * n  # foot of the camera centre on the plane
    f = np.array([0.0, 0.0, 1.0])
    x = f - (f @ n) * n
    if np.linalg.norm(x) < 1e-6:  # looking straight down: use the image's up
        x = np.array([0.0, -1.0, 0.0]) - (np.array([0.0, -1.0, 0.0]) @ n) * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    M = np.stack([x, y, n], axis=1)  # columns: world axes in camera coordinates
    t = o
    if origin_cam is not None:
        pw = M.T @ (np.asarray(origin_cam, np.float64) - o)
        t = o + M @ np.array([pw[0], pw[1], 0.0])
    cam = camera.replace(R=jnp.asarray(M, jnp.float32), t=jnp.asarray(t, jnp.float32))
    # camera y points down in the image; pitch > 0 = looking down
    pitch = float(np.degrees(np.arcsin(np.clip(-(f @ n), -1.0, 1.0))))
    roll = float(np.degrees(np.arctan2(n[0], -n[1])))
    return cam, {"height_m": float(offset), "pitch_deg": pitch, "roll_deg": roll}


def fitted_camera(camera: Camera, joints_cam: np.ndarray, landmarks_cam: np.ndarray, fps: float = 30.0, valid=None,
                  **floor_kw) -> tuple[Camera, dict, dict]:  # fmt: skip
    """``camera`` (intrinsics kept) with the extrinsics of the floor fitted to the estimate's feet.

    :func:`estimate_floor` (keywords ``floor_kw``) then :func:`world_camera` with the world
    origin under the first frame's pelvis: what ``mjxmocap.infer`` does without calibration
    extrinsics and ``mjxmocap.evaluate --world estimated`` measures. Returns (camera, info:
    height / pitch / roll, the source, stance frames and where the up prior came from ("body":
    pelvis -> neck of the upright frames, "image": nobody upright), the fit itself).
    """
    fit = estimate_floor(joints_cam, landmarks_cam, fps, valid=valid, **floor_kw)
    cam, info = world_camera(camera, fit["normal"], fit["offset"], origin_cam=np.asarray(joints_cam)[0, 0])
    info.update(source="estimated from the feet", stance_frames=fit["stance_frames"], up_prior=fit["up_prior_from"])
    return cam, info, fit
