"""Physics-in-the-loop fine-tuning of the shipped denoiser (CPU-sized).

    python -m mjxmocap.models.tracked --out runs/tracked/train_denoise.npz
    python -m mjxmocap.models.tracked --out runs/tracked/train_denoise_mirror.npz --mirror --seed 1
    python -m mjxmocap.models.train_denoiser --config experiments/denoiser_finetune.py \
        --vae assets/models/vae.msgpack --out runs/denoiser_ft

(``make finetune-diffusion`` runs all three.) Same network as the shipped
denoiser, started from its weights. Half of each batch is bank windows with
synthetic detections (as in pre-training, so the kinematic steps keep what
they learnt), half is windows that the shipped policy tracked in MJX: the
input is the simulated motion noised to a guided step's level and the
gradient condition that of the simulated landmarks (``models.tracked``).
Small learning rate, few steps: a fine-tune, not a new training.
"""

import os

from mjxmocap.models import train_denoiser as td

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def get_config():
    c, _, _ = td.load_denoiser(os.path.join(REPO, "assets", "models", "denoiser.msgpack"))
    c.train.init = os.path.join(REPO, "assets", "models", "denoiser.msgpack")
    c.train.tracked = ",".join(
        os.path.join(REPO, "runs", "tracked", n) for n in ("train_denoise.npz", "train_denoise_mirror.npz")
    )
    c.train.p_tracked = 0.5
    c.train.batch = 32
    c.train.steps = 400
    c.train.lr = 1e-4
    c.train.warmup = 50
    c.train.log_every = 25
    c.train.ckpt_every = 100
    return c.lock()
