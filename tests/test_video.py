"""Video front end: resampling, gap filling, detections files, video errors, tracking, then MediaPipe on the demo clip.

Cheapest first. The tracking tests use synthetic videos of white rectangles
("people") and a stand-in estimator that returns the largest white blob it
sees, so the pick / follow / identity-gate logic is tested without
MediaPipe. The last tests run MediaPipe on the demo clip in assets/video.
"""

import dataclasses
import importlib.util
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import load_calib_toml
from mjxmocap.video import (
    Detections,
    NoPersonError,
    VideoError,
    VideoWarning,
    default_config,
    detect_video,
    fill_missing,
    iter_frames,
    load_detections,
    read_frames,
    read_video_info,
    resample_detections,
    resample_indices,
    resample_linear,
    save_detections,
    trim,
)
from mjxmocap.video import detect as vdet

DEMO = Path(__file__).resolve().parents[1] / "assets" / "video" / "sports2d_demo.mp4"


# ---------------------------------------------------------------------------
# Resampling.
# ---------------------------------------------------------------------------
def test_resample_indices_identity_at_equal_fps():
    i0, i1, w = resample_indices(7, 30.0, 30.0)
    np.testing.assert_array_equal(i0, np.arange(7))
    np.testing.assert_array_equal(w, 0.0)
    np.testing.assert_array_equal(i1, np.minimum(np.arange(7) + 1, 6))


@pytest.mark.parametrize(
    "n_in, fps_in, fps_out, n_out",
    [
        (10, 60.0, 30.0, 5),  # last input time 9/60 = 0.15 s -> outputs at 0, 1/30 .. 4/30
        (26, 25.0, 30.0, 31),  # 25/25 = 1 s -> 30 * 1 + 1
        (4, 30.0, 60.0, 7),  # 3/30 s -> 6 + 1
        (1, 24.0, 30.0, 1),
        (3, 29.97, 30.0, 3),  # 2/29.97 s = 0.0667 s -> floor(2.002) + 1
    ],
)
def test_resample_lengths(n_in, fps_in, fps_out, n_out):
    i0, i1, w = resample_indices(n_in, fps_in, fps_out)
    assert i0.shape == i1.shape == w.shape == (n_out,)
    assert np.all((0 <= i0) & (i0 <= i1) & (i1 < n_in)) and np.all((0 <= w) & (w < 1))


def test_resample_60_to_30_picks_every_other_frame():
    i0, _, w = resample_indices(9, 60.0, 30.0)
    np.testing.assert_array_equal(i0, [0, 2, 4, 6, 8])
    np.testing.assert_array_equal(w, 0.0)


@pytest.mark.parametrize("fps_in, fps_out", [(25.0, 30.0), (60.0, 30.0), (24.0, 30.0), (30.0, 30.0), (50.0, 29.97)])
def test_resample_linear_is_exact_on_linear_signals(fps_in, fps_out):
    # x(t) = 3 + 2 t (per coordinate, scaled), sampled at fps_in, must come out as x(k / fps_out).
    t_in = np.arange(40) / fps_in
    scale = np.array([[1.0, -4.0], [0.5, 2.0]])
    x = (3 + 2 * t_in)[:, None, None] * scale
    y = resample_linear(x, fps_in, fps_out)
    t_out = np.arange(y.shape[0]) / fps_out
    assert y.shape[1:] == (2, 2) and t_out[-1] <= t_in[-1] + 1e-9
    np.testing.assert_allclose(y, (3 + 2 * t_out)[:, None, None] * scale, atol=1e-9)


def test_resample_linear_casts_integers_and_rejects_bad_input():
    y = resample_linear(np.array([0, 10, 20]), 10.0, 20.0)
    np.testing.assert_allclose(y, [0, 5, 10, 15, 20])
    with pytest.raises(ValueError, match="fps_in"):
        resample_indices(5, 0.0, 30.0)
    with pytest.raises(ValueError, match="n_in"):
        resample_indices(0, 30.0, 30.0)
    with pytest.raises(ValueError, match="time axis"):
        resample_linear(np.float64(1.0), 30.0, 30.0)


