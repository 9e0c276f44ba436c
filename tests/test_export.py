"""Output writers on tiny synthetic captures: golden metrics, file round trips, then videos and pictures."""

import copy
import dataclasses
import json
import os
import warnings

import cv2
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjxmocap.body import humanoid
from mjxmocap.body import skeleton as sk
from mjxmocap.camera import pinhole
from mjxmocap.export import bvh as bvh_out
from mjxmocap.export import (
    motion_quality,
    plot_summary,
    read_motion_npz,
    render,
    render_side_view,
    write_bvh,
    write_motion_npz,
    write_overlay,
    write_qpos,
    write_summary,
)
from mjxmocap.export.motion_npz import smpl_poses_from_rotmats
from mjxmocap.export.overlay import draw_overlay_frame, project_joints
from mjxmocap.motion import formats
from mjxmocap.motion.formats import amass
from mjxmocap.motion.formats import bvh as bvh_in
from mjxmocap.motion.source import forward_kinematics_np

FPS = 30.0
MM = 1e-3


def fk(rotmats, root, shape=sk.DEFAULT_SHAPE):
    return forward_kinematics_np(rotmats, root, sk.scaled_offsets(shape), sk.PARENTS)


def rest_motion(t, shape=sk.DEFAULT_SHAPE, step=(0.0, 0.0, 0.0), dz=0.0):
    """Rest pose (feet flat on z = 0, shifted by dz) whose root moves by ``step`` metres per frame."""
    rot = np.tile(np.eye(3), (t, sk.NUM_JOINTS, 1, 1))
    root = np.zeros((t, 3)) + [0.0, 0.0, sk.rest_pelvis_height(shape) + dz] + np.arange(t)[:, None] * np.asarray(step)
    return rot, root


@pytest.fixture(scope="module")
def walk():
    """6 frames: random joint rotations (up to ~60 deg), yaw turning, root walking along x at 1.2 m/s."""
    t = 6
    rng = np.random.default_rng(0)
    rot = Rotation.from_rotvec(rng.normal(0, 0.6, (t * sk.NUM_JOINTS, 3))).as_matrix().reshape(t, sk.NUM_JOINTS, 3, 3)
    rot[:, 0] = Rotation.from_euler("z", np.linspace(0, 1.0, t)[:, None]).as_matrix()
    root = np.stack([1.2 * np.arange(t) / FPS, np.zeros(t), np.full(t, 0.95)], -1)
    pos, glob = fk(rot, root)
    return {"rot": rot, "root": root, "joints": pos, "glob": glob}


# --- golden values: quality metrics ---------------------------------------------


def test_motion_quality_hand_made():
    both = np.ones((5, 2), bool)
    # Feet 1 cm under the floor on every frame: depth 10 mm, 5/5 frames deeper than 5 mm.
    rot, root = rest_motion(5, dz=-0.01)
    q = motion_quality(fk(rot, root)[0], FPS, both)
    assert q["penetration_mean_mm"] == pytest.approx(10.0, abs=0.01)
    assert q["penetration_max_mm"] == pytest.approx(10.0, abs=0.01)
    assert q["penetration_share"] == 1.0
    assert q["floating_mm"] == pytest.approx(0.0, abs=1e-3)
    # 2 cm above the floor while both feet are said to be in contact: floating 20 mm, no penetration.
    rot, root = rest_motion(5, dz=0.02)
    q = motion_quality(fk(rot, root)[0], FPS, both)
    assert q["floating_mm"] == pytest.approx(20.0, abs=0.01)
    assert q["penetration_mean_mm"] == 0.0 and q["penetration_share"] == 0.0
    # Standing body gliding 5 mm/frame along x; only the left foot in contact: it slides 5 mm per frame.
    rot, root = rest_motion(5, step=(0.005, 0.0, 0.0))
    left_only = np.stack([np.ones(5, bool), np.zeros(5, bool)], -1)
    q = motion_quality(fk(rot, root)[0], FPS, left_only)
    assert q["foot_sliding_left_mm"] == pytest.approx(5.0, abs=0.01)
    assert q["foot_sliding_right_mm"] == 0.0  # no contact pair: mean over an empty set is 0
    assert q["foot_sliding_mm"] == pytest.approx(5.0, abs=0.01)
    assert q["contact_share_left"] == 1.0 and q["contact_share_right"] == 0.0
    assert "foot_sliding_tracked_mm" not in q
    # A re-initialisation jumps the body 30 cm between frames 2 and 3 (frame 3 not tracked): the
    # pooled figure counts the jump, the tracked one only the 5 mm pairs with both frames tracked.
    rot, root = rest_motion(6, step=(0.005, 0.0, 0.0))
    root[3:, 0] += 0.3
    q = motion_quality(fk(rot, root)[0], FPS, left_only[:1].repeat(6, 0), success=[1, 1, 1, 0, 1, 1])
    assert q["foot_sliding_mm"] == pytest.approx((4 * 5.0 + 305.0) / 5, abs=0.01)
    assert q["foot_sliding_tracked_mm"] == pytest.approx(5.0, abs=0.01)  # pairs 0-1, 1-2, 4-5
    # 3 cm up with no contact at all: airborne height 30 mm on 100% of frames; floating counts no frame.
    rot, root = rest_motion(5, dz=0.03)
    q = motion_quality(fk(rot, root)[0], FPS, np.zeros((5, 2), bool), success=[1, 1, 0, 1, 1])
    assert q["airborne_height_mm"] == pytest.approx(30.0, abs=0.01) and q["airborne_share"] == 1.0
    assert q["floating_mm"] == 0.0
    assert q["success_share"] == pytest.approx(0.8)
    assert q["frames"] == 5 and q["duration_s"] == pytest.approx(5 / FPS)


