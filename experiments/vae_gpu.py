"""The real lifting-VAE run (one GPU): 256-wide 2-layer bidirectional GRU, batch 256.

48-frame windows (1.6 s at 30 fps), every train window of the bank plus
mirrored copies, fresh synthetic camera and detector noise per sample.
"""

from mjxmocap.models import train_vae


def get_config():
    c = train_vae.default_config().copy_and_resolve_references()
    c.model.window = 48
    c.model.hidden = 256
    c.model.gru_layers = 2
    c.model.dec_hidden = 256
    c.model.dec_layers = 2
    c.train.batch = 256
    c.train.steps = 60_000
    c.train.lr = 1e-3
    c.train.warmup = 1000
    c.train.log_every = 500
    c.train.ckpt_every = 5000
    c.eval.batch = 128
    c.eval.max_windows = 0
    return c.lock()