# ---------------------------------------------------------------------------
# Detections: filling gaps, trimming, resampling, files.
# ---------------------------------------------------------------------------
def _synthetic_detections(detected, fps=10.0, vis=0.8) -> Detections:
    """Landmark j of frame t at (10 t + j, 2 t, -t) px where detected, NaN elsewhere."""
    detected = np.asarray(detected, bool)
    t = np.arange(detected.size, dtype=np.float64)
    j = np.arange(33, dtype=np.float64)
    lm = np.stack(np.broadcast_arrays(10 * t[:, None] + j, 2 * t[:, None] + 0 * j, -t[:, None] + 0 * j), -1)
    lm[~detected] = np.nan
    box = np.stack([t, 2 * t, t + 50, 2 * t + 100], -1)
    box[~detected] = np.nan
    return Detections(
        landmarks33=lm,
        visibility33=np.where(detected[:, None], vis, 0.0) * np.ones(33),
        detected=detected,
        interpolated=np.zeros(detected.size, bool),
        rejected=np.zeros(detected.size, bool),
        person_box=box,
        frame_time=t / fps,
        fps=fps,
        width=640,
        height=480,
    )


# Frames: 0 1 | 2 3 | 4 5 6 | 7 | 8 .. 14 | 15 | 16 17
#         lead  det   gap 3  det  gap 7    det  trail
_PATTERN = [0, 0, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0]


def test_in_image_flags_landmarks_outside_the_frame_and_undetected_ones():
    det = _synthetic_detections([1] * 70 + [0] * 2)  # x = 10 t + j px on a 640 px wide image
    ours = np.asarray(vdet._OURS)
    inside = det.in_image()
    assert inside.shape == (72, len(ours))
    t = np.arange(72)[:, None]
    np.testing.assert_array_equal(inside[:70], (10 * t + ours)[:70] < 640)
    assert not inside[70:].any()  # NaN landmarks of undetected frames
    assert inside[:60].all() and not inside[66:70].any()


def test_fill_missing_interpolates_gaps_and_holds_ends():
    det = _synthetic_detections(_PATTERN)
    out = fill_missing(det, max_gap_s=0.5, conf_factor=0.5)  # 0.5 s at 10 fps = 5 frames
    d = np.asarray(_PATTERN, bool)
    t = np.arange(d.size)
    # Inside gaps linear interpolation of a linear signal is exact.
    inner = np.arange(4, 15)
    np.testing.assert_allclose(out.landmarks33[inner, 5, 0], 10 * inner + 5, rtol=1e-6)
    np.testing.assert_allclose(out.person_box[inner, 3], 2 * inner + 100, rtol=1e-6)
    # Ends hold the first / last detected frame.
    np.testing.assert_allclose(out.landmarks33[[0, 1], 5, 0], 10 * 2 + 5)
    np.testing.assert_allclose(out.landmarks33[[16, 17], 5, 0], 10 * 15 + 5)
    np.testing.assert_array_equal(out.interpolated, ~d)
    np.testing.assert_array_equal(out.detected, d)
    assert np.all(np.isfinite(out.landmarks33))
    # conf: 0.8 where detected, 0.8 * 0.5 in gaps of <= 5 frames (lead 2, gap 3, trail 2), 0 in the 7-frame gap.
    expect = np.where(d, 0.8, np.where((t >= 8) & (t <= 14), 0.0, 0.4))
    np.testing.assert_allclose(out.conf[:, 0], expect, rtol=1e-6)
    np.testing.assert_allclose(out.visibility33[:, 32], expect, rtol=1e-6)
    # Only detected frames are read: filling twice changes nothing.
    again = fill_missing(out, max_gap_s=0.5, conf_factor=0.5)
    np.testing.assert_array_equal(again.visibility33, out.visibility33)
    np.testing.assert_array_equal(again.landmarks33, out.landmarks33)


def test_observed_marks_the_frames_fill_missing_gives_no_confidence():
    det = _synthetic_detections(_PATTERN)  # 10 fps: lead 2, gap 3, gap 7, trail 2 frames
    for max_gap_s in (0.5, 0.2, 0.0, 1.0):
        seen = vdet.observed(det, max_gap_s=max_gap_s)
        np.testing.assert_array_equal(seen, fill_missing(det, max_gap_s=max_gap_s).conf[:, 0] > 0, str(max_gap_s))
    t = np.arange(len(_PATTERN))
    np.testing.assert_array_equal(vdet.observed(det, max_gap_s=0.5), ~((t >= 8) & (t <= 14)))
    np.testing.assert_array_equal(vdet.observed(det, max_gap_s=0.0), det.detected)
    assert vdet.observed(det, max_gap_s=1.0).all()


