"""Reverse-diffusion denoiser over a window of camera-frame motion, and its sampler.

    init, apply = make_denoiser(config)
    params = init(key)
    x0_hat = apply(params, x_t, t, feats, grad, mu)      # [B, T, 147]

    schedule = make_schedule(5)
    sample = make_sampler(apply, schedule, num_steps=5, guidance_steps=2)
    x, aux = sample(params, key, mu, sigma, feats, grad_fn=..., mask=...)

Design decisions
----------------
- Noise process (METHOD_NOTES step 3). The noise is drawn from the VAE's
  per-frame gaussian, not N(0, I): ``x_t = sqrt(a_t) x0 + sqrt(1 - a_t) eps``
  with ``eps ~ N(mu, sigma)``, so ``x_t ~ N(sqrt(a) x0 + sqrt(1 - a) mu,
  (1 - a) sigma^2)`` (:func:`q_sample`). The schedule is the cosine one
  (Nichol & Dhariwal 2021) ``a(u) = cos^2((u + s) / (1 + s) pi / 2) /
  cos^2(s / (1 + s) pi / 2)`` of a continuous time ``u`` in [0, 1]; at u = 1
  it is exactly 0, so ``x_T`` IS a VAE sample and the sampler starts there.
- Continuous time. The network's time input is ``t`` in units of the
  TRAINING schedule (``config.steps`` = 5 steps: t in [0, 5]); ints 1..5 and
  fractions alike, embedded as ``u = t / steps``. Training draws u in (0, 1]
  (half on the 5-step grid, half uniform), so a sampler with another number
  of steps K (1, 3, 10) rebuilds ``make_schedule(K)`` and feeds the network
  ``t = k * steps / K``: every K shares one network, no retraining.
- The network predicts x0 (not eps), as a residual to the VAE mean:
  ``x0_hat = mu + head(h)``, the head zero-initialised (x0_hat = mu at init).
  Per-frame input = motion embedding of [x_t, mu] (mu is free information;
  the residual is relative to it) + feature embedding + projection-gradient
  embedding, summed after their own Dense layers (the reference concatenates
  64 + 64 + 128; a sum of projections to the width is the same linear map
  family), plus a sinusoidal frame position. A timestep token (sinusoidal
  embedding of u -> MLP) is prepended; it is also added to every frame token,
  which costs nothing and lets small models use the time from the first block.
  Pre-LN transformer blocks (attention over the T + 1 tokens, GELU MLP).
- Gradient condition. ``grad`` [B, T, L, 3] (or flattened [B, T, L * 3]) is
  the per-frame gradient of the confidence-weighted reprojection loss w.r.t.
  the 3D landmarks (:func:`projection_gradient` for the kinematic joints in
  training; the simulated joints' in the capture pipeline). It enters as
  ``asinh(grad)``: linear near zero, logarithmic for the large gradients of
  swapped or badly-off frames. Zero means "no information" (a step without
  physics, or a frame whose tracking failed).
- Sampler: ``num_steps`` and ``guidance_steps`` are static and the loop is
  unrolled (K <= 10 small networks), so ``grad_fn`` (physics: a simulated
  rollout) is traced and run only at the guided steps and never behind a
  ``lax.cond``. See :func:`make_sampler` for the update.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from flax import struct

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import Camera, bbox_from_keypoints, project_camera_points
from mjxmocap.vision import features as feat

MOTION_DIM = feat.MOTION_DIM
GRAD_DIM = sk.NUM_LANDMARKS * 3
_COSINE_S = 0.008


def default_config() -> ml_collections.ConfigDict:
    """Network and schedule configuration (small CPU defaults; locked)."""
    c = ml_collections.ConfigDict()
    c.window = 48
    c.feature_dim = feat.FEATURE_DIM
    c.grad_dim = GRAD_DIM
    # The reference uses 4 blocks, 512 wide, 8 heads (experiments/denoiser_gpu.py).
    c.blocks = 2
    c.width = 64
    c.heads = 4
    c.mlp_ratio = 4
    # The projection gradient is ~0.05 / m for a 5 % box-size 2D error (1/m,
    # see projection_gradient): x 20 brings it to O(1) before the asinh.
    c.grad_scale = 20.0
    # Steps of the training schedule; the time input t is in these units.
    c.steps = 5
    c.loss = ml_collections.ConfigDict()
    c.loss.w_rot = 1.0
    c.loss.w_trans = 1.0
    c.loss.w_joints = 10.0
    c.loss.w_2d = 10.0
    c.loss.min_depth = 0.3
    c.lock()
    return c


# ---------------------------------------------------------------------------
# Schedule and forward process
# ---------------------------------------------------------------------------
def cosine_alpha_bar(u):
    """a(u) for u in [0, 1] (numpy or jax): a(0) = 1, a(1) = 0, cosine in between."""
    xp = jnp if isinstance(u, jax.Array) else np
    f = lambda v: xp.cos((v + _COSINE_S) / (1 + _COSINE_S) * math.pi / 2) ** 2
    return xp.clip(f(u) / f(0.0 * u), 0.0, 1.0)


@struct.dataclass
class Schedule:
    """``alpha_bar`` [K + 1] (index k = step k; a[0] = 1, a[K] = 0) and ``u`` [K + 1] = k / K.

    Both numpy (static metadata, not pytree leaves): the sampler reads them
    at trace time.
    """

    alpha_bar: np.ndarray = struct.field(pytree_node=False)
    u: np.ndarray = struct.field(pytree_node=False)

    @property
    def num_steps(self) -> int:
        return int(self.alpha_bar.shape[0] - 1)


def make_schedule(num_steps: int = 5) -> Schedule:
    """Cosine schedule on the grid u_k = k / K, k = 0..K."""
    K = int(num_steps)
    if K < 1:
        raise ValueError("num_steps must be >= 1")
    u = np.arange(K + 1, dtype=np.float64) / K
    a = cosine_alpha_bar(u)
    a[0], a[-1] = 1.0, 0.0  # exact ends (float error of the cosine at pi / 2)
    return Schedule(alpha_bar=a.astype(np.float32), u=u.astype(np.float32))


def q_sample(key: jax.Array, x0: jax.Array, mu: jax.Array, sigma: jax.Array, alpha_bar: jax.Array) -> jax.Array:
    """Forward process x_t = sqrt(a) x0 + sqrt(1 - a) eps, eps ~ N(mu, sigma).

    ``alpha_bar`` broadcasts against x0's leading axes ([B] for [B, T, D]).
    """
    a = jnp.asarray(alpha_bar, x0.dtype)
    a = a.reshape(a.shape + (1,) * (x0.ndim - a.ndim))
    eps = mu + sigma * jax.random.normal(key, x0.shape, x0.dtype)
    return jnp.sqrt(a) * x0 + jnp.sqrt(1.0 - a) * eps


# ---------------------------------------------------------------------------
# Projection gradient (the condition)
# ---------------------------------------------------------------------------
def _projection_loss_window(lms, kp2d, conf, camera: Camera, min_depth: float):
    w = jnp.where(conf > feat.CONF_THRESHOLD, conf, 0.0)
    _, size = bbox_from_keypoints(kp2d, w, threshold=feat.CONF_THRESHOLD, scale=feat.BBOX_SCALE)
    lms = lms.at[..., 2].set(jnp.maximum(lms[..., 2], min_depth))
    e = (project_camera_points(camera, lms) - kp2d) / jnp.maximum(size, 1.0)[:, None, None]
    return jnp.sum(w * jnp.sum(e * e, -1))


def projection_gradient(
    x: jax.Array, kp2d: jax.Array, conf: jax.Array, camera: Camera, offsets, lm_offsets, min_depth: float = 0.3
) -> jax.Array:
    """dL/dP [..., T, L, 3] at the landmarks P = camera_joints(x) of a motion x [..., T, 147].

    ``L = sum_t sum_l c_tl ||(pi(P_tl) - p_tl) / s_t||^2`` with c the
    confidences above ``features.CONF_THRESHOLD`` (others 0), p the 2D
    detections (px) and s_t the frame's person box size (px, from the
    confident detections), so each frame's gradient is its own frame loss's
    gradient, in 1/m, about scale-free (a 10 % box-size error at 4 m ~ 0.1).
    ``x`` may carry one leading batch axis with a batch of cameras.
    """
    offsets = np.asarray(offsets, np.float32)
    lm_offsets = np.asarray(lm_offsets, np.float32)

    def one(x, kp2d, conf, camera):
        _, lms = feat.camera_joints(x, offsets, lm_offsets)
        return jax.grad(_projection_loss_window)(lms, kp2d, conf, camera, min_depth)

    if x.ndim == 3:
        return jax.vmap(one)(x, kp2d, conf, camera)
    return one(x, kp2d, conf, camera)


# ---------------------------------------------------------------------------
# Network
# ---------------------------------------------------------------------------
def _sinusoid(pos: jax.Array, dim: int, max_period: float = 1e4) -> jax.Array:
    """[...] -> [..., dim] sin / cos features."""
    half = dim // 2
    freqs = jnp.exp(-math.log(max_period) * jnp.arange(half, dtype=jnp.float32) / half)
    a = pos[..., None].astype(jnp.float32) * freqs
    return jnp.concatenate([jnp.sin(a), jnp.cos(a)], -1)


class _Block(nn.Module):
    width: int
    heads: int
    mlp_ratio: int

    @nn.compact
    def __call__(self, h):
        y = nn.LayerNorm()(h)
        h = h + nn.MultiHeadDotProductAttention(num_heads=self.heads, qkv_features=self.width)(y, y)
        y = nn.LayerNorm()(h)
        y = nn.Dense(self.width * self.mlp_ratio)(y)
        return h + nn.Dense(self.width)(nn.gelu(y))


class _Denoiser(nn.Module):
    width: int
    blocks: int
    heads: int
    mlp_ratio: int
    steps: int
    grad_scale: float

    @nn.compact
    def __call__(self, x_t, t, feats, grad, mu):
        B, T = x_t.shape[:2]
        u = t.astype(jnp.float32) / self.steps
        # u in [0, 1]: x 1000 so the sinusoid's fast frequencies resolve 1/K steps.
        temb = nn.Dense(self.width)(nn.gelu(nn.Dense(self.width)(_sinusoid(1000.0 * u, self.width))))
        g = jnp.arcsinh(self.grad_scale * grad.reshape(B, T, -1))
        h = (
            nn.Dense(self.width, name="motion_in")(jnp.concatenate([x_t, mu], -1))
            + nn.Dense(self.width, name="feat_in")(feats)
            + nn.Dense(self.width, name="grad_in")(g)
            + _sinusoid(jnp.arange(T), self.width)
            + temb[:, None, :]
        )
        h = jnp.concatenate([temb[:, None, :], h], 1)
        for _ in range(self.blocks):
            h = _Block(self.width, self.heads, self.mlp_ratio)(h)
        h = nn.LayerNorm()(h[:, 1:])
        return mu + nn.Dense(MOTION_DIM, kernel_init=nn.initializers.zeros, name="out")(h)


def make_denoiser(config: ml_collections.ConfigDict | None = None) -> tuple[Callable, Callable]:
    """Pure functions (init, apply).

    - ``init(key) -> params``
    - ``apply(params, x_t [B, T, 147], t [B] (int or float, training-schedule
      steps), feats [B, T, F], grad [B, T, L, 3] or [B, T, L * 3],
      mu [B, T, 147]) -> x0_hat [B, T, 147]``
    """
    c = default_config() if config is None else config
    module = _Denoiser(int(c.width), int(c.blocks), int(c.heads), int(c.mlp_ratio), int(c.steps), float(c.grad_scale))

    @jax.jit
    def init(key: jax.Array):
        T = int(c.window)
        z = jnp.zeros((1, T, MOTION_DIM), jnp.float32)
        return module.init(
            key, z, jnp.ones((1,), jnp.float32), jnp.zeros((1, T, c.feature_dim)), jnp.zeros((1, T, c.grad_dim)), z
        )

    @jax.jit
    def apply(params, x_t, t, feats, grad, mu):
        t = jnp.broadcast_to(jnp.asarray(t, jnp.float32), x_t.shape[:1])
        return module.apply(params, x_t, t, feats, grad, mu)

    return init, apply


# ---------------------------------------------------------------------------
# Sampler
# ---------------------------------------------------------------------------
def make_sampler(
    denoiser_apply: Callable,
    schedule: Schedule,
    num_steps: int | None = None,
    guidance_steps: int = 0,
    train_steps: int = 5,
    deterministic: bool = False,
    prior_noise: bool = False,
) -> Callable:
    """``sample(params, key, mu, sigma, feats, grad_fn=None, mask=None) -> (x0, aux)``.

    Reverse loop over k = K..1 (K = ``num_steps`` = the schedule's steps):

        x_K   = mu + sigma * n                       (a VAE sample; a[K] = 0)
        g_k   = mask * grad_fn(est_k)  if k <= guidance_steps else 0
        x0_k  = apply(params, x_k, k * train_steps / K, feats, g_k, mu)
        x_k-1 = sqrt(a[k-1]) est_k-1 + sqrt(1 - a[k-1]) eps_k

    with ``est_k-1`` = x0_k (or the motion grad_fn tracked from it; est_K
    = the VAE sample) and ``eps_k ~ N(mu, sigma)`` fresh (the forward process's own
    noise, so x_k-1 has exactly the training distribution given x0_k). With
    ``deterministic`` eps_k = (x_k - sqrt(a[k]) x0_k) / sqrt(1 - a[k]) is
    reused instead (DDIM, eta = 0). Output x0 = x0_1 (a[0] = 1).

    ``grad_fn(est [B, T, 147])`` returns the gradient condition [B, T, ...]
    or a pair (gradient, tracked motion); a tracked motion replaces x0_k as
    the motion that is re-noised into the next input (METHOD_NOTES step 4:
    the tracked motion, not the raw sample, feeds the next step). ``mask``
    [B, T] zeroes the gradient of failed frames. ``prior_noise`` draws every
    noise from N(0, I) instead (ablation (d); this network was trained with
    VAE noise). ``aux``: ``grads`` [K, B, T, G] (the condition each step got,
    step K first) and ``x0`` [K, B, T, 147] (each step's prediction).
    """
    K = schedule.num_steps if num_steps is None else int(num_steps)
    if K != schedule.num_steps:
        raise ValueError(f"schedule has {schedule.num_steps} steps, num_steps={K}")
    s = int(guidance_steps)
    a = schedule.alpha_bar

    def sample(params, key, mu, sigma, feats, grad_fn=None, mask=None):
        B, T = mu.shape[:2]
        if prior_noise:
            nmu, nsig = jnp.zeros_like(mu), jnp.ones_like(sigma)
        else:
            nmu, nsig = mu, sigma
        keys = jax.random.split(key, K + 1)
        m = jnp.ones((B, T), mu.dtype) if mask is None else mask.astype(mu.dtype)

        def condition(est):
            """(masked gradient [B, T, G], motion to re-noise) at an estimate."""
            out = grad_fn(est)
            out, base = out if isinstance(out, tuple) else (out, est)
            return out.reshape(B, T, -1) * m[..., None], base

        x = nmu + nsig * jax.random.normal(keys[K], mu.shape, mu.dtype)
        guided = lambda k: grad_fn is not None and k <= s
        # x_K = eps holds no x0 component (a[K] = 0): a tracked motion would not enter it.
        g = condition(x)[0] if guided(K) else jnp.zeros((B, T, GRAD_DIM), mu.dtype)
        grads, preds = [], []
        for k in range(K, 0, -1):
            x0 = denoiser_apply(params, x, jnp.full((B,), k * train_steps / K, jnp.float32), feats, g, mu)
            grads.append(g)
            preds.append(x0)
            if k == 1:
                break
            base = x0
            if guided(k - 1):
                g, base = condition(x0)
            if deterministic:
                eps = (x - math.sqrt(a[k]) * x0) / math.sqrt(1.0 - a[k])
            else:
                eps = nmu + nsig * jax.random.normal(keys[k - 1], mu.shape, mu.dtype)
            x = math.sqrt(a[k - 1]) * base + math.sqrt(1.0 - a[k - 1]) * eps
        return preds[-1], {"grads": jnp.stack(grads), "x0": jnp.stack(preds)}

    return sample
