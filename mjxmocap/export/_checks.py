"""Input validation shared by the writers: numpy arrays of the expected shape, or a clear ValueError."""

from __future__ import annotations

import numpy as np

from mjxmocap.body import skeleton as sk


def frames_array(name: str, x, tail: tuple[int, ...], num_frames: int | None = None, dtype=np.float64) -> np.ndarray:
    """``x`` as a finite array ``[T, *tail]`` (T = ``num_frames`` when given), or ValueError naming ``name``."""
    a = np.asarray(x)
    want = f"[{'T' if num_frames is None else num_frames}{''.join(f', {d}' for d in tail)}]"
    if a.ndim != 1 + len(tail) or a.shape[1:] != tail:
        raise ValueError(f"{name} must be {want}, got shape {a.shape}")
    if num_frames is not None and a.shape[0] != num_frames:
        raise ValueError(f"{name} has {a.shape[0]} frames, expected {num_frames} (one row per frame)")
    a = a.astype(dtype)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))[0, 0]
        raise ValueError(f"{name} has non-finite values (first at frame {bad})")
    return a


def bool_frames(name: str, x, tail: tuple[int, ...], num_frames: int) -> np.ndarray:
    """``x`` as a bool array ``[T, *tail]``; accepts bool or 0/1 values only."""
    a = frames_array(name, x, tail, num_frames, dtype=np.asarray(x).dtype)
    if a.dtype != np.bool_:
        if not np.all((a == 0) | (a == 1)):
            raise ValueError(f"{name} must be bool (or 0/1), got values {np.unique(a)[:5]}")
        a = a.astype(np.bool_)
    return a


def positive_fps(fps) -> float:
    f = float(fps)
    if not np.isfinite(f) or f <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    return f


def rotation_frames(name: str, x, num_frames: int | None = None, atol: float = 1e-3) -> np.ndarray:
    """Local rotations ``[T, 24, 3, 3]`` that are proper rotations within ``atol``."""
    r = frames_array(name, x, (sk.NUM_JOINTS, 3, 3), num_frames)
    err = np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max(axis=(-2, -1))
    det = np.linalg.det(r)
    bad = (err > atol) | (det < 0)
    if np.any(bad):
        t, j = np.argwhere(bad)[0]
        raise ValueError(
            f"{name}[{t}, {j}] ({sk.JOINT_NAMES[j]}) is not a rotation matrix (|R R^T - I| = {err[t, j]:.2g}, "
            f"det = {det[t, j]:.3g})"
        )
    return r
