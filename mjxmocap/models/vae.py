"""Probabilistic lifting VAE: 2D detection features -> per-frame gaussians over the motion.

    init, encode, decode = make_vae(config)
    params = init(key)
    mu, sigma = encode(params, feats)          # feats [B, T, F] -> [B, T, 147] each
    x = decode(params, mu + sigma * eps, feats)  # a motion [B, T, 147]

Design decisions
----------------
- The latent IS the motion. ``x`` [T, 147] is the camera-frame motion of
  ``vision.features`` (24 local 6D rotations, root orientation in the camera
  frame, + pelvis position in the camera frame, metres). The encoder outputs
  a per-frame, per-dimension gaussian N(mu, sigma) over ``x`` itself:
  ``mu`` is the mean motion and ``sigma`` its std in motion units. This is
  what the denoiser's forward process samples from (eps ~ N(mu, sigma),
  METHOD_NOTES step 3), as in the reference code (latent 147 = 24 x 6D + 3).
- Encoder: per-frame Dense -> ``gru_layers`` bidirectional GRUs over the
  window -> per-frame heads. Every frame sees the whole window, which the
  lifting needs (depth, occluded limbs, and left-right swaps are resolved by
  context). The translation head is parametrised around the CLIFF box: with
  box info (bx, by, b) = ((u - cx) / fx, (v - cy) / fy, size / fx), the
  depth is z = (z_ref / b) exp(dz) and x = (bx + dx) z, y = (by + dy) z, so
  the network predicts only small corrections (dx, dy, dz); ``sigma`` for
  the translation is predicted directly in metres.
- Decoder: a per-frame MLP on [z, features] whose output is a residual on z
  (last layer zero-initialised, so decode = identity at init). It turns a
  sample into a cleaner motion (e.g. undoing noise the features contradict).
  The loss is applied both to the decoded sample and, with weight
  ``loss.w_raw``, to the raw sample z itself: the raw term keeps samples of
  N(mu, sigma) good motions on their own (the denoiser uses them without the
  decoder) and calibrates sigma against the KL term (E||z - x||^2 =
  ||mu - x||^2 + sigma^2), so the decoder cannot make sigma meaningless by
  ignoring z.
- KL is against a fixed broad prior over motions, per dimension: rotations
  N(identity 6D, ``prior_rot_sigma``^2), translation N(``prior_trans_mu``,
  ``prior_trans_sigma``^2) (a person 2-8 m in front of the camera), not
  N(0, I) in raw units, which would pull every depth towards the lens.
- Losses (all squared errors, means over frames and windows): 6D rotation,
  camera-frame translation, root-relative joints via FK, 2D reprojection of
  the landmarks in the full image's camera (confidence-weighted, pixel error
  divided by the person's box size), and beta x KL.
"""

from __future__ import annotations

from collections.abc import Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera, project_camera_points
from mjxmocap.vision import features as feat

MOTION_DIM = feat.MOTION_DIM
_EPS = 1e-12


def default_config() -> ml_collections.ConfigDict:
    """Model and loss configuration (locked; dotted overrides)."""
    c = ml_collections.ConfigDict()
    # 48 frames at 30 fps = 1.6 s: more than one gait cycle (~1.1 s), enough
    # context for depth and occlusions; the denoiser's attention costs T^2,
    # and the capture pipeline overlaps windows anyway.
    c.window = 48
    c.feature_dim = feat.FEATURE_DIM
    c.hidden = 256
    c.gru_layers = 2
    c.dec_hidden = 256
    c.dec_layers = 2
    c.sigma_init = 0.05
    c.sigma_min = 1e-3
    # Box side in metres that maps to the depth prior z = z_ref * fx / box_px
    # (BBOX_SCALE x a standing adult's extent).
    c.z_ref = 2.0
    c.prior_rot_sigma = 1.0
    c.prior_trans_mu = (0.0, 0.0, 5.0)
    c.prior_trans_sigma = (2.0, 2.0, 3.0)
    c.loss = ml_collections.ConfigDict()
    c.loss.w_rot = 1.0
    c.loss.w_trans = 1.0
    c.loss.w_joints = 10.0
    c.loss.w_2d = 10.0
    c.loss.w_raw = 1.0
    c.loss.beta = 1e-3
    # Depth floor for the reprojection (a prediction behind the lens must not blow up).
    c.loss.min_depth = 0.3
    c.lock()
    return c


def _inv_softplus(y: float) -> float:
    return float(np.log(np.expm1(y)))


