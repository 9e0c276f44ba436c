"""Full policy training on one GPU (H100): all train clips + mirrors.

Thousands of envs (PHC's success fell sharply below ~3K), lr 3e-4 with
observation normalisation. Run in <= 9-minute resumable chunks on the lent
machine (see README: GPU plan): the run is cut by ``timeout`` and resumes
from the newest checkpoint, so num_timesteps is a ceiling, not a plan, and
checkpoints come often (every num_timesteps / num_evals steps).
"""

from mjxmocap.physics import train


def get_config():
    c = train.default_config().copy_and_resolve_references()
    # The policy ships in assets/ (about 4 MB at these sizes); the value
    # network only lives in training checkpoints, so it can be wider.
    c.network.policy_hidden = (512, 512, 256)
    # 512-512-256: the size of the shipped training state
    # (assets/policy/training_state.msgpack), so a run resumes with its critic.
    c.network.value_hidden = (512, 512, 256)
    c.ppo.num_timesteps = 400_000_000
    c.ppo.num_envs = 4096
    # One 20-step unroll per env per update (256 x 16 = 4096 sequences,
    # 82k env steps), 4 epochs of 16 minibatches: many updates per simulated
    # step, as mujoco_playground's humanoid configs do, because physics is
    # the expensive part.
    c.ppo.batch_size = 256
    c.ppo.num_minibatches = 16
    c.ppo.unroll_length = 20
    c.ppo.num_updates_per_batch = 4
    c.ppo.episode_length = 300
    c.ppo.num_evals = 200  # = checkpoints; every 2M steps (about 50 s on an H200)
    # Fine-tuning a trained policy: GPU rounds 3-5 ran at 1e-4 (training
    # episodes 15 -> 22 frames over 30.7 M steps, then round 5's updates had
    # a KL of about 0.07 and did not improve held-out clips); the CPU A/B of
    # 2026-12-17 (shipped policy) ran at 5e-5.
    c.ppo.learning_rate = 5e-5
    # End an episode when any body is 0.5 m off, not 0.25 m (the env's
    # default, PHC's rule): the evaluation fails a clip at a 0.5 m MEAN
    # distance, and a policy trained at 0.25 m never learnt to recover in
    # between. The CPU A/B of 2026-12-17 (policy_ab_termination_cpu.json)
    # preferred 0.5 m; the shipped policy was trained so.
    c.env.termination_distance = 0.5
    c.ppo.num_eval_envs = 512
    # Measured on the H100: 321 s before the first update, 173 s of it the
    # eval rollout's compile. Report training-episode metrics instead and
    # evaluate with physics.evaluate after training.
    c.ppo.run_evals = False
    c.ppo.log_training_metrics = True
    c.ppo.training_metrics_steps = 2_000_000
    return c.lock()
