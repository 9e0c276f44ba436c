"""Reference motions prepared for tracking: everything the env reads per frame.

A :class:`Reference` concatenates clips along the frame axis (no padding):
per frame the MuJoCo qpos / qvel of the reference pose, global body
positions / rotations (FK of our skeleton = MuJoCo xpos / xmat, tested) and
finite-difference body velocities; per clip its start and length. Built once
on the host with numpy/JAX, then used inside jitted env steps by index.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjxmocap.body import humanoid as hu
from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk


@struct.dataclass
class Reference:
    qpos: jax.Array  # [N, 76]
    qvel: jax.Array  # [N, 75]
    body_pos: jax.Array  # [N, 24, 3]
    body_rot: jax.Array  # [N, 24, 3, 3]
    body_vel: jax.Array  # [N, 24, 3]  (p[t+1] - p[t]) * fps
    body_angvel: jax.Array  # [N, 24, 3] world frame
    clip_start: jax.Array  # [C] int32
    clip_len: jax.Array  # [C] int32
    clip_of_frame: jax.Array  # [N] int32
    fps: float = struct.field(pytree_node=False, default=30.0)

    @property
    def num_clips(self) -> int:
        return int(self.clip_start.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])


def _axis_angle_np(rel: np.ndarray) -> np.ndarray:
    return np.asarray(_AXIS_ANGLE(jnp.asarray(rel, jnp.float32)))


_AXIS_ANGLE = jax.jit(rot.matrix_to_axis_angle)
_FK = jax.jit(kin.forward_kinematics)

# Reference hinge speeds above this are Euler-chart artefacts (a triple
# jumping near gimbal lock), not motion: clip them (rad/s).
MAX_HINGE_SPEED = 20.0


def build_reference(spec: hu.HumanoidSpec, clips, fps: float = 30.0, ground_feet: bool = False) -> Reference:
    """clips: iterable of (root_trans [T, 3], rotmats [T, 24, 3, 3]) at ``fps``.

    Per-frame quantities are computed on all clips at once (one compile),
    finite differences within each clip (the last frame repeats the one
    before it).

    ground_feet: lift every frame whose lowest sole box is under the floor
    (z = 0) until it touches it (root height + depth; frames in the air are
    left alone). The motion bank places the floor by joint heights, and the
    humanoid's rigid sole boxes then dip into it: in the shipped bank the
    lowest sole is 13 mm under the floor at the median frame and 50 mm at
    the 5th percentile, which no simulated foot can follow.
    """
    clips = [(np.asarray(r, np.float32), np.asarray(m, np.float32)) for r, m in clips]
    if not clips:
        raise ValueError("build_reference needs at least one clip")
    lens = np.array([len(r) for r, _ in clips], np.int32)
    if np.any(lens < 3):
        raise ValueError(f"every clip needs >= 3 frames to track, got lengths {lens.tolist()}")
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int32)
    root = np.concatenate([r for r, _ in clips])
    rm = np.concatenate([m for _, m in clips])
    offsets = jnp.asarray(sk.scaled_offsets(spec.shape), jnp.float32)
    pos, grot = (np.array(a) for a in _FK(jnp.asarray(rm), jnp.asarray(root), offsets))
    if ground_feet:
        lift = np.maximum(-lowest_sole(spec, pos, grot), 0.0).astype(np.float32)
        root = root.copy()
        root[:, 2] += lift
        pos[..., 2] += lift[:, None]
    qpos = np.array(hu.qpos_from_pose(spec, jnp.asarray(rm), jnp.asarray(root)))
    h = spec.hinge_qpos_adr.reshape(-1)
    hd = spec.hinge_dof_adr.reshape(-1)
    clip_of_frame = np.repeat(np.arange(len(clips), dtype=np.int32), lens)
    nxt = np.arange(len(root)) + 1
    last = starts + lens - 1
    nxt[last] = last  # no successor: difference with itself, fixed below
    for s0, e in zip(starts, last, strict=True):
        qpos[s0 : e + 1, h] = np.unwrap(qpos[s0 : e + 1, h], axis=0)
    qvel = np.zeros((len(root), spec.model.nv), np.float32)
    qvel[:, 0:3] = (qpos[nxt, 0:3] - qpos[:, 0:3]) * fps
    # MuJoCo's free-joint angular velocity is in the body (local) frame.
    r0 = rm[:, 0]
    qvel[:, 3:6] = _axis_angle_np(np.einsum("tji,tjk->tik", r0, r0[nxt])) * fps
    qvel[:, hd] = np.clip((qpos[nxt][:, h] - qpos[:, h]) * fps, -MAX_HINGE_SPEED, MAX_HINGE_SPEED)
    vel = (pos[nxt] - pos) * fps
    angvel = _axis_angle_np(np.einsum("t...ij,t...kj->t...ik", grot[nxt], grot)) * fps
    # The last frame of each clip copies the one before it.
    for a in (qvel, vel, angvel):
        a[last] = a[last - 1]
    return Reference(
        qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel), body_pos=jnp.asarray(pos), body_rot=jnp.asarray(grot),
        body_vel=jnp.asarray(vel.astype(np.float32)), body_angvel=jnp.asarray(angvel.astype(np.float32)),
        clip_start=jnp.asarray(starts), clip_len=jnp.asarray(lens), clip_of_frame=jnp.asarray(clip_of_frame),
        fps=float(fps),
    )  # fmt: skip


def retime_clip(root_trans: np.ndarray, rotmats: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """The clip played ``speed`` times as fast, at the same frame rate.

    Output frame k shows the input at time k * speed (in input frames):
    root translation linear, joint rotations slerp (motion.source), the
    last input frame kept when it falls on the new grid. speed 1 returns
    the input unchanged. A training augmentation (train.default_config,
    ``data.speeds``): a walk at 0.8x or 1.25x is still a walk, and the
    policy sees gaits and tempos the bank's few clips do not hold.
    """
    from mjxmocap.motion import source

    speed = float(speed)
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    root_trans, rotmats = np.asarray(root_trans, np.float32), np.asarray(rotmats, np.float32)
    if speed == 1.0:
        return root_trans, rotmats
    t = np.arange(len(root_trans), dtype=np.float64)
    n = int(np.floor((len(t) - 1) / speed + 1e-6)) + 1
    new_t = np.minimum(np.arange(n) * speed, t[-1])
    root = source.resample_linear(t, root_trans.astype(np.float64), new_t).astype(np.float32)
    rm = source.resample_rotations(t, rotmats.astype(np.float64), new_t).astype(np.float32)
    return root, rm


def _lowest_sole_jnp(spec: hu.HumanoidSpec, body_pos, body_rot) -> jax.Array:
    nb, ids = spec.model.nbody, np.asarray(spec.body_ids)
    t = body_pos.shape[0]
    xpos = jnp.zeros((t, nb, 3)).at[:, ids].set(jnp.asarray(body_pos, jnp.float32))
    xmat = jnp.zeros((t, nb, 3, 3)).at[:, ids].set(jnp.asarray(body_rot, jnp.float32))
    return jnp.min(kin.sole_lowest(spec, xpos, xmat), -1)


def lowest_sole(spec: hu.HumanoidSpec, body_pos, body_rot) -> np.ndarray:
    """Lowest sole-box z per frame [T] from the 24 bodies' poses [T, 24, 3] / [T, 24, 3, 3]."""
    return np.asarray(_lowest_sole_jnp(spec, body_pos, body_rot))


