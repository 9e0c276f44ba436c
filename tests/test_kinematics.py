import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk


def _random_motion(t=5, seed=0):
    rng = np.random.default_rng(seed)
    aa = rng.normal(scale=0.4, size=(t, sk.NUM_JOINTS, 3))
    return kin.Motion.from_rotmats(rng.normal(size=(t, 3)), rot.axis_angle_to_matrix(jnp.asarray(aa)))


def test_skeleton_tables_consistent():
    assert len(sk.JOINT_NAMES) == 24 and sk.PARENTS[0] == -1
    assert all(sk.PARENTS[j] < j for j in range(1, 24))
    assert np.all(sk.MIRROR_PERM[sk.MIRROR_PERM] == np.arange(24))
    # Rest pose: stature is the head top, feet on the floor.
    pos = sk.rest_positions()
    assert abs(sk.rest_head_top() - sk.DEFAULT_STATURE) < 1e-9
    assert pos[sk.JOINT_ID["l_foot"], 2] < 0.05
    assert 0.85 < sk.rest_pelvis_height() < 1.05
    femur = np.linalg.norm(sk.REST_OFFSETS[sk.JOINT_ID["l_knee"]])
    assert 0.35 < femur < 0.45


@pytest.mark.parametrize("shape", [[1.55, 1.0, 1.0, 1.0, 55.0], [1.90, 1.1, 1.2, 0.9, 95.0], [1.7, 0.9, 1, 1.1, 70]])
def test_shape_keeps_stature(shape):
    # Floor to head top equals the requested stature, for any leg ratio.
    assert abs(sk.rest_head_top(shape) - shape[0]) < 1e-9
    # Longer legs (ratio > 1) raise the pelvis relative to the stature.
    base = sk.rest_pelvis_height([shape[0], 1.0, 1.0, 1.0, 70.0])
    assert np.sign(sk.rest_pelvis_height(shape) - base) == np.sign(shape[1] - 1.0)
    # Width factors act on the lateral offsets only.
    off = sk.scaled_offsets(shape)
    w = off[sk.JOINT_ID["l_hip"], 1] / off[sk.JOINT_ID["l_hip"], 0]
    w0 = sk.REST_OFFSETS[sk.JOINT_ID["l_hip"], 1] / sk.REST_OFFSETS[sk.JOINT_ID["l_hip"], 0]
    np.testing.assert_allclose(w / w0, shape[3], rtol=1e-9)


def test_shape_validation_errors():
    with pytest.raises(ValueError, match="stature"):
        sk.validate_shape([3.0, 1, 1, 1, 70])
    with pytest.raises(ValueError, match="5 entries"):
        sk.validate_shape([1.7, 1.0])


def test_fk_identity_is_rest_pose():
    eye = jnp.broadcast_to(jnp.eye(3), (sk.NUM_JOINTS, 3, 3))
    root = jnp.asarray(sk.rest_positions()[0])
    pos, r = kin.forward_kinematics(eye, root, sk.scaled_offsets())
    np.testing.assert_allclose(pos, sk.rest_positions(), atol=1e-6)
    np.testing.assert_allclose(r, eye, atol=1e-7)


def test_fk_elbow_bend_by_hand():
    # Bend the left elbow 90 deg about -z: the forearm (rest direction +y)
    # turns to +x (forward). The wrist must sit at elbow + |o_wrist| along x.
    rm = np.broadcast_to(np.eye(3), (24, 3, 3)).copy()
    rm[sk.JOINT_ID["l_elbow"]] = np.asarray(rot.axis_angle_to_matrix(jnp.array([0, 0, -np.pi / 2])))
    off = sk.scaled_offsets()
    pos, _ = kin.forward_kinematics(jnp.asarray(rm), jnp.zeros(3), off)
    o = off[sk.JOINT_ID["l_wrist"]]  # (x, y, z) -> Rz(-90) -> (y, -x, z)
    d = pos[sk.JOINT_ID["l_wrist"]] - pos[sk.JOINT_ID["l_elbow"]]
    np.testing.assert_allclose(d, [o[1], -o[0], o[2]], atol=1e-6)


def test_fk_jit_vmap_and_bone_lengths():
    m = _random_motion(7)
    off = jnp.asarray(sk.scaled_offsets())
    fk = jax.jit(jax.vmap(kin.forward_kinematics, in_axes=(0, 0, None)))
    pos, _ = fk(m.rotmats()[None], m.root_trans[None], off)
    assert pos.shape == (1, 7, 24, 3)
    p0 = np.asarray(pos[0])
    bones = np.linalg.norm(p0[:, 1:] - p0[:, sk.PARENTS[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(np.linalg.norm(off[1:], axis=-1), bones.shape), rtol=1e-5)


def test_mirror_commutes_with_fk_and_is_involution():
    m = _random_motion(4, seed=3)
    mm = kin.mirror_motion(m)
    p, _ = kin.motion_joints(m)
    pm, _ = kin.motion_joints(mm)
    expect = (np.asarray(p) * [1, -1, 1])[:, sk.MIRROR_PERM]
    np.testing.assert_allclose(pm, expect, atol=1e-5)
    np.testing.assert_allclose(kin.mirror_motion(mm).rotmats(), m.rotmats(), atol=1e-5)


def test_landmarks_attached_to_joints():
    m = _random_motion(3, seed=5)
    lm = kin.motion_landmarks(m)
    assert lm.shape == (3, sk.NUM_LANDMARKS, 3)
    pos, _ = kin.motion_joints(m)
    i = sk.LANDMARK_ID["l_knee"]
    np.testing.assert_allclose(lm[:, i], pos[:, sk.JOINT_ID["l_knee"]], atol=1e-6)
    # Heel is a fixed distance from the ankle whatever the pose.
    d = np.linalg.norm(lm[:, sk.LANDMARK_ID["l_heel"]] - pos[:, sk.JOINT_ID["l_ankle"]], axis=-1)
    np.testing.assert_allclose(d, np.linalg.norm(sk.landmark_offsets()[sk.LANDMARK_ID["l_heel"]]), rtol=1e-5)
    assert sorted(sk.MEDIAPIPE_TO_LANDMARKS.tolist()) == sorted(set(sk.MEDIAPIPE_TO_LANDMARKS.tolist()))
