"""Pinhole cameras in JAX: projection, look-at, random static cameras, crops.

Conventions (OpenCV):
- Camera frame: x right, y down, z forward (optical axis). Pixel (0, 0) is the
  centre of the top-left pixel; u grows to the right, v downwards.
- Extrinsics map world to camera: ``p_cam = R @ p_world + t``; the camera
  centre in the world is ``-R.T @ t``.
- Lens distortion, when present (calibration files), is OpenCV's
  (k1, k2, p1, p2, k3) model applied to the normalised coordinates.

A :class:`Camera` is a pytree of arrays only, so a batch of cameras (one per
training sample, say) is one ``Camera`` whose fields have a leading batch
axis; ``jax.vmap(project)`` maps over it. The image size is an array leaf as
well, not static metadata as the package's style would have it, because
sampled cameras in one batch have different sizes.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from flax import struct

# Depth below which a point counts as behind the camera: the division uses
# max(z, _MIN_DEPTH) so pixels and gradients stay finite there.
_MIN_DEPTH = 1e-6
_EPS = 1e-9
# Used when the user has no calibration: a typical phone / action-camera
# horizontal field of view.
DEFAULT_HFOV_DEG = 55.0


@struct.dataclass
class Camera:
    """fx, fy, cx, cy (px), width, height (px), R [3, 3], t [3] (m), dist [5]."""

    fx: jax.Array
    fy: jax.Array
    cx: jax.Array
    cy: jax.Array
    width: jax.Array
    height: jax.Array
    R: jax.Array
    t: jax.Array
    # OpenCV (k1, k2, p1, p2, k3); zeros for an ideal pinhole.
    dist: jax.Array

    @property
    def K(self) -> jax.Array:
        """Intrinsic matrix [..., 3, 3]."""
        z, o = jnp.zeros_like(self.fx), jnp.ones_like(self.fx)
        return jnp.stack(
            [
                jnp.stack([self.fx, z, self.cx], -1),
                jnp.stack([z, self.fy, self.cy], -1),
                jnp.stack([z, z, o], -1),
            ],
            -2,
        )


def make_camera(fx, fy, cx, cy, width, height, R=None, t=None, dist=None) -> Camera:
    """Build a Camera; R defaults to identity, t to zero, dist to zeros."""
    f = lambda x: jnp.asarray(x, jnp.float32)
    R = jnp.eye(3) if R is None else R
    t = jnp.zeros(3) if t is None else t
    dist = jnp.zeros(5) if dist is None else dist
    return Camera(f(fx), f(fy), f(cx), f(cy), f(width), f(height), f(R), f(t), f(dist))


def camera_from_fov(width: int, height: int, fov_deg: float = DEFAULT_HFOV_DEG, R=None, t=None) -> Camera:
    """Default guess for an uncalibrated camera.

    Horizontal field of view ``fov_deg`` (55 deg by default), square pixels,
    principal point (w / 2, h / 2) as in Sports2D's default calibration (half
    a pixel from the exact centre (w - 1) / 2 under the pixel-centre
    convention above; negligible), no distortion; camera at the world origin
    unless R, t are given.
    """
    if not (0.0 < fov_deg < 180.0):
        raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return make_camera(f, f, width / 2, height / 2, width, height, R, t)


def camera_center(cam: Camera) -> jax.Array:
    """Camera centre in the world [3] = -R^T t."""
    return -jnp.einsum("...ji,...j->...i", cam.R, cam.t)


def world_to_camera(cam: Camera, points: jax.Array) -> jax.Array:
    """[..., 3] world points -> camera frame (x right, y down, z forward)."""
    return jnp.einsum("ij,...j->...i", cam.R, points) + cam.t


def camera_to_world(cam: Camera, points: jax.Array) -> jax.Array:
    """Inverse of :func:`world_to_camera`: R^T (p - t)."""
    return jnp.einsum("ji,...j->...i", cam.R, points - cam.t)


def _distort(cam: Camera, xn: jax.Array, yn: jax.Array) -> tuple[jax.Array, jax.Array]:
    k1, k2, p1, p2, k3 = (cam.dist[i] for i in range(5))
    r2 = xn * xn + yn * yn
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
    return xd, yd


def project_camera_points(cam: Camera, points_cam: jax.Array) -> jax.Array:
    """Camera-frame points [..., 3] -> pixels [..., 2] (with distortion)."""
    z = jnp.maximum(points_cam[..., 2], _MIN_DEPTH)
    xd, yd = _distort(cam, points_cam[..., 0] / z, points_cam[..., 1] / z)
    return jnp.stack([cam.fx * xd + cam.cx, cam.fy * yd + cam.cy], -1)


def project(cam: Camera, points_world: jax.Array) -> tuple[jax.Array, jax.Array]:
    """World points [..., 3] -> (pixels [..., 2], depth [...] in metres).

    Depth is the camera-frame z; a point with depth <= 0 is behind the camera
    and its pixel is meaningless (finite, but mask it with ``depth > 0``).
    For a batch of cameras, ``jax.vmap`` over the camera and the points.
    """
    pc = world_to_camera(cam, points_world)
    return project_camera_points(cam, pc), pc[..., 2]


def in_rectangle(pixels, width, height):
    """[...] bool: pixel coordinates inside a width x height image (pixel centres at integers).

    numpy or JAX arrays; NaN coordinates are outside. ``width`` / ``height``
    broadcast against ``pixels[..., 0]``.
    """
    u, v = pixels[..., 0], pixels[..., 1]
    return (u >= -0.5) & (v >= -0.5) & (u <= width - 0.5) & (v <= height - 0.5)


def in_image(cam: Camera, pixels: jax.Array, depth: jax.Array) -> jax.Array:
    """[...] bool: in front of the camera and inside the image rectangle."""
    return (depth > 0) & in_rectangle(pixels, cam.width, cam.height)


def _normalize(v: jax.Array) -> jax.Array:
    return v / jnp.sqrt(jnp.sum(v * v, -1, keepdims=True) + _EPS)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> tuple[jax.Array, jax.Array]:
    """World->camera (R [3, 3], t [3]) for a camera at ``eye`` looking at ``target``.

    Rows of R are the camera axes in the world: x right = forward x up,
    y down = forward x right, z = forward. Undefined when forward is parallel
    to ``up`` (looking straight up or down).
    """
    eye = jnp.asarray(eye, jnp.float32)
    target = jnp.asarray(target, jnp.float32)
    up = jnp.broadcast_to(jnp.asarray(up, jnp.float32), eye.shape)
    z = _normalize(target - eye)
    x = _normalize(jnp.cross(z, up))
    y = jnp.cross(z, x)
    R = jnp.stack([x, y, z], -2)
    t = -jnp.einsum("...ij,...j->...i", R, eye)
    return R, t


# ---------------------------------------------------------------------------
# Random static cameras for synthetic training data.
# ---------------------------------------------------------------------------
def default_camera_config() -> ml_collections.ConfigDict:
    """Ranges for :func:`sample_camera` (locked; override with dotted keys)."""
    c = ml_collections.ConfigDict()
    # Horizontal distance from the subject centre, metres, ~ U(lo, hi).
    c.distance_range = (2.5, 8.0)
    # Camera height above the floor z = 0, metres, ~ U(lo, hi).
    c.height_range = (0.5, 2.5)
    # Azimuth of the camera around the subject, degrees, ~ U(lo, hi).
    c.yaw_range_deg = (-180.0, 180.0)
    # Look-at direction perturbed by pitch / yaw / roll ~ N(0, sd), degrees,
    # clipped to 2 sd so the subject stays in view for any FOV below.
    c.pitch_jitter_deg = 3.0
    c.yaw_jitter_deg = 3.0
    c.roll_jitter_deg = 1.5
    # Horizontal field of view, degrees, ~ U(lo, hi); focal = (w / 2) / tan(fov / 2).
    c.hfov_range_deg = (40.0, 90.0)
    # (width, height) candidates, uniform.
    c.image_sizes = ((1920, 1080), (1080, 1920), (1280, 720))
    c.lock()
    return c


def _axis_rot(axis: int, a: jax.Array) -> jax.Array:
    c, s = jnp.cos(a), jnp.sin(a)
    i, j = [k for k in range(3) if k != axis]
    m = jnp.eye(3)
    m = m.at[i, i].set(c).at[j, j].set(c)
    return m.at[i, j].set(-s).at[j, i].set(s)


def sample_camera(key: jax.Array, subject_center: jax.Array, config: ml_collections.ConfigDict | None = None) -> Camera:
    """A random static camera looking at ``subject_center`` [3] (world, z up).

    The config is read at trace time (Python values), so jit with the config
    closed over, e.g. ``jax.jit(lambda k, c: sample_camera(k, c, cfg))``;
    vmap over keys for a batch.
    """
    cfg = default_camera_config() if config is None else config
    ks = jax.random.split(key, 8)
    u = lambda k, lo_hi: jax.random.uniform(k, (), minval=lo_hi[0], maxval=lo_hi[1])
    jit_ = lambda k, sd: jnp.deg2rad(sd) * jnp.clip(jax.random.normal(k, ()), -2.0, 2.0)
    center = jnp.asarray(subject_center, jnp.float32)
    dist = u(ks[0], cfg.distance_range)
    height = u(ks[1], cfg.height_range)
    yaw = jnp.deg2rad(u(ks[2], cfg.yaw_range_deg))
    eye = jnp.stack([center[0] + dist * jnp.cos(yaw), center[1] + dist * jnp.sin(yaw), height])
    R0, _ = look_at(eye, center)
    # Perturbation in the camera frame: pitch about x, yaw about y, roll about z.
    dR = (
        _axis_rot(0, jit_(ks[3], cfg.pitch_jitter_deg))
        @ _axis_rot(1, jit_(ks[4], cfg.yaw_jitter_deg))
        @ _axis_rot(2, jit_(ks[5], cfg.roll_jitter_deg))
    )
    R = dR @ R0
    t = -R @ eye
    sizes = jnp.asarray(cfg.image_sizes, jnp.float32)
    wh = sizes[jax.random.randint(ks[6], (), 0, sizes.shape[0])]
    hfov = jnp.deg2rad(u(ks[7], cfg.hfov_range_deg))
    f = 0.5 * wh[0] / jnp.tan(hfov / 2)
    return Camera(
        fx=f,
        fy=f,
        cx=wh[0] / 2,
        cy=wh[1] / 2,
        width=wh[0],
        height=wh[1],
        R=R,
        t=t,
        dist=jnp.zeros(5),
    )


# ---------------------------------------------------------------------------
# Person boxes and crop coordinates.
# ---------------------------------------------------------------------------
def bbox_from_keypoints(
    kp2d: jax.Array, conf: jax.Array, threshold: float = 0.3, scale: float = 1.2
) -> tuple[jax.Array, jax.Array]:
    """Square box around the confident keypoints.

    Args:
      kp2d: [..., L, 2] pixels. conf: [..., L]; points with conf > threshold count.
    Returns:
      center [..., 2] (middle of the tight box), size [...] = scale x max(box
      width, box height). With no confident point: center 0 and size 0.
    """
    ok = conf > threshold
    big = jnp.finfo(kp2d.dtype).max
    lo = jnp.min(jnp.where(ok[..., None], kp2d, big), axis=-2)
    hi = jnp.max(jnp.where(ok[..., None], kp2d, -big), axis=-2)
    any_ok = jnp.any(ok, axis=-1)
    center = jnp.where(any_ok[..., None], (lo + hi) / 2, 0.0)
    size = jnp.where(any_ok, scale * jnp.max(hi - lo, axis=-1), 0.0)
    return center, size


def cliff_bbox_info(center: jax.Array, size: jax.Array, cam: Camera) -> jax.Array:
    """CLIFF box information [..., 3] = ((u - cx) / fx, (v - cy) / fy, size / fx).

    Plain ratios to the focal length, without CLIFF's extra affine rescaling
    (x 2.8, (b - 0.24 f) / 0.06 f); a network can learn that.
    """
    return jnp.stack([(center[..., 0] - cam.cx) / cam.fx, (center[..., 1] - cam.cy) / cam.fy, size / cam.fx], -1)


def normalize_keypoints(kp2d: jax.Array, center: jax.Array, size: jax.Array) -> jax.Array:
    """Pixels [..., L, 2] -> crop coordinates: the box spans [-1, 1] on both axes.

    A zero ``size`` (no box) is guarded to avoid division by zero; mask such
    frames out downstream.
    """
    half = jnp.maximum(size, _EPS)[..., None, None] / 2
    return (kp2d - center[..., None, :]) / half


def denormalize_keypoints(kp_norm: jax.Array, center: jax.Array, size: jax.Array) -> jax.Array:
    """Inverse of :func:`normalize_keypoints`."""
    return kp_norm * (size[..., None, None] / 2) + center[..., None, :]


# ---------------------------------------------------------------------------
# Calibration files (Pose2Sim / Sports2D / anipose TOML).
# ---------------------------------------------------------------------------
_CALIB_KEYS = ("size", "matrix", "distortions", "rotation", "translation")


def rodrigues(rvec) -> np.ndarray:
    """Rotation vector [3] (axis x angle, radians) -> rotation matrix [3, 3] (numpy)."""
    rvec = np.asarray(rvec, np.float64)
    theta = float(np.linalg.norm(rvec))
    if theta < 1e-12:
        return np.eye(3)
    k = rvec / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * kx @ kx


def _calib_array(name: str, table: dict, key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    try:
        a = np.asarray(table[key], dtype=np.float64)
    except KeyError:
        raise ValueError(f"camera [{name}]: missing key '{key}' (need {', '.join(_CALIB_KEYS)})") from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"camera [{name}]: '{key}' is not a numeric array ({e})") from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"camera [{name}]: '{key}' must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"camera [{name}]: '{key}' has non-finite values: {a.tolist()}")
    return a


def _camera_from_table(name: str, table: dict) -> Camera:
    size = _calib_array(name, table, "size", (2,))
    if np.any(size <= 0) or np.any(size != np.round(size)):
        raise ValueError(f"camera [{name}]: 'size' must be two positive integers [w, h], got {size.tolist()}")
    K = _calib_array(name, table, "matrix", (3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        raise ValueError(f"camera [{name}]: 'matrix' is not an intrinsic matrix [[fx,0,cx],[0,fy,cy],[0,0,1]]")
    if K[0, 1] != 0:
        raise ValueError(f"camera [{name}]: skewed intrinsics (matrix[0][1] = {K[0, 1]}) are not supported")
    dist = _calib_array(name, table, "distortions")
    if dist.shape not in ((4,), (5,)):
        raise ValueError(f"camera [{name}]: 'distortions' must be (k1, k2, p1, p2[, k3]), got shape {dist.shape}")
    rvec = _calib_array(name, table, "rotation")
    if rvec.shape != (3,):
        raise ValueError(f"camera [{name}]: 'rotation' must be a Rodrigues vector [3], got shape {rvec.shape}")
    t = _calib_array(name, table, "translation", (3,))
    if table.get("fisheye", False):
        raise ValueError(f"camera [{name}]: fisheye cameras are not supported (fisheye = true)")
    return make_camera(
        K[0, 0], K[1, 1], K[0, 2], K[1, 2], size[0], size[1], rodrigues(rvec), t, np.pad(dist, (0, 5 - dist.size))
    )


def load_calib_toml(path: str | Path) -> list[Camera]:
    """Cameras of a Pose2Sim / Sports2D / anipose calibration file, in file order.

    Every top-level table except ``[metadata]`` is a camera with ``size``
    [w, h], ``matrix`` 3x3, ``distortions`` (k1, k2, p1, p2[, k3]),
    ``rotation`` (Rodrigues, world->camera as OpenCV's rvec), ``translation``
    (metres, tvec) and optional ``fisheye`` (must be false). Raises
    ValueError naming the camera and key for anything malformed.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None
    cams = []
    for name, table in doc.items():
        if name.lower() == "metadata":
            continue
        if not isinstance(table, dict):
            raise ValueError(f"{path}: top-level key '{name}' is not a camera table")
        try:
            cams.append(_camera_from_table(name, table))
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    if not cams:
        raise ValueError(f"{path}: no camera table found")
    return cams
