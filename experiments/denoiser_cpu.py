"""Tiny denoiser for a 2-core CPU on top of runs/vae_cpu (48-frame windows).

2 blocks, 64 wide, 4 heads, batch 16: learns visibly in a few minutes. The
real run is denoiser_gpu.py.
"""

from mjxmocap.models import train_denoiser


def get_config():
    c = train_denoiser.default_config().copy_and_resolve_references()
    c.model.window = 48
    c.model.blocks = 2
    c.model.width = 64
    c.model.heads = 4
    c.train.batch = 16
    c.train.steps = 1500
    c.train.lr = 2e-3
    c.train.warmup = 50
    c.train.log_every = 50
    c.train.ckpt_every = 250
    c.eval.batch = 32
    c.eval.max_windows = 128
    return c.lock()