def test_filled_detections_feed_make_features():
    # Downstream contract: conf is what make_features thresholds, so frames of
    # the long gap (conf 0) come out invalid and the others valid.
    from mjxmocap.camera import camera_from_fov
    from mjxmocap.vision import features as feat

    det = fill_missing(_synthetic_detections(_PATTERN))
    cam = camera_from_fov(det.width, det.height)
    f = np.asarray(feat.make_features(det.kp2d, det.conf, cam))
    assert f.shape == (len(_PATTERN), feat.FEATURE_DIM) and np.all(np.isfinite(f))
    t = np.arange(len(_PATTERN))
    np.testing.assert_array_equal(feat.split_features(f)["valid"], ~((t >= 8) & (t <= 14)))


def test_fill_missing_without_detections_raises():
    with pytest.raises(NoPersonError):
        fill_missing(_synthetic_detections([0, 0, 0]))


def test_detections_views_validation_and_read_only():
    det = _synthetic_detections([1, 0, 1])
    # kp2d / conf are our landmark order of the 33 MediaPipe points.
    lh = sk.LANDMARK_ID["l_hip"]
    np.testing.assert_array_equal(det.kp2d[:, lh], det.landmarks33[:, 23, :2])
    assert det.kp2d.shape == (3, sk.NUM_LANDMARKS, 2) and det.conf.shape == (3, sk.NUM_LANDMARKS)
    with pytest.raises(ValueError):
        det.landmarks33[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="person_box"):
        dataclasses.replace(det, person_box=np.zeros((3, 5)))
    with pytest.raises(ValueError, match="fps"):
        dataclasses.replace(det, fps=0.0)


def test_trim_and_resample_detections():
    det = fill_missing(_synthetic_detections(_PATTERN))
    tr = trim(det)
    assert tr.num_frames == 14 and tr.detected[0] and tr.detected[-1]
    np.testing.assert_allclose(tr.frame_time[0], 0.2)  # frame 2 at 10 fps keeps the video clock
    up = resample_detections(tr, 20.0)
    assert up.num_frames == 27 and up.fps == 20.0
    # Halfway between frames 2 and 3 (both detected): detected, x = 10 * 2.5 + 5.
    np.testing.assert_allclose(up.landmarks33[1, 5, 0], 30.0, rtol=1e-6)
    assert up.detected[1] and not up.interpolated[1]
    # Halfway between frames 3 (detected) and 4 (filled): not detected, interpolated.
    assert not up.detected[3] and up.interpolated[3]
    np.testing.assert_allclose(up.frame_time, 0.2 + np.arange(27) / 20.0, atol=1e-9)


def test_save_load_round_trip(tmp_path):
    det = fill_missing(_synthetic_detections(_PATTERN))
    det = dataclasses.replace(det, rejected=np.asarray(_PATTERN) == 0)
    path = save_detections(tmp_path / "clip_detections", det)
    assert path.suffix == ".npz"
    back = load_detections(path)
    for f in dataclasses.fields(Detections):
        a, b = getattr(det, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name
    # Plain arrays only: numpy reads it with pickling disabled.
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_load_detections_errors(tmp_path):
    with pytest.raises(VideoError, match="no such"):
        load_detections(tmp_path / "missing.npz")
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(VideoError, match="missing"):
        load_detections(other)
    text = tmp_path / "text.npz"
    text.write_text("not an archive")
    with pytest.raises(VideoError, match="not a detections"):
        load_detections(text)


# ---------------------------------------------------------------------------
# Reading videos.
# ---------------------------------------------------------------------------
def _write_video(path: Path, frames, fps=30.0, fourcc="MJPG") -> Path:
    frames = list(frames)
    h, w = (frames[0].shape[:2]) if frames else (48, 64)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h))
    assert out.isOpened()
    for f in frames:
        out.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    out.release()
    return path


def _numbered(n=6, w=64, h=48):
    return [np.full((h, w, 3), 40 * i, np.uint8) for i in range(n)]


