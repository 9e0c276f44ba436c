"""Capture pipeline: windows, floor estimate, scan-form guided sampler, the compiled capture, the CLI."""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import camera_center, sample_camera
from mjxmocap.capture import pipeline as P
from mjxmocap.capture import world
from mjxmocap.models import denoiser as dn
from mjxmocap.motion.bank import MotionBank
from mjxmocap.video import detect as vdet
from mjxmocap.vision import features as feat

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEMO = os.path.join(REPO, "assets", "video", "sports2d_demo.mp4")
CALIB = os.path.join(REPO, "assets", "video", "sports2d_demo_calib.toml")


# -- cheap: host-side windows ---------------------------------------------------------
@pytest.mark.parametrize("T", [10, 48, 49, 100, 161])
def test_windows_cover_the_clip_and_stitch_back(T):
    kp = np.random.default_rng(0).normal(size=(T, 23, 2)).astype(np.float32)
    cf = np.ones((T, 23), np.float32)
    kw, cw = P.window_batch(kp, cf, 48, 32)
    assert kw.shape == (P.num_windows(T, 48, 32), 48, 23, 2)
    np.testing.assert_array_equal(P.stitch(kw, T, 32), kp)
    assert np.all(P.stitch(cw, T, 32) == 1.0)
    flat = lambda w: np.concatenate([w[j, :32] for j in range(len(w) - 1)] + [w[-1]])  # noqa: E731
    # past the clip's end the last frame is held, confidence included (the default) ...
    cf = cf * np.linspace(0.5, 1.0, T, dtype=np.float32)[:, None]
    kw, cw = P.window_batch(kp, cf, 48, 32, num=P.num_windows(T, 48, 32) + 1)
    assert np.all(flat(kw)[T:] == kp[-1]) and np.all(flat(cw)[T:] == cf[-1])
    np.testing.assert_array_equal(flat(cw)[:T], cf)
    # ... or marked undetected
    kw, cw = P.window_batch(kp, cf, 48, 32, pad="undetected")
    assert np.all(flat(kw)[T:] == kp[-1]) and np.all(flat(cw)[T:] == 0.0)
    np.testing.assert_array_equal(flat(cw)[:T], cf)
    with pytest.raises(ValueError, match="pad"):
        P.window_batch(kp, cf, 48, 32, pad="zeros")


def test_observed_segments_are_the_long_enough_runs():
    seen = np.array([0, 1, 1, 1, 0, 0, 1, 1, 1, 1, 1, 0, 1], bool)
    assert P.observed_segments(seen) == [(1, 4), (6, 11), (12, 13)]
    assert P.observed_segments(seen, min_frames=3) == [(1, 4), (6, 11)]
    assert P.observed_segments(np.ones(5, bool)) == [(0, 5)] and P.observed_segments(np.zeros(5, bool)) == []


def test_segment_batch_keeps_each_segment_apart_and_unsegment_puts_it_back():
    """Every window of a segment's clip holds only that segment's frames (its end padded by holding
    its last frame), so nothing of the frames between segments reaches the capture; the outputs
    come back on their frames, and the frames between hold the previous segment's last one."""
    T, W, S = 200, 48, 32
    kp = np.broadcast_to(np.arange(T, dtype=np.float32)[:, None, None], (T, 23, 2)).copy()
    cf = np.ones((T, 23), np.float32)
    kp[20:60] = np.nan  # the frames between segments: anything
    segs = [(3, 20), (60, 150), (170, 200)]
    kw, cw = P.segment_batch(kp, cf, segs, W, S)
    assert kw.shape == (3, P.num_windows(90, W, S), W, 23, 2) and cw.shape == kw.shape[:-1]
    for i, (a, b) in enumerate(segs):
        v = kw[i, ..., 0, 0]
        assert np.all((v >= a) & (v < b)), (a, b)
        np.testing.assert_array_equal(P.stitch(kw[i], b - a, S)[:, 0, 0], np.arange(a, b))
    with pytest.raises(ValueError, match="cannot hold"):
        P.segment_batch(kp, cf, segs, W, S, num=1)
    # the capture's outputs are the frames' own indices: they land back on their frames
    out = {"joints": kw[..., :1, :1], "success": np.ones(kw.shape[:3], bool), "loss_2d": np.zeros(kw.shape[:2])}
    got, seen = P.unsegment(out, segs, T, S)
    assert "loss_2d" not in got and got["joints"].shape == (T, 1, 1)
    want = np.concatenate([np.full(3, 3), np.arange(3, 20), np.full(40, 19), np.arange(60, 150), np.full(20, 149),
                           np.arange(170, 200)])  # fmt: skip
    np.testing.assert_array_equal(got["joints"][:, 0, 0], want)
    np.testing.assert_array_equal(seen, np.isin(np.arange(T), np.r_[3:20, 60:150, 170:200]))
    np.testing.assert_array_equal(got["success"], seen)


