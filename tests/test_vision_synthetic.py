"""Synthetic detections and features: shapes, noise-model statistics, camera <-> world motion."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.camera import look_at, make_camera, project, project_camera_points, world_to_camera
from mjxmocap.motion.bank import MotionBank
from mjxmocap.vision import features as feat
from mjxmocap.vision import synthetic as syn

L = sk.NUM_LANDMARKS


@pytest.fixture(scope="module")
def clip():
    bank = MotionBank.load()
    return bank.motion(bank.names[0])


@pytest.fixture(scope="module")
def offsets(clip):
    return feat.default_offsets(np.asarray(clip.shape))


def _cfg(**kw):
    c = syn.default_obs_config().copy_and_resolve_references()
    for k, v in kw.items():
        c[k] = v
    return c.lock()


def _noise(key, clean, view, cfg):
    """detector_noise, jitted with the config closed over (eager dispatch is slow)."""
    return jax.jit(lambda k, c, v: syn.detector_noise(k, c, v, cfg))(key, clean, view)


def _clean_pose(T=400, size=500.0):
    """Rest-pose landmarks as pixels, the person `size` px tall around (900, 500)."""
    lm = kin.landmarks_from_joints(
        jnp.asarray(sk.rest_positions()), jnp.broadcast_to(jnp.eye(3), (24, 3, 3)), sk.landmark_offsets()
    )
    px = np.stack([np.asarray(lm[:, 1]), -np.asarray(lm[:, 2])], -1)  # y left -> u, z up -> -v
    ext = (px.max(0) - px.min(0)).max()
    px = (px - px.mean(0)) / ext * size + np.array([900.0, 500.0])
    return jnp.broadcast_to(jnp.asarray(px, jnp.float32), (T, L, 2))


def test_synthesize_and_features_shapes(clip, offsets):
    cfg = syn.default_obs_config()
    T, B = 16, 3
    rt = jnp.stack([clip.root_trans[i : i + T] for i in range(B)])
    r6 = jnp.stack([clip.rot6d[i : i + T] for i in range(B)])

    @jax.jit
    def batch(keys, rt, r6):
        s = jax.vmap(lambda k, a, b: syn.synthesize(k, a, b, *offsets, cfg))(keys, rt, r6)
        return s, jax.vmap(feat.make_features)(s.kp2d, s.conf, s.camera)

    s, f = batch(jax.random.split(jax.random.PRNGKey(0), B), rt, r6)
    assert s.kp2d.shape == (B, T, L, 2) and s.conf.shape == (B, T, L) and s.x.shape == (B, T, feat.MOTION_DIM)
    assert f.shape == (B, T, feat.FEATURE_DIM) == (B, T, 3 * L + 4)
    assert np.all(np.isfinite(np.asarray(f)))
    # Target and clean pixels are those of the window's sampled camera.
    cam0 = jax.tree.map(lambda a: a[0], s.camera)
    assert np.allclose(np.asarray(s.x[0]), np.asarray(feat.motion_to_camera(rt[0], r6[0], cam0)), atol=1e-4)
    px0 = project_camera_points(cam0, feat.camera_joints(s.x[0], *offsets)[1])
    assert np.allclose(np.asarray(s.kp2d_clean[0]), np.asarray(px0), atol=1e-2)
    parts = feat.split_features(f)
    # The person is in view: most landmarks confident, boxes valid, crop coords inside [-2, 2].
    assert float(jnp.mean(parts["valid"])) > 0.9
    assert np.abs(np.asarray(parts["kp"])).max() <= 2.0
    # Features of non-confident landmarks are zero.
    low = np.asarray(s.conf) <= feat.CONF_THRESHOLD
    assert np.all(np.asarray(parts["kp"])[low] == 0) and np.all(np.asarray(parts["conf"])[low] == 0)


def test_features_missing_frame_and_mediapipe():
    cam = make_camera(1000, 1000, 640, 360, 1280, 720)
    kp = _clean_pose(T=4)
    conf = jnp.ones((4, L)).at[2].set(0.0)
    f = feat.make_features(kp, conf, cam)
    parts = feat.split_features(f)
    assert np.allclose(np.asarray(parts["valid"]), [1, 1, 0, 1])
    assert np.all(np.asarray(f[2, : 3 * L]) == 0)
    # The empty frame borrows the mean box of the valid ones (all equal here).
    assert np.allclose(np.asarray(parts["bbox"][2]), np.asarray(parts["bbox"][0]), atol=1e-6)
    # Box size: 1.2 x the 500 px extent, over fx = 1000.
    assert np.isclose(float(parts["bbox"][0, 2]), 1.2 * 500 / 1000, rtol=1e-4)
    # MediaPipe order (33 points): scatter ours into it and get identical features.
    mp = jnp.zeros((4, 33, 3)).at[:, sk.MEDIAPIPE_TO_LANDMARKS, :2].set(kp)
    vis = jnp.zeros((4, 33)).at[:, sk.MEDIAPIPE_TO_LANDMARKS].set(conf)
    assert np.allclose(np.asarray(feat.features_from_mediapipe(mp, vis, cam)), np.asarray(f))


def test_noise_scales_with_person_size():
    # Deterministic part: the same key on a person 3x larger gives exactly 3x the displacement.
    cfg = syn.default_obs_config()
    key = jax.random.PRNGKey(3)
    small, big = _clean_pose(size=200.0), _clean_pose(size=600.0)
    view = jnp.ones((small.shape[0], L), bool)
    ks, _, _ = _noise(key, small, view, cfg)
    kb, _, _ = _noise(key, big, view, cfg)
    d_small, d_big = np.asarray(ks - small), np.asarray(kb - big)
    assert np.allclose(d_big, 3.0 * d_small, rtol=1e-3, atol=1e-2)
    # Statistics: with a fixed level 1 % and no hardness / bias, the per-axis std of a
    # landmark = 0.01 x size x landmark_scale (jitter and drift both have unit variance).
    cfg = _cfg(noise_frac_range=(0.01, 0.01), hardness_sd=0.0, bias_frac=0.0, drop_prob=0.0, occlusion_prob=0.0,
               frame_miss_prob=0.0, swap_prob=0.0, drift_rho=0.0)  # fmt: skip
    T = 4000
    clean = _clean_pose(T=T, size=400.0)
    kp, _, info = _noise(key, clean, jnp.ones((T, L), bool), cfg)
    sd = np.asarray(kp - clean).std(0)  # [L, 2]
    want = 0.01 * 400.0 * np.asarray(cfg.landmark_scale)
    assert np.allclose(sd, want[:, None], rtol=0.08)
    assert np.allclose(np.asarray(info["person_px"]), 400.0, rtol=1e-4)


def test_confidence_falls_with_error():
    cfg = _cfg(drop_prob=0.0, occlusion_prob=0.0, frame_miss_prob=0.0, swap_prob=0.0, bias_frac=0.0)
    clean = _clean_pose(T=2000)
    kp, conf, info = _noise(jax.random.PRNGKey(1), clean, jnp.ones((2000, L), bool), cfg)
    err = np.linalg.norm(np.asarray(kp - clean), axis=-1) / np.asarray(cfg.landmark_scale)
    r = np.corrcoef(np.log(err.ravel() + 1e-6), np.asarray(conf).ravel())[0, 1]
    assert r < -0.3, r
    assert 0.7 < float(conf.mean()) < 0.95


def test_missing_have_zero_confidence_and_rates():
    T = 3000
    cfg = _cfg(drop_prob=0.05, occlusion_prob=0.0, frame_miss_prob=0.0, swap_prob=0.0)
    clean = _clean_pose(T=T)
    view = jnp.ones((T, L), bool).at[:, 0].set(False)  # nose out of view everywhere
    _, conf, info = _noise(jax.random.PRNGKey(2), clean, view, cfg)
    miss = np.asarray(info["missing"])
    assert np.all(np.asarray(conf)[miss] == 0.0) and np.all(np.asarray(conf)[~miss] > 0.0)
    assert miss[:, 0].all()
    assert abs(miss[:, 1:].mean() - 0.05) < 0.005
    # Occlusions: one run per chosen landmark, of the configured length.
    cfg = _cfg(drop_prob=0.0, occlusion_prob=1.0, occlusion_len_range=(10, 10), frame_miss_prob=0.0, swap_prob=0.0)
    _, conf, info = _noise(jax.random.PRNGKey(4), _clean_pose(T=200), jnp.ones((200, L), bool), cfg)
    runs = np.asarray(info["missing"]).sum(0)
    assert np.all(runs <= 10) and runs.mean() > 8  # runs may be cut by the window ends


def test_swap_rate_and_swapped_labels():
    T = 4000
    cfg = _cfg(swap_prob=0.1, drop_prob=0.0, occlusion_prob=0.0, frame_miss_prob=0.0,
               noise_frac_range=(1e-6, 1e-6), bias_frac=0.0)  # fmt: skip
    clean = _clean_pose(T=T)
    kp, _, info = _noise(jax.random.PRNGKey(5), clean, jnp.ones((T, L), bool), cfg)
    sw = np.asarray(info["swapped"])
    # Binomial: sd = sqrt(0.1 * 0.9 / 4000) = 0.0047; 3 sd.
    assert abs(sw.mean() - 0.1) < 0.015
    # Unswapped frames keep the labels; every swapped frame has some l/r pair exchanged.
    d = np.abs(np.asarray(kp - clean)).max(axis=(1, 2))
    assert d[~sw].max() < 0.1 and d[sw].min() > 1.0
    whole = np.asarray(clean[0])[sk.LANDMARK_MIRROR_PERM]
    is_whole = np.abs(np.asarray(kp)[sw] - whole).max(axis=(1, 2)) < 0.1
    assert 0.2 < is_whole.mean() < 0.5  # one group of three


def test_camera_world_round_trip(clip, offsets):
    T = 10
    cam = make_camera(1200, 1200, 960, 540, 1920, 1080, *_look())
    rt, r6 = clip.root_trans[:T], clip.rot6d[:T]

    @jax.jit
    def run(rt, r6, cam):
        x = feat.motion_to_camera(rt, r6, cam)
        rt2, r62 = feat.motion_from_camera(x, cam)
        pos, glob = kin.forward_kinematics(rot.rot6d_to_matrix(r6), rt, offsets[0])
        jc, lc = feat.camera_joints(x, *offsets)
        px_world, _ = project(cam, kin.landmarks_from_joints(pos, glob, offsets[1]))
        return x, rt2, r62, world_to_camera(cam, pos), jc, px_world, lc

    x, rt2, r62, jw_cam, jc, px_world, lc = run(rt, r6, cam)
    assert np.allclose(np.asarray(rt2), np.asarray(rt), atol=1e-5)
    assert np.allclose(np.asarray(r62), np.asarray(r6), atol=1e-5)
    # FK of the camera-frame motion = the world joints seen from the camera.
    assert np.allclose(np.asarray(jc), np.asarray(jw_cam), atol=1e-5)
    # Projecting the camera-frame landmarks (what synthesize does) = projecting the world ones.
    assert np.allclose(np.asarray(project_camera_points(cam, lc)), np.asarray(px_world), atol=1e-2)
    m = feat.motion_from_camera_as_motion(x, cam, clip.shape)
    assert np.allclose(np.asarray(m.root_trans), np.asarray(rt), atol=1e-5)


def _look():
    return look_at(jnp.array([4.0, 1.0, 1.5]), jnp.array([0.0, 0.0, 0.9]))
