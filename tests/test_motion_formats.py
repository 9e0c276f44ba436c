"""Mocap loaders on tiny synthetic files (golden values), plus a few cheap real-file checks."""

import json
from pathlib import Path

import numpy as np
import pytest

from mjxmocap.motion import formats
from mjxmocap.motion.formats import amass, amp_npz, asf_amc, bvh, deepmimic
from mjxmocap.motion.source import CMU_UNIT_M, SourceMotion, resample_source

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"
needs_mocap = pytest.mark.skipif(not MOCAP.is_dir(), reason="shared mocap folder not available")

# --- ASF / AMC -------------------------------------------------------------

ASF = """# tiny
:version 1.10
:name TEST
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name femur
     direction 0 -1 0
     length 9.0
     axis 0 0 0 XYZ
    dof rx ry rz
  end
  begin
     id 2
     name tibia
     direction 0 -1 0
     length 4.5
     axis 0 0 0 XYZ
    dof rx
  end
:hierarchy
  begin
    root femur
    femur tibia
  end
"""
AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 0 10 0 0 0 0
femur 0 0 0
tibia 0
2
root 0 10 0 0 0 0
femur 0 0 0
tibia 90
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_asf_amc_golden(tmp_path):
    _write(tmp_path, "t.asf", ASF)
    src = asf_amc.load_amc(_write(tmp_path, "t_01.amc", AMC))
    assert src.joint_names == ("root", "femur", "tibia", "tibia_end") and src.num_frames == 2
    u = 0.0254 / 0.45
    # CMU y-up -> ours z-up: root y = 10 units -> z = 10 u; femur 9 units down -> knee at z = u.
    np.testing.assert_allclose(src.positions[0, 0], [0, 0, 10 * u], atol=1e-6)
    np.testing.assert_allclose(src.positions[0, 2], [0, 0, 1 * u], atol=1e-6)
    np.testing.assert_allclose(src.positions[0, 3], [0, 0, -3.5 * u], atol=1e-6)
    # Knee rx = +90 deg about CMU x (= our y): the shin (0,-1,0)_cmu turns to (0,0,-1)_cmu = backwards... in
    # CMU coords Rx(90) (0,-1,0) = (0,0,-1); CMU z is our x, so the foot is 4.5 u behind the knee.
    np.testing.assert_allclose(src.positions[1, 3] - src.positions[1, 2], [-4.5 * u, 0, 0], atol=1e-6)
    np.testing.assert_allclose(src.rotations[0], np.tile(np.eye(3), (4, 1, 1)), atol=1e-6)
    assert src.meta["skeleton"] == "cmu_asf"


def test_asf_amc_errors(tmp_path):
    _write(tmp_path, "t.asf", ASF)
    with pytest.raises(ValueError, match="tibia has 2 values"):
        asf_amc.load_amc(_write(tmp_path, "a.amc", AMC.replace("tibia 90", "tibia 90 4")))
    with pytest.raises(ValueError, match="before the first frame"):
        asf_amc.load_amc(_write(tmp_path, "b.amc", "root 0 0 0 0 0 0\n1\n"))
    with pytest.raises(ValueError, match="unknown bone"):
        asf_amc.parse_asf(_write(tmp_path, "bad.asf", ASF.replace("femur tibia", "femur fibula")))
    with pytest.raises(ValueError, match="no :bonedata"):
        asf_amc.parse_asf(_write(tmp_path, "empty.asf", ":version 1\n"))


@needs_mocap
def test_cmu_real_units_and_frames():
    src = formats.load(MOCAP / "cmu_asfamc" / "02" / "02_03.amc")
    assert src.num_frames == 173 and src.fps == 120
    femur = np.linalg.norm(src.rest_positions[src.index("ltibia")] - src.rest_positions[src.index("lfemur")])
    assert 0.38 < femur < 0.46
    # Standing on the floor: the lowest toe is near z = 0 and the root ~1 m up.
    assert abs(np.percentile(src.positions[:, src.index("ltoes"), 2], 5)) < 0.08
    assert 0.8 < np.median(src.positions[:, 0, 2]) < 1.1


