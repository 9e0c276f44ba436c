"""Tracking env: reward behaviour, noise model, jit/no-retrace, PD standing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import base as brax_base

from mjxmocap.body import humanoid as hu
from mjxmocap.physics import env as envlib
from mjxmocap.physics import noise as noise_lib
from mjxmocap.physics import reference as reflib


def _bodies(seed=0):
    rng = np.random.default_rng(seed)
    pos = jnp.asarray(rng.normal(size=(24, 3)), jnp.float32)
    rot = jnp.broadcast_to(jnp.eye(3), (24, 3, 3))
    return pos, rot


def test_mjx_warp_notices_are_dropped_and_other_output_kept():
    import subprocess
    import sys

    from mjxmocap import _quiet_mjx as q

    text = "Failed to import warp: No module named 'warp'\nkept\nFailed to import mujoco_warp: x\nalso kept"
    assert q.drop_notices(text) == "kept\nalso kept"
    # a fresh process that reaches MJX through both packages (and brax) prints nothing on import
    code = "import mjxmocap.physics.env, mjxmocap.capture.track, brax.envs.base; print('imported')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out == "imported\n"


def test_reward_perfect_tracking_scores_the_maximum():
    w = envlib.default_config().reward
    pos, rot = _bodies()
    vel = jnp.zeros((24, 3))
    r, terms, dist = envlib.tracking_reward(w, 30.0, pos, rot, pos, rot, pos, rot, vel, vel, 0.0)
    # exp(0) for every term: the maximum is the sum of the weights.
    # (arccos is clipped at 1 - 1e-6, so a perfect rotation reads 1.4e-3 rad.)
    np.testing.assert_allclose(r, w.w_pos + w.w_rot + w.w_vel + w.w_angvel, rtol=1e-4)
    assert float(jnp.max(dist)) == 0.0
    assert w.w_root == 0.0 and float(terms["r_root"]) == 0.0  # off by default: the shipped reward


def test_root_drift_term_charges_horizontal_root_distance_only():
    w = envlib.default_config().reward.copy_and_resolve_references()
    w.w_root = 0.1
    pos, rot = _bodies()
    vel = jnp.zeros((24, 3))
    best, terms, _ = envlib.tracking_reward(w, 30.0, pos, rot, pos, rot, pos, rot, vel, vel, 0.0)
    np.testing.assert_allclose(best, w.w_pos + w.w_rot + w.w_vel + w.w_angvel + 0.1, rtol=1e-4)
    sideways = pos.at[0, 1].add(0.1)  # the pelvis 10 cm to the side
    _, t_side, _ = envlib.tracking_reward(w, 30.0, sideways, rot, sideways, rot, pos, rot, vel, vel, 0.0)
    np.testing.assert_allclose(t_side["r_root"], 0.1 * np.exp(-10.0 * 0.01), rtol=1e-5)
    lower = pos.at[0, 2].add(-0.1)  # lower, not away: the position term's business
    _, t_low, _ = envlib.tracking_reward(w, 30.0, lower, rot, lower, rot, pos, rot, vel, vel, 0.0)
    np.testing.assert_allclose(t_low["r_root"], 0.1, rtol=1e-5)
    limb = pos.at[5, :2].add(0.1)  # another body off: the root term does not move
    _, t_limb, _ = envlib.tracking_reward(w, 30.0, limb, rot, limb, rot, pos, rot, vel, vel, 0.0)
    np.testing.assert_allclose(t_limb["r_root"], 0.1, rtol=1e-5)


def test_reward_falls_with_error_and_power():
    w = envlib.default_config().reward
    pos, rot = _bodies()
    vel = jnp.zeros((24, 3))
    best, _, _ = envlib.tracking_reward(w, 30.0, pos, rot, pos, rot, pos, rot, vel, vel, 0.0)
    prev = best
    for err in (0.02, 0.05, 0.1):
        moved = pos + err
        r, terms, _ = envlib.tracking_reward(w, 30.0, moved, rot, moved, rot, pos, rot, vel, vel, 0.0)
        # Same displacement before and after: velocity term unchanged, position term
        # = 0.5 exp(-100 * 3 err^2).
        np.testing.assert_allclose(terms["r_pos"], w.w_pos * np.exp(-w.k_pos * 3 * err**2), rtol=1e-5)
        assert r < prev
        prev = r
    r_pow, _, _ = envlib.tracking_reward(w, 30.0, pos, rot, pos, rot, pos, rot, vel, vel, 1000.0)
    np.testing.assert_allclose(best - r_pow, w.w_power * 1000.0, rtol=1e-5)


def test_foot_penalty_charges_sliding_planted_feet_and_sinking_only():
    w = envlib.default_config().reward
    feet = jnp.asarray([[0.0, 0.1, 0.08], [0.0, -0.1, 0.08], [0.15, 0.1, 0.02], [0.15, -0.1, 0.02]])
    on_floor = jnp.zeros(4)
    pen, terms = envlib.foot_penalty(w, feet, feet, feet, feet, on_floor)
    assert float(pen) == 0.0 and float(terms["slide"]) == 0.0  # a perfect, planted track is free
    slid = feet.at[:2, 0].add(0.012)  # the left foot's two bodies skate 12 mm
    pen, terms = envlib.foot_penalty(w, feet, slid, feet, feet, on_floor)
    np.testing.assert_allclose(terms["slide"], 0.024, rtol=1e-5)
    np.testing.assert_allclose(pen, w.w_slide * 0.024, rtol=1e-5)
    # The same travel where the reference foot moves too (a step) is tracking, not sliding.
    ref_moved = feet.at[:2, 0].add(0.05)
    pen, _ = envlib.foot_penalty(w, feet, slid, feet, ref_moved, on_floor)
    assert float(pen) == 0.0
    # Sinking: nothing within the soft-contact margin, linear beyond it, the deepest sole counts.
    pen, _ = envlib.foot_penalty(w, feet, feet, feet, feet, on_floor.at[1].set(-0.5 * w.sink_margin_m))
    assert float(pen) == 0.0
    pen, terms = envlib.foot_penalty(w, feet, feet, feet, feet, jnp.asarray([-0.004, -0.012, 0.0, 0.01]))
    np.testing.assert_allclose(terms["sink"], 0.012 - w.sink_margin_m, rtol=1e-5)
    np.testing.assert_allclose(pen, w.w_sink * (0.012 - w.sink_margin_m), rtol=1e-5)


def _wobbly_clip(n=12, seed=0):
    """A standing clip with random joint rotations, first half 3 cm under the floor, second 15 cm over."""
    from mjxmocap.body import rotations as rot

    root, rm = reflib.standing_clip(n)
    aa = np.random.default_rng(seed).normal(scale=0.1, size=(n, 24, 3)).astype(np.float32)
    rm = np.asarray(rot.axis_angle_to_matrix(jnp.asarray(aa)))
    root = root.copy()
    root[: n // 2, 2] -= 0.03
    root[n // 2 :, 2] += 0.15
    return root.astype(np.float32), rm


def test_ground_feet_lifts_sunk_frames_only_and_the_jitted_reference_agrees():
    spec = hu.build(hu.default_config())
    root, rm = _wobbly_clip()
    raw = reflib.build_reference(spec, [(root, rm)])
    low_raw = reflib.lowest_sole(spec, raw.body_pos, raw.body_rot)
    assert np.all(low_raw[:6] < -0.01) and np.all(low_raw[6:] > 0.01)  # the clip is as built
    got = reflib.build_reference(spec, [(root, rm)], ground_feet=True)
    low = reflib.lowest_sole(spec, got.body_pos, got.body_rot)
    np.testing.assert_allclose(low[:6], 0.0, atol=1e-5)  # sunk frames now touch the floor
    np.testing.assert_allclose(low[6:], low_raw[6:], atol=1e-6)  # airborne frames untouched
    np.testing.assert_allclose(np.asarray(got.qpos[:, 2] - raw.qpos[:, 2]), np.maximum(-low_raw, 0), atol=1e-5)
    np.testing.assert_allclose(got.body_rot, raw.body_rot)
    # The jittable builder the capture uses gives the same reference, grounded or not.
    for g, want in ((False, raw), (True, got)):
        jit_ref = jax.jit(lambda r, t, g=g: reflib.reference_from_motion(spec, r, t, ground_feet=g))(rm, root)
        for k in ("qpos", "qvel", "body_pos", "body_rot", "body_vel", "body_angvel"):
            np.testing.assert_allclose(getattr(jit_ref, k), getattr(want, k), atol=2e-4, err_msg=k)


def test_unsupported_runs_flag_only_stretches_longer_than_a_flight():
    low = np.zeros(120)
    low[10:20] = 0.3  # a 10-frame jump: physics
    low[40:70] = 0.3  # 30 frames off the floor: hanging from something
    low[90:100] = 0.04  # under the support height: on the floor
    bad = reflib.unsupported_runs(low, 0.05, 21)
    assert np.flatnonzero(bad).tolist() == list(range(40, 70))
    low[40:62] = 0.3  # 22 frames: one more than allowed ...
    low[62:70] = 0.0
    assert np.flatnonzero(reflib.unsupported_runs(low, 0.05, 21)).tolist() == list(range(40, 62))
    assert not reflib.unsupported_runs(low, 0.05, 22).any()  # ... and exactly the allowance passes


def test_trackable_segments_keep_long_runs_away_from_bad_frames():
    bad = np.zeros(300, bool)
    bad[100:130] = True
    assert reflib.trackable_segments(bad, 15, 45) == [(0, 85), (145, 300)]
    bad[200] = True  # leaves 145..185 (40 frames, dropped) and 216..300
    assert reflib.trackable_segments(bad, 15, 45) == [(0, 85), (216, 300)]
    assert reflib.trackable_segments(np.zeros(50, bool), 15, 45) == [(0, 50)]
    assert reflib.trackable_segments(np.ones(50, bool), 15, 1) == []


def test_lowest_support_reads_the_floor_and_the_air(standing_env):
    spec = standing_env.spec
    pos, grot = np.array(standing_env.ref.body_pos[:4]), np.array(standing_env.ref.body_rot[:4])
    pos[..., 2] -= reflib.lowest_sole(spec, pos, grot)[:, None]  # soles on the floor
    np.testing.assert_allclose(reflib.lowest_support(spec, pos, grot), 0.0, atol=1e-5)
    pos[2:, :, 2] += 0.3
    np.testing.assert_allclose(reflib.lowest_support(spec, pos, grot)[2:], 0.3, atol=1e-5)
    # soles in the air, the pelvis near the floor (lying, sitting): its centre less the body radius
    flat = pos[:1].copy()
    flat[..., 2] = 1.0
    flat[0, 0, 2] = 0.08
    assert abs(reflib.lowest_support(spec, flat, grot[:1])[0] - (0.08 - reflib.BODY_RADIUS)) < 1e-6


def test_training_clips_are_cut_where_a_playground_holds_the_body(standing_env):
    from mjxmocap.physics import train

    cfg = train.default_config().copy_and_resolve_references()
    cfg.data.include = ("cmu_01_03", "humanoid3d_walk")
    spec = standing_env.spec  # the default humanoid, as cfg.env.humanoid builds it
    clips, infos = train.load_clips(cfg, spec)
    whole_cfg = cfg.copy_and_resolve_references()
    whole_cfg.data.max_unsupported_s = 0.0
    whole, whole_infos = train.load_clips(whole_cfg, spec)
    assert [i["name"] for i in whole_infos] == ["cmu_01_03", "cmu_01_03@mirrored", "humanoid3d_walk",
                                                "humanoid3d_walk@mirrored"]  # fmt: skip
    # the walk is on the floor throughout: whole, and the same frames either way
    walk = [k for k, i in enumerate(infos) if i["name"].startswith("humanoid3d_walk")]
    assert [infos[k]["name"] for k in walk] == ["humanoid3d_walk", "humanoid3d_walk@mirrored"]
    np.testing.assert_array_equal(clips[walk[0]][0], whole[2][0])
    # CMU 01_03 climbs and hangs on a playground structure: cut into segments, named by their
    # frames; each segment is the clip's frames, mirrored copies beside them
    segs = [i for i in infos if i["name"].startswith("cmu_01_03") and not i["mirrored"]]
    assert len(segs) >= 2 and all(i["name"] == f"cmu_01_03[{a}:{b}]" for i in segs for a, b in [i["segment"]])
    n = len(whole[0][0])
    full = reflib.build_reference(spec, [whole[0]])
    low = reflib.lowest_support(spec, full.body_pos, full.body_rot)
    bad = reflib.unsupported_runs(low, cfg.data.support_height_m, 21)
    assert 0.2 < bad.mean() < 0.6, bad.mean()  # measured: 38 % of the take hangs or stands on the structure
    kept = np.zeros(n, bool)
    for i in segs:
        a, b = i["segment"]
        assert b - a >= cfg.data.min_segment_frames
        k = infos.index(i)
        np.testing.assert_array_equal(clips[k][0], whole[0][0][a:b])
        assert infos[k + 1]["name"] == i["name"] + "@mirrored" and len(clips[k + 1][0]) == b - a
        kept[a:b] = True
    margin = int(round(cfg.data.unsupported_margin_s * cfg.env.control_hz))
    for t in np.flatnonzero(kept):  # no kept frame within the margin of an unsupported one
        assert not bad[max(0, t - margin) : t + margin + 1].any(), t
    assert kept.mean() > 0.3


def test_retime_clip_plays_the_motion_faster_or_slower():
    from scipy.spatial.transform import Rotation

    t = np.arange(31, dtype=np.float64)
    root = np.stack([0.1 * t, np.zeros_like(t), np.full_like(t, 0.9)], -1)  # 3 m/s at 30 fps
    yaw = Rotation.from_euler("z", 0.05 * t[:, None]).as_matrix()  # 1.5 rad/s about z
    rm = np.broadcast_to(yaw[:, None], (31, 24, 3, 3)).copy()
    same = reflib.retime_clip(root, rm, 1.0)
    np.testing.assert_array_equal(same[0], root.astype(np.float32))
    fast_root, fast_rm = reflib.retime_clip(root, rm, 1.25)
    # 30 input steps at 1.25 per output step: 24 steps, 25 frames; the last frame is the input's last
    assert fast_root.shape == (25, 3) and fast_rm.shape == (25, 24, 3, 3)
    np.testing.assert_allclose(np.diff(fast_root[:, 0]), 0.125, atol=1e-5)  # 1.25 x the speed
    np.testing.assert_allclose(fast_root[-1], root[-1], atol=1e-5)
    ang = Rotation.from_matrix(fast_rm[:, 7].astype(np.float64)).as_euler("xyz")[:, 2]
    np.testing.assert_allclose(np.diff(ang), 0.0625, atol=1e-5)  # slerp keeps the rate, times 1.25
    slow_root, _ = reflib.retime_clip(root, rm, 0.8)
    assert slow_root.shape == (38, 3)  # 30 / 0.8 = 37.5 steps: 37 steps, 38 frames, none past the end
    np.testing.assert_allclose(np.diff(slow_root[:, 0]), 0.08, atol=1e-5)
    assert slow_root[-1, 0] <= root[-1, 0] + 1e-6
    with pytest.raises(ValueError, match="speed"):
        reflib.retime_clip(root, rm, 0.0)


def test_training_speeds_add_retimed_copies_of_every_clip(standing_env):
    from mjxmocap.physics import train

    cfg = train.default_config().copy_and_resolve_references()
    cfg.data.include = ("humanoid3d_walk",)
    spec = standing_env.spec
    base, base_infos = train.load_clips(cfg, spec)
    cfg.data.speeds = (0.8, 1.0, 1.25)
    clips, infos = train.load_clips(cfg, spec)
    assert [i["name"] for i in infos] == [
        "humanoid3d_walk@x0.8", "humanoid3d_walk", "humanoid3d_walk@x1.25",
        "humanoid3d_walk@mirrored@x0.8", "humanoid3d_walk@mirrored", "humanoid3d_walk@mirrored@x1.25"]  # fmt: skip
    n = len(base[0][0])
    np.testing.assert_array_equal(clips[1][0], base[0][0])  # speed 1 is the clip itself
    assert len(clips[0][0]) == int(np.floor((n - 1) / 0.8 + 1e-6)) + 1
    assert len(clips[2][0]) == int(np.floor((n - 1) / 1.25 + 1e-6)) + 1
    # the same path, covered in fewer frames: 1.25 x the distance per frame
    step = lambda r: np.linalg.norm(np.diff(r[:, :2], axis=0), axis=-1).sum() / (len(r) - 1)  # noqa: E731
    assert step(clips[2][0]) == pytest.approx(1.25 * step(base[0][0]), rel=0.05)
    assert infos[2]["speed"] == 1.25 and "speed" not in infos[1]
    cfg.data.speeds = (1.0, -1.0)
    with pytest.raises(ValueError, match="speeds"):
        train.load_clips(cfg, spec)


def test_noise_is_deterministic_and_scaled():
    cfg = noise_lib.default_noise_config().copy_and_resolve_references()
    cfg.clean_prob = 0.0
    cfg.outlier_prob = 0.0
    adr = np.arange(7, 76)
    q = jnp.zeros(76).at[3].set(1.0)
    key = jax.random.PRNGKey(3)
    params = noise_lib.episode_params(cfg, key)
    f = jax.jit(lambda fr: noise_lib.corrupt_qpos(cfg, key, params, q, fr, adr, 30.0))
    a, b = f(jnp.int32(5)), f(jnp.int32(5))
    np.testing.assert_array_equal(a, b)
    jit = np.stack([np.asarray(f(jnp.int32(i)))[7:] for i in range(200)])
    assert abs(jit.std() - cfg.joint_sigma) < 0.2 * cfg.joint_sigma
    z = np.stack([np.asarray(f(jnp.int32(i)))[2] for i in range(200)])
    assert np.max(np.abs(z)) <= 2 * cfg.height_drift_m + 5 * cfg.root_pos_sigma
    # A clean episode leaves the reference untouched.
    cfg.clean_prob = 1.0
    p_clean = noise_lib.episode_params(cfg, key)
    np.testing.assert_allclose(noise_lib.corrupt_qpos(cfg, key, p_clean, q, jnp.int32(4), adr, 30.0), q, atol=1e-7)
    # The placeholder the tracker and the observation sizing use has the same layout and is clean.
    assert params.shape == noise_lib.clean_params().shape == (noise_lib.NUM_EPISODE_PARAMS,)
    np.testing.assert_allclose(
        noise_lib.corrupt_qpos(cfg, key, noise_lib.clean_params(), q, jnp.int32(4), adr, 30.0), q, atol=1e-7)


def test_pose_drift_is_slow_bounded_and_off_by_default():
    cfg = noise_lib.default_noise_config().copy_and_resolve_references()
    assert cfg.pose_drift_rad == 0.0  # every shipped policy trained without it
    cfg.clean_prob, cfg.outlier_prob, cfg.joint_sigma = 0.0, 0.0, 0.0
    cfg.root_pos_sigma, cfg.root_rot_sigma, cfg.height_drift_m, cfg.slide_m = 0.0, 0.0, 0.0, 0.0
    adr = np.arange(7, 76)
    q = jnp.zeros(76).at[3].set(1.0)
    key = jax.random.PRNGKey(5)
    params = noise_lib.episode_params(cfg, key)
    off = jax.jit(lambda fr: noise_lib.corrupt_qpos(cfg, key, params, q, fr, adr, 30.0))
    np.testing.assert_allclose(off(jnp.int32(7)), q, atol=1e-7)  # off: nothing moves
    cfg.pose_drift_rad = 0.2
    on = jax.jit(lambda fr: noise_lib.corrupt_qpos(cfg, key, params, q, fr, adr, 30.0))
    d = np.stack([np.asarray(on(jnp.int32(i)))[7:] for i in range(300)])  # 10 s, every hinge
    assert np.abs(d).max() <= 0.2 + 1e-6 and np.abs(d).max() > 0.1
    # slow: a frame moves a hinge by at most 2 pi f a / 30 (f <= 0.6 Hz), unlike the jitter
    lo, hi = cfg.pose_drift_hz
    assert np.abs(np.diff(d, axis=0)).max() <= 2 * np.pi * hi * 0.2 / 30 + 1e-6
    c5 = (d[:-5] * d[5:]).sum() / np.sqrt((d[:-5] ** 2).sum() * (d[5:] ** 2).sum())
    assert c5 > np.cos(2 * np.pi * hi * 5 / 30) - 0.05  # lasts: each hinge's cos(2 pi f 5 / 30) is above this
    # each hinge its own curve, the same for the same episode key, another for another
    assert np.corrcoef(d[:, 0], d[:, 1])[0, 1] < 0.95
    np.testing.assert_array_equal(on(jnp.int32(11)), on(jnp.int32(11)))
    p2 = noise_lib.episode_params(cfg, jax.random.PRNGKey(6))
    other = noise_lib.corrupt_qpos(cfg, jax.random.PRNGKey(6), p2, q, jnp.int32(11), adr, 30.0)
    assert not np.allclose(other, on(jnp.int32(11)))
    # a clean episode stays clean
    np.testing.assert_allclose(
        noise_lib.corrupt_qpos(cfg, key, noise_lib.clean_params(), q, jnp.int32(4), adr, 30.0), q, atol=1e-7)


@pytest.fixture(scope="module")
def standing_env():
    cfg = envlib.default_config().copy_and_resolve_references()
    cfg.noise.enabled = False
    cfg.init_hinge_noise = 0.0
    spec = hu.build(cfg.humanoid)
    ref = reflib.build_reference(spec, [reflib.standing_clip(150)])
    return envlib.TrackingEnv(ref, cfg, spec)


def test_env_jit_shapes_no_nan_no_retrace_and_pd_stands(standing_env):
    env = standing_env
    traces = []

    def step(s, a):
        traces.append(1)
        return env.step(s, a)

    reset, step = jax.jit(env.reset), jax.jit(step)
    s = reset(jax.random.PRNGKey(0))
    s = s.replace(info={**s.info, "frame": jnp.int32(0)})  # start of the 150-frame clip
    assert s.obs.shape == (env.observation_size,)
    assert env.action_size == hu.NUM_HINGES
    z0 = float(s.pipeline_state.qpos[2])
    zero = jnp.zeros(env.action_size)
    for _ in range(90):  # 3 s at 30 Hz with zero residual: PD holds the pose
        s = step(s, zero)
        assert float(s.done) == 0.0
    for _ in range(80):  # the clip ends at frame 149: done without a fall
        s = step(s, zero)
        if float(s.done):
            break
    assert int(s.info["frame"]) == 149 and float(s.metrics["max_err"]) < 0.1
    assert len(traces) == 1, "second call of the jitted step traced again"
    assert set(s.metrics) == set(envlib.METRIC_KEYS)  # the capture tracker builds States with these keys
    assert np.all(np.isfinite(np.asarray(s.obs)))
    assert abs(float(s.pipeline_state.qpos[2]) - z0) < 0.03
    assert float(s.metrics["max_err"]) < 0.1
    assert float(s.reward) > 0.7 * (0.5 + 0.3 + 0.1 + 0.1)
    # PD stance: feet stay put and rest in the floor's soft contact, not in it.
    assert float(s.metrics["slide"]) < 1e-3 and float(s.metrics["sink"]) == 0.0


def test_weighted_resets_start_in_clips_by_weight_times_length(standing_env):
    env = standing_env
    ref = reflib.build_reference(env.spec, [reflib.standing_clip(n) for n in (30, 60, 90)])
    # equal weights: a frame's chance, like the uniform reset; zero weight: never
    np.testing.assert_allclose(np.exp(envlib.reset_logits(ref, [1.0, 1.0, 1.0])), [1 / 6, 2 / 6, 3 / 6], rtol=1e-6)
    np.testing.assert_allclose(np.exp(envlib.reset_logits(ref, [3.0, 0.0, 1.0])), [0.5, 0.0, 0.5], rtol=1e-6)
    for bad in ([1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 0.0, 0.0], [1.0, np.nan, 1.0]):
        with pytest.raises(ValueError, match="clip_weights"):
            envlib.reset_logits(ref, bad)
    cfg = env.cfg.copy_and_resolve_references()
    cfg.physics = "mujoco_c"  # the cheaper compile; the reset does not step
    weighted = envlib.TrackingEnv(ref, cfg, env.spec, clip_weights=[3.0, 0.0, 1.0])
    reset = jax.jit(jax.vmap(weighted.reset))
    s = reset(jax.random.split(jax.random.PRNGKey(0), 400))
    clip, frame = np.asarray(s.info["clip"]), np.asarray(s.info["frame"])
    assert set(clip.tolist()) == {0, 2} and 0.4 < (clip == 0).mean() < 0.6
    starts, lens = np.asarray(ref.clip_start)[clip], np.asarray(ref.clip_len)[clip]
    assert np.all(frame >= starts) and np.all(frame <= starts + lens - 3)  # inside its clip, 2 transitions left
    assert np.asarray(ref.clip_of_frame)[frame].tolist() == clip.tolist()


def test_frame_weighted_resets_start_where_the_weights_are(standing_env):
    env = standing_env
    ref = reflib.build_reference(env.spec, [reflib.standing_clip(n) for n in (30, 60)])
    fw = np.zeros(90)
    fw[40:50] = 1.0  # clip 1, its frames 10-19
    fw[5] = 3.0  # clip 0, frame 5
    p = envlib.reset_frame_probs(ref, fw)
    np.testing.assert_allclose([p[5], p[40:50].sum()], [3 / 13, 10 / 13])
    np.testing.assert_allclose(envlib.reset_frame_probs(ref, fw, [0.0, 1.0])[40:50].sum(), 1.0)  # times clip weights
    for bad in (np.ones(89), -fw, np.zeros(90)):
        with pytest.raises(ValueError, match="frame_weights"):
            envlib.reset_frame_probs(ref, bad)
    cfg = env.cfg.copy_and_resolve_references()
    cfg.physics = "mujoco_c"  # the cheaper compile; the reset does not step
    weighted = envlib.TrackingEnv(ref, cfg, env.spec, frame_weights=fw)
    s = jax.jit(jax.vmap(weighted.reset))(jax.random.split(jax.random.PRNGKey(0), 400))
    frame, clip = np.asarray(s.info["frame"]), np.asarray(s.info["clip"])
    assert set(frame.tolist()) <= {5, *range(40, 50)} and 0.15 < (frame == 5).mean() < 0.32
    assert np.asarray(ref.clip_of_frame)[frame].tolist() == clip.tolist()


def test_extra_lookahead_frames_append_the_blocks_of_those_frames(standing_env):
    env = standing_env
    root, rm = reflib.standing_clip(40)
    root = np.array(root, np.float32)
    root[:, 0] += np.arange(40) * 0.03  # glides along x: each future frame is another
    ref = reflib.build_reference(env.spec, [(root, rm)])
    cfg = env.cfg.copy_and_resolve_references()
    cfg.physics = "mujoco_c"
    two = envlib.TrackingEnv(ref, cfg, env.spec)
    cfg5 = cfg.copy_and_resolve_references()
    cfg5.ref_lookahead = 5
    five = envlib.TrackingEnv(ref, cfg5, env.spec)
    cfgx = cfg.copy_and_resolve_references()
    cfgx.ref_lookahead_extra = (5,)
    extra = envlib.TrackingEnv(ref, cfgx, env.spec)
    block = (five.observation_size - two.observation_size) // 3
    assert extra.observation_size == two.observation_size + block and envlib.lookahead_offsets(cfgx) == (1, 2, 5)
    data = two.data_at(ref.qpos[3], ref.qvel[3])
    info = {"frame": jnp.int32(3), "clip": jnp.int32(0), "noise_key": jax.random.PRNGKey(0),
            "noise_params": noise_lib.clean_params()}  # fmt: skip
    o2, o5, ox = (np.asarray(e._observe(data, info)) for e in (two, five, extra))
    np.testing.assert_array_equal(ox[: o2.size], o2)
    np.testing.assert_allclose(ox[o2.size :], o5[-block:], atol=1e-6)  # the t+5 block
    assert not np.allclose(o5[-block:], o5[-2 * block : -block])  # t+5 is not t+4
    for bad in ((2,), (6, 4), (3.5,)):
        cfgb = cfg.copy_and_resolve_references()
        cfgb.ref_lookahead_extra = bad
        with pytest.raises(ValueError, match="ref_lookahead_extra"):
            envlib.TrackingEnv(ref, cfgb, env.spec)


def test_layout_reference_has_a_real_references_layout(standing_env):
    # the capture's tracker sizes its env on layout_reference and swaps in its own reference
    env = standing_env
    lay = reflib.layout_reference(env.spec, 4, env.cfg.control_hz)
    for name in ("qpos", "qvel", "body_pos", "body_rot", "body_vel", "body_angvel", "clip_of_frame"):
        a, b = getattr(lay, name), getattr(env.ref, name)
        assert a.shape == (4, *b.shape[1:]) and a.dtype == b.dtype, name
    assert lay.clip_start.dtype == env.ref.clip_start.dtype and int(lay.clip_len[0]) == 4
    assert lay.fps == env.ref.fps
    assert envlib.TrackingEnv(lay, env.cfg, env.spec).observation_size == env.observation_size


def test_reset_state_equals_mujoco_forward(standing_env):
    """data_at (skeleton FK, no mjx.forward) gives the body poses and the
    observation that MuJoCo's mj_forward gives, on a bent, turned, moving pose.
    (That a data_at state steps right: the PD-standing test starts from one.)"""
    import mujoco

    env = standing_env
    rng = np.random.default_rng(1)
    q = env.ref.qpos[3].at[env._hinge_q].add(jnp.asarray(rng.normal(0, 0.3, env._hinge_q.shape), jnp.float32))
    q = q.at[3:7].set(jnp.asarray([0.9, 0.1, -0.2, 0.35]) / np.linalg.norm([0.9, 0.1, -0.2, 0.35]))
    qv = jnp.asarray(rng.normal(0, 0.5, env.spec.model.nv), jnp.float32)
    ours = jax.jit(env.data_at)(q, qv)
    m = env.spec.model
    md = mujoco.MjData(m)
    md.qpos[:], md.qvel[:] = np.asarray(q), np.asarray(qv)
    mujoco.mj_forward(m, md)
    b = env._body
    np.testing.assert_allclose(ours.xpos[b], md.xpos[b], atol=2e-5)
    np.testing.assert_allclose(np.asarray(ours.xmat[b]).reshape(-1, 9), md.xmat[b], atol=2e-5)
    xmat = jnp.asarray(md.xmat.reshape(-1, 3, 3), jnp.float32)
    full = ours.replace(xpos=jnp.asarray(md.xpos, jnp.float32), xmat=xmat)
    info = env.reset(jax.random.PRNGKey(0)).info
    observe = jax.jit(env._observe)
    np.testing.assert_allclose(observe(ours, info), observe(full, info), atol=1e-4)


def _elbow_swing_env(feedforward):
    """A standing clip whose elbows bend and straighten once a second (0 -> 1.2 rad), MuJoCo C."""
    from mjxmocap.body import rotations as rot
    from mjxmocap.body import skeleton as sk

    root, rm = reflib.standing_clip(60)
    t = np.arange(60) / 30.0
    bend = 0.6 * (1 - np.cos(2 * np.pi * t))  # peak speed 3.8 rad/s
    for name, sign in (("l_elbow", -1.0), ("r_elbow", 1.0)):  # elbow z < 0 bends the left one
        aa = np.zeros((60, 3), np.float32)
        aa[:, 2] = sign * bend
        rm[:, sk.JOINT_ID[name]] = np.asarray(rot.axis_angle_to_matrix(jnp.asarray(aa)))
    cfg = envlib.default_config().copy_and_resolve_references()
    cfg.noise.enabled = False
    cfg.init_hinge_noise = 0.0
    cfg.physics, cfg.c_threads = "mujoco_c", 1
    cfg.velocity_feedforward = feedforward
    spec = hu.build(cfg.humanoid)
    ref = reflib.build_reference(spec, [(root.astype(np.float32), rm.astype(np.float32))])
    return envlib.TrackingEnv(ref, cfg, spec)


def test_velocity_feedforward_lets_the_servos_keep_up_with_a_moving_reference():
    """Zero residual on swinging elbows: with feed-forward the hinges lag the reference less, and the
    PD target is the reference plus kv / kp times its central-difference velocity."""
    errs = {}
    for ff in (0.0, 1.0):
        env = _elbow_swing_env(ff)
        reset, step = jax.jit(env.reset), jax.jit(env.step)
        s = reset(jax.random.PRNGKey(0))
        s = s.replace(info={**s.info, "frame": jnp.int32(0)})
        hinge = np.asarray(env._hinge_q)
        ref_q = np.asarray(env.ref.qpos)
        e = []
        for _ in range(45):
            s = step(s, jnp.zeros(env.action_size))
            f = int(s.info["frame"])
            e.append(np.abs(np.asarray(s.pipeline_state.qpos)[hinge] - ref_q[f, hinge]).max())
        errs[ff] = float(np.sqrt(np.mean(np.square(e))))
        if ff:
            # the target of the last step (frame f): reference + kv/kp x central velocity, clipped to the ranges
            qdot = (ref_q[f + 1, hinge] - ref_q[f - 1, hinge]) * env.ref.fps / 2
            want = np.clip(ref_q[f, hinge] + np.asarray(env._lead) * qdot, np.asarray(env._lo), np.asarray(env._hi))
            got = np.asarray(s.pipeline_state.ctrl)[np.asarray(env._act_of_hinge)]
            np.testing.assert_allclose(got, want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(env._lead), 0.1, rtol=1e-6)  # kd / kp = 0.1 s on every joint
    assert errs[1.0] < 0.6 * errs[0.0], errs


def test_push_kicks_are_random_bounded_deterministic_and_off_by_default():
    from mjxmocap.physics import train as trainlib

    push = trainlib.default_config().push.copy_and_resolve_references()
    assert push.prob == 0.0  # every shipped policy trained without pushes
    assert "push" not in envlib.default_config()  # the env (evaluation, capture) has none
    key = jax.random.PRNGKey(3)
    frames = jnp.arange(2000)

    def kick(f):  # traced anew for each call: the config's values are static
        return np.asarray(jax.jit(jax.vmap(lambda fr: trainlib.push_kick(push, key, fr)))(f))

    np.testing.assert_array_equal(kick(frames), 0.0)  # prob 0: nothing
    push.prob = 0.25
    k = kick(frames)
    speed = np.linalg.norm(k, axis=1)
    hit = speed > 0
    assert 0.2 < hit.mean() < 0.3
    assert speed[hit].min() >= push.speed_min - 1e-6 and speed[hit].max() <= push.speed_max + 1e-6
    assert abs(k[hit, 0].mean()) < 0.05 and abs(k[hit, 1].mean()) < 0.05  # no direction preferred
    np.testing.assert_array_equal(k, kick(frames))  # a pure function of (key, frame)
    other = np.asarray(jax.vmap(lambda f: trainlib.push_kick(push, jax.random.PRNGKey(4), f))(frames))
    assert not np.array_equal(other > 0, k > 0)


@pytest.mark.parametrize("prob,lo,hi", [(1.5, 0.2, 0.6), (-0.1, 0.2, 0.6), (0.1, 0.6, 0.2), (0.1, -0.2, 0.6)])
def test_push_config_out_of_range_is_refused(prob, lo, hi):
    from mjxmocap.physics import train as trainlib

    cfg = trainlib.default_config()
    cfg.push.prob, cfg.push.speed_min, cfg.push.speed_max = prob, lo, hi
    with pytest.raises(ValueError, match="push"):
        trainlib.check_push(cfg.push)
    with pytest.raises(ValueError, match="push"):  # before any clip is loaded or env built
        trainlib.train(cfg, "/nonexistent/never-written")
    with pytest.raises(ValueError, match="push"):
        trainlib.PushWrapper(None, cfg.push)
    cfg.push.prob, cfg.push.speed_min, cfg.push.speed_max = 0.1, 0.3, 0.3  # a fixed speed is fine
    trainlib.check_push(cfg.push)


def test_push_wrapper_shoves_the_root_before_the_step(standing_env):
    from mjxmocap.physics import train as trainlib

    push = trainlib.default_config().push.copy_and_resolve_references()
    push.prob, push.speed_min, push.speed_max = 1.0, 0.4, 0.4  # a 0.4 m/s shove every step

    class Seen(brax_base.Env):  # records the state the wrapped env is stepped from
        observation_size, action_size, backend = 1, 1, "none"

        def reset(self, rng):
            raise NotImplementedError

        def step(self, state, action):
            return state.replace(obs=state.pipeline_state.qvel)

    qvel = jnp.arange(6.0)
    key = jax.random.PRNGKey(2)
    st = brax_base.State(standing_env.data_at(standing_env.ref.qpos[0], jnp.zeros(75)).replace(
        qvel=jnp.zeros(75).at[:6].set(qvel)), jnp.zeros(1), 0.0, 0.0, {},
        {"noise_key": key, "frame": jnp.int32(5)})  # fmt: skip
    seen = trainlib.PushWrapper(Seen(), push).step(st, jnp.zeros(1)).obs
    kick = trainlib.push_kick(push, key, jnp.int32(5))
    np.testing.assert_allclose(seen[:2], qvel[:2] + kick, atol=1e-6)  # horizontal root velocity only
    np.testing.assert_array_equal(seen[2:6], qvel[2:6])
    assert abs(float(jnp.linalg.norm(kick)) - 0.4) < 1e-5

    # in the tracking env (MuJoCo C: the cheaper compile), the standing body is shoved off its reference
    cfg = standing_env.cfg.copy_and_resolve_references()
    cfg.physics = "mujoco_c"
    env = envlib.TrackingEnv(standing_env.ref, cfg, standing_env.spec)
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    s = s.replace(info={**s.info, "frame": jnp.int32(0)})
    xy0 = np.asarray(s.pipeline_state.qpos[:2])
    step = jax.jit(trainlib.PushWrapper(env, push).step)
    for _ in range(10):
        s = step(s, jnp.zeros(env.action_size))
    assert np.linalg.norm(np.asarray(s.pipeline_state.qpos[:2]) - xy0) > 0.05  # PD alone holds it within mm
    assert float(s.metrics["mean_err"]) > 0.03
