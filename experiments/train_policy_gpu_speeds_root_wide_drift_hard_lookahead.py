"""The hard-clip recipe (train_policy_gpu_speeds_root_wide_drift_hard.py) seeing half a second ahead.

Every policy so far observed the reference 1 and 2 frames ahead (67 ms).
Started every 30 frames of every clip (`python -m experiments.failure_points`;
docs/MEASUREMENTS.md, "Where in a clip the policy loses it"), the policy
loses held-out clips where they stop, turn or change pace: 28 of the
held-out long walk's 31 failing starts fail within a second after it slows
below 0.3 m/s. A person braces for a stop before it comes; two frames ahead
the policy cannot. This arm adds the reference at t+5, t+10 and t+15 frames
(`env.ref_lookahead_extra`; 1,077 -> 2,151 observation inputs). It resumes
the 379.0 M training state through `physics.train.widen_observation`: the
new inputs start at zero weight in the policy's and the critic's first
layer (so it acts as the 379.0 M policy until it learns to use them), and
the normaliser starts them from their statistics over 1,024 reset states.
Everything else is the hard-clip recipe.

    python -m experiments.gpu.carry_in --hide
    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 \\
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift_hard_lookahead.py \\
        bash experiments/gpu/train_round.sh 530

A checkpoint of this arm takes 2,151 inputs, so the rounds after it resume
from it with the same config (or more frames), and the capture and
`physics.evaluate` read the frames from its JSON.

GPU round 22 (2026-12-25, one H100) ran this arm from the 434.3 M checkpoint
the 2-core CPU had trained from the 425.9 M state
(`train_policy_cpu_c_hard_lookahead.py`) to 474.7 M, the training state
since: held-out starts 85.9 -> 95.7 frames (docs/MEASUREMENTS.md, "GPU round
22"). So `training_state.msgpack` already has the 2,151 inputs and resumes
without widening. GPU round 23 (2026-12-25) continued it to 489.6 M beside
the same with a 0.25-rad pose drift; arm A, this config, is the training
state since (2 of the 8 held-out clips to the end; "GPU round 23"), so the
hard-clip weights come from the 489.6 M checkpoint's own evaluation
(`policy_lookahead_489.6M_eval_mujoco_c_speed1.json`: 20 of the 55 training
clips held to the end). The configs
without the lookahead (the hard-clip and hard-frame ones) no longer resume
the training state unless given `env.ref_lookahead_extra` as here.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift_hard.py")).unlock()
    c.env.ref_lookahead_extra = (5, 10, 15)
    # the weights from the resumed (489.6 M) checkpoint's own evaluation, as every round since 19
    c.data.hard_clips.eval = "experiments/results/policy_lookahead_489.6M_eval_mujoco_c_speed1.json"
    return c.lock()
