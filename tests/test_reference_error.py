"""experiments.reference_error: the error figures on arrays whose answers are known."""

import numpy as np
import pytest

from experiments import reference_error as re_


def _clip(T=60, J=24, seed=0):
    return np.random.default_rng(seed).normal(size=(T, J, 3))


def test_clip_errors_separate_the_root_from_the_pose():
    gt = _clip()
    shifted = gt + np.array([0.03, 0.04, -0.02])  # the whole body moved: root error only
    e = re_.clip_errors(shifted, gt)
    np.testing.assert_allclose(e["dist"], np.sqrt(0.03**2 + 0.04**2 + 0.02**2))
    np.testing.assert_allclose(e["root_xy"], 0.05)
    np.testing.assert_allclose(e["root_z"], 0.02)
    np.testing.assert_allclose(e["pose"], 0.0, atol=1e-12)
    np.testing.assert_allclose(e["speed"], 0.0, atol=1e-12)  # a fixed offset moves nothing
    bent = gt.copy()
    bent[:, 5] += [0.0, 0.0, 0.24]  # one joint of 24 off by 24 cm: 1 cm on average, pelvis untouched
    e = re_.clip_errors(bent, gt)
    np.testing.assert_allclose(e["pose"], 0.01)
    np.testing.assert_allclose(e["root_xy"], 0.0)
    with pytest.raises(ValueError):
        re_.clip_errors(gt[:, :, :2], gt[:, :, :2])


def test_lag_correlation_tells_white_noise_from_a_lasting_error():
    rng = np.random.default_rng(1)
    white = [rng.normal(size=(400, 24, 3)) for _ in range(3)]
    assert abs(re_.lag_correlation(white, 5)) < 0.05
    fixed = [np.broadcast_to(rng.normal(size=(1, 24, 3)), (400, 24, 3)) for _ in range(3)]
    np.testing.assert_allclose(re_.lag_correlation(fixed, 5), 1.0)
    t = np.arange(400)[:, None, None]
    slow = [np.sin(2 * np.pi * t / 200.0 + rng.normal(size=(1, 24, 3))) for _ in range(3)]  # 200-frame period
    c1, c15 = re_.lag_correlation(slow, 1), re_.lag_correlation(slow, 15)
    assert 0.99 < c1 <= 1.0 and 0.8 < c15 < c1  # cos(2 pi 15 / 200) = 0.89
    assert np.isnan(re_.lag_correlation([np.zeros((3, 24, 3))], 5))  # too short for the lag


def test_summarise_pools_frames_and_counts_shares():
    gt = np.zeros((10, 24, 3))
    near, far = gt + [0.05, 0.0, 0.0], gt + [0.0, 0.3, 0.0]
    s = re_.summarise([re_.clip_errors(near, gt), re_.clip_errors(far, gt)])
    assert s["frames"] == 20
    np.testing.assert_allclose(s["mean_joint_distance_mm"], 175.0)
    assert s["share_over_0.1m"] == 0.5 and s["share_over_0.2m"] == 0.5
    np.testing.assert_allclose(s["root_xy_mm"], 175.0)


def test_foot_sliding_counts_the_followed_feet_where_the_true_ones_stand():
    from mjxmocap.eval import metrics as M

    T = 20
    gt = np.zeros((T, 24, 3))
    gt[:, :, 0] = np.arange(T)[:, None] * 0.05  # the true body walks 5 cm a frame: no foot planted
    gt[:, list(M.FOOT_JOINTS)] = 0.0  # except the feet, which stand
    pred = gt.copy()
    pred[:, list(M.FOOT_JOINTS), 1] = np.arange(T)[:, None] * 0.02  # the followed feet skate 2 cm a frame
    e = re_.clip_errors(pred, gt)
    assert e["slide"].size == (T - 1) * len(M.FOOT_JOINTS)
    np.testing.assert_allclose(e["slide"], 0.02)
    np.testing.assert_allclose(re_.summarise([e])["foot_sliding_mm"], 20.0)
    np.testing.assert_allclose(float(M.foot_sliding(pred, gt)), 20.0, rtol=1e-5)  # the metric's own rule
    assert re_.clip_errors(gt, gt)["slide"].max() == 0.0


def test_noise_set_reaches_the_noise_model_and_bad_input_is_refused(capsys):
    # every term of the noise off: the noisy references are the clean ones
    off = ["joint_sigma=0", "root_rot_sigma=0", "root_pos_sigma=0", "height_drift_m=0", "slide_m=0", "outlier_prob=0"]
    errs, names, ncfg = re_.noise_model_errors(12, 1, noise_set=off)
    assert len(names) == len(errs) == 8 and ncfg["joint_sigma"] == 0.0 and ncfg["pose_drift_rad"] == 0.0
    s = re_.summarise(errs)
    assert s["mean_joint_distance_mm"] < 1e-3 and s["speed_error_mm"] < 1e-3
    # only the jitter on: its pose error scales with joint_sigma; the root stays put
    half = re_.summarise(re_.noise_model_errors(12, 1, noise_set=off[1:] + ["noise.joint_sigma=0.02"])[0])
    full = re_.summarise(re_.noise_model_errors(12, 1, noise_set=off[1:] + ["joint_sigma=0.04"])[0])
    assert half["root_xy_mm"] < 1e-3 and 1.6 < full["pose_error_mm"] / half["pose_error_mm"] < 2.4
    assert re_.main(["--seeds", "none", "--set", "joint_sigma"]) == 2
    assert re_.main(["--seeds", "none", "--set", "no_such_key=1", "--max-frames", "12"]) == 2
    assert re_.main(["--seeds", "", "--drift", "0"]) == 2
    err = capsys.readouterr().err
    assert "expected KEY=VALUE" in err and "no key" in err and "need at least one seed" in err
