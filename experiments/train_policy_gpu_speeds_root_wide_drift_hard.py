"""The pose-drift recipe (train_policy_gpu_speeds_root_wide_drift.py) with hard-clip sampling.

The drift recipe has stopped moving: GPU rounds 17 and 18 (2026-12-24)
took it from 330.1 M to 366.3 M env steps, and neither it nor the same
with random shoves or with discount 0.99 beside it changed how long a
clip is held (training clips 87.7-88.6 frames of 300, held-out clean
56.9-59.9; docs/MEASUREMENTS.md, "The push A/B" and "The discount A/B").

Every policy so far reset its episodes at a frame drawn uniformly from
the training data. The 366.3 M policy holds 18 of the 55 training clips
and segments to the end and loses the other 37, most within 2-4 s, yet
45 % of the resets go to the clips it already follows. This arm weights a
reset's clip by 1 + 2 x the share of the clip's first 300 frames the
resumed policy lost, read from its evaluation
(`physics.evaluate --splits train,heldout --max-frames 300 --physics
mujoco_c`; `data.hard_clips`, `physics.train.hard_clip_weights`): resets
on the clips it loses go from 55 % to 74 % of the batch (PHC's
hard-negative mining, once per run rather than online). Mirrors and
retimed copies take their clip's weight; within a clip the frame is
uniform, as before. Everything else is the drift recipe; networks and
observation are unchanged, so it resumes the training state and its
critic. The weights come from the training state's own evaluation: a
round that resumes another checkpoint should point `data.hard_clips.eval`
at that one's (`--set data.hard_clips.eval=...`).

GPU round 19 (2026-12-24) ran it from the 366.3 M state beside the drift
recipe, 12.8 M env steps each: both held the training clips lost early
longer (39.4 -> 44.1 frames for the drift recipe, 45.4 with hard clips),
neither was shipped (docs/MEASUREMENTS.md, "The hard-clip A/B"), and this
arm's 379.0 M checkpoint was the training state after it. The weights then came
from that checkpoint's evaluation (`policy_hard_379.0M_eval_mujoco_c_speed1.json`):
1.00-2.79, resets on the clips it loses 72 % (uniform: 55 %). GPU round 21
(2026-12-24, one H200) ran this arm alone from 379.0 M to 425.9 M, the
training state since ("GPU round 21"); the weights now come from the 425.9 M
checkpoint's evaluation (`policy_hard_425.9M_eval_mujoco_c_speed1.json`):
1.00-2.80, resets on the clips it loses 67 % (uniform: 48 %; it holds 20
of the 55 training clips to the end, against 18).

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide_drift_hard.py bash experiments/gpu/train_round.sh 530

CPU check (2026-12-24, 2-core CPU, MuJoCo C, 16 envs; the drift recipe with `--set
data.hard_clips.eval=experiments/results/policy_drift_349.2M_eval_mujoco_c_speed1.json
data.hard_clips.boost=2 env.physics=mujoco_c ppo.num_envs=16 ppo.batch_size=16
ppo.num_minibatches=4 ppo.num_timesteps=20480 ppo.num_evals=2 ppo.training_metrics_steps=5000`,
2 min 15 s): resumes the 349.2 M state with its critic and trains; it logs "weights 1.00-2.80;
resets on clips the policy lost: 74% (uniform: 55%)", and the checkpoint JSON keeps the 330
weights (`reset_weights`). `tests/test_physics_train.py` checks that this file's evaluation
covers every clip it trains on.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift.py")).unlock()
    c.data.hard_clips.eval = "experiments/results/policy_hard_425.9M_eval_mujoco_c_speed1.json"
    c.data.hard_clips.boost = 2.0
    return c.lock()
