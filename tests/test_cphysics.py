"""MuJoCo C physics inside jit (physics/cphysics.py) and the env on it."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import rollout

from mjxmocap.body import humanoid as hu
from mjxmocap.physics import cphysics, train
from mjxmocap.physics import env as envlib
from mjxmocap.physics import reference as reflib


@pytest.fixture(scope="module")
def spec():
    return hu.build(hu.default_config())


def _states(m, batch, seed=0):
    rng = np.random.default_rng(seed)
    q = np.tile(m.qpos0, (batch, 1)).astype(np.float32)
    q[:, 2] = 0.95
    q[:, 7:] += rng.normal(0, 0.1, (batch, m.nq - 7))
    v = rng.normal(0, 0.5, (batch, m.nv)).astype(np.float32)
    u = rng.normal(0, 0.3, (batch, m.nu)).astype(np.float32)
    return q, v, u


def test_stepper_equals_mj_step_under_jit_and_vmap(spec):
    """The callback's batch result equals a plain mj_step loop per env, bit for bit in float32,
    and repeats exactly (no solver state leaks between calls or threads)."""
    m = spec.model
    feet, floor = np.asarray(spec.foot_geom_ids), int(spec.floor_geom)
    step = cphysics.make_stepper(m, spec.xml, substeps=4, nthread=2, contact_geoms=feet, floor_geom=floor)
    q, v, u = _states(m, 6)
    q[3:, 2] += 0.3  # half of them in the air: no sole on the floor
    batched = jax.jit(jax.vmap(step))
    a = batched(q, v, u)
    b = batched(q, v, u[::-1].copy())  # other work in between
    c = batched(q, v, u)
    for x, y in zip(a, c, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.allclose(np.asarray(a[0]), np.asarray(b[0]))
    single = jax.jit(step)(q[2], v[2], u[2])
    d = mujoco.MjData(m)
    for i in range(len(q)):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q[i], v[i], u[i]
        for _ in range(4):
            mujoco.mj_step(m, d)
        np.testing.assert_allclose(a[0][i], d.qpos, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(a[1][i], d.qvel, rtol=1e-5, atol=1e-5)
        # MuJoCo's own actuator force of the last substep (what MJX reports)
        np.testing.assert_allclose(a[2][i], d.actuator_force, rtol=1e-5, atol=1e-4)
        # foot contacts: MuJoCo's own contact list of the last substep, per sole box
        pairs = {(int(d.contact.geom1[k]), int(d.contact.geom2[k])) for k in range(d.ncon)}
        want = [(floor, int(g)) in pairs or (int(g), floor) in pairs for g in feet]
        np.testing.assert_array_equal(np.asarray(a[3][i]), want)
        if i == 2:
            for x, y in zip(single, (d.qpos, d.qvel, d.actuator_force, want), strict=True):
                np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-4)
    assert np.abs(d.actuator_force).max() > 10  # the servos were working
    touching = np.asarray(a[3])
    assert touching[:3].any() and not touching[3:].any()  # both cases occurred


def test_unsupported_models_are_refused(spec):
    with pytest.raises(ValueError, match="geom ids"):
        cphysics.with_step_sensors(spec.model, spec.xml, contact_geoms=(4,), floor_geom=spec.model.ngeom)
    with pytest.raises(ValueError, match="XML"):
        cphysics.with_step_sensors(spec.model, "<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="sensors"):
        m = cphysics.with_step_sensors(spec.model, spec.xml)
        cphysics.with_step_sensors(m, spec.xml)


def test_bad_physics_name_is_a_clear_error(spec):
    cfg = envlib.default_config().copy_and_resolve_references()
    cfg.physics = "bullet"
    ref = reflib.build_reference(spec, [reflib.standing_clip(10)])
    with pytest.raises(ValueError, match="physics must be"):
        envlib.TrackingEnv(ref, cfg, spec)


def test_c_env_pd_stands_and_does_not_retrace(spec):
    cfg = envlib.default_config().copy_and_resolve_references()
    cfg.physics, cfg.c_threads = "mujoco_c", 2
    cfg.noise.enabled = False
    cfg.init_hinge_noise = 0.0
    env = envlib.TrackingEnv(reflib.build_reference(spec, [reflib.standing_clip(150)]), cfg, spec)
    traces = []

    def step(s, a):
        traces.append(1)
        return env.step(s, a)

    step = jax.jit(step)
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    s = s.replace(info={**s.info, "frame": jnp.int32(0)})
    z0 = float(s.pipeline_state.qpos[2])
    zero = jnp.zeros(env.action_size)
    for _ in range(90):  # 3 s of PD on the standing pose
        s = step(s, zero)
        assert float(s.done) == 0.0
    assert len(traces) == 1
    assert abs(float(s.pipeline_state.qpos[2]) - z0) < 0.03
    assert float(s.metrics["max_err"]) < 0.1
    assert float(s.reward) > 0.7 * (0.5 + 0.3 + 0.1 + 0.1)
    assert 0 < float(s.metrics["power"]) < 1e4


def test_ppo_runs_on_c_physics_and_checkpoints(tmp_path):
    """Brax PPO over the C env (batched host callback inside its scan): finite metrics, a checkpoint."""
    cfg = train.default_config().copy_and_resolve_references()
    cfg.env.physics, cfg.env.c_threads = "mujoco_c", 2
    cfg.data.include = ("humanoid3d_walk",)
    cfg.data.mirror = False
    cfg.network.policy_hidden = cfg.network.value_hidden = (32,)
    p = cfg.ppo
    p.num_timesteps, p.num_envs, p.batch_size, p.num_minibatches, p.unroll_length = 2048, 16, 16, 4, 8
    p.num_evals, p.run_evals, p.log_training_metrics, p.training_metrics_steps = 2, False, True, 512
    p.episode_length = 30
    _, summary = train.train(cfg, str(tmp_path), log=lambda *a: None)
    rows = [h for h in summary["history"] if "episode/length" in h]
    assert rows and all(np.isfinite(r["episode/sum_reward"]) for r in rows)
    assert all(0 < r["episode/length"] <= 30 for r in rows)
    assert (tmp_path / "policy_latest.msgpack").exists()


# -- the capture's tracker on both engines (capture/track.py) ------------------------------
@pytest.mark.slow
def test_capture_tracker_on_mjx_and_mujoco_c_alike(shipped):
    """The shipped policy tracks two windows of a held-out clip with MJX and with MuJoCo C.

    The first control step (same start, same observation, same action) gives the same state.
    Body positions differ by a few mm from then on: MJX's xpos after a step are those of the
    start of its last substep (MuJoCo computes kinematics before it integrates), the C
    state's are of its final qpos, so the next observations and actions differ, and contact
    grows that. Measured: 3.5-4.9 mm at frame 1, median 12 mm over the windows. Both hold most
    frames, the contact flags agree where a sole is clearly on or off the floor, and a carried
    state starts the next window where the last one left it."""
    from mjxmocap.body import rotations as rot
    from mjxmocap.capture import track as tracklib
    from mjxmocap.motion.bank import MotionBank
    from mjxmocap.vision import features as feat

    models, params = shipped
    spec, W, S = models.spec, models.window, 32
    clip = next(m for m, info in MotionBank.load().clips("heldout", mirror=False) if info["name"] == "cmubvh_131_03")
    off, _ = feat.default_offsets(np.asarray(spec.shape))
    ground = bool(models.policy_cfg.data.ground_feet)
    make = lambda f: reflib.reference_from_motion(  # noqa: E731
        spec, rot.rot6d_to_matrix(jnp.asarray(clip.rot6d[f : f + W])), clip.root_trans[f : f + W], 30.0, off, ground)
    refs = jax.tree.map(lambda a, b: jnp.stack([a, b]), make(0), make(S))
    refs_next = jax.tree.map(lambda a: jnp.stack([a, a]), make(S))
    out = {}
    for physics in ("mjx", "mujoco_c"):
        init_start, track = tracklib.make_tracker(models.policy_cfg, spec, models.obs_size, models.action_size,
                                                  fail_distance=0.2, save_frame=S, physics=physics)  # fmt: skip
        fn = jax.jit(jax.vmap(track, in_axes=(None, 0, 0)))
        tr, nxt = fn(params["policy"], refs, init_start(2))
        # the next window of the clip (frames S ..) from the state window 0 reached at its frame S
        carried = jax.tree.map(lambda a: jnp.stack([a[0], a[0]]), nxt)
        tr2, _ = fn(params["policy"], refs_next, carried)
        out[physics] = jax.tree.map(np.asarray, (tr, nxt, tr2))
    (a, an, a2), (c, cn, c2) = out["mjx"], out["mujoco_c"]
    assert cn[0].qpos.shape == an[0].qpos.shape and cn[1].all() and an[1].all()
    for t in (a, c, a2, c2):
        assert all(np.all(np.isfinite(x)) for x in (t.qpos, t.body_pos, t.sole_height))
        assert t.success.mean() > 0.7, t.success.mean()
    np.testing.assert_allclose(a.qpos[:, :2], c.qpos[:, :2], atol=1e-4)  # the start and the first step
    np.testing.assert_allclose(a.qvel[:, :2], c.qvel[:, :2], atol=1e-3)
    dist = np.linalg.norm(a.body_pos - c.body_pos, axis=-1).mean(-1)  # [2, W] m
    assert dist[:, 0].max() < 1e-5 and dist[:, 1].max() < 0.01  # frame 1: MJX's one-substep lag only
    assert np.median(dist) < 0.03, np.median(dist)
    clear = np.minimum(a.sole_height, c.sole_height) > 0.01  # neither engine has that foot near the floor
    clear |= np.maximum(a.sole_height, c.sole_height) < -0.002  # or both have it pressed in
    assert np.mean((a.contacts != c.contacts)[clear]) < 0.05
    assert 0.05 < c.contacts.mean() < 0.95
    for t, t2, n in ((a, a2, an), (c, c2, cn)):  # the carried start: window 0's state at its frame S
        np.testing.assert_allclose(t2.qpos[:, 0], n[0].qpos[[0, 0]], atol=1e-6)
        np.testing.assert_allclose(t2.body_pos[:, 0], t.body_pos[[0, 0], S], atol=1e-5)


def test_collect_warnings_counts_divergence_silently(tmp_path, monkeypatch, capfd):
    """A diverging state inside the block is counted by kind, from the stepper's worker threads too,
    with nothing on stderr and no MUJOCO_LOG.TXT in the working folder; the handler is restored."""
    xml = '<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
    m = mujoco.MjModel.from_xml_string(xml)
    monkeypatch.chdir(tmp_path)
    before = mujoco.get_mju_user_warning()
    datas = [mujoco.MjData(m) for _ in range(2)]
    state = np.zeros((4, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    state[:, 4] = 1.0  # quaternion w (the state starts with time, then qpos)
    state[:2, 8:14] = 1e30  # two of four diverge
    with cphysics.collect_warnings() as warned:
        with rollout.Rollout(nthread=2) as pool:
            pool.rollout([m] * 4, datas, state, nstep=3)
    assert sum(warned.values()) >= 2
    assert all(k.startswith("Nan, Inf or huge value in") for k in warned)
    assert mujoco.get_mju_user_warning() is before
    assert "unstable" not in capfd.readouterr().err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    line = cphysics.warnings_line(warned)
    assert line.startswith(f"MuJoCo warned {sum(warned.values())} times (") and "qpos0" in line
    assert cphysics.warnings_line(type(warned)()) == ""
