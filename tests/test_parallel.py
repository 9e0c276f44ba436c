"""Data parallelism: the batch-axis mesh helpers, and 1 vs 4 (virtual CPU) devices end to end."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from mjxmocap import parallel
from mjxmocap.physics import train

HERE = os.path.dirname(os.path.abspath(__file__))


# -- cheap: host-side helpers on this process's single device ---------------------------
def test_pad_batch_repeats_the_last_row_and_checks_sizes():
    tree = {"a": np.arange(6).reshape(3, 2), "b": np.ones(3, bool)}
    out = parallel.pad_batch(tree, 5)
    assert out["a"].shape == (5, 2) and out["b"].shape == (5,)
    np.testing.assert_array_equal(out["a"][3:], [[4, 5], [4, 5]])
    assert parallel.pad_batch(tree, 3)["a"] is not None
    with pytest.raises(ValueError, match="larger than"):
        parallel.pad_batch(tree, 2)


def test_mesh_and_sharded_jit_on_one_device():
    mesh = parallel.batch_mesh()
    assert mesh.axis_names == ("batch",) and mesh.devices.size == jax.device_count()
    assert parallel.padded_size(5, mesh) % mesh.devices.size == 0
    with pytest.raises(ValueError, match="devices"):
        parallel.batch_mesh(jax.device_count() + 1)
    x = parallel.put_batch(np.arange(8.0).reshape(4, 2), mesh)
    w = parallel.put_replicated(np.float32(3.0), mesh)
    f = parallel.shard_batched(lambda w, x: {"y": w * x}, mesh, batched=(1,))
    np.testing.assert_allclose(parallel.to_host(f(w, x))["y"], 3.0 * np.arange(8.0).reshape(4, 2))


def test_initialize_distributed_is_a_no_op_for_a_single_process(monkeypatch):
    for k in parallel._DIST_ENV:
        monkeypatch.delenv(k, raising=False)
    assert parallel.initialize_distributed() is False


def test_training_device_split_errors():
    cfg = train.default_config().copy_and_resolve_references()
    cfg.ppo.num_envs, cfg.ppo.batch_size, cfg.ppo.num_minibatches = 8, 6, 3
    with pytest.raises(ValueError, match="multiple of ppo.num_envs"):
        train.check_devices(cfg)
    cfg.ppo.num_minibatches = 4
    assert train.check_devices(cfg) == jax.device_count()


# -- 1 vs 4 devices in a subprocess (the device count is fixed when jax starts) ------------
def _run_four_devices(tmp_path_factory, parts: str) -> dict:
    out = tmp_path_factory.mktemp("md") / "md.json"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    r = subprocess.run([sys.executable, os.path.join(HERE, "multidevice_check.py"), "4", str(out), parts],
                       env=env, capture_output=True, text=True, timeout=1500)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    if "capture" in parts:
        res["capture_row0"] = dict(np.load(out.parent / "capture_row0.npz"))
    return res


@pytest.fixture(scope="module")
def four_devices(tmp_path_factory):
    """The kinematic sampler and Brax PPO over 4 devices (minutes: small programs)."""
    return _run_four_devices(tmp_path_factory, "sampler,ppo")


@pytest.fixture(scope="module")
def four_devices_capture(tmp_path_factory):
    """The whole capture sharded over 4 devices, a capture compile of its own (2 cores: ~1 min on C, ~10 on MJX)."""
    return _run_four_devices(tmp_path_factory, "capture")


@pytest.mark.slow
def test_sharded_sampler_equals_one_device(four_devices):
    assert four_devices["devices"] == 4
    # the same random draws whatever the sharding: only float rounding differs
    assert four_devices["sampler_max_abs_diff"] < 1e-4


@pytest.mark.expensive
def test_sharded_capture_matches_one_device(four_devices_capture, shipped_capture):
    r = four_devices_capture
    assert r["capture_shards"] == 4 and r["capture_out_sharding"] == "P('batch',)"
    assert r["capture_rows_finite"]
    # Row 0 of the 4-device batch against the same clip captured alone, on one device, in the
    # pytest process, over the clip's frames (stitched as the CLI does). The two processes run
    # XLA with different device counts, so rounding differs from the first operation on, and the
    # simulation is chaotic: measured, joints agree to 1e-5 m on the first frames, the median
    # frame to 2.5 mm, but where one side fails to track and re-initialises and the other does
    # not (near the clip's end) frames differ by up to 0.8 m. Each side on its own is
    # reproducible: two processes of each gave bit-identical outputs (measured, 2026-12-17),
    # so the difference is the device count's rounding, not a race. Window 0 (the first STRIDE frames)
    # depends on no later window, so it must agree tightly: joints within 3 cm on every frame
    # (measured 2026-12-17: 9.2 mm at worst, on frames 13-16; CI's CPU rounds differently),
    # flags on 95 % of its frames (contact flags where a sole is within 1 cm of the floor, where
    # the simulator's contacts switch, may flip); over the whole clip the median frame within 2 cm. Another clip or
    # scrambled rows would be off by metres.
    from capture_case import STRIDE, T

    from mjxmocap.capture import pipeline as P

    one = {k: np.asarray(v[0]) for k, v in shipped_capture["out"].items()}
    many = r["capture_row0"]
    assert set(one) == set(many)
    w0 = slice(0, STRIDE)
    # where a flag may flip: a sole near the floor (simulator contacts) or near the height rule's threshold
    cfg = P.default_config()
    hover = 0.0 if cfg.contacts == "sim" else cfg.contact_height
    for k in one:
        assert one[k].shape == many[k].shape, k
        if k in P.PER_WINDOW:
            continue
        a, b = P.stitch(one[k], T, STRIDE), P.stitch(many[k], T, STRIDE)
        if a.dtype == bool:
            flips = (a != b)[w0]
            if k == "contacts":
                h1, h2 = (P.stitch(x["sole_height"], T, STRIDE)[w0] for x in (one, many))
                flips = flips & (np.minimum(np.abs(h1 - hover), np.abs(h2 - hover)) >= 0.01)
            assert np.mean(flips) <= 0.05, (k, flips.sum())
        elif k in ("joints", "x_kin"):
            d = a.astype(np.float64) - b
            # per frame: mean joint distance (m), or mean |difference| of the motion vector
            dist = np.linalg.norm(d, axis=-1).mean(-1) if k == "joints" else np.abs(d).mean(-1)
            assert dist.shape == (a.shape[0],), (k, dist.shape)
            assert dist[w0].max() < 0.03 and np.median(dist) < 0.02, (k, dist[w0].max(), np.median(dist))


@pytest.mark.slow
def test_brax_ppo_trains_over_four_devices(four_devices):
    r = four_devices
    assert r["ppo_devices"] == 4 and r["ppo_checkpoint"]
    assert r["ppo_rewards"][0] < -9 and r["ppo_rewards"][-1] > -7, r["ppo_rewards"]
