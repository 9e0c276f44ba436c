"""Several hypotheses per window in the compiled capture (config.hypotheses).

Two capture compiles (~5 min on the 2-core CPU), so it is marked ``expensive``:
``make test`` leaves it out, ``make test-all`` runs it. What ``make test`` keeps:
``keep_hypotheses`` / ``select_hypothesis`` on hand-made rows (test_capture.py).
(Measured: the CLI test with ``--hypotheses 2`` took 317 s instead of ~150 s.)
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxmocap.capture import pipeline as P


@pytest.mark.expensive
def test_hypotheses_keep_the_best_of_identical_draws(shipped):
    # One window of the case with H = 2 hypotheses draws the same random numbers as
    # the same window given twice as a batch of two clips with H = 1 (rows b*H + h),
    # so its output must be exactly the row select_hypothesis picks there (one key: each
    # program costs a capture compile, ~2 min on the 2-core CPU).
    from capture_case import capture_case

    models, params = shipped
    kw, cw, cam = capture_case(models)
    kw, cw = jnp.asarray(kw[:1]), jnp.asarray(cw[:1])
    cam1 = jax.tree.map(lambda a: jnp.asarray(a)[None], cam)
    cam2 = jax.tree.map(lambda a: jnp.repeat(a, 2, axis=0), cam1)
    cfg = P.default_config().copy_and_resolve_references()
    two = jax.jit(P.make_capture(models, cfg))
    cfg.hypotheses = 2
    hyp = jax.jit(P.make_capture(models, cfg))
    key = jax.random.PRNGKey(0)
    a = two(params, key, jnp.stack([kw, kw]), jnp.stack([cw, cw]), cam2)
    b = hyp(params, key, kw[None], cw[None], cam1)
    assert float(jnp.abs(a["x_kin"][0] - a["x_kin"][1]).max()) > 1e-3  # the two draws differ
    best = int(P.select_hypothesis(a["success"][:, 0][None], a["loss_2d"][:, 0][None])[0])
    assert int(b["hypothesis"][0, 0]) == best
    for k, v in b.items():
        if k != "hypothesis":
            np.testing.assert_array_equal(np.asarray(v[0]), np.asarray(a[k][best]), err_msg=k)
    assert float(b["loss_2d"][0, 0]) <= float(a["loss_2d"][:, 0].max())
    assert hyp._cache_size() == 1