def test_video_info_and_frames(tmp_path):
    path = _write_video(tmp_path / "six.avi", _numbered())
    info = read_video_info(path)
    assert (info.fps, info.num_frames, info.width, info.height) == (30.0, 6, 64, 48)
    assert [i for i, _ in iter_frames(path, 1, 5, step=2)] == [1, 3]
    frames = read_frames(path, 2)
    assert frames.shape == (4, 48, 64, 3) and frames.dtype == np.uint8
    # Frame i is grey level 40 i (MJPG is lossy: a few levels).
    np.testing.assert_allclose(frames[:, 20, 30, 0], [80, 120, 160, 200], atol=4)
    assert list(iter_frames(path, 10)) == []


def test_video_errors(tmp_path):
    with pytest.raises(VideoError, match="no such file"):
        read_video_info(tmp_path / "missing.mp4")
    with pytest.raises(VideoError, match="directory"):
        read_video_info(tmp_path)
    text = tmp_path / "notes.mp4"
    text.write_text("this is not a video\n")
    with pytest.raises(VideoError, match="cannot be opened as a video"):
        read_video_info(text)
    # An mp4 written without frames has no index: it does not open at all.
    with pytest.raises(VideoError, match="cannot be opened"):
        read_video_info(_write_video(tmp_path / "empty.mp4", [], fourcc="mp4v"))
    # An AVI without frames opens, but nothing decodes.
    with pytest.raises(VideoError, match="no frames"):
        read_video_info(_write_video(tmp_path / "empty.avi", []))
    with pytest.raises(VideoError, match="no such file"):
        detect_video(tmp_path / "missing.mp4", progress=False)


def test_demo_assets_agree():
    info = read_video_info(DEMO)
    assert (info.fps, info.num_frames, info.width, info.height) == (30.0, 230, 1768, 994)
    (cam,) = load_calib_toml(DEMO.with_name("sports2d_demo_calib.toml"))
    assert (float(cam.width), float(cam.height)) == (1768.0, 994.0)
    assert DEMO.with_name("SPORTS2D_LICENSE").is_file()


def test_absurd_fps_falls_back_with_a_warning(tmp_path):
    path = _write_video(tmp_path / "slow.avi", _numbered(3), fps=0.5)
    with pytest.warns(VideoWarning, match="assuming 30 fps"):
        info = read_video_info(path)
    assert info.fps == 30.0 and info.num_frames == 3


# ---------------------------------------------------------------------------
# Tracking, with rectangles for people and a stand-in estimator.
# ---------------------------------------------------------------------------
W, H = 320, 240
PW, PH = 24, 80  # a person's rectangle (px); its size (larger box side) is 80

# Landmark layout inside a person's box, fractions (x, y): the extremes reach
# the box edges, so the box around all 33 landmarks is the blob's box, and the
# torso centre (shoulders 11, 12 and hips 23, 24) is at (0.5, 0.4).
_LAYOUT = np.tile([0.5, 0.5], (33, 1))
_LAYOUT[0] = (0.5, 0.0)
_LAYOUT[[11, 12, 23, 24]] = [(0.2, 0.25), (0.8, 0.25), (0.3, 0.55), (0.7, 0.55)]
_LAYOUT[[15, 16]] = [(0.0, 0.5), (1.0, 0.5)]
_LAYOUT[[31, 32]] = [(0.3, 1.0), (0.7, 1.0)]


def blob_estimator(img):
    """The largest white blob of the image as a 'person', in MediaPipe's normalised output format."""
    mask = (img[..., 0] > 128).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask)
    if n <= 1:
        return None
    i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, area = stats[i]
    if area < 50:
        return None
    lm = np.zeros((33, 3))
    # Pixel centres -> MediaPipe's normalised coordinates (0 at the image's left / top edge).
    lm[:, :2] = (_LAYOUT * [w - 1, h - 1] + [x, y] + 0.5) / [img.shape[1], img.shape[0]]
    return lm, np.full(33, 0.9)


def _scene(tmp_path, name, people_per_frame, fps=30.0) -> Path:
    """A video whose frame t shows the rectangles people_per_frame[t] = [(x0, y0, w, h), ...]."""
    frames = []
    for people in people_per_frame:
        f = np.zeros((H, W, 3), np.uint8)
        for x0, y0, w, h in people:
            f[int(y0) : int(y0 + h), int(x0) : int(x0 + w)] = 255
        frames.append(f)
    return _write_video(tmp_path / f"{name}.avi", frames, fps=fps)


