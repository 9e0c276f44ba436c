"""Scaling over devices: the compiled capture and PPO training on 1..N devices of one host.

    python -m experiments.bench_scaling [--devices 1,2,4,8] [--per-device-batch 256]
        [--clip-seconds 10] [--ppo-envs-per-device 1024] [--ppo-steps 4000000] [--skip-ppo] [--out JSON]

Weak scaling, as for data-parallel work: each device gets the same share
(``--per-device-batch`` clips for the capture, ``--ppo-envs-per-device``
environments for Brax PPO), so the ideal throughput on N devices is N times
that on one. Reported per device count: throughput (frames/s; env steps/s),
compile time, and efficiency = throughput_N / (N x throughput_1); the issue's
target is >= 0.9. The capture is the batch evaluation's path
(``parallel.shard_batched`` over a batch-axis mesh); PPO uses Brax's pmap
(``ppo.max_devices_per_host``). Writes
``experiments/results/bench_scaling_<platform>.json`` after every row.

On a CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` makes N
virtual devices: that checks the script, not the scaling (they share cores).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from experiments.bench_capture import synthetic_windows  # noqa: E402
from mjxmocap import parallel  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.jsonio import dump_json  # noqa: E402


def capture_row(models, params, cfg, kw, cw, camera, n: int, per_device: int, repeats: int) -> dict:
    mesh = parallel.batch_mesh(n)
    b = per_device * n
    fn = parallel.shard_batched(P.make_capture(models, cfg), mesh, batched=(2, 3, 4))
    args = parallel.put_batch((np.repeat(kw[None], b, 0), np.repeat(cw[None], b, 0),
                               jax.tree.map(lambda x: np.repeat(x[None], b, 0), camera)), mesh)  # fmt: skip
    dp = parallel.put_replicated(params, mesh)
    t = time.time()
    compiled = fn.lower(dp, jax.random.PRNGKey(0), *args).compile()
    t_compile = time.time() - t
    times = []
    for r in range(repeats + 1):
        t = time.time()
        jax.block_until_ready(compiled(dp, jax.random.PRNGKey(r), *args))
        times.append(time.time() - t)
    run = float(np.median(times[1:]))
    T = (kw.shape[0] - 1) * int(cfg.stride) + kw.shape[1]
    return {"devices": n, "clips": b, "compile_s": t_compile, "run_s": run, "frames_per_s": b * T / run}


def ppo_row(n: int, envs_per_device: int, steps: int) -> dict:
    from mjxmocap.config import load_config_file
    from mjxmocap.physics import train

    cfg = load_config_file(os.path.join(os.path.dirname(__file__), "train_policy_gpu.py")).copy_and_resolve_references()
    p = cfg.ppo
    p.max_devices_per_host = n
    p.num_envs = envs_per_device * n
    # keep the per-device minibatch as in the GPU config: batch grows with the devices
    p.batch_size = max(1, p.num_envs // p.num_minibatches)
    p.num_timesteps = int(steps)
    p.num_evals = 3
    p.run_evals = False
    p.log_training_metrics = True
    p.training_metrics_steps = max(int(steps) // 4, 1)
    with tempfile.TemporaryDirectory() as d:
        t = time.time()
        _, summary = train.train(cfg, d, log=lambda *_: None)
        wall = time.time() - t
    rows = [h for h in summary["history"] if "episode/sps" in h or "training/sps" in h]
    sps = [h.get("training/sps", h.get("episode/sps")) for h in rows[1:]] or [float("nan")]  # first row: compile
    return {"devices": n, "envs": int(p.num_envs), "env_steps": summary["total_env_steps"], "wall_s": wall,
            "env_steps_per_s": float(np.median(sps))}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", default=None, help="comma-separated device counts (default 1, 2, 4, ... up to all)")
    ap.add_argument("--per-device-batch", type=int, default=256)
    ap.add_argument("--clip-seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--ppo-envs-per-device", type=int, default=1024)
    ap.add_argument("--ppo-steps", type=int, default=4_000_000, help="env steps per PPO run")
    ap.add_argument("--skip-ppo", action="store_true")
    ap.add_argument("--skip-capture", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    parallel.initialize_distributed()
    total = jax.device_count()
    counts = [int(x) for x in a.devices.split(",")] if a.devices else [2**i for i in range(8) if 2**i <= total]
    if any(not 1 <= n <= total for n in counts):
        print(f"error: --devices {counts}: this machine has {total} devices", file=sys.stderr)
        return 2
    out = a.out or os.path.join(P.REPO, "experiments", "results", f"bench_scaling_{jax.default_backend()}.json")
    res = {"command": " ".join(["python -m experiments.bench_scaling", *(argv if argv is not None else sys.argv[1:])]),
           "device": jax.devices()[0].device_kind, "platform": jax.default_backend(), "devices_available": total,
           "host": platform.node(), "cpus": os.cpu_count(), "capture": [], "ppo": []}  # fmt: skip

    def write():
        for key, rate in (("capture", "frames_per_s"), ("ppo", "env_steps_per_s")):
            rows = res[key]
            base = next((r[rate] for r in rows if r["devices"] == 1), None)
            for r in rows:
                r["efficiency"] = r[rate] / (r["devices"] * base) if base else None
        dump_json(out, res)

    if not a.skip_capture:
        models, params = P.load_models(**P.default_model_paths())
        cfg = P.default_config().copy_and_resolve_references()
        kw, cw, camera = synthetic_windows(models, int(round(a.clip_seconds * 30)), int(cfg.stride))
        for n in counts:
            r = capture_row(models, params, cfg, kw, cw, camera, n, a.per_device_batch, a.repeats)
            res["capture"].append(r)
            write()
            print(f"capture  {n} devices: {r['clips']:5d} clips, compile {r['compile_s']:6.1f} s, "
                  f"{r['frames_per_s']:9.1f} frames/s, efficiency {r['efficiency']}", flush=True)  # fmt: skip
    if not a.skip_ppo:
        for n in counts:
            r = ppo_row(n, a.ppo_envs_per_device, a.ppo_steps)
            res["ppo"].append(r)
            write()
            print(f"ppo      {n} devices: {r['envs']:6d} envs, {r['env_steps_per_s']:9.0f} env steps/s, "
                  f"efficiency {r['efficiency']}", flush=True)  # fmt: skip
    write()
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
