"""Offline 2D pose per video frame: pick one person, follow them, fill the gaps.

MediaPipe Pose (BlazePose, 0.10.14, its model inside the wheel) finds one
person per image. :func:`detect_video` turns it into a single-person
tracker over a whole video:

1. **Pick.** With ``person_box`` (x0, y0, x1, y1 px in the first frame) the
   followed person is the one whose torso centre falls inside that box (the
   box grows by the gate allowance below while nobody is found in it).
   Otherwise the first ``acquire_seconds`` are *searched* every
   ``acquire_every`` frames: the model runs on the full frame and on
   overlapping square tiles (sides ``search_tiles`` x the shorter image
   side, about 50 % overlap), which finds people too small for one
   full-frame pass, and every confident pose is a candidate (duplicates
   from overlapping tiles, box IoU > 0.5, are merged, keeping a view not
   cut by its tile's edge). The pick over all searched frames is, by
   ``pick``:

   - ``"nearest"`` (default): the lowest bottom edge in the image, i.e. the
     person nearest the camera among those standing on the floor it sees
     (for a camera above the floor, the farther a standing person, the
     higher their feet appear). This is the person a floor-based physical
     model can explain; someone on a roof or a stage is not.
   - ``"largest"``: the largest box (area inside the image).

   If nobody is found in the window the search goes on, same stride, until
   someone is.

   In the demo clip (``assets/video/sports2d_demo.mp4``) a man stands on a
   rooftop from the first frame and a woman walks in on the grass from
   about frame 35. MediaPipe's own video mode on full frames locks on to
   the rooftop man (first found at frame 3), loses him when he flips off
   the roof (frame 169) and switches to the walker, then to him again
   (frame 202). By box size the two are alike (frame 60: man 210 x 406 px,
   walker 212 x 368 px), so ``"largest"`` picks the man; ``"nearest"``
   picks the walker (feet at y ~ 940 px against ~ 460 px) and follows her
   in frames 38-198, all the time she is in view. ``person_box=(585, 90,
   715, 470)`` follows the man on the roof and, patchily, through his flip,
   until he lands beyond the gate's reach (about frame 190).
2. **Follow.** Each frame, the model runs on a square crop of side
   ``crop_scale`` x the track's size, centred on the last detection's box;
   landmarks are mapped back to full-image pixels. (There is no velocity
   extrapolation: one wrong detection would send the crop, and the gate,
   towards someone else during the frames that follow it.) A pose is kept
   when at least ``min_landmarks`` of our 23 landmarks have
   visibility >= ``min_visibility`` and their mean visibility is
   >= ``min_pose_score``, and it passes the identity gate: its torso centre
   (mean of shoulders and hips) is within ``min(max_jump + max_speed *
   (dt - 1) / fps, max_jump_cap)`` track sizes of the last one, ``dt``
   frames after the last accepted detection (``max_jump`` covers one frame of
   motion and landmark noise, ``max_speed`` sizes per second, about a sprint,
   how far a person can get while unseen), and its size changed by less
   than a factor ``max_scale_change``. A pose that fails the gate is
   someone else (an identity switch): the crop is searched once more with
   that person blanked out, and if that finds nobody who passes, the frame
   counts as not detected and ``rejected`` is set.
   A pose's size is the larger side of the box around all 33 landmarks
   (MediaPipe places occluded and out-of-frame landmarks too, so it is
   steadier than a box of the visible ones); the track's size, the unit of
   the gate and of the crop, is a slow running average of it
   (``_SIZE_RATE``), so that a crouch or a tuck does not shrink the gate.
3. **Re-acquire.** After ``search_after`` frames without a detection the
   tile search runs every ``search_every`` frames, on the tiles that reach
   the region the gate allows; the candidate nearest the last position that
   passes the gate resumes the track. The gate is capped at
   ``max_jump_cap`` sizes, so a person who leaves and comes back far away,
   like anyone else far away, is not followed.
4. **Both directions.** Tracking runs forward from the pick to the end and
   backward from the first detection to the start (over at most the
   acquisition window), so frames before the picked one are covered.
5. **In chunks at once** (``workers`` > 1, long clips): the forward pass is
   cut into chunks tracked by several processes, each picking its person
   just before its share; a chunk is joined to the previous one only where
   both follow one person, and otherwise tracked again in sequence until
   they do (:func:`_track_chunks`).
6. **Fill.** :func:`fill_missing` interpolates landmarks and boxes linearly
   across frames without a detection and holds the edge values before the
   first and after the last one; their visibility is multiplied by
   ``conf_factor`` (0.5), or set to 0 in gaps longer than ``max_gap_s``
   (0.5 s), so that downstream weighting trusts them less or not at all.

Output conventions (:class:`Detections`): ``landmarks33`` are full-image
pixels x (right), y (down), pixel (0, 0) being the centre of the top-left
pixel as in ``camera.pinhole``, plus MediaPipe's relative depth z (hip
midpoint 0, negative nearer the camera) converted to pixels with the scale
of x (MediaPipe gives it in units of the width of the image it saw, here
the crop, whose size changes from frame to frame). ``visibility33`` is MediaPipe's visibility, 0 for points outside the
image. ``kp2d`` / ``conf`` are the same in our 23-landmark order
(``skeleton.MEDIAPIPE_TO_LANDMARKS``), ready for
``vision.features.make_features``.

The model is deterministic and runs per crop (``static_image_mode``), so a
run is reproducible; detections can be saved with :func:`save_detections`
(npz, no pickle) so a re-run skips this step.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import inspect
import math
import multiprocessing
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import ml_collections
import numpy as np
from tqdm.auto import tqdm

from mjxmocap._stderr import quiet_native_stderr
from mjxmocap.body import skeleton as sk
from mjxmocap.video.io import MODEL_FPS, VideoError, iter_frames, read_video_info, resample_indices

NUM_MP_LANDMARKS = 33
# MediaPipe indices of the shoulders and hips: their mean is the torso centre.
_TORSO = np.array([11, 12, 23, 24])
_OURS = sk.MEDIAPIPE_TO_LANDMARKS
# The gate's unit follows each detection's size at this rate (per detection),
# so a tuck, a crouch or a flip that shrinks the box does not shrink the gate.
_SIZE_RATE = 0.1
# Candidates from overlapping tiles with a larger box IoU are one person.
_NMS_IOU = 0.5
# Backward tracking re-reads frames in chunks of this many (bounded memory).
_REVERSE_CHUNK = 16
# Crops smaller than this (px) are not worth running the model on.
_MIN_CROP = 16
_FORMAT_VERSION = 1

# An estimator maps an RGB uint8 image [h, w, 3] to (landmarks [33, 3], visibility [33])
# in MediaPipe's normalised image coordinates (x, y in [0, 1] of w and h, z in
# units of w), or None when it finds nobody.
Estimator = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray] | None"]
Box = tuple[float, float, float, float]


class NoPersonError(VideoError):
    """No person, or too few frames with a person, in the video."""


# ---------------------------------------------------------------------------
# Result container and the steps after detection.
# ---------------------------------------------------------------------------
_ARRAY_FIELDS = ("landmarks33", "visibility33", "detected", "interpolated", "rejected", "person_box", "frame_time")


@dataclasses.dataclass(frozen=True)
class Detections:
    """Per-frame 2D pose of one person in a video (numpy arrays, read-only).

    Fields (T frames):
      landmarks33 [T, 33, 3]: full-image pixels x, y and MediaPipe z in pixels.
      visibility33 [T, 33]: MediaPipe visibility in [0, 1]; 0 outside the image,
        lowered on interpolated frames (see :func:`fill_missing`).
      detected [T] bool: the followed person was detected in that frame.
      interpolated [T] bool: the values were filled in (not detected).
      rejected [T] bool: someone was found near the track but failed the
        identity gate (a subset of ``~detected``).
      person_box [T, 4]: (x0, y0, x1, y1) px around all 33 landmarks; may reach
        outside the image for a person partly out of view.
      frame_time [T]: seconds from the start of the video.
      fps: frames per second of these rows; width, height: image size (px).
    ``kp2d`` [T, 23, 2] and ``conf`` [T, 23] are the same data in our landmark
    order. Undetected frames hold NaN landmarks until filled.
    """

    landmarks33: np.ndarray
    visibility33: np.ndarray
    detected: np.ndarray
    interpolated: np.ndarray
    rejected: np.ndarray
    person_box: np.ndarray
    frame_time: np.ndarray
    fps: float
    width: int
    height: int

    def __post_init__(self):
        cast = {
            "landmarks33": np.float32,
            "visibility33": np.float32,
            "person_box": np.float32,
            "frame_time": np.float64,
            "detected": bool,
            "interpolated": bool,
            "rejected": bool,
        }
        for name, dtype in cast.items():
            a = np.array(getattr(self, name), dtype=dtype)
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        t = self.landmarks33.shape[0]
        shapes = {
            "landmarks33": (t, NUM_MP_LANDMARKS, 3),
            "visibility33": (t, NUM_MP_LANDMARKS),
            "detected": (t,),
            "interpolated": (t,),
            "rejected": (t,),
            "person_box": (t, 4),
            "frame_time": (t,),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"Detections.{name} must have shape {shape}, got {getattr(self, name).shape}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"Detections.fps must be positive, got {self.fps}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Detections image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def num_frames(self) -> int:
        return int(self.landmarks33.shape[0])

    @property
    def kp2d(self) -> np.ndarray:
        """[T, 23, 2] pixels in our landmark order."""
        return self.landmarks33[:, _OURS, :2]

    @property
    def conf(self) -> np.ndarray:
        """[T, 23] confidences (visibility) in our landmark order."""
        return self.visibility33[:, _OURS]

    def in_image(self) -> np.ndarray:
        """[T, 23] bool: each of our landmarks lies inside the image (False where NaN)."""
        from mjxmocap.camera.pinhole import in_rectangle

        with np.errstate(invalid="ignore"):
            return np.asarray(in_rectangle(self.kp2d, self.width, self.height))


def _gap_lengths(detected: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(previous detected index or -1, next detected index or T, run length of each gap) per frame."""
    t = np.arange(detected.shape[0])
    prev = np.maximum.accumulate(np.where(detected, t, -1))
    nxt = np.minimum.accumulate(np.where(detected, t, detected.shape[0])[::-1])[::-1]
    return prev, nxt, np.where(detected, 0, nxt - prev - 1)