def _centre(rect):
    x0, y0, w, h = rect
    return np.array([x0 + 0.5 * (w - 1), y0 + 0.4 * (h - 1)])


def _torso_centres(det):
    return det.landmarks33[:, [11, 12, 23, 24], :2].mean(1)


def _run(path, **kw):
    return detect_video(path, progress=False, estimator=blob_estimator, **kw)


def _two_people(t):
    # A walks right, feet at y = 220; B is bigger, static, feet at y = 130.
    return [(60 + 2 * t, 140, PW, PH), (215, 20, 30, 110)]


def test_pick_nearest_largest_or_by_box(tmp_path):
    path = _scene(tmp_path, "two", [_two_people(t) for t in range(24)])
    a = np.stack([_centre(_two_people(t)[0]) for t in range(24)])
    b = np.stack([_centre(_two_people(t)[1]) for t in range(24)])
    near = _run(path)
    assert near.detected.all()
    np.testing.assert_allclose(_torso_centres(near), a, atol=2.0)
    large = _run(path, pick="largest")
    np.testing.assert_allclose(_torso_centres(large), b, atol=2.0)
    chosen = _run(path, person_box=(55, 130, 90, 225))
    np.testing.assert_allclose(_torso_centres(chosen), a, atol=2.0)
    # All 33 landmarks in full-image pixels: the box is the blob's box.
    np.testing.assert_allclose(near.person_box[0], [60, 140, 60 + PW - 1, 140 + PH - 1], atol=1.5)


def _switch_scene(t):
    # A walks right; in frames 12-14 A is hidden and B, as big, stands 48 px
    # left of where A was last seen: wholly inside A's crop (128 px square),
    # outside the gate (0.3 + 0.1 (dt - 1) sizes = 24, 32, 40 px for dt = 1, 2, 3).
    if 12 <= t <= 14:
        return [(60 + 2 * 11 - 48, 140, PW, PH)]
    return [(60 + 2 * t, 140, PW, PH)]


def test_identity_switch_is_rejected(tmp_path):
    path = _scene(tmp_path, "switch", [_switch_scene(t) for t in range(24)])
    det = _run(path)
    hidden = (np.arange(24) >= 12) & (np.arange(24) <= 14)
    np.testing.assert_array_equal(det.detected, ~hidden)
    np.testing.assert_array_equal(det.rejected, hidden)
    a = np.stack([_centre((60 + 2 * t, 140, PW, PH)) for t in range(24)])
    np.testing.assert_allclose(_torso_centres(det)[~hidden], a[~hidden], atol=2.0)
    # The filled frames lie on A's path, not on B.
    np.testing.assert_allclose(_torso_centres(det)[hidden], a[hidden], atol=3.0)
    # Without the gate the tracker jumps to B.
    loose = _run(path, max_jump=5.0, max_jump_cap=5.0)
    assert loose.detected[hidden].all() and not loose.rejected[hidden].any()
    assert np.all(np.abs(_torso_centres(loose)[hidden, 0] - a[hidden, 0]) > 40)


def test_other_person_in_the_crop_is_masked_and_the_target_kept(tmp_path):
    # A stands still; a larger block B sits half inside A's crop, so the
    # estimator sees B first on every crop: B is blanked out and A found.
    people = [[(100, 100, PW, PH), (142, 103, 60, 60)]] * 10
    path = _scene(tmp_path, "crowded", people)
    seen = []

    def estimator(img):
        out = blob_estimator(img)
        # The blob's height tells them apart: A is 80 px tall, B 60.
        seen.append(None if out is None else (out[0][31, 1] - out[0][0, 1]) * img.shape[0] + 1)
        return out

    det = detect_video(path, progress=False, estimator=estimator, person_box=(95, 95, 130, 185))
    assert det.detected.all() and not det.rejected.any()
    # Two looks per frame: B first, then A.
    np.testing.assert_allclose(seen, [60, 80] * 10, atol=1.5)
    np.testing.assert_allclose(_torso_centres(det), np.tile(_centre(people[0][0]), (10, 1)), atol=2.0)


