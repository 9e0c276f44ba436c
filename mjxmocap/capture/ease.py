"""Easing the output over reset jumps (inertialization), after the capture.

Where tracking fails the capture puts the humanoid back onto the estimate
(``capture.track``, ``config.fail_distance``): the simulated motion jumps
there, by up to the reset distance, in one frame. An animator sees a pop.
This step removes the pop the way game engines blend animations
(inertialization), after the capture. With ``side = "after"``, at a reset
frame f the output continues the motion of the frames before it (constant
velocity from f - 2, f - 1), and the difference between that and the
simulated pose (root position, root rotation, hinge angles) is carried as an
offset that fades out over ``frames`` frames with a quintic (zero slope at
both ends); the frames before f stay as they were. With ``side = "before"``
(the default) the same runs backwards in time: the ``frames`` frames before
f are led into the reset frame, which stays simulated with everything after
it. A later jump inside a fade starts a new offset from the eased output.
A frame's lowest sole is kept no lower than the simulation's (or the floor,
if the simulation's was above it): the offset never pushes a foot into the
floor. Contacts and success flags are the simulation's. With "after", a
frame where the person was not observed holds the output before it, as the
capture holds the last pose there; with "before" no offset reaches such a
frame.

The eased frames are no longer simulated, so ``qpos.npy`` is a kinematic
replay there; ``motion.npz`` marks them (``eased``). ``frames = 0`` gives
the simulated motion unchanged. Measured side by side on the held-out clips:
experiments/ease_resets.py, experiments/results/ease_resets.json.

    ease = jax.jit(make_ease(spec, frames=4, side="before"))
    qpos, eased = ease(qpos, jumps, observed)      # [T, nq], [T] bool
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.body import humanoid as hu
from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.config import EASE_SIDES


def reset_jumps(success, observed) -> np.ndarray:
    """[T] bool: the frames where the capture reset the humanoid (failed and the person observed)."""
    success, observed = np.asarray(success, bool), np.asarray(observed, bool)
    if success.shape != observed.shape or success.ndim != 1:
        raise ValueError(f"success and observed must be [T] alike, got {success.shape} and {observed.shape}")
    return ~success & observed


def fade(u):
    """Offset weight 1 -> 0 for u in [0, 1] (1 - quintic smoothstep): zero slope at both ends."""
    u = jnp.clip(u, 0.0, 1.0)
    return 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def make_joints_and_boxes(spec: hu.HumanoidSpec):
    """``fk(qpos [..., nq]) -> (joints [..., 24, 3], box_low [..., 4])``: the skeleton's FK of a
    qpos, and the lowest z of each sole box (l_ankle, r_ankle, l_foot, r_foot)."""
    offsets = jnp.asarray(sk.scaled_offsets(spec.shape), jnp.float32)
    body_ids = np.asarray(spec.body_ids)
    nbody = spec.model.nbody

    def fk(q):
        rm, root = hu.pose_from_qpos(spec, q)
        pos, rmat = kin.forward_kinematics(rm, root, offsets)
        xpos = jnp.zeros((*q.shape[:-1], nbody, 3), q.dtype).at[..., body_ids, :].set(pos)
        xmat = jnp.zeros((*q.shape[:-1], nbody, 3, 3), q.dtype).at[..., body_ids, :, :].set(rmat)
        return pos, kin.sole_lowest(spec, xpos, xmat)

    return fk


def make_bodies(spec: hu.HumanoidSpec):
    """``bodies(qpos [..., nq]) -> (joints [..., 24, 3], sole [..., 2])``: the skeleton's FK of a qpos.

    ``sole``: the lowest point of each foot (left, right; ankle and toe boxes), as
    ``capture.track`` records it for the simulated frames.
    """
    fk = make_joints_and_boxes(spec)

    def bodies(q):
        pos, box = fk(q)
        return pos, jnp.stack([jnp.minimum(box[..., 0], box[..., 2]), jnp.minimum(box[..., 1], box[..., 3])], -1)

    return bodies


SIDES = EASE_SIDES


def make_ease(spec: hu.HumanoidSpec, frames: int, side: str = "before"):
    """``ease(qpos [T, nq], jumps [T] bool, observed [T] bool) -> (qpos [T, nq], eased [T] bool)``; pure.

    ``frames``: how many frames an offset takes to fade (0: the input comes back unchanged).
    ``jumps``: where to ease (``reset_jumps``); a jump needs the two frames before it observed.
    ``side``: "before" (the default), the frames before a jump carry the offset: backwards
    in time, they are led into the reset frame, which stays simulated with all after it;
    "after", the frames after it do, and the frames before stay simulated.
    """
    frames = int(frames)
    if frames < 0:
        raise ValueError(f"frames must be >= 0, got {frames}")
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    before = side == "before"
    hinge = jnp.asarray(np.asarray(spec.hinge_qpos_adr).reshape(-1))

    def split(q):
        return q[..., 0:3], q[..., 3:7], q[..., hinge]

    def join(q, p, quat, ang):
        return q.at[..., 0:3].set(p).at[..., 3:7].set(quat).at[..., hinge].set(ang)

    bodies = make_bodies(spec)

    def sole_low(q):
        return jnp.min(bodies(q)[1], axis=-1)

    def ease(qpos, jumps, observed):
        if frames == 0:
            return qpos, jnp.zeros(qpos.shape[:1], bool)
        qpos = jnp.asarray(qpos, jnp.float32)
        jumps, observed = jnp.asarray(jumps, bool), jnp.asarray(observed, bool)
        p, quat, ang = split(qpos)
        quat = quat * jnp.where(quat[:, :1] < 0, -1.0, 1.0)

        def step(carry, x):
            (p1, q1, a1), (p2, q2, a2), (dp, dq, da), age, seen1, seen2, e1 = carry
            pt, qt, at, jump, seen = x
            start = jump & seen & seen1 & seen2  # the two frames before observed: their velocity is the motion's
            # constant-velocity continuation of the (eased) output from f - 2, f - 1
            pp, ap = 2.0 * p1 - p2, 2.0 * a1 - a2
            qp = rot.quat_mul(rot.quat_mul(q1, rot.quat_conj(q2)), q1)
            dp = jnp.where(start, pt - pp, dp)
            da = jnp.where(start, at - ap, da)
            dq = jnp.where(start, rot.quat_to_axis_angle(rot.quat_mul(qt, rot.quat_conj(qp))), dq)
            age = jnp.where(start, 0, jnp.where(seen, age, frames))  # an unobserved frame ends an offset
            w = fade(age / frames)
            po, ao = pt - w * dp, at - w * da
            qo = rot.quat_mul(rot.axis_angle_to_quat(-w * dq), qt)
            qo = qo / jnp.linalg.norm(qo)
            qo = qo * jnp.where(jnp.sum(qo * q1) < 0, -1.0, 1.0)  # the hemisphere of the frame before
            # after: an unobserved frame holds the pose before it (the capture holds the last pose
            # there), eased if that one was; before: it is left as it is (its source comes later in
            # this scan, and no offset reaches it across the unobserved frames)
            hold = seen | before
            po, qo, ao = (jnp.where(hold, a_, b_) for a_, b_ in ((po, p1), (qo, q1), (ao, a1)))
            e = jnp.where(hold, w > 0, e1)
            carry = ((po, qo, ao), (p1, q1, a1), (dp, dq, da), jnp.minimum(age + 1, frames), seen, seen1, e)
            return carry, (po, qo, ao, e)

        first = (p[0], quat[0], ang[0])
        zero = (jnp.zeros(3), jnp.zeros(3), jnp.zeros(ang.shape[1:]))
        f0 = jnp.asarray(False)
        carry0 = (first, first, zero, jnp.asarray(frames, jnp.int32), f0, f0, f0)
        if before:  # backwards in time: the frame before a jump is where it starts
            jumps = jnp.concatenate([jumps[1:], jnp.zeros((1,), bool)])
            first = (p[-1], quat[-1], ang[-1])
            carry0 = (first, first, *carry0[2:])
        _, (po, qo, ao, eased) = jax.lax.scan(step, carry0, (p, quat, ang, jumps, observed), reverse=before)
        out = join(qpos, po, qo, ao)
        # no foot pushed into the floor by the offset: lift the root where the eased sole is lower
        low_sim, low_out = sole_low(qpos), sole_low(out)
        lift = jnp.maximum(jnp.minimum(low_sim, 0.0) - low_out, 0.0) * eased
        return out.at[:, 2].add(lift), eased

    return ease
