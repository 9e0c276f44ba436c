"""Run in a subprocess by test_parallel.py with N virtual CPU devices (the flag must precede jax).

    python tests/multidevice_check.py N OUT.json [PARTS]

PARTS: comma-separated, of ``sampler,capture,ppo`` (default all). Compares,
on the same inputs, one device against a mesh of N:
- ``sampler``: the kinematic denoiser sampler (no physics) -> must agree to float rounding;
- ``capture``: the full physics-guided capture sharded over N devices, batch row 0 =
  capture_case. Its outputs go to OUT.json's folder as capture_row0.npz; test_parallel
  compares them with the one-device capture of the same case that the main pytest
  process compiles anyway (conftest.shipped_capture), so this process compiles the
  capture once, not twice. Random draws are per element (partitionable threefry),
  so row 0 of a batch draws what a batch of one draws;
- ``ppo``: Brax PPO on a toy task over N devices learns, checkpoints and reports N devices.
"""

import json
import os
import sys
import time

N = int(sys.argv[1])
OUT = os.path.abspath(sys.argv[2])
PARTS = set((sys.argv[3] if len(sys.argv) > 3 else "sampler,capture,ppo").split(","))
os.environ["XLA_FLAGS"] = (
    f"--xla_cpu_enable_concurrency_optimized_scheduler=false --xla_force_host_platform_device_count={N}"
)
os.environ["JAX_PLATFORMS"] = "cpu"

import jax  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap import parallel  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.models import denoiser as dn  # noqa: E402
from mjxmocap.motion.bank import MotionBank  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402
from mjxmocap.vision import synthetic as syn  # noqa: E402


def diff(a, b):
    return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))


def main():
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # capture_case, test_physics_train
    res = {"devices": jax.device_count()}
    models, params = P.load_models(**P.default_model_paths())
    clips = [m for m, _ in MotionBank.load().clips("heldout", mirror=False)][: N - 1]  # padded to N
    T = 60
    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    kws, cws, cams = [], [], []
    for i, m in enumerate(clips):
        s = syn.synthesize(jax.random.PRNGKey(i), m.root_trans[:T], m.rot6d[:T], off, lm, models.dn_cfg.obs)
        kw, cw = P.window_batch(np.asarray(s.kp2d), np.asarray(s.conf), models.window, 32)
        kws.append(kw)
        cws.append(cw)
        cams.append(jax.tree.map(np.asarray, s.camera))
    kp, cf = np.stack(kws), np.stack(cws)
    cam = jax.tree.map(lambda *a: np.stack(a), *cams)
    mesh = parallel.batch_mesh(N)
    key = jax.random.PRNGKey(0)
    n = parallel.padded_size(len(kp), mesh)
    assert n == N, (n, N)
    kpN, cfN, camN = parallel.put_batch(parallel.pad_batch((kp, cf, cam), n), mesh)

    if "sampler" in PARTS:
        res["sampler_max_abs_diff"] = check_sampler(models, params, key, (kp, cf, cam), (kpN, cfN, camN), mesh)
    if "capture" in PARTS:
        res.update(check_capture(models, params, key, clips, mesh, off, lm))
    if "ppo" in PARTS:
        res.update(check_ppo())
    return res


def check_sampler(models, params, key, host, sharded, mesh):
    """Max |one device - N devices| of the kinematic sampler on the first window of every clip."""
    from mjxmocap.models import vae as vaelib

    _, encode, _ = vaelib.make_vae(models.vae_cfg)
    _, apply = dn.make_denoiser(models.dn_cfg.model)
    sampler = dn.make_sampler(apply, dn.make_schedule(5), 5, 0, int(models.dn_cfg.model.steps))

    def sample(params, key, kp, cf, cam):
        feats = jax.vmap(feat.make_features)(kp[:, 0], cf[:, 0], cam)
        mu, sigma = encode(params["vae"], feats)
        return sampler(params["denoiser"], key, mu, sigma, feats)[0]

    one = jax.tree.map(np.asarray, jax.jit(sample)(params, key, *host))
    many = parallel.to_host(parallel.shard_batched(sample, mesh, batched=(2, 3, 4))(params, key, *sharded))
    return diff(one, many[: len(host[0])])


def check_capture(models, params, key, clips, mesh, off, lm):
    """The whole capture, sharded: row 0 = capture_case, the other rows other held-out clips."""
    res = {}
    from capture_case import STRIDE, capture_case
    from capture_case import T as T_CASE

    kw0, cw0, cam0 = capture_case(models)
    rows_k, rows_c, rows_cam = [kw0], [cw0], [cam0]
    for i, m in enumerate(clips[: N - 1]):
        s = syn.synthesize(jax.random.PRNGKey(10 + i), m.root_trans[:T_CASE], m.rot6d[:T_CASE], off, lm,
                           models.dn_cfg.obs)  # fmt: skip
        kw, cw = P.window_batch(np.asarray(s.kp2d), np.asarray(s.conf), models.window, STRIDE, len(kw0))
        rows_k.append(kw)
        rows_c.append(cw)
        rows_cam.append(jax.tree.map(np.asarray, s.camera))
    camB = jax.tree.map(lambda *a: np.stack(a), *rows_cam)
    kpB, cfB, camB = parallel.put_batch((np.stack(rows_k), np.stack(rows_c), camB), mesh)
    capN = parallel.shard_batched(P.make_capture(models), mesh, batched=(2, 3, 4))
    t = time.time()
    outN = capN(params, key, kpB, cfB, camB)
    res["capture_n_s"] = time.time() - t
    res["capture_out_sharding"] = str(outN["qpos"].sharding.spec)
    res["capture_shards"] = len(outN["qpos"].addressable_shards)
    many = parallel.to_host(outN)
    res["capture_rows_finite"] = bool(all(np.all(np.isfinite(np.asarray(v, np.float32))) for v in many.values()))
    np.savez(os.path.join(os.path.dirname(OUT), "capture_row0.npz"), **{k: np.asarray(v[0]) for k, v in many.items()})
    return res


def check_ppo():
    """Brax PPO over N devices (tiny toy task from test_physics_train)."""
    import tempfile

    from test_physics_train import Reach, _cfg

    from mjxmocap.physics import train

    res = {}
    cfg = _cfg()
    with tempfile.TemporaryDirectory() as d:
        _, summary = train.train(cfg, d, env=Reach(), log=lambda *_: None)
        res["ppo_devices"] = summary["devices"]
        res["ppo_rewards"] = [h["eval/episode_reward"] for h in summary["history"]]
        res["ppo_checkpoint"] = os.path.exists(os.path.join(d, "policy_latest.msgpack"))
    return res


if __name__ == "__main__":
    out = main()
    with open(OUT, "w") as f:
        json.dump(out, f, indent=2)
