"""Tiny lifting VAE for a 2-core CPU: learns visibly in a few minutes.

Same data and losses as the real run (vae_gpu.py); smaller network and
batch, fewer steps, a smaller held-out evaluation.
"""

from mjxmocap.models import train_vae


def get_config():
    c = train_vae.default_config().copy_and_resolve_references()
    c.model.window = 48
    c.model.hidden = 64
    c.model.gru_layers = 1
    c.model.dec_hidden = 64
    c.model.dec_layers = 1
    c.train.batch = 16
    c.train.steps = 2000
    c.train.lr = 2e-3
    c.train.warmup = 50
    c.train.log_every = 50
    c.train.ckpt_every = 250
    c.eval.batch = 32
    c.eval.max_windows = 128
    return c.lock()