def test_backward_pass_covers_frames_before_the_pick(tmp_path):
    # A walks down the image and becomes the nearest only in the last searched
    # frame (t = 30); tracking backward recovers frames 0-29.
    def frame(t):
        return [(60, 60 + 2 * t, PW, PH), (200, 80, 30, 110)]

    path = _scene(tmp_path, "down", [frame(t) for t in range(40)])
    det = _run(path, acquire_seconds=40 / 30, acquire_every=10)
    assert det.detected.all()
    a = np.stack([_centre(frame(t)[0]) for t in range(40)])
    np.testing.assert_allclose(_torso_centres(det), a, atol=2.0)


def test_no_person_and_too_few_detections(tmp_path):
    empty = _scene(tmp_path, "empty", [[]] * 12)
    with pytest.raises(NoPersonError, match="no person"):
        _run(empty)
    brief = _scene(tmp_path, "brief", [[(60, 100, PW, PH)] if t < 4 else [] for t in range(20)])
    with pytest.raises(NoPersonError, match="only 4 of 20"):
        _run(brief)
    assert _run(brief, min_detected=4).detected.sum() == 4


def test_bad_arguments(tmp_path):
    path = _scene(tmp_path, "one", [[(60, 100, PW, PH)]] * 4)
    with pytest.raises(VideoError, match="pick"):
        _run(path, pick="biggest")
    with pytest.raises(VideoError, match="x1 > x0"):
        _run(path, person_box=(50, 50, 40, 80))
    with pytest.raises(VideoError, match="outside"):
        _run(path, person_box=(400, 10, 500, 100))
    with pytest.raises(VideoError, match="past the end"):
        _run(path, start_frame=4)
    with pytest.raises(VideoError, match="max_frames"):
        _run(path, max_frames=0)
    with pytest.raises(VideoError, match="start_frame must be an integer"):
        _run(path, start_frame=1.5)
    with pytest.raises(VideoError, match="max_jump must be a number"):
        _run(path, max_jump="far")
    with pytest.raises(VideoError, match="search_tiles"):
        _run(path, search_tiles=(0.5, 2.0))


def test_default_config_matches_detect_video(tmp_path):
    cfg = default_config()
    assert cfg.pick == "nearest" and cfg.max_gap_s == 0.5 and "path" not in cfg
    with pytest.raises(AttributeError):
        cfg.not_a_setting = 1  # locked
    path = _scene(tmp_path, "cfg", [[(60 + t, 100, PW, PH)] for t in range(10)])
    det = _run(path, **cfg.to_dict())
    assert det.detected.all() and det.num_frames == 10


def test_start_and_max_frames(tmp_path):
    path = _scene(tmp_path, "range", [[(40 + 3 * t, 100, PW, PH)] for t in range(30)])
    det = _run(path, start_frame=10, max_frames=12)
    assert det.num_frames == 12
    np.testing.assert_allclose(det.frame_time, (10 + np.arange(12)) / 30.0)
    np.testing.assert_allclose(_torso_centres(det)[0], _centre((40 + 30, 100, PW, PH)), atol=2.0)


# -- chunks tracked at once (workers > 1): threads here, sharing the stand-in estimator ---------------
def _chunked(monkeypatch, min_frames=20):
    """Chunks of >= min_frames, and a record of how many chunks each run tracked again."""
    monkeypatch.setattr(vdet, "CHUNK_MIN_FRAMES", min_frames)
    again, real = [], vdet._track_chunks

    def record(*a, **kw):
        again.append(real(*a, **kw))
        return again[-1]

    monkeypatch.setattr(vdet, "_track_chunks", record)
    return again


def test_chunks_at_once_give_the_single_pass_result(tmp_path, monkeypatch):
    """One person walking: 3 chunks of 30 frames each pick them on their own, join, and the result is the
    single pass's (the stand-in sees the same blob through any crop)."""
    again = _chunked(monkeypatch)
    path = _scene(tmp_path, "walk", [[(20 + 2 * t, 100, PW, PH)] for t in range(90)])
    one = _run(path)
    many = _run(path, workers=3)
    assert again == [(0, 0)]  # 2 chunks beside the first, both joined at their start
    assert one.detected.all() and many.detected.all()
    np.testing.assert_array_equal(many.landmarks33, one.landmarks33)
    assert _run(path, workers=8).num_frames == 90 and again[-1] == (0, 0)  # more workers than chunks: 4
    with pytest.raises(VideoError, match="workers must be an integer >= 1"):
        _run(path, workers=0)