def test_sole_heights_from_body_poses_match_mujoco_geoms():
    import mujoco

    from mjxmocap.body import humanoid as hu
    from mjxmocap.capture.track import sole_lowest

    spec = hu.build(hu.default_config())
    m, d = spec.model, mujoco.MjData(spec.model)
    rng = np.random.default_rng(0)
    d.qpos[spec.hinge_qpos_adr.reshape(-1)] += rng.normal(scale=0.3, size=spec.hinge_qpos_adr.size)
    d.qpos[3:7] = np.array([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
    mujoco.mj_forward(m, d)
    got = np.asarray(sole_lowest(spec, jnp.asarray(d.xpos), jnp.asarray(d.xmat.reshape(-1, 3, 3))))
    ids = spec.foot_geom_ids
    want = [d.geom_xpos[g, 2] - np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_size[g] for g in ids]
    np.testing.assert_allclose(got, want, atol=1e-6)


# -- easing the output across reset jumps (capture.ease) -------------------------------
def _walk_qpos(spec, T=60):
    """A standing pose walking +x at 1.2 m/s, one hinge turning; its soles on the floor."""
    from mjxmocap.capture import ease as E

    q = np.tile(np.asarray(spec.model.qpos0, np.float32), (T, 1))
    q[:, 0] = np.arange(T) * 0.04
    q[:, 2] = 1.0
    hinge = np.asarray(spec.hinge_qpos_adr).reshape(-1)
    q[:, hinge[5]] = np.linspace(0.0, 0.5, T)
    sole = np.asarray(E.make_bodies(spec)(jnp.asarray(q))[1]).min(-1)
    q[:, 2] -= sole  # lowest sole at z = 0
    return q, hinge


def test_ease_fades_a_reset_jump_out_and_leaves_the_rest():
    from mjxmocap.body import humanoid as hu
    from mjxmocap.body import rotations as rot
    from mjxmocap.capture import ease as E

    spec = hu.build(hu.default_config())
    q, hinge = _walk_qpos(spec)
    T, f, k = len(q), 20, 8
    sim = q.copy()
    sim[f:, 1] += 0.2  # the reset jumps 0.2 m sideways ...
    sim[f:, hinge[5]] += 0.3  # ... a hinge by 0.3 rad ...
    yaw = rot.axis_angle_to_quat(jnp.asarray([0.0, 0.0, 0.4]))  # ... and the heading by 0.4 rad
    sim[f:, 3:7] = np.asarray(rot.quat_mul(yaw, jnp.asarray(sim[f:, 3:7])))
    success, seen = np.arange(T) != f, np.ones(T, bool)
    jumps = E.reset_jumps(success, seen)
    ease = jax.jit(E.make_ease(spec, k, "after"))
    out, eased = (np.asarray(a) for a in ease(sim, jumps, seen))
    np.testing.assert_array_equal(np.where(eased)[0], np.arange(f, f + k))
    np.testing.assert_array_equal(out[:f], sim[:f])  # before the jump: as simulated
    np.testing.assert_allclose(out[f + k :], sim[f + k :], atol=1e-6)  # after the fade: as simulated
    # at the jump the output continues the motion before it; then it moves at most about
    # 1.875 / k of the jump per frame on top (the quintic's steepest slope), not the jump at once
    np.testing.assert_allclose(out[f, :2], 2 * sim[f - 1, :2] - sim[f - 2, :2], atol=1e-5)
    step_y = np.abs(np.diff(out[:, 1]))
    assert step_y.max() < 1.9 * 0.2 / k + 1e-4 and np.abs(np.diff(sim[:, 1])).max() == pytest.approx(0.2)
    step_h = np.abs(np.diff(out[:, hinge[5]]))
    assert step_h.max() < 0.5 / (T - 1) + 1.9 * 0.3 / k + 1e-4
    quat = out[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-5)
    turn = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(quat[1:] * quat[:-1], -1)), 0, 1)))
    assert turn.max() < np.degrees(1.9 * 0.4 / k) + 0.1  # the 23-degree turn spread over the fade
    # nothing to ease: the input comes back; k = 0: the same
    o2, e2 = ease(q, E.reset_jumps(np.ones(T, bool), seen), seen)
    np.testing.assert_array_equal(np.asarray(o2), q)
    assert not np.asarray(e2).any()
    o0, e0 = E.make_ease(spec, 0, "after")(sim, jumps, seen)
    np.testing.assert_array_equal(np.asarray(o0), sim)
    assert not np.asarray(e0).any()
    # a jump right after an unobserved frame has no motion to continue: left as it is
    gap, gsim = seen.copy(), sim.copy()
    gap[f - 1], gsim[f - 1] = False, sim[f - 2]  # held there, as the capture does
    out_gap, eased_gap = (np.asarray(a) for a in ease(gsim, E.reset_jumps(success, gap), gap))
    np.testing.assert_array_equal(out_gap, gsim)
    assert not eased_gap.any()
    # frames not observed inside the fade (the capture holds the last pose there) hold the eased
    # output before them, and the offset ends with them
    held, gap = sim.copy(), seen.copy()
    held[f + 2 : f + 5] = held[f + 1]
    gap[f + 2 : f + 5] = False
    out_h, eased_h = (np.asarray(a) for a in ease(held, E.reset_jumps(success, gap), gap))
    np.testing.assert_array_equal(out_h[f + 2 : f + 5], np.broadcast_to(out_h[f + 1], (3, out_h.shape[1])))
    assert eased_h[f : f + 5].all() and not eased_h[f + 5 :].any()
    np.testing.assert_array_equal(out_h[f + 5 :], held[f + 5 :])
    # side "before": the k frames before the jump lead into the frame after the reset, which
    # stays as simulated with everything after it
    out_b, eased_b = (np.asarray(a) for a in jax.jit(E.make_ease(spec, k, "before"))(sim, jumps, seen))
    np.testing.assert_array_equal(np.where(eased_b)[0], np.arange(f - k, f))
    np.testing.assert_array_equal(out_b[f:], sim[f:])
    np.testing.assert_allclose(out_b[: f - k], sim[: f - k], atol=1e-6)
    np.testing.assert_allclose(out_b[f - 1, :2], 2 * sim[f, :2] - sim[f + 1, :2], atol=1e-5)
    assert np.abs(np.diff(out_b[:, 1])).max() < 1.9 * 0.2 / k + 1e-4
    with pytest.raises(ValueError, match="frames"):
        E.make_ease(spec, -1)
    with pytest.raises(ValueError, match="side"):
        E.make_ease(spec, 4, "middle")


def test_ease_pushes_no_foot_into_the_floor():
    """The humanoid sank 4 cm before the reset put it back on the floor: continuing the sunk
    motion would put the soles 4 cm under it; they stay on it instead."""
    from mjxmocap.body import humanoid as hu
    from mjxmocap.capture import ease as E

    spec = hu.build(hu.default_config())
    q, _ = _walk_qpos(spec)
    T, f = len(q), 20
    sim = q.copy()
    sim[:f, 2] -= 0.04
    seen = np.ones(T, bool)
    out, eased = jax.jit(E.make_ease(spec, 8, "after"))(sim, E.reset_jumps(np.arange(T) != f, seen), seen)
    bodies = jax.jit(E.make_bodies(spec))
    low_out, low_sim = (np.asarray(bodies(jnp.asarray(a))[1]).min(-1) for a in (out, sim))
    assert np.asarray(eased).sum() == 8
    assert low_sim[:f].max() < -0.039 and low_sim[f:].min() > -1e-4
    assert low_out[f:].min() > -1e-4  # not under the floor where the simulation was on it
    np.testing.assert_allclose(low_out[:f], low_sim[:f], atol=1e-6)
    # side "before": the frames before a reset onto a sunk pose are led down to it, but not
    # through the floor they stood on
    sunk = q.copy()
    sunk[f:, 2] -= 0.04
    out_b, eased_b = jax.jit(E.make_ease(spec, 8, "before"))(sunk, E.reset_jumps(np.arange(T) != f, seen), seen)
    low_b = np.asarray(bodies(jnp.asarray(out_b))[1]).min(-1)
    assert np.asarray(eased_b).sum() == 8 and low_b[:f].min() > -1e-4


# -- floor and camera from the feet ----------------------------------------------------
BEFORE_2026_12_18 = dict(smooth_sigma=0.0, roll_weight=0.0, upright_deg=180.0, robust_iters=0, per_foot=False,
                         prior_points=0.0)


def test_floor_estimate_recovers_camera_height_and_pitch():
    """Exact motion of a walk seen by a random camera. The estimator before its filter, level-camera prior and
    robust fit (``BEFORE_2026_12_18``) is nearly exact here (0.16 degrees, 3 cm); the default pays for its
    robustness on real estimates (next test; experiments/results/floor_estimate.json) with up to 2.2 degrees
    and 9 cm on exact motion: the sampled cameras roll by up to 3 degrees, and the level prior leans against it."""
    bank = MotionBank.load()
    m = next(mo for mo, info in bank.clips("heldout", mirror=False) if info["name"] == "cmubvh_131_03")
    off, lm = feat.default_offsets()
    for seed in range(2):
        cam = sample_camera(jax.random.PRNGKey(seed), m.root_trans[0])
        x = feat.motion_to_camera(m.root_trans[:150], m.rot6d[:150], cam)
        J, L = (np.asarray(a) for a in feat.camera_joints(x, off, lm))
        for kw, max_tilt, max_height in ((BEFORE_2026_12_18, 1.0, 0.05), ({}, 3.0, 0.12)):
            f = world.estimate_floor(J, L, **kw)
            wc, info = world.world_camera(cam, f["normal"], f["offset"], origin_cam=J[0, 0])
            n_true = np.asarray(cam.R)[:, 2]
            assert np.degrees(np.arccos(np.clip(f["normal"] @ n_true, -1, 1))) < max_tilt
            assert abs(info["height_m"] - float(camera_center(cam)[2])) < max_height
            # the recovered world puts the ground-truth feet on the floor (the person's feet: a few cm)
            from mjxmocap.camera import camera_to_world

            feet_w = np.asarray(camera_to_world(wc, jnp.asarray(L[:, world.SOLE_LANDMARKS])))
            assert abs(np.median(feet_w[..., 2].min(-1)) - world.sole_rest_height()) < 0.03


def _noisy_estimate(seed: int, frames: int = 150):
    """A held-out walk seen by a random camera, its joints / landmarks jittered as a monocular estimate is:
    each frame moved along the camera ray by N(0, 15 cm) and every point by N(0, 1 cm)."""
    bank = MotionBank.load()
    m = next(mo for mo, info in bank.clips("heldout", mirror=False) if info["name"] == "humanoid3d_long_walk3")
    off, lm = feat.default_offsets()
    cam = sample_camera(jax.random.PRNGKey(seed), m.root_trans[0])
    x = feat.motion_to_camera(m.root_trans[:frames], m.rot6d[:frames], cam)
    J, L = (np.asarray(a, np.float64) for a in feat.camera_joints(x, off, lm))
    rng = np.random.default_rng(seed)
    depth = rng.normal(0.0, 0.15, (frames, 1, 1))
    ray = lambda P: P / np.linalg.norm(P, axis=-1, keepdims=True)  # noqa: E731
    J, L = (P + depth * ray(P) + rng.normal(0.0, 0.01, P.shape) for P in (J, L))
    return J, L, np.asarray(cam.R)[:, 2]


