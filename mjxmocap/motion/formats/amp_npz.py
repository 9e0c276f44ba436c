"""AMP humanoid motion files (IsaacGymEnvs ``amp_humanoid_*``, converted to npz).

Keys: ``rotation [T, 15, 4]`` joint quaternions (x, y, z, w), local to the
parent when ``is_local`` is true (global otherwise); ``root_translation [T,
3]``; ``fps``; ``node_names [15]``; ``parent_indices [15]``;
``local_translation [15, 3]`` rest offsets of each body from its parent. The
world is z-up and the rest body faces +x with its left on +y, which is our
frame already. Rest pose: arms hanging down, legs straight.

The 15-body skeleton has no toes and no head top; we add two end sites
(``left_toe`` / ``right_toe``) at the ball of the foot, fixed in the foot
frame (the foot boxes of ``amp_humanoid.xml`` span x in [-0.04, 0.13] with the
sole 0.05 below the ankle), so the foot's pitch reaches the retargeting.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.motion.source import SourceMotion, forward_kinematics_np, rest_from_offsets

TOE_OFFSET = np.array([0.11, 0.0, -0.035])  # ball of the foot in the foot frame, metres
_REQUIRED = ("rotation", "root_translation", "fps", "node_names", "parent_indices", "local_translation")


def load_amp_npz(path, name: str | None = None) -> SourceMotion:
    path = Path(path)
    try:
        return _load(path, name)
    except ValueError as e:
        if "allow_pickle" in str(e):  # object arrays: refused, never unpickled
            raise ValueError(f"{path}: cannot read as a plain npz without pickle ({e})") from None
        raise


def _load(path: Path, name) -> SourceMotion:
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in _REQUIRED if k not in data.files]
        if missing:
            raise ValueError(f"{path}: AMP npz lacks keys {missing} (has {sorted(data.files)})")
        quat = np.asarray(data["rotation"], np.float64)
        trans = np.asarray(data["root_translation"], np.float64)
        fps = float(data["fps"])
        names = [str(n) for n in data["node_names"]]
        parents = np.asarray(data["parent_indices"], np.int32)
        offsets = np.asarray(data["local_translation"], np.float64)
        is_local = bool(data["is_local"]) if "is_local" in data.files else True
    t, j = quat.shape[:2] if quat.ndim == 3 else (0, 0)
    if quat.ndim != 3 or quat.shape[2] != 4 or j != len(names):
        raise ValueError(f"{path}: rotation must be [T, {len(names)}, 4], got {quat.shape}")
    if trans.shape != (t, 3) or offsets.shape != (j, 3) or parents.shape != (j,):
        raise ValueError(f"{path}: inconsistent shapes root_translation {trans.shape}, local_translation "
                         f"{offsets.shape}, parent_indices {parents.shape} for {j} joints, {t} frames")
    norms = np.linalg.norm(quat, axis=-1)
    if not np.all(np.isfinite(quat)) or np.any(norms < 0.5) or np.any(norms > 1.5):
        raise ValueError(f"{path}: rotation holds non-unit or non-finite quaternions")
    rot = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(t, j, 3, 3)  # scipy: x, y, z, w
    if not is_local:
        glob = rot
        rot = glob.copy()
        for i in range(1, j):
            rot[:, i] = np.swapaxes(glob[:, parents[i]], -1, -2) @ glob[:, i]
    # End sites at the balls of the feet.
    for side in ("left", "right"):
        foot = names.index(f"{side}_foot") if f"{side}_foot" in names else None
        if foot is None:
            continue
        names.append(f"{side}_toe")
        parents = np.append(parents, foot).astype(np.int32)
        offsets = np.vstack([offsets, TOE_OFFSET])
        rot = np.concatenate([rot, np.tile(np.eye(3), (t, 1, 1, 1))], axis=1)
    pos, glob = forward_kinematics_np(rot, trans, offsets, parents)
    return SourceMotion(
        name=name or path.stem,
        joint_names=tuple(names),
        parents=parents,
        positions=pos.astype(np.float32),
        fps=fps,
        rotations=glob.astype(np.float32),
        rest_positions=rest_from_offsets(offsets, parents),
        meta={"format": "amp_npz", "file": str(path), "skeleton": "amp_humanoid"},
    )
