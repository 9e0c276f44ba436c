"""experiments/noise_knockout.py: the reference noise taken apart, one part at a time."""

import numpy as np
import pytest

from experiments import noise_knockout as nk
from mjxmocap.config import apply_overrides
from mjxmocap.physics import env as envlib
from mjxmocap.physics import evaluate as ev
from mjxmocap.physics import noise as noise_lib

JITTER = ("joint_sigma", "root_rot_sigma", "root_pos_sigma")
DRIFT = ("height_drift_m", "slide_m")


def _noise(variant):
    return apply_overrides(ev.judged_env_config(envlib.default_config()), list(nk.VARIANTS[variant])).noise


def test_each_variant_switches_off_its_part_and_nothing_else():
    full = noise_lib.default_noise_config()
    assert all(full[k] > 0 for k in JITTER + DRIFT) and full.outlier_prob > 0
    parts = {"jitter": JITTER, "outliers": ("outlier_prob",), "root_drift": DRIFT}
    for name, keys in parts.items():
        off, only = _noise(f"no_{name}"), _noise(f"only_{name}")
        others = [k for p, ks in parts.items() if p != name for k in ks]
        assert all(off[k] == 0 for k in keys) and all(off[k] == full[k] for k in others), name
        assert all(only[k] == full[k] for k in keys) and all(only[k] == 0 for k in others), name
    assert _noise("full").to_dict() == full.to_dict()


def _row(frames, err=100.0, success=None):
    """A physics.evaluate per-clip row (summarize's keys) held for ``frames`` at ``err`` mm."""
    return {"frames_before_failure": frames, "frames_scored": max(frames, 1),
            "success": frames == 299 if success is None else success, "mean_body_error_mm": err,
            "root_error_mm": err, "root_aligned_error_mm": err, "foot_sliding_mm": 0.0,
            "penetration_mm": 0.0, "penetration_freq": 0.0}  # fmt: skip


def _rows(frames, err=100.0):
    return [_row(f, err) for f in frames]


def test_summary_weighs_the_error_by_the_frames_scored():
    rows = [[_row(10, 200.0, success=False), _row(299, 50.0, success=True)]]
    s = nk.summary(rows)
    assert s["clip_draws"] == 2 and s["mean_frames_held"] == pytest.approx(154.5) and s["held_to_end"] == 0.5
    assert s["body_error_by_frames_mm"] == pytest.approx((10 * 200 + 299 * 50) / 309)


def test_paired_counts_clip_draws_and_tests_them():
    a = [_rows([10, 20, 30]), _rows([40, 50, 60])]
    b = [_rows([15, 20, 25]), _rows([45, 55, 65])]
    p = nk.paired(a, b)
    assert (p["longer"], p["shorter"], p["same"]) == (4, 1, 1)
    assert p["ratio"] == pytest.approx(np.mean([15, 20, 25, 45, 55, 65]) / np.mean([10, 20, 30, 40, 50, 60]))
    assert p["sign_test_p"] == pytest.approx(0.375)  # 2 * P(X <= 1), X ~ Bin(5, 1/2)


def test_bad_arguments_give_a_message_and_exit_code_2(tmp_path, capsys):
    assert nk.main(["--policies", "a,b,c"]) == 2
    assert "one or two" in capsys.readouterr().err
    assert nk.main(["--policies", str(tmp_path / "missing.msgpack")]) == 2
    assert "missing.msgpack" in capsys.readouterr().err
    pol = "assets/policy/tracking_policy.msgpack"
    assert nk.main(["--policies", pol, "--variants", "full,no_gravity"]) == 2
    assert "no_gravity" in capsys.readouterr().err