def test_floor_estimate_holds_up_under_estimate_jitter():
    """The filter, both feet, the level-camera prior and the robust fit against the estimator before them
    (``before`` in experiments/floor_estimate.py), on a jittered walk. Measured tilt errors, seeds 0-4:
    now 2.4, 2.2, 0.6, 1.0, 1.5 degrees; before 2.4, 2.9, 24.1, 2.9, 1.4."""
    before = BEFORE_2026_12_18
    tilt = lambda f, n: np.degrees(np.arccos(np.clip(f["normal"] @ n, -1, 1)))  # noqa: E731
    now, old = [], []
    for seed in range(5):
        J, L, n_true = _noisy_estimate(seed)
        now.append(tilt(world.estimate_floor(J, L), n_true))
        old.append(tilt(world.estimate_floor(J, L, **before), n_true))
    assert max(now) < 3.0, now
    assert np.mean(now) < 0.5 * np.mean(old), (now, old)


def test_floor_estimate_of_a_lying_person_takes_the_image_up():
    """Nobody upright (pelvis -> neck along the image's x): the up prior is the image's up, not the body's."""
    J, L, n_true = _noisy_estimate(0, 60)
    lying = J.copy()
    lying[:, sk.JOINT_ID["neck"]] = J[:, 0] + np.array([0.5, 0.0, 0.0])
    f = world.estimate_floor(lying, L)
    assert f["up_prior_from"] == "image"
    np.testing.assert_allclose(f["up_prior"], [0.0, -1.0, 0.0])
    assert world.estimate_floor(J, L)["up_prior_from"] == "body"


def test_floor_estimate_ignores_what_the_invalid_frames_hold():
    """Frames marked invalid (a person not detected: the estimate there may be anything, e.g. 22 m off)
    reach neither the filter nor the contact speeds: the fit is the same whatever they hold, and the
    same as a fit of the valid frames' runs alone would be up to how the runs are joined."""
    J, L, n_true = _noisy_estimate(1, 200)
    valid = np.ones(200, bool)
    valid[80:120] = False
    valid[[1, 3, 4, 150]] = False  # runs of 1 and 2 frames too (frames 0, 2, 149): no speed, no crash
    fits = []
    for junk in (0.0, 25.0, -1e3):
        Jj, Lj = J.copy(), L.copy()
        Jj[80:120] += junk
        Lj[80:120] += junk
        fits.append(world.estimate_floor(Jj, Lj, valid=valid))
    for f in fits[1:]:
        np.testing.assert_allclose(f["normal"], fits[0]["normal"], atol=1e-12)
        assert f["offset"] == pytest.approx(fits[0]["offset"], abs=1e-12)
    tilt = np.degrees(np.arccos(np.clip(fits[0]["normal"] @ n_true, -1, 1)))
    assert tilt < 3.0 and fits[0]["stance_frames"] > 20


def test_floor_estimate_rejects_too_few_frames():
    with pytest.raises(ValueError, match="at least 2 frames"):
        world.estimate_floor(np.zeros((3, 24, 3)), np.zeros((3, 23, 3)), valid=np.array([True, False, False]))


# -- the scan-form sampler equals the reference sampler ------------------------------
@pytest.mark.parametrize("s", [0, 1, 2])
@pytest.mark.parametrize("deterministic", [False, True])
def test_guided_sample_matches_make_sampler(s, deterministic):
    cfg = dn.default_config().copy_and_resolve_references()
    cfg.window = 8
    init, apply = dn.make_denoiser(cfg)
    p = init(jax.random.PRNGKey(0))
    # a non-zero head so that x0 depends on the inputs
    p = jax.tree.map(lambda a: a + 0.01 * jax.random.normal(jax.random.PRNGKey(1), a.shape), p)
    B, T, K = 2, 8, 5
    k = jax.random.split(jax.random.PRNGKey(2), 3)
    mu = jax.random.normal(k[0], (B, T, dn.MOTION_DIM)) * 0.1
    sigma = jnp.full_like(mu, 0.05)
    feats = jax.random.normal(k[1], (B, T, cfg.feature_dim))
    shift = 0.01 * jax.random.normal(k[2], (B, T, dn.MOTION_DIM))

    def kin(x):  # a stand-in for physics: gradient of a quadratic, "tracked" = shifted estimate
        g = jnp.tanh(x[..., : dn.GRAD_DIM])
        return g, x + shift

    ref = dn.make_sampler(apply, dn.make_schedule(K), K, s, 5, deterministic=deterministic)
    x_ref, _ = ref(p, jax.random.PRNGKey(3), mu, sigma, feats, grad_fn=kin if s else None)
    x_new, extra, preds = P.guided_sample(apply, p, jax.random.PRNGKey(3), mu, sigma, feats,
                                          lambda x: (*kin(x), kin(x)[1]), num_steps=K, physics_steps=s,
                                          train_steps=5, deterministic=deterministic)  # fmt: skip
    np.testing.assert_allclose(np.asarray(x_new), np.asarray(x_ref), atol=2e-5)
    assert preds.shape == (K, B, T, dn.MOTION_DIM)
    # the extra output is the final tracking of the final estimate
    np.testing.assert_allclose(np.asarray(extra), np.asarray(x_new + shift), atol=2e-5)


def test_guided_sample_without_gradient_feeds_zeros():
    cfg = dn.default_config().copy_and_resolve_references()
    cfg.window = 4
    init, apply = dn.make_denoiser(cfg)
    p = init(jax.random.PRNGKey(0))
    p = jax.tree.map(lambda a: a + 0.05 * jax.random.normal(jax.random.PRNGKey(1), a.shape), p)
    mu = jnp.zeros((1, 4, dn.MOTION_DIM))
    feats = jnp.zeros((1, 4, cfg.feature_dim))
    ones = lambda x: (jnp.ones((1, 4, dn.GRAD_DIM)), x, x)  # noqa: E731
    zeros = lambda x: (jnp.zeros((1, 4, dn.GRAD_DIM)), x, x)  # noqa: E731
    kw = dict(num_steps=5, physics_steps=2, train_steps=5)
    a, _, _ = P.guided_sample(apply, p, jax.random.PRNGKey(0), mu, mu + 0.1, feats, ones, use_gradient=False, **kw)
    b, _, _ = P.guided_sample(apply, p, jax.random.PRNGKey(0), mu, mu + 0.1, feats, zeros, **kw)
    c, _, _ = P.guided_sample(apply, p, jax.random.PRNGKey(0), mu, mu + 0.1, feats, ones, **kw)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-6)
    assert float(jnp.abs(a - c).max()) > 1e-4  # the gradient does reach the network when on
    with pytest.raises(ValueError, match="physics_steps"):
        P.guided_sample(apply, p, jax.random.PRNGKey(0), mu, mu, feats, ones, num_steps=3, physics_steps=3,
                        train_steps=5)  # fmt: skip


