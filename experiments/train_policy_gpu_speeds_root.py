"""The speeds recipe (train_policy_gpu_speeds.py) with the root-drift reward term on.

The shipped 174.1 M policy loses held-out clips by drifting away from the
reference's root: when some body first passes 0.5 m, the pelvis is 190 mm
off (median; docs/MEASUREMENTS.md, "How it loses a clip"). The body-position
term averages the pelvis with 23 other bodies, so this adds a term of its
own (env.default_config, reward.w_root / k_root): 0.1 exp(-10 d^2) for the
pelvis's horizontal distance d (m), DeepMimic's centre-of-mass weights;
0.09 at 10 cm, 0.07 at 20 cm. Resuming the shipped training state, the
value network starts 0.1 per step short and catches up. For an A/B of
equal steps against the speeds recipe alone:

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root.py bash experiments/gpu/train_round.sh 530

Checked on the 2-core CPU (env.physics=mujoco_c, ppo.num_envs=16): it resumes
the committed training state and trains, the term scoring 0.094 per step.
The two trainers' memory fit side by side (MEM_AB=0.42) is not yet checked
on a GPU.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds.py")).unlock()
    c.env.reward.w_root, c.env.reward.k_root = 0.1, 10.0
    return c.lock()