def test_motion_quality_counts_only_the_observed_frames():
    """Frames between a capture's segments hold a pose: whatever they hold (here the body 22 m up, as an
    unseen stretch once gave) changes no figure, and no pair or jitter stretch reaches across them."""
    rot, root = rest_motion(12, step=(0.005, 0.0, 0.0))
    seen = np.ones(12, bool)
    seen[4:7] = False
    left = np.stack([np.ones(12, bool), np.zeros(12, bool)], -1)
    qs = []
    for junk in (0.0, 22.0, -3.0):
        r = root.copy()
        r[4:7, 2] += junk
        r[7:, 0] += 0.5  # the next segment starts 0.5 m further on
        qs.append(motion_quality(fk(rot, r)[0], FPS, left, success=~np.eye(12, dtype=bool)[9], observed=seen))
    for q in qs[1:]:
        assert q == pytest.approx(qs[0], abs=1e-6)
    q = qs[0]
    assert q["foot_sliding_left_mm"] == pytest.approx(5.0, abs=0.01)  # pairs inside the two segments only
    assert q["airborne_share"] == 0.0 and q["penetration_max_mm"] < 1.0
    assert q["observed_share"] == pytest.approx(0.75) and q["success_share"] == pytest.approx(8 / 9)
    assert q["contact_share_left"] == 1.0 and q["jitter_m_s3"] == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ValueError, match="observed"):
        motion_quality(fk(rot, root)[0], FPS, left, observed=np.zeros(12, bool))


def test_motion_quality_rejects_bad_input():
    rot, root = rest_motion(3)
    with pytest.raises(ValueError, match=r"contacts must be \[3, 2\]"):
        motion_quality(fk(rot, root)[0], FPS, np.ones((3, 3), bool))
    with pytest.raises(ValueError, match="fps"):
        motion_quality(fk(rot, root)[0], 0.0, np.ones((3, 2), bool))


def test_write_summary_converts_numpy(tmp_path):
    d = {"a": np.float32(1.5), "n": np.int64(3), "ok": np.bool_(True), "v": np.arange(3), "bad": float("nan"),
         "nested": {"p": tmp_path / "x", "names": np.array(["l", "r"])}}  # fmt: skip
    back = json.loads(write_summary(tmp_path / "s.json", d).read_text())
    assert back == {"a": 1.5, "n": 3, "ok": True, "v": [0, 1, 2], "bad": None,
                    "nested": {"p": str(tmp_path / "x"), "names": ["l", "r"]}}  # fmt: skip
    with pytest.raises(TypeError, match="object"):
        write_summary(tmp_path / "t.json", {"x": object()})


# --- motion npz ------------------------------------------------------------------


def test_smpl_poses_invert_the_amass_loader(walk):
    back = amass.smpl_to_local_rotmats(smpl_poses_from_rotmats(walk["rot"]))
    np.testing.assert_allclose(back, walk["rot"], atol=1e-9)


