"""Our own SMPL-topology skeleton: 24 joints, z-up, metres, no SMPL files.

Frame convention (world and every joint frame at rest): +x forward (the way
the person faces), +y to the person's left, +z up. At rest every joint frame
is aligned with the world frame, so a local rotation of identity for every
joint gives the T-pose-like rest pose below (arms out to the sides, legs
straight, feet flat on the floor z = 0).

Rest offsets are those of an average adult (1.70 m), made left/right
symmetric from the published SMPL neutral joint locations (rounded to mm).
The shape vector has five interpretable entries:

    shape = [stature_m, leg_ratio, shoulder_width, hip_width, mass_kg]

- ``stature_m``: floor to top of head, scales every bone.
- ``leg_ratio``: leg bones x r; torso / neck / head bones scaled so that the
  stature is unchanged.
- ``shoulder_width`` / ``hip_width``: factors on the lateral (y) part of the
  collar + shoulder / hip offsets.
- ``mass_kg``: total mass; the humanoid's densities are scaled to match.
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2",
    "l_ankle", "r_ankle", "spine3", "l_foot", "r_foot", "neck", "l_collar",
    "r_collar", "head", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow",
    "l_wrist", "r_wrist", "l_hand", "r_hand",
)  # fmt: skip
NUM_JOINTS = len(JOINT_NAMES)
JOINT_ID: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

# Note: parents[j] < j for every j > 0 (topological order), joint 0 is the root.
PARENTS: np.ndarray = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21],
    dtype=np.int32,
)

# Left <-> right joint permutation for mirroring (y -> -y).
MIRROR_PERM: np.ndarray = np.array(
    [JOINT_ID[n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")] for n in JOINT_NAMES],
    dtype=np.int32,
)

# Offsets of each joint from its parent at rest, metres, (x fwd, y left, z up).
# Symmetrised from SMPL's neutral template (SMPL's x-left / y-up / z-fwd axes
# mapped to ours).
_REST_OFFSETS_LEFT = {
    "l_hip": (-0.005, 0.069, -0.091),
    "l_knee": (-0.006, 0.036, -0.378),
    "l_ankle": (-0.043, -0.015, -0.398),
    "l_foot": (0.121, 0.026, -0.052),
    "l_collar": (-0.036, 0.080, 0.120),
    "l_shoulder": (-0.009, 0.094, 0.032),
    "l_elbow": (-0.024, 0.257, -0.013),
    "l_wrist": (-0.003, 0.252, 0.008),
    "l_hand": (-0.012, 0.084, -0.007),
}
_REST_OFFSETS_CENTRE = {
    "pelvis": (0.0, 0.0, 0.0),
    "spine1": (-0.027, 0.0, 0.109),
    "spine2": (0.001, 0.0, 0.135),
    "spine3": (0.025, 0.0, 0.053),
    "neck": (-0.043, 0.0, 0.214),
    "head": (0.051, 0.0, 0.065),
}


def _rest_offsets() -> np.ndarray:
    out = np.zeros((NUM_JOINTS, 3))
    for name, off in _REST_OFFSETS_CENTRE.items():
        out[JOINT_ID[name]] = off
    for name, off in _REST_OFFSETS_LEFT.items():
        out[JOINT_ID[name]] = off
        out[JOINT_ID["r" + name[1:]]] = (off[0], -off[1], off[2])
    return out


REST_OFFSETS: np.ndarray = _rest_offsets()

# Height of the ankle joint above the sole, and of the top of the head above
# the head joint: they close the stature chain floor -> ankle ... head -> top.
ANKLE_HEIGHT = 0.080
HEAD_TOP = 0.150
DEFAULT_STATURE = 1.70
DEFAULT_MASS = 70.0

SHAPE_NAMES = ("stature_m", "leg_ratio", "shoulder_width", "hip_width", "mass_kg")
DEFAULT_SHAPE: np.ndarray = np.array([DEFAULT_STATURE, 1.0, 1.0, 1.0, DEFAULT_MASS])
# Plausible adult ranges, used to validate user input and to sample shapes.
SHAPE_RANGES: np.ndarray = np.array(
    [[1.45, 2.05], [0.85, 1.15], [0.8, 1.25], [0.8, 1.25], [40.0, 130.0]]
)

_LEG_JOINTS = ("l_knee", "r_knee", "l_ankle", "r_ankle")
_TORSO_JOINTS = ("spine1", "spine2", "spine3", "neck", "head")


def _leg_length(offsets: np.ndarray) -> float:
    return ANKLE_HEIGHT - sum(offsets[JOINT_ID[n], 2] for n in ("l_hip", "l_knee", "l_ankle"))


def _upper_length(offsets: np.ndarray) -> float:
    return sum(offsets[JOINT_ID[n], 2] for n in _TORSO_JOINTS) + HEAD_TOP


def validate_shape(shape) -> np.ndarray:
    """Return the shape as a float array [5], or raise ValueError with the reason."""
    shape = np.asarray(shape, dtype=np.float64)
    if shape.shape != (5,):
        raise ValueError(f"shape must have 5 entries {SHAPE_NAMES}, got array of shape {shape.shape}")
    if not np.all(np.isfinite(shape)):
        raise ValueError(f"shape has non-finite entries: {shape}")
    lo, hi = SHAPE_RANGES[:, 0], SHAPE_RANGES[:, 1]
    bad = (shape < lo) | (shape > hi)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"{SHAPE_NAMES[i]}={shape[i]:.3g} is outside the plausible range [{lo[i]}, {hi[i]}]")
    return shape


def _scaled(shape) -> tuple[np.ndarray, float]:
    off, k, _ = _scaled_full(shape)
    return off, k


def _scaled_full(shape) -> tuple[np.ndarray, float, float]:
    stature, leg_ratio, shoulder_w, hip_w, _ = validate_shape(shape)
    off = REST_OFFSETS.copy()
    # Keep the stature: legs x r, then the upper chain absorbs the difference.
    leg0 = _leg_length(REST_OFFSETS)
    up0 = _upper_length(REST_OFFSETS)
    torso_factor = (leg0 + up0 - leg_ratio * leg0) / up0
    for n in _LEG_JOINTS:
        off[JOINT_ID[n]] *= leg_ratio
    for n in _TORSO_JOINTS:
        off[JOINT_ID[n]] *= torso_factor
    for n in ("l_hip", "r_hip"):
        off[JOINT_ID[n], 1] *= hip_w
        off[JOINT_ID[n], 2] *= leg_ratio
    for n in ("l_collar", "r_collar", "l_shoulder", "r_shoulder"):
        off[JOINT_ID[n], 1] *= shoulder_w
    # Ankle height and head top scale with the legs / upper body like bones.
    total = leg_ratio * leg0 + torso_factor * up0
    k = stature / total
    return off * k, k, torso_factor


def scaled_offsets(shape=DEFAULT_SHAPE) -> np.ndarray:
    """Rest offsets [24, 3] for a shape vector (numpy; shapes are static data)."""
    return _scaled(shape)[0]


def body_scale(shape=DEFAULT_SHAPE) -> float:
    """Overall length scale of a shape relative to the rest offsets above."""
    return float(_scaled(shape)[1])


def rest_pelvis_height(shape=DEFAULT_SHAPE) -> float:
    """Pelvis height above the floor when standing in the rest pose."""
    off, k = _scaled(shape)
    leg_ratio = validate_shape(shape)[1]
    ankle = ANKLE_HEIGHT * k * leg_ratio
    return float(ankle - sum(off[JOINT_ID[n], 2] for n in ("l_hip", "l_knee", "l_ankle")))


def rest_head_top(shape=DEFAULT_SHAPE) -> float:
    """Height of the top of the head in the rest pose (= stature by construction)."""
    _, k, torso_factor = _scaled_full(shape)
    return float(rest_positions(shape)[JOINT_ID["head"], 2] + HEAD_TOP * k * torso_factor)


def rest_positions(shape=DEFAULT_SHAPE) -> np.ndarray:
    """Global joint positions [24, 3] in the rest pose, standing on z = 0."""
    off = scaled_offsets(shape)
    pos = np.zeros((NUM_JOINTS, 3))
    pos[0] = (0.0, 0.0, rest_pelvis_height(shape))
    for j in range(1, NUM_JOINTS):
        pos[j] = pos[PARENTS[j]] + off[j]
    return pos


def children(j: int) -> list[int]:
    return [int(c) for c in np.nonzero(PARENTS == j)[0]]


# ---------------------------------------------------------------------------
# 2D-observable landmarks: points attached to joints (offset in the joint's
# frame at rest, scaled with the body). Enough to fit the body and see foot
# contact: face (nose, eyes, ears), arms, legs, heels and toes.
# ---------------------------------------------------------------------------
_LANDMARKS = (
    # name, joint, offset (x fwd, y left, z up) at rest for the average adult
    ("nose", "head", (0.105, 0.0, 0.035)),
    ("l_eye", "head", (0.085, 0.033, 0.065)),
    ("r_eye", "head", (0.085, -0.033, 0.065)),
    ("l_ear", "head", (0.0, 0.075, 0.045)),
    ("r_ear", "head", (0.0, -0.075, 0.045)),
    ("l_shoulder", "l_shoulder", (0.0, 0.0, 0.0)),
    ("r_shoulder", "r_shoulder", (0.0, 0.0, 0.0)),
    ("l_elbow", "l_elbow", (0.0, 0.0, 0.0)),
    ("r_elbow", "r_elbow", (0.0, 0.0, 0.0)),
    ("l_wrist", "l_wrist", (0.0, 0.0, 0.0)),
    ("r_wrist", "r_wrist", (0.0, 0.0, 0.0)),
    ("l_hand", "l_hand", (0.0, 0.06, 0.0)),
    ("r_hand", "r_hand", (0.0, -0.06, 0.0)),
    ("l_hip", "l_hip", (0.0, 0.0, 0.0)),
    ("r_hip", "r_hip", (0.0, 0.0, 0.0)),
    ("l_knee", "l_knee", (0.0, 0.0, 0.0)),
    ("r_knee", "r_knee", (0.0, 0.0, 0.0)),
    ("l_ankle", "l_ankle", (0.0, 0.0, 0.0)),
    ("r_ankle", "r_ankle", (0.0, 0.0, 0.0)),
    ("l_heel", "l_ankle", (-0.065, 0.0, -0.070)),
    ("r_heel", "r_ankle", (-0.065, 0.0, -0.070)),
    ("l_toe", "l_foot", (0.070, 0.0, -0.020)),
    ("r_toe", "r_foot", (0.070, 0.0, -0.020)),
)
LANDMARK_NAMES: tuple[str, ...] = tuple(n for n, _, _ in _LANDMARKS)
NUM_LANDMARKS = len(LANDMARK_NAMES)
LANDMARK_ID: dict[str, int] = {n: i for i, n in enumerate(LANDMARK_NAMES)}
LANDMARK_JOINTS: np.ndarray = np.array([JOINT_ID[j] for _, j, _ in _LANDMARKS], dtype=np.int32)
LANDMARK_OFFSETS: np.ndarray = np.array([o for _, _, o in _LANDMARKS], dtype=np.float64)
LANDMARK_MIRROR_PERM: np.ndarray = np.array(
    [LANDMARK_ID[n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")] for n in LANDMARK_NAMES],
    dtype=np.int32,
)


def landmark_offsets(shape=DEFAULT_SHAPE) -> np.ndarray:
    return LANDMARK_OFFSETS * body_scale(shape)


# MediaPipe BlazePose (33 landmarks) index for each of our landmarks. Notes:
# - MediaPipe's hip points sit a few cm above / outside SMPL's hip joints; we
#   use them as they are and let the models learn the offset (the synthetic
#   noise model in vision/ covers a few cm).
# - "l_hand" is MediaPipe's index-finger knuckle (19/20), "l_toe" its
#   foot_index (31/32), "l_heel" its heel (29/30).
# - MediaPipe's left/right are the *person's* left/right, as ours.
MEDIAPIPE_INDEX: dict[str, int] = {
    "nose": 0, "l_eye": 2, "r_eye": 5, "l_ear": 7, "r_ear": 8,
    "l_shoulder": 11, "r_shoulder": 12, "l_elbow": 13, "r_elbow": 14,
    "l_wrist": 15, "r_wrist": 16, "l_hand": 19, "r_hand": 20,
    "l_hip": 23, "r_hip": 24, "l_knee": 25, "r_knee": 26,
    "l_ankle": 27, "r_ankle": 28, "l_heel": 29, "r_heel": 30,
    "l_toe": 31, "r_toe": 32,
}  # fmt: skip
MEDIAPIPE_TO_LANDMARKS: np.ndarray = np.array([MEDIAPIPE_INDEX[n] for n in LANDMARK_NAMES], dtype=np.int32)

# Foot joints used for contact / sliding metrics.
FOOT_JOINTS: np.ndarray = np.array([JOINT_ID[n] for n in ("l_ankle", "r_ankle", "l_foot", "r_foot")], dtype=np.int32)
