"""The wide-batch root recipe (train_policy_gpu_speeds_root_wide.py) trained on references whose pose drifts.

In a capture the policy follows the kinematic estimate, not a reference
with the training noise. `python -m experiments.reference_error`
(`experiments/results/reference_error.json`, docs/MEASUREMENTS.md, "What the
policy follows in a capture") measured both on the 8 held-out clips: the
estimate's pose error (pelvis-aligned) is 77-85 mm against the noise
model's 39 mm, and it lasts (its correlation with itself 5 frames later
0.76-0.83, 15 frames 0.31-0.40) where the jitter's changes every frame (0).
Every policy so far learnt to hold against jitter, and none against a
pose that is wrong for half a second at a time.

This arm adds the noise model's pose drift (`noise.pose_drift_rad = 0.2`:
a slow offset on every hinge, amplitude up to 0.2 rad, 0.1-0.6 Hz), which
brings the noisy references' pose error to the estimates' (78.3 mm at
0.2 rad in the same measurement), and keeps the rest of the noise as it
was: the judge's noisy splits stay the documented noise (physics.evaluate
judges every policy on `noise.default_noise_config`), so the figures
compare with every earlier policy's, and the capture and the demo say
whether it holds the estimates longer. 30 % of episodes stay clean.

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide_drift.py bash experiments/gpu/train_round.sh 530

The networks and observation are unchanged, so it resumes the training
state with its critic.

GPU round 15 (2026-12-23, one H100, docs/MEASUREMENTS.md "The pose-drift A/B"):
317.3 M env steps; held-out error 120.4 mm clean, 133.8 mm noisy at 1x (the recipe
alone beside it: 125.5 / 143.2), capture MPJPE 0.991x the other arm's; make demo
slides 1.25x the shipped policy's, so not shipped. Its state became the training state.

GPU round 16 (2026-12-24, one H200, "The calm-jitter A/B"): 12.8 M more steps
(330.1 M) beside the same with the jitter halved (..._calm.py): held-out error
119.2 mm clean, 136.1 mm noisy; capture even with the 174.1 M policy (MPJPE 1.007x);
make demo's sliding 0.996x. Shipped, and the training state. Next: continued beside
the same with env.noise.pose_drift_rad = 0.25 (README, "Next GPU round").
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide.py")).unlock()
    c.env.noise.pose_drift_rad = 0.2
    return c.lock()
