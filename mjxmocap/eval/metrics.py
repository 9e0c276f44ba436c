"""Motion-capture metrics in JAX, as defined in METHOD_NOTES.md ("Metrics").

Every metric takes positions in metres, world frame z up, shaped
``[..., T, J, 3]`` (any leading batch axes), and an optional frame ``mask``
``[..., T]`` (bool or 0/1: frames to count). It reduces over frames and
joints and returns ``[...]``, one value per sequence; lengths are returned
in millimetres unless the name says otherwise. Means over an empty set
(all frames masked, no contact frame...) are 0, not NaN.

Joint ids are arguments with defaults for our 24-joint layout
(``mjxmocap.body.skeleton``): the root is mid-hip, the mean of l_hip and
r_hip; the feet are ``FOOT_JOINTS`` (ankles and toes).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from mjxmocap.body import skeleton as sk

MM = 1000.0
ROOT_JOINTS: tuple[int, ...] = (sk.JOINT_ID["l_hip"], sk.JOINT_ID["r_hip"])
FOOT_JOINTS: tuple[int, ...] = tuple(int(j) for j in sk.FOOT_JOINTS)
_TINY = 1e-12


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def _weights(mask, shape: tuple[int, ...]) -> jax.Array:
    """Float frame weights [..., T] broadcast to the leading ``shape``."""
    if mask is None:
        return jnp.ones(shape, jnp.float32)
    return jnp.broadcast_to(jnp.asarray(mask, jnp.float32), shape)


def _wmean(values: jax.Array, w: jax.Array) -> jax.Array:
    """Weighted mean over the last ``w.ndim - batch`` axes: values [..., T, *K], w [..., T]."""
    extra = values.ndim - w.ndim
    w = jnp.broadcast_to(w.reshape(w.shape + (1,) * extra), values.shape)
    axes = tuple(range(w.ndim - extra - 1, w.ndim))
    return jnp.sum(values * w, axes) / jnp.maximum(jnp.sum(w, axes), _TINY)


def _pair_weights(w: jax.Array, k: int) -> jax.Array:
    """Weights of k-th differences: frame t counts if frames t..t+k all count."""
    out = w[..., : w.shape[-1] - k]
    for i in range(1, k + 1):
        out = out * w[..., i : w.shape[-1] - k + i]
    return out


def root_position(x: jax.Array, root_joints: Sequence[int] = ROOT_JOINTS) -> jax.Array:
    """Root [..., T, 3] = mean of the root joints (mid-hip by default)."""
    return jnp.mean(x[..., jnp.asarray(root_joints), :], axis=-2)


def root_align(x: jax.Array, root_joints: Sequence[int] = ROOT_JOINTS) -> jax.Array:
    return x - root_position(x, root_joints)[..., None, :]


def similarity_transform(
    src: jax.Array, dst: jax.Array, weights: jax.Array | None = None, with_scale: bool = True
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Least-squares s, R, t with ``s R src + t ~ dst`` (Umeyama 1991).

    Args:
      src, dst: [..., N, 3]. weights: optional [..., N] point weights.
      with_scale: False for a rigid fit (s = 1).
    Returns:
      s [...], R [..., 3, 3] (a proper rotation: det = +1, reflections are
      fixed by flipping the least singular direction), t [..., 3].
    """
    if weights is None:
        weights = jnp.ones(src.shape[:-1], src.dtype)
    w = weights / jnp.maximum(jnp.sum(weights, -1, keepdims=True), _TINY)
    mu_s = jnp.sum(w[..., None] * src, -2)
    mu_d = jnp.sum(w[..., None] * dst, -2)
    xs, xd = src - mu_s[..., None, :], dst - mu_d[..., None, :]
    cov = jnp.einsum("...n,...ni,...nj->...ij", w, xd, xs)  # sum w dst src^T
    u, sv, vt = jnp.linalg.svd(cov)
    d = jnp.sign(jnp.linalg.det(u @ vt))
    d = jnp.where(d == 0, 1.0, d)
    fix = jnp.stack([jnp.ones_like(d), jnp.ones_like(d), d], -1)
    R = jnp.einsum("...ij,...j,...jk->...ik", u, fix, vt)
    if with_scale:
        var_s = jnp.sum(w * jnp.sum(xs * xs, -1), -1)
        s = jnp.sum(sv * fix, -1) / jnp.maximum(var_s, _TINY)
    else:
        s = jnp.ones(src.shape[:-2], src.dtype)
    t = mu_d - s[..., None] * jnp.einsum("...ij,...j->...i", R, mu_s)
    return s, R, t


