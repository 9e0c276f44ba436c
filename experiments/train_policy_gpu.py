"""Full policy training on one GPU (H100): all train clips + mirrors.

Thousands of envs (PHC's success fell sharply below ~3K), wide MLPs, lr 3e-4
with observation normalisation. Run in <= 9-minute resumable chunks on the
lent machine (see README: GPU plan).
"""

from mjxmocap.physics import train


def get_config():
    c = train.default_config().copy_and_resolve_references()
    c.network.policy_hidden = (1024, 512, 256)
    c.network.value_hidden = (1024, 512, 256)
    c.ppo.num_timesteps = 60_000_000
    c.ppo.num_envs = 4096
    c.ppo.batch_size = 2048
    c.ppo.num_minibatches = 32
    c.ppo.unroll_length = 20
    c.ppo.num_updates_per_batch = 4
    c.ppo.episode_length = 300
    c.ppo.num_evals = 12
    c.ppo.num_eval_envs = 512
    # Measured on the H100: 321 s before the first update, 173 s of it the
    # eval rollout's compile. Report training-episode metrics instead and
    # evaluate with physics.evaluate after training.
    c.ppo.run_evals = False
    c.ppo.log_training_metrics = True
    c.ppo.training_metrics_steps = 2_000_000
    return c.lock()