def test_motion_npz_round_trip(tmp_path, walk):
    t = len(walk["root"])
    success = np.arange(t) < 4
    contacts = np.stack([np.arange(t) % 2 == 0, np.ones(t, bool)], -1)
    path = write_motion_npz(tmp_path / "motion.npz", walk["rot"], walk["root"], walk["joints"], sk.DEFAULT_SHAPE, FPS,
                            success=success, contacts=contacts)  # fmt: skip
    m = read_motion_npz(path)
    np.testing.assert_allclose(m["rotmats"], walk["rot"])
    np.testing.assert_allclose(m["root_trans"], walk["root"])
    np.testing.assert_allclose(m["joints"], walk["joints"])
    np.testing.assert_array_equal(m["success"], success)
    np.testing.assert_array_equal(m["contacts"], contacts)
    assert m["observed"].dtype == bool and m["observed"].all()  # default: every frame
    assert m["eased"].dtype == bool and not m["eased"].any()  # default: no frame eased
    seen, eased = np.arange(t) != 2, np.arange(t) == 4
    m2 = read_motion_npz(write_motion_npz(tmp_path / "m2.npz", walk["rot"], walk["root"], walk["joints"],
                                          sk.DEFAULT_SHAPE, FPS, success=success, contacts=contacts, observed=seen,
                                          eased=eased))  # fmt: skip
    np.testing.assert_array_equal(m2["observed"], seen)
    np.testing.assert_array_equal(m2["eased"], eased)
    assert m["foot_locked"].shape == (t, 2) and not m["foot_locked"].any()  # default: no foot locked
    lockd = np.stack([np.arange(t) < 3, np.arange(t) >= 3], -1)
    m3 = read_motion_npz(write_motion_npz(tmp_path / "m3.npz", walk["rot"], walk["root"], walk["joints"],
                                          sk.DEFAULT_SHAPE, FPS, success=success, contacts=contacts,
                                          foot_locked=lockd))  # fmt: skip
    np.testing.assert_array_equal(m3["foot_locked"], lockd)
    assert m["poses"].shape == (t, 72) and m["trans"].shape == (t, 3)
    assert m["fps"] == m["mocap_framerate"] == FPS
    assert (m["up_axis"], m["units"]) == ("z", "m")
    assert m["joint_names"] == sk.JOINT_NAMES and m["shape_names"] == sk.SHAPE_NAMES
    assert "betas" not in m and "gender" not in m  # we have no SMPL shape: none is invented
    np.testing.assert_array_equal(m["shape"], sk.DEFAULT_SHAPE)
    with np.load(path, allow_pickle=False) as raw:  # every key readable without pickle
        assert all(raw[k] is not None for k in raw.files)
    with pytest.raises(ValueError, match=r"joints must be \[6, 24, 3\]"):
        write_motion_npz(tmp_path / "bad.npz", walk["rot"], walk["root"], walk["joints"][:, :23], sk.DEFAULT_SHAPE,
                         FPS, success=success, contacts=contacts)  # fmt: skip
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="missing keys"):
        read_motion_npz(tmp_path / "other.npz")


def _amass_file(tmp_path, walk):
    t = len(walk["root"])
    return write_motion_npz(tmp_path / "m.npz", walk["rot"], walk["root"], walk["joints"], sk.DEFAULT_SHAPE, FPS,
                            success=np.ones(t, bool), contacts=np.ones((t, 2), bool))  # fmt: skip


def test_motion_npz_reads_back_through_the_amass_loader(tmp_path, walk):
    src = formats.load(_amass_file(tmp_path, walk))  # dispatches on the 'poses' key
    assert src.meta["format"] == "amass" and src.fps == FPS and src.joint_names == sk.JOINT_NAMES
    np.testing.assert_allclose(src.rotations, walk["glob"], atol=1e-5)
    # Body relative to the pelvis matches; where the pelvis goes is the next test.
    np.testing.assert_allclose(src.positions - src.positions[:, :1], walk["joints"] - walk["joints"][:, :1], atol=1e-5)


def test_amass_loader_places_the_pelvis_where_smpl_would(tmp_path, walk):
    src = amass.load_amass(_amass_file(tmp_path, walk))
    np.testing.assert_allclose(src.positions[:, 0], walk["root"], atol=1e-3)


# --- BVH ---------------------------------------------------------------------------


