"""The common output of every mocap loader: a :class:`SourceMotion`.

A SourceMotion is the source skeleton as the file describes it, converted to
*our* world frame (z up, metres; +x is the source's rest-pose forward and +y
its left) but not yet mapped onto our skeleton. Every loader returns one, so
retargeting (``retarget.py``) only has to know the joint names of each source
skeleton.

Conventions:
- ``positions[t, j]`` is the global position of joint ``j`` (the point about
  which its rotation turns its children; end sites are joints with no
  rotation of their own).
- ``rotations[t, j]`` (optional) is joint ``j``'s global rotation *relative to
  the rest pose*: identity when every local rotation of the file is zero, so
  that ``positions[t, c] - positions[t, j] = rotations[t, j] @ (rest[c] -
  rest[j])`` for a child ``c`` of ``j``.
- ``rest_positions[j]`` (optional): the pose with every local rotation zero,
  root at the origin, same axes and units.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

# Axis changes from source world frames to ours, as rotation matrices W with
# v_ours = W @ v_source (all proper rotations, det = +1).
# y-up, subject facing +z, left +x (CMU ASF/AMC and CMU BVH):
#   ours x (fwd) = src z, ours y (left) = src x, ours z (up) = src y.
W_YUP_FACING_Z = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# y-up, facing +x, right +z (DeepMimic): ours = (x, -z, y).
W_YUP_FACING_X = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

# CMU's ASF "length 0.45" unit: metres = value / 0.45 * 0.0254 (CMU FAQ).
CMU_UNIT_M = 0.0254 / 0.45


@dataclasses.dataclass(frozen=True)
class SourceMotion:
    """A mocap clip on its own skeleton, in our world frame (z up, metres).

    Fields: name; joint_names [J]; parents [J] (-1 for the root, parents[j] <
    j); positions [T, J, 3]; fps; rotations [T, J, 3, 3] or None;
    rest_positions [J, 3] or None; meta (free-form, JSON-able).
    """

    name: str
    joint_names: tuple[str, ...]
    parents: np.ndarray
    positions: np.ndarray
    fps: float
    rotations: np.ndarray | None = None
    rest_positions: np.ndarray | None = None
    meta: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        j = len(self.joint_names)
        parents = np.asarray(self.parents)
        if parents.shape != (j,) or parents[0] != -1 or any(parents[i] >= i or parents[i] < 0 for i in range(1, j)):
            raise ValueError(f"{self.name}: parents must be [J={j}] in topological order with parents[0] = -1")
        if len(set(self.joint_names)) != j:
            raise ValueError(f"{self.name}: duplicate joint names")
        p = self.positions
        if p.ndim != 3 or p.shape[1:] != (j, 3) or p.shape[0] < 2:
            raise ValueError(f"{self.name}: positions must be [T>=2, {j}, 3], got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"{self.name}: positions contain non-finite values")
        if self.rotations is not None and self.rotations.shape != (p.shape[0], j, 3, 3):
            raise ValueError(f"{self.name}: rotations must be [T, J, 3, 3], got {self.rotations.shape}")
        if self.rest_positions is not None and self.rest_positions.shape != (j, 3):
            raise ValueError(f"{self.name}: rest_positions must be [J, 3], got {self.rest_positions.shape}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{self.name}: fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"{self.name}: no joint {name!r}; joints are {self.joint_names}") from None


# ---------------------------------------------------------------------------
# numpy helpers shared by the loaders
# ---------------------------------------------------------------------------


def forward_kinematics_np(
    local_rots: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray, parents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Tree FK: local_rots [T, J, 3, 3], root_pos [T, 3], offsets [J, 3] -> (pos, glob) [T,J,3], [T,J,3,3]."""
    t, j = local_rots.shape[:2]
    glob = np.empty_like(local_rots)
    pos = np.empty((t, j, 3), dtype=local_rots.dtype)
    glob[:, 0] = local_rots[:, 0]
    pos[:, 0] = root_pos
    for i in range(1, j):
        p = parents[i]
        glob[:, i] = glob[:, p] @ local_rots[:, i]
        pos[:, i] = pos[:, p] + glob[:, p] @ offsets[i]
    return pos, glob


