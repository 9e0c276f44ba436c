"""The pose-drift recipe (train_policy_gpu_speeds_root_wide_drift.py) with a longer horizon: discount 0.99.

The drift recipe has stopped moving: GPU round 17 (2026-12-24) took it from
330.1 M to 349.2 M env steps and its tracking did not change (training
clips held 88.3 -> 87.9 frames of 300, held-out 57.2 -> 59.9, body error
119.2 -> 120 mm clean; the push arm beside it the same: docs/MEASUREMENTS.md,
"The push A/B"). So more steps of it are not the way to the targets.

Every policy so far trained with discount 0.97 at 30 Hz control: returns
look about 1 / (1 - 0.97) = 33 control steps (1.1 s) ahead. A lost clip
starts as a slow sideways drift of the root (median 26 frames, 0.9 s, from
the start to the first body past 0.25 m, then 10-20 frames more to the
0.5 m failure; "How it loses a clip"): by the time an episode ends, the
step that began the drift is discounted by 0.97^40 = 0.30. At 0.99 the
horizon is 100 steps (3.3 s) and the same step keeps 0.99^40 = 0.67 of its
weight, so staying balanced is worth three times more against tracking the
next frame exactly (0.99 is PPO's usual default; 0.97 was this project's
choice from the first run, never compared). Everything else is the drift recipe; the networks and
observation are unchanged, so it resumes the training state and its critic
(whose values then re-scale to the longer sum; PPO's advantages are
normalised per batch).

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide_drift_gamma99.py bash experiments/gpu/train_round.sh 530

CPU check (2026-12-24, MuJoCo C, 16 envs, `--set env.physics=mujoco_c ppo.num_envs=16
ppo.batch_size=16 ppo.num_minibatches=4 ppo.num_timesteps=20480 ppo.num_evals=2
ppo.training_metrics_steps=5000`, 2 min 21 s): resumes the 330.1 M state with its critic and
trains (checkpoint JSON: discounting 0.99).

GPU round 18 (2026-12-24, one H200, docs/MEASUREMENTS.md "The discount A/B"): 17.0 M steps
(349.2 -> 366.3 M) beside the drift recipe. Held-out clean 1/8, 59.0 frames, 119.6 mm (the
shipped 330.1 M policy: 57.2, 119.2); training clips 87.7 frames (88.3); capture on the bank
clips even (MPJPE 1.001x); make demo slides 1.12x (lower on 1 of 4 seeds). Not shipped; closed
at this budget: the longer horizon did not make a clip last longer.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift.py")).unlock()
    c.ppo.discounting = 0.99
    return c.lock()
