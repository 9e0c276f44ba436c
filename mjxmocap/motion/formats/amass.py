"""AMASS-style SMPL / SMPL-H npz (supplied by users who hold the licence).

Keys: ``poses [T, 156]`` (SMPL-H: 22 body joints + 2 x 15 hand joints) or
``[T, 72]`` (SMPL: 24 joints), axis-angle, joint 0 the global orientation;
``trans [T, 3]`` (z-up world); ``betas``; ``mocap_framerate`` (or
``mocap_frame_rate``).

SMPL's 24 joints have our skeleton's topology and order, so the rotations map
one to one. SMPL's body frame is x-left, y-up, z-forward; ours is x-forward,
y-left, z-up: with B (v_ours = B v_smpl) the local rotations become
L_ours = B L_smpl B^T, and the root R_ours = R_smpl B^T (AMASS's world is
z-up already). SMPL-H has no ``*_hand`` joints (its fingers replace them): our
hands get identity there.

No SMPL model file is used (we never ship or load one): the SourceMotion's
positions are our skeleton's FK at ``shape`` (default DEFAULT_SHAPE), with
the pelvis placed at ``trans + PELVIS_REST_SMPL``, the neutral SMPL
template's pelvis joint J0 (betas shift it by a centimetre or so). SMPL turns
the root about J0, so J0 itself is not rotated by the root orientation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.body import skeleton as sk
from mjxmocap.motion.source import SourceMotion, forward_kinematics_np, rest_from_offsets

B_SMPL_TO_OURS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
PELVIS_REST_SMPL = np.array([-0.0022, -0.2408, 0.0286])  # metres, SMPL body frame (neutral template)


def smpl_to_local_rotmats(poses: np.ndarray) -> np.ndarray:
    """poses [T, 72 or 156] axis-angle -> our local rotations [T, 24, 3, 3] (joint 0 global)."""
    t, n = poses.shape
    if n not in (72, 156):
        raise ValueError(f"poses must be [T, 72] (SMPL) or [T, 156] (SMPL-H), got [T, {n}]")
    n_body = 24 if n == 72 else 22
    aa = poses[:, : 3 * n_body].reshape(t, n_body, 3)
    r = Rotation.from_rotvec(aa.reshape(-1, 3)).as_matrix().reshape(t, n_body, 3, 3)
    b = B_SMPL_TO_OURS
    local = np.tile(np.eye(3), (t, sk.NUM_JOINTS, 1, 1))
    local[:, 1:n_body] = b @ r[:, 1:] @ b.T
    local[:, 0] = r[:, 0] @ b.T
    return local


def load_amass(path, shape=sk.DEFAULT_SHAPE, name: str | None = None) -> SourceMotion:
    path = Path(path)
    try:
        return _load(path, shape, name)
    except ValueError as e:
        if "allow_pickle" in str(e):  # object arrays: refused, never unpickled
            raise ValueError(f"{path}: cannot read as a plain npz without pickle ({e})") from None
        raise


def _load(path: Path, shape, name) -> SourceMotion:
    with np.load(path, allow_pickle=False) as data:
        for k in ("poses", "trans"):
            if k not in data.files:
                raise ValueError(f"{path}: AMASS npz lacks {k!r} (has {sorted(data.files)})")
        rate_key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in data.files), None)
        if rate_key is None:
            raise ValueError(f"{path}: AMASS npz lacks 'mocap_framerate'")
        poses = np.asarray(data["poses"], np.float64)
        trans = np.asarray(data["trans"], np.float64)
        fps = float(data[rate_key])
        betas = np.asarray(data["betas"], np.float64).ravel().tolist() if "betas" in data.files else []
    if poses.ndim != 2 or trans.shape != (poses.shape[0], 3):
        raise ValueError(f"{path}: poses {poses.shape} and trans {trans.shape} must be [T, 72|156] and [T, 3]")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(trans))):
        raise ValueError(f"{path}: non-finite poses or trans")
    try:
        local = smpl_to_local_rotmats(poses)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    pelvis = trans + PELVIS_REST_SMPL
    offsets = sk.scaled_offsets(shape)
    pos, glob = forward_kinematics_np(local, pelvis, offsets, sk.PARENTS)
    return SourceMotion(
        name=name or path.stem,
        joint_names=sk.JOINT_NAMES,
        parents=sk.PARENTS.copy(),
        positions=pos.astype(np.float32),
        fps=fps,
        rotations=glob.astype(np.float32),
        rest_positions=rest_from_offsets(offsets, sk.PARENTS),
        meta={"format": "amass", "file": str(path), "skeleton": "smpl", "betas": betas},
    )
