"""The lookahead arm (train_policy_gpu_speeds_root_wide_drift_hard_lookahead.py) on a CPU-only machine.

The hard-clip recipe seeing the reference 5, 10 and 15 frames ahead as well
as 1 and 2 (`env.ref_lookahead_extra`; a 1,077-input checkpoint resumed
with it widens its first layers at zero weight, docs/MEASUREMENTS.md, "Half a
second ahead"; the training state has the 2,151 inputs since GPU round 22),
with the substeps in MuJoCo C (`env.physics = "mujoco_c"`).

The batch keeps the GPU arm's update geometry at a quarter of its envs, not
train_policy_cpu_c_hard.py's small one: 2,048 envs, one 20-step unroll each
per update (40,960 env steps), 4 minibatches of 512 sequences (10,240
transitions, as on the GPU), 4 epochs: one gradient step per 2,560 env
steps, as the GPU arm takes. The small batch (one step per 1,280 env steps
on minibatches a quarter the size) took the 379.0 M state 7.4 M steps on
and held the held-out starts no longer (82.3 against 85.0 frames,
`failure_points_cpu_386.4M_vs_379.0M.json`).

    XLA_FLAGS=--xla_cpu_enable_concurrency_optimized_scheduler=false \\
    python -m mjxmocap.physics.train --config experiments/train_policy_cpu_c_hard_lookahead.py \\
        --out runs/cpu_lookahead --resume assets/policy/training_state.msgpack
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    # train_policy_cpu_c_hard.py is the hard-clip recipe on MuJoCo C; the GPU lookahead arm is that
    # recipe with these frames, so this is the same arm on MuJoCo C with the GPU's update geometry
    c = load_config_file(os.path.join(here, "train_policy_cpu_c_hard.py")).unlock()
    c.env.ref_lookahead_extra = (5, 10, 15)
    # as the GPU arm: weights from the training state's (489.6 M, GPU round 23) own evaluation
    c.data.hard_clips.eval = "experiments/results/policy_lookahead_489.6M_eval_mujoco_c_speed1.json"
    c.ppo.num_envs = 2048
    c.ppo.batch_size = 512
    c.ppo.num_updates_per_batch = 4
    c.ppo.num_timesteps = 40_960_000
    c.ppo.num_evals = 200  # a checkpoint every 204,800 env steps (5 updates)
    c.ppo.training_metrics_steps = 204_800
    return c.lock()