def fill_missing(det: Detections, *, max_gap_s: float = 0.5, conf_factor: float = 0.5) -> Detections:
    """Fill the frames without a detection; returns a new Detections.

    Landmarks and boxes are interpolated linearly between the detected frames
    on either side of a gap; before the first and after the last detection the
    edge values are held. Visibility is interpolated the same way and then
    multiplied by ``conf_factor`` in gaps of at most ``max_gap_s`` seconds
    (leading and trailing runs count as gaps) and set to 0 in longer ones.
    ``interpolated`` becomes ``~detected``. Only detected frames are read, so
    filling twice gives the same result. Raises NoPersonError when no frame
    is detected.
    """
    conf_factor = _number("conf_factor", conf_factor, 0, 1)
    max_gap_s = _number("max_gap_s", max_gap_s, 0)
    d = det.detected
    if not d.any():
        raise NoPersonError("no frame has a detected person; nothing to fill from")
    prev, nxt, gap = _gap_lengths(d)
    t_len = d.shape[0]
    p = np.where(prev < 0, nxt, prev)
    n = np.where(nxt >= t_len, p, nxt)
    span = np.maximum(n - p, 1)
    w = np.where(n > p, (np.arange(t_len) - p) / span, 0.0)

    def interp(a: np.ndarray) -> np.ndarray:
        ww = w.reshape((-1,) + (1,) * (a.ndim - 1))
        return ((1 - ww) * a[p] + ww * a[n]).astype(a.dtype)

    max_gap = max_gap_s * det.fps
    factor = np.where(d, 1.0, np.where(gap <= max_gap + 1e-9, conf_factor, 0.0))
    return dataclasses.replace(
        det,
        landmarks33=interp(det.landmarks33),
        visibility33=interp(det.visibility33) * factor[:, None],
        person_box=interp(det.person_box),
        interpolated=~d,
    )


