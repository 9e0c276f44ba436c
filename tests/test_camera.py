"""Camera: projection golden values, look-at, sampling, boxes, calibration files."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjxmocap.camera import (
    bbox_from_keypoints,
    camera_center,
    camera_from_fov,
    camera_to_world,
    cliff_bbox_info,
    default_camera_config,
    denormalize_keypoints,
    in_image,
    load_calib_toml,
    look_at,
    make_camera,
    normalize_keypoints,
    project,
    rodrigues,
    sample_camera,
    world_to_camera,
)

DEMO_CALIB = "/work/shared/video/sports2d_demo_calib.toml"


def _cam(**kw):
    return make_camera(100.0, 100.0, 50.0, 40.0, 100, 80, **kw)


def test_project_golden_identity_camera():
    # p = (1, 2, 4): u = 100 * 1/4 + 50 = 75, v = 100 * 2/4 + 40 = 90, depth 4.
    uv, depth = project(_cam(), jnp.array([1.0, 2.0, 4.0]))
    np.testing.assert_allclose(uv, [75.0, 90.0], atol=1e-4)
    np.testing.assert_allclose(depth, 4.0)


def test_project_golden_distortion():
    # k1 = 0.1, normalised (0.5, 0): r^2 = 0.25, radial = 1.025, x_d = 0.5125
    # -> u = 100 * 0.5125 + 50 = 101.25, v = 40.
    cam = _cam(dist=jnp.array([0.1, 0.0, 0.0, 0.0, 0.0]))
    uv, _ = project(cam, jnp.array([1.0, 0.0, 2.0]))
    np.testing.assert_allclose(uv, [101.25, 40.0], atol=1e-4)


def test_project_broadcasts_and_is_differentiable():
    pts = jnp.ones((2, 3, 3)) * jnp.array([0.0, 0.0, 5.0])
    uv, depth = jax.jit(project)(_cam(), pts)
    assert uv.shape == (2, 3, 2) and depth.shape == (2, 3)
    # du/dx = fx / z = 100 / 5 = 20; du/dz at x = 1: -fx x / z^2 = -4.
    g = jax.grad(lambda p: project(_cam(), p)[0][0])(jnp.array([1.0, 0.0, 5.0]))
    np.testing.assert_allclose(g, [20.0, 0.0, -4.0], rtol=1e-5)


def test_world_camera_round_trip():
    R = jnp.asarray(Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix(), jnp.float32)
    cam = _cam(R=R, t=jnp.array([0.1, -0.5, 3.0]))
    p = jnp.array([[0.3, 0.7, -1.2], [2.0, 0.0, 1.0]])
    np.testing.assert_allclose(camera_to_world(cam, world_to_camera(cam, p)), p, atol=1e-5)
    # The camera centre maps to the camera-frame origin.
    np.testing.assert_allclose(world_to_camera(cam, camera_center(cam)), 0.0, atol=1e-5)


def test_look_at_golden():
    # Eye 5 m behind (x = -5) at 1 m height looking along +x (z up): camera
    # x right = world -y, y down = world -z, z = world +x; t = -R eye = (0, 1, 5).
    R, t = look_at(jnp.array([-5.0, 0.0, 1.0]), jnp.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(R, [[0, -1, 0], [0, 0, -1], [1, 0, 0]], atol=1e-6)
    np.testing.assert_allclose(t, [0.0, 1.0, 5.0], atol=1e-6)
    cam = _cam(R=R, t=t)
    # Target at the principal point; a point 1 m to world +y (the camera's
    # left) at depth 5: u = 50 - 100 / 5 = 30; 1 m higher: v = 40 - 20 = 20.
    uv, _ = project(cam, jnp.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 2.0]]))
    np.testing.assert_allclose(uv, [[50, 40], [30, 40], [50, 20]], atol=1e-4)
    assert abs(float(jnp.linalg.det(R)) - 1.0) < 1e-6


def test_camera_from_fov_golden():
    # hfov 90: f = (1000 / 2) / tan(45 deg) = 500; principal point (500, 250).
    cam = camera_from_fov(1000, 500, 90.0)
    np.testing.assert_allclose([cam.fx, cam.fy, cam.cx, cam.cy], [500, 500, 500, 250], rtol=1e-6)
    # Default 55 deg: f = 960 / tan(27.5 deg) = 1844.2.
    np.testing.assert_allclose(camera_from_fov(1920, 1080).fx, 960 / math.tan(math.radians(27.5)), rtol=1e-6)
    with pytest.raises(ValueError, match="fov"):
        camera_from_fov(100, 100, 180.0)


def test_in_image():
    cam = _cam()
    uv = jnp.array([[10.0, 10.0], [10.0, 10.0], [120.0, 10.0]])
    np.testing.assert_array_equal(in_image(cam, uv, jnp.array([1.0, -1.0, 1.0])), [True, False, False])


def test_sample_camera_ranges_and_view():
    cfg = default_camera_config()
    center = jnp.array([0.5, -1.0, 0.9])
    keys = jax.random.split(jax.random.key(0), 64)
    cams = jax.jit(jax.vmap(lambda k: sample_camera(k, center, cfg)))(keys)
    eye = jax.vmap(camera_center)(cams)
    horiz = jnp.linalg.norm(eye[:, :2] - center[:2], axis=-1)
    assert jnp.all((horiz >= 2.5 - 1e-4) & (horiz <= 8.0 + 1e-4))
    assert jnp.all((eye[:, 2] >= 0.5 - 1e-4) & (eye[:, 2] <= 2.5 + 1e-4))
    sizes = {(int(w), int(h)) for w, h in zip(cams.width, cams.height, strict=True)}
    assert sizes <= {(1920, 1080), (1080, 1920), (1280, 720)} and len(sizes) > 1
    hfov = 2 * jnp.degrees(jnp.arctan(cams.width / 2 / cams.fx))
    assert jnp.all((hfov >= 40 - 1e-3) & (hfov <= 90 + 1e-3))
    # Rotations are proper and the subject is in front of every camera and in view.
    np.testing.assert_allclose(jnp.linalg.det(cams.R), 1.0, atol=1e-5)
    uv, depth = jax.vmap(project, in_axes=(0, None))(cams, center)
    assert jnp.all(jax.vmap(in_image)(cams, uv, depth))
    # Yaw covers the circle: azimuths spread over all four quadrants.
    az = jnp.arctan2(eye[:, 1] - center[1], eye[:, 0] - center[0])
    assert len(set(np.floor(np.asarray(az) / (np.pi / 2)).astype(int).tolist())) == 4


def test_camera_config_is_locked():
    cfg = default_camera_config()
    with pytest.raises(AttributeError):
        cfg.distanse_range = (1.0, 2.0)
    cfg.distance_range = (3.0, 3.0)  # existing keys can be overridden
    cam = sample_camera(jax.random.key(1), jnp.zeros(3), cfg)
    np.testing.assert_allclose(jnp.linalg.norm(camera_center(cam)[:2]), 3.0, rtol=1e-5)


def test_bbox_cliff_normalize_golden():
    kp = jnp.array([[0.0, 0.0], [10.0, 20.0], [100.0, 100.0]])
    conf = jnp.array([0.9, 0.8, 0.1])  # the third point is not confident
    # Tight box x 0..10, y 0..20 -> center (5, 10), size 1.2 * 20 = 24.
    center, size = bbox_from_keypoints(kp, conf)
    np.testing.assert_allclose(center, [5.0, 10.0])
    np.testing.assert_allclose(size, 24.0, rtol=1e-6)
    # CLIFF: ((5 - 50) / 100, (10 - 40) / 100, 24 / 100).
    np.testing.assert_allclose(cliff_bbox_info(center, size, _cam()), [-0.45, -0.3, 0.24], rtol=1e-6)
    # Normalised: (p - c) / (size / 2) = (0 - 5) / 12, (0 - 10) / 12 for the first point.
    kn = normalize_keypoints(kp, center, size)
    np.testing.assert_allclose(kn[0], [-5 / 12, -10 / 12], rtol=1e-6)
    np.testing.assert_allclose(denormalize_keypoints(kn, center, size), kp, atol=1e-4)


def test_bbox_batched_and_empty():
    kp = jnp.zeros((2, 3, 2)).at[0].set(jnp.array([[0.0, 0.0], [4.0, 2.0], [2.0, 1.0]]))
    conf = jnp.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    center, size = bbox_from_keypoints(kp, conf, scale=1.0)
    np.testing.assert_allclose(center, [[2.0, 1.0], [0.0, 0.0]])
    np.testing.assert_allclose(size, [4.0, 0.0])
    assert jnp.all(jnp.isfinite(normalize_keypoints(kp, center, size)))


def test_rodrigues_matches_scipy():
    for rv in ([0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [1.2, 1.2, -1.2]):
        np.testing.assert_allclose(rodrigues(rv), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)


def test_load_demo_calib():
    cams = load_calib_toml(DEMO_CALIB)
    assert len(cams) == 1  # [metadata] is not a camera
    c = cams[0]
    np.testing.assert_allclose([c.fx, c.fy, c.cx, c.cy, c.width, c.height], [2520.0897, 2520.0897, 884, 497, 1768, 994])
    # rvec ~ 2.094 rad (120 deg) about (1, 1, -1)/sqrt(3): a cyclic axis
    # permutation, R ~ [[0, 1, 0], [0, 0, -1], [-1, 0, 0]] (camera looks along
    # world -x with z up); centre = -R^T t ~ (10, 3.51, 1.71).
    np.testing.assert_allclose(c.R, [[0, 1, 0], [0, 0, -1], [-1, 0, 0]], atol=3e-3)
    np.testing.assert_allclose(camera_center(c), [10.0, 3.51, 1.71], atol=0.01)
    np.testing.assert_allclose(c.dist, 0.0)


_GOOD = """
[cam_a]
name = "a"
size = [ 640.0, 480.0]
matrix = [ [ 500.0, 0.0, 320.0], [ 0.0, 500.0, 240.0], [ 0.0, 0.0, 1.0]]
distortions = [ 0.1, 0.0, 0.0, 0.0]
rotation = [ 0.0, 0.0, 0.0]
translation = [ 0.0, 0.0, 2.0]
fisheye = false

