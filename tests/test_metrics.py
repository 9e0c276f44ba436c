"""Metrics: golden values on tiny inputs, derivations in the comments."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjxmocap.body import skeleton as sk
from mjxmocap.eval import metrics as M

ROOT0 = (0,)  # tiny layouts: joint 0 is the root


def _rest_seq(T=3):
    return jnp.broadcast_to(jnp.asarray(sk.rest_positions(), jnp.float32), (T, sk.NUM_JOINTS, 3))


def _rotate(x, rotvec, scale=1.0, trans=(0.0, 0.0, 0.0)):
    R = jnp.asarray(Rotation.from_rotvec(rotvec).as_matrix(), jnp.float32)
    return scale * jnp.einsum("ij,...j->...i", R, x) + jnp.asarray(trans, jnp.float32)


# --- MPJPE / PCK -------------------------------------------------------------
def test_mpjpe_one_joint_offset():
    # 2 joints, root = joint 0; joint 1 off by 10 mm: errors (0, 10) -> 5 mm.
    gt = jnp.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    pred = gt.at[:, 1, 0].add(0.010)
    np.testing.assert_allclose(M.mpjpe(pred, gt, root_joints=ROOT0), 5.0, rtol=1e-4)


def test_mpjpe_root_is_mid_hip():
    gt = _rest_seq()
    # Head 10 mm off: only 1 of 24 joints is wrong -> 10 / 24 mm.
    pred = gt.at[:, sk.JOINT_ID["head"], 0].add(0.010)
    np.testing.assert_allclose(M.mpjpe(pred, gt), 10.0 / 24, rtol=1e-3)
    # l_hip 10 mm off: the mid-hip root moves 5 mm, so after root alignment
    # l_hip is 10 - 5 = 5 mm off and the 23 others 5 mm -> 5 mm. (A pelvis
    # root would give 10 / 24 mm.)
    pred = gt.at[:, sk.JOINT_ID["l_hip"], 0].add(0.010)
    np.testing.assert_allclose(M.mpjpe(pred, gt), 5.0, rtol=1e-3)
    # A global translation is removed by the root alignment.
    np.testing.assert_allclose(M.mpjpe(gt + jnp.array([1.0, 2.0, 0.5]), gt), 0.0, atol=1e-3)


def test_mpjpe_mask_and_batch():
    gt = jnp.zeros((2, 2, 3))
    # Frame 0 exact; frame 1 joint 1 off by 20 mm -> per frame (0, 10) mm.
    pred = gt.at[1, 1, 2].add(0.020)
    np.testing.assert_allclose(M.mpjpe(pred, gt, root_joints=ROOT0), 5.0, rtol=1e-4)
    np.testing.assert_allclose(M.mpjpe(pred, gt, mask=jnp.array([True, False]), root_joints=ROOT0), 0.0)
    # Batched [B, T, J, 3] -> [B]; jit-able.
    b = jax.jit(lambda p, g: M.mpjpe(p, g, root_joints=ROOT0))(jnp.stack([pred, gt]), jnp.stack([gt, gt]))
    np.testing.assert_allclose(b, [5.0, 0.0], atol=1e-4)


def test_pck():
    gt = jnp.zeros((1, 4, 3))
    # Root-aligned errors 0, 100, 200, 160 mm: 2 of 4 within 150 mm -> 0.5.
    pred = gt.at[0, 1:, 0].set(jnp.array([0.10, 0.20, 0.16]))
    np.testing.assert_allclose(M.pck(pred, gt, root_joints=ROOT0), 0.5)
    np.testing.assert_allclose(M.pck(pred, gt, threshold=0.25, root_joints=ROOT0), 1.0)


# --- Procrustes ----------------------------------------------------------------
def test_pa_mpjpe_similarity_copy_is_zero():
    gt = _rest_seq(2)
    pred = _rotate(gt, [0.3, -1.1, 0.7], scale=1.3, trans=(0.5, -2.0, 1.0))
    np.testing.assert_allclose(M.pa_mpjpe(pred, gt), 0.0, atol=0.05)
    assert M.mpjpe(pred, gt) > 50.0  # not aligned by the root alone


def test_pa_mpjpe_reflection_is_not_undone():
    # Points (+-a,0,0), (0,+-b,0), (0,0,+-c), a, b, c = 0.3, 0.2, 0.1; pred is
    # the mirror z -> -z (point by point). Cross-covariance diag(2a^2, 2b^2,
    # -2c^2): the best *rotation* is I (det fix flips the smallest axis) with
    # s = (a^2 + b^2 - c^2) / (a^2 + b^2 + c^2) = 0.12 / 0.14 = 6/7, t = 0.
    # Errors: a/7, a/7, b/7, b/7, c + 6c/7, c + 6c/7 = 13c/7 -> mean
    # (0.3 + 0.2 + 1.3) / 21 m = 85.714 mm. Allowing reflections would give 0.
    a, b, c = 0.3, 0.2, 0.1
    gt = jnp.array([[[a, 0, 0], [-a, 0, 0], [0, b, 0], [0, -b, 0], [0, 0, c], [0, 0, -c]]])
    pred = gt * jnp.array([1.0, 1.0, -1.0])
    np.testing.assert_allclose(M.pa_mpjpe(pred, gt), 1800.0 / 21, rtol=1e-4)
    s, R, _ = M.similarity_transform(pred, gt)
    np.testing.assert_allclose(s, 6 / 7, rtol=1e-5)
    np.testing.assert_allclose(jnp.linalg.det(R), 1.0, atol=1e-5)


def test_similarity_transform_recovers_known():
    src = _rest_seq(1)[0]
    dst = _rotate(src, [0.2, 0.4, -0.9], scale=0.8, trans=(1.0, 2.0, 3.0))
    s, R, t = M.similarity_transform(src, dst)
    np.testing.assert_allclose(s, 0.8, rtol=1e-4)
    np.testing.assert_allclose(R, Rotation.from_rotvec([0.2, 0.4, -0.9]).as_matrix(), atol=1e-4)
    np.testing.assert_allclose(t, [1.0, 2.0, 3.0], atol=1e-4)


# --- World-frame metrics ---------------------------------------------------------
_TRI = jnp.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def test_w_mpjpe_drift():
    # 3 static joints, 4 frames; pred = gt + (5, 5, 5) rigidly, plus an x drift
    # of 0, 0, 30, 60 mm. The fit on frames 0-1 removes the offset exactly
    # (R = I), so the errors are the drift: (0 + 0 + 30 + 60) / 4 = 22.5 mm.
    gt = jnp.broadcast_to(_TRI, (4, 3, 3))
    drift = jnp.array([0.0, 0.0, 0.03, 0.06])[:, None, None] * jnp.array([1.0, 0.0, 0.0])
    pred = gt + 5.0 + drift
    np.testing.assert_allclose(M.w_mpjpe(pred, gt), 22.5, rtol=1e-3)
    # The whole-chunk fit absorbs part of the drift.
    assert 0.0 < M.wa_mpjpe(pred, gt) < 22.5


def test_w_vs_wa_scale():
    # pred = 2 gt. WA (similarity) -> 0. W (rigid, no scale): R = I, t = c - 2c
    # with c = (1/3, 1/3, 0), aligned = 2 gt - c, so the error of a joint is its
    # distance to c: sqrt(2)/3, sqrt(5)/3, sqrt(5)/3 -> mean (sqrt 2 + 2 sqrt 5) / 9
    # = 0.654039 m.
    gt = jnp.broadcast_to(_TRI, (3, 3, 3))
    expect = 1000 * (math.sqrt(2) + 2 * math.sqrt(5)) / 9
    np.testing.assert_allclose(M.w_mpjpe(2 * gt, gt), expect, rtol=1e-4)
    np.testing.assert_allclose(M.wa_mpjpe(2 * gt, gt), 0.0, atol=1e-2)
    # A rigid copy of a moving sequence is 0 for both.
    moving = gt + jnp.arange(3.0)[:, None, None] * jnp.array([0.1, 0.0, 0.0])
    rigid = _rotate(moving, [0.0, 0.0, 1.0], trans=(3.0, -1.0, 0.0))
    np.testing.assert_allclose(M.w_mpjpe(rigid, moving), 0.0, atol=0.05)
    np.testing.assert_allclose(M.wa_mpjpe(rigid, moving), 0.0, atol=0.05)


def test_root_trajectory_error():
    # Root path gt x = 0, 1, 2, 3 (length 3 m), pred x = 0, 2, 4, 6. Rigid fit:
    # R = I, translate by centroid difference 1.5 -> pred - 1.5 = -1.5, .5, 2.5,
    # 4.5 vs 0, 1, 2, 3: errors 1.5, .5, .5, 1.5 -> 1 m = 1000 mm; RTE 1/3 = 33.3 %.
    x = jnp.arange(4.0)
    gt = jnp.stack([x, 0 * x, 0 * x], -1)[:, None, :]
    pred = gt * 2.0
    np.testing.assert_allclose(M.root_trajectory_error(pred, gt, root_joints=ROOT0), 1000.0, rtol=1e-4)
    np.testing.assert_allclose(M.root_trajectory_error(pred, gt, root_joints=ROOT0, relative=True), 100 / 3, rtol=1e-4)
    rigid = _rotate(gt, [0.0, 0.0, 2.0], trans=(1.0, 1.0, 0.0))
    np.testing.assert_allclose(M.root_trajectory_error(rigid, gt, root_joints=ROOT0), 0.0, atol=0.05)


# --- Smoothness / physics ---------------------------------------------------------
def test_speed_error_constant_speed_shift():
    gt = jnp.zeros((3, 2, 3))
    # Both joints move 10 mm per frame, gt static: every |speed diff| = 10.
    pred = gt + jnp.arange(3.0)[:, None, None] * jnp.array([0.010, 0.0, 0.0])
    e_s, sigma_s = M.speed_error(pred, gt)
    np.testing.assert_allclose([e_s, sigma_s], [10.0, 0.0], atol=1e-3)
    # A static offset does not change speeds.
    np.testing.assert_allclose(M.speed_error(gt + 0.3, gt)[0], 0.0, atol=1e-4)
    # Only joint 0 moves: values (10, 0, 10, 0) -> mean 5, std 5.
    pred1 = gt.at[:, 0, 0].set(jnp.array([0.0, 0.01, 0.02]))
    np.testing.assert_allclose(M.speed_error(pred1, gt), [5.0, 5.0], atol=1e-3)


def test_speed_error_mask_leaves_out_pairs_with_a_masked_frame():
    # 10 mm per frame along x, with a 0.4 m jump onto frame 3 (a reset, as the
    # capture flags it): the two pairs that touch frame 3 hold the jump.
    x = jnp.arange(6.0) * 0.010
    x = x.at[3:].add(0.4)
    pred = jnp.stack([x, 0 * x, 0 * x], -1)[:, None, :]
    gt = jnp.stack([jnp.arange(6.0) * 0.010, 0 * x, 0 * x], -1)[:, None, :]
    assert float(M.speed_error(pred, gt)[0]) > 50.0  # 400 mm over 5 pairs
    ok = jnp.array([True, True, True, False, True, True])
    # pairs (0,1), (1,2), (4,5) count; (3,4) also holds no jump but touches the flagged frame
    np.testing.assert_allclose(M.speed_error(pred, gt, ok)[0], 0.0, atol=1e-3)
    ok_all = jnp.ones(6, bool)
    np.testing.assert_allclose(M.speed_error(pred, gt, ok_all), M.speed_error(pred, gt), rtol=1e-6)


def test_foot_height_error():
    gt = jnp.zeros((1, 3, 3))
    # Feet (0, 1) off by +20 and -40 mm vertically, joint 2 by 1 m (not a foot),
    # x errors ignored: (20 + 40) / 2 = 30 mm.
    pred = gt.at[0, :, 2].set(jnp.array([0.02, -0.04, 1.0])).at[0, 0, 0].set(0.5)
    np.testing.assert_allclose(M.foot_height_error(pred, gt, foot_joints=(0, 1)), 30.0, rtol=1e-4)


def test_tracking_success():
    ref = jnp.zeros((5, 2, 3))
    # Mean body distance per frame: 0.1, 0.1, 0.6, 0.1, 0.1 -> fails at frame 2.
    d = jnp.array([0.1, 0.1, 0.6, 0.1, 0.1])
    sim = ref.at[:, :, 0].set(d[:, None])
    ok, first = M.tracking_success(sim, ref)
    assert not bool(ok) and int(first) == 2
    # Masking frame 2 -> never fails; first_fail = T = 5.
    ok, first = M.tracking_success(sim, ref, mask=jnp.arange(5) != 2)
    assert bool(ok) and int(first) == 5
    # It is the mean over bodies: (0.9 + 0.0) / 2 = 0.45 < 0.5 passes.
    sim2 = ref.at[:, 0, 0].set(0.9)
    assert bool(M.tracking_success(sim2, ref)[0])
    ok, first = M.tracking_success(jnp.stack([sim, sim2]), jnp.stack([ref, ref]))
    np.testing.assert_array_equal(ok, [False, True])
    np.testing.assert_array_equal(first, [2, 5])


def test_jitter_cubic():
    # x_t = c t^3 (t in frames): third difference = 6 c; x fps^3:
    # 6 * 0.001 * 30^3 = 162 m/s^3. Constant acceleration (t^2) has 0 jitter.
    t = jnp.arange(5.0)
    x = jnp.stack([0.001 * t**3, 0 * t, 0 * t], -1)[:, None, :]
    np.testing.assert_allclose(M.jitter(x, fps=30.0), 162.0, rtol=1e-4)
    x2 = jnp.stack([0.01 * t**2, 0 * t, 0 * t], -1)[:, None, :]
    np.testing.assert_allclose(M.jitter(x2, fps=30.0), 0.0, atol=1e-2)


def test_foot_sliding():
    # One foot (joint 0). Reference: still for pairs 0->1, 1->2, moves 5 cm on
    # 2->3. Prediction moves 3 mm in x and 2 mm in z each planted pair and
    # 50 mm on the moving pair. Only planted pairs count, horizontally: 3 mm.
    ref = jnp.zeros((4, 2, 3)).at[3, 0, 0].set(0.05)
    px = jnp.array([0.0, 0.003, 0.006, 0.056])
    pz = jnp.array([0.0, 0.002, 0.004, 0.004])
    pred = ref.at[:, 0, 0].set(px).at[:, 0, 2].set(pz)
    np.testing.assert_allclose(M.foot_sliding(pred, ref, foot_joints=(0,)), 3.0, rtol=1e-3)


def test_ground_penetration():
    # Feet (0, 1); joint 2 (not a foot) is 1 m under ground. Lowest foot z per
    # frame: 0.01, -0.003, -0.02, -0.01 -> depth 0, 3, 20, 10 mm:
    # mean 33 / 4 = 8.25, max 20, frequency (> 5 mm) 2 / 4 = 0.5.
    z = jnp.array([[0.01, 0.05, -1.0], [-0.003, 0.0, -1.0], [0.1, -0.02, -1.0], [-0.01, 0.0, -1.0]])
    x = jnp.zeros((4, 3, 3)).at[..., 2].set(z)
    mean, mx, freq = M.ground_penetration(x, foot_joints=(0, 1))
    np.testing.assert_allclose([mean, mx, freq], [8.25, 20.0, 0.5], rtol=1e-4)
    # Masking frame 2 leaves depths 0, 3, 10: mean 13 / 3, max 10, freq 1 / 3.
    out = M.ground_penetration(x, mask=jnp.array([1, 1, 0, 1]), foot_joints=(0, 1))
    np.testing.assert_allclose(out, [13 / 3, 10.0, 1 / 3], rtol=1e-4)


def test_floating_and_reference_contact():
    # Lowest point per frame 0.02, 0.05, -0.01 m; contact on frames 0 and 2:
    # heights 20 and 0 (below ground is not floating) -> 10 mm.
    z = jnp.array([[0.02, 0.5], [0.05, 0.6], [0.3, -0.01]])
    x = jnp.zeros((3, 2, 3)).at[..., 2].set(z)
    np.testing.assert_allclose(M.floating(x, jnp.array([True, False, True])), 10.0, rtol=1e-4)
    # Reference: foot 0 at z 0.05 still on 0->1, then moves 5 cm per frame;
    # foot 1 still but 0.5 m high (not planted) -> contact (T, F, F, F).
    ref = jnp.zeros((4, 2, 3)).at[:, 0, 2].set(0.05).at[:, 1, 2].set(0.5)
    ref = ref.at[:, 0, 0].set(jnp.array([0.0, 0.0, 0.05, 0.10]))
    np.testing.assert_array_equal(M.reference_contact(ref, foot_joints=(0, 1)), [True, False, False, False])
    # Without the height test the still, high foot 1 counts everywhere.
    np.testing.assert_array_equal(M.reference_contact(ref, foot_joints=(0, 1), height_threshold=None), [True] * 4)


def test_motion_metrics_perfect_prediction():
    gt = _rest_seq(6) + jnp.arange(6.0)[:, None, None] * jnp.array([0.02, 0.0, 0.0])
    out = jax.jit(M.motion_metrics)(gt, gt)
    for k, v in out.items():
        expect = 1.0 if k == "pck150" else 0.0
        assert float(v) == pytest.approx(expect, abs=0.05), k