def observed(det: Detections, *, max_gap_s: float = 0.5) -> np.ndarray:
    """[T] bool: False on the frames of gaps in the detection longer than ``max_gap_s`` seconds.

    Those are the frames :func:`fill_missing` gives zero confidence: the person
    is out of view or hidden for longer than the capture can bridge. The
    capture splits a clip at them (``capture.pipeline.observed_segments``);
    shorter gaps stay inside a segment, interpolated at lower confidence.
    """
    max_gap_s = _number("max_gap_s", max_gap_s, 0)
    _, _, gap = _gap_lengths(det.detected)
    return gap <= max_gap_s * det.fps + 1e-9


def trim(det: Detections) -> Detections:
    """The rows from the first to the last detected frame (``frame_time`` keeps the video clock)."""
    idx = np.flatnonzero(det.detected)
    if idx.size == 0:
        raise NoPersonError("no frame has a detected person; nothing to keep")
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    return dataclasses.replace(det, **{f: getattr(det, f)[sl] for f in _ARRAY_FIELDS})


def resample_detections(det: Detections, fps_out: float = MODEL_FPS) -> Detections:
    """Detections at another frame rate (linear in landmarks, visibility, boxes and time).

    An output frame between two input frames is ``detected`` when both are,
    ``interpolated`` / ``rejected`` when either is. Fill first: NaNs of
    unfilled frames spread to their neighbours.
    """
    i0, i1, w = resample_indices(det.num_frames, det.fps, fps_out)
    between = w > 0

    def lin(a: np.ndarray) -> np.ndarray:
        ww = w.reshape((-1,) + (1,) * (a.ndim - 1))
        return (1 - ww) * a[i0] + ww * a[i1]

    def both(a):
        return a[i0] & (~between | a[i1])

    def either(a):
        return a[i0] | (between & a[i1])

    return dataclasses.replace(
        det,
        landmarks33=lin(det.landmarks33),
        visibility33=lin(det.visibility33),
        person_box=lin(det.person_box),
        frame_time=lin(det.frame_time),
        detected=both(det.detected),
        interpolated=either(det.interpolated),
        rejected=either(det.rejected),
        fps=float(fps_out),
    )


def save_detections(path: str | Path, det: Detections) -> Path:
    """Write ``det`` to an .npz file (plain arrays, no pickle); returns the path written."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    arrays = {f: getattr(det, f) for f in _ARRAY_FIELDS}
    np.savez_compressed(
        path,
        format_version=np.int64(_FORMAT_VERSION),
        fps=np.float64(det.fps),
        image_size=np.array([det.width, det.height], np.int64),
        **arrays,
    )
    return path


def load_detections(path: str | Path) -> Detections:
    """Read a file written by :func:`save_detections`; VideoError (one line) if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"{path}: no such detections file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise VideoError(f"{path}: not a detections .npz file ({e})") from None
    need = ("format_version", "fps", "image_size", *_ARRAY_FIELDS)
    missing = [k for k in need if k not in data]
    if missing:
        raise VideoError(f"{path}: not a detections file (missing {', '.join(missing)})")
    if int(data["format_version"]) != _FORMAT_VERSION:
        raise VideoError(f"{path}: detections format {int(data['format_version'])}, expected {_FORMAT_VERSION}")
    try:
        w, h = (int(v) for v in data["image_size"])
        return Detections(**{f: data[f] for f in _ARRAY_FIELDS}, fps=float(data["fps"]), width=w, height=h)
    except (TypeError, ValueError) as e:
        raise VideoError(f"{path}: malformed detections ({e})") from None


