import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjxmocap.body import humanoid as hu
from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk

# Parity tolerance from the issue: 1e-5 m. FK runs in float32 here, whose
# rounding over a 10-link chain is ~1e-6 m.
POS_TOL = 1e-5


@pytest.fixture(scope="module")
def spec():
    return hu.build()


def _random_qpos(spec, n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.zeros((n, spec.model.nq))
    q[:, :3] = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    lo, hi = spec.hinge_range[..., 0], spec.hinge_range[..., 1]
    q[:, spec.hinge_qpos_adr.reshape(-1)] = rng.uniform(lo, hi, size=(n, *lo.shape)).reshape(n, -1)
    return q


def test_model_structure(spec):
    m = spec.model
    assert (m.nq, m.nv, m.nu) == (hu.QPOS_SIZE, hu.QVEL_SIZE, hu.NUM_HINGES)
    np.testing.assert_allclose(m.body_subtreemass[spec.body_ids[0]], sk.DEFAULT_SHAPE[4], rtol=1e-6)
    # Every body geom has a floor pair; all-pairs collision is off.
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    floor_pairs = {int(g) for g1, g in zip(m.pair_geom1, m.pair_geom2, strict=True) if g1 == spec.floor_geom}
    assert floor_pairs == set(range(m.ngeom)) - {spec.floor_geom}
    # Hinge ranges contain zero (the rest pose is reachable).
    assert np.all(spec.hinge_range[..., 0] < 0) and np.all(spec.hinge_range[..., 1] > 0)


def test_rest_pose_feet_on_floor(spec):
    m = spec.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for g in spec.foot_geom_ids:
        bottom = d.geom_xpos[g][2] - m.geom_size[g][2]
        assert abs(bottom) < 2e-3, (m.geom(g).name, bottom)


def test_fk_parity_with_mujoco_c_and_mjx(spec):
    m = spec.model
    qpos = _random_qpos(spec, 8)
    rm, root = hu.pose_from_qpos(spec, jnp.asarray(qpos, jnp.float32))
    pos, gr = kin.forward_kinematics(rm, root, sk.scaled_offsets())
    mx = mjx.put_model(m)
    mjx_kin = jax.jit(jax.vmap(lambda q: mjx.kinematics(mx, mjx.make_data(mx).replace(qpos=q))))
    dx = mjx_kin(jnp.asarray(qpos, jnp.float32))
    d = mujoco.MjData(m)
    for i in range(len(qpos)):
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(pos[i], d.xpos[spec.body_ids], atol=POS_TOL)
        np.testing.assert_allclose(gr[i], d.xmat[spec.body_ids].reshape(-1, 3, 3), atol=1e-5)
        # Every hinge anchor sits at its body origin = our joint position.
        anchors = d.xanchor[[m.jnt_qposadr.tolist().index(a) for a in spec.hinge_qpos_adr[:, 0]]]
        np.testing.assert_allclose(anchors, d.xpos[spec.body_ids[1:]], atol=1e-9)
    np.testing.assert_allclose(np.asarray(dx.xpos)[:, spec.body_ids], pos, atol=POS_TOL)


def test_qpos_round_trip(spec):
    rng = np.random.default_rng(1)
    aa = rng.normal(scale=0.5, size=(6, 24, 3))
    rm = rot.axis_angle_to_matrix(jnp.asarray(aa))
    q = hu.qpos_from_pose(spec, rm, jnp.zeros((6, 3)))
    rm2, _ = hu.pose_from_qpos(spec, q)
    # float32 arcsin near a chart's +-90 deg costs ~1e-5.
    np.testing.assert_allclose(rm2, rm, atol=5e-5)


def test_large_knee_and_hip_flexion_stay_on_their_hinges(spec):
    # Deep squat: knees 130 deg, hips -120 deg about y. With y as the first
    # hinge (EULER_ORDER) the angles land on the y hinges, inside the ranges.
    rm = np.broadcast_to(np.eye(3), (24, 3, 3)).copy()
    for n, a in (("l_knee", 130), ("r_knee", 130), ("l_hip", -120), ("r_hip", -120)):
        rm[sk.JOINT_ID[n]] = np.asarray(rot.euler_to_matrix(jnp.array([0.0, np.deg2rad(a), 0.0]), "xyz"))
    q = np.asarray(hu.qpos_from_pose(spec, jnp.asarray(rm, jnp.float32), jnp.zeros(3)))
    for n, a in (("l_knee", 130), ("l_hip", -120)):
        adr = spec.hinge_qpos_adr[sk.JOINT_ID[n] - 1]
        np.testing.assert_allclose(q[adr], [0.0, np.deg2rad(a), 0.0], atol=1e-4)
    lo, hi = spec.hinge_range[..., 0], spec.hinge_range[..., 1]
    ang = q[spec.hinge_qpos_adr]
    assert np.all((ang >= lo - 1e-6) & (ang <= hi + 1e-6))


def test_pd_holds_rest_pose_mujoco_c(spec):
    # Zero PD targets = rest pose: standing for 2 s keeps the pelvis up.
    m = spec.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    z0 = d.qpos[2]
    for _ in range(int(2 * 120)):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2] - z0) < 0.03 and np.all(np.isfinite(d.qpos))


@pytest.mark.parametrize("mode", ["none", "limbs"])
def test_config_variants_compile(mode):
    c = hu.default_config().copy_and_resolve_references()
    c.self_collision = mode
    c.shape = (1.85, 1.05, 1.1, 1.0, 90.0)
    s = hu.build(c)
    assert s.model.npair == s.model.ngeom - 1 + len(hu._self_pairs(mode))
    c.solver = "cg"
    assert hu.build(c).model.opt.solver == mujoco.mjtSolver.mjSOL_CG
    c.solver = "simplex"
    with pytest.raises(ValueError, match="solver"):
        hu.build(c)
    c.solver = "newton"
    with pytest.raises(ValueError, match="self_collision"):
        c.self_collision = "all"
        hu.build(c)
