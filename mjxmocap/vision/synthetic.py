"""Synthetic 2D detections of bank motions, for training the lifting models.

One training pair is a window of a bank motion (world frame), a random
static camera looking at it (``camera.sample_camera``), the landmarks
projected to pixels and corrupted by a detector noise model, and the target
motion in the camera frame (``features.motion_to_camera``)::

    sample = synthesize(key, root_trans, rot6d, offsets, lm_offsets, cfg)
    feats = features.make_features(sample.kp2d, sample.conf, sample.camera)

Everything is pure JAX, jittable with the config closed over (Python values
read at trace time) and vmappable over keys and windows, so a training step
makes its observations on the fly.

Detector noise model (per window of T frames, L landmarks; ``s_t`` is the
person's pixel size in frame t = the larger side of the tight box around the
clean projected landmarks)::

    level            ~ LogU(noise_frac_range)               per window
    z[t, l]          AR(1) over t, rho = hardness_rho, N(0, 1) marginal
    sigma[t, l]      = level * s_t * landmark_scale[l] * exp(hardness_sd * z)
    e[t, l]          = sqrt(jitter_share) * white + sqrt(1 - jitter_share) * AR(1, rho = drift_rho)
    kp[t, l]         = clean + sigma * e + s_t * b[l],   b[l] ~ N(0, bias_frac^2) per window
    conf[t, l]       = sigmoid(conf_bias - conf_slope * z + conf_noise * n),  n ~ N(0, 1)

so the error scales with the person's size in pixels (a detector works in
its own crop), is larger on extremities, has white frame-to-frame jitter
plus slow drift and a per-window systematic offset (e.g. MediaPipe's hip
points sit a few cm from the skeleton's hip joints), and confidences fall
where the error is large (both driven by the same hardness z). Then:

- left-right swaps: each frame with probability ``swap_prob`` swaps the
  l_/r_ labels of one group drawn uniformly from {whole body, arms, legs}
  (the classic detector failure on side and back views);
- missing landmarks, conf = 0: independent drop-outs (``drop_prob`` per
  landmark and frame), occlusions (each landmark with probability
  ``occlusion_prob`` per window is hidden on one contiguous run of
  ``occlusion_len_range`` frames), whole missed frames (``frame_miss_prob``)
  and every landmark outside the image or behind the camera. A missing
  landmark keeps a pixel value (clean + noise x ``missing_noise_frac`` s_t),
  as a detector reports a guess; consumers must use the confidence.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from flax import struct

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera, default_camera_config, in_image, project, project_camera_points, sample_camera
from mjxmocap.vision import features as feat

# Per-landmark noise multiplier by name fragment (first match wins): extremities
# and feet are harder for detectors than the face and shoulders.
_LANDMARK_SCALE = (
    ("nose", 0.6), ("eye", 0.6), ("ear", 0.8), ("shoulder", 1.0), ("elbow", 1.2), ("wrist", 1.5),
    ("hand", 1.8), ("hip", 1.4), ("knee", 1.1), ("ankle", 1.2), ("heel", 1.5), ("toe", 1.5),
)  # fmt: skip
SWAP_GROUPS = ("whole", "arms", "legs")
_GROUP_PARTS = {
    "whole": None,
    "arms": ("shoulder", "elbow", "wrist", "hand"),
    "legs": ("hip", "knee", "ankle", "heel", "toe"),
}


def _landmark_scale() -> tuple[float, ...]:
    out = []
    for name in sk.LANDMARK_NAMES:
        out.append(next(s for frag, s in _LANDMARK_SCALE if frag in name))
    return tuple(out)


def _swap_perms() -> np.ndarray:
    """[3, L] landmark permutations for SWAP_GROUPS."""
    perms = []
    for g in SWAP_GROUPS:
        parts = _GROUP_PARTS[g]
        p = np.arange(sk.NUM_LANDMARKS)
        for i, name in enumerate(sk.LANDMARK_NAMES):
            if parts is None or any(frag in name for frag in parts):
                p[i] = sk.LANDMARK_MIRROR_PERM[i]
        perms.append(p)
    return np.stack(perms).astype(np.int32)


SWAP_PERMS: np.ndarray = _swap_perms()


def default_obs_config() -> ml_collections.ConfigDict:
    """Camera ranges and detector-noise parameters (locked; dotted overrides)."""
    c = ml_collections.ConfigDict()
    c.camera = default_camera_config().copy_and_resolve_references()
    # Per-window noise level, fraction of the person's pixel size, ~ LogU(lo, hi)
    # (0.4-2 % of a 1000 px person = 4-20 px per axis before the landmark scale).
    c.noise_frac_range = (0.004, 0.02)
    c.landmark_scale = _landmark_scale()
    # Hardness z: AR(1) over frames; noise x exp(hardness_sd * z).
    c.hardness_sd = 0.5
    c.hardness_rho = 0.8
    # Share of the noise variance that is white (frame-to-frame jitter); the
    # rest drifts as AR(1) with coefficient drift_rho.
    c.jitter_share = 0.5
    c.drift_rho = 0.9
    # Per-window per-landmark offset ~ N(0, bias_frac^2) x person size.
    c.bias_frac = 0.01
    # conf = sigmoid(conf_bias - conf_slope * z + conf_noise * n): 0.88 at z = 0.
    c.conf_bias = 2.0
    c.conf_slope = 1.0
    c.conf_noise = 0.3
    c.drop_prob = 0.02
    c.occlusion_prob = 0.1
    c.occlusion_len_range = (5, 30)
    c.frame_miss_prob = 0.01
    c.swap_prob = 0.01
    c.missing_noise_frac = 0.1
    c.lock()
    return c


@struct.dataclass
class Synthetic:
    """One synthetic window.

    kp2d [T, L, 2] px and conf [T, L] (the detections), camera, x [T, 147]
    (target, camera frame), kp2d_clean [T, L, 2], missing [T, L] bool,
    swapped [T] bool, person_px [T] (pixel size used for the noise scale).
    """

    kp2d: jax.Array
    conf: jax.Array
    camera: Camera
    x: jax.Array
    kp2d_clean: jax.Array
    missing: jax.Array
    swapped: jax.Array
    person_px: jax.Array


def _ar1(key: jax.Array, shape: tuple[int, ...], rho: float) -> jax.Array:
    """Stationary AR(1) along axis 0 with N(0, 1) marginals: e_t = rho e_{t-1} + sqrt(1 - rho^2) w_t."""
    w = jax.random.normal(key, shape)
    a = float(np.sqrt(1.0 - rho * rho))

    def step(prev, wt):
        e = rho * prev + a * wt
        return e, e

    _, rest = jax.lax.scan(step, w[0], w[1:])
    return jnp.concatenate([w[:1], rest], axis=0)


def person_pixel_size(kp2d: jax.Array) -> jax.Array:
    """[T, L, 2] -> [T]: larger side of the tight box around all landmarks."""
    ext = jnp.max(kp2d, axis=-2) - jnp.min(kp2d, axis=-2)
    return jnp.max(ext, axis=-1)


def detector_noise(
    key: jax.Array, kp2d_clean: jax.Array, in_view: jax.Array, config: ml_collections.ConfigDict
) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
    """Apply the detector noise model (module docstring) to clean pixels.

    Args:
      kp2d_clean: [T, L, 2] pixels; in_view: [T, L] bool (in the image, in front).
    Returns:
      kp2d [T, L, 2], conf [T, L], info {"missing" [T, L] bool,
      "swapped" [T] bool, "person_px" [T], "sigma_px" [T, L]}.
    """
    c = config
    T, L, _ = kp2d_clean.shape
    ks = jax.random.split(key, 12)
    size = person_pixel_size(kp2d_clean)  # [T]
    lo, hi = np.log(c.noise_frac_range[0]), np.log(c.noise_frac_range[1])
    level = jnp.exp(jax.random.uniform(ks[0], (), minval=lo, maxval=hi))
    z = _ar1(ks[1], (T, L), c.hardness_rho)
    scale = jnp.asarray(c.landmark_scale, jnp.float32)
    sigma = level * size[:, None] * scale[None, :] * jnp.exp(c.hardness_sd * z)  # [T, L]
    white = jax.random.normal(ks[2], (T, L, 2))
    drift = _ar1(ks[3], (T, L, 2), c.drift_rho)
    e = np.sqrt(c.jitter_share) * white + np.sqrt(1.0 - c.jitter_share) * drift
    bias = c.bias_frac * jax.random.normal(ks[4], (L, 2))
    kp = kp2d_clean + sigma[..., None] * e + size[:, None, None] * bias[None]
    conf = jax.nn.sigmoid(c.conf_bias - c.conf_slope * z + c.conf_noise * jax.random.normal(ks[5], (T, L)))

    # Left-right swaps of one group per affected frame.
    swapped = jax.random.bernoulli(ks[6], c.swap_prob, (T,))
    group = jax.random.randint(ks[7], (T,), 0, len(SWAP_GROUPS))
    perm = jnp.where(swapped[:, None], jnp.asarray(SWAP_PERMS)[group], jnp.arange(L)[None, :])
    kp = jnp.take_along_axis(kp, perm[..., None], axis=1)
    conf = jnp.take_along_axis(conf, perm, axis=1)
    in_view = jnp.take_along_axis(in_view, perm, axis=1)

    # Missing: drop-outs, one occluded run per chosen landmark, missed frames, out of view.
    drop = jax.random.bernoulli(ks[8], c.drop_prob, (T, L))
    occ_on = jax.random.bernoulli(ks[9], c.occlusion_prob, (L,))
    olo, ohi = c.occlusion_len_range
    ko = jax.random.split(ks[10], 2)
    occ_len = jax.random.randint(ko[0], (L,), olo, ohi + 1)
    occ_start = jax.random.randint(ko[1], (L,), -ohi, T)
    t = jnp.arange(T)[:, None]
    occ = occ_on[None] & (t >= occ_start[None]) & (t < (occ_start + occ_len)[None])
    kf = jax.random.split(ks[11], 2)
    frame_miss = jax.random.bernoulli(kf[0], c.frame_miss_prob, (T,))
    missing = drop | occ | frame_miss[:, None] | ~in_view
    guess = kp + c.missing_noise_frac * size[:, None, None] * jax.random.normal(kf[1], (T, L, 2))
    kp = jnp.where(missing[..., None], guess, kp)
    conf = jnp.where(missing, 0.0, conf)
    return kp, conf, {"missing": missing, "swapped": swapped, "person_px": size, "sigma_px": sigma}


def synthesize(
    key: jax.Array,
    root_trans: jax.Array,
    rot6d: jax.Array,
    offsets,
    landmark_offsets,
    config: ml_collections.ConfigDict | None = None,
) -> Synthetic:
    """One synthetic window from a world motion window (root_trans [T, 3], rot6d [T, 24, 6]).

    ``offsets`` [24, 3] / ``landmark_offsets`` [L, 3] for the motion's shape
    (``features.default_offsets``). The camera looks at the window's mean
    pelvis position.
    """
    cfg = default_obs_config() if config is None else config
    kc, kn = jax.random.split(key)
    cam = sample_camera(kc, jnp.mean(root_trans, axis=0), cfg.camera)
    x = feat.motion_to_camera(root_trans, rot6d, cam)
    _, lm_cam = feat.camera_joints(x, offsets, landmark_offsets)
    # Projection of the camera-frame landmarks = projection of the world ones.
    clean = project_camera_points(cam, lm_cam)
    view = in_image(cam, clean, lm_cam[..., 2])
    kp, conf, info = detector_noise(kn, clean, view, cfg)
    return Synthetic(
        kp2d=kp,
        conf=conf,
        camera=cam,
        x=x,
        kp2d_clean=clean,
        missing=info["missing"],
        swapped=info["swapped"],
        person_px=info["person_px"],
    )


def project_world_landmarks(cam: Camera, landmarks_world: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Pixels [..., L, 2] and in-view mask [..., L] of world landmarks (thin wrapper)."""
    px, depth = project(cam, landmarks_world)
    return px, in_image(cam, px, depth)
