"""The pose-drift recipe (train_policy_gpu_speeds_root_wide_drift.py) with random shoves in training.

Eight GPU rounds of recipe changes moved the held-out body error from
127.8 to 119.2 mm and left held-out success at 1 / 8 (docs/MEASUREMENTS.md,
"How far from the targets"). The policy plays what it learnt more than it
corrects the state it is in: it held the training split's long walks for
all 300 frames and lost every one of them played 0.8x as fast ("Tempo"),
and it loses a held-out clip by drifting off the reference's root (160 mm
off, across the travel more than along it, when a body first passes 0.5 m;
"How it loses a clip"). Nothing in training ever put the body off its
reference except the policy's own errors.

This arm shoves the humanoid (physics.train.PushWrapper): before a control
step, with probability 1/30 (one push every second on average), the root's
horizontal velocity changes by 0.2-0.6 m/s in a random direction. How
hard that is, measured on the 330.1 M policy (`python -m
mjxmocap.physics.evaluate --push P --push-speed LO,HI --physics mujoco_c
--max-frames 300`, 2-core CPU): the training clips, held 88.3 frames
without pushes, are held 87.9 at 1/60 and 0.1-0.4 m/s (it shrugs them off,
so they would teach little) and 49.7 at 1/30 and 0.3-0.8 m/s. The body
is then off its reference at a moment the policy cannot foresee from the
reference, so only feedback brings it back. The evaluation and the capture
never push (the pushes are not in the env config), so the judge's figures
compare with every earlier policy's. Everything else is the drift recipe,
and the networks and observation are unchanged, so it resumes the training
state with its critic.

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide_drift_push.py bash experiments/gpu/train_round.sh 530

CPU check (2026-12-24, MuJoCo C, 16 envs, `--set env.physics=mujoco_c
ppo.num_envs=16 ppo.batch_size=16 ppo.num_minibatches=4
ppo.num_timesteps=20480 ppo.num_evals=2 ppo.training_metrics_steps=5000
push.prob=0.0167` on the drift recipe, 0.1-0.4 m/s): resumes the 330.1 M state and trains.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift.py")).unlock()
    c.push.prob = 1.0 / 30.0
    c.push.speed_min = 0.2
    c.push.speed_max = 0.6
    return c.lock()
