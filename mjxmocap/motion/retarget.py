"""Retarget a :class:`SourceMotion` onto our skeleton (fixed shape).

Steps, per clip:
1. resample the source to the bank rate (30 fps; positions linear, rotations
   slerp);
2. scale it: the root trajectory uniformly by (our leg length) / (source leg
   length), hip to ankle at rest, and each source bone between two mapped
   joints so that the chord matches ours (``proportioned_positions``), so the
   targets have our proportions and the fit only has to match the pose;
3. solve our local rotations (6D) and root translation for all frames at once
   with Adam (optax) on
       w_pos  * weighted squared distance of mapped joints to their targets
     + w_rel  * the same on bone vectors to the nearest mapped ancestor
                (keeps limbs right when the torso proportions differ)
     + w_rot  * ||G_j - S_j A_j||_F^2 for joints with a source rotation (S_j)
                after a rest calibration A_j (Kabsch of rest bone directions)
     + w_acc  * joint accelerations (smoothness)
     + w_prior* ||L_j - I||_F^2 for joints the source does not drive,
   starting from the source rotations (so the optimiser only refines);
4. put the floor at z = 0 from the stance feet (low foot speed);
5. report the mean distance over mapped joints and the median stance sole
   height.

Efficiency: clips are packed end to end into fixed-length sequences
(``pack_length`` frames, padded), so one jitted optimisation (one compile)
serves every clip of every source skeleton; the smoothness term is cut at
clip boundaries. A clip longer than a pack is split across packs (its
smoothness is cut once there).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
from ml_collections import ConfigDict

from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.motion.joint_maps import JointMap, joint_map_for
from mjxmocap.motion.source import (
    SourceMotion,
    forward_kinematics_np,
    resample_linear,
    resample_rotations,
    resample_source,
    uniform_times,
)

J = sk.NUM_JOINTS


def default_config() -> ConfigDict:
    c = ConfigDict()
    c.fps = 30.0
    c.shape = [float(v) for v in sk.DEFAULT_SHAPE]
    c.num_steps = 300
    c.learning_rate = 0.01
    c.pack_length = 2048
    c.w_pos = 1.0
    c.w_rel = 0.5
    c.w_rot = 2e-3
    c.w_acc = 0.1
    c.w_prior = 1e-4
    # Stance: foot point slower than this (m/s) counts as in contact.
    c.stance_speed = 0.3
    c.lock()
    return c


@dataclasses.dataclass(frozen=True)
class Prepared:
    """One clip's optimisation inputs at the bank rate (numpy, float32)."""

    name: str
    targets: np.ndarray  # [T, 24, 3]
    pos_w: np.ndarray  # [24]
    rel_parent: np.ndarray  # [24] nearest position-mapped ancestor, or the joint itself
    rot_targets: np.ndarray  # [T, 24, 3, 3]
    rot_w: np.ndarray  # [24]
    prior_w: np.ndarray  # [24]
    init_rotmats: np.ndarray  # [T, 24, 3, 3]
    init_root: np.ndarray  # [T, 3]
    scale: float


# ---------------------------------------------------------------------------
# Preparation (numpy)
# ---------------------------------------------------------------------------