[cam_b]
size = [ 1920, 1080]
matrix = [ [ 1000.0, 0.0, 960.0], [ 0.0, 1000.0, 540.0], [ 0.0, 0.0, 1.0]]
distortions = [ 0.0, 0.0, 0.0, 0.0, 0.01]
rotation = [ 0.0, 0.0, 1.5707963267948966]
translation = [ 1.0, 0.0, 0.0]

[metadata]
adjusted = false
"""


def test_load_calib_two_cameras(tmp_path):
    p = tmp_path / "calib.toml"
    p.write_text(_GOOD)
    a, b = load_calib_toml(p)
    np.testing.assert_allclose(a.dist, [0.1, 0, 0, 0, 0])
    np.testing.assert_allclose(b.dist, [0, 0, 0, 0, 0.01])
    # 90 deg about z: R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]].
    np.testing.assert_allclose(b.R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    # cam_a: world point (0, 0, 0) -> camera (0, 0, 2) -> principal point.
    np.testing.assert_allclose(project(a, jnp.zeros(3))[0], [320.0, 240.0])


@pytest.mark.parametrize(
    ("old", "new", "msg"),
    [
        ("translation = [ 0.0, 0.0, 2.0]\n", "", "missing key 'translation'"),
        ("[ 0.0, 0.0, 1.0]]\ndistortions = [ 0.1", "[ 0.0, 0.0, 1.0], [1.0, 2.0, 3.0]]\ndistortions = [ 0.1", "shape"),
        ("translation = [ 0.0, 0.0, 2.0]", "translation = [ 0.0, nan, 2.0]", "non-finite"),
        ("translation = [ 0.0, 0.0, 2.0]", "translation = [ 0.0, 2.0]", "shape"),
        ("distortions = [ 0.1, 0.0, 0.0, 0.0]", "distortions = [ 0.1, 0.0]", "distortions"),
        ("rotation = [ 0.0, 0.0, 0.0]", 'rotation = "none"', "numeric"),
        ("fisheye = false", "fisheye = true", "fisheye"),
        ("size = [ 640.0, 480.0]", "size = [ 640.5, 480.0]", "positive integers"),
        ("[cam_a]", "[cam_a", "not valid TOML"),
    ],
)
def test_load_calib_malformed(tmp_path, old, new, msg):
    assert old in _GOOD
    p = tmp_path / "bad.toml"
    p.write_text(_GOOD.replace(old, new, 1))
    with pytest.raises(ValueError, match=msg):
        load_calib_toml(p)


def test_load_calib_no_camera(tmp_path):
    p = tmp_path / "meta.toml"
    p.write_text("[metadata]\nadjusted = false\n")
    with pytest.raises(ValueError, match="no camera"):
        load_calib_toml(p)
