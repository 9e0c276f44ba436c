"""The root recipe (train_policy_gpu_speeds_root.py) with twice the envs per PPO update.

The recipe collects one 20-step unroll from each of 4,096 envs per update
(82 k env steps) and takes 64 gradient steps on it (4 epochs of 16
minibatches of 256 sequences). Two GPU rounds of step-size changes from the
same recipe moved nothing beyond a checkpoint's spread (docs/MEASUREMENTS.md,
"The learning-rate A/B" and "The adaptive-KL A/B": 1.5e-4 worse, an
adaptive rate that settled at 1e-5 even), while training episodes kept
growing (36 frames at 59 M steps, 99 at 264 M) and the held-out clips
stayed at 55-60 frames. This arm halves the gradient steps per simulated
step instead: 8,192 envs, minibatches of 512 sequences (16 per epoch, 4
epochs), 164 k env steps per update, at the recipe's fixed 5e-5. Each
gradient sees twice the clips and start frames, and the value targets come
from twice the episodes. PHC's success fell sharply with fewer than ~3 k
envs; whether more than 4 k helps here is what the A/B is for:

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide.py bash experiments/gpu/train_round.sh 530

The networks and observation are the recipe's, so it resumes the committed
training state with its critic.

Result (GPU round 14, 2026-12-23, 268.3 M -> 298.1 M on one H200 beside the
feed-forward arm, 0.42 of its memory each; docs/MEASUREMENTS.md, "The feed-forward /
wide-batch A/B"): 22.1-22.6 k env steps/s against 18.0-18.4 k for a 4,096-env arm
beside it; training clips held 88.9 frames against 79.5 (MuJoCo C, 1x), held-out
121.5 mm clean / 139.9 mm noisy against 122.9 / 142.4, success 1/8 and 2/8; make
demo slides 1.42x the shipped policy's. Not shipped; its 298.1 M state is the
training state until GPU round 15, which ran it beside the same with pose drift in
its noise (train_policy_gpu_speeds_root_wide_drift.py): 319.4 M, held-out 125.5 mm
clean against the drift arm's 120.4, not shipped; the drift arm's state continues.
Alone with the whole GPU (train_round.sh gives one trainer with LIFT=0 0.9 of its memory):

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide.py bash experiments/gpu/train_round.sh 530

Memory: 8,192 envs ran in 0.42 of an H200 (60 GB); on an H100 not yet tried.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root.py")).unlock()
    c.ppo.num_envs = 8192
    c.ppo.batch_size = 512  # x 16 minibatches = 8,192 sequences: one unroll per env per update
    return c.lock()