def test_bvh_round_trip_through_the_project_reader(tmp_path, walk):
    path = write_bvh(tmp_path / "walk.bvh", walk["rot"], walk["root"], sk.DEFAULT_SHAPE, FPS)
    src = bvh_in.load_bvh(path)  # units="auto" must find metres
    assert src.meta["unit_m"] == 1.0
    assert src.fps == FPS and src.positions.shape[0] == len(walk["root"])
    idx = [src.joint_names.index(n) for n in sk.JOINT_NAMES]
    # Hierarchy: our 24 joints with our parents, then one End Site per leaf (head, hands, toes).
    parents = [src.joint_names[src.parents[i]] if src.parents[i] >= 0 else None for i in idx]
    assert parents == [None] + [sk.JOINT_NAMES[p] for p in sk.PARENTS[1:]]
    assert sorted(set(src.joint_names) - set(sk.JOINT_NAMES)) == ["head_end", "l_foot_end", "l_hand_end",
                                                                  "r_foot_end", "r_hand_end"]  # fmt: skip
    # The reader undoes the file's axes (y up, facing +z) and units: FK agrees within 1 mm.
    np.testing.assert_allclose(src.positions[:, idx], walk["joints"], atol=1 * MM)
    d = bvh_in.parse_bvh(path)
    assert d["frame_time"] == pytest.approx(1 / FPS, abs=1e-8) and len(d["motion"]) == len(walk["root"])
    assert d["channels"][0][:3] == ["Xposition", "Yposition", "Zposition"]
    chans = [d["channels"][d["names"].index(n)] for n in sk.JOINT_NAMES]
    orders = ["".join(c[0] for c in ch if c.endswith("rotation")) for ch in chans]
    assert orders == list(bvh_out.ROTATION_ORDERS)
    assert orders[sk.JOINT_ID["l_knee"]] == "XZY"  # knee flexion (our y = BVH X) first, never the middle angle
    np.testing.assert_array_equal(d["offsets"][0], 0.0)  # absolute root positions (see bvh module doc)


# Blender's default import (axis_forward='-Z', axis_up='Y'): BVH (x, y, z) -> Blender (x, -z, y).
BLENDER_FROM_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize("stature", [1.70, 1.85])
def test_bvh_axes_and_scale_for_blender(tmp_path, stature):
    shape = np.array([stature, 1.0, 1.0, 1.0, 70.0])
    rot, root = rest_motion(2, shape)
    d = bvh_in.parse_bvh(write_bvh(tmp_path / "rest.bvh", rot, root, shape, FPS))
    local = np.tile(np.eye(3), (2, len(d["names"]), 1, 1))  # rest pose: every angle 0
    assert np.allclose(d["motion"][:, 3:], 0.0)
    pos, _ = forward_kinematics_np(local, d["motion"][:, :3], d["offsets"], d["parents"])
    p = {n: pos[0, i] for i, n in enumerate(d["names"])}  # file frame, metres
    # Upright along +Y: the top of the head (End Site) at the stature, toes just above the floor.
    assert p["head_end"][1] == pytest.approx(stature, abs=1 * MM)
    assert p["head"][1] - p["l_ankle"][1] > 0.75 * stature
    assert 0.0 <= p["l_foot_end"][1] < 0.02
    # Facing +Z (toes ahead of ankles), left at +X.
    assert p["l_foot_end"][2] > p["l_ankle"][2] + 0.1
    assert p["l_hip"][0] > 0 > p["r_hip"][0]
    # After Blender's default axis conversion: stands along +Z, faces -Y, metres unchanged.
    b = {n: BLENDER_FROM_BVH @ v for n, v in p.items()}
    assert b["head_end"][2] == pytest.approx(stature, abs=1 * MM)
    assert b["l_foot_end"][1] < b["l_ankle"][1] - 0.1


def test_bvh_rejects_non_rotations(tmp_path, walk):
    bad = walk["rot"].copy()
    bad[2, 5] *= 2.0
    with pytest.raises(ValueError, match=r"rotmats\[2, 5\] \(r_knee\) is not a rotation"):
        write_bvh(tmp_path / "x.bvh", bad, walk["root"], sk.DEFAULT_SHAPE, FPS)


# --- qpos ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def spec():
    return humanoid.build()


