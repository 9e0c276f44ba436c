"""Foot locking: planted feet held still, after the capture (for animation).

The capture's output is the simulated motion, and a weak tracking policy lets
a planted foot skate on the floor: the simulator keeps it on the floor but
not in place. An animator's first clean-up is to lock it. This step does that
kinematically, after the capture (and after ``capture.ease``):

- Four foot points, the skeleton's ankle and toe joints of each foot
  (``skeleton.FOOT_JOINTS``), are *planted* on a frame where the simulator
  has that foot on the floor (the capture's ``contacts``), the point's own
  sole box (heel or toe box) is within ``contact_height`` of the floor, and
  the person was observed. So a heel that lifts off while the toe stays down
  frees the ankle and keeps the toe locked.
- A run of planted frames is one stance of that point, across up to ``gap``
  frames where the simulator's contact flickers off; a reset jump (the
  capture putting the humanoid back on its estimate) starts a new one. The
  point is held at its mean floor position (x, y) over the stance; its height
  stays the simulation's, so the lock pushes nothing into the floor.
- Over ``blend`` frames before and after a stance the correction fades in
  and out (quintic, zero slope at both ends), so locking adds no pop.
- Each frame's legs (hip, knee and ankle hinges of both legs, 18 angles) are
  solved to put the four points where they are asked (the unlocked ones
  where they were) with the four sole boxes as low as simulated, by damped
  Gauss-Newton on the FK of the two leg chains (``make_leg_points``) with
  ``damping`` pulling towards the simulated angles, inside the joints'
  ranges. The root and the upper body are not touched, so where the root
  itself slides further than a leg can reach, part of the slide stays;
  ``residual`` reports it.
- A frame where the person was not observed is never locked; it holds the
  output of the last observed frame, as the capture holds the last pose.

The locked frames are no longer simulated, so ``qpos.npy`` replays them
kinematically; ``motion.npz`` marks them (``foot_locked``). ``blend < 0``
is refused; off (the default) the simulated motion is unchanged. Measured on
the held-out clips (sliding of the true planted feet 16.1 -> 10.5 mm, pose
errors within 0.2 mm) and the demo: experiments/foot_lock.py,
experiments/results/foot_lock.json; what is left, mostly the reset jumps:
experiments/foot_lock_breakdown.py. ``lock_padded`` runs it on clips of many
lengths with a few compiled programs.

    lock = jax.jit(make_foot_lock(spec))
    qpos, locked, residual = lock(qpos, contacts, observed, jumps)   # [T, nq], [T, 2] bool, [T, 4] m
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxmocap.body import humanoid as hu
from mjxmocap.body import skeleton as sk
from mjxmocap.capture.ease import fade, make_joints_and_boxes

# the four locked points: joints (l_ankle, r_ankle, l_foot, r_foot), their foot (0 left, 1 right)
POINTS = tuple(int(j) for j in sk.FOOT_JOINTS)
POINT_SIDE = (0, 1, 0, 1)
# the joints whose three hinges the solve moves: both legs' hip, knee and ankle
LEG_JOINTS = tuple(sk.JOINT_ID[n] for n in ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"))


def make_points(spec: hu.HumanoidSpec):
    """``points(qpos [..., nq]) -> (feet [..., 4, 3], box_low [..., 4])``: the foot points and
    the lowest z of each sole box (l_ankle, r_ankle, l_foot, r_foot: the points' order) by FK."""
    fk = make_joints_and_boxes(spec)

    def points(q):
        pos, box_low = fk(q)
        return pos[..., jnp.asarray(POINTS), :], box_low

    return points


def make_leg_points(spec: hu.HumanoidSpec):
    """``leg_points(qpos [nq], x [18]) -> [4 * 3 + 4]``: the four points (flattened) and the
    four sole boxes' lowest z of ``qpos`` with the leg angles ``x`` (``LEG_JOINTS``' hinges in
    qpos order), by FK of the two leg chains alone: what :func:`make_points` gives for that
    pose, at a fraction of the cost of the whole body's FK inside the solve's Jacobian."""
    from mjxmocap.body import rotations as rot

    offsets = np.asarray(sk.scaled_offsets(spec.shape), np.float32)
    orders, slots = hu._orders()
    hinge = np.asarray(spec.hinge_qpos_adr)
    m = spec.model
    geoms = np.asarray(spec.foot_geom_ids)
    joint_of_body = {int(b): j for j, b in enumerate(np.asarray(spec.body_ids))}
    geom_joint = [joint_of_body[int(m.geom_bodyid[g])] for g in geoms]
    local_r = np.zeros((len(geoms), 9))
    for i, g in enumerate(geoms):
        mujoco.mju_quat2Mat(local_r[i], m.geom_quat[g])
    local_r = jnp.asarray(local_r.reshape(-1, 3, 3), jnp.float32)
    half = jnp.asarray(m.geom_size[geoms], jnp.float32)
    gpos = jnp.asarray(m.geom_pos[geoms], jnp.float32)

    def local(j, angles):
        """Joint j's local rotation from its x/y/z hinge angles [3]."""
        return rot.euler_to_matrix(angles[jnp.asarray(slots[j - 1])], orders[j - 1])

    def leg_points(q, x):
        R0 = rot.quat_to_matrix(q[3:7])
        x = x.reshape(len(LEG_JOINTS), 3)
        pos, rmat = {}, {}
        for side in ("l_", "r_"):
            R, p = R0, q[0:3]
            chain = [sk.JOINT_ID[side + n] for n in ("hip", "knee", "ankle", "foot")]
            for j in chain:
                p = p + R @ jnp.asarray(offsets[j])
                k = LEG_JOINTS.index(j) if j in LEG_JOINTS else None
                R = R @ local(j, x[k] if k is not None else q[jnp.asarray(hinge[j - 1])])
                pos[j], rmat[j] = p, R
        feet = jnp.stack([pos[j] for j in POINTS])
        R = jnp.stack([rmat[j] for j in geom_joint])
        P = jnp.stack([pos[j] for j in geom_joint])
        centre = P[:, 2] + jnp.einsum("gj,gj->g", R[:, 2, :], gpos)
        gz = jnp.einsum("gj,gjk->gk", R[:, 2, :], local_r)
        return jnp.concatenate([feet.reshape(-1), centre - jnp.sum(jnp.abs(gz) * half, -1)])

    return leg_points


def stances(planted, jumps):
    """[T, P] int32 stance ids (0 = not planted): a run of planted frames, broken at a jump."""
    planted, jumps = jnp.asarray(planted, bool), jnp.asarray(jumps, bool)[:, None]
    before = jnp.concatenate([jnp.zeros_like(planted[:1]), planted[:-1]], 0)
    start = planted & (~before | jumps)
    return jnp.where(planted, jnp.cumsum(start, 0), 0).astype(jnp.int32)


def fill_gaps(planted, jumps, observed, gap: int):
    """planted [T, P] with runs of at most ``gap`` unplanted frames between two planted ones
    filled (the simulator's contact flickers for a frame or two inside a stance); not across
    a jump or an unobserved frame."""
    planted = jnp.asarray(planted, bool)
    if gap <= 0:
        return planted
    big = jnp.int32(1 << 20)
    jumps = jnp.broadcast_to(jnp.asarray(jumps, bool)[:, None], planted.shape)
    seen = jnp.broadcast_to(jnp.asarray(observed, bool)[:, None], planted.shape)

    def since(carry, x):  # frames since the last planted frame of the same run (big: none)
        on, jump, ok = x
        c = jnp.where(on, 0, jnp.where(jump | ~ok, big, jnp.minimum(carry + 1, big)))
        return c, c

    # backwards, a jump at t + 1 cuts frame t from the planted frames at and after it
    cut_next = jnp.concatenate([jumps[1:], jnp.zeros_like(jumps[:1])], 0)
    start = jnp.full(planted.shape[1:], big, jnp.int32)
    _, fwd = jax.lax.scan(since, start, (planted, jumps, seen))
    _, bwd = jax.lax.scan(since, start, (planted, cut_next, seen), reverse=True)
    return planted | ((fwd + bwd - 1 <= gap) & seen & ~planted)


def _fades(offset, planted, stop, blend: int, reverse: bool):
    """The offset of the last stance (in scan order), fading over ``blend`` frames after it.

    ``stop`` [T] bool: a frame that ends a fade (a jump or an unobserved frame)."""

    def step(carry, x):
        last, age = carry
        d, on, cut = x
        age = jnp.where(on, 0, jnp.where(cut, blend + 1, jnp.minimum(age + 1, blend + 1)))
        last = jnp.where(on[:, None], d, last)
        w = jnp.where(on, 0.0, fade(age / (blend + 1.0)))
        return (last, age), w[:, None] * last

    P = offset.shape[1]
    carry0 = (jnp.zeros((P, 2), offset.dtype), jnp.full((P,), blend + 1, jnp.int32))
    _, out = jax.lax.scan(step, carry0, (offset, planted, jnp.broadcast_to(stop[:, None], planted.shape)),
                          reverse=reverse)  # fmt: skip
    return out


def make_foot_lock(spec: hu.HumanoidSpec, blend: int = 3, contact_height: float = 0.02, iters: int = 8,
                   damping: float = 1e-3, gap: int = 2):  # fmt: skip
    """``lock(qpos [T, nq], contacts [T, 2], observed [T], jumps [T]) -> (qpos, locked [T, 2], residual [T, 4])``.

    ``contacts``: the capture's per-foot floor contacts (left, right); ``jumps``: its reset
    frames (``ease.reset_jumps``). ``locked``: frames where a point of that foot is held or
    blending. ``residual``: the distance (m) left between each point and where it was asked
    to be. ``blend``: frames over which the lock fades in and out; ``contact_height`` (m): a
    sole box this low (and its foot in contact) plants its point; ``iters``: Gauss-Newton
    iterations of the leg solve; ``damping``: its pull towards the simulated angles; ``gap``:
    a stance stays one across this many frames without contact (the simulator's contact
    flickers inside a stance).
    """
    blend, iters, gap = int(blend), int(iters), int(gap)
    if blend < 0:
        raise ValueError(f"blend must be >= 0 frames, got {blend}")
    if gap < 0:
        raise ValueError(f"gap must be >= 0 frames, got {gap}")
    if iters < 1:
        raise ValueError(f"iters must be >= 1, got {iters}")
    if not contact_height > 0:
        raise ValueError(f"contact_height must be > 0 m, got {contact_height}")
    hinge = np.asarray(spec.hinge_qpos_adr)  # [23, 3]: joint j's hinges at row j - 1
    adr = jnp.asarray(np.concatenate([hinge[j - 1] for j in LEG_JOINTS]))
    rng = np.concatenate([spec.hinge_range[j - 1] for j in LEG_JOINTS])  # [18, 2]
    lo, hi = jnp.asarray(rng[:, 0], jnp.float32), jnp.asarray(rng[:, 1], jnp.float32)
    side = jnp.asarray(POINT_SIDE)

    # the four points and the four sole boxes' lowest z of a pose: the solve keeps the boxes at
    # their height, so a foot turned about its ankle-toe line cannot dig into the floor
    leg_points = make_leg_points(spec)

    def points(qpos):
        """[T, nq] -> (feet [T, 4, 3], box_low [T, 4]), by the leg chains' FK (= the whole body's)."""
        pb = jax.vmap(leg_points)(qpos, qpos[:, adr])
        return pb[:, :12].reshape(-1, 4, 3), pb[:, 12:]

    def solve(q, target):
        """The 18 leg angles of one frame that put its four points nearest ``target`` [4, 3]
        with the sole boxes as low as simulated."""
        x0 = q[adr]
        x0c = jnp.clip(x0, lo, hi)
        want = jnp.concatenate([target.reshape(-1), leg_points(q, x0)[12:]])

        def it(_, x):
            r = leg_points(q, x) - want
            J = jax.jacfwd(lambda y: leg_points(q, y))(x)
            H = J.T @ J + damping * jnp.eye(x.shape[0], dtype=x.dtype)
            g = J.T @ r + damping * (x - x0c)
            return jnp.clip(x - jnp.linalg.solve(H, g), jnp.minimum(lo, x0), jnp.maximum(hi, x0))

        return q.at[adr].set(jax.lax.fori_loop(0, iters, it, x0))

    def lock(qpos, contacts, observed, jumps):
        qpos = jnp.asarray(qpos, jnp.float32)
        contacts, observed = jnp.asarray(contacts, bool), jnp.asarray(observed, bool)
        jumps = jnp.asarray(jumps, bool)
        T = qpos.shape[0]
        feet, box_low = points(qpos)  # [T, 4, 3], [T, 4]
        planted = contacts[:, side] & (box_low < contact_height) & observed[:, None]
        planted = fill_gaps(planted, jumps, observed, gap)
        ids = stances(planted, jumps)  # [T, 4]
        # each stance's mean floor position, per point
        seg = ids.T + (T + 1) * jnp.arange(4)[:, None]  # [4, T]: unique across points
        n = 4 * (T + 1)
        xy = jnp.swapaxes(feet[..., :2], 0, 1)  # [4, T, 2]
        w = (ids.T > 0).astype(jnp.float32)
        total = jax.ops.segment_sum((xy * w[..., None]).reshape(-1, 2), seg.reshape(-1), n)
        count = jax.ops.segment_sum(w.reshape(-1), seg.reshape(-1), n)
        anchor = (total / jnp.maximum(count, 1.0)[:, None])[seg]  # [4, T, 2]
        offset = jnp.where(w[..., None] > 0, anchor - xy, 0.0).swapaxes(0, 1)  # [T, 4, 2]
        if blend > 0:
            stop = jumps | ~observed
            after = _fades(offset, planted, stop, blend, reverse=False)
            # backwards, a stance's first frame is where its fade-in ends; a jump cuts the frame before it
            stop_b = jnp.concatenate([jumps[1:], jnp.zeros((1,), bool)]) | ~observed
            offset = offset + after + _fades(offset, planted, stop_b, blend, reverse=True)
        moved = jnp.any(jnp.abs(offset) > 0, -1)  # [T, 4]
        target = feet + jnp.concatenate([offset, jnp.zeros_like(offset[..., :1])], -1)
        solved = jax.vmap(solve)(qpos, target)
        out = jnp.where(jnp.any(moved, -1)[:, None], solved, qpos)
        # an unobserved frame holds the output of the last observed one before it, as the capture
        # holds the last pose there
        last = jax.lax.cummax(jnp.where(observed, jnp.arange(T), -1))
        out = jnp.where((~observed & (last >= 0))[:, None], out[jnp.maximum(last, 0)], out)
        residual = jnp.linalg.norm(points(out)[0] - target, axis=-1)
        locked = jnp.stack([moved[:, 0] | moved[:, 2], moved[:, 1] | moved[:, 3]], -1)
        return out, locked, residual

    return lock


def lock_padded(lock, qpos, contacts, observed, jumps, multiple: int = 64):
    """``lock`` (jitted :func:`make_foot_lock`) on the frames padded to a multiple of ``multiple``,
    so that clips of many lengths share a few compiled programs; numpy in, numpy out.

    The padding frames are unobserved, so they lock nothing and end every fade: the clip's
    frames come out as without padding."""
    qpos = np.asarray(qpos, np.float32)
    T = qpos.shape[0]
    n = -(-T // multiple) * multiple - T

    def pad(a, value):
        a = np.asarray(a)
        return np.concatenate([a, np.full((n, *a.shape[1:]), value, a.dtype)]) if n else a

    q = np.concatenate([qpos, np.repeat(qpos[-1:], n, 0)]) if n else qpos
    out = lock(q, pad(contacts, False), pad(observed, False), pad(jumps, False))
    return tuple(np.asarray(a)[:T] for a in out)

