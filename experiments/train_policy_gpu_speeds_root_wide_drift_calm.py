"""The pose-drift recipe (train_policy_gpu_speeds_root_wide_drift.py) with the noise's jitter halved.

GPU round 15 trained the wide recipe with a slow pose drift in its noise
(`noise.pose_drift_rad = 0.2`) beside the recipe alone: held-out error
120.4 against 125.5 mm clean, capture on the bank clips 0.991x in MPJPE
(docs/MEASUREMENTS.md, "The pose-drift A/B"). The drift brought the noisy
references' pose error to the capture's estimates' and made it last, but
frame to frame they still shake as before: speed error 47 mm against the
estimates' 22-25, planted feet skating 75 mm a frame against 29-32
(`experiments/results/reference_error.json`).

This arm halves the frame-to-frame part (jitter 0.04 -> 0.02 rad per hinge,
root position 0.01 -> 0.005 m, root rotation 0.02 -> 0.01 rad) and keeps
the drift, the root's slow drift, the outliers and the 30 % of clean
episodes. `python -m experiments.reference_error --seeds none --drift 0.2
--set joint_sigma=0.02 root_pos_sigma=0.005 root_rot_sigma=0.01`
(`experiments/results/reference_error_calm_jitter.json`) measures such
references on the held-out clips: pose error 71.7 mm (estimates 77-85),
speed error 24.8 mm (22-25), planted feet 42.7 mm a frame (29-32), the
error's correlation 5 / 15 frames later 0.73 / 0.27 (0.76-0.83 /
0.31-0.40). So the training references look like what the policy follows
in a capture on every measure there, where the drift arm's matched the
pose error alone.

The judge's noisy splits stay the documented noise (jitter 0.04), which
this arm sees less of: its noisy figures may drop; the capture and the
demo decide.

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide_drift_calm.py bash experiments/gpu/train_round.sh 530

The networks and observation are unchanged, so it resumes the training
state with its critic.

GPU round 16 (2026-12-24, one H200, docs/MEASUREMENTS.md "The calm-jitter A/B"):
330.1 M env steps beside the drift arm. Held-out error 122.0 mm clean, 135.0 noisy
(drift arm 119.2 / 136.1); capture 0.999x the drift arm's MPJPE, 1.008x PA-MPJPE;
make demo slides 1.17x the 174.1 M policy's and 1.17x the drift arm's. Closed:
references that match the estimates frame to frame did not help.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift.py")).unlock()
    c.env.noise.joint_sigma = 0.02
    c.env.noise.root_pos_sigma = 0.005
    c.env.noise.root_rot_sigma = 0.01
    return c.lock()