def test_a_chunk_that_picks_someone_else_is_tracked_again(tmp_path, monkeypatch):
    """The user's box follows A; a later chunk picks on its own, the nearest (B, feet lower): it does not join,
    so it is tracked again from A's track, and the result is the single pass's."""
    again = _chunked(monkeypatch)

    def frame(t):  # A walks right (feet at y = 120); B stands, feet at y = 230
        return [(20 + 2 * t, 40, PW, PH), (250, 120, PW + 6, 110)]

    path = _scene(tmp_path, "two", [frame(t) for t in range(60)])
    box = (15, 35, 50, 125)
    one = _run(path, person_box=box)
    many = _run(path, person_box=box, workers=2)
    assert again == [(1, 30)]  # chunks [0, 30), [30, 60): never the same person, the whole chunk again
    np.testing.assert_array_equal(many.landmarks33, one.landmarks33)
    np.testing.assert_allclose(_torso_centres(many)[-1], _centre(frame(59)[0]), atol=2.0)


def test_a_chunk_that_starts_with_nobody_joins_where_the_tracks_meet(tmp_path, monkeypatch):
    """The person is out of view across the chunks' boundary: the later chunk cannot join at its start; the
    frames from it are tracked again from the first chunk's track until both tracks show the person for an
    overlap (15 frames) in a row, and the chunk's own results are kept from there."""
    again = _chunked(monkeypatch, min_frames=40)
    # the pick at frame 0 (every searched frame alike), so chunks [1, 60) and [60, 120), the second from 45
    gone = range(50, 66)  # in 5 of the overlap's 15 frames: too few to join there
    path = _scene(tmp_path, "gone", [[] if t in gone else [(20 + 2 * t, 100, PW, PH)] for t in range(120)])
    one = _run(path)
    many = _run(path, workers=2)
    ((chunks_again, frames_again),) = again
    # tracked again from 60 until 15 frames in a row agree, after the person is back at 66: 21 frames at least
    assert chunks_again == 1 and 21 <= frames_again < 40, again
    np.testing.assert_array_equal(many.detected, one.detected)
    np.testing.assert_array_equal(many.landmarks33[many.detected], one.landmarks33[one.detected])


def test_a_failed_chunk_is_tracked_again_with_a_warning(tmp_path, monkeypatch):
    again = _chunked(monkeypatch)
    path = _scene(tmp_path, "fail", [[(20 + 2 * t, 100, PW, PH)] for t in range(60)])
    import threading

    main = threading.main_thread()

    def flaky(img):
        if threading.current_thread() is not main:
            raise RuntimeError("worker died")
        return blob_estimator(img)

    with pytest.warns(RuntimeWarning, match="failed .RuntimeError: worker died.; tracking it in this process"):
        det = detect_video(path, progress=False, estimator=flaky, workers=2)
    assert again == [(1, 30)] and det.detected.all()


# ---------------------------------------------------------------------------
# MediaPipe on the demo clip (assets/video/sports2d_demo.mp4, 1768x994, 30 fps).
# The rooftop person is alone for the first ~35 frames; the walker comes in
# from behind the tree on the right at about frame 35 and is in full view
# from about frame 45.
# ---------------------------------------------------------------------------
needs_mediapipe = pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="needs mjxmocap[video]")