class _VAE(nn.Module):
    hidden: int
    gru_layers: int
    dec_hidden: int
    dec_layers: int
    sigma_init: float
    sigma_min: float
    z_ref: float

    def setup(self):
        self.inp = nn.Dense(self.hidden)
        self.grus = [
            nn.Bidirectional(nn.RNN(nn.GRUCell(self.hidden)), nn.RNN(nn.GRUCell(self.hidden)))
            for _ in range(self.gru_layers)
        ]
        self.mid = nn.Dense(self.hidden)
        self.mu_head = nn.Dense(MOTION_DIM, kernel_init=nn.initializers.variance_scaling(0.01, "fan_in", "normal"))
        self.sigma_head = nn.Dense(
            MOTION_DIM,
            kernel_init=nn.initializers.zeros,
            bias_init=nn.initializers.constant(_inv_softplus(self.sigma_init - self.sigma_min)),
        )
        self.dec = [nn.Dense(self.dec_hidden) for _ in range(self.dec_layers)]
        self.dec_out = nn.Dense(MOTION_DIM, kernel_init=nn.initializers.zeros)

    def encode(self, feats: jax.Array) -> tuple[jax.Array, jax.Array]:
        h = nn.gelu(self.inp(feats))
        for gru in self.grus:
            h = gru(h)
        h = nn.gelu(self.mid(h))
        raw = self.mu_head(h)
        rot6d = raw[..., : feat.MOTION_ROT_DIM] + jnp.tile(jnp.array([1.0, 0, 0, 0, 1, 0]), sk.NUM_JOINTS)
        dx, dy, dz = raw[..., -3], raw[..., -2], raw[..., -1]
        bbox = feats[..., feat.FEATURE_SLICES["bbox"]]
        z = self.z_ref / jnp.maximum(bbox[..., 2], 0.02) * jnp.exp(jnp.clip(dz, -3.0, 3.0))
        trans = jnp.stack([(bbox[..., 0] + dx) * z, (bbox[..., 1] + dy) * z, z], -1)
        mu = jnp.concatenate([rot6d, trans], -1)
        sigma = nn.softplus(self.sigma_head(h)) + self.sigma_min
        return mu, sigma

    def decode(self, z: jax.Array, feats: jax.Array) -> jax.Array:
        h = jnp.concatenate([z, feats], -1)
        for d in self.dec:
            h = nn.gelu(d(h))
        return z + self.dec_out(h)

    def __call__(self, feats):
        mu, sigma = self.encode(feats)
        return self.decode(mu, feats), sigma


def make_vae(config: ml_collections.ConfigDict | None = None) -> tuple[Callable, Callable, Callable]:
    """Pure functions (init, encode, decode).

    - ``init(key) -> params``
    - ``encode(params, feats [..., T, F]) -> (mu, sigma)`` each [..., T, 147]
    - ``decode(params, z [..., T, 147], feats [..., T, F]) -> x [..., T, 147]``

    Leading axes are optional (a single window [T, F] works). T is free;
    the model is trained at ``config.window``.
    """
    c = default_config() if config is None else config
    module = _VAE(c.hidden, c.gru_layers, c.dec_hidden, c.dec_layers, c.sigma_init, c.sigma_min, c.z_ref)

    def _batched(fn):
        def wrapped(params, *arrays):
            squeeze = arrays[-1].ndim == 2
            if squeeze:
                arrays = tuple(a[None] for a in arrays)
            lead = arrays[-1].shape[:-2]
            arrays = tuple(a.reshape(-1, *a.shape[-2:]) for a in arrays)
            out = fn(params, *arrays)
            out = jax.tree.map(lambda o: o.reshape(*lead, *o.shape[-2:]), out)
            return jax.tree.map(lambda o: o[0], out) if squeeze else out

        return wrapped

    # Jitted here because eager flax init / apply dispatches (and compiles) op
    # by op, which costs tens of seconds on CPU; inside a caller's jit they inline.
    @jax.jit
    def init(key: jax.Array):
        return module.init(key, jnp.zeros((1, c.window, c.feature_dim), jnp.float32))

    @jax.jit
    @_batched
    def encode(params, feats):
        return module.apply(params, feats, method=_VAE.encode)

    @jax.jit
    @_batched
    def decode(params, z, feats):
        return module.apply(params, z, feats, method=_VAE.decode)

    return init, encode, decode


def sample(key: jax.Array, mu: jax.Array, sigma: jax.Array) -> jax.Array:
    """z = mu + sigma * eps, eps ~ N(0, I) (reparameterised)."""
    return mu + sigma * jax.random.normal(key, mu.shape, mu.dtype)


# ---------------------------------------------------------------------------
# Losses
# ---------------------------------------------------------------------------
def kl_divergence(mu: jax.Array, sigma: jax.Array, prior_mu=0.0, prior_sigma=1.0) -> jax.Array:
    """KL(N(mu, sigma^2) || N(m, s^2)) summed over the last axis [..., D] -> [...].

    Per dimension: log(s / sigma) + (sigma^2 + (mu - m)^2) / (2 s^2) - 1/2.
    """
    s = jnp.asarray(prior_sigma, mu.dtype)
    d = (mu - jnp.asarray(prior_mu, mu.dtype)) / s
    r = sigma / s
    return jnp.sum(0.5 * (r * r + d * d) - jnp.log(r) - 0.5, axis=-1)


