"""Rotation conversions in JAX: 6D <-> matrix <-> quaternion <-> axis-angle.

Conventions (used throughout the package):
- Rotation matrices act on column vectors: ``v_world = R @ v_local``.
- Quaternions are ``(w, x, y, z)``, scalar first, as in MuJoCo.
- The 6D representation (Zhou et al. 2019) is the first two *columns* of the
  matrix, concatenated: ``[R[:, 0], R[:, 1]]`` -> shape ``[..., 6]``.
- Euler "xyz" means intrinsic rotations about x, then the new y, then the new
  z: ``R = Rx(a) @ Ry(b) @ Rz(c)``. This is what three hinges with axes x, y, z
  listed in that order inside one MuJoCo body produce.

All functions broadcast over leading dimensions and are differentiable; the
ones with a branch (matrix -> quaternion) use ``jnp.where`` so gradients exist
everywhere except on the measure-zero branch switches.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_EPS = 1e-8


def _normalize(v: jax.Array, axis: int = -1) -> jax.Array:
    return v / jnp.sqrt(jnp.sum(v * v, axis=axis, keepdims=True) + _EPS**2)


def rot6d_to_matrix(d6: jax.Array) -> jax.Array:
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt on the two columns."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = _normalize(a1)
    b2 = _normalize(a2 - jnp.sum(b1 * a2, axis=-1, keepdims=True) * b1)
    b3 = jnp.cross(b1, b2)
    return jnp.stack([b1, b2, b3], axis=-1)


def matrix_to_rot6d(mat: jax.Array) -> jax.Array:
    """[..., 3, 3] -> [..., 6] (first two columns)."""
    return jnp.concatenate([mat[..., :, 0], mat[..., :, 1]], axis=-1)


def quat_to_matrix(q: jax.Array) -> jax.Array:
    """[..., 4] (w, x, y, z), need not be unit -> [..., 3, 3]."""
    q = _normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - w * z)
    r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    return jnp.stack(
        [
            jnp.stack([r00, r01, r02], -1),
            jnp.stack([r10, r11, r12], -1),
            jnp.stack([r20, r21, r22], -1),
        ],
        -2,
    )


def matrix_to_quat(mat: jax.Array) -> jax.Array:
    """[..., 3, 3] -> [..., 4] unit quaternion (w, x, y, z) with w >= 0.

    Shepperd's method: of the four candidate formulas the one with the largest
    pivot is numerically safe; we compute all four and select with where.
    """
    m00, m11, m22 = mat[..., 0, 0], mat[..., 1, 1], mat[..., 2, 2]
    m01, m02, m10 = mat[..., 0, 1], mat[..., 0, 2], mat[..., 1, 0]
    m12, m20, m21 = mat[..., 1, 2], mat[..., 2, 0], mat[..., 2, 1]
    trace = m00 + m11 + m22

    def safe_sqrt(x):
        return jnp.sqrt(jnp.maximum(x, _EPS))

    s0 = safe_sqrt(1.0 + trace) * 2  # 4w
    q0 = jnp.stack([0.25 * s0, (m21 - m12) / s0, (m02 - m20) / s0, (m10 - m01) / s0], -1)
    s1 = safe_sqrt(1.0 + m00 - m11 - m22) * 2  # 4x
    q1 = jnp.stack([(m21 - m12) / s1, 0.25 * s1, (m01 + m10) / s1, (m02 + m20) / s1], -1)
    s2 = safe_sqrt(1.0 + m11 - m00 - m22) * 2  # 4y
    q2 = jnp.stack([(m02 - m20) / s2, (m01 + m10) / s2, 0.25 * s2, (m12 + m21) / s2], -1)
    s3 = safe_sqrt(1.0 + m22 - m00 - m11) * 2  # 4z
    q3 = jnp.stack([(m10 - m01) / s3, (m02 + m20) / s3, (m12 + m21) / s3, 0.25 * s3], -1)

    pivots = jnp.stack([trace, m00, m11, m22], -1)
    choice = jnp.argmax(pivots, axis=-1)[..., None]
    q = jnp.where(choice == 0, q0, jnp.where(choice == 1, q1, jnp.where(choice == 2, q2, q3)))
    q = _normalize(q)
    return q * jnp.where(q[..., :1] < 0, -1.0, 1.0)


def axis_angle_to_quat(aa: jax.Array) -> jax.Array:
    """[..., 3] rotation vector (axis * angle, radians) -> [..., 4]."""
    angle = jnp.sqrt(jnp.sum(aa * aa, axis=-1, keepdims=True) + _EPS**2)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0; the series keeps gradients finite.
    small = angle < 1e-4
    k = jnp.where(small, 0.5 - angle**2 / 48.0, jnp.sin(half) / angle)
    return jnp.concatenate([jnp.cos(half), aa * k], axis=-1)


def quat_to_axis_angle(q: jax.Array) -> jax.Array:
    """[..., 4] -> [..., 3] rotation vector with angle in [0, pi]."""
    q = _normalize(q)
    q = q * jnp.where(q[..., :1] < 0, -1.0, 1.0)
    v = q[..., 1:]
    sin_half = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True) + _EPS**2)
    angle = 2.0 * jnp.arctan2(sin_half, q[..., :1])
    small = sin_half < 1e-4
    k = jnp.where(small, 2.0 / jnp.maximum(q[..., :1], _EPS), angle / sin_half)
    return v * k


def axis_angle_to_matrix(aa: jax.Array) -> jax.Array:
    return quat_to_matrix(axis_angle_to_quat(aa))


def matrix_to_axis_angle(mat: jax.Array) -> jax.Array:
    return quat_to_axis_angle(matrix_to_quat(mat))


def rot6d_to_quat(d6: jax.Array) -> jax.Array:
    return matrix_to_quat(rot6d_to_matrix(d6))


def quat_to_rot6d(q: jax.Array) -> jax.Array:
    return matrix_to_rot6d(quat_to_matrix(q))


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    """Hamilton product a * b, both (w, x, y, z)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: jax.Array) -> jax.Array:
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_rotate(q: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate vectors v [..., 3] by unit quaternions q [..., 4]."""
    qv = jnp.concatenate([jnp.zeros_like(v[..., :1]), v], -1)
    return quat_mul(quat_mul(q, qv), quat_conj(q))[..., 1:]


def _rx(a):
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1), jnp.stack([z, s, c], -1)], -2)


def _ry(a):
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1), jnp.stack([-s, z, c], -1)], -2)


def _rz(a):
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def euler_xyz_to_matrix(e: jax.Array) -> jax.Array:
    """[..., 3] intrinsic x-y-z angles -> [..., 3, 3] = Rx @ Ry @ Rz."""
    return _rx(e[..., 0]) @ _ry(e[..., 1]) @ _rz(e[..., 2])


def matrix_to_euler_xyz(mat: jax.Array) -> jax.Array:
    """Inverse of :func:`euler_xyz_to_matrix`, y angle in [-pi/2, pi/2].

    For R = Rx(a) Ry(b) Rz(c): R[0,2] = sin b, R[1,2] = -sin a cos b,
    R[2,2] = cos a cos b, R[0,1] = -cos b sin c, R[0,0] = cos b cos c.
    """
    sb = jnp.clip(mat[..., 0, 2], -1.0, 1.0)
    b = jnp.arcsin(sb)
    a = jnp.arctan2(-mat[..., 1, 2], mat[..., 2, 2])
    c = jnp.arctan2(-mat[..., 0, 1], mat[..., 0, 0])
    return jnp.stack([a, b, c], -1)


def quat_to_euler_xyz(q: jax.Array) -> jax.Array:
    return matrix_to_euler_xyz(quat_to_matrix(q))


def euler_xyz_to_quat(e: jax.Array) -> jax.Array:
    return matrix_to_quat(euler_xyz_to_matrix(e))


def identity_rot6d(shape: tuple[int, ...] = ()) -> jax.Array:
    return jnp.broadcast_to(jnp.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]), (*shape, 6))


def heading_angle(mat: jax.Array) -> jax.Array:
    """Yaw (about +z) of a body's forward axis (+x), [..., 3, 3] -> [...]."""
    return jnp.arctan2(mat[..., 1, 0], mat[..., 0, 0])


_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_EVEN_ORDERS = ("xyz", "yzx", "zxy")


def _order_perm(order: str):
    if sorted(order) != ["x", "y", "z"]:
        raise ValueError(f"Euler order must be a permutation of 'xyz', got {order!r}")
    p = jnp.zeros((3, 3)).at[jnp.arange(3), jnp.array([_AXIS_INDEX[a] for a in order])].set(1.0)
    return p, (1.0 if order in _EVEN_ORDERS else -1.0)


def euler_to_matrix(e: jax.Array, order: str = "xyz") -> jax.Array:
    """Intrinsic Tait-Bryan angles: R = R_order[0](e0) R_order[1](e1) R_order[2](e2).

    Relabelling the axes with the permutation P (P e_order[k] = e_k) turns the
    product into Rx Ry Rz; an odd permutation is a reflection, which flips the
    sense of every rotation: R = P^T Rx(s e0) Ry(s e1) Rz(s e2) P, s = +-1.
    """
    p, s = _order_perm(order)
    return p.T @ euler_xyz_to_matrix(s * e) @ p


def matrix_to_euler(mat: jax.Array, order: str = "xyz") -> jax.Array:
    """Inverse of :func:`euler_to_matrix`; the middle angle lies in [-pi/2, pi/2]."""
    p, s = _order_perm(order)
    return s * matrix_to_euler_xyz(p @ mat @ p.T)
