import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import trimesh
from mujoco import mjx

from mjxmocap.body import hulls as hl
from mjxmocap.body import humanoid as hu
from mjxmocap.body import skeleton as sk

# Synthetic body: one capsule per bone (joint -> child, or a short stub for a
# leaf), skinned one-hot to the bone's parent joint.
RADIUS = {
    "pelvis": 0.07, "spine1": 0.08, "spine2": 0.08, "spine3": 0.08, "neck": 0.045, "head": 0.08,
    "l_collar": 0.04, "l_shoulder": 0.04, "l_elbow": 0.035, "l_wrist": 0.03, "l_hand": 0.025,
    "l_hip": 0.06, "l_knee": 0.045, "l_ankle": 0.025, "l_foot": 0.02,
}  # fmt: skip
LEAF_STUB = {"head": (0.0, 0.0, 0.15), "l_foot": (0.08, 0.0, 0.0), "l_hand": (0.0, 0.08, 0.0)}
MAX_VERTICES = 24
# Capsule vertices lie on the capsule surface, so hull vertices are within
# radius of the bone segment up to float rounding.
DIST_TOL = 1e-6


def _left(name):
    return "l_" + name[2:] if name.startswith("r_") else name


def _segments(rest):
    """Per joint, the bone segments [(a, b)] (world frame) it owns."""
    segs = []
    for j, name in enumerate(sk.JOINT_NAMES):
        kids = sk.children(j)
        if kids:
            segs.append([(rest[j], rest[c]) for c in kids])
        else:
            stub = np.array(LEAF_STUB[_left(name)]) * ([1, -1, 1] if name.startswith("r_") else 1)
            segs.append([(rest[j], rest[j] + stub)])
    return segs


def _capsule(a, b, radius, count=(12, 12)):
    d = b - a
    cap = trimesh.creation.capsule(height=float(np.linalg.norm(d)), radius=radius, count=list(count))
    tf = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], d / np.linalg.norm(d))
    tf[:3, 3] = (a + b) / 2
    return cap.apply_transform(tf)


def synthetic_body(shape=sk.DEFAULT_SHAPE):
    """(vertices [V, 3], faces [F, 3], weights [V, 24], rest joints [24, 3], segments)."""
    rest = sk.rest_positions(shape)
    segs = _segments(rest)
    meshes, owner = [], []
    for j, name in enumerate(sk.JOINT_NAMES):
        for a, b in segs[j]:
            m = _capsule(a, b, RADIUS[_left(name)])
            meshes.append(m)
            owner.append(np.full(len(m.vertices), j))
    mesh = trimesh.util.concatenate(meshes)
    owner = np.concatenate(owner)
    weights = np.eye(sk.NUM_JOINTS)[owner]
    return np.asarray(mesh.vertices), np.asarray(mesh.faces), weights, rest, segs


def _dist_to_segments(p, segs):
    """[P] distance of points [P, 3] to the nearest segment."""
    out = np.full(len(p), np.inf)
    for a, b in segs:
        d = b - a
        t = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(p - (a + t[:, None] * d), axis=1))
    return out


@pytest.fixture(scope="module")
def body():
    return synthetic_body()


@pytest.fixture(scope="module")
def hulls(body):
    v, _, w, rest, _ = body
    return hl.part_hulls(v, w, rest, max_vertices=MAX_VERTICES)


@pytest.fixture(scope="module")
def spec(hulls):
    return hu.build(hulls=hulls)


def test_part_hulls_capped_and_on_bones(body, hulls):
    v, _, w, rest, segs = body
    assert len(hulls) == sk.NUM_JOINTS
    # The cap is exercised: a 12 x 12 capsule's hull has 146 vertices.
    assert len(trimesh.convex.convex_hull(v[w[:, sk.JOINT_ID["l_knee"]] > 0]).vertices) > MAX_VERTICES
    for j, name in enumerate(sk.JOINT_NAMES):
        assert len(hulls[j]) == 1, name
        h = hulls[j][0]
        assert 4 <= len(h) <= MAX_VERTICES, (name, len(h))
        # Body frame: relative to the joint, world axes.
        local = [(a - rest[j], b - rest[j]) for a, b in segs[j]]
        assert np.all(_dist_to_segments(h, local) <= RADIUS[_left(name)] + DIST_TOL), name
    # Farthest-point sampling keeps both tips: the shin hull spans the whole
    # capsule along the bone (length + 2 r).
    kn = sk.JOINT_ID["l_knee"]
    a, b = segs[kn][0]
    u = (b - a) / np.linalg.norm(b - a)
    span = np.ptp(hulls[kn][0] @ u)
    np.testing.assert_allclose(span, np.linalg.norm(b - a) + 2 * RADIUS["l_knee"], rtol=1e-6)


