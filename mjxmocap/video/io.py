"""Reading videos (OpenCV) and resampling per-frame signals to the model's rate.

- :func:`read_video_info` opens a file, decodes its first frame and returns a
  :class:`VideoInfo`; every problem a user can cause (missing file, not a
  video, a video without frames) is a :class:`VideoError` with a one-line
  message.
- :func:`iter_frames` yields ``(index, frame)`` pairs, frames as RGB
  ``uint8 [H, W, 3]``; :func:`read_frames` stacks a short range.
- :func:`resample_indices` / :func:`resample_linear` resample arrays along
  axis 0 from the video's rate to another (the models run at
  ``MODEL_FPS`` = 30).

Conventions:
- Frame ``i`` of a video is shown at time ``i / fps`` seconds.
- The image size is that of the decoded frames, not the container's width
  and height: OpenCV applies the rotation stored in phone videos, so the
  decoded frames of a portrait clip are portrait.
- A frame rate that is missing or absurd (not finite, below ``MIN_FPS`` or
  above ``MAX_FPS``) falls back to ``DEFAULT_FPS`` = 30 with a
  :class:`VideoWarning`, as long as frames decode.
- A frame count the container does not give (or gives as 0 while frames
  decode) is found by decoding the whole file once.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

MODEL_FPS = 30.0
# Used when the container's frame rate is missing or absurd.
DEFAULT_FPS = 30.0
# Frame rates outside [MIN_FPS, MAX_FPS] count as absurd (e.g. a container
# reporting its time base, 90000, as the rate).
MIN_FPS = 1.0
MAX_FPS = 1000.0
# Output times within this many input frames of an input frame snap onto it
# (so that 60 -> 30 fps picks every other frame exactly).
_SNAP = 1e-6


class VideoError(ValueError):
    """A video (or detections file) that cannot be used; the message says why in one line."""


class VideoWarning(UserWarning):
    """Something odd about a video that was worked around (e.g. the frame-rate fallback)."""


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """fps (frames per second, after the fallback), num_frames, width, height (px), path."""

    fps: float
    num_frames: int
    width: int
    height: int
    path: Path

    @property
    def duration(self) -> float:
        """Seconds from the first to one frame past the last frame."""
        return self.num_frames / self.fps


def _open(path: str | Path) -> tuple[Path, cv2.VideoCapture]:
    path = Path(path)
    if not path.exists():
        raise VideoError(f"{path}: no such file")
    if path.is_dir():
        raise VideoError(f"{path}: is a directory, not a video file")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise VideoError(f"{path}: cannot be opened as a video (not a video file, a codec OpenCV lacks, or no frames)")
    return path, cap


def _valid_fps(fps: float) -> bool:
    return math.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS


def read_video_info(path: str | Path) -> VideoInfo:
    """Open ``path``, decode its first frame and return its :class:`VideoInfo`.

    Raises VideoError (one line) for a missing file, a directory, a file
    OpenCV cannot open as a video, and a video whose first frame does not
    decode (no frames). Warns (:class:`VideoWarning`) and uses
    ``DEFAULT_FPS`` when the frame rate is missing or absurd.
    """
    path, cap = _open(path)
    try:
        ok, frame = cap.read()
        if not ok or frame is None:
            raise VideoError(f"{path}: the video has no frames that can be decoded")
        height, width = frame.shape[:2]
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if count <= 0:
            # Containers without an index (some .webm, streams): count by decoding.
            count = 1
            while cap.grab():
                count += 1
    finally:
        cap.release()
    if not _valid_fps(fps):
        warnings.warn(
            f"{path}: frame rate {fps:g} is missing or implausible; assuming {DEFAULT_FPS:g} fps",
            VideoWarning,
            stacklevel=2,
        )
        fps = DEFAULT_FPS
    return VideoInfo(fps=fps, num_frames=count, width=int(width), height=int(height), path=path)


def iter_frames(
    path: str | Path, start: int = 0, stop: int | None = None, step: int = 1
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(index, frame)`` for frames ``index = start, start + step, ... < stop`` (RGB uint8 [H, W, 3]).

    Frames are decoded in order from the beginning (skipped ones are decoded
    and dropped), which is exact for every codec, unlike seeking. Iteration
    ends early, without error, where decoding stops (a container that
    over-reports its frame count).
    """
    if start < 0 or step < 1:
        raise ValueError(f"need start >= 0 and step >= 1, got start={start}, step={step}")
    if stop is not None and stop <= start:
        return
    path, cap = _open(path)
    try:
        for _ in range(start):
            if not cap.grab():
                return
        i = start
        while stop is None or i < stop:
            if (i - start) % step:
                if not cap.grab():
                    return
            else:
                ok, frame = cap.read()
                if not ok or frame is None:
                    return
                yield i, cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            i += 1
    finally:
        cap.release()