def rest_qpos(spec, t, speed=1.2):
    """qpos [t, 76]: rest pose, pelvis walking along +x at ``speed`` m/s."""
    q = np.tile(spec.model.qpos0, (t, 1))
    q[:, 0] += speed * np.arange(t) / FPS
    return q


def test_write_qpos_and_replay(tmp_path, spec):
    q = rest_qpos(spec, 4)
    q[:, spec.hinge_qpos_adr[sk.JOINT_ID["l_knee"] - 1, 1]] = 0.5
    path = write_qpos(tmp_path / "qpos", q)
    assert path.name == "qpos.npy"
    back = np.load(path, allow_pickle=False)
    assert back.shape == (4, humanoid.QPOS_SIZE) and back.dtype == np.float64
    # The replay of the module docstring, without the viewer: pelvis body where qpos puts it.
    data = mujoco.MjData(spec.model)
    for row in back:
        data.qpos[:] = row
        mujoco.mj_forward(spec.model, data)
        np.testing.assert_allclose(data.xpos[spec.body_ids[0]], row[:3], atol=1e-9)
    q[1, 3:7] = [2.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"qpos\[1, 3:7\]"):
        write_qpos(tmp_path / "bad.npy", q)
    with pytest.raises(ValueError, match=r"qpos must be \[T, 76\]"):
        write_qpos(tmp_path / "bad.npy", q[:, :70])


# --- overlay ---------------------------------------------------------------------------

W, H = 240, 180


def _video(path, values):
    """A grey video whose frame k has brightness values[k]."""
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (W, H))
    for v in values:
        vw.write(np.full((H, W, 3), v, np.uint8))
    vw.release()


def _frames(path):
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            return np.array(out)
        out.append(f)


def test_overlay_draws_the_projection(tmp_path):
    rot, root = rest_motion(3)
    joints = fk(rot, root)[0]
    R, t = pinhole.look_at(np.array([0.0, -3.5, 1.0]), np.array([0.0, 0.0, 0.9]))
    cam = pinhole.camera_from_fov(W, H, 60.0, R, t)
    kp = np.full((3, sk.NUM_LANDMARKS, 2), np.nan)
    kp[0] = [220.0, 160.0]  # frame 0: every detection on one spot in the lower-right corner, full confidence
    conf = np.ones((3, sk.NUM_LANDMARKS))
    _video(tmp_path / "in.mp4", [40, 80, 120, 160, 200, 240])
    out = tmp_path / "overlay.mp4"
    fourcc = write_overlay(tmp_path / "in.mp4", out, joints, cam, kp, conf, success=[True, False, True],
                           frame_indices=np.array([1, 3, 5]), progress=False)  # fmt: skip
    assert fourcc in ("avc1", "mp4v")
    frames = _frames(out).astype(int)
    assert frames.shape == (3, H, W, 3)
    # Background of each output frame is the input frame its row points to (1, 3, 5).
    np.testing.assert_allclose(frames[:, 100, 10].mean(-1), [80, 160, 240], atol=6)
    # Middle of the left thigh, where the camera puts it: green when tracked, red when not.
    pix, _ = project_joints(cam, joints)
    u, v = np.round(0.5 * (pix[0, sk.JOINT_ID["l_hip"]] + pix[0, sk.JOINT_ID["l_knee"]])).astype(int)
    patch = frames[:, v - 1 : v + 2, u - 1 : u + 2].reshape(3, -1, 3)  # BGR
    g_minus_r = (patch[..., 1] - patch[..., 2]).max(-1)
    r_minus_g = (patch[..., 2] - patch[..., 1]).max(-1)
    assert g_minus_r[0] > 80 and r_minus_g[1] > 80
    # The detection dot (yellow: high G and R, low B) on frame 0 only.
    dot = frames[:, 160, 220]
    assert dot[0, 1] > 150 and dot[0, 2] > 150 and dot[0, 0] < 100
    assert abs(dot[1, 1] - dot[1, 2]) < 15  # frame 1: no detection there, grey
    # a row where the person was not detected: no body drawn (frame 2 was green above)
    write_overlay(tmp_path / "in.mp4", out, joints, cam, kp, conf, success=[True, False, True],
                  frame_indices=np.array([1, 3, 5]), progress=False, observed=[True, True, False])  # fmt: skip
    again = _frames(out).astype(int)
    p2 = again[:, v - 1 : v + 2, u - 1 : u + 2].reshape(3, -1, 3)
    assert (p2[0, :, 1] - p2[0, :, 2]).max() > 80 and np.abs(p2[2, :, 1] - p2[2, :, 2]).max() < 15


