"""Reduced policy training for a 2-core CPU: a few clips, small batch.

Shows learning within minutes (reward and episode length rise) on MuJoCo C
physics (env.physics = "mujoco_c": 12x MJX's env steps/s inside PPO on the
2-core CPU, experiments/results/bench_train_cpu.json). The full runs:
train_policy_cpu_c.py (every clip, CPU) and train_policy_gpu.py (MJX, GPU).
Measured (2026-12-16, 2-core CPU shared with another training run, 8 min):
eval episode length 6.7 -> 10.2 frames (peak 11.1), eval reward 3.79 -> 5.52
(peak 6.20) over 307 k env steps.
"""

from mjxmocap.physics import train


def get_config():
    c = train.default_config().copy_and_resolve_references()
    c.env.physics = "mujoco_c"
    # Locomotion the PD servos nearly follow already: learning shows quickly.
    c.data.include = ("humanoid3d_walk", "humanoid3d_run", "amp_humanoid_walk", "humanoid3d_long_walk1")
    c.data.mirror = False
    c.network.policy_hidden = (256, 256)
    c.network.value_hidden = (256, 256)
    c.ppo.num_timesteps = 300_000
    c.ppo.num_envs = 64
    c.ppo.batch_size = 64
    c.ppo.num_minibatches = 4
    c.ppo.unroll_length = 10
    c.ppo.num_updates_per_batch = 4
    c.ppo.episode_length = 150
    c.ppo.num_evals = 6
    c.ppo.num_eval_envs = 32
    return c.lock()