# ---------------------------------------------------------------------------
# The MediaPipe estimator.
# ---------------------------------------------------------------------------
@contextlib.contextmanager
def mediapipe_estimator(model_complexity: int = 1, min_detection_confidence: float = 0.5) -> Iterator[Estimator]:
    """MediaPipe Pose as an :data:`Estimator` (per image, no temporal state); closes on exit.

    ``model_complexity`` 0, 1 or 2 (0.10.14 ships the models of 1; others may
    need a download, which fails offline). Its start-up banners are silenced.
    """
    try:
        import mediapipe as mp
    except ImportError:
        raise ModuleNotFoundError(
            "2D pose detection needs MediaPipe: pip install 'mjxmocap[video]' (mediapipe==0.10.14)"
        ) from None
    with quiet_native_stderr():
        pose = mp.solutions.pose.Pose(
            static_image_mode=True,
            model_complexity=model_complexity,
            smooth_landmarks=False,
            enable_segmentation=False,
            min_detection_confidence=min_detection_confidence,
        )
        # The graph starts (and logs) on its first image.
        pose.process(np.zeros((64, 64, 3), np.uint8))

    def estimate(image: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        with warnings.catch_warnings():
            # protobuf's deprecation notice on MediaPipe's result conversion.
            warnings.filterwarnings("ignore", message=".*GetPrototype", category=UserWarning)
            res = pose.process(image)
        if res.pose_landmarks is None:
            return None
        a = np.array([(p.x, p.y, p.z, p.visibility) for p in res.pose_landmarks.landmark], np.float64)
        return a[:, :3], a[:, 3]

    try:
        yield estimate
    finally:
        pose.close()


# ---------------------------------------------------------------------------
# Tracking internals.
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Params:
    pick: str
    min_visibility: float
    min_landmarks: int
    min_pose_score: float
    crop_scale: float
    max_jump: float
    max_speed: float
    max_jump_cap: float
    fps: float
    max_scale_change: float
    search_after: int
    search_every: int
    search_tiles: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class _Pose:
    """One person's landmarks in full-image pixels, with their box and quality."""

    landmarks: np.ndarray  # [33, 3]
    visibility: np.ndarray  # [33]
    box: np.ndarray  # [4] around all 33 landmarks
    centre: np.ndarray  # [2] torso centre
    scale: float  # larger side of box
    score: float  # mean visibility of our 23 landmarks
    num_visible: int  # of our 23 landmarks, visibility >= min_visibility
    cut: bool = False  # landmarks reach an edge of the crop that is not the image's


@dataclasses.dataclass(frozen=True)
class _Track:
    frame: int  # index of the last accepted detection (or seed)
    centre: np.ndarray  # [2] torso centre: the gate's reference
    box_centre: np.ndarray  # [2] centre of the box: the crop's
    scale: float  # of the last detection
    size: float  # slow average of the scale: the gate's unit
    seed_box: np.ndarray | None = None  # user box until its person is first found


def _make_pose(lm_norm, vis, region, width: int, height: int, min_visibility: float) -> _Pose:
    x0, y0, x1, y1 = region
    cw, ch = x1 - x0, y1 - y0
    # Normalised coordinates count from the crop's edge; pixel (0, 0) is the
    # centre of the top-left pixel (camera.pinhole's convention), hence -0.5.
    lm = np.asarray(lm_norm, np.float64) * np.array([cw, ch, cw]) + np.array([x0 - 0.5, y0 - 0.5, 0.0])
    vis = np.clip(np.asarray(vis, np.float64), 0.0, 1.0)
    inside = (lm[:, 0] >= -0.5) & (lm[:, 0] <= width - 0.5) & (lm[:, 1] >= -0.5) & (lm[:, 1] <= height - 0.5)
    vis = np.where(inside, vis, 0.0)
    box = np.array([lm[:, 0].min(), lm[:, 1].min(), lm[:, 0].max(), lm[:, 1].max()])
    ours = vis[_OURS]
    cut = (
        (x0 > 0 and box[0] <= x0 + 1)
        or (y0 > 0 and box[1] <= y0 + 1)
        or (x1 < width and box[2] >= x1 - 2)
        or (y1 < height and box[3] >= y1 - 2)
    )
    return _Pose(
        landmarks=lm,
        visibility=vis,
        box=box,
        centre=lm[_TORSO, :2].mean(0),
        scale=float(max(box[2] - box[0], box[3] - box[1], 1.0)),
        score=float(ours.mean()),
        num_visible=int(np.sum(ours >= min_visibility)),
        cut=bool(cut),
    )


def _run(estimate: Estimator, frame: np.ndarray, region, p: _Params) -> _Pose | None:
    """The estimator on frame[region] (clipped to the image); None if nobody confident."""
    h, w = frame.shape[:2]
    x0, y0 = max(int(math.floor(region[0])), 0), max(int(math.floor(region[1])), 0)
    x1, y1 = min(int(math.ceil(region[2])), w), min(int(math.ceil(region[3])), h)
    if x1 - x0 < _MIN_CROP or y1 - y0 < _MIN_CROP:
        return None
    out = estimate(np.ascontiguousarray(frame[y0:y1, x0:x1]))
    if out is None:
        return None
    pose = _make_pose(out[0], out[1], (x0, y0, x1, y1), w, h, p.min_visibility)
    if pose.num_visible < p.min_landmarks or pose.score < p.min_pose_score:
        return None
    return pose


def _square(centre, side: float) -> Box:
    half = side / 2
    return (centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half)


def _iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _starts(n: int, s: int) -> list[int]:
    """Tile origins along a side of n px for tiles of s px: evenly spread, about s / 2 apart at most."""
    k = math.ceil((n - s) / (s / 2) - 0.05) + 1
    return sorted({int(round(v)) for v in np.linspace(0, n - s, max(k, 1))})


def _tiles(width: int, height: int, fractions: Iterable[float]) -> list[Box]:
    """The full frame, then square tiles (side = fraction x shorter side, ~50 % overlap) per fraction."""
    regions = [(0, 0, width, height)]
    for f in fractions:
        s = int(round(f * min(width, height)))
        if s < _MIN_CROP:
            continue
        for y in _starts(height, s):
            for x in _starts(width, s):
                if (x, y, x + s, y + s) not in regions:
                    regions.append((x, y, x + s, y + s))
    return regions


def _search(estimate: Estimator, frame: np.ndarray, p: _Params, near: Box | None = None) -> list[_Pose]:
    """Every confident person found on the full frame and its tiles (those meeting ``near``), deduplicated."""
    h, w = frame.shape[:2]
    regions = _tiles(w, h, p.search_tiles)
    if near is not None:
        regions = [r for r in regions if r[0] < near[2] and near[0] < r[2] and r[1] < near[3] and near[1] < r[3]]
    found = [q for r in regions if (q := _run(estimate, frame, r, p)) is not None]
    kept: list[_Pose] = []
    # Of duplicates, keep a view that is not cut by its tile, then the surest, then the largest.
    for q in sorted(found, key=lambda q: (q.cut, -q.score, -(q.box[2] - q.box[0]) * (q.box[3] - q.box[1]))):
        if all(_iou(q.box, k.box) <= _NMS_IOU for k in kept):
            kept.append(q)
    return kept


def _prominence(pose: _Pose, pick: str, width: int, height: int) -> tuple[float, float]:
    b = pose.box
    area = max(0.0, min(b[2], width) - max(b[0], 0.0)) * max(0.0, min(b[3], height) - max(b[1], 0.0))
    return (b[3], area) if pick == "nearest" else (area, b[3])


def _allowance(track: _Track, dt: int, p: _Params) -> float:
    """How far (px) from the last detection the person can be ``dt`` frames after it."""
    return track.size * min(p.max_jump + p.max_speed * (dt - 1) / p.fps, p.max_jump_cap)


def _gate(track: _Track, pose: _Pose, dt: int, p: _Params) -> bool:
    """Is ``pose``, ``dt`` frames after the track's last detection, the same person?"""
    if track.seed_box is not None:
        x0, y0, x1, y1 = track.seed_box
        cx, cy = pose.centre
        grow = track.size * min(p.max_speed * (dt - 1) / p.fps, p.max_jump_cap)
        return x0 - grow <= cx <= x1 + grow and y0 - grow <= cy <= y1 + grow
    if np.linalg.norm(pose.centre - track.centre) > _allowance(track, dt, p):
        return False
    ratio = pose.scale / track.scale
    return 1.0 / p.max_scale_change <= ratio <= p.max_scale_change


def _reach(track: _Track, centre: np.ndarray, dt: int, p: _Params) -> Box:
    """The region where someone passing the gate can be: their centre within the allowance, body within half a size."""
    g = _allowance(track, dt, p) + 0.5 * track.size
    if track.seed_box is not None:
        b = track.seed_box
        return (b[0] - g, b[1] - g, b[2] + g, b[3] + g)
    return (centre[0] - g, centre[1] - g, centre[0] + g, centre[1] + g)


def _update(track: _Track, idx: int, pose: _Pose) -> _Track:
    # A user box gives way to the first detection's size; then the size follows slowly.
    size = pose.scale if track.seed_box is not None else (1 - _SIZE_RATE) * track.size + _SIZE_RATE * pose.scale
    return _Track(idx, pose.centre, _box_centre(pose.box), scale=pose.scale, size=size)


def _track_from(idx: int, pose: _Pose) -> _Track:
    return _Track(idx, pose.centre, _box_centre(pose.box), scale=pose.scale, size=pose.scale)


def _box_centre(box) -> np.ndarray:
    return np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])


