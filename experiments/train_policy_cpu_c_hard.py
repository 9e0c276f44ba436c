"""The hard-clip recipe (train_policy_gpu_speeds_root_wide_drift_hard.py) on a CPU-only machine.

Same data, reward, noise, hard-clip weights, networks and observation as the
GPU arm, so it resumes `assets/policy/training_state.msgpack` with its critic;
only the physics engine and the batch change, to what two CPU cores can step:

- `env.physics = "mujoco_c"`: the substeps run in MuJoCo C through a host
  callback (1,548 env steps/s at 256 envs on the 2-core CPU, 11.9x MJX;
  `experiments/results/bench_train_cpu.json`; this config ran at 4.7-4.8 k
  on 2026-12-24, docs/MEASUREMENTS.md "GPU round 21"). A policy moves
  between the engines (README, "Training on a CPU").
- 512 envs, one 20-step unroll each per update (10,240 env steps), 4
  minibatches of 128 sequences (2,560 transitions), 2 epochs: 8 gradient steps
  per update, one per 1,280 env steps. The GPU arm takes one per 2,560 on
  minibatches four times as large; the learning rate stays at its 5e-5.
- A checkpoint every 100 k env steps (`ppo.num_evals` over
  `ppo.num_timesteps`), so a run stopped at any point keeps its last one.

    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false \\
    python -m mjxmocap.physics.train --config experiments/train_policy_cpu_c_hard.py \\
        --out runs/cpu_hard --resume assets/policy/training_state.msgpack
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift_hard.py")).unlock()
    c.env.physics = "mujoco_c"
    c.ppo.num_envs = 512
    c.ppo.batch_size = 128
    c.ppo.num_minibatches = 4
    c.ppo.unroll_length = 20
    c.ppo.num_updates_per_batch = 2
    c.ppo.num_timesteps = 20_000_000
    c.ppo.num_evals = 200  # a checkpoint every 100 k env steps
    c.ppo.training_metrics_steps = 100_000
    c.ppo.num_eval_envs = 64
    return c.lock()