def test_smooth_motion_keeps_constants_and_lines_and_damps_jitter():
    T = 48
    t = np.arange(T, dtype=np.float32)
    const = jnp.broadcast_to(jnp.linspace(-1, 1, dn.MOTION_DIM), (2, T, dn.MOTION_DIM))
    np.testing.assert_allclose(np.asarray(P.smooth_motion(const, 1.5)), np.asarray(const), atol=1e-6)
    line = jnp.asarray(np.repeat((0.01 * t)[None, :, None], dn.MOTION_DIM, -1))
    sm = np.asarray(P.smooth_motion(line, 1.5))[0]
    r = (P.gaussian_kernel(1.5).size - 1) // 2  # the symmetric taps keep a line away from the ends
    np.testing.assert_allclose(sm[r:-r], np.asarray(line)[0, r:-r], atol=1e-5)
    jit = jnp.asarray(np.random.default_rng(0).normal(size=(1, T, dn.MOTION_DIM)).astype(np.float32))
    step = lambda x: float(jnp.mean(jnp.abs(jnp.diff(x, axis=1))))  # noqa: E731
    assert step(P.smooth_motion(jit, 1.5)) < 0.3 * step(jit)
    assert P.smooth_motion(jit, 0) is jit
    k = P.gaussian_kernel(1.5)
    assert k.size == 11 and abs(float(k.sum()) - 1) < 1e-6 and np.allclose(k, k[::-1])
    # the frame axis is the one given
    np.testing.assert_allclose(np.asarray(P.smooth_motion(jnp.swapaxes(jit, 1, 2), 1.5, axis=-1)),
                               np.asarray(jnp.swapaxes(P.smooth_motion(jit, 1.5), 1, 2)), atol=1e-6)  # fmt: skip
    with pytest.raises(ValueError, match="sigma"):
        P.gaussian_kernel(0.0)


def test_smooth_depth_filters_the_distance_along_the_ray_and_nothing_else():
    T = 40
    rng = np.random.default_rng(1)
    rot6d = rng.normal(size=(2, T, dn.MOTION_DIM - 3)).astype(np.float32)
    ray = np.array([0.3, -0.2, 1.0], np.float32)
    ray /= np.linalg.norm(ray)
    dist = 6.0 + 0.3 * rng.choice([-1.0, 1.0], size=(2, T, 1)).astype(np.float32)  # a depth that jumps
    x = jnp.asarray(np.concatenate([rot6d, dist * ray], -1))
    y = np.asarray(P.smooth_depth(x, 3.0))
    np.testing.assert_array_equal(y[..., :-3], rot6d)  # the rotations are untouched
    t = y[..., -3:]
    d = np.linalg.norm(t, axis=-1)
    np.testing.assert_allclose(t / d[..., None], np.broadcast_to(ray, t.shape), atol=1e-5)  # projects as before
    assert np.abs(np.diff(d, axis=1)).mean() < 0.3 * np.abs(np.diff(dist[..., 0], axis=1)).mean()
    assert abs(d.mean() - dist.mean()) < 0.05
    # a constant distance is kept, on any ray; sigma 0 is the motion itself; the frame axis is the one given
    walk = np.concatenate([rot6d, np.stack([np.linspace(-1, 1, T), np.zeros(T), 5 * np.ones(T)], -1)[None]
                           .repeat(2, 0).astype(np.float32)], -1)  # fmt: skip
    walk[..., -3:] *= (5.0 / np.linalg.norm(walk[..., -3:], axis=-1))[..., None]
    np.testing.assert_allclose(np.asarray(P.smooth_depth(jnp.asarray(walk), 3.0)), walk, atol=1e-5)
    assert P.smooth_depth(x, 0) is x
    np.testing.assert_allclose(np.asarray(P.smooth_depth(jnp.swapaxes(x, 0, 1), 3.0, axis=0)),
                               np.swapaxes(y, 0, 1), atol=1e-6)  # fmt: skip


def test_seam_blend_starts_on_the_previous_window_and_fades_to_its_own():
    rng = np.random.default_rng(0)
    W, V, D = 48, 16, dn.MOTION_DIM
    x = jnp.asarray(rng.normal(size=(2, W, D)).astype(np.float32))
    tail = jnp.asarray(rng.normal(size=(2, V, D)).astype(np.float32))
    y = np.asarray(P.seam_blend(x, tail, jnp.asarray(True)))
    np.testing.assert_array_equal(y[:, 0], np.asarray(tail)[:, 0])  # where the carried humanoid is
    np.testing.assert_array_equal(y[:, V:], np.asarray(x)[:, V:])  # past the shared frames: its own
    w = P.seam_weights(V)
    assert w[0] == 1.0 and np.all(np.diff(w) < 0) and 0 < w[-1] < 0.02
    want = w[1:, None] * np.asarray(tail)[:, 1:] + (1 - w[1:, None]) * np.asarray(x)[:, 1:V]
    np.testing.assert_allclose(y[:, 1:V], want, atol=1e-6)
    # the first window of a clip has no previous one: unchanged
    np.testing.assert_array_equal(np.asarray(P.seam_blend(x, tail, jnp.asarray(False))), np.asarray(x))
    # a motion that already continues the previous window's is left as it is
    np.testing.assert_allclose(np.asarray(P.seam_blend(x, x[:, :V], jnp.asarray(True))), np.asarray(x), atol=1e-6)


# -- the compiled capture on the shipped weights (one compile, CPU) --------------------
@pytest.mark.slow
def test_compiled_capture_runs_and_does_not_retrace(shipped, shipped_capture):
    # conftest.shipped_capture: capture_case (70 frames of a held-out clip, synthetic
    # detections) through jit(make_capture), called with key 0 there, key 1 and key 0 again here
    models, params = shipped
    cap, args = shipped_capture["cap"], shipped_capture["args"]
    out = shipped_capture["out"]
    out2 = jax.block_until_ready(cap(params, jax.random.PRNGKey(1), *args))
    again = jax.block_until_ready(cap(params, jax.random.PRNGKey(0), *args))
    assert cap._cache_size() == 1, "a later call compiled again"
    T, S = 70, 32
    NW = P.padded_windows(T, models.window, S)
    assert out["qpos"].shape == (1, NW, models.window, models.spec.model.nq)
    for v in (*out.values(), *out2.values()):
        assert np.all(np.isfinite(np.asarray(v, np.float32)))
    assert float(jnp.abs(out["x_kin"] - out2["x_kin"]).max()) > 1e-3  # the key reaches the sampler
    # the same key gives the same capture, bit for bit (the simulation is chaotic: a rounding
    # difference grows to tracking failures in other frames, so "close" would hide a race)
    for k, v in out.items():
        np.testing.assert_array_equal(np.asarray(v), np.asarray(again[k]), err_msg=k)
    # the simulated humanoid stays on the floor: soles neither deep under it nor high above on average
    # (a start on the estimate may begin in the floor: contact pushes it out within a few frames)
    sole = P.stitch(np.asarray(out["sole_height"][0]), T, S)[3:]
    ok = P.stitch(np.asarray(out["success"][0]), T, S)[3:]
    sole = sole[ok]
    lowest = sole.min(-1)  # the lower foot per frame
    # MuJoCo's soft contacts let a stomping foot sink a few cm for a frame or two
    assert np.percentile(lowest, 5) > -0.04 and lowest.min() > -0.10 and np.median(lowest) < 0.10
    # contacts are the simulator's: a foot flagged on the floor has its sole at it (MuJoCo's soft
    # contact: about 1 mm in), one 3 cm up is never flagged, and both kinds of frame occur
    con = P.stitch(np.asarray(out["contacts"][0]), T, S)[3:][ok]
    assert 0.05 < con.mean() < 0.98, con.mean()
    assert np.all(sole[con] < 0.01) and not np.any(con[sole > 0.03])
    # the simulation stays near the kinematic estimate on most frames of the clip
    assert float(np.mean(ok)) > 0.5
    # seams: each window's estimate starts exactly where the previous one's was at that frame
    # (config.blend_seams), so the reference the carried humanoid follows does not jump there
    xk = np.asarray(out["x_kin"][0])
    assert NW >= 2
    for j in range(1, NW):
        np.testing.assert_array_equal(xk[j, 0], xk[j - 1, S])
        assert np.abs(xk[j, models.window - S :] - xk[j - 1, S]).max() > 1e-4  # ... and then its own