def _blank(frame: np.ndarray, box) -> np.ndarray:
    """A copy of ``frame`` with ``box`` (grown by 5 % of its size) set to black."""
    h, w = frame.shape[:2]
    m = 0.05 * max(box[2] - box[0], box[3] - box[1])
    xa, ya = max(int(box[0] - m), 0), max(int(box[1] - m), 0)
    xb, yb = min(int(box[2] + m) + 1, w), min(int(box[3] + m) + 1, h)
    out = frame.copy()
    out[ya : max(yb, ya), xa : max(xb, xa)] = 0
    return out


def _track_frame(
    track: _Track, idx: int, frame: np.ndarray, estimate: Estimator, p: _Params
) -> tuple[_Track, _Pose | None, bool]:
    """One frame of tracking: (new track, accepted pose or None, rejected)."""
    dt = abs(idx - track.frame)
    centre = track.centre
    region = _square(track.box_centre, max(track.scale, track.size) * p.crop_scale)
    pose, rejected = _run(estimate, frame, region, p), False
    if pose is not None and not _gate(track, pose, dt, p):
        rejected, other, pose = True, pose.box, None
        # Someone else took the crop: blank them out and look once more,
        # unless they cover the track's position.
        if not (other[0] <= centre[0] <= other[2] and other[1] <= centre[1] <= other[3]):
            retry = _run(estimate, _blank(frame, other), region, p)
            if retry is not None and _gate(track, retry, dt, p):
                pose = retry
    misses = dt - 1
    if pose is None and misses >= p.search_after and (misses - p.search_after) % p.search_every == 0:
        near = [q for q in _search(estimate, frame, p, _reach(track, centre, dt, p)) if _gate(track, q, dt, p)]
        if near:
            pose = min(near, key=lambda q: float(np.linalg.norm(q.centre - centre)))
    if pose is None:
        return track, None, rejected
    return _update(track, idx, pose), pose, False


def _track_pass(
    frames: Iterable[tuple[int, np.ndarray]], track: _Track, estimate: Estimator, p: _Params, out: dict, bar
) -> _Track:
    """Track over ``frames`` (in the order given), writing ``out[idx] = (pose, rejected)``; the last track."""
    for idx, frame in frames:
        track, pose, rejected = _track_frame(track, idx, frame, estimate, p)
        out[idx] = (pose, rejected)
        bar.update(1)
    return track


def _reversed_frames(path: Path, lo: int, hi: int) -> Iterator[tuple[int, np.ndarray]]:
    """Frames hi - 1 down to lo, decoded in chunks of ``_REVERSE_CHUNK``."""
    for end in range(hi, lo, -_REVERSE_CHUNK):
        yield from reversed(list(iter_frames(path, max(lo, end - _REVERSE_CHUNK), end)))


def _acquire(
    path: Path, start: int, stop: int, window: int, every: int, estimate: Estimator, p: _Params, progress: bool
) -> tuple[int, _Pose, int] | None:
    """Search every ``every``-th frame from ``start``; (frame, pose, last frame read) of the pick, or None."""
    best = None
    last = start
    n_samples = len(range(start, min(stop, start + window), every))
    with tqdm(total=n_samples, desc="find person", unit="frame", disable=not progress, leave=False) as bar:
        for idx, frame in iter_frames(path, start, stop, step=every):
            last = idx
            if idx >= start + window and best is not None:
                break
            h, w = frame.shape[:2]
            for q in _search(estimate, frame, p):
                key = _prominence(q, p.pick, w, h)
                if best is None or key > best[0]:
                    best = (key, idx, q)
            bar.update(1)
    return None if best is None else (best[1], best[2], last)


# ---------------------------------------------------------------------------
# Chunks in parallel (``workers`` > 1).
# ---------------------------------------------------------------------------
# A chunk shorter than this is not worth its own pick: the pick searches the chunk's
# first ``acquire_seconds`` (about 3 s of model runs at 1080p) and a process starts.
CHUNK_MIN_FRAMES = 300
# Each chunk after the first starts this long (s) before its share, tracks it on its
# own, and is joined to the previous chunk only if both follow one person there.
CHUNK_OVERLAP_S = 0.5


