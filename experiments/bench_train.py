"""Control-steps/s of the full tracking env (policy + MJX physics) inside PPO.

    python -m experiments.bench_train [--envs 1024,4096] [--steps 2000000]

Runs Brax PPO briefly at each batch size on the motion bank's train clips
and reads the steps/s Brax measures over a training epoch (compile
excluded). Writes ``experiments/results/bench_train_<platform>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax

from mjxmocap.physics import train


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    on_gpu = jax.default_backend() == "gpu"
    ap.add_argument("--envs", default="1024,4096" if on_gpu else "32")
    ap.add_argument("--steps", type=float, default=3e6 if on_gpu else 2e4)
    default_cfg = "experiments/train_policy_gpu.py" if on_gpu else "experiments/train_policy_cpu.py"
    ap.add_argument("--config", default=default_cfg)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = a.out or os.path.join(os.path.dirname(__file__), "results", f"bench_train_{jax.default_backend()}.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    res = {"command": " ".join(["python -m experiments.bench_train", *(argv or sys.argv[1:])]),
           "device": str(jax.devices()[0].device_kind), "host": platform.node(), "config": a.config,
           "runs": {}}  # fmt: skip
    for n in [int(x) for x in a.envs.split(",")]:
        cfg = train.load_config_file(a.config).copy_and_resolve_references()
        cfg.ppo.num_envs = n
        cfg.ppo.batch_size = min(cfg.ppo.batch_size, n)
        cfg.ppo.num_timesteps = int(a.steps)
        cfg.ppo.num_evals = 2
        cfg.ppo.num_eval_envs = min(128, n)
        t = time.time()
        _, summary = train.train(cfg, f"/tmp/bench_train_{n}")
        sps = [h.get("training/sps", 0.0) for h in summary["history"] if "training/sps" in h]
        res["runs"][str(n)] = {"control_steps_per_s": max(sps) if sps else None, "wall_s": time.time() - t,
                               "substeps": int(cfg.env.humanoid.sim_hz / cfg.env.control_hz),
                               "physics_steps_per_s": (max(sps) * cfg.env.humanoid.sim_hz / cfg.env.control_hz)
                               if sps else None}  # fmt: skip
        print(n, res["runs"][str(n)], flush=True)
        with open(out, "w") as f:
            json.dump(res, f, indent=2)
    print("wrote", out)


if __name__ == "__main__":
    main()