def test_sim_foot_contacts_read_the_sole_floor_pairs():
    from types import SimpleNamespace

    from mjxmocap.capture import track as tracklib

    spec = SimpleNamespace(floor_geom=0, foot_geom_ids=np.array([4, 8, 5, 9]))  # l/r heel box, l/r toe box

    def contacts(pairs):
        g1, g2, dist = (jnp.asarray(v) for v in zip(*pairs, strict=True))
        d = SimpleNamespace(_impl=SimpleNamespace(contact=SimpleNamespace(geom1=g1, geom2=g2, dist=dist)))
        return np.asarray(tracklib.sim_foot_contacts(spec, d)).tolist()

    none = [(0, 1, 0.8), (-1, -1, 0.0)]  # the pelvis far up; an unused slot
    assert contacts(none) == [False, False]
    assert contacts(none + [(0, 4, -0.0012)]) == [True, False]  # left heel in the floor
    assert contacts(none + [(9, 0, 0.0005)]) == [False, True]  # right toe 0.5 mm off: touching
    assert contacts(none + [(0, 5, 0.002), (0, 8, 0.05)]) == [False, False]  # 2 mm / 5 cm up
    assert contacts(none + [(4, 8, -0.01)]) == [False, False]  # the feet touch each other, not the floor


def test_select_hypothesis_prefers_fewest_failures_then_lowest_loss():
    ok = np.ones((3, 3, 5), bool)
    ok[0, 0, 2] = False  # clip 0: hypothesis 0 fails once, 1 and 2 hold; 2 reprojects better
    ok[1, :, 0] = False  # clip 1: all fail once; the lowest loss wins
    ok[2, 1] = False  # clip 2: NaN loss never wins, even with fewest failures tied
    loss = np.array([[0.1, 0.5, 0.3], [0.4, 0.2, 0.3], [np.nan, 9.0, 1.0]], np.float32)
    best = P.select_hypothesis(jnp.asarray(ok), jnp.asarray(loss))
    np.testing.assert_array_equal(np.asarray(best), [2, 1, 2])


def test_keep_hypotheses_takes_every_leaf_from_the_kept_row():
    # 2 clips x 3 hypotheses; each leaf's rows are tagged with their row index
    H, W = 3, 4
    ok = np.ones((2 * H, W), bool)
    ok[0, 1] = ok[1, 2] = False  # clip 0: hypothesis 2 alone never fails
    loss = np.array([0.1, 0.2, 0.9, 0.5, 0.3, 0.4], np.float32)  # clip 1: all hold, hypothesis 1 fits best
    rows = np.arange(2 * H, dtype=np.float32)
    tree = {"joints": np.broadcast_to(rows[:, None, None, None], (2 * H, W, 24, 3)),
            "state": (rows[:, None] * np.ones((1, 7), np.float32), rows.astype(np.int32))}  # fmt: skip
    kept, best = P.keep_hypotheses(jax.tree.map(jnp.asarray, tree), jnp.asarray(ok), jnp.asarray(loss), H)
    np.testing.assert_array_equal(np.asarray(best), [2, 1])
    want = np.array([0 * H + 2, 1 * H + 1])
    np.testing.assert_array_equal(np.asarray(kept["joints"])[:, 0, 0, 0], want)
    assert kept["joints"].shape == (2, W, 24, 3) and kept["state"][0].shape == (2, 7)
    np.testing.assert_array_equal(np.asarray(kept["state"][0])[:, 3], want)
    np.testing.assert_array_equal(np.asarray(kept["state"][1]), want)
    # one hypothesis: the rows themselves
    kept1, best1 = P.keep_hypotheses(jnp.asarray(rows), jnp.asarray(ok), jnp.asarray(loss), 1)
    np.testing.assert_array_equal(np.asarray(kept1), rows)
    np.testing.assert_array_equal(np.asarray(best1), np.zeros(2 * H))


