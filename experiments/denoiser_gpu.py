"""The reference-size denoiser (one GPU): 4 blocks, 512 wide, 8 heads (METHOD_NOTES), batch 256.

Trained on top of the vae_gpu.py checkpoint (same 48-frame windows).
"""

from mjxmocap.models import train_denoiser


def get_config():
    c = train_denoiser.default_config().copy_and_resolve_references()
    c.model.window = 48
    c.model.blocks = 4
    c.model.width = 512
    c.model.heads = 8
    c.train.batch = 256
    c.train.steps = 60_000
    c.train.lr = 3e-4
    c.train.warmup = 1000
    c.train.log_every = 500
    c.train.ckpt_every = 5000
    c.eval.batch = 128
    c.eval.max_windows = 0
    return c.lock()