def _check_followed(det, max_step):
    """Shared checks on a followed person: detections, image bounds, smooth path, body proportions."""
    kp, ok = det.kp2d, det.detected
    assert ok.mean() >= 0.9, f"detected in {ok.sum()} of {det.num_frames} frames"
    # All 23 landmarks of the (fully visible) person inside the image.
    inside = (kp[..., 0] >= 0) & (kp[..., 0] < det.width) & (kp[..., 1] >= 0) & (kp[..., 1] < det.height)
    assert inside[ok].mean() > 0.98
    assert det.conf[ok].mean() > 0.7
    # One person throughout: the box centre moves smoothly (no frame-to-frame jump).
    c = (det.person_box[:, :2] + det.person_box[:, 2:]) / 2
    size = np.maximum(det.person_box[:, 2] - det.person_box[:, 0], det.person_box[:, 3] - det.person_box[:, 1])
    step = np.linalg.norm(np.diff(c, axis=0), axis=-1) / size[1:]
    assert step.max() < max_step, f"largest step {step.max():.2f} box sizes"
    # Upright body proportions (image y grows downwards).
    L = sk.LANDMARK_ID
    y = kp[..., 1]
    mid = lambda a, b: (y[:, L[a]] + y[:, L[b]]) / 2  # noqa: E731
    order = (mid("l_eye", "r_eye") < mid("l_shoulder", "r_shoulder")) & (
        mid("l_shoulder", "r_shoulder") < mid("l_hip", "r_hip")
    )
    order &= (mid("l_hip", "r_hip") < mid("l_knee", "r_knee")) & (mid("l_knee", "r_knee") < mid("l_ankle", "r_ankle"))
    assert order[ok].mean() > 0.9
    torso = mid("l_hip", "r_hip") - mid("l_shoulder", "r_shoulder")
    leg = mid("l_ankle", "r_ankle") - mid("l_hip", "r_hip")
    ratio = leg[ok] / torso[ok]
    assert np.all((ratio > 1.0) & (ratio < 3.5)), ratio  # adults: hip-ankle ~ 1.5-2 x shoulder-hip
    return c


@pytest.mark.slow
@needs_mediapipe
def test_demo_default_pick_follows_the_walker():
    t0 = time.perf_counter()
    det = detect_video(DEMO, start_frame=50, max_frames=45, progress=False)
    seconds = time.perf_counter() - t0
    assert det.num_frames == 45 and (det.width, det.height) == (1768, 994)
    print(f"\ndemo detection, default pick, 45 frames: {seconds:.1f} s ({1000 * seconds / 45:.0f} ms/frame)")
    _check_followed(det, max_step=0.15)
    # The walker, on the grass: feet in the bottom part of the image in every frame.
    assert np.all(det.person_box[:, 3] > 850)
    # Frame 60 against MediaPipe's own full-frame result there (walker, (1284, 576)-(1496, 944) px
    # for its visible landmarks): our crops map back to the same place.
    k = 10
    vis = det.visibility33[k] > 0.5
    lm = det.landmarks33[k, vis, :2]
    np.testing.assert_allclose([*lm.min(0), *lm.max(0)], [1284, 576, 1496, 944], atol=30)


@pytest.mark.slow
@needs_mediapipe
def test_demo_person_box_follows_the_rooftop_person():
    # The rooftop person's box in frame 0 (from a search on that frame).
    t0 = time.perf_counter()
    det = detect_video(DEMO, max_frames=45, person_box=(585, 90, 715, 470), progress=False)
    seconds = time.perf_counter() - t0
    print(f"\ndemo detection, person_box, 45 frames: {seconds:.1f} s ({1000 * seconds / 45:.0f} ms/frame)")
    _check_followed(det, max_step=0.15)
    # On the roof all along: feet near y = 460, far above the grass.
    assert np.all(det.person_box[:, 3] < 520)


@pytest.mark.slow
@needs_mediapipe
def test_demo_detection_in_two_processes(monkeypatch):
    """The demo in 2 chunks (CHUNK_MIN_FRAMES lowered here; the limit is the parent's), the second in a spawned
    process with its own MediaPipe: it picks the walker, joins at its start, and its landmarks are those of one
    pass up to MediaPipe's dependence on the crop (on the 77-s clip of experiments/bench_detect.py: 1 frame of
    1,597 off by more than 1 px; a pass started 5 frames later, 153)."""
    again = _chunked(monkeypatch, min_frames=60)
    one = detect_video(DEMO, progress=False)
    two = detect_video(DEMO, progress=False, workers=2)
    assert again == [(0, 0)]
    np.testing.assert_array_equal(two.detected, one.detected)
    d = np.linalg.norm(two.kp2d - one.kp2d, axis=-1)[one.detected].max(-1)  # worst landmark per frame, px
    assert np.median(d) < 1.0 and np.mean(d > 5.0) < 0.1, (np.median(d), np.mean(d > 5.0))
