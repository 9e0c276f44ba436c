"""The root recipe (train_policy_gpu_speeds_root.py) with Brax's adaptive-KL learning rate.

GPU round 12 (2026-12-23) tried the learning rate both ways from the same
245.8 M state for 22.5 M steps: at the recipe's fixed 5e-5 PPO's KL to the
collecting policy (summed over the 69 action dimensions, episode/kl_mean)
stayed at 0.063-0.068 per update; at 1.5e-4 it was 0.25-0.62 and training
episodes got shorter (54-77 frames against 69-104). The step is already
large, and at the fixed rate it has grown over the run (KL 0.033 at 59 M
steps, 0.054 at 174 M, 0.068 at 264 M, as the action std narrowed 0.221 ->
0.192; the training state's history), so this arm lets the KL set it
(physics.train, ppo.lr_schedule): start at 5e-5, divide by 1.5 after a
minibatch over 2 x desired_kl = 0.04, multiply by 1.5 under 0.01, kept
within [5e-6, 1.5e-4]. An A/B of equal steps against the fixed rate:

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_kl.py bash experiments/gpu/train_round.sh 530

Brax keeps the adapted rate in the optimiser state, which a resume does not
restore (physics.train resumes parameters only): each call starts again
from learning_rate and adapts within its first updates.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root.py")).unlock()
    c.ppo.lr_schedule = "adaptive_kl"
    c.ppo.desired_kl = 0.02
    c.ppo.lr_min, c.ppo.lr_max = 5e-6, 1.5e-4
    return c.lock()
