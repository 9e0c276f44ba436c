"""Full policy training on a CPU-only machine: MuJoCo C physics (env.physics = "mujoco_c").

The GPU config's data (all train clips + mirrors), policy network and reward,
at a batch a few CPU cores can step: MuJoCo C through a host callback makes
PPO 11.9x faster than MJX on the 2-core CPU (1,548 vs 130 env steps/s at
256 envs, python -m experiments.bench_train, bench_train_cpu.json). The policy is the shipped
one's shape, so a run can resume from assets/policy/tracking_policy.msgpack
and its result is judged, like every policy, on MJX by physics.evaluate.
"""

from mjxmocap.physics import train


def get_config():
    c = train.default_config().copy_and_resolve_references()
    c.env.physics = "mujoco_c"
    c.network.policy_hidden = (512, 512, 256)
    # The value network restarts when resuming from a policy-only export;
    # a narrower one than the GPU's (1024-512-256) halves its update cost.
    c.network.value_hidden = (512, 512, 256)
    c.ppo.num_timesteps = 50_000_000
    c.ppo.num_envs = 256
    # As the GPU config (and the shipped policy): see train_policy_gpu.py.
    c.env.termination_distance = 0.5
    # One 20-step unroll per env per update (5,120 env steps), 2 epochs of
    # 4 minibatches.
    c.ppo.batch_size = 64
    c.ppo.num_minibatches = 4
    c.ppo.unroll_length = 20
    c.ppo.num_updates_per_batch = 2
    c.ppo.episode_length = 300
    c.ppo.num_evals = 500  # = checkpoints: every 100k env steps
    c.ppo.run_evals = False
    c.ppo.log_training_metrics = True
    c.ppo.training_metrics_steps = 100_000
    return c.lock()
