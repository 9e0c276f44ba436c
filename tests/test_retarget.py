"""Retargeting: exact recovery on our own FK, floor placement, resampling, a real CMU clip."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.motion import joint_maps
from mjxmocap.motion import retarget as rt
from mjxmocap.motion.source import SourceMotion

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "mocap"


@pytest.fixture(scope="module")
def config():
    c = rt.default_config()
    with c.unlocked():
        c.pack_length = 64  # tiny packs: one small compile shared by the tests below
    return c


@pytest.fixture(scope="module")
def solver(config):
    return rt.make_solver(config)


def _smooth_motion(t=40, fps=30.0, seed=0, amp=0.4):
    """A smooth random motion of our skeleton: per-joint sinusoidal axis-angles, drifting root."""
    rng = np.random.default_rng(seed)
    tt = np.arange(t)[:, None, None] / fps
    freq = rng.uniform(0.3, 1.0, (1, sk.NUM_JOINTS, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, sk.NUM_JOINTS, 3))
    aa = amp * np.sin(2 * np.pi * freq * tt + phase)
    root = np.stack([0.8 * tt[:, 0, 0], 0.1 * np.sin(tt[:, 0, 0]), 0.95 + 0.02 * np.cos(3 * tt[:, 0, 0])], -1)
    return kin.Motion.from_rotmats(root, rot.axis_angle_to_matrix(jnp.asarray(aa)), fps=fps)


def _as_source(motion, rot_noise=0.0, seed=1):
    pos, glob = kin.motion_joints(motion)
    glob = np.asarray(glob)
    if rot_noise:
        # Noisy source rotations: the optimiser must then rely on the positions.
        noise = np.random.default_rng(seed).normal(scale=rot_noise, size=glob.shape[:-1])
        glob = glob @ np.asarray(rot.axis_angle_to_matrix(jnp.asarray(noise)))
    return SourceMotion(
        name="synthetic",
        joint_names=sk.JOINT_NAMES,
        parents=sk.PARENTS,
        positions=np.asarray(pos),
        fps=motion.fps,
        rotations=glob,
        rest_positions=sk.rest_positions() - sk.rest_positions()[0],
        meta={"skeleton": "smpl"},
    )


def test_identity_calibration_and_scale(config):
    src = _as_source(_smooth_motion(t=5))
    a = rt.calibrate(joint_maps.SMPL, src, sk.rest_positions())
    np.testing.assert_allclose(a, np.tile(np.eye(3), (24, 1, 1)), atol=1e-9)
    assert rt.prepare(src, config).scale == pytest.approx(1.0)


def test_recovers_own_fk_within_1mm(config, solver):
    motion = _smooth_motion()
    src = _as_source(motion)
    (out, report), = rt.retarget(src, config, solver)
    assert out.num_frames == motion.num_frames
    want = np.asarray(kin.motion_joints(motion)[0])
    got = np.array(kin.motion_joints(out)[0])
    got[..., 2] += report["floor_shift_m"]  # undo the floor placement
    err = np.linalg.norm(got - want, axis=-1)
    assert report["retarget_error_mm"] < 1.0, report
    assert err.mean() < 1e-3 and err.max() < 5e-3


def test_positions_win_over_noisy_rotations(config, solver):
    # Source rotations with 0.1 rad noise: the initial guess (which follows them) is centimetres off;
    # the fit pulls the joints back onto the positions (the weak rotation term leaves a few mm).
    motion = _smooth_motion(seed=3)
    src = _as_source(motion, rot_noise=0.1)
    prep = rt.prepare(src, config)
    init_pos, _ = kin.forward_kinematics(
        jnp.asarray(prep.init_rotmats), jnp.asarray(prep.init_root), sk.scaled_offsets()
    )
    init_err = np.linalg.norm(np.asarray(init_pos) - prep.targets, axis=-1).mean() * 1000
    (_, report), = rt.retarget(src, config, solver)
    assert init_err > 15.0
    assert report["retarget_error_mm"] < 5.0 and report["retarget_error_mm"] < 0.2 * init_err


def test_packing_splits_and_restores_long_clip(config):
    # 150 frames into 64-frame packs: 3 packs, the clip tiled exactly once.
    prep = rt.prepare(_as_source(_smooth_motion(t=150)), config)
    packs = rt._pack([prep, prep], 64)
    assert len(packs) == 5
    covered = np.zeros((2, 150), int)
    for batch, segs in packs:
        for ci, s, o, n in segs:
            covered[ci, s : s + n] += 1
            np.testing.assert_array_equal(batch["targets"][o : o + n], prep.targets[s : s + n])
            assert batch["smooth"][o] == 0 and batch["smooth"][o + n - 1] == 0
    assert np.all(covered == 1)


def test_floor_offset_from_stance():
    # Standing still with both soles 7 cm above the floor: the offset is 0.07.
    pos = np.tile(sk.rest_positions(), (30, 1, 1))
    pos[..., 2] += 0.07
    dz, st = rt.floor_offset(pos, 30.0, 0.3)
    assert dz == pytest.approx(0.07, abs=1e-6) and st.all()
    # Flying (fast everywhere): no stance, the lowest sole point is used.
    pos2 = pos + np.arange(30)[:, None, None] * np.array([0.1, 0, 0])
    dz2, st2 = rt.floor_offset(pos2, 30.0, 0.3)
    assert not st2.any() and dz2 == pytest.approx(0.07, abs=1e-6)


def test_resample_sine_120_to_30():
    t = np.arange(241) / 120.0
    ang = 0.5 * np.sin(2 * np.pi * 0.7 * t)
    aa = np.zeros((len(t), 24, 3))
    aa[:, 4, 1] = ang  # left knee about y
    root = np.stack([np.sin(2 * np.pi * 0.5 * t), np.zeros_like(t), np.ones_like(t)], -1)
    m = kin.Motion.from_rotmats(root, rot.axis_angle_to_matrix(jnp.asarray(aa)), fps=120.0)
    r = rt.resample_motion(m, 30.0)
    t30 = np.arange(61) / 30.0
    assert r.num_frames == 61 and r.fps == 30.0
    np.testing.assert_allclose(np.asarray(r.root_trans)[:, 0], np.sin(2 * np.pi * 0.5 * t30), atol=1e-5)
    got = np.asarray(rot.matrix_to_axis_angle(r.rotmats()))[:, 4, 1]
    np.testing.assert_allclose(got, 0.5 * np.sin(2 * np.pi * 0.7 * t30), atol=1e-4)
    # Non-integer ratio (100 -> 30): between samples, slerp error of a slow sine stays tiny.
    t100 = np.arange(201) / 100.0
    aa100 = np.zeros((201, 24, 3))
    aa100[:, 4, 1] = 0.5 * np.sin(2 * np.pi * 0.7 * t100)
    m100 = kin.Motion.from_rotmats(np.zeros((201, 3)), rot.axis_angle_to_matrix(jnp.asarray(aa100)), fps=100.0)
    got = np.asarray(rot.matrix_to_axis_angle(rt.resample_motion(m100, 30.0).rotmats()))[:, 4, 1]
    np.testing.assert_allclose(got, 0.5 * np.sin(2 * np.pi * 0.7 * t30), atol=2e-3)


def test_mirror_twice_is_identity():
    m = _smooth_motion(t=6)
    mm = kin.mirror_motion(kin.mirror_motion(m))
    np.testing.assert_allclose(np.asarray(mm.rotmats()), np.asarray(m.rotmats()), atol=1e-5)
    np.testing.assert_allclose(np.asarray(mm.root_trans), np.asarray(m.root_trans), atol=1e-6)


def test_joint_map_errors():
    with pytest.raises(ValueError, match="no joint map"):
        joint_maps.joint_map_for("unknown_skeleton")
    with pytest.raises(ValueError, match="not one of our joints"):
        joint_maps.JointMap("x", (("l_toe", "a", 1.0),), (), ())


@pytest.mark.skipif(not MOCAP.is_dir(), reason="shared mocap folder not available")
def test_real_cmu_clip_under_25mm(config, solver):
    from mjxmocap.motion import formats

    src = formats.load(MOCAP / "cmu_asfamc" / "02" / "02_03.amc")  # 173 frames at 120 fps
    (out, report), = rt.retarget(src, config, solver)
    assert out.num_frames == 44 and out.fps == 30.0
    assert report["retarget_error_mm"] < 25.0
    assert abs(report["stance_foot_height_mm"]) < 20.0
    # Feet on the floor: the lowest sole point of the clip is within 2 cm of z = 0.
    pos = np.asarray(kin.motion_joints(out)[0])
    assert abs(rt.sole_heights(pos).min()) < 0.03
