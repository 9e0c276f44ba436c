"""DeepMimic reference motions (``humanoid3d_*.txt``, JSON).

``{"Loop": ..., "Frames": [[dt, root_pos(3), root_quat(4), chest(4),
neck(4), r_hip(4), r_knee(1), r_ankle(4), r_shoulder(4), r_elbow(1), l_hip(4),
l_knee(1), l_ankle(4), l_shoulder(4), l_elbow(1)], ...]}``: 44 numbers a frame,
quaternions (w, x, y, z) local to the parent, knees and elbows one angle
(radians) about the joint's z axis; ``dt`` is the time to the next frame.
World: y up, the rest body faces +x with its right on +z.

The file carries no skeleton: offsets below are those of DeepMimic's
``data/characters/humanoid3d.txt`` (the same numbers as the AMP humanoid's
``local_translation``). We add end sites at the wrists and at the balls of the
feet (fixed in the foot frame; DeepMimic's foot box spans x in [-0.04, 0.13]
with its sole 0.05 below the ankle).

Frames are resampled onto a uniform clock at ``round(1 / median dt)`` fps
(slerp), since a few files have an odd ``dt`` (e.g. the roll).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.motion.source import (
    W_YUP_FACING_X,
    SourceMotion,
    change_axes,
    forward_kinematics_np,
    resample_linear,
    resample_rotations,
    rest_from_offsets,
)

# name, parent, offset (DeepMimic frame: x fwd, y up, z right), number of dofs in a frame (4 quat, 1 angle, 0 fixed)
_SKELETON = (
    ("root", -1, (0.0, 0.0, 0.0), 4),
    ("chest", 0, (0.0, 0.236151, 0.0), 4),
    ("neck", 1, (0.0, 0.223894, 0.0), 4),
    ("right_hip", 0, (0.0, 0.0, 0.084887), 4),
    ("right_knee", 3, (0.0, -0.421546, 0.0), 1),
    ("right_ankle", 4, (0.0, -0.40987, 0.0), 4),
    ("right_shoulder", 1, (-0.02405, 0.2435, 0.18311), 4),
    ("right_elbow", 6, (0.0, -0.274788, 0.0), 1),
    ("left_hip", 0, (0.0, 0.0, -0.084887), 4),
    ("left_knee", 8, (0.0, -0.421546, 0.0), 1),
    ("left_ankle", 9, (0.0, -0.40987, 0.0), 4),
    ("left_shoulder", 1, (-0.02405, 0.2435, -0.18311), 4),
    ("left_elbow", 11, (0.0, -0.274788, 0.0), 1),
    # End sites (not in the frame data).
    ("right_wrist", 7, (0.0, -0.258947, 0.0), 0),
    ("left_wrist", 12, (0.0, -0.258947, 0.0), 0),
    ("right_toe", 5, (0.11, -0.035, 0.0), 0),
    ("left_toe", 10, (0.11, -0.035, 0.0), 0),
)
FRAME_SIZE = 1 + 3 + sum(d for *_, d in _SKELETON)  # 44


def load_deepmimic(path, name: str | None = None) -> SourceMotion:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a DeepMimic JSON motion ({e})") from None
    if not isinstance(doc, dict) or "Frames" not in doc:
        raise ValueError(f"{path}: JSON has no 'Frames' list")
    try:
        frames = np.asarray(doc["Frames"], dtype=np.float64)
    except (ValueError, TypeError):
        raise ValueError(f"{path}: 'Frames' rows have unequal lengths or non-numbers") from None
    if frames.ndim != 2 or frames.shape[1] != FRAME_SIZE or frames.shape[0] < 2:
        raise ValueError(f"{path}: 'Frames' must be [T>=2, {FRAME_SIZE}], got {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ValueError(f"{path}: 'Frames' contains non-finite values")
    dt = frames[:-1, 0]
    if np.any(dt <= 0):
        raise ValueError(f"{path}: every frame but the last needs dt > 0 (frame {int(np.argmin(dt))})")
    times = np.concatenate([[0.0], np.cumsum(dt)])
    fps = float(round(1.0 / np.median(dt)))

    t = len(frames)
    names = [n for n, *_ in _SKELETON]
    parents = np.array([p for _, p, _, _ in _SKELETON], np.int32)
    offsets = np.array([o for _, _, o, _ in _SKELETON])
    local = np.tile(np.eye(3), (t, len(names), 1, 1))
    root_pos = frames[:, 1:4]
    col = 4
    for i, (jname, _, _, ndof) in enumerate(_SKELETON):
        if ndof == 4:
            q = frames[:, col : col + 4]
            # Some files hold slightly denormalised quaternions (|q| = 0.81 in the roll): renormalise.
            if np.any(np.abs(np.linalg.norm(q, axis=-1) - 1.0) > 0.5):
                raise ValueError(f"{path}: joint {jname} has quaternions far from unit norm")
            local[:, i] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # w-first -> scipy x, y, z, w
        elif ndof == 1:
            local[:, i] = Rotation.from_rotvec(frames[:, col, None] * np.array([0.0, 0.0, 1.0])).as_matrix()
        col += ndof

    # Uniform clock: slerp the local rotations, linear root position.
    new_times = np.arange(int(np.floor(times[-1] * fps + 1e-6)) + 1) / fps
    # Rounded dt (0.008333 for 1/120) drifts by ~1 ms over a long clip: still uniform.
    uniform = np.max(np.abs(times - np.arange(t) / fps)) < 0.25 / fps
    if not uniform:
        local = resample_rotations(times, local, new_times)
        root_pos = resample_linear(times, root_pos, new_times)
    pos, glob = forward_kinematics_np(local, root_pos, offsets, parents)
    pos, glob = change_axes(W_YUP_FACING_X, pos, glob)
    return SourceMotion(
        name=name or path.stem,
        joint_names=tuple(names),
        parents=parents,
        positions=pos.astype(np.float32),
        fps=fps,
        rotations=glob.astype(np.float32),
        rest_positions=rest_from_offsets(offsets, parents) @ W_YUP_FACING_X.T,
        meta={"format": "deepmimic", "file": str(path), "skeleton": "deepmimic_humanoid", "loop": doc.get("Loop")},
    )