class _NoBar:
    """The progress bar of a chunk tracked in a worker process: it counts nothing (the parent's bar does)."""

    def update(self, n: int = 1) -> None:
        """Nothing to show."""


def _chunk_track(path, lo: int, hi: int, cover: int, p: _Params, window: int, every: int, estimate: Estimator):
    """Frames [lo, hi) tracked on their own: a pick as the clip's (``_acquire`` over ``window`` frames from
    ``lo``), then forward to ``hi``, and back to ``cover`` if the pick came after it (a chunk too near the
    clip's start to pick before its overlap). (out, last track or None)."""
    found = _acquire(path, lo, hi, window, every, estimate, p, progress=False)
    if found is None:
        return {}, None
    first, pose, _ = found
    out = {first: (pose, False)}
    track = _track_pass(iter_frames(path, first + 1, hi), _track_from(first, pose), estimate, p, out, _NoBar())
    if first > cover:
        _track_pass(_reversed_frames(path, cover, first), _track_from(first, pose), estimate, p, out, _NoBar())
    return out, track


def _chunk_process(path, lo, hi, cover, p, window, every, model_complexity, min_detection_confidence):
    """:func:`_chunk_track` with a MediaPipe of its own: what a worker process runs."""
    with mediapipe_estimator(model_complexity, min_detection_confidence) as estimate:
        return _chunk_track(path, lo, hi, cover, p, window, every, estimate)


def _one_person(a: _Pose | None, b: _Pose | None, p: _Params) -> bool:
    """Two detections of one frame show one person: torso centres within the gate's one-frame allowance
    (``max_jump`` sizes); one person seen through two crops is far closer than that."""
    return (a is not None and b is not None
            and float(np.linalg.norm(a.centre - b.centre)) <= p.max_jump * max(a.scale, b.scale))  # fmt: skip


def _same_person(prev: dict, nxt: dict, frames: range, p: _Params) -> bool:
    """Do two chunks' tracks follow one person over ``frames``, the overlap? Yes when both detect
    someone in at least half of its frames, and :func:`_one_person` in every frame both detect."""
    both = [i for i in frames if prev.get(i, (None,))[0] is not None and nxt.get(i, (None,))[0] is not None]
    return len(both) >= max(1, len(frames) / 2) and all(_one_person(prev[i][0], nxt[i][0], p) for i in both)