def rest_from_offsets(offsets: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Rest positions [J, 3] of a tree from its offsets [J, 3] (root at origin)."""
    rest = np.zeros_like(offsets)
    for i in range(1, len(parents)):
        rest[i] = rest[parents[i]] + offsets[i]
    return rest


def change_axes(
    w: np.ndarray, positions: np.ndarray, rotations: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Express positions [..., 3] and rest-relative global rotations [..., 3, 3] in a new frame v' = W v."""
    positions = positions @ w.T
    if rotations is not None:
        rotations = w @ rotations @ w.T
    return positions, rotations


def uniform_times(num_frames: int, fps: float) -> np.ndarray:
    return np.arange(num_frames) / fps


def resample_linear(times: np.ndarray, values: np.ndarray, new_times: np.ndarray) -> np.ndarray:
    """Piecewise-linear resampling of values [T, ...] given at increasing times [T]."""
    if np.any(np.diff(times) <= 0):
        raise ValueError("resample: times must be strictly increasing")
    flat = values.reshape(values.shape[0], -1)
    idx = np.clip(np.searchsorted(times, new_times, side="right") - 1, 0, len(times) - 2)
    w = ((new_times - times[idx]) / (times[idx + 1] - times[idx]))[:, None]
    w = np.clip(w, 0.0, 1.0)
    out = flat[idx] * (1 - w) + flat[idx + 1] * w
    return out.reshape((len(new_times),) + values.shape[1:])


def resample_rotations(times: np.ndarray, rotmats: np.ndarray, new_times: np.ndarray) -> np.ndarray:
    """Slerp of rotations [T, J, 3, 3] given at increasing times [T] -> [T', J, 3, 3]."""
    t, j = rotmats.shape[:2]
    if t < 2:
        raise ValueError("resample: rotations need at least 2 frames")
    if np.any(np.diff(times) <= 0):
        raise ValueError("resample: times must be strictly increasing")
    new_times = np.clip(new_times, times[0], times[-1])
    # All joints at once (scipy's Slerp takes one sequence at a time): shortest-arc quaternion
    # slerp between the two frames around each new time, what Slerp computes.
    q = Rotation.from_matrix(np.asarray(rotmats, np.float64).reshape(-1, 3, 3)).as_quat().reshape(t, j, 4)
    idx = np.clip(np.searchsorted(times, new_times, side="right") - 1, 0, t - 2)
    w = ((new_times - times[idx]) / (times[idx + 1] - times[idx]))[:, None, None]
    q0, q1 = q[idx], q[idx + 1]
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    theta = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-9  # (almost) the same rotation: linear weights
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    out = a * q0 + b * q1
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return Rotation.from_quat(out.reshape(-1, 4)).as_matrix().reshape(len(new_times), j, 3, 3)


def resample_source(src: SourceMotion, fps: float) -> SourceMotion:
    """Resample a SourceMotion to a new frame rate (positions linear, rotations slerp).

    With rotations available, positions are interpolated linearly too (not
    recomputed by FK): at 60-120 fps source rates the difference is far below
    a millimetre.
    """
    if abs(src.fps - fps) < 1e-9:
        return src
    times = uniform_times(src.num_frames, src.fps)
    n_new = int(np.floor(times[-1] * fps + 1e-6)) + 1
    new_times = np.arange(n_new) / fps
    pos = resample_linear(times, src.positions, new_times)
    rots = None if src.rotations is None else resample_rotations(times, src.rotations, new_times)
    return dataclasses.replace(src, positions=pos.astype(np.float32), rotations=rots, fps=float(fps))
