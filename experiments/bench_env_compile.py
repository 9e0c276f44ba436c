"""Compile time and run time of the training step for three ways to reset.

    python -m experiments.bench_env_compile [--envs 16] [--steps 20]

The training step is Brax's auto-reset wrapper around the tracking env: every
control step also builds a fresh reset state for every env (kept where an
episode ended). Variants of that reset state: ``forward`` (mjx.forward, the
old way), ``kinematics`` (mjx.kinematics) and ``fk`` (the skeleton's own FK
for the tracked bodies, what env.data_at does now). Writes
``experiments/results/reset_compile_<platform>.json``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjxmocap.body import humanoid as hu
from mjxmocap.jsonio import dump_json
from mjxmocap.physics import env as envlib
from mjxmocap.physics import reference as reflib
from mjxmocap.physics import train as trainlib


class _Forward(envlib.TrackingEnv):
    def data_at(self, qpos, qvel):
        return mjx.forward(self._mx, mjx.make_data(self._mx).replace(qpos=qpos, qvel=qvel))


class _Kinematics(envlib.TrackingEnv):
    def data_at(self, qpos, qvel):
        return mjx.kinematics(self._mx, mjx.make_data(self._mx).replace(qpos=qpos, qvel=qvel))


VARIANTS = {"forward": _Forward, "kinematics": _Kinematics, "fk": envlib.TrackingEnv}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--config", default="experiments/train_policy_gpu.py")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = a.out or os.path.join(os.path.dirname(__file__), "results", f"reset_compile_{jax.default_backend()}.json")
    cfg = trainlib.load_config_file(a.config)
    clips, _ = trainlib.load_clips(cfg)
    spec = hu.build(cfg.env.humanoid)
    ref = reflib.build_reference(spec, clips[:6], fps=cfg.env.control_hz)
    res = {"command": " ".join(["python -m experiments.bench_env_compile", *(argv or sys.argv[1:])]),
           "device": str(jax.devices()[0].device_kind), "host": platform.node(), "cpu_count": os.cpu_count(),
           "envs": a.envs, "what": "jit(auto-reset wrapper step): compile s, ms per control step",
           "variants": {}}  # fmt: skip
    for name, cls in VARIANTS.items():
        env = trainlib.wrap_for_training(cls(ref, cfg.env, spec), cfg.ppo.episode_length)
        s = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), a.envs))
        act = jnp.zeros((a.envs, env.action_size))
        t = time.time()
        step = jax.jit(env.step).lower(s, act).compile()
        compile_s = time.time() - t
        s = step(s, act)
        jax.block_until_ready(s.obs)
        t = time.time()
        for _ in range(a.steps):
            s = step(s, act)
        jax.block_until_ready(s.obs)
        row = {"compile_s": compile_s, "step_ms": 1000 * (time.time() - t) / a.steps,
               "mean_reward": float(jnp.mean(s.reward))}  # fmt: skip
        res["variants"][name] = row
        print(name, row, flush=True)
    base = res["variants"]["forward"]
    for row in res["variants"].values():
        row["compile_ratio_to_forward"] = row["compile_s"] / base["compile_s"]
        row["step_ratio_to_forward"] = row["step_ms"] / base["step_ms"]
    dump_json(out, res)
    print("wrote", out)


if __name__ == "__main__":
    main()