def prior(config: ml_collections.ConfigDict) -> tuple[np.ndarray, np.ndarray]:
    """Prior mean and std over x [147] (see module docstring)."""
    mu = np.concatenate([np.tile([1.0, 0, 0, 0, 1, 0], sk.NUM_JOINTS), np.asarray(config.prior_trans_mu)])
    sd = np.concatenate([np.full(feat.MOTION_ROT_DIM, config.prior_rot_sigma), np.asarray(config.prior_trans_sigma)])
    return mu.astype(np.float32), sd.astype(np.float32)


def _project(cam: Camera, pts: jax.Array, min_depth: float) -> jax.Array:
    """Camera-frame points [B, T, L, 3] -> pixels [B, T, L, 2] for a batch of cameras [B]."""
    pts = pts.at[..., 2].set(jnp.maximum(pts[..., 2], min_depth))
    return jax.vmap(project_camera_points)(cam, pts)


def reconstruction_terms(
    x_pred: jax.Array,
    x_gt: jax.Array,
    kp2d: jax.Array,
    conf: jax.Array,
    camera: Camera,
    box_px: jax.Array,
    offsets,
    landmark_offsets,
    min_depth: float = 0.3,
) -> dict[str, jax.Array]:
    """Unweighted reconstruction terms per window [B], zero for a perfect prediction.

    Args:
      x_pred, x_gt: [B, T, 147]; kp2d: [B, T, L, 2] 2D targets (px);
      conf: [B, T, L] weights; camera: batch of B cameras; box_px: [B, T]
      the person's box size in pixels (normaliser of the 2D error).
    Returns (each [B]):
      rot: mean squared 6D error per entry; trans: mean squared pelvis error
      (m^2, camera frame); joints: mean squared root-relative joint error
      (m^2 per joint); reproj: confidence-weighted mean of
      ||(pi(landmark) - kp2d) / box_px||^2.
    """
    B = x_pred.shape[0]
    rp, tp = feat.unpack_motion(x_pred)
    rg, tg = feat.unpack_motion(x_gt)
    rot_term = jnp.mean((rp - rg) ** 2, axis=(1, 2, 3))
    trans_term = jnp.mean(jnp.sum((tp - tg) ** 2, -1), -1)
    # One FK for prediction and target: a single copy of the joint chain in the graph.
    j, lms = feat.camera_joints(jnp.concatenate([x_pred, x_gt]), offsets, landmark_offsets)
    jp, jg, lp = j[:B], jax.lax.stop_gradient(j[B:]), lms[:B]
    rel = (jp - jp[..., :1, :]) - (jg - jg[..., :1, :])
    joints_term = jnp.mean(jnp.sum(rel**2, -1), axis=(1, 2))
    px = _project(camera, lp, min_depth)
    e = (px - kp2d) / jnp.maximum(box_px, 1.0)[..., None, None]
    reproj = jnp.sum(conf * jnp.sum(e**2, -1), axis=(1, 2)) / jnp.maximum(jnp.sum(conf, axis=(1, 2)), _EPS)
    return {"rot": rot_term, "trans": trans_term, "joints": joints_term, "reproj": reproj}


def make_loss(config: ml_collections.ConfigDict, offsets, landmark_offsets) -> Callable:
    """loss(params, batch, key) -> (total, metrics) for the VAE built from ``config``.

    ``batch``: feats [B, T, F], x [B, T, 147], kp2d [B, T, L, 2] (2D
    targets), conf [B, T, L], camera (B cameras). Offsets are static numpy.
    """
    c = config
    _, encode, decode = make_vae(c)
    pm, ps = prior(c)
    lc = c.loss
    weights = {"rot": lc.w_rot, "trans": lc.w_trans, "joints": lc.w_joints, "reproj": lc.w_2d}
    offsets = np.asarray(offsets, np.float32)
    landmark_offsets = np.asarray(landmark_offsets, np.float32)

    def weighted(terms):
        return sum(weights[k] * terms[k] for k in weights)

    def loss(params, batch, key):
        feats = batch["feats"]
        mu, sigma = encode(params, feats)
        z = sample(key, mu, sigma)
        xd = decode(params, z, feats)
        box_px = feats[..., feat.FEATURE_SLICES["bbox"]][..., 2] * batch["camera"].fx[:, None]
        # Decoded and raw samples in one call (one FK graph), split afterwards.
        two = lambda a: jax.tree.map(lambda v: jnp.concatenate([v, v]), a)
        args = two((batch["x"], batch["kp2d"], batch["conf"], batch["camera"], box_px))
        terms = reconstruction_terms(jnp.concatenate([xd, z]), *args, offsets, landmark_offsets, lc.min_depth)
        B = z.shape[0]
        dec_terms = {k: jnp.mean(v[:B]) for k, v in terms.items()}
        raw_terms = {k: jnp.mean(v[B:]) for k, v in terms.items()}
        kl = jnp.mean(kl_divergence(mu, sigma, pm, ps))
        total = weighted(dec_terms) + lc.w_raw * weighted(raw_terms) + lc.beta * kl
        metrics = {f"dec_{k}": v for k, v in dec_terms.items()}
        metrics.update({f"raw_{k}": v for k, v in raw_terms.items()})
        metrics.update(kl=kl, sigma=jnp.mean(sigma), loss=total)
        return total, metrics

    return loss
