"""Lifting VAE: shapes, KL golden values, zero reconstruction, no re-trace, tiny overfit."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjxmocap.models import train_vae as tv
from mjxmocap.models import vae as vaelib
from mjxmocap.motion.bank import MotionBank
from mjxmocap.vision import features as feat

T = 8


def _tiny_cfg(**loss):
    c = tv.default_config().copy_and_resolve_references()
    c.model.window = T
    c.model.hidden = 16
    c.model.gru_layers = 1
    c.model.dec_hidden = 16
    c.model.dec_layers = 1
    c.train.batch = 4
    c.train.steps = 400
    c.train.warmup = 1
    c.train.lr = 3e-3
    for k, v in loss.items():
        c.model.loss[k] = v
    return c.lock()


@pytest.fixture(scope="module")
def clips():
    bank = MotionBank.load()
    return [(bank.motion(n), {}) for n in bank.names[:2]]


@pytest.fixture(scope="module")
def data(clips):
    d = tv.window_data(clips, T, stride=T)
    return d, np.asarray(clips[0][0].shape)


@pytest.fixture(scope="module")
def fixed_batch(data):
    d, shape = data
    off, lm = feat.default_offsets(shape)
    batch_fn = tv.make_batch_fn(_tiny_cfg(), off, lm, 4)
    return jax.jit(batch_fn)(d, jax.random.PRNGKey(0), d.starts[:4]), (off, lm)


def test_kl_golden_values():
    D = 5
    z, o = jnp.zeros(D), jnp.ones(D)
    # KL(N(0,1) || N(0,1)) = 0.
    assert float(vaelib.kl_divergence(z, o)) == pytest.approx(0.0, abs=1e-7)
    # mu = 1, sigma = 1: 0.5 * mu^2 = 0.5 per dimension -> 2.5.
    assert float(vaelib.kl_divergence(o, o)) == pytest.approx(0.5 * D, rel=1e-6)
    # mu = 0, sigma = 2: 0.5 * 4 - log 2 - 0.5 = 1.5 - 0.6931 per dimension.
    assert float(vaelib.kl_divergence(z, 2 * o)) == pytest.approx(D * (1.5 - math.log(2)), rel=1e-6)
    # Against N(m, s): equals the standard KL of the standardised variable.
    mu, sd = jnp.array([1.0, -2.0]), jnp.array([0.5, 3.0])
    m, s = jnp.array([0.5, 1.0]), jnp.array([2.0, 3.0])
    assert float(vaelib.kl_divergence(mu, sd, m, s)) == pytest.approx(
        float(vaelib.kl_divergence((mu - m) / s, sd / s)), rel=1e-6
    )
    # Non-negative everywhere.
    k = jax.random.split(jax.random.PRNGKey(0), 2)
    r = vaelib.kl_divergence(jax.random.normal(k[0], (100, D)), jnp.exp(jax.random.normal(k[1], (100, D))))
    assert float(r.min()) >= 0.0


def test_vae_shapes_and_identity_decoder():
    cfg = _tiny_cfg()
    init, encode, decode = vaelib.make_vae(cfg.model)
    params = init(jax.random.PRNGKey(0))
    f = jax.random.normal(jax.random.PRNGKey(1), (3, T, feat.FEATURE_DIM))
    f = f.at[..., feat.FEATURE_SLICES["bbox"]].set(jnp.array([0.1, 0.0, 0.4]))
    mu, sigma = encode(params, f)
    assert mu.shape == sigma.shape == (3, T, vaelib.MOTION_DIM) == (3, T, 147)
    assert float(sigma.min()) > 0
    assert np.allclose(np.asarray(sigma), cfg.model.sigma_init, rtol=1e-4)  # zero-init sigma head
    # Depth prior from the box: z = z_ref / (size / fx) = 2.0 / 0.4 = 5 m, up to the small head.
    assert np.allclose(np.asarray(mu[..., -1]), 5.0, rtol=0.2)
    x = decode(params, mu, f)
    assert np.allclose(np.asarray(x), np.asarray(mu))  # zero-initialised residual
    mu1, _ = encode(params, f[0])  # unbatched window
    assert mu1.shape == (T, 147) and np.allclose(np.asarray(mu1), np.asarray(mu[0]), atol=1e-5)


def test_reconstruction_zero_for_perfect_prediction(fixed_batch):
    b, (off, lm) = fixed_batch
    box = b["feats"][..., feat.FEATURE_SLICES["bbox"]][..., 2] * b["camera"].fx[:, None]
    terms = vaelib.reconstruction_terms(b["x"], b["x"], b["kp2d"], b["conf"], b["camera"], box, off, lm)
    for k, v in terms.items():
        assert v.shape == (4,) and float(jnp.max(v)) == pytest.approx(0.0, abs=1e-8), k
    # A 10 cm pelvis shift costs 0.01 m^2 in trans and nothing root-relative.
    x2 = b["x"].at[..., -3].add(0.1)
    t2 = vaelib.reconstruction_terms(x2, b["x"], b["kp2d"], b["conf"], b["camera"], box, off, lm)
    assert np.allclose(np.asarray(t2["trans"]), 0.01, rtol=1e-3)
    assert float(jnp.max(t2["joints"])) == pytest.approx(0.0, abs=1e-8) and float(jnp.min(t2["reproj"])) > 0


def test_train_step_no_retrace(data):
    d, shape = data
    cfg = _tiny_cfg()
    init_state, step = tv.make_train_step(cfg, *feat.default_offsets(shape))
    state = init_state(jax.random.PRNGKey(0))
    state, m1 = step(state, d, jax.random.PRNGKey(1))
    state, m2 = step(state, d, jax.random.PRNGKey(2))
    assert step._cache_size() == 1
    assert int(state.step) == 2 and np.isfinite(float(m2["loss"]))
    assert float(m1["loss"]) != float(m2["loss"])  # fresh windows / cameras each step


def test_overfits_a_few_windows(fixed_batch):
    b, (off, lm) = fixed_batch
    cfg = _tiny_cfg(beta=0.0)
    init, _, _ = vaelib.make_vae(cfg.model)
    loss_fn = vaelib.make_loss(cfg.model, off, lm)
    opt = optax.adam(3e-3)
    params = init(jax.random.PRNGKey(0))

    @jax.jit
    def run(params, key):
        def body(carry, k):
            p, s = carry
            (loss, _), g = jax.value_and_grad(loss_fn, has_aux=True)(p, b, k)
            u, s = opt.update(g, s, p)
            return (optax.apply_updates(p, u), s), loss

        (p, _), losses = jax.lax.scan(body, (params, opt.init(params)), jax.random.split(key, 300))
        return p, losses

    _, losses = run(params, jax.random.PRNGKey(1))
    losses = np.asarray(losses)
    assert np.all(np.isfinite(losses))
    first, last = losses[:5].mean(), losses[-20:].mean()
    assert last < first / 10, (first, last)
