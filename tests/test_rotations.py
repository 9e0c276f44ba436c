import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.body import rotations as rot


def _random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return jnp.asarray(q * np.sign(q[:, :1]))


def test_known_values():
    # 90 deg about z maps x -> y: R = [[0,-1,0],[1,0,0],[0,0,1]].
    aa = jnp.array([0.0, 0.0, np.pi / 2])
    r = rot.axis_angle_to_matrix(aa)
    np.testing.assert_allclose(r, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    # Its quaternion is (cos 45, 0, 0, sin 45).
    np.testing.assert_allclose(rot.axis_angle_to_quat(aa), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-6)
    # 6D = first two columns: (0,1,0) and (-1,0,0).
    np.testing.assert_allclose(rot.matrix_to_rot6d(r), [0, 1, 0, -1, 0, 0], atol=1e-6)
    # 180 deg about x: quaternion (0, 1, 0, 0) -> diag(1, -1, -1).
    np.testing.assert_allclose(rot.quat_to_matrix(jnp.array([0.0, 1, 0, 0])), np.diag([1, -1, -1]), atol=1e-6)


def test_round_trips():
    q = _random_quats(64)
    m = rot.quat_to_matrix(q)
    np.testing.assert_allclose(np.asarray(m @ jnp.swapaxes(m, -1, -2)), np.broadcast_to(np.eye(3), m.shape), atol=1e-5)
    np.testing.assert_allclose(rot.matrix_to_quat(m), q, atol=1e-5)
    np.testing.assert_allclose(rot.rot6d_to_matrix(rot.matrix_to_rot6d(m)), m, atol=1e-5)
    np.testing.assert_allclose(rot.axis_angle_to_quat(rot.quat_to_axis_angle(q)), q, atol=1e-5)
    e = rot.matrix_to_euler_xyz(m)
    np.testing.assert_allclose(rot.euler_xyz_to_matrix(e), m, atol=1e-5)


def test_quat_mul_matches_matrix_product():
    a, b = _random_quats(16, 1), _random_quats(16, 2)
    np.testing.assert_allclose(
        rot.quat_to_matrix(rot.quat_mul(a, b)), rot.quat_to_matrix(a) @ rot.quat_to_matrix(b), atol=1e-5
    )
    v = jnp.ones((16, 3))
    np.testing.assert_allclose(rot.quat_rotate(a, v), jnp.einsum("nij,nj->ni", rot.quat_to_matrix(a), v), atol=1e-5)


def test_euler_is_intrinsic_xyz():
    # Rx(a) Ry(b) Rz(c): with only b = 90 deg, x maps to -z.
    r = rot.euler_xyz_to_matrix(jnp.array([0.0, np.pi / 2, 0.0]))
    np.testing.assert_allclose(r @ jnp.array([1.0, 0, 0]), [0, 0, -1], atol=1e-6)


def test_6d_gram_schmidt_orthonormalises():
    d6 = jnp.array([2.0, 0.0, 0.0, 1.0, 3.0, 0.0])  # columns not unit, not orthogonal
    np.testing.assert_allclose(rot.rot6d_to_matrix(d6), np.eye(3), atol=1e-6)


@pytest.mark.parametrize(
    "fn,x",
    [
        (rot.axis_angle_to_quat, jnp.zeros(3)),  # the small-angle branch
        (rot.quat_to_axis_angle, jnp.array([1.0, 0, 0, 0])),
        (rot.matrix_to_quat, jnp.eye(3)),
        (rot.rot6d_to_matrix, jnp.array([1.0, 0, 0, 0, 1, 0])),
    ],
)
def test_gradients_finite_at_identity(fn, x):
    g = jax.grad(lambda v: jnp.sum(fn(v) ** 2))(x)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("order", ["xyz", "yxz", "zxy", "xzy", "yzx", "zyx"])
def test_euler_orders_compose_and_invert(order):
    e = jnp.array([0.7, -0.4, 1.9])
    axes = {"x": rot._rx, "y": rot._ry, "z": rot._rz}
    expect = axes[order[0]](e[0]) @ axes[order[1]](e[1]) @ axes[order[2]](e[2])
    np.testing.assert_allclose(rot.euler_to_matrix(e, order), expect, atol=1e-6)
    np.testing.assert_allclose(rot.matrix_to_euler(expect, order), e, atol=1e-5)
    with pytest.raises(ValueError):
        rot.euler_to_matrix(e, "xxy")


def test_knee_flexion_beyond_90_degrees_stays_on_its_axis():
    # 120 deg about y with order yxz is the first angle: no chart flip.
    r = rot._ry(jnp.array(np.deg2rad(120.0)))
    np.testing.assert_allclose(rot.matrix_to_euler(r, "yxz"), [np.deg2rad(120.0), 0, 0], atol=1e-5)
