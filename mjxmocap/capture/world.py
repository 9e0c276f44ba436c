"""Ground and gravity from a static monocular camera: the floor under the feet.

The lifting models predict motion in the CAMERA frame. Physics needs a world
frame with the floor at z = 0 and gravity along -z. Without a calibration
that has it, :func:`estimate_floor` fits the floor plane to the kinematic
estimate's feet:

1. up direction prior ``u``: the median over frames of the pelvis -> neck
   direction (people are mostly upright);
2. candidate floor points: per frame, the sole landmark (heels, toes) lowest
   along ``u``; frames where that point moves slowly (< ``max_contact_speed``)
   are stance frames;
3. plane normal: the smallest-eigenvalue direction of the stance points'
   covariance plus ``prior_weight`` x (I - u u^T). The added term makes
   tilting the plane away from ``u`` cost something, so a walk along one line
   (whose points fix only one tilt axis) falls back to ``u`` for the other;
   many spread-out stance points override the prior;
4. plane offset: the median stance-point height minus the sole landmarks'
   rest height above the floor (about 1 cm, from the skeleton).

:func:`world_camera` turns (normal, offset) into extrinsics: world z = the
floor normal, world x = the camera's viewing direction projected on the
floor, origin on the floor under the person's first frame. The camera then
sits at height ``offset`` above the floor, pitched by ``pitch_deg``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjxmocap.body import kinematics as kin
from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera

SOLE_LANDMARKS = np.array([sk.LANDMARK_ID[n] for n in ("l_heel", "r_heel", "l_toe", "r_toe")], np.int32)


def sole_rest_height(shape=sk.DEFAULT_SHAPE) -> float:
    """Mean height of the sole landmarks above the floor in the rest pose (m)."""
    p = sk.rest_positions(shape)
    g = np.tile(np.eye(3), (sk.NUM_JOINTS, 1, 1))
    lm = np.asarray(kin.landmarks_from_joints(jnp.asarray(p), jnp.asarray(g), sk.landmark_offsets(shape)))
    return float(lm[SOLE_LANDMARKS, 2].mean())


def estimate_floor(joints_cam: np.ndarray, landmarks_cam: np.ndarray, fps: float = 30.0, valid=None, *,
                   max_contact_speed: float = 0.3, prior_weight: float = 0.003,
                   shape=sk.DEFAULT_SHAPE) -> dict:  # fmt: skip
    """Floor plane {normal [3] (camera frame, pointing up), offset (m), ...} from camera-frame joints / landmarks.

    joints_cam [T, 24, 3], landmarks_cam [T, L, 3] (e.g. the VAE mean's FK);
    ``valid`` [T] bool marks frames with a real detection (others ignored).
    The plane is {p : normal . p + offset = 0}; the camera centre (origin)
    is ``offset`` metres above it.
    """
    J = np.asarray(joints_cam, np.float64)
    L = np.asarray(landmarks_cam, np.float64)
    T = J.shape[0]
    valid = np.ones(T, bool) if valid is None else np.asarray(valid, bool)
    if valid.sum() < 2:
        raise ValueError("the floor estimate needs at least 2 frames with a detected person")
    up = J[:, sk.JOINT_ID["neck"]] - J[:, 0]
    up = up[valid] / np.linalg.norm(up[valid], axis=-1, keepdims=True)
    u = np.median(up, axis=0)
    u /= np.linalg.norm(u)
    soles = L[:, SOLE_LANDMARKS]  # [T, 4, 3]
    low = soles[np.arange(T), np.argmin(soles @ u, axis=1)]  # lowest sole point per frame
    speed = np.full(T, np.inf)
    speed[1:-1] = np.linalg.norm(low[2:] - low[:-2], axis=-1) * fps / 2
    stance = valid & (speed < max_contact_speed)
    if stance.sum() < 3:  # no slow frames (e.g. running): use the lowest third along u
        h = low @ u
        stance = valid & (h <= np.quantile(h[valid], 1 / 3))
    pts = low[stance]
    c = pts.mean(0)
    cov = np.cov((pts - c).T) if len(pts) > 1 else np.zeros((3, 3))
    A = cov + prior_weight * (np.eye(3) - np.outer(u, u))
    w, V = np.linalg.eigh(A)
    n = V[:, 0]
    n = n if n @ u > 0 else -n
    # plane through the stance points, lowered by the landmarks' rest height
    offset = float(-np.median(pts @ n)) + sole_rest_height(shape)
    tilt = float(np.degrees(np.arccos(np.clip(n @ u, -1.0, 1.0))))
    return {"normal": n, "offset": offset, "up_prior": u, "stance_frames": int(stance.sum()),
            "tilt_from_prior_deg": tilt}  # fmt: skip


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