def apply_similarity(s: jax.Array, R: jax.Array, t: jax.Array, x: jax.Array) -> jax.Array:
    """s R x + t for x [..., N, 3] and s [...], R [..., 3, 3], t [..., 3]."""
    return s[..., None, None] * jnp.einsum("...ij,...nj->...ni", R, x) + t[..., None, :]


def _joint_dist(a: jax.Array, b: jax.Array) -> jax.Array:
    return jnp.linalg.norm(a - b, axis=-1)


# ---------------------------------------------------------------------------
# Pose accuracy
# ---------------------------------------------------------------------------
def mpjpe(pred: jax.Array, gt: jax.Array, mask=None, root_joints: Sequence[int] = ROOT_JOINTS) -> jax.Array:
    """Mean per-joint position error after aligning the roots, mm [...]."""
    d = _joint_dist(root_align(pred, root_joints), root_align(gt, root_joints))
    return MM * _wmean(d, _weights(mask, d.shape[:-1]))


def pa_mpjpe(pred: jax.Array, gt: jax.Array, mask=None) -> jax.Array:
    """MPJPE after a per-frame similarity (Procrustes) alignment of pred to gt, mm."""
    s, R, t = similarity_transform(pred, gt)
    d = _joint_dist(apply_similarity(s, R, t, pred), gt)
    return MM * _wmean(d, _weights(mask, d.shape[:-1]))


def pck(
    pred: jax.Array, gt: jax.Array, threshold: float = 0.150, mask=None, root_joints: Sequence[int] = ROOT_JOINTS
) -> jax.Array:
    """Share in [0, 1] (not %) of root-aligned joints within ``threshold`` metres (PCK@150mm)."""
    d = _joint_dist(root_align(pred, root_joints), root_align(gt, root_joints))
    return _wmean((d <= threshold).astype(jnp.float32), _weights(mask, d.shape[:-1]))


def w_mpjpe(pred: jax.Array, gt: jax.Array, mask=None, num_align_frames: int = 2) -> jax.Array:
    """World MPJPE (WHAM / GVHMR W-MPJPE), mm.

    One rigid transform (no scale) fitted on all joints of the first
    ``num_align_frames`` frames (masked frames excluded) is applied to the
    whole prediction; no root alignment. Papers report it on 100-frame
    chunks: split the sequence before calling.
    """
    w = _weights(mask, pred.shape[:-2])
    n, J = num_align_frames, pred.shape[-2]
    flat = lambda x: x[..., :n, :, :].reshape(x.shape[:-3] + (n * J, 3))
    pw = jnp.repeat(w[..., :n], J, axis=-1)
    s, R, t = similarity_transform(flat(pred), flat(gt), pw, with_scale=False)
    aligned = apply_similarity(s, R, t, pred.reshape(pred.shape[:-3] + (-1, 3))).reshape(pred.shape)
    return MM * _wmean(_joint_dist(aligned, gt), w)


def wa_mpjpe(pred: jax.Array, gt: jax.Array, mask=None) -> jax.Array:
    """World-aligned MPJPE: one similarity transform fitted on the whole chunk, mm."""
    w = _weights(mask, pred.shape[:-2])
    J = pred.shape[-2]
    flat = lambda x: x.reshape(x.shape[:-3] + (-1, 3))
    s, R, t = similarity_transform(flat(pred), flat(gt), jnp.repeat(w, J, axis=-1))
    aligned = apply_similarity(s, R, t, flat(pred)).reshape(pred.shape)
    return MM * _wmean(_joint_dist(aligned, gt), w)