def test_degenerate_parts_fall_back_to_empty():
    rng = np.random.default_rng(0)
    tet = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    flat = np.c_[rng.uniform(size=(10, 2)) * 0.1, np.zeros(10)]  # coplanar
    three = rng.uniform(size=(3, 3)) * 0.1
    v = np.concatenate([tet, flat, three])
    owner = np.r_[np.full(4, 1), np.full(10, 2), np.full(3, 3)]
    w = np.eye(sk.NUM_JOINTS)[owner]
    out = hl.part_hulls(v, w, np.zeros((sk.NUM_JOINTS, 3)))
    assert [len(p) for p in out] == [0, 1, 0, 0] + [0] * 20
    np.testing.assert_allclose(np.sort(out[1][0], axis=0), np.sort(tet, axis=0))


def test_part_masks_min_weight():
    # Vertex 0 blends joints 1 and 2 (0.6 / 0.4); vertex 1 is all joint 3.
    w = np.zeros((2, sk.NUM_JOINTS))
    w[0, 1], w[0, 2], w[1, 3] = 0.6, 0.4, 1.0
    m = hl.part_masks(w, 0.5)
    assert m[:, 0].nonzero()[0].tolist() == [1] and m[:, 1].nonzero()[0].tolist() == [3]
    assert hl.part_masks(w, 0.3)[:, 0].nonzero()[0].tolist() == [1, 2]


def test_bad_inputs_raise(body):
    v, f, w, rest, _ = body
    cases = [
        dict(vertices=v[:, :2]),
        dict(weights=w[:-1]),
        dict(weights=w[:, :23]),
        dict(joint_positions=rest[:23]),
        dict(vertices=np.where(np.arange(len(v))[:, None] == 5, np.nan, v)),
        dict(weights=np.where(np.arange(len(v))[:, None] == 5, np.inf, w)),
        dict(method="vhacd"),
        dict(method="coacd"),  # no faces
        dict(max_vertices=3),
        dict(min_weight=0.0),
        dict(faces=f[:, :2]),
        dict(faces=f + len(v)),
    ]
    for kw in cases:
        args = dict(vertices=v, weights=w, joint_positions=rest) | kw
        with pytest.raises(ValueError):
            hl.part_hulls(**args)
    with pytest.raises(ValueError, match="one list per joint"):
        hu.build_xml(hulls=[[]] * 23)
    with pytest.raises(ValueError, match="hull of l_knee"):
        hu.build_xml(hulls=[[np.zeros((3, 3))] if n == "l_knee" else [] for n in sk.JOINT_NAMES])


def test_humanoid_with_hulls_structure(spec, hulls):
    m = spec.model
    meshes = [n for n in sk.JOINT_NAMES if n not in hu.KEEP_PRIMITIVE]
    assert m.nmesh == len(meshes) == 20
    for n in sk.JOINT_NAMES:
        want = mujoco.mjtGeom.mjGEOM_BOX if n in hu.KEEP_PRIMITIVE else mujoco.mjtGeom.mjGEOM_MESH
        assert m.geom_type[m.geom(f"{n}_geom").id] == want, n
    np.testing.assert_allclose(m.body_subtreemass[spec.body_ids[0]], sk.DEFAULT_SHAPE[4], rtol=1e-6)
    # Every body geom has exactly one floor pair; self pairs are the legs'.
    floor = [int(g) for g1, g in zip(m.pair_geom1, m.pair_geom2, strict=True) if g1 == spec.floor_geom]
    assert sorted(floor) == sorted(set(range(m.ngeom)) - {spec.floor_geom})
    assert m.npair == m.ngeom - 1 + len(hu._self_pairs("legs"))
    # At rest, MuJoCo's (re-centred) mesh vertices land on joint + hull.
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for n in meshes:
        g = m.geom(f"{n}_geom").id
        adr, nv = m.mesh_vertadr[m.geom_dataid[g]], m.mesh_vertnum[m.geom_dataid[g]]
        world = d.geom_xpos[g] + m.mesh_vert[adr : adr + nv] @ d.geom_xmat[g].reshape(3, 3).T
        want = d.xpos[m.geom_bodyid[g]] + hulls[sk.JOINT_ID[n]][0]
        gap = np.linalg.norm(world[:, None] - want[None], axis=-1).min(1)
        assert nv == len(want) and gap.max() < 1e-5, (n, gap.max())