def read_frames(path: str | Path, start: int = 0, stop: int | None = None) -> np.ndarray:
    """Frames ``start <= index < stop`` stacked, [N, H, W, 3] RGB uint8 (mind the memory)."""
    frames = [f for _, f in iter_frames(path, start, stop)]
    if not frames:
        raise VideoError(f"{path}: no frames decoded in [{start}, {stop})")
    return np.stack(frames)


# ---------------------------------------------------------------------------
# Resampling to the model's frame rate.
# ---------------------------------------------------------------------------
def _check_fps(name: str, fps: float) -> float:
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"{name} must be a positive frame rate, got {fps}")
    return fps


def resample_indices(n_in: int, fps_in: float, fps_out: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear-interpolation indices for resampling ``n_in`` frames from ``fps_in`` to ``fps_out``.

    Output frame k is at time k / fps_out, for every such time within the
    input clip: n_out = floor((n_in - 1) * fps_out / fps_in) + 1 (1 for a
    single frame). Returns (i0 [n_out] int, i1 [n_out] int, w [n_out] float)
    with ``out[k] = (1 - w[k]) * x[i0[k]] + w[k] * x[i1[k]]``, ``i1 = i0 + 1``
    except at the last input frame (``i1 = i0``, w = 0). Equal rates give
    i0 = i1 = arange(n_in), w = 0.
    """
    n_in = int(n_in)
    if n_in < 1:
        raise ValueError(f"n_in must be >= 1, got {n_in}")
    ratio = _check_fps("fps_in", fps_in) / _check_fps("fps_out", fps_out)
    n_out = int(math.floor((n_in - 1) / ratio + _SNAP)) + 1
    s = np.arange(n_out) * ratio
    r = np.round(s)
    s = np.where(np.abs(s - r) < _SNAP, r, s)
    i0 = np.minimum(np.floor(s).astype(np.int64), n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    w = np.where(i1 > i0, s - i0, 0.0)
    return i0, i1, w


def resample_linear(x, fps_in: float, fps_out: float = MODEL_FPS) -> np.ndarray:
    """Resample an array [T, ...] along axis 0 from ``fps_in`` to ``fps_out`` by linear interpolation.

    For positions, pixels, confidences and other quantities that vary
    linearly. Rotations must not be interpolated entry by entry: resample
    them with slerp (``mjxmocap.motion.source.resample_rotations``, or
    ``mjxmocap.motion.retarget.resample_motion`` for a whole Motion). Masks
    (bool) are returned as floats in [0, 1]; threshold them as the use needs.
    NaNs spread to the output frames that interpolate from them.
    """
    x = np.asarray(x)
    if x.ndim == 0:
        raise ValueError("resample_linear needs an array with a time axis (axis 0)")
    i0, i1, w = resample_indices(x.shape[0], fps_in, fps_out)
    xf = x if np.issubdtype(x.dtype, np.floating) else x.astype(np.float64)
    w = w.reshape((-1,) + (1,) * (x.ndim - 1)).astype(xf.dtype)
    return (1 - w) * xf[i0] + w * xf[i1]
