"""mp4 writing with OpenCV: H.264 ('avc1') when the OpenCV build can encode it, else MPEG-4 Part 2 ('mp4v').

The pip wheels of opencv-python(-headless) ship FFmpeg without an H.264
encoder, so 'avc1' fails there and 'mp4v' is what gets written; mp4v plays in
VLC, ffplay, Blender and most desktop players, but not in every browser.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mjxmocap._stderr import quiet_native_stderr

FOURCCS = ("avc1", "mp4v")


def open_writer(path, fps: float, width: int, height: int) -> tuple[cv2.VideoWriter, str]:
    """An opened ``cv2.VideoWriter`` for BGR uint8 frames [height, width, 3] and the fourcc it uses."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    level = cv2.utils.logging.getLogLevel()
    for fourcc in FOURCCS:
        # A failed 'avc1' open logs errors, OpenCV's and FFmpeg's; it is expected on builds
        # without a usable H.264 encoder, so neither reaches the user.
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        try:
            with quiet_native_stderr():
                code = cv2.VideoWriter_fourcc(*fourcc)
                writer = cv2.VideoWriter(str(path), code, float(fps), (int(width), int(height)))
        finally:
            cv2.utils.logging.setLogLevel(level)
        if writer.isOpened():
            return writer, fourcc
        writer.release()
    raise RuntimeError(f"OpenCV cannot open an mp4 writer for {path} with any of {FOURCCS}")


def write_frame(writer: cv2.VideoWriter, frame_rgb: np.ndarray) -> None:
    """Write one RGB uint8 frame (OpenCV wants BGR)."""
    writer.write(np.ascontiguousarray(frame_rgb[..., ::-1]))


def put_label(img: np.ndarray, lines: tuple[str, ...], bottom: bool = False) -> np.ndarray:
    """Draw white text lines on a dark box in the top-left (or bottom-left) corner of ``img``, in place."""
    h, w = img.shape[:2]
    scale = max(0.3, w / 1800)
    font = cv2.FONT_HERSHEY_SIMPLEX
    sizes = [cv2.getTextSize(t, font, scale, 1) for t in lines]
    line_h = max(sz[1] + base for sz, base in sizes) + 4
    box_w = max(sz[0] for sz, _ in sizes) + 8
    y0 = h - line_h * len(lines) - 4 if bottom else 0
    cv2.rectangle(img, (0, y0), (min(box_w, w - 1), y0 + line_h * len(lines) + 4), (0, 0, 0), -1)
    for k, text in enumerate(lines):
        cv2.putText(img, text, (4, y0 + (k + 1) * line_h), font, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def video_info(path) -> tuple[float, int, int, int]:
    """(fps, frame count, width, height) of a video file, or ValueError if OpenCV cannot open it."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise ValueError(f"{path}: OpenCV cannot open this video")
        return (
            float(cap.get(cv2.CAP_PROP_FPS)),
            int(cap.get(cv2.CAP_PROP_FRAME_COUNT)),
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
    finally:
        cap.release()