# -- foot locking after the capture (capture.footlock) ---------------------------------
def test_foot_lock_stances_and_gaps():
    from mjxmocap.capture import footlock as FL

    planted = np.array([1, 1, 0, 1, 1, 0, 0, 0, 1, 0, 1], bool)[:, None]
    none = np.zeros(len(planted), bool)
    seen = np.ones(len(planted), bool)
    np.testing.assert_array_equal(np.asarray(FL.stances(planted, none))[:, 0], [1, 1, 0, 2, 2, 0, 0, 0, 3, 0, 4])
    jump = none.copy()
    jump[4] = True  # a reset inside a run starts a new stance
    np.testing.assert_array_equal(np.asarray(FL.stances(planted, jump))[:, 0], [1, 1, 0, 2, 3, 0, 0, 0, 4, 0, 5])
    # gaps of up to 2 frames between planted frames are filled; the 3-frame one is not
    filled = np.asarray(FL.fill_gaps(planted, none, seen, 2))[:, 0]
    np.testing.assert_array_equal(filled, [1, 1, 1, 1, 1, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(np.asarray(FL.fill_gaps(planted, none, seen, 3))[:, 0], np.ones(11, bool))
    np.testing.assert_array_equal(np.asarray(FL.fill_gaps(planted, none, seen, 0)), planted)
    # not across a jump (the frame after the gap is a reset) nor an unobserved frame
    j3 = none.copy()
    j3[3] = True
    assert not np.asarray(FL.fill_gaps(planted, j3, seen, 2))[2, 0]
    s9 = seen.copy()
    s9[9] = False
    assert not np.asarray(FL.fill_gaps(planted, none, s9, 2))[9, 0]


def test_foot_lock_leg_chain_fk_equals_the_whole_bodys():
    """The solve's FK of the two leg chains gives the whole-body FK's foot points and sole boxes."""
    from mjxmocap.body import humanoid as hu
    from mjxmocap.capture import footlock as FL

    spec = hu.build(hu.default_config())
    rng = np.random.default_rng(0)
    q = np.tile(np.asarray(spec.model.qpos0, np.float32), (4, 1))
    hinge = np.asarray(spec.hinge_qpos_adr)
    q[:, hinge.reshape(-1)] = rng.uniform(-0.6, 0.6, (4, hinge.size))
    quat = rng.normal(size=(4, 4))
    q[:, 3:7], q[:, :3] = quat / np.linalg.norm(quat, axis=1, keepdims=True), rng.normal(size=(4, 3))
    adr = np.concatenate([hinge[j - 1] for j in FL.LEG_JOINTS])
    feet, low = jax.jit(FL.make_points(spec))(jnp.asarray(q))
    legs = jax.jit(jax.vmap(FL.make_leg_points(spec)))(jnp.asarray(q), jnp.asarray(q[:, adr]))
    np.testing.assert_allclose(np.asarray(legs), np.concatenate([np.asarray(feet).reshape(4, -1), low], -1), atol=1e-6)


def _crouch_qpos(spec, T=40):
    """Knees bent, soles on the floor, the whole body gliding +x at 5 mm per frame."""
    from mjxmocap.body import skeleton as sk
    from mjxmocap.capture import footlock as FL

    q = np.tile(np.asarray(spec.model.qpos0, np.float32), (T, 1))
    hq = np.asarray(spec.hinge_qpos_adr)
    for side in ("l_", "r_"):  # hinge y: flexion
        q[:, hq[sk.JOINT_ID[side + "hip"] - 1, 1]] = -0.4
        q[:, hq[sk.JOINT_ID[side + "knee"] - 1, 1]] = 0.8
        q[:, hq[sk.JOINT_ID[side + "ankle"] - 1, 1]] = -0.4
    q[:, 2] = 1.0
    low = np.asarray(FL.make_points(spec)(jnp.asarray(q))[1]).min(-1)
    q[:, 2] -= low
    q[:, 0] = np.arange(T) * 0.005
    return q


def test_foot_lock_holds_a_skating_stance_and_leaves_the_rest():
    from mjxmocap.body import humanoid as hu
    from mjxmocap.capture import footlock as FL

    spec = hu.build(hu.default_config())
    q = _crouch_qpos(spec)
    T, blend = len(q), 3
    points = jax.jit(FL.make_points(spec))
    feet0, low0 = (np.asarray(a) for a in points(jnp.asarray(q)))
    contacts = np.zeros((T, 2), bool)
    contacts[10:30, 0] = True  # the left foot on the floor for 20 frames (skating with the body)
    contacts[20, 0] = False  # the simulator's contact flickers off for a frame
    seen, none = np.ones(T, bool), np.zeros(T, bool)
    lock = jax.jit(FL.make_foot_lock(spec, blend))
    out, locked, residual = (np.asarray(a) for a in lock(q, contacts, seen, none))
    feet, low = (np.asarray(a) for a in points(jnp.asarray(out)))
    step = np.linalg.norm(np.diff(feet[:, :, :2], axis=0), axis=-1) * 1000  # mm per frame, [T-1, 4]
    # held: the left heel and toe (points 0, 2) move under 0.5 mm per frame through the stance,
    # the flicker included, against 5 mm simulated
    assert step[10:29][:, [0, 2]].max() < 0.5
    assert np.linalg.norm(np.diff(feet0[:, :, :2], axis=0), axis=-1)[10:29].min() * 1000 > 4.9
    assert residual[10:30][:, [0, 2]].max() < 1e-3
    # held at the stance's mean place: its first frame is 47.5 mm behind it. Fading in (and out),
    # that move is spread over the blend: at most the quintic's steepest slope, 1.875 / (blend + 1)
    # of it, per frame on top of the glide, not 47.5 mm at once
    edge = np.linalg.norm(feet[10, 0, :2] - feet0[10, 0, :2]) * 1000
    assert edge == pytest.approx(47.5, abs=0.5)
    assert step[:, [0, 2]].max() < 1.9 * edge / (blend + 1) + 5.0 + 0.5
    np.testing.assert_array_equal(np.flatnonzero(locked[:, 0]), np.arange(10 - blend, 30 + blend))
    assert not locked[:, 1].any()
    # the rest as simulated: frames outside the lock, the root, the upper body and the right leg
    far = ~locked[:, 0]
    np.testing.assert_array_equal(out[far], q[far])
    np.testing.assert_array_equal(out[:, :7], q[:, :7])
    hq = np.asarray(spec.hinge_qpos_adr)
    left = hq[[j - 1 for j in FL.LEG_JOINTS[:3]]].reshape(-1)
    others = np.setdiff1d(np.arange(7, q.shape[1]), left)
    np.testing.assert_allclose(out[:, others], q[:, others], atol=1e-5)
    np.testing.assert_allclose(feet[:, [1, 3]], feet0[:, [1, 3]], atol=1e-4)
    # heights kept: no sole pushed more than 2 mm into the floor (MuJoCo holds a standing foot
    # about 1 mm deep), the points' z as simulated
    assert low.min() > low0.min() - 2e-3
    np.testing.assert_allclose(feet[:, :, 2], feet0[:, :, 2], atol=1e-3)
    # a reset inside the stance: two stances, each held at its own place; the jump frame itself moves
    jump = none.copy()
    jump[18] = True
    out_j, _, _ = lock(q, contacts, seen, jump)
    fj = np.asarray(points(out_j)[0])
    sj = np.linalg.norm(np.diff(fj[:, 0, :2], axis=0), axis=-1) * 1000
    assert sj[10:17].max() < 0.5 and sj[18:29].max() < 0.5 and sj[17] > 5.0
    # unobserved frames are never locked
    gone = seen.copy()
    gone[24:] = False
    held = q.copy()
    held[24:] = q[23]  # the capture holds the last pose there
    o_gone, lk_gone, _ = (np.asarray(a) for a in lock(held, contacts, gone, none))
    assert not lk_gone[24:].any() and lk_gone[23, 0]
    np.testing.assert_array_equal(o_gone[24:], np.broadcast_to(o_gone[23], (T - 24, q.shape[1])))  # held, locked
    assert np.abs(o_gone[23] - q[23]).max() > 1e-3
    # padded to a multiple of frames (the padding unobserved), the clip's frames come out the same
    padded = FL.lock_padded(lock, q, contacts, seen, jump, multiple=32)
    for a_, b_ in zip(padded, lock(q, contacts, seen, jump), strict=True):
        np.testing.assert_allclose(a_, np.asarray(b_), atol=1e-6)
    assert padded[0].shape == q.shape
    # nothing in contact: the input comes back
    o2, l2, _ = lock(q, np.zeros((T, 2), bool), seen, none)
    np.testing.assert_array_equal(np.asarray(o2), q)
    assert not np.asarray(l2).any()
    with pytest.raises(ValueError, match="blend"):
        FL.make_foot_lock(spec, -1)
    with pytest.raises(ValueError, match="gap"):
        FL.make_foot_lock(spec, 3, gap=-1)


def test_post_capture_stages_as_infer_and_evaluate_run_them():
    """capture.post: the ease and lock stages give what the steps give, refresh only the changed frames."""
    from mjxmocap.body import humanoid as hu
    from mjxmocap.capture import ease as E
    from mjxmocap.capture import footlock as FL
    from mjxmocap.capture import post

    spec = hu.build(hu.default_config())
    q = _crouch_qpos(spec)
    T = len(q)
    q[36:] = q[35]  # not observed from frame 36: the capture holds the last pose
    bodies = jax.jit(E.make_bodies(spec))
    j0, sole0 = (np.asarray(a) for a in bodies(q))
    j0 = j0 + 0.01  # the simulator's own joints: distinguishable from the FK's
    contacts = np.zeros((T, 2), bool)
    contacts[10:30, 0] = True
    success = np.ones(T, bool)
    success[25] = False  # one reset jump
    seen = np.ones(T, bool)
    seen[36:] = False
    out = {"qpos": q.copy(), "joints": j0.copy(), "success": success.astype(np.float32), "contacts": contacts,
           "sole_height": sole0.copy()}  # fmt: skip
    before = {k: v.copy() for k, v in out.items()}
    lock = post.make_lock_stage(spec, blend=3)
    got, locked, left = lock(out, seen)
    for k in before:  # the input is not changed
        np.testing.assert_array_equal(out[k], before[k])
    want = FL.lock_padded(jax.jit(FL.make_foot_lock(spec, 3)), q, contacts, seen, E.reset_jumps(success, seen))
    np.testing.assert_array_equal(got["qpos"], want[0])
    np.testing.assert_array_equal(locked, want[1])
    assert locked[:, 0].any() and not locked[:, 1].any() and not locked[36:].any()
    changed = np.any(want[0] != q, -1)
    assert changed.any() and not changed.all()
    jn, sn = (np.asarray(a) for a in bodies(want[0]))
    np.testing.assert_array_equal(got["joints"][changed], jn[changed])
    np.testing.assert_array_equal(got["joints"][~changed], j0[~changed])
    np.testing.assert_array_equal(got["sole_height"][changed], sn[changed])
    np.testing.assert_array_equal(got["sole_height"][~changed], sole0[~changed])
    res = want[2][locked.any(-1)]
    assert left == {"mean_mm": pytest.approx(1000 * res.mean()), "max_mm": pytest.approx(1000 * res.max())}
    np.testing.assert_array_equal(got["success"], out["success"])
    # nothing in contact: nothing changes, nothing left over
    same, none, left0 = lock(dict(out, contacts=np.zeros((T, 2), bool)), seen)
    np.testing.assert_array_equal(same["joints"], j0)
    assert not none.any() and left0 == {"mean_mm": 0.0, "max_mm": 0.0}
    # the ease stage: the reset jump eased over the frames before it, the rest as simulated
    ease = post.make_ease_stage(spec, 4, "before")
    ge, eased, n = ease(out, seen)
    qe, ee = jax.jit(E.make_ease(spec, 4, "before"))(q, E.reset_jumps(success, seen), seen)
    assert n == 1 and eased.sum() > 0
    np.testing.assert_array_equal(eased, np.asarray(ee))
    np.testing.assert_array_equal(ge["qpos"], np.asarray(qe))
    np.testing.assert_array_equal(ge["joints"][~eased], j0[~eased])
    np.testing.assert_array_equal(ge["joints"][eased], np.asarray(bodies(np.asarray(qe))[0])[eased])
    # without sole heights (infer's output has none) the stages still run
    g2, _, _ = lock({k: v for k, v in out.items() if k != "sole_height"}, seen)
    assert "sole_height" not in g2
    with pytest.raises(ValueError, match="blend"):
        post.make_lock_stage(spec, -1)
    with pytest.raises(ValueError, match="ease"):
        post.make_ease_stage(spec, -2)
    # make_stages: what a capture config turns on, the two sharing one FK, the same outputs
    from ml_collections import ConfigDict

    cfg = ConfigDict({"ease_frames": 4, "ease_side": "before", "foot_lock": True, "foot_lock_blend": 3})
    se, sl = post.make_stages(spec, cfg)
    np.testing.assert_array_equal(se(out, seen)[0]["joints"], ge["joints"])
    np.testing.assert_array_equal(sl(out, seen)[0]["joints"], got["joints"])
    assert post.make_stages(spec, ConfigDict(dict(cfg, ease_frames=0, foot_lock=False))) == (None, None)


# -- the CLI end to end on a few seconds of the bundled clip ----------------------------
@pytest.mark.slow
def test_infer_cli_on_the_demo_clip(tmp_path, monkeypatch):
    from mjxmocap import infer
    from mjxmocap.export import read_motion_npz

    out = tmp_path / "out"
    rc = infer.main(["--video", DEMO, "--calib", CALIB, "--out", str(out), "--start-frame", "50",
                     "--max-frames", "50", "--quiet", "--no-compile-cache"])  # fmt: skip
    assert rc == 0
    for name in ("motion.npz", "motion.bvh", "qpos.npy", "overlay.mp4", "render.mp4", "plots.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    mot = read_motion_npz(out / "motion.npz")
    assert np.all(np.isfinite(mot["joints"])) and mot["joints"].shape[1:] == (24, 3)
    q = np.load(out / "qpos.npy")
    assert q.shape[0] == mot["joints"].shape[0] and np.all(np.isfinite(q))
    summary = json.loads((out / "summary.json").read_text())
    assert 0.0 <= summary["success_rate"] <= 1.0
    few_stance = summary["camera"]["stance_frames"] < infer.FLOOR_STANCE_WARN
    assert any("frames with a foot at rest" in w for w in summary["warnings"]) == few_stance
    # sliding feet: the summary suggests --foot-lock (not when it is on: below)
    slides = summary["quality"]["foot_sliding_mm"] > infer.SLIDE_HINT_MM
    assert any("--foot-lock holds them still" in w for w in summary["warnings"]) == slides
    det = vdet.trim(vdet.load_detections(out / "detections.npz"))
    assert summary["whole_body_in_image_share"] == float(det.in_image().all(-1)[det.detected].mean())
    assert set(summary["timings_s"]) >= {"detect 2D", "compile capture", "capture (physics-guided diffusion)"}
    # the capture compiled beside the detection, for the window count the video promised
    assert summary["timings_s"]["compile capture (beside detection)"] > 0
    cap = summary["capture"]
    assert cap["hypotheses"] == 1 and cap["kept_hypothesis"] == [0] * cap["windows"]
    assert cap["physics"] == "auto" and cap["physics_engine"] == P.resolve_physics("auto")
    # feet near the floor: the lowest foot joint over the clip is within 15 cm of z = 0
    feet = mot["joints"][:, [7, 8, 10, 11], 2]
    assert -0.05 < np.median(feet.min(-1)) < 0.15

    # The same detections where the video promises more frames (8 windows, not 4): the clip is
    # padded to the early program's 8 windows; with no slack the capture compiles again for 4.
    # Padding windows come after the clip's, so both give the first run's motion exactly.
    rerun = ["--video", DEMO, "--calib", CALIB, "--out", str(out), "--start-frame", "50", "--reuse-detections",
             "--quiet", "--no-compile-cache", "--no-render", "--no-overlay"]  # fmt: skip
    for slack, windows, early in ((infer.EARLY_SLACK_WINDOWS, 8, True), (0, 4, False)):
        monkeypatch.setattr(infer, "EARLY_SLACK_WINDOWS", slack)
        assert infer.main(rerun) == 0
        again = json.loads((out / "summary.json").read_text())
        assert ("compile capture (beside detection)" in again["timings_s"]) == early
        assert again["capture"]["windows"] == windows
        np.testing.assert_array_equal(np.load(out / "qpos.npy"), q)

    # The person lost for 17 frames (0.57 s, longer than fill_missing bridges) in the middle: the two
    # segments are captured apart (2 clips of one batch) and the frames between hold the last pose.
    det = vdet.load_detections(out / "detections.npz")
    gone = np.zeros(det.num_frames, bool)
    gone[18:35] = True
    lost = dataclasses.replace(det, detected=det.detected & ~gone,
                               landmarks33=np.where(gone[:, None, None], np.nan, det.landmarks33))  # fmt: skip
    vdet.save_detections(out / "detections.npz", vdet.fill_missing(lost))
    # with the overlay, the reset jumps eased and the planted feet locked
    assert infer.main([*rerun[:-1], "--ease-resets", "4", "--foot-lock"]) == 0
    gap = json.loads((out / "summary.json").read_text())
    assert [(g["first_frame"], g["frames"]) for g in gap["segments"]] == [(50, 18), (85, 15)]
    assert gap["capture"]["clips"] == 2 and gap["observed_share"] == pytest.approx(33 / 50)
    mg = read_motion_npz(out / "motion.npz")
    np.testing.assert_array_equal(mg["observed"], ~gone)
    assert not mg["success"][gone].any() and np.all(np.isfinite(mg["joints"]))
    np.testing.assert_array_equal(mg["joints"][18:35], np.broadcast_to(mg["joints"][17], (17, 24, 3)))
    # eased (default side "before"): only the 4 frames before a reset (success False); none held
    assert gap["capture"]["ease_frames"] == 4 and gap["capture"]["ease_side"] == "before"
    assert gap["eased_share"] == pytest.approx(mg["eased"][~gone].mean())
    resets = np.flatnonzero(~mg["success"] & ~gone)
    near_reset = np.zeros(len(gone), bool)
    for r in resets:
        near_reset[max(r - 4, 0) : r] = True
    assert not (mg["eased"] & ~near_reset).any() and not mg["eased"][gone].any()
    assert 0.6 < mg["joints"][:, 0, 2].min() and mg["joints"][:, 0, 2].max() < 1.3  # the pelvis stays near its height
    # feet locked where the simulator had them on the floor (and the frames around), never where the person was lost
    assert gap["capture"]["foot_lock"]
    assert gap["foot_locked_share"] == pytest.approx(mg["foot_locked"].any(-1)[~gone].mean())
    assert mg["foot_locked"][~gone].any() and not mg["foot_locked"][gone].any()
    assert "lock planted feet" in gap["timings_s"]
    assert 0.0 <= gap["foot_lock_left_mm"]["mean_mm"] <= gap["foot_lock_left_mm"]["max_mm"] < 300.0
    assert "foot_lock_left_mm" not in summary  # not locked: not reported
    assert not any("--foot-lock holds them still" in w for w in gap["warnings"])  # locked: no hint


def test_infer_cli_errors(tmp_path, capsys):
    from mjxmocap import infer

    assert infer.main(["--video", str(tmp_path / "missing.mp4"), "--out", str(tmp_path)]) == 2
    assert "error:" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("this is = = not toml")
    assert infer.main(["--video", DEMO, "--calib", str(bad), "--out", str(tmp_path), "--max-frames", "1"]) in (2, 3)
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--physics-steps", "5"]) == 2
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--person-box", "1,2,3"]) == 2
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--hypotheses", "0"]) == 2
    assert "--hypotheses" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--smooth", "-1"]) == 2
    assert "--smooth" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--depth-smooth", "-1"]) == 2
    assert "--depth-smooth must be >= 0" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--reset-distance", "0"]) == 2
    assert "--reset-distance must be > 0" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--ease-resets", "-1"]) == 2
    assert "--ease-resets must be >= 0" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--foot-lock", "--foot-lock-blend", "-2"]) == 2
    assert "--foot-lock-blend must be >= 0" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(tmp_path), "--start-frame", "-5"]) == 2
    assert "--start-frame must be >= 0" in capsys.readouterr().err
    # --out: a file, or a folder that cannot be made, fails before any long stage
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert infer.main(["--video", DEMO, "--out", str(afile)]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert infer.main(["--video", DEMO, "--out", str(afile / "sub")]) == 2
    assert "cannot be created" in capsys.readouterr().err
    # weights of the wrong kind, or missing, name the file instead of a traceback
    vae = os.path.join(REPO, "assets", "models", "vae.msgpack")
    args = ["--video", DEMO, "--out", str(tmp_path), "--no-compile-cache"]
    assert infer.main([*args, "--policy", vae]) == 2
    assert "is not a tracking policy checkpoint" in capsys.readouterr().err
    assert infer.main([*args, "--vae", str(tmp_path / "nope.msgpack")]) == 2
    assert "not found" in capsys.readouterr().err


def test_compile_async_builds_the_jit_program_and_reraises_its_error():
    def f(x, y):
        return {"s": jnp.sin(x) @ y, "n": x.sum()}

    x, y = jnp.arange(6.0).reshape(2, 3), jnp.ones((3, 4))
    fut = P.compile_async(f, *P.abstract((x, y)))
    out, ref = fut.result()(x, y), jax.jit(f)(x, y)
    assert fut.wall_s >= 0.0
    np.testing.assert_array_equal(out["s"], ref["s"])
    np.testing.assert_array_equal(out["n"], ref["n"])
    with pytest.raises(TypeError):  # the shapes it was built for, and no others
        fut.result()(x[:1], y)
    bad = P.compile_async(f, *P.abstract((x, jnp.ones((4, 4)))))  # 2x3 @ 4x4
    with pytest.raises(TypeError, match="dot_general"):
        bad.result()


def test_physics_engine_choice():
    assert P.resolve_physics("auto", "cpu") == "mujoco_c" and P.resolve_physics("auto", "gpu") == "mjx"
    assert P.resolve_physics("mjx", "cpu") == "mjx" and P.resolve_physics("mujoco_c", "cpu") == "mujoco_c"
    with pytest.raises(ValueError, match="CPU only"):
        P.resolve_physics("mujoco_c", "gpu")
    with pytest.raises(ValueError, match="physics must be one of"):
        P.resolve_physics("bullet", "cpu")


def test_compile_cache_keeps_the_folder_jax_already_uses(tmp_path, monkeypatch):
    # The CLI must not switch a caller's cache away (this session's, conftest.py): it did, in
    # test_infer_cli_errors, and every later capture in the process compiled again (~150 s).
    before = jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs
    monkeypatch.delenv("MJXMOCAP_CACHE", raising=False)
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "callers"))
        assert P.enable_compile_cache() == str(tmp_path / "callers")
        monkeypatch.setenv("MJXMOCAP_CACHE", str(tmp_path / "env"))
        assert P.enable_compile_cache() == str(tmp_path / "env")
        assert P.enable_compile_cache(str(tmp_path / "arg")) == str(tmp_path / "arg")
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "arg") and (tmp_path / "arg").is_dir()
    finally:
        jax.config.update("jax_compilation_cache_dir", before[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", before[1])


# -- the batch evaluation (motion-bank held-out clips, synthetic detections) ---------------
def test_evaluate_cli_errors(capsys):
    from mjxmocap import evaluate

    assert evaluate.main(["--modes", "full,bogus"]) == 2
    assert "bogus" in capsys.readouterr().err
    assert evaluate.main(["--dataset", "h36m"]) == 2
    assert "--h36m-3d" in capsys.readouterr().err
    assert evaluate.main(["--clips", "no_such_clip"]) == 2
    assert "no_such_clip not among the held-out clips" in capsys.readouterr().err
    assert evaluate.main(["--clips", "cmu_03_03"]) == 2  # held out, but not on the flat floor
    assert "not on a flat floor" in capsys.readouterr().err
    assert evaluate.main(["--hypotheses", "0"]) == 2
    assert "--hypotheses" in capsys.readouterr().err
    assert evaluate.main(["--smooth", "-1"]) == 2
    assert "--smooth" in capsys.readouterr().err
    assert evaluate.main(["--depth-smooth", "-1"]) == 2
    assert "--depth-smooth must be >= 0" in capsys.readouterr().err
    assert evaluate.main(["--reset-distance", "-0.1"]) == 2
    assert "--reset-distance must be > 0" in capsys.readouterr().err
    assert evaluate.main(["--ease-resets", "-2"]) == 2
    assert "--ease-resets must be >= 0" in capsys.readouterr().err
    assert evaluate.main(["--dataset", "h36m", "--world", "estimated"]) == 2
    assert "--world estimated is for --dataset bank" in capsys.readouterr().err


@pytest.mark.slow
def test_estimated_world_maps_back_to_the_true_one(shipped):
    """``evaluate.with_estimated_world``: the capture's world comes from the clip's own floor estimate, and
    ``to_true`` carries a point of it to the true world, where the true camera sees it where the estimated
    camera sees the original; the fit is recorded against the truth."""
    from mjxmocap import evaluate
    from mjxmocap.camera import project

    models, params = shipped
    clips = evaluate.bank_clips(models, 60, 0, selected=evaluate.select_bank_clips(["humanoid3d_long_walk3"]))
    (est,) = evaluate.with_estimated_world(models, params, clips)
    true_cam, cam = clips[0]["camera"], est["camera"]
    assert float(cam.fx) == float(true_cam.fx) and not np.allclose(np.asarray(cam.R), np.asarray(true_cam.R))
    R, b = est["to_true"]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    p = np.random.default_rng(0).normal(0.0, 1.0, (50, 3)) + np.array([0.0, 0.0, 1.0])
    uv_est = np.asarray(project(cam, jnp.asarray(p, jnp.float32))[0])
    uv_true = np.asarray(project(true_cam, jnp.asarray(p @ R.T + b, jnp.float32))[0])
    np.testing.assert_allclose(uv_est, uv_true, atol=0.05)  # px
    f = est["floor"]
    assert 0.0 <= f["tilt_deg"] < 10.0 and f["stance_frames"] > 3
    assert abs(f["camera_height_m"] - f["true_camera_height_m"]) < 1.0


def test_evaluate_on_two_bank_clips(tmp_path, shipped_capture):
    from mjxmocap import evaluate

    out = tmp_path / "eval.json"
    # Two clips of 130 frames (4 windows), one per call: the shapes and config of the
    # compiled capture of shipped_capture (a fixture here so that it compiles first), so on
    # one device the persistent compile cache serves this program: the test pays for the
    # runs, not for another compile.
    rc = evaluate.main(["--modes", "full", "--clips", "cmubvh_131_03,humanoid3d_long_walk3", "--max-frames", "130",
                        "--batch", "1", "--out", str(out)])  # fmt: skip
    assert rc == 0
    doc = json.loads(out.read_text())
    r = doc["modes"]["full"]
    assert doc["physics"] == P.resolve_physics("auto")
    assert doc["devices"] >= 1 and [c["clip"] for c in r["clips"]] == ["cmubvh_131_03", "humanoid3d_long_walk3"]
    assert all(c["frames"] == 130 for c in r["clips"])
    for tag in ("sim", "kin"):
        o = r["overall"][tag]
        assert all(np.isfinite(o[k]) for k in ("mpjpe_mm", "pa_mpjpe_mm", "e_s_mm"))
        # a held-out clip captured from synthetic detections: within a body size of the truth
        assert 20.0 < o["pa_mpjpe_mm"] < 250.0
    sim = r["overall"]["sim"]
    assert 0.0 <= sim["success_frames"] <= 1.0
    # e_s over the pairs of tracked frames: e_s itself for a clip that no frame of was reset
    assert np.isfinite(sim["e_s_tracked_mm"]) and 0.0 < sim["e_s_tracked_mm"]
    for c in r["clips"]:
        if c["sim"]["success_frames"] == 1.0:
            assert c["sim"]["e_s_tracked_mm"] == pytest.approx(c["sim"]["e_s_mm"], rel=1e-5)
