"""GPU policy training with playback-speed augmentation (train.default_config, data.speeds).

The recipe of ``train_policy_gpu.py`` with every clip and mirror also
played at 0.8x and 1.25x (reference.retime_clip): 110 clips / 29,076 frames
become 330 clips / 88,596 frames (load_clips, measured). Held-out scores stayed flat from
102 M to 174 M env steps while the training clips' rose
(docs/policy_progress.png), and the 174.1 M policy holds the train split's
long walks for 300 frames but the held-out long walk for 76-79:
physics.evaluate --speed shows what the policy does with tempos it has
not seen. A round on this config resumes the shipped training state like
any other (same networks and observation):

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 \
        CONFIG=experiments/train_policy_gpu_speeds.py bash experiments/gpu/train_round.sh 530

Judge it against a plain continuation with the same steps, on held-out
clips (MJX and MuJoCo C) and the capture bank, before shipping
(``CONFIG_B=`` in train_round.sh runs the two side by side). Checked on the
2-core CPU with ``--set ppo.num_envs=16 ...``: it builds the 330-clip
reference, resumes the shipped training state, trains and checkpoints.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    c = load_config_file(os.path.join(os.path.dirname(os.path.abspath(__file__)), "train_policy_gpu.py")).unlock()
    # 0.8x-1.25x: a walk's cadence range between slow and brisk; the implied
    # gravity of a flight phase scales with speed^2 (0.64-1.56 g), which jumps
    # feel, so the range stays narrow.
    c.data.speeds = (0.8, 1.0, 1.25)
    return c.lock()
