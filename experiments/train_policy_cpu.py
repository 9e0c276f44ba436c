"""Reduced policy training for a 2-core CPU: a few clips, small batch.

Shows learning within minutes (reward and episode length rise); the real
run uses train_policy_gpu.py on a GPU.
"""

from mjxmocap.physics import train


def get_config():
    c = train.default_config().copy_and_resolve_references()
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
