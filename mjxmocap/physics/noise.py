"""Reference noise that looks like a monocular kinematic estimate.

The tracking policy must follow imperfect references: in capture it tracks
what the denoiser proposes. During training the policy *sees* a corrupted
reference (observations and PD base targets) while the reward and the
termination compare the simulation with the clean one, so it learns to
produce the physical motion behind a noisy estimate.

Noise model (all magnitudes in the config, :func:`default_noise_config`):
- per-episode switch: a share ``clean_prob`` of episodes is noise-free;
- per-joint jitter: i.i.d. gaussian per frame on every hinge angle
  (``joint_sigma`` rad) and on the root orientation (``root_rot_sigma``);
- root height drift (floating / sinking): ``z0 + a sin(2 pi f t + phi)``
  with ``z0 ~ U(-h, h)``, ``a ~ U(0, h)``, ``f ~ U(0.1, 0.5) Hz``;
- foot sliding: a slow horizontal drift of the whole body, of the same
  sinusoidal form with amplitude up to ``slide_m``;
- occasional large errors: with probability ``outlier_prob`` per frame the
  frame's hinges get an extra ``outlier_sigma`` rad of noise;
- pose drift (off by default, ``pose_drift_rad = 0``; the shipped policy,
  which is also the training state, trained with 0.2 rad in GPU rounds 15-16):
  a slow offset on every hinge, ``a sin(2 pi f t + phi)``
  with ``a ~ U(0, pose_drift_rad)``, ``f ~ U(pose_drift_hz)``, ``phi ~ U(0, 2 pi)``
  drawn per hinge and episode. The capture's kinematic estimates are wrong
  in this way: their pose error is twice the jitter's and lasts (its
  correlation with itself 5 frames later 0.76-0.83, 15 frames 0.31-0.40;
  the jitter's is 0), and their planted feet skate
  (``python -m experiments.reference_error``, docs/MEASUREMENTS.md,
  "What the policy follows in a capture").
Noise is a pure function of (episode key, frame index): the same frame gives
the same corruption whenever it is asked for, and it jits.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from ml_collections import ConfigDict

from mjxmocap.body import rotations as rot

# length of the per-episode parameter vector ``episode_params`` returns
NUM_EPISODE_PARAMS = 10


def default_noise_config() -> ConfigDict:
    c = ConfigDict()
    c.enabled = True
    c.clean_prob = 0.3
    c.joint_sigma = 0.04  # rad, per hinge per frame
    c.root_rot_sigma = 0.02  # rad
    c.root_pos_sigma = 0.01  # m
    c.height_drift_m = 0.05  # floating / sinking up to 5 cm
    c.slide_m = 0.05  # horizontal drift amplitude
    c.outlier_prob = 0.02
    c.outlier_sigma = 0.25  # rad
    c.pose_drift_rad = 0.0  # bound of each hinge's slow offset amplitude (0 = off)
    # its frequency range: with the jitter, the pose error's correlation with itself 5 / 15 frames later is
    # 0.62 / 0.23 at 0.2 rad, near the capture's estimates' 0.76-0.83 / 0.31-0.40 (experiments.reference_error)
    c.pose_drift_hz = (0.1, 0.6)
    return c.lock()


# the key stream of an episode's per-hinge drift draws (fold_in data no frame index reaches)
_DRIFT_STREAM = 0x7FFFFFFF


def pose_drift(cfg: ConfigDict, key: jax.Array, t: jax.Array, nh: int) -> jax.Array:
    """Each hinge's slow offset [nh] (rad) at time ``t`` (s); the same episode ``key`` gives the same curves."""
    ka, kf, kp = jax.random.split(jax.random.fold_in(key, _DRIFT_STREAM), 3)
    amp = cfg.pose_drift_rad * jax.random.uniform(ka, (nh,))
    lo, hi = cfg.pose_drift_hz
    f = jax.random.uniform(kf, (nh,), minval=lo, maxval=hi)
    phi = jax.random.uniform(kp, (nh,), maxval=2 * jnp.pi)
    return amp * jnp.sin(2 * jnp.pi * f * t + phi)


def episode_params(cfg: ConfigDict, key: jax.Array) -> jax.Array:
    """Per-episode scalars [NUM_EPISODE_PARAMS]: on, z0, a, f, phi, sx_amp, sy_amp, f_s, phi_s, (spare)."""
    k = jax.random.split(key, 9)
    on = (jax.random.uniform(k[0]) >= cfg.clean_prob).astype(jnp.float32) * float(cfg.enabled)
    h = cfg.height_drift_m
    z0 = jax.random.uniform(k[1], minval=-h, maxval=h)
    a = jax.random.uniform(k[2], maxval=h)
    f = jax.random.uniform(k[3], minval=0.1, maxval=0.5)
    phi = jax.random.uniform(k[4], maxval=2 * jnp.pi)
    sx = jax.random.uniform(k[5], minval=-cfg.slide_m, maxval=cfg.slide_m)
    sy = jax.random.uniform(k[6], minval=-cfg.slide_m, maxval=cfg.slide_m)
    fs = jax.random.uniform(k[7], minval=0.1, maxval=0.5)
    phis = jax.random.uniform(k[8], maxval=2 * jnp.pi)
    return jnp.stack([on, z0, a, f, phi, sx, sy, fs, phis, jnp.zeros(())])


def clean_params() -> jax.Array:
    """Episode parameters that leave the reference untouched (the switch ``on`` is 0)."""
    return jnp.zeros(NUM_EPISODE_PARAMS)


def corrupt_qpos(cfg: ConfigDict, key: jax.Array, params: jax.Array, qpos: jax.Array, frame: jax.Array,
                 hinge_adr, fps: float) -> jax.Array:  # fmt: skip
    """Noisy copy of a reference qpos [76] for frame index ``frame`` (in-clip)."""
    on = params[0]
    t = frame.astype(jnp.float32) / fps
    kf = jax.random.fold_in(key, frame)
    k1, k2, k3, k4, k5 = jax.random.split(kf, 5)
    hinge_adr = jnp.asarray(hinge_adr).reshape(-1)
    nh = hinge_adr.shape[0]
    jitter = cfg.joint_sigma * jax.random.normal(k1, (nh,))
    outlier = (jax.random.uniform(k2) < cfg.outlier_prob).astype(jnp.float32)
    jitter = jitter + outlier * cfg.outlier_sigma * jax.random.normal(k3, (nh,))
    if cfg.pose_drift_rad:  # static (a Python float of the config): off adds nothing to the program
        jitter = jitter + pose_drift(cfg, key, t, nh)
    q = qpos.at[hinge_adr].add(on * jitter)
    dz = params[1] + params[2] * jnp.sin(2 * jnp.pi * params[3] * t + params[4])
    ds = jnp.sin(2 * jnp.pi * params[7] * t + params[8])
    dpos = jnp.stack([params[5] * ds, params[6] * ds, dz]) + cfg.root_pos_sigma * jax.random.normal(k4, (3,))
    q = q.at[0:3].add(on * dpos)
    dq = rot.axis_angle_to_quat(on * cfg.root_rot_sigma * jax.random.normal(k5, (3,)))
    return q.at[3:7].set(rot.quat_mul(q[3:7], dq))