# A joint centre this far above the floor can still rest on it (the body's
# own thickness: hands, knees, the back in a roll) (m).
BODY_RADIUS = 0.05


def lowest_support(spec: hu.HumanoidSpec, body_pos, body_rot) -> np.ndarray:
    """Per frame [T], how high the body's lowest point is above the floor (m).

    The lower of the lowest sole box and the lowest joint centre other than
    the feet' less ``BODY_RADIUS``: about zero while anything rests on the
    floor, positive while the whole body is off it (a jump's flight, or
    hanging from / standing on something the floor does not have).
    """
    sole = lowest_sole(spec, body_pos, body_rot)
    rest = np.setdiff1d(np.arange(sk.NUM_JOINTS), np.asarray(sk.FOOT_JOINTS))
    return np.minimum(sole, np.asarray(body_pos)[:, rest, 2].min(-1) - BODY_RADIUS)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)] of the runs of True in a bool array (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def unsupported_runs(low: np.ndarray, height: float, max_frames: int) -> np.ndarray:
    """Frames [T] (bool) inside a run of MORE than ``max_frames`` frames with ``low > height``.

    A run no longer than a jump's flight is physics; a longer one needs a
    support the simulated world lacks (a bar to hang from, a box to stand on).
    """
    air = np.asarray(low) > height
    out = np.zeros_like(air)
    for a, b in _runs(air):
        if b - a > max_frames:
            out[a:b] = True
    return out


def trackable_segments(bad: np.ndarray, margin: int, min_len: int) -> list[tuple[int, int]]:
    """[(start, stop)] of the runs of frames at least ``margin`` frames from any ``bad`` frame,
    keeping those of ``min_len`` frames or more (stop exclusive).

    The margin drops the approach to a support too (climbing onto the box,
    reaching for the bar), which the floor alone cannot explain either.
    """
    near = np.zeros(len(bad), bool)
    for a, b in _runs(bad):
        near[max(0, a - margin) : b + margin] = True
    return [(a, b) for a, b in _runs(~near) if b - a >= min_len]


def reference_from_motion(spec: hu.HumanoidSpec, rotmats: jax.Array, root_trans: jax.Array, fps: float = 30.0,
                          offsets=None, ground_feet: bool = False) -> Reference:  # fmt: skip
    """Jittable :func:`build_reference` of ONE clip (rotmats [T, 24, 3, 3], root [T, 3]).

    The same quantities as ``build_reference`` (tested against it), with
    ``jnp`` operations only, so the capture pipeline can build the tracking
    reference of an estimate inside its compiled program; vmap it over a
    batch of windows. ``offsets`` [24, 3] defaults to the spec's skeleton;
    ``ground_feet`` as in ``build_reference`` (a static choice).
    """
    rotmats = jnp.asarray(rotmats, jnp.float32)
    root_trans = jnp.asarray(root_trans, jnp.float32)
    n = root_trans.shape[0]
    if offsets is None:
        offsets = sk.scaled_offsets(spec.shape)
    offsets = jnp.asarray(offsets, jnp.float32)
    pos, grot = kin.forward_kinematics(rotmats, root_trans, offsets)
    if ground_feet:
        lift = jnp.maximum(-_lowest_sole_jnp(spec, pos, grot), 0.0)
        root_trans = root_trans.at[:, 2].add(lift)
        pos = pos.at[..., 2].add(lift[:, None])
    qpos = hu.qpos_from_pose(spec, rotmats, root_trans)
    h = jnp.asarray(spec.hinge_qpos_adr.reshape(-1))
    hd = jnp.asarray(spec.hinge_dof_adr.reshape(-1))
    qpos = qpos.at[:, h].set(jnp.unwrap(qpos[:, h], axis=0))
    nxt = jnp.minimum(jnp.arange(n) + 1, n - 1)
    qvel = jnp.zeros((n, spec.model.nv), jnp.float32)
    qvel = qvel.at[:, 0:3].set((qpos[nxt, 0:3] - qpos[:, 0:3]) * fps)
    r0 = rotmats[:, 0]
    qvel = qvel.at[:, 3:6].set(rot.matrix_to_axis_angle(jnp.einsum("tji,tjk->tik", r0, r0[nxt])) * fps)
    qvel = qvel.at[:, hd].set(jnp.clip((qpos[nxt][:, h] - qpos[:, h]) * fps, -MAX_HINGE_SPEED, MAX_HINGE_SPEED))
    vel = (pos[nxt] - pos) * fps
    angvel = rot.matrix_to_axis_angle(jnp.einsum("t...ij,t...kj->t...ik", grot[nxt], grot)) * fps
    # The last frame copies the one before it (as build_reference).
    last = lambda a: a.at[n - 1].set(a[n - 2])  # noqa: E731
    return Reference(
        qpos=qpos, qvel=last(qvel), body_pos=pos, body_rot=grot, body_vel=last(vel), body_angvel=last(angvel),
        clip_start=jnp.zeros((1,), jnp.int32), clip_len=jnp.full((1,), n, jnp.int32),
        clip_of_frame=jnp.zeros((n,), jnp.int32), fps=float(fps),
    )  # fmt: skip


def layout_reference(spec: hu.HumanoidSpec, num_frames: int = 4, fps: float = 30.0) -> Reference:
    """A one-clip reference of the right layout whose values mean nothing (zeros, identity rotations).

    For sizing an env whose reference is swapped in later (the capture's
    tracker): it costs no JAX work, where ``build_reference`` of even a
    short clip runs its conversions op by op (about 8-13 s on a CPU).
    """
    n, nb = int(num_frames), sk.NUM_JOINTS
    qpos = np.zeros((n, spec.model.nq), np.float32)
    qpos[:, 3] = 1.0  # identity root quaternion
    eye = np.broadcast_to(np.eye(3, dtype=np.float32), (n, nb, 3, 3))
    z3 = np.zeros((n, nb, 3), np.float32)
    return Reference(qpos=jnp.asarray(qpos), qvel=jnp.zeros((n, spec.model.nv), jnp.float32),
                     body_pos=jnp.asarray(z3), body_rot=jnp.asarray(eye), body_vel=jnp.asarray(z3),
                     body_angvel=jnp.asarray(z3), clip_start=jnp.zeros((1,), jnp.int32),
                     clip_len=jnp.full((1,), n, jnp.int32), clip_of_frame=jnp.zeros((n,), jnp.int32),
                     fps=float(fps))  # fmt: skip


def standing_clip(num_frames: int = 90, shape=sk.DEFAULT_SHAPE):
    """A still, standing reference in the rest pose (tests, sanity checks)."""
    root = np.tile(sk.rest_positions(shape)[0], (num_frames, 1))
    rm = np.tile(np.eye(3), (num_frames, sk.NUM_JOINTS, 1, 1))
    return root, rm