def _kabsch(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum |R u_i - v_i|^2 over unit directions; [N, 3] each."""
    if len(u) == 1 or np.linalg.matrix_rank(u, tol=1e-3) < 2:
        a, b = u[0], v[0]
        axis = np.cross(a, b)
        s, c = np.linalg.norm(axis), float(np.dot(a, b))
        if s < 1e-9:
            return np.eye(3) if c > 0 else _kabsch_flip(a)
        k = axis / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        ang = np.arctan2(s, c)
        return np.eye(3) + np.sin(ang) * kx + (1 - np.cos(ang)) * kx @ kx
    h = u.T @ v
    uu, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ uu.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ uu.T


def _kabsch_flip(a: np.ndarray) -> np.ndarray:
    perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    perp /= np.linalg.norm(perp)
    return 2 * np.outer(perp, perp) - np.eye(3)


def _mapped_descendants(j: int, mapped: set[int]) -> list[int]:
    out = []
    for c in sk.children(j):
        out.extend([c] if c in mapped else _mapped_descendants(c, mapped))
    return out


def leg_length(rest: np.ndarray, legs: list[tuple[int, int, int]]) -> float:
    return float(np.mean([np.linalg.norm(rest[k] - rest[h]) + np.linalg.norm(rest[a] - rest[k]) for h, k, a in legs]))


def calibrate(jmap: JointMap, src: SourceMotion, our_rest: np.ndarray) -> np.ndarray:
    """Rest calibration A [24, 3, 3]: our rest bone directions -> the source's, per rotation-mapped joint.

    With S_j the source joint's rotation relative to its rest, G_j = S_j A_j
    makes our bones point where the source's do. Joints without a mapped
    descendant inherit their parent's A (e.g. our hand under a forearm).
    """
    if src.rest_positions is None:
        raise ValueError(f"{src.name}: rotation targets need the source rest pose")
    pos_src = {sk.JOINT_ID[o]: spec for o, spec, _ in jmap.positions}
    rot_src = {sk.JOINT_ID[o]: src.index(s) for o, s in jmap.rotations}
    a = np.tile(np.eye(3), (J, 1, 1))
    for j in range(J):
        parent_a = a[sk.PARENTS[j]] if j > 0 else np.eye(3)
        if j not in rot_src:
            a[j] = parent_a
            continue
        desc = _mapped_descendants(j, set(pos_src))
        if not desc:
            a[j] = parent_a
            continue
        u = np.array([our_rest[d] - our_rest[j] for d in desc])
        v = np.array([_spec_points(src, pos_src[d], src.rest_positions) - src.rest_positions[rot_src[j]] for d in desc])
        keep = (np.linalg.norm(u, axis=1) > 1e-6) & (np.linalg.norm(v, axis=1) > 1e-6)
        if not np.any(keep):
            a[j] = parent_a
            continue
        u = u[keep] / np.linalg.norm(u[keep], axis=1, keepdims=True)
        v = v[keep] / np.linalg.norm(v[keep], axis=1, keepdims=True)
        a[j] = _kabsch(u, v)
    return a


def _spec_points(src: SourceMotion, spec, positions: np.ndarray) -> np.ndarray:
    """Source point [..., 3] for a map entry: one joint or a blend ((joint, fraction), ...)."""
    if isinstance(spec, str):
        return positions[..., src.index(spec), :]
    return sum(f * positions[..., src.index(n), :] for n, f in spec)


def _primary(spec) -> str:
    return spec if isinstance(spec, str) else spec[0][0]


def bone_factors(src: SourceMotion, jmap: JointMap, our_rest: np.ndarray, global_scale: float) -> np.ndarray:
    """Per source joint c, the factor on its bone (parent(c) -> c) that gives the source our proportions.

    For each position-mapped joint j of ours and its nearest mapped ancestor a
    (anchors of weight 0 included), the source bones on the path s(a) -> s(j)
    are scaled by |our_rest[j] - our_rest[a]| / |src_rest[s(j)] - src_rest[s(a)]|
    (averaged where paths share bones). Other bones inherit their parent's
    factor; the root's children default to ``global_scale``.
    """
    rest = src.rest_positions
    mapped = {sk.JOINT_ID[o]: spec for o, spec, _ in jmap.positions}
    acc: dict[int, list[float]] = {}
    for j, spec in mapped.items():
        a = sk.PARENTS[j]
        while a >= 0 and a not in mapped:
            a = sk.PARENTS[a]
        if a < 0:
            continue
        sj, sa = src.index(_primary(spec)), src.index(_primary(mapped[a]))
        path, c = [], sj
        while c > sa:
            path.append(c)
            c = src.parents[c]
        if c != sa:
            continue  # s(a) is not an ancestor of s(j) in the source tree
        d_src = np.linalg.norm(_spec_points(src, spec, rest) - _spec_points(src, mapped[a], rest))
        if d_src < 1e-6:
            continue
        f = np.linalg.norm(our_rest[j] - our_rest[a]) / d_src
        for c in path:
            acc.setdefault(c, []).append(f)
    fac = np.full(len(src.joint_names), global_scale)
    for c in range(1, len(fac)):
        fac[c] = np.mean(acc[c]) if c in acc else (fac[src.parents[c]] if src.parents[c] > 0 else global_scale)
    return fac


def proportioned_positions(src: SourceMotion, factors: np.ndarray, global_scale: float) -> np.ndarray:
    """Source joints [T, J, 3] rebuilt bone by bone with each bone vector scaled by its factor."""
    p = src.positions.astype(np.float64)
    out = np.empty_like(p)
    out[:, 0] = p[:, 0] * global_scale
    for c in range(1, p.shape[1]):
        par = src.parents[c]
        out[:, c] = out[:, par] + factors[c] * (p[:, c] - p[:, par])
    return out


def prepare(src: SourceMotion, config: ConfigDict | None = None, jmap: JointMap | None = None) -> Prepared:
    """Targets, weights and initial solution for one clip (resampled to config.fps)."""
    config = config or default_config()
    jmap = jmap or joint_map_for(src.meta.get("skeleton", ""))
    src = resample_source(src, config.fps)
    shape = np.asarray(config.shape)
    offsets = sk.scaled_offsets(shape)
    our_rest = sk.rest_positions(shape)
    if src.rest_positions is None:
        raise ValueError(f"{src.name}: SourceMotion needs rest_positions to be scaled")
    legs_src = [tuple(src.index(n) for n in leg) for leg in jmap.legs]
    legs_ours = [tuple(sk.JOINT_ID[n] for n in ("l_hip", "l_knee", "l_ankle")),
                 tuple(sk.JOINT_ID[n] for n in ("r_hip", "r_knee", "r_ankle"))]
    scale = leg_length(our_rest, legs_ours) / leg_length(src.rest_positions, legs_src)
    src_pos = proportioned_positions(src, bone_factors(src, jmap, our_rest, scale), scale)

    t = src.num_frames
    targets = np.zeros((t, J, 3), np.float32)
    pos_w = np.zeros(J, np.float32)
    for o, spec, w in jmap.positions:
        if w > 0:
            targets[:, sk.JOINT_ID[o]] = _spec_points(src, spec, src_pos)
            pos_w[sk.JOINT_ID[o]] = w
    mapped = set(np.nonzero(pos_w)[0].tolist())
    rel_parent = np.arange(J, dtype=np.int32)
    for j in mapped:
        p = sk.PARENTS[j]
        while p >= 0 and p not in mapped:
            p = sk.PARENTS[p]
        if p >= 0:
            rel_parent[j] = p

    rot_targets = np.tile(np.eye(3, dtype=np.float32), (t, J, 1, 1))
    rot_w = np.zeros(J, np.float32)
    if src.rotations is not None and jmap.rotations:
        a = calibrate(jmap, src, our_rest)
        for o, s in jmap.rotations:
            j = sk.JOINT_ID[o]
            rot_targets[:, j] = src.rotations[:, src.index(s)] @ a[j]
            rot_w[j] = 1.0
    prior_w = (rot_w == 0).astype(np.float32)
    prior_w[0] = 0.0

    # Initial solution: follow the rotation targets (children of undriven joints keep the parent's frame).
    glob = np.empty((t, J, 3, 3), np.float32)
    local = np.empty_like(glob)
    for j in range(J):
        pg = glob[:, sk.PARENTS[j]] if j > 0 else np.eye(3, dtype=np.float32)
        glob[:, j] = rot_targets[:, j] if rot_w[j] > 0 else pg
        local[:, j] = np.swapaxes(pg, -1, -2) @ glob[:, j]
    # numpy FK: eager JAX here would compile every op anew for each clip length.
    fk_pos, _ = forward_kinematics_np(local, np.zeros((t, 3), np.float32), offsets, sk.PARENTS)
    w = pos_w / pos_w.sum()
    init_root = np.einsum("j,tjc->tc", w, targets - fk_pos).astype(np.float32)
    return Prepared(src.name, targets, pos_w, rel_parent, rot_targets, rot_w, prior_w, local, init_root, scale)


# ---------------------------------------------------------------------------
# Optimisation (JAX): one jitted solve over a packed batch of frames
# ---------------------------------------------------------------------------


def make_solver(config: ConfigDict):
    """Return solve(batch) -> (rotmats [L, 24, 3, 3], root [L, 3], joints [L, 24, 3], losses [steps]).

    One compile per pack length.
    """
    offsets = jnp.asarray(sk.scaled_offsets(np.asarray(config.shape)), jnp.float32)
    # Decaying rate: Adam's steps are ~lr whatever the gradient, so a constant
    # rate would leave the solution jittering by ~lr around the optimum.
    opt = optax.adam(optax.cosine_decay_schedule(config.learning_rate, config.num_steps, alpha=0.01))
    eye = jnp.eye(3)

    def loss_fn(params, b):
        rm = rot.rot6d_to_matrix(params["rot6d"])
        pos, glob = kin.forward_kinematics(rm, params["root"], offsets)
        m = b["mask"][:, None]
        wp = b["pos_w"] * m
        e_pos = jnp.sum(wp * jnp.sum((pos - b["targets"]) ** 2, -1)) / jnp.maximum(jnp.sum(wp), 1e-6)
        par = b["rel_parent"]
        bone = pos - jnp.take_along_axis(pos, par[..., None], axis=1)
        bone_t = b["targets"] - jnp.take_along_axis(b["targets"], par[..., None], axis=1)
        e_rel = jnp.sum(wp * jnp.sum((bone - bone_t) ** 2, -1)) / jnp.maximum(jnp.sum(wp), 1e-6)
        wr = b["rot_w"] * m
        e_rot = jnp.sum(wr * jnp.sum((glob - b["rot_targets"]) ** 2, (-1, -2))) / jnp.maximum(jnp.sum(wr), 1e-6)
        acc = pos[2:] - 2 * pos[1:-1] + pos[:-2]
        sm = b["smooth"][1:-1, None]
        e_acc = jnp.sum(sm * jnp.sum(acc**2, -1)) / jnp.maximum(jnp.sum(sm) * J, 1e-6)
        wpr = b["prior_w"] * m
        e_prior = jnp.sum(wpr * jnp.sum((rm - eye) ** 2, (-1, -2))) / jnp.maximum(jnp.sum(m) * J, 1e-6)
        return (config.w_pos * e_pos + config.w_rel * e_rel + config.w_rot * e_rot + config.w_acc * e_acc
                + config.w_prior * e_prior)

    @jax.jit
    def solve(batch):
        params = {"rot6d": rot.matrix_to_rot6d(batch["init_rotmats"]), "root": batch["init_root"]}
        state = opt.init(params)

        def step(carry, _):
            params, state = carry
            loss, g = jax.value_and_grad(loss_fn)(params, batch)
            upd, state = opt.update(g, state, params)
            return (optax.apply_updates(params, upd), state), loss

        (params, _), losses = jax.lax.scan(step, (params, state), None, length=config.num_steps)
        rm = rot.rot6d_to_matrix(params["rot6d"])
        pos, _ = kin.forward_kinematics(rm, params["root"], offsets)
        return rm, params["root"], pos, losses

    return solve


def _pack(preps: list[Prepared], length: int) -> list[tuple[dict, list[tuple[int, int, int, int]]]]:
    """Pack clips into [length]-frame batches. Returns (batch, [(clip, clip_start, pack_start, n)])."""
    packs, cur, used = [], [], 0
    for ci, p in enumerate(preps):
        t, s = p.targets.shape[0], 0
        while s < t:
            if used == length:
                packs.append(cur)
                cur, used = [], 0
            n = min(t - s, length - used)
            cur.append((ci, s, used, n))
            used += n
            s += n
    if cur:
        packs.append(cur)
    out = []
    for segs in packs:
        b = {
            "targets": np.zeros((length, J, 3), np.float32),
            "pos_w": np.zeros((length, J), np.float32),
            "rel_parent": np.tile(np.arange(J, dtype=np.int32), (length, 1)),
            "rot_targets": np.tile(np.eye(3, dtype=np.float32), (length, J, 1, 1)),
            "rot_w": np.zeros((length, J), np.float32),
            "prior_w": np.zeros((length, J), np.float32),
            "init_rotmats": np.tile(np.eye(3, dtype=np.float32), (length, J, 1, 1)),
            "init_root": np.zeros((length, 3), np.float32),
            "mask": np.zeros(length, np.float32),
            "smooth": np.zeros(length, np.float32),
        }
        for ci, s, o, n in segs:
            p = preps[ci]
            sl, ps = slice(o, o + n), slice(s, s + n)
            b["targets"][sl] = p.targets[ps]
            b["pos_w"][sl] = p.pos_w
            b["rel_parent"][sl] = p.rel_parent
            b["rot_targets"][sl] = p.rot_targets[ps]
            b["rot_w"][sl] = p.rot_w
            b["prior_w"][sl] = p.prior_w
            b["init_rotmats"][sl] = p.init_rotmats[ps]
            b["init_root"][sl] = p.init_root[ps]
            b["mask"][sl] = 1.0
            # Acceleration at frame i uses i-1, i, i+1: all three inside this segment.
            b["smooth"][o + 1 : o + n - 1] = 1.0
        out.append((b, segs))
    return out


# ---------------------------------------------------------------------------
# Floor and report
# ---------------------------------------------------------------------------


def sole_heights(pos: np.ndarray, shape=sk.DEFAULT_SHAPE) -> np.ndarray:
    """Lowest sole point per foot [T, 2] (left, right) from joints [T, 24, 3].

    Our ankle sits rest_z(ankle) above the sole and the toe base rest_z(foot)
    (~0.028 m): with a flat or tilted foot the lower of the two estimates is
    the lowest point of the sole (heel or ball).
    """
    rest = sk.rest_positions(shape)
    out = []
    for a, f in (("l_ankle", "l_foot"), ("r_ankle", "r_foot")):
        ia, i_f = sk.JOINT_ID[a], sk.JOINT_ID[f]
        out.append(np.minimum(pos[:, ia, 2] - rest[ia, 2], pos[:, i_f, 2] - rest[i_f, 2]))
    return np.stack(out, -1)


def stance_mask(pos: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """[T, 2] True where the foot (ankle or toe base) moves slower than speed (m/s)."""
    masks = []
    for a, f in (("l_ankle", "l_foot"), ("r_ankle", "r_foot")):
        v = []
        for n in (a, f):
            p = pos[:, sk.JOINT_ID[n]]
            d = np.linalg.norm(np.diff(p, axis=0), axis=-1) * fps
            v.append(np.concatenate([d[:1], np.minimum(d[1:], d[:-1]), d[-1:]]))
        masks.append(np.minimum(v[0], v[1]) < speed)
    return np.stack(masks, -1)


def floor_offset(
    pos: np.ndarray, fps: float, speed: float, shape=sk.DEFAULT_SHAPE, levels_gap: float = 0.05
) -> tuple[float, np.ndarray]:
    """Height to subtract so the stance soles touch z = 0, and the stance mask used.

    Per foot, each contiguous stance segment contributes its lowest sole point
    (the sole touches the floor at least once per contact); the offset is the
    median over segments. When the segments sit on several levels (the 10th
    percentile more than ``levels_gap`` below the median: CMU's playground
    climbs, subject 03's raised terrain), the floor is the lowest level (that
    10th percentile) instead, so feet on raised objects do not push the floor
    up into the air. Without any stance frame (e.g. a flip), the lowest sole
    point of the clip is used.
    """
    h = sole_heights(pos, shape)
    st = stance_mask(pos, fps, speed)
    mins = []
    for k in range(2):
        s = st[:, k].astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], s, [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if b - a >= 2:
                mins.append(h[a:b, k].min())
    if not mins:
        return float(h.min()), st
    med, low = float(np.median(mins)), float(np.percentile(mins, 10))
    return (low if med - low > levels_gap else med), st


def retarget(srcs, config: ConfigDict | None = None, solver=None, jmaps=None) -> list[tuple[kin.Motion, dict]]:
    """Retarget SourceMotions onto our skeleton at config.shape / config.fps.

    Returns, per clip, (Motion, report) with report keys scale,
    retarget_error_mm (mean over mapped joints and frames),
    stance_foot_height_mm (median stance sole height after the floor shift),
    stance_fraction and floor_shift_m.
    """
    config = config or default_config()
    solver = solver or make_solver(config)
    if isinstance(srcs, SourceMotion):
        srcs = [srcs]
    jmaps = jmaps or [None] * len(srcs)
    preps = [prepare(s, config, m) for s, m in zip(srcs, jmaps, strict=True)]
    rotmats = [np.zeros((p.targets.shape[0], J, 3, 3), np.float32) for p in preps]
    roots = [np.zeros((p.targets.shape[0], 3), np.float32) for p in preps]
    joints = [np.zeros((p.targets.shape[0], J, 3), np.float32) for p in preps]
    for batch, segs in _pack(preps, config.pack_length):
        rm, rt, pos, _ = (np.asarray(x) for x in solver(jax.tree.map(jnp.asarray, batch)))
        for ci, s, o, n in segs:
            rotmats[ci][s : s + n] = rm[o : o + n]
            roots[ci][s : s + n] = rt[o : o + n]
            joints[ci][s : s + n] = pos[o : o + n]
    shape = np.asarray(config.shape)
    out = []
    for p, rm, rt, pos in zip(preps, rotmats, roots, joints, strict=True):
        mapped = p.pos_w > 0
        err = np.linalg.norm(pos[:, mapped] - p.targets[:, mapped], axis=-1)
        dz, st = floor_offset(pos, config.fps, config.stance_speed, shape)
        rt = rt - np.array([0.0, 0.0, dz], np.float32)
        pos[..., 2] -= dz
        h = sole_heights(pos, shape)
        stance_h = h[st]
        motion = kin.Motion.from_rotmats(rt, rm, shape=shape, fps=config.fps)
        report = {
            "scale": float(p.scale),
            "retarget_error_mm": float(err.mean() * 1000),
            "retarget_error_p95_mm": float(np.percentile(err, 95) * 1000),
            "stance_foot_height_mm": float(np.median(stance_h) * 1000) if stance_h.size else float("nan"),
            "stance_fraction": float(st.mean()),
            "floor_shift_m": float(dz),
        }
        out.append((motion, report))
    return out


def resample_motion(motion: kin.Motion, fps: float) -> kin.Motion:
    """Resample a Motion to a new rate: root translation linear, rotations slerp."""
    times = uniform_times(motion.num_frames, motion.fps)
    new_times = np.arange(int(np.floor(times[-1] * fps + 1e-6)) + 1) / fps
    root = resample_linear(times, np.asarray(motion.root_trans), new_times)
    rm = resample_rotations(times, np.asarray(motion.rotmats(), np.float64), new_times)
    return kin.Motion.from_rotmats(root, rm, shape=np.asarray(motion.shape), fps=fps)
