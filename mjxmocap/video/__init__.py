"""Video front end: reading videos, resampling to the model's rate, 2D pose of one person per frame."""

from mjxmocap.video.detect import (
    Detections,
    NoPersonError,
    default_config,
    detect_video,
    fill_missing,
    load_detections,
    mediapipe_estimator,
    resample_detections,
    save_detections,
    trim,
)
from mjxmocap.video.io import (
    DEFAULT_FPS,
    MODEL_FPS,
    VideoError,
    VideoInfo,
    VideoWarning,
    iter_frames,
    read_frames,
    read_video_info,
    resample_indices,
    resample_linear,
)

__all__ = [
    "DEFAULT_FPS",
    "MODEL_FPS",
    "Detections",
    "NoPersonError",
    "VideoError",
    "VideoInfo",
    "VideoWarning",
    "default_config",
    "detect_video",
    "fill_missing",
    "iter_frames",
    "load_detections",
    "mediapipe_estimator",
    "read_frames",
    "read_video_info",
    "resample_detections",
    "resample_indices",
    "resample_linear",
    "save_detections",
    "trim",
]
