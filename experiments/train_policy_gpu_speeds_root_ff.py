"""The root recipe (train_policy_gpu_speeds_root.py) with velocity feed-forward in the PD targets.

A position servo damps towards standing still (torque kp (target - q) - kv
qdot), so a joint moving at qdot_ref needs a target lead of (kv / kp)
qdot_ref = 0.1 s x qdot_ref, and without feed-forward the policy's residual
(at most action_scale = 0.5 rad) has to supply it. On 23.7 % of the
training frames and 18.0 % of the held-out ones some hinge needs more lead
than that (`python -m experiments.servo_lead`, `servo_lead.json`: 100 % of
the runs, 92 % of the spin-kick); among the training clips the shipped
policy loses that are 100 frames or longer, the more such frames a clip
has, the sooner it is lost (Spearman -0.59 over 23 clips). With
``env.velocity_feedforward = 1`` the target is q_ref + (kv / kp) qdot_ref
and the residual is left for balance. PD servos alone gain nothing from it
(24.1 -> 24.8 train frames held: they fall for want of balance, not of
pace), and the shipped policy, which learnt its own lead, tracks worse with
it until it retrains (held-out clean 55.6 -> 51.9 frames at 1, 57.0 at 0.5;
`velocity_feedforward_cpu.json`), so this arm fine-tunes the training
state into it. The lead differentiates the reference it follows, noise and
all, so on the noisy references it also carries the noise (the shipped
policy holds noisy held-out clips 50.6 -> 32.8 frames at 1): the judge's
noisy splits say whether the trained policy learns to hold against it.

    RESUME_FROM=assets/policy/training_state.msgpack LIFT=0 JC=0 MEM_AB=0.42 \
        CONFIG=experiments/train_policy_gpu_speeds_root_ff.py \
        CONFIG_B=experiments/train_policy_gpu_speeds_root_wide.py bash experiments/gpu/train_round.sh 530

The networks and observation are unchanged, so it resumes the state with its
critic; the value net starts from returns of a policy that over-leads.

Result (GPU round 14, 2026-12-23, 268.3 M -> 288.8 M on one H200; docs/MEASUREMENTS.md,
"The feed-forward / wide-batch A/B"): it did not learn to hold against the noise.
Noisy held-out clips were held 26.8 frames against 60.5 for the state it resumed,
training episodes (which carry the noise model) stayed at 41-65 frames against ~97,
clean held-out clips 56.8 frames at 135.5 mm against 57.5 at 122.9, and the capture
was worse on every seed (MPJPE 1.046x). The arm is closed; the file stays so that
the round can be rerun.
"""

import os

from mjxmocap.config import load_config_file


def get_config():
    here = os.path.dirname(os.path.abspath(__file__))
    c = load_config_file(os.path.join(here, "train_policy_gpu_speeds_root.py")).unlock()
    c.env.velocity_feedforward = 1.0
    return c.lock()
