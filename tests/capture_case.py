"""One capture input shared by test_capture, test_parallel and multidevice_check.py.

70 frames of the held-out clip cmubvh_131_03 seen through synthetic
detections, cut into windows padded to the CLI's shape bucket
(``padded_windows``), so that the compiled program is the one
``mjxmocap.infer`` builds for a short clip: in one pytest session the
persistent compile cache (conftest.py) then compiles it once.
"""

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.capture import pipeline as P
from mjxmocap.motion.bank import MotionBank
from mjxmocap.vision import features as feat
from mjxmocap.vision import synthetic as syn

CLIP, T, STRIDE = "cmubvh_131_03", 70, 32


def capture_case(models):
    """(kp2d [NW, W, L, 2], conf [NW, W, L], camera) of the case, unbatched numpy."""
    m = next(mo for mo, info in MotionBank.load().clips("heldout", mirror=False) if info["name"] == CLIP)
    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    s = syn.synthesize(jax.random.PRNGKey(1), m.root_trans[:T], m.rot6d[:T], off, lm, models.dn_cfg.obs)
    nw = P.padded_windows(T, models.window, STRIDE)
    kw, cw = P.window_batch(np.asarray(s.kp2d), np.asarray(s.conf), models.window, STRIDE, nw)
    return kw, cw, jax.tree.map(np.asarray, s.camera)


def batched(kw, cw, cam):
    """The case as a batch of one clip (jnp)."""
    return jnp.asarray(kw)[None], jnp.asarray(cw)[None], jax.tree.map(lambda a: jnp.asarray(a)[None], cam)