def test_video_writer_probe_prints_nothing_and_stderr_comes_back(tmp_path, capfd):
    from mjxmocap.export import _video as vid

    writer, fourcc = vid.open_writer(tmp_path / "v.mp4", 30.0, 64, 48)
    for k in range(3):
        vid.write_frame(writer, np.full((48, 64, 3), 60 * k, np.uint8))
    writer.release()
    # FFmpeg's encoder-probe errors (a failed H.264 open) are silenced, at the descriptor level
    assert fourcc in vid.FOURCCS and capfd.readouterr().err == ""
    assert _frames(tmp_path / "v.mp4").shape == (3, 48, 64, 3)
    os.write(2, b"after\n")  # descriptor 2 is the caller's again
    assert capfd.readouterr().err == "after\n"


def test_overlay_dot_opacity_follows_confidence():
    frame = np.zeros((H, W, 3), np.uint8)
    kp = np.full((sk.NUM_LANDMARKS, 2), np.nan)
    kp[0], kp[1] = (60.0, 120.0), (180.0, 120.0)
    conf = np.zeros(sk.NUM_LANDMARKS)
    conf[0], conf[1] = 1.0, 0.5
    behind = -np.ones(sk.NUM_JOINTS)  # skeleton behind the camera: nothing drawn
    out = draw_overlay_frame(frame, np.zeros((sk.NUM_JOINTS, 2)), behind, True, kp, conf, legend=False)
    # Green channel of the dot colour (230) scaled by the opacity: 230 and 115.
    assert out[120, 60, 1] == 230 and abs(int(out[120, 180, 1]) - 115) <= 1
    assert out.sum() == out[100:140].sum()  # nothing else drawn


def test_overlay_rejects_a_camera_of_another_size(tmp_path):
    _video(tmp_path / "in.mp4", [50])
    cam = pinhole.camera_from_fov(2 * W, 2 * H)
    rot, root = rest_motion(1)
    with pytest.raises(ValueError, match="480x360 px but"):
        write_overlay(tmp_path / "in.mp4", tmp_path / "o.mp4", fk(rot, root)[0], cam,
                      np.zeros((1, sk.NUM_LANDMARKS, 2)), np.ones((1, sk.NUM_LANDMARKS)), progress=False)  # fmt: skip


# --- side-view render -------------------------------------------------------------------


def test_humanoid_floor_is_textured(spec):
    # render.py adds no floor because the humanoid's own is checker-textured: keep it that way.
    mat = spec.model.geom_matid[spec.floor_geom]
    assert mat >= 0 and np.any(spec.model.mat_texid[mat] >= 0)


def _check_side_video(path, t=4):
    frames = _frames(path)
    assert frames.shape == (t, 96, 128, 3)
    assert frames.std(axis=(1, 2, 3)).min() > 10  # not blank


def test_render_side_view(tmp_path, spec):
    out = tmp_path / "side.mp4"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        used = render_side_view(out, rest_qpos(spec, 4), FPS, spec, width=128, height=96, progress=False)
    # MUJOCO_GL=egl (conftest) renders on this CPU-only machine; elsewhere the fallback must say so.
    assert used == "mujoco" or any("falling back" in str(w.message) for w in caught)
    _check_side_video(out)


def test_render_side_view_labels_a_held_pose(tmp_path, spec):
    """Rows where the person was not detected hold the last pose: rendered once, their label says so."""
    q = rest_qpos(spec, 4)
    q[2:] = q[1]
    out = tmp_path / "held.mp4"
    render_side_view(out, q, FPS, spec, width=480, height=96, progress=False, observed=[True, True, False, False])
    f = _frames(out).astype(float)
    # past the end of the short label, inside the long one: the label's black box
    black = (f[:, -12:, 150:300].max(-1) < 15).mean(axis=(1, 2))
    assert black[2] > 0.15 and black[3] > 0.15 and black[1] < 0.05, black  # measured: 0.27 and 0.008
    np.testing.assert_allclose(f[2, :-20], f[3, :-20], atol=3)  # the same picture above the label


