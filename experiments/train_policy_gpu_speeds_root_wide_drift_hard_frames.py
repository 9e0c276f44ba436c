"""The hard-clip recipe (train_policy_gpu_speeds_root_wide_drift_hard.py) with hard frames.

The hard-clip weights come from each clip's first 300 frames tracked from
its first frame, and within a clip every frame is as likely a start. A start
every 30 frames of every clip (`python -m experiments.failure_points`,
`experiments/results/failure_points.json`, the 379.0 M policy; docs/MEASUREMENTS.md,
"Where in a clip the policy loses it") shows that the policy loses clips at
few, alike spots: where the reference stops, turns or changes pace (on the
training split, 47 % of the seconds before a failure are among the split's
most accelerating fifth), and that clips held from their first frame are
lost later (humanoid3d_stealthy_walk0: 295 of its first 300 frames held, 33
of its 66 starts fail). This arm doubles the weight of every frame in the
second before such a failure (`data.hard_frames`, boost 1; 27 % of the
training frames): resets there go from 36 % (the hard-clip weights alone)
to about half. Everything else is the hard-clip recipe; networks and
observation are unchanged, so it resumes the training state with its
critic. The failure points come from the training state's own policy: a
round that resumes another checkpoint should run failure_points on it and
point `data.hard_frames.eval` at that file. Since GPU round 21 the
training state is the 425.9 M checkpoint and the failure points are its own
(`failure_points_425.9M.json`): 22 % of the training frames are hot, and
resets there go from 30 % (the hard-clip weights alone) to 47 %.

    python -m experiments.gpu.carry_in --hide
    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 \\
        CONFIG=experiments/train_policy_gpu_speeds_root_wide_drift_hard_frames.py \\
        bash experiments/gpu/train_round.sh 530
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root_wide_drift_hard.py")).unlock()
    c.data.hard_frames.eval = "experiments/results/failure_points_425.9M.json"
    c.data.hard_frames.split = "train"
    c.data.hard_frames.lead_s = 1.0
    c.data.hard_frames.boost = 1.0
    return c.lock()
