"""Physics-guided capture: one pure function, compiled as a whole.

    models, params = load_models(vae_path, denoiser_path, policy_path)
    capture = make_capture(models, config)                 # static choices fixed here
    out = jax.jit(capture)(params, key, kp2d, conf, camera)  # [B, NW, W, ...] windows of B clips

For each window (VAE window length W, consecutive windows start ``stride``
frames apart) and each clip of the batch, in one XLA program:

1. features of the 2D detections (``vision.features.make_features``);
2. VAE encode -> per-frame N(mu, sigma) over the camera-frame motion;
3. reverse diffusion from a VAE sample, K = ``num_steps`` x0-predicting
   steps (``models.denoiser``); the first K - s steps are kinematic;
4. at the last s = ``physics_steps`` steps: the current x0 is filtered over
   the window's frames (``smooth_motion``, ``config.smooth_sigma``), its
   root's distance from the camera further (``smooth_depth``,
   ``config.depth_sigma``: a monocular depth is the noisiest part), then
   converted from the camera to the world frame (floor z = 0, gravity -z), turned into a
   tracking reference (``reference_from_motion``), simulated humanoids
   (``config.physics``) are reset on it and the tracking policy drives them
   over the window (``lax.scan`` over frames, policy vmapped over the batch
   of humanoids); the simulated landmarks are projected, the confidence-weighted 2D reprojection loss is
   differentiated w.r.t. them (``jax.grad``), frames whose tracking failed
   get a zero gradient, and the TRACKED motion (not the raw x0) is re-noised
   into the next step's input together with [features, gradient];
5. after the last step the final x0 is tracked once more: that simulated
   motion is the output.

The guided steps and the final tracking run as one ``lax.scan`` of s + 1
iterations, so the physics rollout appears once in the program (compile
time on CPU), not s + 1 times.

Long clips: windows are processed in order by a ``lax.scan`` whose carry is
the humanoid's physical state. Window j starts its rollouts from the state
that window j - 1's final tracking reached at window j's first frame
(``stride`` frames into window j - 1), so the physical output is one
continuous simulation; frames [j * stride, (j + 1) * stride) of the output
come from window j, the rest of each window is context. The first window
starts on its own reference. Choice: state carried, and the estimate
blended (``config.blend_seams``, on by default): over the W - stride
frames window j shares with window j - 1, its estimate is cross-faded
from window j - 1's final estimate (weight 1 at window j's first frame,
where the carried humanoid is) to its own (``seam_blend``). Without it the
reference jumps at every seam, and the frame after a seam fails 3.4x as
often as the others. Measured side by side over three seeds on the held-out
clips (experiments/seam_blend.py, experiments/results/seam_blend.json, full
mode): the estimate's speed error at the seam 115 -> 26 mm per frame (49.8
elsewhere), frames failing right after it 23.8 % -> 6.8 % (6.9 % elsewhere).

Hypotheses (``config.hypotheses`` = H, static, default 1): each window is
captured H times at once (H VAE samples and reverse-diffusion chains, H
MJX humanoids started from the same carried state), and per clip the one
kept is the hypothesis whose final tracking failed on the fewest frames,
then, among those, whose simulated landmarks reproject best onto the 2D
detections (the loss the gradient condition uses). Both criteria read
only the detections and the simulation, never ground truth; the kept
hypothesis's physical state is the one carried into the next window.

Physics engine (``config.physics``, static): "mjx" (MJX: the humanoids
are XLA arrays like everything else; the GPU's choice), "mujoco_c" (the
same MJCF in MuJoCo C, reached through ``jax.pure_callback`` once per
control step with the whole batch, multi-threaded; CPU only), or "auto"
(the default): MuJoCo C when JAX runs on the CPU, MJX otherwise. Either
way the capture is one compiled program; on the 2-core CPU the C engine
ran the 10-s clip 3.8x faster and compiled it 3.3x faster
(experiments/results/bench_capture_cpu_physics.json).

Ablations (``config.mode``, static): ``full`` (physics + gradient
condition), ``no_grad`` (physics in the loop, zero gradient condition),
``denoise`` (K kinematic steps, then post-hoc tracking), ``vae`` (one VAE
sample, then post-hoc tracking).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from mjxmocap.body import humanoid as hu
from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.camera import Camera
from mjxmocap.capture import track as tracklib
from mjxmocap.config import CAPTURE_PHYSICS
from mjxmocap.models import denoiser as dn
from mjxmocap.models import train_denoiser as td
from mjxmocap.models import vae as vaelib
from mjxmocap.physics import evaluate as peval
from mjxmocap.physics import reference as reflib
from mjxmocap.vision import features as feat

MODES = ("full", "no_grad", "denoise", "vae")
# outputs with one value per window ([B, NW]); the rest are per frame ([B, NW, W, ...]) and stitch
PER_WINDOW = ("loss_2d", "hypothesis")
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def default_config() -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict()
    c.mode = "full"
    c.num_steps = 5  # K reverse steps (the paper's T = 5)
    c.physics_steps = 2  # s: physics at the last s steps (t < 0.4 T)
    c.stride = 32  # frames between window starts (window length = the VAE's)
    c.deterministic = False  # DDIM-style re-noising instead of fresh VAE noise
    # m, mean body distance to the estimate above which a frame has failed and, with
    # reset_on_fail, the humanoid is put back onto the estimate there (a jump in the output:
    # the further it drifted, the bigger). 0.2, not the UHC/PHC judge's 0.5: side by side over
    # two seeds (experiments/results/reset_distance.json) 0.5 -> 0.2 cut MPJPE 150 -> 115 mm,
    # PA-MPJPE 79 -> 70, e_s 43 -> 30 and sigma_s 92 -> 49, and re-initialised 9.4 % of frames
    # instead of 4.5 %. "Frames tracked" is judged by this distance, so 0.2 is a stricter judge.
    c.fail_distance = 0.2
    c.reset_on_fail = True
    # Foot contacts of the output: "sim", the simulator's sole-floor contacts
    # (the height rule on frames it did not just step), or "height", a sole
    # within contact_height of the floor (capture.track).
    c.contacts = "sim"
    c.contact_height = 0.03  # m
    # Simulator of the tracking humanoids: "mjx", "mujoco_c" (the same model in MuJoCo C
    # through a host callback inside the same compiled program; CPU only) or "auto"
    # (MuJoCo C on a CPU backend, MJX on a GPU; see resolve_physics).
    c.physics = "auto"
    c.min_depth = 0.3  # m, depth floor of the projection
    # Gaussian sigma (frames) of the temporal filter on each estimate before
    # it becomes the tracking reference (0 = off). Per-frame VAE noise makes
    # the estimate jitter from frame to frame; the policy tracks what it is
    # given, jitter included (see ``smooth_motion``).
    c.smooth_sigma = 1.5  # measured: experiments/results/smooth_reference.json
    # Gaussian sigma (frames) of a further filter on the root's distance from the camera
    # alone, along its ray (``smooth_depth``; 0 = off). A monocular estimate's depth is
    # its noisiest part: on the demo clip the estimate's pelvis steps 0.2-0.4 m along the
    # camera axis from one frame to the next, and the humanoid, following with momentum,
    # fails there. The ray (where the root projects) is left as smooth_sigma has it.
    # 6 frames, measured against 0, 3 and 10 (experiments/results/depth_filter*.json): on the
    # demo clip's calibrated run foot sliding 26.2 -> 20.7 mm and failures per capture
    # 8.25 -> 5.25 over 8 seeds (lower sliding on 8 of 8); on the bank clips over 4 seeds
    # e_s 27.6 -> 25.0 mm and sliding 21.5 -> 16.8 mm, the pose errors even. 10 frames:
    # worse on the bank clips (MPJPE +1.6 mm, sliding +1.2 mm) and with more resets on the demo.
    c.depth_sigma = 6.0
    # H hypotheses per window, best kept (see module doc); cost grows ~H times.
    c.hypotheses = 1
    # Cross-fade each window's estimate, over the frames it shares with the previous
    # window, from that window's final estimate to its own (``seam_blend``). Without it
    # the reference jumps where a window starts, and the humanoid, carried over from the
    # previous window, fails there more often than anywhere else.
    c.blend_seams = True
    # Frames over which the output is eased across each reset jump after the capture
    # (``capture.ease``: an offset that fades out; 0 = the simulated motion as it is).
    # Not part of the compiled capture: infer and evaluate apply it to its output.
    c.ease_frames = 0
    # Which frames carry the fading offset: those "before" a jump (led into the reset frame)
    # or "after" it (continuing the motion before it). Side by side on the held-out clips,
    # "before" kept MPJPE and e_s lower (experiments/results/ease_resets.json).
    c.ease_side = "before"
    # Hold planted feet still after the capture (``capture.footlock``, after easing): each
    # stance's foot points kept at their mean floor position by a leg solve, fading in and
    # out over ``foot_lock_blend`` frames. Off: the output is the simulated motion. An option
    # for animation (experiments/results/foot_lock.json); not part of the compiled capture.
    c.foot_lock = False
    c.foot_lock_blend = 3
    return c.lock()


@dataclasses.dataclass(frozen=True)
class Models:
    """Static side of the loaded models (configs, sizes, humanoid)."""

    vae_cfg: ml_collections.ConfigDict
    dn_cfg: ml_collections.ConfigDict
    policy_cfg: ml_collections.ConfigDict
    spec: hu.HumanoidSpec
    obs_size: int
    action_size: int
    window: int
    paths: dict


PHYSICS = CAPTURE_PHYSICS


def resolve_physics(name: str, backend: str | None = None) -> str:
    """"mjx" or "mujoco_c" for a ``config.physics`` name on a JAX backend (default: JAX's).

    "auto" picks MuJoCo C on the CPU (the same humanoid, several times faster
    there) and MJX on accelerators, where a host callback would leave the
    device once per control step.
    """
    if name not in PHYSICS:
        raise ValueError(f"physics must be one of {PHYSICS}, got {name!r}")
    backend = backend or jax.default_backend()
    if name == "mujoco_c" and backend != "cpu":
        raise ValueError(f"physics 'mujoco_c' runs on the CPU only; JAX's backend here is {backend!r} (use 'mjx')")
    if name == "auto":
        return "mujoco_c" if backend == "cpu" else "mjx"
    return name


def load_models(vae: str, denoiser: str, policy: str) -> tuple[Models, dict]:
    """(Models, params {vae, denoiser, policy}) from checkpoint paths (msgpack + JSON beside each)."""
    vae_path, denoiser_path, policy_path = vae, denoiser, policy
    for p in (vae_path, denoiser_path, policy_path):
        peval.check_checkpoint_files(p)

    def load(kind, loader, p):
        try:
            return loader(p)
        except (KeyError, ValueError, TypeError, AttributeError) as e:  # another kind of file, or damaged
            why = f"{type(e).__name__}: {str(e)[:120]}"
            raise ValueError(f"{p!r} is not a {kind} checkpoint of mjxmocap ({why})") from None

    vae_cfg, vae_params = load("VAE", td.load_vae, vae_path)
    dn_cfg, dn_params, _ = load("denoiser", td.load_denoiser, denoiser_path)
    pcfg, pparams, obs, act, _ = load("tracking policy", peval.load_policy, policy_path)
    if int(dn_cfg.model.window) != int(vae_cfg.window):
        raise ValueError(f"denoiser window {dn_cfg.model.window} != VAE window {vae_cfg.window}")
    spec = hu.build(pcfg.env.humanoid)
    models = Models(vae_cfg, dn_cfg, pcfg, spec, obs, act, int(vae_cfg.window),
                    {"vae": vae_path, "denoiser": denoiser_path, "policy": policy_path})  # fmt: skip
    return models, {"vae": vae_params, "denoiser": dn_params, "policy": pparams}


def enable_compile_cache(path: str | None = None) -> str:
    """Persist compiled programs (XLA's cache) so a second run skips most of the compile.

    Folder: ``path``, else $MJXMOCAP_CACHE, else the one JAX already uses
    (JAX_COMPILATION_CACHE_DIR or ``jax_compilation_cache_dir``: a caller's
    own cache is kept, not switched away from), else ~/.cache/mjxmocap/xla.
    Measured on the 2-core CPU: the MJX step program compiles in 51 s cold,
    11 s from the cache.
    """
    callers = jax.config.jax_compilation_cache_dir
    default = os.path.join(os.path.expanduser("~"), ".cache", "mjxmocap", "xla")
    path = path or os.environ.get("MJXMOCAP_CACHE") or callers or default
    if path == callers:  # the caller's cache, with the caller's settings
        return path
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)
    return path


def padded_windows(num_frames: int, window: int, stride: int, multiple: int = 4) -> int:
    """Window count rounded up to a multiple (shape buckets: clips of similar length share a compiled program)."""
    n = num_windows(num_frames, window, stride)
    return -(-n // multiple) * multiple


def default_model_paths() -> dict:
    """The shipped weights in assets/ (see assets/*/README.md)."""
    with open(os.path.join(REPO, "assets", "weights.json")) as f:
        rel = json.load(f)
    return {k: os.path.join(REPO, v) for k, v in rel.items()}


# ---------------------------------------------------------------------------
# Temporal filter of an estimate
# ---------------------------------------------------------------------------
def gaussian_kernel(sigma: float) -> np.ndarray:
    """Normalised Gaussian taps over [-r, r], r = ceil(3 sigma) (numpy, static)."""
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0, got {sigma}")
    r = int(math.ceil(3.0 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return (k / k.sum()).astype(np.float32)


def smooth_motion(x: jax.Array, sigma: float, axis: int = -2) -> jax.Array:
    """x filtered along its frame axis with a Gaussian of ``sigma`` frames (0: x itself).

    The window's ends are extended with their edge frames, so a constant
    motion is unchanged and the filter never reads outside the window. On
    the 147-dim camera-frame motion the filter acts on the root position
    and on each joint's 6D rotation, which the conversion to matrices
    re-orthonormalises (Gram-Schmidt), so the result is a valid motion.

    Measured by ``experiments/smooth_reference.py`` (kinematic windows and
    the whole capture, side by side).
    """
    if sigma == 0:
        return x
    k = gaussian_kernel(float(sigma))
    r = (k.size - 1) // 2
    x = jnp.moveaxis(x, axis, 0)
    T = x.shape[0]
    xp = jnp.concatenate([jnp.repeat(x[:1], r, axis=0), x, jnp.repeat(x[-1:], r, axis=0)], axis=0)
    y = sum(float(w) * jax.lax.slice_in_dim(xp, i, i + T, axis=0) for i, w in enumerate(k))
    return jnp.moveaxis(y, 0, axis)


def smooth_depth(x: jax.Array, sigma: float, axis: int = -2) -> jax.Array:
    """Camera-frame motion x [..., T, 147] with its root's distance from the camera filtered (sigma frames).

    The root position t (the last 3 numbers of a frame, camera frame) is
    split into its distance |t| and its direction t / |t|; only the distance
    is filtered over frames (Gaussian of ``sigma``, edge frames extended as
    in ``smooth_motion``), so the root still projects where it did and the
    joint rotations are unchanged. sigma 0: x itself.
    """
    if sigma == 0:
        return x
    x = jnp.moveaxis(x, axis, -2)
    t = x[..., feat.MOTION_ROT_DIM:]
    dist = jnp.linalg.norm(t, axis=-1, keepdims=True)
    d_s = smooth_motion(dist, sigma, axis=-2)
    t = t * (d_s / jnp.maximum(dist, 1e-6))
    y = jnp.concatenate([x[..., : feat.MOTION_ROT_DIM], t], axis=-1)
    return jnp.moveaxis(y, -2, axis)


def reference_filter(x: jax.Array, smooth_sigma: float, depth_sigma: float, axis: int = -2) -> jax.Array:
    """An estimate as the capture filters it before it becomes a tracking reference: ``smooth_motion``, then
    ``smooth_depth``."""
    return smooth_depth(smooth_motion(x, smooth_sigma, axis=axis), depth_sigma, axis=axis)


def seam_weights(overlap: int) -> np.ndarray:
    """[overlap] weights of the previous window's estimate: a half cosine from 1 down towards 0."""
    t = np.arange(overlap, dtype=np.float32)
    return (0.5 * (1.0 + np.cos(np.pi * t / overlap))).astype(np.float32)


def seam_blend(x: jax.Array, tail: jax.Array, on: jax.Array) -> jax.Array:
    """x [B, W, D] with its first frames cross-faded from ``tail`` [B, V, D] (``seam_weights(V)``).

    ``tail`` is the previous window's estimate of the same V frames (its last
    V), in the same camera frame; ``on`` (bool scalar) is False for a clip's
    first window, which is returned as it is. Frame 0 equals ``tail[:, 0]``,
    where the carried humanoid is, so the reference does not jump at the seam;
    from frame V on, x is unchanged. 6D rotations are blended linearly and
    re-orthonormalised where they become matrices (Gram-Schmidt).
    """
    V = tail.shape[1]
    w = jnp.asarray(seam_weights(V))[None, :, None] * on.astype(x.dtype)
    head = w * tail + (1.0 - w) * x[:, :V]
    return jnp.concatenate([head, x[:, V:]], axis=1)


# ---------------------------------------------------------------------------
# Sampler with physics at the last steps (scan form)
# ---------------------------------------------------------------------------
def guided_sample(apply, dparams, key, mu, sigma, feats, physics_fn, *, num_steps: int, physics_steps: int,
                  train_steps: int, deterministic: bool = False, use_gradient: bool = True):  # fmt: skip
    """Reverse diffusion whose last ``physics_steps`` inputs come through ``physics_fn``.

    Same update and the same random draws as ``denoiser.make_sampler`` with
    ``grad_fn = physics_fn`` (tested): ``physics_fn(x0 [B, T, 147]) ->
    (grad [B, T, G], tracked x [B, T, 147], extra)``. Returns (final x0,
    extra of the final tracking of it, per-step x0 [K, B, T, 147]).
    """
    K, s = int(num_steps), int(physics_steps)
    if not 0 <= s < K:
        raise ValueError(f"physics_steps must be in [0, num_steps), got {s} with num_steps {K}")
    a = dn.make_schedule(K).alpha_bar
    B, T = mu.shape[:2]
    keys = jax.random.split(key, K + 1)
    t_of = lambda k: jnp.full((B,), k * train_steps / K, jnp.float32)  # noqa: E731
    g0 = jnp.zeros((B, T, dn.GRAD_DIM), mu.dtype)

    def renoise(base, x_prev, x0_prev, k_prev, k, kkey):
        if deterministic:
            eps = (x_prev - jnp.sqrt(a_arr[k_prev]) * x0_prev) / jnp.sqrt(1.0 - a_arr[k_prev])
        else:
            eps = mu + sigma * jax.random.normal(kkey, mu.shape, mu.dtype)
        return jnp.sqrt(a_arr[k]) * base + jnp.sqrt(1.0 - a_arr[k]) * eps

    a_arr = jnp.asarray(a)
    x = mu + sigma * jax.random.normal(keys[K], mu.shape, mu.dtype)
    preds = []
    for k in range(K, s, -1):  # kinematic steps K .. s+1
        x0 = apply(dparams, x, t_of(k), feats, g0, mu)
        preds.append(x0)
        if k - 1 > s:
            x = renoise(x0, x, x0, k, k - 1, keys[k - 1])

    def body(carry, k):
        x_prev, x0_prev = carry
        g, base, extra = physics_fn(x0_prev)
        g = g.reshape(B, T, -1) if use_gradient else jnp.zeros_like(g0)
        kk = jnp.maximum(k, 0)
        x = renoise(base, x_prev, x0_prev, k + 1, kk, jnp.asarray(keys)[kk])
        # At k = 0 (the final tracking) the network's output is not used.
        x0 = apply(dparams, x, jnp.full((B,), k * train_steps / K, jnp.float32), feats, g, mu)
        return (x, x0), (x0, extra)

    ks = jnp.arange(s, -1, -1)
    (_, _), (x0s, extras) = jax.lax.scan(body, (x, x0), ks)
    if s:
        final = x0s[s - 1]
        preds = preds + [x0s[i] for i in range(s)]
    else:
        final = x0
    return final, jax.tree.map(lambda e: e[s], extras), jnp.stack(preds)


# ---------------------------------------------------------------------------
# The compiled capture
# ---------------------------------------------------------------------------
def select_hypothesis(success: jax.Array, loss: jax.Array) -> jax.Array:
    """Index [B] of the hypothesis to keep: fewest failed frames, then lowest 2D loss.

    success [B, H, W] bool (tracking held per frame), loss [B, H] (2D
    reprojection loss of the simulated landmarks). Ties keep the first.
    """
    fails = jnp.sum(jnp.logical_not(success), axis=-1)
    fewest = fails == jnp.min(fails, axis=1, keepdims=True)
    return jnp.argmin(jnp.where(fewest & jnp.isfinite(loss), loss, jnp.inf), axis=1).astype(jnp.int32)


def keep_hypotheses(tree, success: jax.Array, loss: jax.Array, hypotheses: int):
    """(tree of the kept rows, index [B]): per clip, its hypothesis that ``select_hypothesis`` keeps.

    Every leaf of ``tree`` has B * H leading rows, clip b's hypotheses in
    rows b*H .. b*H + H-1; success [B * H, W], loss [B * H]. Each leaf keeps
    row b*H + best[b] (a NaN loss never wins).
    """
    H = int(hypotheses)
    B = success.shape[0] // H
    best = select_hypothesis(success.reshape(B, H, -1), loss.reshape(B, H))
    pick = lambda a: a.reshape(B, H, *a.shape[1:])[jnp.arange(B), best]  # noqa: E731
    return jax.tree.map(pick, tree), best


def make_capture(models: Models, config: ml_collections.ConfigDict | None = None):
    """``capture(params, key, kp2d, conf, camera) -> dict`` (pure; jit it).

    kp2d [B, NW, W, L, 2] px, conf [B, NW, W, L]: NW windows of W frames of
    each of B clips (``window_batch`` makes them); camera: a Camera with a
    leading [B] axis on every field (world frame: floor z = 0, z up).
    Returns arrays with leading [B, NW, W]: ``x_kin`` (final kinematic
    camera-frame motion), ``x_sim`` (the tracked motion, same layout),
    ``qpos``, ``joints`` (simulated, world), ``success``, ``contacts``,
    ``sole_height``, ``loss_2d`` [B, NW] (reprojection loss of the
    simulated landmarks) and ``hypothesis`` [B, NW] (the index kept, 0
    when ``config.hypotheses`` is 1).
    """
    c = default_config() if config is None else config
    if c.mode not in MODES:
        raise ValueError(f"mode {c.mode!r} is not one of {MODES}")
    spec = models.spec
    _, encode, _ = vaelib.make_vae(models.vae_cfg)
    _, apply = dn.make_denoiser(models.dn_cfg.model)
    offsets, lm_off = feat.default_offsets(np.asarray(spec.shape))
    S = int(c.stride)
    init_start, track = tracklib.make_tracker(models.policy_cfg, spec, models.obs_size, models.action_size,
                                              fail_distance=c.fail_distance, reset_on_fail=c.reset_on_fail,
                                              contact_height=c.contact_height, contacts=c.contacts,
                                              save_frame=S, physics=resolve_physics(c.physics))  # fmt: skip
    fps = float(models.policy_cfg.env.control_hz)
    # the estimate's frames with soles under the floor are lifted if the policy was trained so
    ground = bool(models.policy_cfg.data.ground_feet)
    K = int(c.num_steps)
    s = 0 if c.mode in ("denoise", "vae") else int(c.physics_steps)
    W = models.window
    H = int(c.hypotheses)
    if H < 1:
        raise ValueError(f"hypotheses must be >= 1, got {H}")
    if not 1 <= S <= W - 2:
        raise ValueError(f"stride must be in [1, window - 2] = [1, {W - 2}], got {S}")
    loss2d = dn._projection_loss_window
    sigma_ref = float(c.smooth_sigma)
    if sigma_ref < 0:
        raise ValueError(f"smooth_sigma must be >= 0, got {sigma_ref}")
    sigma_depth = float(c.depth_sigma)
    if sigma_depth < 0:
        raise ValueError(f"depth_sigma must be >= 0, got {sigma_depth}")

    blend = bool(c.blend_seams)

    def window_step(params, key, kp2d, conf, camera, start, tail, on):
        """One window of every clip: [B, W, ...] -> outputs, next start state (H hypotheses each, best kept).

        tail [B, W - S, D]: the previous window's final estimate of this window's first
        W - S frames; on: False for the first window (no previous one).
        """
        B0 = kp2d.shape[0]
        if H > 1:  # clip b's hypotheses are rows b*H .. b*H + H-1
            rep = lambda a: jnp.repeat(a, H, axis=0)  # noqa: E731
            kp2d, conf, camera, start = rep(kp2d), rep(conf), jax.tree.map(rep, camera), jax.tree.map(rep, start)
            tail = rep(tail)
        B = kp2d.shape[0]
        feats = jax.vmap(feat.make_features)(kp2d, conf, camera)
        mu, sigma = encode(params["vae"], feats)
        joined = (lambda x: seam_blend(x, tail, on)) if blend else (lambda x: x)

        def physics_fn(x):
            root, r6 = jax.vmap(feat.motion_from_camera)(reference_filter(joined(x), sigma_ref, sigma_depth), camera)
            rm = rot.rot6d_to_matrix(r6)
            ref = jax.vmap(lambda r, t: reflib.reference_from_motion(spec, r, t, fps, offsets, ground))(rm, root)
            tr, nxt = jax.vmap(track, in_axes=(None, 0, 0))(params["policy"], ref, start)
            lms = kin.landmarks_from_joints(tr.body_pos, tr.body_rot, lm_off)  # world [B, W, L, 3]
            lms_c = jnp.einsum("bij,btlj->btli", camera.R, lms) + camera.t[:, None, None, :]
            grad = jax.vmap(jax.grad(loss2d), in_axes=(0, 0, 0, 0, None))(lms_c, kp2d, conf, camera, c.min_depth)
            grad = grad * tr.success[..., None, None]
            rm_sim, root_sim = hu.pose_from_qpos(spec, tr.qpos)
            x_sim = jax.vmap(feat.motion_to_camera)(root_sim, rot.matrix_to_rot6d(rm_sim), camera)
            loss = jax.vmap(loss2d, in_axes=(0, 0, 0, 0, None))(lms_c, kp2d, conf, camera, c.min_depth)
            return grad.reshape(B, W, -1), x_sim, (tr, x_sim, loss, nxt)

        if c.mode == "vae":
            x_kin = vaelib.sample(key, mu, sigma)
            _, _, (tr, x_sim, loss, nxt) = physics_fn(x_kin)
        else:
            x_kin, (tr, x_sim, loss, nxt), _ = guided_sample(
                apply, params["denoiser"], key, mu, sigma, feats, physics_fn, num_steps=K, physics_steps=s,
                train_steps=int(models.dn_cfg.model.steps), deterministic=bool(c.deterministic),
                use_gradient=c.mode == "full",
            )  # fmt: skip
        x_kin = joined(x_kin)  # the estimate the final tracking followed (before the filter)
        out = {"x_kin": x_kin, "x_sim": x_sim, "qpos": tr.qpos, "joints": tr.body_pos, "success": tr.success,
               "contacts": tr.contacts, "sole_height": tr.sole_height, "loss_2d": loss}  # fmt: skip
        if H == 1:
            return {**out, "hypothesis": jnp.zeros((B0,), jnp.int32)}, nxt
        (out, nxt), best = keep_hypotheses((out, nxt), tr.success, loss, H)
        return {**out, "hypothesis": best}, nxt

    def capture(params, key, kp2d, conf, camera: Camera):
        B, NW = kp2d.shape[:2]
        if kp2d.shape[2] != W:
            raise ValueError(f"windows must have the VAE's {W} frames, got {kp2d.shape[2]}")
        start = init_start(B)
        tail = jnp.zeros((B, W - S, feat.MOTION_DIM), jnp.float32)

        def body(carry, inp):
            start, tail, on, key = carry
            key, k = jax.random.split(key)
            kp, cf = inp
            out, nxt = window_step(params, k, kp, cf, camera, start, tail, on)
            return (nxt, out["x_kin"][:, S:], jnp.ones((), bool), key), out

        xs = (jnp.swapaxes(kp2d, 0, 1), jnp.swapaxes(conf, 0, 1))
        _, out = jax.lax.scan(body, (start, tail, jnp.zeros((), bool), key), xs)
        return jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), out)

    return capture


def make_kinematic_joints(models: Models):
    """``joints(vae_params, kp2d, conf, camera) -> (J, L)``: the VAE mean's camera-frame FK (pure; jit it).

    kp2d [NW, W, L, 2], conf [NW, W, L] (``window_batch``), one camera.
    Returns joints [NW, W, 24, 3] and landmarks [NW, W, L, 3]; ``stitch``
    them to a clip's frames. The floor estimate (``world.estimate_floor``)
    reads these, before the capture runs. FK is per frame, so stitching
    before or after it gives the same frames.
    """
    _, encode, _ = vaelib.make_vae(models.vae_cfg)
    offsets, lm_off = feat.default_offsets(np.asarray(models.spec.shape))

    def joints(vae_params, kp2d, conf, camera):
        feats = jax.vmap(feat.make_features, in_axes=(0, 0, None))(kp2d, conf, camera)
        mu, _ = encode(vae_params, feats)
        return feat.camera_joints(mu, offsets, lm_off)

    return joints


def compile_async(fn, *args):
    """Lower and compile ``jax.jit(fn)`` for ``args`` (arrays or ``jax.ShapeDtypeStruct``s) in a thread.

    Returns a ``concurrent.futures.Future`` of the compiled executable:
    XLA compiles on one core, so host work (e.g. 2D detection) can run
    beside it. ``.result()`` re-raises a failed compile; ``future.wall_s``
    is the compile's wall time once it is done. The thread is not a daemon:
    a process that fails meanwhile exits when the compile ends.
    """
    import concurrent.futures
    import threading
    import time

    fut: concurrent.futures.Future = concurrent.futures.Future()

    def work():
        t = time.time()
        try:
            exe = jax.jit(fn).lower(*args).compile()
        except BaseException as e:  # noqa: BLE001 - handed to the caller
            fut.wall_s = time.time() - t
            fut.set_exception(e)
        else:
            fut.wall_s = time.time() - t
            fut.set_result(exe)

    threading.Thread(target=work, name="mjxmocap-compile").start()
    return fut


def abstract(tree):
    """``jax.ShapeDtypeStruct`` leaves of a pytree of arrays (what ``compile_async`` lowers for)."""
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct(np.shape(a), jnp.result_type(a)), tree)


# ---------------------------------------------------------------------------
# Windows of a clip and their stitching (host side)
# ---------------------------------------------------------------------------
def num_windows(num_frames: int, window: int, stride: int) -> int:
    """Windows needed so that window j's frames [j*stride, (j+1)*stride) (the last: all) cover the clip."""
    if num_frames <= window:
        return 1
    return 1 + math.ceil((num_frames - window) / stride)


END_PADDING = ("hold", "undetected")


def window_batch(kp2d: np.ndarray, conf: np.ndarray, window: int, stride: int,
                 num: int | None = None, pad: str = "hold") -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """[T, L, 2], [T, L] -> [NW, W, L, 2], [NW, W, L]; frames past the end repeat the last one.

    ``num``: number of windows (default: just enough; more pads further).
    ``pad``: what the frames past the clip's end are. "hold" (default): the
    last frame, confidence included, as if the person stood still; their
    output is dropped, but the clip's last frames are estimated with them as
    context. "undetected": the last frame's keypoints with confidence 0. On
    the held-out clips that trailing stretch of undetected frames put the
    estimate of a clip's last 5 frames 0.46 m from the truth on average,
    against 0.15 m with "hold" (experiments/results/end_padding.json; 3 seeds).
    """
    if pad not in END_PADDING:
        raise ValueError(f"pad must be one of {END_PADDING}, got {pad!r}")
    T = kp2d.shape[0]
    nw = num_windows(T, window, stride) if num is None else int(num)
    total = (nw - 1) * stride + window
    idx = np.minimum(np.arange(total), T - 1)
    kp, cf = kp2d[idx], conf[idx].copy()
    if pad == "undetected":
        cf[T:] = 0.0
    wi = np.arange(nw)[:, None] * stride + np.arange(window)[None]
    return kp[wi], cf[wi]


def stitch(arr: np.ndarray, num_frames: int, stride: int) -> np.ndarray:
    """[NW, W, ...] window outputs -> [T, ...]: window j gives frames [j*stride, (j+1)*stride), the last the rest."""
    nw, W = arr.shape[:2]
    parts = [arr[j, :stride] for j in range(nw - 1)] + [arr[nw - 1]]
    return np.concatenate(parts)[:num_frames]


# ---------------------------------------------------------------------------
# Clips with stretches where the person is not seen: one capture per segment
# ---------------------------------------------------------------------------
GAP_FALSE = ("success", "contacts")  # outputs that are False on frames outside every segment


def observed_segments(observed, min_frames: int = 1) -> list[tuple[int, int]]:
    """[(start, stop)] of the runs of True in ``observed`` [T] with at least ``min_frames`` frames."""
    m = np.asarray(observed, bool)
    edges = np.flatnonzero(np.diff(np.r_[0, m.astype(np.int8), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= int(min_frames)]


def segment_batch(kp2d: np.ndarray, conf: np.ndarray, segments, window: int, stride: int,
                  num: int | None = None, pad: str = "hold") -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Each segment [start, stop) of a clip's frames as one clip of the capture's batch.

    kp2d [T, L, 2], conf [T, L] -> [B, NW, W, L, 2], [B, NW, W, L] (B = segments):
    ``window_batch`` of each segment, NW = ``num`` or the longest segment's window
    count. Each segment starts its own simulation and its end is padded as a clip's
    (``pad``), so no window sees the frames between segments.
    """
    if not segments:
        raise ValueError("no segment to capture")
    need = max(num_windows(b - a, window, stride) for a, b in segments)
    nw = need if num is None else int(num)
    if nw < need:
        raise ValueError(f"{nw} windows cannot hold a segment of {max(b - a for a, b in segments)} frames")
    parts = [window_batch(kp2d[a:b], conf[a:b], window, stride, nw, pad) for a, b in segments]
    return np.stack([p[0] for p in parts]), np.stack([p[1] for p in parts])


def unsegment(out: dict, segments, num_frames: int, stride: int) -> tuple[dict, np.ndarray]:
    """The capture's outputs for ``segment_batch``'s clips -> ({key: [T, ...]}, observed [T] bool).

    ``out``: {key: [B, NW, W, ...]} (``PER_WINDOW`` keys are left out). Frames
    between segments hold the previous segment's last frame (before the first
    segment: its first frame), with ``success`` and ``contacts`` False there, so
    every array stays finite and continuous for the exports; ``observed`` marks
    the frames inside a segment.
    """
    idx = np.full(num_frames, -1, np.int64)
    observed = np.zeros(num_frames, bool)
    for a, b in segments:
        idx[a:b] = np.arange(a, b)
        observed[a:b] = True
    held = np.maximum.accumulate(idx)  # the last segment frame at or before each frame
    first = segments[0][0]
    held[held < 0] = first
    res = {}
    for k, v in out.items():
        if k in PER_WINDOW:
            continue
        full = None
        for i, (a, b) in enumerate(segments):
            seg = stitch(np.asarray(v[i]), b - a, stride)
            if full is None:
                full = np.zeros((num_frames, *seg.shape[1:]), seg.dtype)
            full[a:b] = seg
        full = full[held]
        if k in GAP_FALSE:
            full[~observed] = False
        res[k] = full
    return res, observed