def _chunk_bounds(lo: int, hi: int, workers: int) -> list[int]:
    """Boundaries of the chunks [b0, b1), [b1, b2), ... of [lo, hi): at most ``workers``, each >= CHUNK_MIN_FRAMES."""
    k = max(1, min(int(workers), (hi - lo) // CHUNK_MIN_FRAMES))
    return [lo + (hi - lo) * j // k for j in range(k + 1)]


def _track_chunks(path, bounds, track, estimate, p, out, bar, window, overlap, spawn) -> tuple[int, int]:
    """The forward pass over ``bounds``' chunks, the first in this process, the others at once beside it.

    ``spawn(lo, hi, cover)`` starts chunk [lo, hi) on its own (covering frames
    from ``cover`` on) and returns a future of (out, last track). Each later
    chunk starts ``window + overlap`` frames early: it picks its person in the
    first ``window`` frames by the clip's rule and tracks forward over the
    ``overlap`` frames before its share. It is joined where
    :func:`_same_person` says it follows there the person the previous chunk
    ends with. Otherwise (the person out of view there, or someone else
    picked) it is tracked again here from the previous chunk's last track, as
    one pass would, until the two tracks show one person (:func:`_one_person`)
    in ``overlap`` frames in a row; the chunk's own results are kept from there.
    Returns (chunks not joined at their start, frames tracked again).
    """
    futures = [spawn(max(bounds[0], b - overlap - window), e, max(bounds[0], b - overlap))
               for b, e in zip(bounds[1:-1], bounds[2:], strict=True)]  # fmt: skip
    track = _track_pass(iter_frames(path, bounds[0], bounds[1]), track, estimate, p, out, bar)
    chunks_again = frames_again = 0
    for fut, b, e in zip(futures, bounds[1:-1], bounds[2:], strict=True):
        try:
            part, part_track = fut.result()
        except Exception as err:  # noqa: BLE001 - a failed chunk is tracked again here
            warnings.warn(f"2D pose: the chunk of frames {b}-{e - 1} failed ({type(err).__name__}: {err}); "
                          "tracking it in this process", RuntimeWarning, stacklevel=3)  # fmt: skip
            part, part_track = {}, None
        join = b
        if part_track is None or not _same_person(out, part, range(max(bounds[0], b - overlap), b), p):
            chunks_again += 1
            agree, join = 0, e
            for idx, frame in iter_frames(path, b, e):
                track, pose, rejected = _track_frame(track, idx, frame, estimate, p)
                out[idx] = (pose, rejected)
                bar.update(1)
                frames_again += 1
                agree = agree + 1 if _one_person(pose, part.get(idx, (None,))[0], p) else 0
                if agree >= overlap:
                    join = idx + 1
                    break
        if join < e:
            out.update({i: v for i, v in part.items() if i >= join})
            track = part_track
            bar.update(e - join)
    return chunks_again, frames_again


def _validate_box(box, width: int, height: int) -> np.ndarray:
    try:
        b = np.asarray(box, np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise VideoError(f"person_box must be 4 numbers (x0, y0, x1, y1) in pixels, got {box!r}") from None
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        raise VideoError(f"person_box must be 4 finite numbers (x0, y0, x1, y1) in pixels, got {box!r}")
    if b[2] <= b[0] or b[3] <= b[1]:
        raise VideoError(f"person_box needs x1 > x0 and y1 > y0, got {b.tolist()}")
    if b[2] <= 0 or b[3] <= 0 or b[0] >= width or b[1] >= height:
        raise VideoError(f"person_box {b.tolist()} lies outside the {width}x{height} image")
    return b


# ---------------------------------------------------------------------------
# The entry point.
# ---------------------------------------------------------------------------
def detect_video(
    path: str | Path,
    *,
    max_frames: int | None = None,
    start_frame: int = 0,
    person_box: Box | None = None,
    progress: bool = True,
    pick: str = "nearest",
    min_visibility: float = 0.5,
    min_landmarks: int = 8,
    min_pose_score: float = 0.5,
    crop_scale: float = 1.6,
    max_jump: float = 0.3,
    max_speed: float = 3.0,
    max_jump_cap: float = 1.0,
    max_scale_change: float = 1.5,
    acquire_seconds: float = 2.0,
    acquire_every: int = 10,
    search_after: int = 3,
    search_every: int = 5,
    search_tiles: tuple[float, ...] = (1.0, 0.5),
    fill: bool = True,
    max_gap_s: float = 0.5,
    conf_factor: float = 0.5,
    min_detected: int = 8,
    model_complexity: int = 1,
    min_detection_confidence: float = 0.5,
    estimator: Estimator | None = None,
    workers: int = 1,
) -> Detections:
    """2D pose of one person in every frame of a video (see the module docstring for the method).

    Args:
      path: the video file.
      max_frames, start_frame: process frames [start_frame, start_frame + max_frames).
      person_box: (x0, y0, x1, y1) px in the first processed frame around the
        person to follow; by default the person is picked by ``pick``.
      progress: show progress bars (frames/s) on stderr.
      pick: "nearest" (lowest feet in the image) or "largest" (largest box).
      min_visibility, min_landmarks, min_pose_score: a pose counts when
        >= min_landmarks of our 23 landmarks have visibility >= min_visibility
        and their mean visibility is >= min_pose_score.
      crop_scale: crop side / track size.
      max_jump, max_speed, max_jump_cap: the identity gate, in track sizes:
        one frame after a detection, growth per second unseen, and at most.
      max_scale_change: largest accepted size ratio to the last detection.
      acquire_seconds, acquire_every: the pick's search window and stride (frames).
      search_after, search_every: full-frame search after this many missed
        frames, then every ``search_every`` frames.
      search_tiles: tile sides of the search, as fractions of the shorter image side.
      fill, max_gap_s, conf_factor: fill undetected frames (:func:`fill_missing`).
      min_detected: fewer detected frames than min(min_detected, frames) is an error.
      model_complexity, min_detection_confidence: MediaPipe's settings.
      estimator: use this :data:`Estimator` instead of MediaPipe.
      workers: with more than 1, the forward pass is cut into up to this many
        chunks of at least ``CHUNK_MIN_FRAMES`` frames, tracked at once: the
        first here, each other in a process of its own with its own MediaPipe
        (threads sharing ``estimator`` when one is given; it must then be
        thread-safe). Each chunk after the first picks its person as the
        clip's pick does (``acquire_seconds``, ``pick``) just before its share,
        and is joined where it follows the person the previous chunk ends with
        over ``CHUNK_OVERLAP_S``; where it does not (the person out of view
        there, or someone else picked), it is tracked again in sequence until
        the two tracks meet. A kept chunk's landmarks differ from one pass's
        where MediaPipe's answer depends on its crop, whose history differs
        (experiments/bench_detect.py: less than one pass started a few
        frames later differs).
    Returns:
      :class:`Detections`, one row per frame processed.
    Raises:
      VideoError for an unusable video or bad arguments; NoPersonError when
      nobody (or somebody in too few frames) is found.
    """
    info = read_video_info(path)
    path = info.path
    p = _check_params(
        pick=pick, min_visibility=min_visibility, min_landmarks=min_landmarks, min_pose_score=min_pose_score,
        crop_scale=crop_scale, max_jump=max_jump, max_speed=max_speed, max_jump_cap=max_jump_cap,
        max_scale_change=max_scale_change, fps=info.fps,
        search_after=search_after, search_every=search_every, search_tiles=search_tiles,
    )  # fmt: skip
    start, stop = _frame_range(info.num_frames, start_frame, max_frames, path)
    acquire_every = _number("acquire_every", acquire_every, 1, integer=True)
    min_detected = _number("min_detected", min_detected, 1, integer=True)
    conf_factor, max_gap_s = _number("conf_factor", conf_factor, 0, 1), _number("max_gap_s", max_gap_s, 0)
    window = max(int(round(_number("acquire_seconds", acquire_seconds, 0, above=True) * info.fps)), acquire_every)
    if model_complexity not in (0, 1, 2):
        raise VideoError(f"model_complexity must be 0, 1 or 2, got {model_complexity!r}")
    box = None if person_box is None else _validate_box(person_box, info.width, info.height)
    workers = _number("workers", workers, 1, integer=True)

    out: dict[int, tuple[_Pose | None, bool]] = {}
    with contextlib.ExitStack() as stack:
        custom = estimator is not None
        if estimator is None:
            estimator = stack.enter_context(mediapipe_estimator(model_complexity, min_detection_confidence))
        if box is None:
            found = _acquire(path, start, stop, window, acquire_every, estimator, p, progress)
            if found is None:
                raise NoPersonError(f"{path}: no person found in frames {start}-{stop - 1}")
            first, seed_pose, last_read = found
            out[first] = (seed_pose, False)
            track = _track_from(first, seed_pose)
            forward_from = first + 1
            back = first - max(start, first - window)  # the backward pass below, known now: a bar that never runs back
        else:
            side = float(max(box[2] - box[0], box[3] - box[1]))
            track = _Track(start - 1, _box_centre(box), _box_centre(box), scale=side, size=side, seed_box=box)
            forward_from, last_read, back = start, start, 0
        bounds = _chunk_bounds(forward_from, stop, workers)
        chunks = len(bounds) - 1
        desc = "2D pose" if chunks == 1 else f"2D pose ({chunks} chunks at once)"
        bar = stack.enter_context(tqdm(total=stop - forward_from + back, desc=desc, unit="frame", disable=not progress))
        if chunks == 1:
            _track_pass(iter_frames(path, forward_from, stop), track, estimator, p, out, bar)
        else:
            overlap = max(2, int(round(CHUNK_OVERLAP_S * info.fps)))
            if custom:
                pool = stack.enter_context(cf.ThreadPoolExecutor(chunks - 1))
                args = (_chunk_track, window, acquire_every, estimator)
            else:  # spawn: this process may hold threads (JAX, XLA) that a fork would copy half-way
                ctx = multiprocessing.get_context("spawn")
                pool = stack.enter_context(cf.ProcessPoolExecutor(chunks - 1, mp_context=ctx))
                args = (_chunk_process, window, acquire_every, model_complexity, min_detection_confidence)

            def spawn(lo, hi, cover):
                return pool.submit(args[0], path, lo, hi, cover, p, *args[1:])

            again, frames_again = _track_chunks(path, bounds, track, estimator, p, out, bar, window, overlap, spawn)
            if again and progress:
                tqdm.write(f"2D pose: {again} of {chunks - 1} chunks did not join at their start (the person out "
                           f"of view there, or someone else picked); {frames_again} frames tracked again")  # fmt: skip
        detected_idx = [i for i, (q, _) in sorted(out.items()) if q is not None]
        if detected_idx and detected_idx[0] > start:
            k = detected_idx[0]
            lo = max(start, k - window)
            if k - lo != back:
                bar.total += k - lo - back
                bar.refresh()
            _track_pass(_reversed_frames(path, lo, k), _track_from(k, out[k][0]), estimator, p, out, bar)
    end = max(max(out, default=start), last_read) + 1
    det = _assemble(out, start, end, info.fps, info.width, info.height)
    n_det = int(det.detected.sum())
    if n_det == 0:
        raise NoPersonError(f"{path}: the followed person was not detected in any of frames {start}-{end - 1}")
    need = min(min_detected, det.num_frames)
    if n_det < need:
        raise NoPersonError(
            f"{path}: the person was detected in only {n_det} of {det.num_frames} frames (need {need}; "
            "try person_box, another start_frame, or a lower min_detected)"
        )
    return fill_missing(det, max_gap_s=max_gap_s, conf_factor=conf_factor) if fill else det


def _number(name: str, v, lo: float, hi: float | None = None, *, integer: bool = False, above: bool = False):
    """``v`` as an int (``integer``) or float in [lo, hi] ((lo, hi] with ``above``), else VideoError naming it."""
    ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
    ok = ok and math.isfinite(v) and (not integer or float(v).is_integer())
    ok = ok and (v > lo if above else v >= lo) and (hi is None or v <= hi)
    if not ok:
        bound = (f"> {lo}" if above else f">= {lo}") + ("" if hi is None else f" and <= {hi}")
        raise VideoError(f"{name} must be {'an integer' if integer else 'a number'} {bound}, got {v!r}")
    return int(v) if integer else float(v)


def _check_params(**kw) -> _Params:
    if kw["pick"] not in ("nearest", "largest"):
        raise VideoError(f"pick must be 'nearest' or 'largest', got {kw['pick']!r}")
    for name in ("crop_scale", "max_jump", "max_speed", "max_jump_cap", "fps"):
        kw[name] = _number(name, kw[name], 0, above=True)
    kw["max_scale_change"] = _number("max_scale_change", kw["max_scale_change"], 1)
    for name in ("min_visibility", "min_pose_score"):
        kw[name] = _number(name, kw[name], 0, 1)
    kw["min_landmarks"] = _number("min_landmarks", kw["min_landmarks"], 0, sk.NUM_LANDMARKS, integer=True)
    kw["search_after"] = _number("search_after", kw["search_after"], 0, integer=True)
    kw["search_every"] = _number("search_every", kw["search_every"], 1, integer=True)
    try:
        kw["search_tiles"] = tuple(_number("search_tiles entry", f, 0, 1, above=True) for f in kw["search_tiles"])
    except TypeError:
        raise VideoError(f"search_tiles must be a sequence of fractions, got {kw['search_tiles']!r}") from None
    return _Params(**kw)


def _frame_range(num_frames: int, start_frame, max_frames, path: Path) -> tuple[int, int]:
    start = _number("start_frame", start_frame, 0, integer=True)
    if start >= num_frames:
        raise VideoError(f"{path}: start_frame {start} is past the end of the video ({num_frames} frames)")
    if max_frames is None:
        return start, num_frames
    return start, min(num_frames, start + _number("max_frames", max_frames, 1, integer=True))


def _assemble(out: dict, start: int, end: int, fps: float, width: int, height: int) -> Detections:
    t = end - start
    lm = np.full((t, NUM_MP_LANDMARKS, 3), np.nan)
    vis = np.zeros((t, NUM_MP_LANDMARKS))
    box = np.full((t, 4), np.nan)
    detected = np.zeros(t, bool)
    rejected = np.zeros(t, bool)
    for idx, (pose, rej) in out.items():
        k = idx - start
        if not 0 <= k < t:
            continue
        rejected[k] = rej
        if pose is not None:
            lm[k], vis[k], box[k], detected[k] = pose.landmarks, pose.visibility, pose.box, True
    return Detections(
        landmarks33=lm,
        visibility33=vis,
        detected=detected,
        interpolated=np.zeros(t, bool),
        rejected=rejected & ~detected,
        person_box=box,
        frame_time=(start + np.arange(t)) / fps,
        fps=fps,
        width=width,
        height=height,
    )


_NOT_CONFIG = ("path", "max_frames", "start_frame", "person_box", "progress", "estimator", "workers")


def default_config() -> ml_collections.ConfigDict:
    """The tuning keywords of :func:`detect_video` and their defaults (locked).

    Built from the function's signature, so the two cannot drift:
    ``detect_video(path, **cfg)`` is the default run.
    """
    c = ml_collections.ConfigDict()
    for name, par in inspect.signature(detect_video).parameters.items():
        if name not in _NOT_CONFIG:
            c[name] = par.default
    c.lock()
    return c
