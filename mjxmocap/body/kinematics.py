"""Motion pytree and forward kinematics in JAX.

A :class:`Motion` holds, per frame, the root (pelvis) translation and the
local rotation of every joint in 6D (joint 0's is the global root
orientation), plus the body shape and the frame rate. Forward kinematics
follows the usual chain rule

    R_j = R_parent(j) @ L_j,      p_j = p_parent(j) + R_parent(j) @ o_j

with ``o_j`` the rest offset of joint ``j`` for the motion's shape.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk


@struct.dataclass
class Motion:
    """root_trans [T, 3] (m, pelvis), rot6d [T, 24, 6], shape [5]; fps static."""

    root_trans: jax.Array
    rot6d: jax.Array
    shape: jax.Array
    fps: float = struct.field(pytree_node=False, default=30.0)

    @property
    def num_frames(self) -> int:
        return self.root_trans.shape[-2]

    def rotmats(self) -> jax.Array:
        return rot.rot6d_to_matrix(self.rot6d)

    @staticmethod
    def from_rotmats(root_trans, rotmats, shape=sk.DEFAULT_SHAPE, fps: float = 30.0) -> Motion:
        return Motion(
            root_trans=jnp.asarray(root_trans, jnp.float32),
            rot6d=rot.matrix_to_rot6d(jnp.asarray(rotmats, jnp.float32)),
            shape=jnp.asarray(shape, jnp.float32),
            fps=float(fps),
        )


def forward_kinematics(rotmats: jax.Array, root_trans: jax.Array, offsets) -> tuple[jax.Array, jax.Array]:
    """Global joint positions and rotations.

    Args:
      rotmats: [..., 24, 3, 3] local rotations (joint 0 = global root).
      root_trans: [..., 3] pelvis position.
      offsets: [24, 3] (or [..., 24, 3]) rest offsets, see ``skeleton.scaled_offsets``.
    Returns:
      positions [..., 24, 3], global rotations [..., 24, 3, 3].
    """
    offsets = jnp.asarray(offsets, rotmats.dtype)
    glob_r = [rotmats[..., 0, :, :]]
    glob_p = [root_trans]
    for j in range(1, sk.NUM_JOINTS):
        p = int(sk.PARENTS[j])
        rp = glob_r[p]
        glob_r.append(rp @ rotmats[..., j, :, :])
        glob_p.append(glob_p[p] + jnp.einsum("...ij,...j->...i", rp, offsets[..., j, :]))
    return jnp.stack(glob_p, axis=-2), jnp.stack(glob_r, axis=-3)


def landmarks_from_joints(positions: jax.Array, rotations: jax.Array, landmark_offsets) -> jax.Array:
    """Landmark points [..., L, 3] from global joints [..., 24, 3] / [..., 24, 3, 3]."""
    idx = jnp.asarray(sk.LANDMARK_JOINTS)
    lo = jnp.asarray(landmark_offsets, positions.dtype)
    return positions[..., idx, :] + jnp.einsum("...lij,lj->...li", rotations[..., idx, :, :], lo)


def motion_joints(motion: Motion, offsets=None) -> tuple[jax.Array, jax.Array]:
    """FK of a Motion; offsets default to the motion's (static) shape."""
    if offsets is None:
        offsets = sk.scaled_offsets(np.asarray(motion.shape))
    return forward_kinematics(motion.rotmats(), motion.root_trans, offsets)


def motion_landmarks(motion: Motion) -> jax.Array:
    shape = np.asarray(motion.shape)
    pos, r = forward_kinematics(motion.rotmats(), motion.root_trans, sk.scaled_offsets(shape))
    return landmarks_from_joints(pos, r, sk.landmark_offsets(shape))


def mirror_motion(motion: Motion) -> Motion:
    """Left-right mirror about the x-z plane (y -> -y), swapping l_/r_ joints.

    With M = diag(1, -1, 1), a global rotation R maps to M R M and so does each
    local rotation; positions map to M p. Rest offsets are symmetric, so FK of
    the mirrored motion equals the mirror of FK (tested).
    """
    m = jnp.array([1.0, -1.0, 1.0], motion.rot6d.dtype)
    rm = motion.rotmats()
    rm = rm * m[:, None] * m[None, :]
    rm = rm[..., jnp.asarray(sk.MIRROR_PERM), :, :]
    return motion.replace(root_trans=motion.root_trans * m, rot6d=rot.matrix_to_rot6d(rm))


def sole_lowest(spec, xpos: jax.Array, xmat: jax.Array) -> jax.Array:
    """Lowest z of each foot box [..., 4] (l_ankle, r_ankle, l_foot, r_foot) from BODY poses.

    Body poses (not MuJoCo's geom poses) so that a state put on the
    reference by FK, whose geom poses are stale until the next step, is
    measured right. xpos [..., nbody, 3], xmat [..., nbody, 3, 3].
    """
    m = spec.model
    ids = np.asarray(spec.foot_geom_ids)
    bid = m.geom_bodyid[ids]
    local_r = np.zeros((len(ids), 9))
    for i, g in enumerate(ids):
        mujoco.mju_quat2Mat(local_r[i], m.geom_quat[g])
    local_r = jnp.asarray(local_r.reshape(-1, 3, 3), jnp.float32)
    half = jnp.asarray(m.geom_size[ids], jnp.float32)  # [4, 3]
    R = xmat[..., bid, :, :]
    centre = xpos[..., bid, :] + jnp.einsum("...gij,gj->...gi", R, jnp.asarray(m.geom_pos[ids], jnp.float32))
    gz = jnp.einsum("...gj,gjk->...gk", R[..., 2, :], local_r)  # world z row of each box's axes
    return centre[..., 2] - jnp.sum(jnp.abs(gz) * half, -1)