def root_trajectory_error(
    pred: jax.Array, gt: jax.Array, mask=None, root_joints: Sequence[int] = ROOT_JOINTS, relative: bool = False
) -> jax.Array:
    """Root (mid-hip) trajectory error after a rigid fit of the whole trajectory.

    Returns the mean root distance in mm, or with ``relative=True`` WHAM's
    RTE: that mean divided by the length of the ground-truth root path, in %.
    """
    w = _weights(mask, pred.shape[:-2])
    rp, rg = root_position(pred, root_joints), root_position(gt, root_joints)
    s, R, t = similarity_transform(rp, rg, w, with_scale=False)
    err = _wmean(_joint_dist(apply_similarity(s, R, t, rp), rg), w)
    if not relative:
        return MM * err
    step = _joint_dist(rg[..., 1:, :], rg[..., :-1, :]) * _pair_weights(w, 1)
    return 100.0 * err / jnp.maximum(jnp.sum(step, -1), _TINY)


# ---------------------------------------------------------------------------
# Smoothness and physical plausibility
# ---------------------------------------------------------------------------
def speed_error(pred: jax.Array, gt: jax.Array, mask=None) -> tuple[jax.Array, jax.Array]:
    """PhysCap (e_s, sigma_s), mm per frame.

    Mean and (population) std over joints and frame pairs of
    | ||pred[t+1] - pred[t]|| - ||gt[t+1] - gt[t]|| |, world positions as
    given (no alignment). A pair counts when both frames count.
    """
    sp = _joint_dist(pred[..., 1:, :, :], pred[..., :-1, :, :])
    sg = _joint_dist(gt[..., 1:, :, :], gt[..., :-1, :, :])
    e = MM * jnp.abs(sp - sg)
    w = _pair_weights(_weights(mask, pred.shape[:-2]), 1)
    mean = _wmean(e, w)
    var = _wmean((e - mean[..., None, None]) ** 2, w)
    return mean, jnp.sqrt(var)


def foot_height_error(pred: jax.Array, gt: jax.Array, mask=None, foot_joints: Sequence[int] = FOOT_JOINTS) -> jax.Array:
    """e_fz: mean |z_pred - z_gt| over the foot joints, mm."""
    idx = jnp.asarray(foot_joints)
    e = jnp.abs(pred[..., idx, 2] - gt[..., idx, 2])
    return MM * _wmean(e, _weights(mask, pred.shape[:-2]))


def tracking_success(sim: jax.Array, ref: jax.Array, threshold: float = 0.5, mask=None) -> tuple[jax.Array, jax.Array]:
    """UHC / PHC success: fails at the first frame whose mean body distance > threshold (m).

    Args:
      sim, ref: [..., T, B, 3] simulated and reference body positions.
    Returns:
      success [...] bool, first_fail [...] int32: the first failing frame, or
      T when the sequence never fails (so it is also the number of frames
      tracked). Masked frames cannot fail.
    """
    d = jnp.mean(_joint_dist(sim, ref), -1)
    fail = (d > threshold) & (_weights(mask, d.shape) > 0)
    any_fail = jnp.any(fail, -1)
    first = jnp.where(any_fail, jnp.argmax(fail, -1), d.shape[-1]).astype(jnp.int32)
    return ~any_fail, first


def jitter(x: jax.Array, fps: float = 30.0, mask=None) -> jax.Array:
    """Mean norm of the third difference x fps^3, in m/s^3.

    WHAM / GVHMR tables use units of 10 m/s^3: divide by 10 to compare.
    """
    d3 = x[..., 3:, :, :] - 3 * x[..., 2:-1, :, :] + 3 * x[..., 1:-2, :, :] - x[..., :-3, :, :]
    w = _pair_weights(_weights(mask, x.shape[:-2]), 3)
    return _wmean(jnp.linalg.norm(d3, axis=-1), w) * fps**3


def foot_sliding(
    pred: jax.Array,
    ref: jax.Array,
    mask=None,
    foot_joints: Sequence[int] = FOOT_JOINTS,
    contact_threshold: float = 0.01,
) -> jax.Array:
    """Mean horizontal (xy) displacement of a predicted foot per frame, mm.

    Counted over (foot, frame pair t -> t+1) where the *reference* foot moves
    less than ``contact_threshold`` metres (3D), i.e. should be planted.
    """
    idx = jnp.asarray(foot_joints)
    p, r = pred[..., idx, :], ref[..., idx, :]
    still = _joint_dist(r[..., 1:, :, :], r[..., :-1, :, :]) < contact_threshold
    slide = _joint_dist(p[..., 1:, :, :2], p[..., :-1, :, :2])
    w = _pair_weights(_weights(mask, pred.shape[:-2]), 1)[..., None] * still
    return MM * jnp.sum(slide * w, (-2, -1)) / jnp.maximum(jnp.sum(w, (-2, -1)), _TINY)


