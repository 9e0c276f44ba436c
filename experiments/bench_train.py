"""Env steps/s of the full tracking env (policy + physics) inside Brax PPO.

    python -m experiments.bench_train [--physics mjx,mujoco_c] [--envs 256] [--steps 30000]

Runs Brax PPO briefly for each physics engine x batch size, side by side in
one run, on the motion bank's train clips, and reads the env steps/s Brax
measures per training-metrics window (the first window, which holds the
compile, is left out). Writes ``experiments/results/bench_train_<platform>.json``
with the ratio of each engine to MJX.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import jax
import numpy as np

from mjxmocap.physics import train


def _rates(history):
    rows = [h for h in history if "episode/sps" in h or "training/sps" in h]
    return [float(h.get("episode/sps", h.get("training/sps"))) for h in rows][1:]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    on_gpu = jax.default_backend() == "gpu"
    ap.add_argument("--physics", default="mjx" if on_gpu else "mjx,mujoco_c")
    ap.add_argument("--envs", default="1024,4096" if on_gpu else "256")
    ap.add_argument("--steps", type=float, default=3e6 if on_gpu else 3e4)
    default_cfg = "experiments/train_policy_gpu.py" if on_gpu else "experiments/train_policy_cpu_c.py"
    ap.add_argument("--config", default=default_cfg)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = a.out or os.path.join(os.path.dirname(__file__), "results", f"bench_train_{jax.default_backend()}.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)
    res = {"command": " ".join(["python -m experiments.bench_train", *(argv if argv is not None else sys.argv[1:])]),
           "device": str(jax.devices()[0].device_kind), "host": platform.node(), "cpu_cores": os.cpu_count(),
           "config": a.config, "runs": {}}  # fmt: skip
    for n in [int(x) for x in a.envs.split(",")]:
        for phys in a.physics.split(","):
            cfg = train.load_config_file(a.config).copy_and_resolve_references()
            cfg.env.physics = phys
            p = cfg.ppo
            p.num_envs = n
            p.batch_size = min(p.batch_size, n)
            p.num_timesteps = int(a.steps)
            per_iter = p.batch_size * p.num_minibatches * p.unroll_length
            p.num_evals, p.run_evals, p.log_training_metrics = 2, False, True
            p.training_metrics_steps = per_iter  # one window per PPO iteration
            t = time.time()
            _, summary = train.train(cfg, f"/tmp/bench_train_{phys}_{n}", log=lambda *x: print(*x, flush=True))
            rates = _rates(summary["history"])
            sub = int(cfg.env.humanoid.sim_hz / cfg.env.control_hz)
            sps = float(np.median(rates)) if rates else None
            res["runs"][f"{phys}/{n}"] = {"physics": phys, "envs": n, "env_steps_per_s": sps, "windows": rates,
                                          "physics_steps_per_s": sps * sub if sps else None, "substeps": sub,
                                          # compile + the first PPO iteration
                                          "first_window_wall_s": summary["history"][0]["wall_s"]
                                          if summary["history"] else None,
                                          "wall_s": time.time() - t}  # fmt: skip
            print(phys, n, res["runs"][f"{phys}/{n}"], flush=True)
        base = res["runs"].get(f"mjx/{n}", {}).get("env_steps_per_s")
        for phys in a.physics.split(","):
            r = res["runs"][f"{phys}/{n}"]
            r["ratio_to_mjx"] = r["env_steps_per_s"] / base if base and r["env_steps_per_s"] else None
        with open(out, "w") as f:
            json.dump(res, f, indent=2)
    print("wrote", out)


if __name__ == "__main__":
    main()