def test_hull_humanoid_stands_mujoco_c(spec):
    # Zero PD targets = rest pose; 1 s of standing keeps the pelvis up.
    m = spec.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    z0 = d.qpos[2]
    for _ in range(120):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos)) and z0 - d.qpos[2] < 0.05


# Compiling mjx.step dominates this file: MJX compiles one collision function
# per distinct mesh and pair type. Measured on 2 shared CPU cores (load ~8):
# compile + first step 76 s with self_collision="none" vs 118 s with "legs"
# (mesh-mesh and box-mesh pairs), 61-74 s for the primitive humanoid. So this
# smoke test drops the self pairs; MuJoCo C runs them in the standing test.
@pytest.mark.slow
def test_hull_humanoid_mjx_step(hulls):
    # Root lowered 5 cm: the shin hull's bottom tip (0.081 - 0.045 m above
    # the floor at rest) sinks to -0.0134 m. MJX's plane-vs-hull depth must
    # match MuJoCo C's.
    c = hu.default_config().copy_and_resolve_references()
    c.self_collision = "none"
    spec = hu.build(c, hulls=hulls)
    m = spec.model
    d = mujoco.MjData(m)
    d.qpos[2] -= 0.05
    mujoco.mj_forward(m, d)
    mx = mjx.put_model(m)
    dx = mjx.make_data(mx).replace(qpos=jnp.asarray(d.qpos, jnp.float32))
    dx = jax.jit(mjx.step)(mx, dx)
    assert np.all(np.isfinite(np.asarray(dx.qpos))) and np.all(np.isfinite(np.asarray(dx.qvel)))
    shin = m.geom("l_knee_geom").id
    c_dist = min(d.contact[i].dist for i in range(d.ncon) if tuple(d.contact[i].geom) == (spec.floor_geom, shin))
    con = dx._impl.contact
    on = np.all(np.asarray(con.geom) == (spec.floor_geom, shin), axis=1)
    assert c_dist < -0.01
    np.testing.assert_allclose(np.asarray(con.dist)[on].min(), c_dist, atol=1e-5)


def test_coacd_one_part():
    # An L-shaped shin + foot (two capsules) for one joint: coacd splits it
    # into at most max_parts capped convex pieces near the bones.
    a, b, c = np.array([0.0, 0, 0.5]), np.array([0.0, 0, 0.1]), np.array([0.25, 0, 0.1])
    mesh = trimesh.util.concatenate([_capsule(a, b, 0.04, (8, 8)), _capsule(b, c, 0.04, (8, 8))])
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    w = np.zeros((len(v), sk.NUM_JOINTS))
    w[:, 4] = 1.0
    joints = np.zeros((sk.NUM_JOINTS, 3))
    joints[4] = a
    # Coarse coacd settings keep this at a few seconds (defaults: ~20 s).
    fast = dict(preprocess_resolution=20, resolution=500, mcts_iterations=50)
    out = hl.part_hulls(v, w, joints, max_vertices=16, method="coacd", faces=f, max_parts=2, coacd_options=fast)
    assert all(len(p) == 0 for j, p in enumerate(out) if j != 4)
    assert 1 <= len(out[4]) <= 2
    for h in out[4]:
        assert 4 <= len(h) <= 16
        # Pieces of a coacd decomposition may bulge slightly past the surface.
        dist = _dist_to_segments(h + a, [(a, b), (b, c)])
        assert np.all(dist <= 0.04 + 0.01), dist.max()