# --- BVH -------------------------------------------------------------------

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Knee
  {
    OFFSET 0 -0.5 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0083333
0 1 0 0 0 0 0 0 0
0 1 0 0 0 0 0 0 90
"""


def test_bvh_golden(tmp_path):
    src = bvh.load_bvh(_write(tmp_path, "t.bvh", BVH), units=1.0)
    assert src.joint_names == ("Hips", "Knee", "Knee_end") and src.fps == 120
    np.testing.assert_allclose(src.positions[0, 2], [0, 0, 0.1], atol=1e-6)
    # Knee Xrotation 90: (0,-0.4,0) -> (0,0,-0.4) in BVH coords; BVH z is our x.
    np.testing.assert_allclose(src.positions[1, 2] - src.positions[1, 1], [-0.4, 0, 0], atol=1e-6)


def test_bvh_errors(tmp_path):
    with pytest.raises(ValueError, match="header says 3 frames"):
        bvh.load_bvh(_write(tmp_path, "a.bvh", BVH.replace("Frames: 2", "Frames: 3")), units=1.0)
    with pytest.raises(ValueError, match="must have 9 values"):
        bvh.load_bvh(_write(tmp_path, "b.bvh", BVH.replace("0 0 0 90", "0 0 90")), units=1.0)
    with pytest.raises(ValueError, match="no HIERARCHY"):
        bvh.load_bvh(_write(tmp_path, "c.bvh", "hello\n"))
    with pytest.raises(ValueError, match="cannot infer BVH units"):
        bvh.load_bvh(_write(tmp_path, "d.bvh", BVH))  # 0.9 tall: no plausible unit


@needs_mocap
def test_cmu_bvh_real_units():
    src = formats.load(MOCAP / "cmu_bvh" / "131_03.bvh")
    assert src.num_frames == 1102 and src.meta["unit_m"] == pytest.approx(CMU_UNIT_M)
    femur = np.linalg.norm(src.rest_positions[src.index("LeftKnee")] - src.rest_positions[src.index("LeftHip")])
    assert 0.38 < femur < 0.46


# --- AMP npz ---------------------------------------------------------------


def _amp_arrays(t=3):
    quat = np.zeros((t, 3, 4), np.float32)
    quat[..., 3] = 1.0  # x, y, z, w
    # Frame 1: left_shin bent 90 deg about +y (x, y, z, w) = (0, sin45, 0, cos45).
    quat[1, 1] = [0, np.sin(np.pi / 4), 0, np.cos(np.pi / 4)]
    return {
        "rotation": quat,
        "root_translation": np.tile(np.array([0.0, 0.0, 1.0], np.float32), (t, 1)),
        "fps": np.float32(60),
        "is_local": np.bool_(True),
        "node_names": np.array(["pelvis", "left_shin", "left_foot"]),
        "parent_indices": np.array([-1, 0, 1], np.int32),
        "local_translation": np.array([[0, 0, 1], [0, 0.1, -0.5], [0, 0, -0.4]], np.float32),
    }


def test_amp_npz_golden(tmp_path):
    p = tmp_path / "amp.npz"
    np.savez(p, **_amp_arrays())
    src = formats.load(p)
    assert src.joint_names == ("pelvis", "left_shin", "left_foot", "left_toe") and src.fps == 60
    np.testing.assert_allclose(src.positions[0, 2], [0, 0.1, 0.1], atol=1e-6)
    # Ry(90) maps (0, 0, -0.4) to (-0.4, 0, 0).
    np.testing.assert_allclose(src.positions[1, 2] - src.positions[1, 1], [-0.4, 0, 0], atol=1e-6)
    np.testing.assert_allclose(src.positions[0, 3] - src.positions[0, 2], amp_npz.TOE_OFFSET, atol=1e-6)


def test_amp_npz_errors(tmp_path):
    a = _amp_arrays()
    bad = dict(a)
    del bad["fps"]
    np.savez(tmp_path / "a.npz", **bad)
    with pytest.raises(ValueError, match="lacks keys"):
        amp_npz.load_amp_npz(tmp_path / "a.npz")
    bad = dict(a, rotation=a["rotation"][:, :2])
    np.savez(tmp_path / "b.npz", **bad)
    with pytest.raises(ValueError, match="rotation must be"):
        amp_npz.load_amp_npz(tmp_path / "b.npz")
    # An object array needs pickle: refused, never loaded.
    np.savez(tmp_path / "c.npz", **dict(a, node_names=np.array([{"x": 1}] * 3, dtype=object)))
    with pytest.raises(ValueError, match="without pickle"):
        amp_npz.load_amp_npz(tmp_path / "c.npz")


# --- DeepMimic -------------------------------------------------------------


def _dm_frame(dt, knee=0.0):
    ident = [1.0, 0.0, 0.0, 0.0]
    f = [dt, 0.0, 0.9, 0.0] + ident + ident + ident  # root pos, root, chest, neck
    f += ident + [knee] + ident + ident + [0.0]  # right hip, knee, ankle, shoulder, elbow
    f += ident + [0.0] + ident + ident + [0.0]  # left side
    return f


def test_deepmimic_golden(tmp_path):
    frames = [_dm_frame(0.1), _dm_frame(0.1, knee=-np.pi / 2), _dm_frame(0.0)]
    src = deepmimic.load_deepmimic(_write(tmp_path, "m.txt", json.dumps({"Loop": "none", "Frames": frames})))
    assert src.fps == 10 and src.num_frames == 3
    k, a = src.index("right_knee"), src.index("right_ankle")
    # DeepMimic right is +z; ours -y. Right hip 0.0849 to the right.
    np.testing.assert_allclose(src.positions[0, src.index("right_hip")], [0, -0.084887, 0.9], atol=1e-6)
    # Knee -90 deg about z: the shin (0,-1,0) turns to (-1,0,0) (backwards, x is forward in both frames).
    np.testing.assert_allclose(src.positions[1, a] - src.positions[1, k], [-0.40987, 0, 0], atol=1e-6)


def test_deepmimic_uneven_dt_resampled(tmp_path):
    frames = [_dm_frame(0.1), _dm_frame(0.2), _dm_frame(0.1), _dm_frame(0.1), _dm_frame(0.0)]
    src = deepmimic.load_deepmimic(_write(tmp_path, "m.txt", json.dumps({"Frames": frames})))
    assert src.fps == 10 and src.num_frames == 6  # 0.5 s at 10 fps


def test_deepmimic_errors(tmp_path):
    with pytest.raises(ValueError, match="must be"):
        deepmimic.load_deepmimic(_write(tmp_path, "a.txt", json.dumps({"Frames": [[0.1, 1, 2], [0, 1, 2]]})))
    with pytest.raises(ValueError, match="not a DeepMimic JSON"):
        deepmimic.load_deepmimic(_write(tmp_path, "b.txt", "{nope"))
    with pytest.raises(ValueError, match="dt > 0"):
        deepmimic.load_deepmimic(_write(tmp_path, "c.txt", json.dumps({"Frames": [_dm_frame(0.0), _dm_frame(0.0)]})))


# --- AMASS -----------------------------------------------------------------


def test_amass_axis_change(tmp_path):
    t = 2
    poses = np.zeros((t, 156))
    poses[:, :3] = [np.pi / 2, 0, 0]  # SMPL y-up body stood upright in AMASS's z-up world
    poses[1, 4 * 3 : 4 * 3 + 3] = [0.7, 0, 0]  # left knee about SMPL x (the body's left axis)
    np.savez(tmp_path / "a.npz", poses=poses, trans=np.zeros((t, 3)), betas=np.zeros(16), mocap_framerate=120.0)
    src = formats.load(tmp_path / "a.npz")
    from mjxmocap.body import skeleton as sk

    head, pelvis = src.positions[0, sk.JOINT_ID["head"]], src.positions[0, sk.JOINT_ID["pelvis"]]
    assert head[2] - pelvis[2] > 0.5  # upright
    # The SMPL knee rotation about its x (left) axis becomes a rotation about our y (left) axis.
    local = amass.smpl_to_local_rotmats(poses)
    c, s = np.cos(0.7), np.sin(0.7)
    np.testing.assert_allclose(local[1, sk.JOINT_ID["l_knee"]], [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-9)
    # Our rest up axis (z) maps to world up through the root.
    np.testing.assert_allclose(local[0, 0] @ [0, 0, 1], [0, 0, 1], atol=1e-9)


def test_amass_errors(tmp_path):
    np.savez(tmp_path / "a.npz", poses=np.zeros((2, 50)), trans=np.zeros((2, 3)), mocap_framerate=30.0)
    with pytest.raises(ValueError, match="72"):
        amass.load_amass(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", poses=np.zeros((2, 72)), trans=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="mocap_framerate"):
        amass.load_amass(tmp_path / "b.npz")
    with pytest.raises(ValueError, match="unknown motion file type"):
        formats.load(tmp_path / "x.fbx")


def test_source_validation_and_resample():
    pos = np.zeros((5, 2, 3), np.float32)
    pos[:, 1, 0] = np.arange(5)  # x = frame index at 4 fps
    src = SourceMotion("s", ("a", "b"), np.array([-1, 0]), pos, fps=4.0)
    r = resample_source(src, 2.0)
    np.testing.assert_allclose(r.positions[:, 1, 0], [0, 2, 4])
    with pytest.raises(ValueError, match="topological"):
        SourceMotion("s", ("a", "b"), np.array([-1, 1]), pos, fps=4.0)
    with pytest.raises(ValueError, match="positions must be"):
        SourceMotion("s", ("a", "b"), np.array([-1, 0]), pos[:, :1], fps=4.0)


def test_resample_rotations_is_scipys_slerp_for_every_joint_at_once():
    from scipy.spatial.transform import Rotation, Slerp

    from mjxmocap.motion.source import resample_rotations

    rng = np.random.default_rng(7)
    t_n, joints = 12, 5
    rm = Rotation.random(t_n * joints, random_state=3).as_matrix().reshape(t_n, joints, 3, 3)
    rm[4] = rm[3]  # a held pose: the near-identical branch
    times = np.cumsum(rng.uniform(0.05, 0.3, t_n))
    new = np.concatenate([rng.uniform(times[0] - 1, times[-1] + 1, 40), times])  # past both ends too
    out = resample_rotations(times, rm, new)
    clipped = np.clip(new, times[0], times[-1])
    for j in range(joints):  # the reference: scipy's Slerp, one joint at a time
        ref = Slerp(times, Rotation.from_matrix(rm[:, j]))(clipped).as_matrix()
        np.testing.assert_allclose(out[:, j], ref, atol=1e-9)
    with pytest.raises(ValueError, match="increasing"):
        resample_rotations(times[::-1], rm, new)
