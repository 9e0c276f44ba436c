"""Human3.6M evaluation data, read from files the user supplies.

Human3.6M is licence-restricted: nothing of it (poses, detections, camera
parameters, image sizes) ships with this package. This module reads the
layouts users commonly hold and is tested on small synthetic files of the
same layouts. No code or table is taken from non-commercially licensed
repositories.

File layouts
------------
**Preprocessed (VideoPose3D-style) npz.** Each file holds pickled python
objects as 0-d object arrays; they are read with the allow-list unpickler of
:mod:`mjxmocap.safe_pickle`, never with ``np.load(allow_pickle=True)``.

- 3D, e.g. ``data_3d_h36m.npz``: ``positions_3d`` = dict subject ("S9") ->
  action ("Walking", "Walking 1", ...) -> float array ``[T, 32, 3]``: the 32
  mocap joints (``D3_Positions``) in the Human3.6M world frame, in METRES
  (the preprocessing divides the original millimetres by 1000), 50 fps.
- 2D, e.g. ``data_2d_h36m_cpn_ft_h36m_dbb.npz`` or ``data_2d_h36m_gt.npz``:
  ``positions_2d`` = dict subject -> action -> list of 4 arrays, one per
  camera (index order below), ``[T, J, 2]`` pixels of the full image (or
  ``[T, J, 3]`` with a detection score), 50 fps; ``metadata`` = dict with
  ``layout_name`` ('h36m': the 17 joints ``H36M17_NAMES``; 'coco': the 17
  COCO keypoints ``COCO17_NAMES``), ``num_joints`` (17) and
  ``keypoints_symmetry`` ([left indices, right indices]).

**Flat npz (ours, pickle-free).** One file may hold the 3D, the 2D or both;
every array is plain numeric or string data, read with ``allow_pickle=False``:

- ``{subject}/{action}/positions_3d``: float32 ``[T, 32, 3]`` (or already
  ``[T, 17, 3]`` in ``H36M17_NAMES`` order), world metres, 50 fps.
- ``{subject}/{action}/cam{c}/positions_2d``: float32 ``[T, J, 2 | 3]``,
  pixels (+ score), camera index ``c``.
- ``metadata/layout_name`` (string), ``metadata/num_joints`` (int),
  ``metadata/keypoints_left`` and ``metadata/keypoints_right`` (int [K]):
  present when the file holds 2D.

``python -m mjxmocap.datasets.h36m convert IN_3D IN_2D OUT`` writes the flat
layout (both parts in OUT) from either layout.

**Cameras JSON** (the ``camera-parameters.json`` layout)::

    {"intrinsics": {CAM_ID: {"calibration_matrix": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
                             "distortion": [k1, k2, p1, p2, k3],
                             "image_size": [w, h]}},            # optional, ours
     "extrinsics": {SUBJECT: {CAM_ID: {"R": 3x3, "t": [3] or [[tx], [ty], [tz]]}}}}

``R`` and ``t`` map world to camera, ``p_cam = R @ p_world + t``, with ``t``
in MILLIMETRES (world points in mm); we divide ``t`` by 1000 and return our
:class:`~mjxmocap.camera.Camera` (OpenCV frame: x right, y down, z forward;
``p_cam = R @ p_world + t`` in metres, the camera centre is ``-R.T @ t``).
Camera index ``c`` is the position of the camera id in the ascending order
of the ``intrinsics`` ids; for Human3.6M that is 54138969, 55011271,
58860488, 60457274, the order of the 4 arrays in the preprocessed 2D files.
Distortion: the radial terms (k1, k2, k3) are kept; the tangential pair is
dropped, because Human3.6M's own tangential formula is not OpenCV's (the one
:func:`~mjxmocap.camera.project` applies) and its coefficients are ~1e-3: it
moves points by well under a pixel near the image centre and ~2 px at the
border, below any detector's noise. The JSON holds no image size: videos
are 1000 px wide and 1000 px (or, for two of the four cameras, 1002 px) tall;
``image_size`` in the JSON overrides the ``image_size`` argument per camera.

Frames and units of what :func:`load_sequences` returns
---------------------------------------------------------
``joints3d`` are in the Human3.6M world frame, z up (the floor is roughly
z = 0, not exactly), metres; ``kp2d`` are full-image pixels of the given
camera; both at ``fps_out``. The loader refuses 3D data that look like
millimetres (joints more than 10 units from the hip) or not z-up (the head
top less than 0.3 m above the ankles along z), with the reason.

Known quirks handled
--------------------
- S11 "Directions", camera 0 (54138969): the original video is corrupt and
  detections for it are missing or garbage in public 2D files; skipped by
  default (``skip_known_bad``). VideoPose3D's 3D file drops S11 "Directions"
  altogether (its "Directions 1" is kept).
- 2D and 3D lengths differ by a few frames for some videos (the videos have
  extra frames): both streams are truncated to the shorter, from the end (the
  first frames are aligned); ``Sequence.num_truncated`` says how many 50-fps
  frames were dropped.
- Not handled, to know when reading results: parts of S9 "Greeting",
  "SittingDown" and "Waiting" have ground truth that is offset from the
  videos (reported by several groups); the standard S9/S11 protocol keeps them.

Joint correspondence (see ``SMPL24_TO_H36M17``)
-----------------------------------------------
The 17 evaluation joints are the 32-joint subset ``H36M17_FROM_32``. Our
SMPL-topology joints sit on the same anatomical joints for hips, knees,
ankles, shoulders, elbows and wrists (12), with systematic offsets of a few
cm between the two skeleton definitions (Human3.6M's hip joints sit higher
on the pelvis: hip to knee is ~45 cm in its skeleton, ~38 cm in ours). Three more are approximate:
"hip" (Human3.6M's root, between its hips) = mid-hip; "thorax" (the base of
the neck, where the clavicles start) ~ the midpoint of our shoulders;
"neck_nose" (the start of Human3.6M's head segment, inside the head near the
nose's height) ~ our head joint. "spine" (between our spine1 and spine2) and
"head_top" (no joint of ours) have no counterpart. The common set
``EVAL_JOINT_NAMES`` is the 12 limb joints + thorax + neck_nose; root
alignment uses the mid-hip (``EVAL_ROOT_JOINTS``), so Human3.6M's "hip"
itself, which would then always have zero error, is left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera, make_camera
from mjxmocap.safe_pickle import load_npz, npz_keys

FPS = 50.0
MM = 1000.0
# Videos are 1000 px wide and 1000 or 1002 px tall; see the module docstring.
DEFAULT_IMAGE_SIZE = (1000, 1000)
# (subject, action, camera index) skipped by default: corrupt source video.
KNOWN_BAD = frozenset({("S11", "Directions", 0)})

# ---------------------------------------------------------------------------
# Joint layouts
# ---------------------------------------------------------------------------
# The 17 evaluation joints (Human3.6M's names: Hip, RHip, RKnee, RFoot, LHip,
# LKnee, LFoot, Spine, Thorax, Neck/Nose, Head, LShoulder, LElbow, LWrist,
# RShoulder, RElbow, RWrist). "RFoot"/"LFoot" are the ankle joints and "Head"
# is the top of the head (end of the head segment).
H36M17_NAMES: tuple[str, ...] = (
    "hip", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "spine", "thorax",
    "neck_nose", "head_top", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist",
)  # fmt: skip
H36M17_ID: dict[str, int] = {n: i for i, n in enumerate(H36M17_NAMES)}
# Their indices among the 32 mocap joints (the others are end sites, toes,
# hand points and duplicates of kept joints).
H36M17_FROM_32: np.ndarray = np.array([0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27], dtype=np.int32)

# COCO's 17 keypoints; the names are ours (the person's left / right).
COCO17_NAMES: tuple[str, ...] = (
    "nose", "l_eye", "r_eye", "l_ear", "r_ear", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow",
    "l_wrist", "r_wrist", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle",
)  # fmt: skip
LAYOUTS: dict[str, tuple[str, ...]] = {"h36m": H36M17_NAMES, "coco": COCO17_NAMES}

# Our landmark <- source keypoint, per 2D layout. COCO's 17 are all our
# landmarks. From the Human3.6M layout: the 12 limb joints, and "nose" from
# "neck_nose", which sits inside the head near the nose's height, several cm
# behind the tip: close in frontal views, off by up to ~10 cm (~25 px at
# Human3.6M's 4-5 m and f ~ 1150 px) in profile. These are estimates from
# the two skeletons' proportions, not measured; ``proxy_conf`` scales its
# confidence. Spine, thorax, hip centre and head top have no landmark.
_LANDMARK_SOURCES: dict[str, dict[str, str]] = {
    "coco": {n: n for n in COCO17_NAMES},
    "h36m": {
        **{n: n for n in H36M17_NAMES if n in sk.LANDMARK_ID},
        "nose": "neck_nose",
    },
}
PROXY_LANDMARKS: dict[str, tuple[str, ...]] = {"coco": (), "h36m": ("nose",)}


def _landmark_index(layout: str) -> np.ndarray:
    names = LAYOUTS[layout]
    src = _LANDMARK_SOURCES[layout]
    return np.array([names.index(src[n]) if n in src else -1 for n in sk.LANDMARK_NAMES], dtype=np.int32)


LANDMARK_FROM_LAYOUT: dict[str, np.ndarray] = {k: _landmark_index(k) for k in LAYOUTS}

# Human3.6M-17 joint <- mean of our joints; absent: no sensible counterpart.
SMPL24_TO_H36M17: dict[str, tuple[str, ...]] = {
    "hip": ("l_hip", "r_hip"),
    "r_hip": ("r_hip",),
    "r_knee": ("r_knee",),
    "r_ankle": ("r_ankle",),
    "l_hip": ("l_hip",),
    "l_knee": ("l_knee",),
    "l_ankle": ("l_ankle",),
    "thorax": ("l_shoulder", "r_shoulder"),
    "neck_nose": ("head",),
    "l_shoulder": ("l_shoulder",),
    "l_elbow": ("l_elbow",),
    "l_wrist": ("l_wrist",),
    "r_shoulder": ("r_shoulder",),
    "r_elbow": ("r_elbow",),
    "r_wrist": ("r_wrist",),
}

EVAL_JOINT_NAMES: tuple[str, ...] = (
    "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_shoulder", "r_shoulder",
    "l_elbow", "r_elbow", "l_wrist", "r_wrist", "thorax", "neck_nose",
)  # fmt: skip
# Indices into EVAL_JOINT_NAMES, for mjxmocap.eval.metrics' root_joints / foot_joints.
EVAL_ROOT_JOINTS: tuple[int, ...] = (0, 1)
EVAL_FOOT_JOINTS: tuple[int, ...] = (4, 5)
EVAL_FROM_H36M17: np.ndarray = np.array([H36M17_ID[n] for n in EVAL_JOINT_NAMES], dtype=np.int32)


def _eval_weights() -> np.ndarray:
    w = np.zeros((len(EVAL_JOINT_NAMES), sk.NUM_JOINTS), np.float32)
    for k, name in enumerate(EVAL_JOINT_NAMES):
        ours = SMPL24_TO_H36M17[name]
        for j in ours:
            w[k, sk.JOINT_ID[j]] = 1.0 / len(ours)
    return w


# [14, 24]: eval joint k = sum_j EVAL_FROM_SMPL24[k, j] * our joint j.
EVAL_FROM_SMPL24: np.ndarray = _eval_weights()


def _check_joint_axis(x: jax.Array, n: int, what: str) -> None:
    if x.ndim < 2 or x.shape[-2:] != (n, 3):
        raise ValueError(f"{what} must be [..., {n}, 3], got {tuple(x.shape)}")


def h36m17_to_eval(joints17: jax.Array) -> jax.Array:
    """Human3.6M-17 joints [..., 17, 3] -> the common evaluation joints [..., 14, 3]."""
    x = jnp.asarray(joints17)
    _check_joint_axis(x, len(H36M17_NAMES), "Human3.6M-17 joints")
    return x[..., EVAL_FROM_H36M17, :]


def smpl24_to_eval(joints24: jax.Array) -> jax.Array:
    """Our 24 SMPL-order joints [..., 24, 3] -> the common evaluation joints [..., 14, 3]."""
    x = jnp.asarray(joints24)
    _check_joint_axis(x, sk.NUM_JOINTS, "SMPL-order joints")
    return jnp.einsum("kj,...jc->...kc", jnp.asarray(EVAL_FROM_SMPL24, x.dtype), x)


def to_landmarks(kp2d: np.ndarray, layout: str, proxy_conf: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """2D keypoints of a 17-point layout -> our landmarks.

    Args:
      kp2d: [T, 17, 2] pixels, or [T, 17, 3] with a detection score last.
      layout: 'h36m' or 'coco' (the 2D file's ``metadata.layout_name``).
      proxy_conf: confidence factor of approximate landmarks
        (``PROXY_LANDMARKS``: the Human3.6M layout's nose from "neck_nose").
    Returns:
      kp [T, 23, 2] float32 (0 where absent) and conf [T, 23] float32: 1 (or
      the score, clipped to [0, 1]) for landmarks the layout has, 0 for the
      others and for non-finite points.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown 2D layout {layout!r}: supported are {sorted(LAYOUTS)}")
    kp2d = np.asarray(kp2d, np.float64)
    n = len(LAYOUTS[layout])
    if kp2d.ndim != 3 or kp2d.shape[1] != n or kp2d.shape[2] not in (2, 3):
        raise ValueError(f"{layout} keypoints must be [T, {n}, 2] or [T, {n}, 3], got {kp2d.shape}")
    if not 0.0 <= proxy_conf <= 1.0:
        raise ValueError(f"proxy_conf must be in [0, 1], got {proxy_conf}")
    src = LANDMARK_FROM_LAYOUT[layout]
    have = src >= 0
    t = kp2d.shape[0]
    kp = np.zeros((t, sk.NUM_LANDMARKS, 2))
    conf = np.zeros((t, sk.NUM_LANDMARKS))
    kp[:, have] = kp2d[:, src[have], :2]
    score = np.clip(kp2d[:, src[have], 2], 0.0, 1.0) if kp2d.shape[2] == 3 else 1.0
    conf[:, have] = score
    for name in PROXY_LANDMARKS[layout]:
        conf[:, sk.LANDMARK_ID[name]] *= proxy_conf
    bad = ~np.all(np.isfinite(kp), axis=-1) | ~np.isfinite(conf)
    kp[bad] = 0.0
    conf[bad] = 0.0
    return kp.astype(np.float32), conf.astype(np.float32)


# ---------------------------------------------------------------------------
# Reading and writing the 3D / 2D files
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class KeypointMeta:
    """The 2D file's metadata: layout ('h36m' | 'coco'), joint count, symmetry."""

    layout_name: str
    num_joints: int
    keypoints_left: tuple[int, ...]
    keypoints_right: tuple[int, ...]


Positions3D = dict[str, dict[str, np.ndarray]]
Positions2D = dict[str, dict[str, list[np.ndarray]]]

_FLAT_3D = re.compile(r"^([^/]+)/([^/]+)/positions_3d$")
_FLAT_2D = re.compile(r"^([^/]+)/([^/]+)/cam(\d+)/positions_2d$")


def _check_3d(x, where: str) -> np.ndarray:
    if not isinstance(x, np.ndarray) or x.dtype.kind not in "fiu":
        raise ValueError(f"{where}: expected a numeric array, got {type(x).__name__}")
    if x.ndim != 3 or x.shape[1] not in (32, 17) or x.shape[2] != 3:
        raise ValueError(f"{where}: 3D positions must be [T, 32, 3] or [T, 17, 3], got {x.shape}")
    x = x.astype(np.float32)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{where}: non-finite 3D positions")
    if x.shape[0] == 0:
        return x
    j17 = x[:, H36M17_FROM_32] if x.shape[1] == 32 else x
    extent = float(np.median(np.max(np.linalg.norm(j17 - j17[:, :1], axis=-1), axis=-1)))
    if extent > 10.0:
        raise ValueError(
            f"{where}: joints spread {extent:.0f} units from the hip: these look like millimetres; "
            "the preprocessed layout holds metres (divide by 1000)"
        )
    ankles = j17[:, [H36M17_ID["l_ankle"], H36M17_ID["r_ankle"]], 2].mean(-1)
    rise = float(np.median(j17[:, H36M17_ID["head_top"], 2] - ankles))
    if rise < 0.3:
        raise ValueError(
            f"{where}: the head top is {rise:.2f} m above the ankles along z: the data are not z-up "
            "(expected Human3.6M's world frame, z up)"
        )
    return x


def _check_2d(x, num_joints: int, where: str) -> np.ndarray:
    if not isinstance(x, np.ndarray) or x.dtype.kind not in "fiu":
        raise ValueError(f"{where}: expected a numeric array, got {type(x).__name__}")
    if x.ndim != 3 or x.shape[1] != num_joints or x.shape[2] not in (2, 3):
        raise ValueError(f"{where}: 2D keypoints must be [T, {num_joints}, 2 or 3], got {x.shape}")
    return x.astype(np.float32)


def _as_dict(obj, where: str) -> dict:
    if not isinstance(obj, dict):
        raise ValueError(f"{where}: expected a dict, got {type(obj).__name__}")
    for k in obj:
        if not isinstance(k, str):
            raise ValueError(f"{where}: keys must be strings, got {k!r}")
    return obj


def _object_item(arr: np.ndarray, where: str):
    if arr.dtype != np.dtype(object) or arr.shape != ():
        raise ValueError(f"{where}: expected a pickled object (0-d object array), got {arr.dtype} {arr.shape}")
    return arr.item()


def _layout_of(path: Path, what: str) -> str:
    """'legacy' or 'flat' for the 3D or 2D part of a file; ValueError when absent."""
    keys = npz_keys(path)
    legacy = {"3d": "positions_3d", "2d": "positions_2d"}[what]
    if legacy in keys:
        return "legacy"
    flat = _FLAT_3D if what == "3d" else _FLAT_2D
    if any(flat.match(k) for k in keys):
        return "flat"
    example = "S9/Walking/positions_3d" if what == "3d" else "S9/Walking/cam0/positions_2d"
    shown = ", ".join(sorted(keys)[:8]) + (", ..." if len(keys) > 8 else "")
    raise ValueError(
        f"{path}: no {what.upper()} data: expected the key '{legacy}' (VideoPose3D layout) or keys like "
        f"'{example}' (flat layout); the file has [{shown}]"
    )


def _flat_arrays(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except ValueError as e:
        raise ValueError(f"{path}: not a plain (pickle-free) flat npz ({e})") from None


def load_positions_3d(path: str | Path) -> Positions3D:
    """3D positions, subject -> action -> float32 [T, 32 | 17, 3] world metres (50 fps), either layout."""
    path = Path(path)
    if _layout_of(path, "3d") == "legacy":
        root = _as_dict(_object_item(load_npz(path, ["positions_3d"])["positions_3d"], f"{path}[positions_3d]"), path)
        out: Positions3D = {}
        for subject, acts in root.items():
            acts = _as_dict(acts, f"{path}[{subject}]")
            out[subject] = {a: _check_3d(x, f"{path}[{subject}][{a}]") for a, x in acts.items()}
        return out
    out = {}
    for key, x in _flat_arrays(path).items():
        m = _FLAT_3D.match(key)
        if m:
            out.setdefault(m.group(1), {})[m.group(2)] = _check_3d(x, f"{path}[{key}]")
    return out


def _meta_from_dict(meta: dict, where: str) -> KeypointMeta:
    try:
        layout = meta["layout_name"]
        num = int(meta["num_joints"])
        left, right = meta["keypoints_symmetry"]
        left, right = tuple(int(i) for i in left), tuple(int(i) for i in right)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(
            f"{where}: metadata must hold layout_name, num_joints and keypoints_symmetry ([left], [right]) ({e!r})"
        ) from None
    return _checked_meta(KeypointMeta(str(layout), num, left, right), where)


def _checked_meta(meta: KeypointMeta, where: str) -> KeypointMeta:
    if meta.layout_name not in LAYOUTS:
        raise ValueError(
            f"{where}: unsupported 2D layout {meta.layout_name!r} (supported: {sorted(LAYOUTS)}, 17 joints each)"
        )
    if meta.num_joints != len(LAYOUTS[meta.layout_name]):
        raise ValueError(f"{where}: layout {meta.layout_name!r} has 17 joints, metadata says {meta.num_joints}")
    return meta


def load_positions_2d(path: str | Path) -> tuple[Positions2D, KeypointMeta]:
    """2D keypoints, subject -> action -> [per camera float32 [T, J, 2 | 3] pixels], and the metadata."""
    path = Path(path)
    if _layout_of(path, "2d") == "legacy":
        keys = npz_keys(path)
        if "metadata" not in keys:
            raise ValueError(f"{path}: VideoPose3D-layout 2D file without 'metadata'")
        raw = load_npz(path, ["positions_2d", "metadata"])
        meta = _meta_from_dict(_as_dict(_object_item(raw["metadata"], f"{path}[metadata]"), path), str(path))
        root = _as_dict(_object_item(raw["positions_2d"], f"{path}[positions_2d]"), path)
        out: Positions2D = {}
        for subject, acts in root.items():
            acts = _as_dict(acts, f"{path}[{subject}]")
            out[subject] = {}
            for action, cams in acts.items():
                where = f"{path}[{subject}][{action}]"
                if not isinstance(cams, list | tuple):
                    raise ValueError(f"{where}: expected a list of per-camera arrays, got {type(cams).__name__}")
                out[subject][action] = [_check_2d(c, meta.num_joints, f"{where}[{i}]") for i, c in enumerate(cams)]
        return out, meta
    arrays = _flat_arrays(path)
    try:
        meta = KeypointMeta(
            str(arrays["metadata/layout_name"]),
            int(arrays["metadata/num_joints"]),
            tuple(int(i) for i in arrays["metadata/keypoints_left"]),
            tuple(int(i) for i in arrays["metadata/keypoints_right"]),
        )
    except KeyError as e:
        raise ValueError(f"{path}: flat 2D layout without metadata key {e}") from None
    meta = _checked_meta(meta, str(path))
    cams: dict[str, dict[str, dict[int, np.ndarray]]] = {}
    for key, x in arrays.items():
        m = _FLAT_2D.match(key)
        if m:
            cams.setdefault(m.group(1), {}).setdefault(m.group(2), {})[int(m.group(3))] = _check_2d(
                x, meta.num_joints, f"{path}[{key}]"
            )
    out = {}
    for subject, acts in cams.items():
        out[subject] = {}
        for action, by_cam in acts.items():
            if sorted(by_cam) != list(range(len(by_cam))):
                raise ValueError(f"{path}[{subject}/{action}]: camera indices {sorted(by_cam)} are not 0..n-1")
            out[subject][action] = [by_cam[c] for c in range(len(by_cam))]
    return out, meta


def _flat_name(name: str, what: str) -> str:
    if not name or "/" in name or name == "metadata":
        raise ValueError(f"{what} name {name!r} cannot be stored in the flat layout (no '/', not 'metadata')")
    return name


def save_flat(
    path: str | Path,
    positions_3d: Positions3D | None = None,
    positions_2d: Positions2D | None = None,
    meta: KeypointMeta | None = None,
) -> None:
    """Write 3D and / or 2D data in the flat (pickle-free) npz layout; ``meta`` is required with 2D."""
    arrays: dict[str, np.ndarray] = {}
    for subject, acts in (positions_3d or {}).items():
        for action, x in acts.items():
            where = f"{_flat_name(subject, 'subject')}/{_flat_name(action, 'action')}"
            arrays[f"{where}/positions_3d"] = _check_3d(np.asarray(x), where)
    if positions_2d:
        if meta is None:
            raise ValueError("save_flat: 2D data need their KeypointMeta")
        meta = _checked_meta(meta, "save_flat")
        arrays["metadata/layout_name"] = np.array(meta.layout_name)
        arrays["metadata/num_joints"] = np.array(meta.num_joints, np.int64)
        arrays["metadata/keypoints_left"] = np.array(meta.keypoints_left, np.int64)
        arrays["metadata/keypoints_right"] = np.array(meta.keypoints_right, np.int64)
        for subject, acts in positions_2d.items():
            for action, per_cam in acts.items():
                where = f"{_flat_name(subject, 'subject')}/{_flat_name(action, 'action')}"
                for c, x in enumerate(per_cam):
                    arrays[f"{where}/cam{c}/positions_2d"] = _check_2d(np.asarray(x), meta.num_joints, where)
    if not arrays:
        raise ValueError("save_flat: nothing to write")
    # A file handle, so that numpy does not append '.npz' to the name.
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def convert(in_3d: str | Path, in_2d: str | Path, out: str | Path) -> dict[str, int]:
    """Read a 3D and a 2D file (either layout) and write both into one flat npz.

    Returns counts: subjects, 3D sequences (subject-action pairs), 2D
    sequences (subject-action-camera triples).
    """
    pos3d = load_positions_3d(in_3d)
    pos2d, meta = load_positions_2d(in_2d)
    save_flat(out, pos3d, pos2d, meta)
    return {
        "subjects": len(set(pos3d) | set(pos2d)),
        "sequences_3d": sum(len(a) for a in pos3d.values()),
        "sequences_2d": sum(len(c) for a in pos2d.values() for c in a.values()),
    }


# ---------------------------------------------------------------------------
# Cameras
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class CameraTable:
    """Cameras of a calibration JSON: ``ids`` in index order, per-subject cameras in that order."""

    ids: tuple[str, ...]
    cameras: Mapping[str, tuple[Camera, ...]]

    def get(self, subject: str, index: int) -> Camera:
        if subject not in self.cameras:
            raise ValueError(f"no camera extrinsics for subject {subject!r} (have {sorted(self.cameras)})")
        if not 0 <= index < len(self.ids):
            raise ValueError(f"camera index {index} out of range: the table has {len(self.ids)} cameras {self.ids}")
        return self.cameras[subject][index]


def _json_array(x, shape_ok: tuple[tuple[int, ...], ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: not a numeric array") from None
    if a.shape not in shape_ok:
        raise ValueError(f"{where}: shape {a.shape}, expected one of {list(shape_ok)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: non-finite values")
    return a


def _field(table: dict, key: str, where: str):
    if not isinstance(table, dict) or key not in table:
        raise ValueError(f"{where}: missing key {key!r}")
    return table[key]


def camera_from_h36m(K, dist, R, t_mm, image_size=DEFAULT_IMAGE_SIZE, where: str = "camera") -> Camera:
    """Our Camera from Human3.6M-style parameters.

    Args:
      K: [3, 3] intrinsics (no skew). dist: (k1, k2, p1, p2, k3); p1, p2
        are dropped (module docstring). R: [3, 3] world->camera rotation.
      t_mm: [3] or [3, 1] world->camera translation in millimetres
        (``p_cam_mm = R @ p_world_mm + t_mm``). image_size: (w, h) pixels.
    """
    K = _json_array(K, ((3, 3),), f"{where}: calibration_matrix")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or K[0, 1] != 0 or K[1, 0] != 0 or not np.allclose(K[2], [0, 0, 1]):
        raise ValueError(f"{where}: calibration_matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    dist = _json_array(dist, ((5,),), f"{where}: distortion (k1, k2, p1, p2, k3)")
    R = _json_array(R, ((3, 3),), f"{where}: R")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: R is not a rotation matrix (R R^T = I, det +1)")
    t = _json_array(t_mm, ((3,), (3, 1)), f"{where}: t").reshape(3) / MM
    size = _json_array(image_size, ((2,),), f"{where}: image_size")
    if np.any(size <= 0):
        raise ValueError(f"{where}: image_size must be positive (w, h), got {size.tolist()}")
    k1, k2, _, _, k3 = dist
    return make_camera(K[0, 0], K[1, 1], K[0, 2], K[1, 2], size[0], size[1], R, t, np.array([k1, k2, 0.0, 0.0, k3]))


def load_cameras(path: str | Path, image_size=DEFAULT_IMAGE_SIZE) -> CameraTable:
    """Cameras of a ``camera-parameters.json``-layout file (module docstring), per subject."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    intr = _field(doc, "intrinsics", str(path))
    extr = _field(doc, "extrinsics", str(path))
    if not isinstance(intr, dict) or not intr or not isinstance(extr, dict) or not extr:
        raise ValueError(f"{path}: 'intrinsics' and 'extrinsics' must be non-empty objects")
    ids = tuple(sorted(intr))
    for cid in ids:
        if not isinstance(intr[cid], dict):
            raise ValueError(f"{path}: intrinsics/{cid} must be an object")
    cameras = {}
    for subject, per_cam in extr.items():
        cams = []
        for cid in ids:
            where = f"{path}: {subject}/{cid}"
            ext = _field(per_cam, cid, f"{path}: extrinsics/{subject}")
            i = intr[cid]
            cams.append(
                camera_from_h36m(
                    _field(i, "calibration_matrix", f"{path}: intrinsics/{cid}"),
                    i.get("distortion", [0.0] * 5),
                    _field(ext, "R", where),
                    _field(ext, "t", where),
                    i.get("image_size", image_size),
                    where,
                )
            )
        cameras[subject] = tuple(cams)
    return CameraTable(ids, cameras)


# ---------------------------------------------------------------------------
# Resampling
# ---------------------------------------------------------------------------
def _resample_weights(n: int, fps_in: float, fps_out: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame k of the output sits at time k / fps_out; its neighbours i0, i1 and weight w of i1."""
    if not (fps_in > 0 and fps_out > 0):
        raise ValueError(f"frame rates must be positive, got {fps_in} -> {fps_out}")
    # Output frames k with k / fps_out <= (n - 1) / fps_in; the epsilon keeps
    # exact multiples (50 -> 25) from losing their last frame to rounding.
    n_out = int(np.floor((n - 1) * fps_out / fps_in + 1e-9)) + 1
    s = np.arange(n_out) * (fps_in / fps_out)
    i0 = np.minimum(np.floor(s + 1e-9).astype(np.int64), n - 1)
    w = np.clip(s - i0, 0.0, 1.0)
    w[w < 1e-9] = 0.0
    return i0, np.minimum(i0 + 1, n - 1), w


def resample_linear(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """[T, ...] sampled at fps_in -> [T', ...] at fps_out, linear in time; frame 0 kept.

    T' = floor((T - 1) fps_out / fps_in) + 1: output frames never extrapolate
    past the last input frame (20 frames at 50 fps -> 12 at 30 fps).
    """
    x = np.asarray(x)
    if x.shape[0] == 0:
        raise ValueError("cannot resample an empty sequence")
    i0, i1, w = _resample_weights(x.shape[0], fps_in, fps_out)
    w = w.reshape((-1,) + (1,) * (x.ndim - 1))
    return ((1.0 - w) * x[i0] + w * x[i1]).astype(x.dtype)


def resample_keypoints(
    kp2d: np.ndarray, conf: np.ndarray, fps_in: float, fps_out: float
) -> tuple[np.ndarray, np.ndarray]:
    """Resample keypoints [T, L, 2] and confidences [T, L] like :func:`resample_linear`.

    Pixels are interpolated linearly (as the 3D joints are, so 2D and 3D stay
    aligned frame for frame; projection is not linear, but the difference is
    second order in the motion over 20 ms). An interpolated point's
    confidence is the smaller of its two neighbours', so a point missing in
    either is missing (its pixels are set to 0).
    """
    kp2d, conf = np.asarray(kp2d), np.asarray(conf)
    if kp2d.shape[:2] != conf.shape or kp2d.shape[0] == 0:
        raise ValueError(f"keypoints {kp2d.shape} and confidences {conf.shape} must be [T, L, 2] and [T, L], T > 0")
    i0, i1, w = _resample_weights(kp2d.shape[0], fps_in, fps_out)
    c = np.where((w > 0)[:, None], np.minimum(conf[i0], conf[i1]), conf[i0])
    kp = (1.0 - w[:, None, None]) * kp2d[i0] + w[:, None, None] * kp2d[i1]
    kp = np.where((c > 0)[..., None], kp, 0.0)
    return kp.astype(np.float32), c.astype(np.float32)


# ---------------------------------------------------------------------------
# Sequences for evaluation
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Sequence:
    """One (subject, action, camera) clip, 2D and 3D aligned at ``fps``.

    joints3d: [T, 17, 3] Human3.6M-17 joints (``H36M17_NAMES``), world frame
    (z up), metres. kp2d: [T, 23, 2] our landmarks, pixels; conf: [T, 23].
    camera: world->camera (metres) with intrinsics. num_truncated: 50-fps
    frames dropped from the end of the longer of the 2D and 3D streams.
    """

    subject: str
    action: str
    camera_index: int
    camera_id: str
    joints3d: np.ndarray
    kp2d: np.ndarray
    conf: np.ndarray
    camera: Camera
    fps: float
    layout: str
    num_truncated: int


def _base_action(name: str) -> str:
    """'Walking 1' -> 'Walking': the preprocessed files number repeated takes."""
    return re.sub(r" \d+$", "", name)


def _as_names(x, what: str) -> tuple[str, ...]:
    names = (x,) if isinstance(x, str) else tuple(x)
    if not names or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{what} must be a non-empty list of names, got {x!r}")
    return names


def load_sequences(
    path_3d: str | Path,
    path_2d: str | Path,
    cameras_json: str | Path,
    subjects: Iterable[str] = ("S9", "S11"),
    actions: Iterable[str] | None = None,
    fps_out: float = 30.0,
    camera_indices: Iterable[int] | None = None,
    skip_known_bad: bool = True,
    proxy_conf: float = 1.0,
) -> list[Sequence]:
    """Evaluation clips: one :class:`Sequence` per (subject, action, camera).

    Args:
      path_3d, path_2d: the 3D and 2D files (either layout; the same flat
        file may be given for both). cameras_json: the calibration JSON.
      subjects: e.g. ("S9", "S11"), the standard test subjects.
      actions: action names to keep; a name also selects its numbered takes
        ("Walking" keeps "Walking" and "Walking 1"). None keeps all.
      fps_out: output frame rate; 3D and 2D (both 50 fps) are resampled by
        linear interpolation from the same frame 0 (:func:`resample_linear`).
      camera_indices: cameras to use (default all of the 2D file's).
      skip_known_bad: skip ``KNOWN_BAD`` (S11 "Directions" camera 0).
      proxy_conf: passed to :func:`to_landmarks`.
    Returns clips sorted by subject order, action name, camera index.
    Raises FileNotFoundError for missing files, ValueError (with the reason)
    for anything missing or malformed.
    """
    subjects = _as_names(subjects, "subjects")
    wanted = None if actions is None else _as_names(actions, "actions")
    if not fps_out > 0:
        raise ValueError(f"fps_out must be positive, got {fps_out}")
    pos3d = load_positions_3d(path_3d)
    pos2d, meta = load_positions_2d(path_2d)
    table = load_cameras(cameras_json)
    for s in subjects:
        for name, have in (("3D file", pos3d), ("2D file", pos2d), ("camera file", table.cameras)):
            if s not in have:
                raise ValueError(f"subject {s!r} is not in the {name} (has {sorted(have)})")
    used: set[str] = set()
    out = []
    for s in subjects:
        for action in sorted(pos3d[s]):
            if wanted is not None:
                hit = [w for w in wanted if w in (action, _base_action(action))]
                if not hit:
                    continue
                used.update(hit)
            if action not in pos2d[s]:
                raise ValueError(f"{s}/{action} has 3D but no 2D keypoints (2D actions: {sorted(pos2d[s])})")
            per_cam = pos2d[s][action]
            cams = range(len(per_cam)) if camera_indices is None else tuple(int(c) for c in camera_indices)
            for c in cams:
                if not 0 <= c < len(per_cam):
                    raise ValueError(f"{s}/{action}: camera index {c} not in the 2D file ({len(per_cam)} cameras)")
                if skip_known_bad and (s, action, c) in KNOWN_BAD:
                    continue
                j = pos3d[s][action]
                j = j[:, H36M17_FROM_32] if j.shape[1] == 32 else j
                k = per_cam[c]
                n = min(len(j), len(k))
                if n == 0:
                    raise ValueError(f"{s}/{action}/camera {c}: no frames (3D {len(j)}, 2D {len(k)})")
                kp, conf = to_landmarks(k[:n], meta.layout_name, proxy_conf)
                kp, conf = resample_keypoints(kp, conf, FPS, fps_out)
                out.append(
                    Sequence(
                        subject=s,
                        action=action,
                        camera_index=c,
                        camera_id=table.ids[c],
                        joints3d=resample_linear(j[:n], FPS, fps_out),
                        kp2d=kp,
                        conf=conf,
                        camera=table.get(s, c),
                        fps=float(fps_out),
                        layout=meta.layout_name,
                        num_truncated=abs(len(j) - len(k)),
                    )
                )
    if wanted is not None:
        missing = [w for w in wanted if w not in used]
        if missing:
            known = sorted({a for s in subjects for a in pos3d[s]})
            raise ValueError(f"actions {missing} match nothing for subjects {list(subjects)} (actions: {known})")
    return out


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mjxmocap.datasets.h36m",
        description="Human3.6M preprocessed files (user-supplied) -> our pickle-free flat npz layout.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    cv = sub.add_parser("convert", help="write IN_3D and IN_2D (either layout) into one flat npz OUT")
    cv.add_argument("in_3d", help="3D file, e.g. data_3d_h36m.npz")
    cv.add_argument("in_2d", help="2D file, e.g. data_2d_h36m_cpn_ft_h36m_dbb.npz")
    cv.add_argument("out", help="output .npz (flat layout)")
    a = ap.parse_args(argv)
    try:
        counts = convert(a.in_3d, a.in_2d, a.out)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(
        f"wrote {a.out}: {counts['subjects']} subjects, {counts['sequences_3d']} 3D sequences, "
        f"{counts['sequences_2d']} 2D sequences"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