def ground_penetration(
    x: jax.Array,
    mask=None,
    foot_joints: Sequence[int] | None = FOOT_JOINTS,
    ground_z: float = 0.0,
    threshold: float = 0.005,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Ground penetration: (mean depth mm, max depth mm, frequency in [0, 1]).

    Per frame, depth = max(0, ground_z - lowest z among the points); the mean
    is over all counted frames (0 where nothing penetrates, as PhysDiff), the
    frequency is the share of frames with depth > ``threshold`` (5 mm).
    Points are ``x[..., foot_joints, :]`` (all of x when ``foot_joints`` is
    None). Joint centres sit above the sole (ankles ~8 cm): pass sole points
    (heel / toe landmarks, mesh vertices) or shift ``ground_z`` by the sole
    height for a physical reading.
    """
    pts = x if foot_joints is None else x[..., jnp.asarray(foot_joints), :]
    depth = jnp.maximum(ground_z - jnp.min(pts[..., 2], -1), 0.0)
    w = _weights(mask, depth.shape)
    mean = MM * _wmean(depth, w)
    mx = MM * jnp.max(depth * (w > 0), -1)
    freq = _wmean((depth > threshold).astype(jnp.float32), w)
    return mean, mx, freq


def reference_contact(
    ref: jax.Array,
    foot_joints: Sequence[int] = FOOT_JOINTS,
    speed_threshold: float = 0.01,
    height_threshold: float | None = 0.15,
    ground_z: float = 0.0,
) -> jax.Array:
    """[..., T] bool: some reference foot is planted in frame t.

    Planted = moves less than ``speed_threshold`` metres to the next frame
    (the last frame reuses the previous step) and, unless
    ``height_threshold`` is None, is lower than ground_z + height_threshold.
    """
    f = ref[..., jnp.asarray(foot_joints), :]
    step = _joint_dist(f[..., 1:, :, :], f[..., :-1, :, :])
    step = jnp.concatenate([step, step[..., -1:, :]], -2)
    planted = step < speed_threshold
    if height_threshold is not None:
        planted = planted & (f[..., 2] < ground_z + height_threshold)
    return jnp.any(planted, -1)


def floating(x: jax.Array, contact: jax.Array, mask=None, ground_z: float = 0.0) -> jax.Array:
    """Mean height of the lowest point above ground on reference-contact frames, mm.

    Args:
      x: [..., T, N, 3] body points (all are searched for the lowest).
      contact: [..., T] bool, e.g. :func:`reference_contact` of the reference.
      ground_z: height of the lowest point when truly touching (0 for mesh /
        sole points; raise it for joint centres).
    """
    height = jnp.maximum(jnp.min(x[..., 2], -1) - ground_z, 0.0)
    w = _weights(mask, height.shape) * jnp.asarray(contact, jnp.float32)
    return MM * _wmean(height, w)


def motion_metrics(pred: jax.Array, gt: jax.Array, fps: float = 30.0, mask=None) -> dict[str, jax.Array]:
    """The kinematic metrics above with default arguments, as a dict of [...] arrays."""
    e_s, sigma_s = speed_error(pred, gt, mask)
    return {
        "mpjpe_mm": mpjpe(pred, gt, mask),
        "pa_mpjpe_mm": pa_mpjpe(pred, gt, mask),
        "pck150": pck(pred, gt, mask=mask),
        "w_mpjpe_mm": w_mpjpe(pred, gt, mask),
        "wa_mpjpe_mm": wa_mpjpe(pred, gt, mask),
        "rte_percent": root_trajectory_error(pred, gt, mask, relative=True),
        "e_s_mm": e_s,
        "sigma_s_mm": sigma_s,
        "e_fz_mm": foot_height_error(pred, gt, mask),
        "jitter_m_s3": jitter(pred, fps, mask),
        "foot_sliding_mm": foot_sliding(pred, gt, mask),
    }
