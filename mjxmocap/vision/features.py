"""Per-frame observation features and the camera-frame motion representation.

Features (the input of the VAE encoder and the denoiser's condition) are the
same for synthetic detections and for a real detector (MediaPipe pixels +
visibility), so one function serves training and capture::

    feats = make_features(kp2d, conf, camera)        # [T, L, 2], [T, L] -> [T, F]

Per frame, in this order (``FEATURE_SLICES`` names the ranges):

- ``kp``    [L * 2]: landmarks in the person's square crop, the box spanning
  [-1, 1] (``camera.normalize_keypoints``), clipped to [-2, 2]; zero where
  the landmark is not confident (conf <= ``CONF_THRESHOLD``).
- ``conf``  [L]: confidences as given, zero below the threshold.
- ``bbox``  [3]: CLIFF box information ((u - cx) / fx, (v - cy) / fy, s / fx)
  of the square box (``camera.cliff_bbox_info``): where the crop sits in the
  full image's camera, so that the global orientation and translation can be
  recovered from crop coordinates (Li et al., CLIFF, 2022).
- ``valid`` [1]: 1 when the frame has a box (some landmark is confident).

Frames without any confident landmark get zeros everywhere except a box
filled in from the window's mean valid box, so the network still sees where
the person probably is.

Target representation (the VAE's and the denoiser's motion ``x``), per frame
``x = [rot6d (24 x 6), root_trans_cam (3)]`` -> ``[T, 147]``: local joint
rotations in 6D with the root (joint 0) orientation expressed in the CAMERA
frame (R_cam @ R_root_world), and the pelvis position in the camera frame
(R_cam @ p + t, metres; x right, y down, z forward). Forward kinematics of
this motion gives the joints in the camera frame, exactly ``R_cam @ J + t``
(FK is equivariant to a rigid change of frame); :func:`motion_to_camera` and
:func:`motion_from_camera` convert with a known camera.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera, bbox_from_keypoints, cliff_bbox_info, normalize_keypoints

NUM_LANDMARKS = sk.NUM_LANDMARKS
# Landmarks at or below this confidence count as not detected (box, features).
CONF_THRESHOLD = 0.3
# Square box = BBOX_SCALE x the larger side of the tight box (as CLIFF / HMR crops).
BBOX_SCALE = 1.2
_KP_CLIP = 2.0


def _slices(num_landmarks: int) -> dict[str, slice]:
    n = num_landmarks
    return {
        "kp": slice(0, 2 * n),
        "conf": slice(2 * n, 3 * n),
        "bbox": slice(3 * n, 3 * n + 3),
        "valid": slice(3 * n + 3, 3 * n + 4),
    }


FEATURE_SLICES: dict[str, slice] = _slices(NUM_LANDMARKS)
FEATURE_DIM = FEATURE_SLICES["valid"].stop  # 23 * 3 + 4 = 73

MOTION_ROT_DIM = sk.NUM_JOINTS * 6
MOTION_DIM = MOTION_ROT_DIM + 3  # 147


def make_features(kp2d: jax.Array, conf: jax.Array, camera: Camera) -> jax.Array:
    """Features [T, F] (F = ``FEATURE_DIM``) of one window of detections.

    Args:
      kp2d: [T, L, 2] pixels (full image). conf: [T, L] in [0, 1]
        (synthetic confidences or MediaPipe visibility).
      camera: the full image's camera (intrinsics used; static over the window).
    Pure and jittable; vmap over a batch of windows (and cameras).
    """
    kp2d = jnp.asarray(kp2d, jnp.float32)
    conf = jnp.asarray(conf, jnp.float32)
    ok = conf > CONF_THRESHOLD
    center, size = bbox_from_keypoints(kp2d, conf, threshold=CONF_THRESHOLD, scale=BBOX_SCALE)
    valid = jnp.any(ok, axis=-1) & (size > 0)
    # Frames without a box borrow the window's mean box (all-invalid windows keep zeros).
    w = valid.astype(jnp.float32)
    n = jnp.maximum(jnp.sum(w), 1.0)
    mean_center = jnp.sum(center * w[:, None], 0) / n
    mean_size = jnp.sum(size * w) / n
    center = jnp.where(valid[:, None], center, mean_center)
    size = jnp.where(valid, size, mean_size)
    kpn = jnp.clip(normalize_keypoints(kp2d, center, size), -_KP_CLIP, _KP_CLIP)
    kpn = jnp.where(ok[..., None] & valid[:, None, None], kpn, 0.0)
    c = jnp.where(ok, conf, 0.0)
    bbox = cliff_bbox_info(center, size, camera)
    T = kp2d.shape[0]
    return jnp.concatenate([kpn.reshape(T, -1), c, bbox, w[:, None]], axis=-1)


def features_from_mediapipe(landmarks: jax.Array, visibility: jax.Array, camera: Camera) -> jax.Array:
    """Features from MediaPipe BlazePose output: [T, 33, >=2] pixels, [T, 33] visibility."""
    idx = jnp.asarray(sk.MEDIAPIPE_TO_LANDMARKS)
    return make_features(jnp.asarray(landmarks)[:, idx, :2], jnp.asarray(visibility)[:, idx], camera)


def split_features(feats: jax.Array) -> dict[str, jax.Array]:
    """Named views of features [..., F]: kp [..., L, 2], conf [..., L], bbox [..., 3], valid [...]."""
    s = FEATURE_SLICES
    return {
        "kp": feats[..., s["kp"]].reshape(*feats.shape[:-1], NUM_LANDMARKS, 2),
        "conf": feats[..., s["conf"]],
        "bbox": feats[..., s["bbox"]],
        "valid": feats[..., s["valid"]][..., 0],
    }


# ---------------------------------------------------------------------------
# Motion in the camera frame.
# ---------------------------------------------------------------------------
def pack_motion(rot6d: jax.Array, trans: jax.Array) -> jax.Array:
    """rot6d [..., 24, 6], trans [..., 3] -> x [..., 147]."""
    return jnp.concatenate([rot6d.reshape(*rot6d.shape[:-2], MOTION_ROT_DIM), trans], axis=-1)


def unpack_motion(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """x [..., 147] -> rot6d [..., 24, 6], trans [..., 3]."""
    return x[..., :MOTION_ROT_DIM].reshape(*x.shape[:-1], sk.NUM_JOINTS, 6), x[..., MOTION_ROT_DIM:]


def motion_to_camera(root_trans: jax.Array, rot6d: jax.Array, camera: Camera) -> jax.Array:
    """World motion (root_trans [T, 3], rot6d [T, 24, 6]) -> camera-frame x [T, 147]."""
    mats = rot.rot6d_to_matrix(rot6d)
    root = jnp.einsum("ij,...jk->...ik", camera.R, mats[..., 0, :, :])
    mats = mats.at[..., 0, :, :].set(root)
    trans = jnp.einsum("ij,...j->...i", camera.R, root_trans) + camera.t
    return pack_motion(rot.matrix_to_rot6d(mats), trans)


def motion_from_camera(x: jax.Array, camera: Camera) -> tuple[jax.Array, jax.Array]:
    """Camera-frame x [T, 147] -> world (root_trans [T, 3], rot6d [T, 24, 6]).

    The root's 6D is re-orthonormalised on the way (Gram-Schmidt), the other
    joints' 6D is returned as predicted.
    """
    rot6d, trans = unpack_motion(x)
    root = jnp.einsum("ji,...jk->...ik", camera.R, rot.rot6d_to_matrix(rot6d[..., 0, :]))
    rot6d = rot6d.at[..., 0, :].set(rot.matrix_to_rot6d(root))
    root_trans = jnp.einsum("ji,...j->...i", camera.R, trans - camera.t)
    return root_trans, rot6d


def motion_from_camera_as_motion(x: jax.Array, camera: Camera, shape=sk.DEFAULT_SHAPE, fps: float = 30.0) -> kin.Motion:
    """:func:`motion_from_camera` wrapped in a :class:`Motion`."""
    root_trans, rot6d = motion_from_camera(x, camera)
    return kin.Motion(root_trans=root_trans, rot6d=rot6d, shape=jnp.asarray(shape, jnp.float32), fps=float(fps))


def camera_joints(x: jax.Array, offsets, landmark_offsets=None) -> tuple[jax.Array, jax.Array | None]:
    """FK of camera-frame x [..., 147]: joints [..., 24, 3] and landmarks [..., L, 3] (camera frame).

    ``offsets`` [24, 3] from ``skeleton.scaled_offsets``; landmarks are
    returned only when ``landmark_offsets`` is given (else None).
    """
    rot6d, trans = unpack_motion(x)
    pos, glob = kin.forward_kinematics(rot.rot6d_to_matrix(rot6d), trans, offsets)
    if landmark_offsets is None:
        return pos, None
    return pos, kin.landmarks_from_joints(pos, glob, landmark_offsets)


def default_offsets(shape=sk.DEFAULT_SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """(joint offsets [24, 3], landmark offsets [L, 3]) for a static shape (numpy)."""
    return sk.scaled_offsets(shape).astype(np.float32), sk.landmark_offsets(shape).astype(np.float32)