def test_render_floor_mirrors_nothing(spec):
    """A mirrored leg under the floor reads as a leg sunk through it: the render's copy of the model
    reflects nothing, and the spec's model (shared, also what qpos.npy replays in) keeps its floor."""
    m = render._offscreen_model(spec.model, 128, 96)
    assert np.all(m.mat_reflectance == 0.0)
    assert spec.model.mat_reflectance[spec.model.geom_matid[spec.floor_geom]] > 0.0


def test_render_shadow_follows_the_humanoid(tmp_path, spec):
    # 6 m from the origin, beyond the reach of a light that stays where the model put it
    q = rest_qpos(spec, 2, speed=0.0)
    q[:, :2] += (6.0, -4.0)
    dark = copy.deepcopy(spec.model)
    dark.light_castshadow[:] = False
    frames = []
    for name, s in (("shadow", spec), ("none", dataclasses.replace(spec, model=dark))):
        if render_side_view(tmp_path / f"{name}.mp4", q, FPS, s, width=160, height=120, progress=False) != "mujoco":
            pytest.skip("no OpenGL here (the fallback draws no shadow)")
        frames.append(_frames(tmp_path / f"{name}.mp4")[0].astype(float))
    # the shadow darkens the floor at the feet (lower half: 65 px by > 25 levels; a light
    # left at the origin: none), and nothing above the floor changes
    diff = (frames[1] - frames[0]).mean(-1)
    assert (diff[60:] > 25).sum() > 30, (diff[60:] > 25).sum()
    assert np.abs(diff[:40]).mean() < 1.0


def test_render_falls_back_without_gl(tmp_path, spec, monkeypatch):
    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded")

    monkeypatch.setattr(render.mujoco, "Renderer", no_gl)
    out = tmp_path / "side.mp4"
    with pytest.warns(RuntimeWarning, match="falling back to a matplotlib stick figure"):
        used = render_side_view(out, rest_qpos(spec, 4), FPS, spec, width=128, height=96, progress=False)
    assert used == "matplotlib"
    _check_side_video(out)
    with pytest.raises(RuntimeError, match="offscreen rendering is unavailable"):
        render_side_view(out, rest_qpos(spec, 2), FPS, spec, progress=False, backend="mujoco")


# --- summary plot ----------------------------------------------------------------------------


def test_plot_summary_writes_a_png(tmp_path):
    rot, root = rest_motion(8, step=(0.01, 0.0, 0.0))
    contacts = np.stack([np.arange(8) < 5, np.arange(8) > 2], -1)
    path = plot_summary(tmp_path / "summary.png", fk(rot, root)[0], FPS, contacts, np.arange(8) < 6)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(path))
    assert img is not None and img.shape == (800, 1000, 3) and img.std() > 10
    # frames where the person was not detected are shaded grey in every panel
    seen = np.arange(8) != 4
    img2 = cv2.imread(str(plot_summary(tmp_path / "s2.png", fk(rot, root)[0], FPS, contacts, np.arange(8) < 6,
                                       observed=seen)))  # fmt: skip
    grey = np.all(np.abs(img2.astype(int) - 196) < 12, axis=-1) & ~np.all(np.abs(img.astype(int) - 196) < 12, axis=-1)
    assert grey.sum() > 2000
    # locked feet: bars in the feet's colours along the foot panel's bottom (only there: the rest as without)
    locked = np.stack([np.arange(8) < 4, np.zeros(8, bool)], -1)
    img3 = cv2.imread(str(plot_summary(tmp_path / "s3.png", fk(rot, root)[0], FPS, contacts, np.arange(8) < 6,
                                       foot_locked=locked)))  # fmt: skip
    img0 = cv2.imread(str(plot_summary(tmp_path / "s0.png", fk(rot, root)[0], FPS, contacts, np.arange(8) < 6,
                                       foot_locked=np.zeros((8, 2), bool))))  # the same legend, no bar  # fmt: skip
    changed = np.any(np.abs(img3.astype(int) - img0.astype(int)) > 40, axis=-1)
    rows = np.flatnonzero(changed.any(1))
    assert changed.sum() > 300 and rows.max() < 400  # the foot panel is the top 3/7 of the figure
    with pytest.raises(ValueError, match="foot_locked"):
        plot_summary(tmp_path / "s4.png", fk(rot, root)[0], FPS, contacts, np.arange(8) < 6, foot_locked=locked[:5])
