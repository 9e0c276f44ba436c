"""Denoiser: schedule golden values, forward-process statistics, projection gradient,
shapes, sampler guidance / masking, no re-trace, tiny overfit."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjxmocap.models import denoiser as dn
from mjxmocap.models import train_denoiser as td
from mjxmocap.models import train_vae as tv
from mjxmocap.models import vae as vaelib
from mjxmocap.motion.bank import MotionBank
from mjxmocap.vision import features as feat

T = 8
B = 4


def _tiny_cfg(**train):
    c = td.default_config().copy_and_resolve_references()
    c.model.window = T
    c.model.width = 16
    c.model.blocks = 1
    c.model.heads = 2
    c.train.batch = B
    c.train.warmup = 1
    c.train.steps = 300
    c.train.lr = 3e-3
    for k, v in train.items():
        c.train[k] = v
    return c.lock()


def _tiny_vae_cfg():
    c = vaelib.default_config().copy_and_resolve_references()
    c.window = T
    c.hidden = 16
    c.gru_layers = 1
    c.dec_hidden = 16
    c.dec_layers = 1
    return c.lock()


@jax.jit
def _perturb(params, key, scale=0.3):
    """Random non-zero weights everywhere (the zero-initialised head hides the inputs at init)."""
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(key, len(leaves))
    noisy = [p + scale * jax.random.normal(k, p.shape) for p, k in zip(leaves, keys, strict=True)]
    return jax.tree.unflatten(tree, noisy)


@pytest.fixture(scope="module")
def data():
    bank = MotionBank.load()
    clips = [(bank.motion(n), {}) for n in bank.names[:2]]
    return tv.window_data(clips, T, stride=T), np.asarray(clips[0][0].shape)


@pytest.fixture(scope="module")
def setup(data):
    """A fixed synthetic batch, the tiny VAE's params and its encoding of the batch."""
    d, shape = data
    off, lm = feat.default_offsets(shape)
    cfg = _tiny_cfg()
    b = jax.jit(td.make_batch_fn(cfg, off, lm, B))(d, jax.random.PRNGKey(0), d.starts[:B])
    vcfg = _tiny_vae_cfg()
    vinit, encode, _ = vaelib.make_vae(vcfg)
    vparams = vinit(jax.random.PRNGKey(1))
    mu, sigma = encode(vparams, b["feats"])
    return {"batch": b, "off": off, "lm": lm, "cfg": cfg, "vcfg": vcfg, "vparams": vparams, "mu": mu, "sigma": sigma}


@pytest.fixture(scope="module")
def net(setup):
    """One (init, apply) pair for every test (each make_denoiser call compiles anew)."""
    init, apply = dn.make_denoiser(setup["cfg"].model)
    params = init(jax.random.PRNGKey(0))
    return {"apply": apply, "params": params, "perturbed": _perturb(params, jax.random.PRNGKey(4))}


@pytest.fixture(scope="module")
def samplers(setup, net):
    """K = 3 samplers without (s = 0) and with guidance at the last 2 steps (jitted once each)."""
    K = 3
    make = lambda g: jax.jit(
        dn.make_sampler(net["apply"], dn.make_schedule(K), K, g, int(setup["cfg"].model.steps)),
        static_argnames=("grad_fn",),
    )
    return {0: make(0), 2: make(2)}


def _ones(x):
    return jnp.ones((*x.shape[:2], feat.NUM_LANDMARKS, 3))


def test_schedule_golden_values():
    s = dn.make_schedule(5)
    a = s.alpha_bar
    assert a.shape == (6,) and s.num_steps == 5
    assert a[0] == 1.0 and a[-1] == 0.0 and np.all(np.diff(a) < 0)
    # u = 1/2: cos^2(0.508 / 1.008 * pi / 2) / cos^2(0.008 / 1.008 * pi / 2) = 0.49377 / 0.99984.
    want = math.cos(0.508 / 1.008 * math.pi / 2) ** 2 / math.cos(0.008 / 1.008 * math.pi / 2) ** 2
    assert dn.make_schedule(2).alpha_bar[1] == pytest.approx(want, rel=1e-6)
    assert want == pytest.approx(0.49385, abs=1e-4)
    # Grids nest: step 2 of 10 is step 1 of 5 (continuous time).
    assert dn.make_schedule(10).alpha_bar[2] == pytest.approx(a[1], rel=1e-6)


def test_forward_process_statistics():
    k = jax.random.split(jax.random.PRNGKey(0), 3)
    x0 = jax.random.normal(k[0], (6,))
    mu = 3.0 + jax.random.normal(k[1], (6,))
    sigma = jnp.exp(0.5 * jax.random.normal(k[2], (6,)))
    a = 0.3
    xs = jax.vmap(lambda kk: dn.q_sample(kk, x0, mu, sigma, jnp.float32(a)))(jax.random.split(k[0], 40_000))
    # x_t ~ N(sqrt(a) x0 + sqrt(1 - a) mu, (1 - a) sigma^2); std error of the mean ~ sigma / 200.
    np.testing.assert_allclose(xs.mean(0), math.sqrt(a) * x0 + math.sqrt(1 - a) * mu, atol=0.03)
    np.testing.assert_allclose(xs.std(0), math.sqrt(1 - a) * sigma, rtol=0.03)
    # a = 0 is the VAE sample itself; a = 1 is x0.
    np.testing.assert_allclose(dn.q_sample(k[1], x0, mu, sigma, jnp.float32(1.0)), x0, atol=1e-6)
    z = dn.q_sample(k[1], x0, mu, sigma, jnp.float32(0.0))
    np.testing.assert_allclose(z, vaelib.sample(k[1], mu, sigma), atol=1e-6)


def test_projection_gradient(setup):
    b, off, lm = setup["batch"], setup["off"], setup["lm"]
    x = b["x"]
    # Clean detections of the true motion: zero loss, zero gradient.
    g0 = dn.projection_gradient(x, b["kp2d_clean"], b["conf"], b["camera"], off, lm)
    assert g0.shape == (B, T, feat.NUM_LANDMARKS, 3)
    assert float(jnp.max(jnp.abs(g0))) < 1e-6
    # Shifted 20 cm to -x: the loss grows further to -x, so dL/dP_x < 0 (descent points back).
    xs = x.at[..., -3].add(-0.2)
    g = dn.projection_gradient(xs, b["kp2d_clean"], b["conf"], b["camera"], off, lm)
    conf_ok = b["conf"] > feat.CONF_THRESHOLD
    assert float(jnp.sum(jnp.where(conf_ok, g[..., 0], 0.0))) < 0
    # Frames without confident landmarks get zero gradient.
    conf = b["conf"].at[:, :3].set(0.0)
    g2 = dn.projection_gradient(xs, b["kp2d_clean"], conf, b["camera"], off, lm)
    assert float(jnp.max(jnp.abs(g2[:, :3]))) == 0.0 and float(jnp.max(jnp.abs(g2[:, 3:]))) > 0


def test_denoiser_shapes_and_residual(setup, net):
    mu, b, apply = setup["mu"], setup["batch"], net["apply"]
    x_t = mu + 0.1 * jax.random.normal(jax.random.PRNGKey(2), mu.shape)
    grad = jax.random.normal(jax.random.PRNGKey(3), (B, T, feat.NUM_LANDMARKS, 3))
    t = jnp.array([1.0, 2.0, 3.0, 5.0])
    out = apply(net["params"], x_t, t, b["feats"], grad, mu)
    assert out.shape == (B, T, 147)
    np.testing.assert_allclose(out, mu, atol=1e-6)  # zero-initialised residual head
    p = net["perturbed"]
    o1 = apply(p, x_t, t, b["feats"], grad, mu)
    o2 = apply(p, x_t, jnp.array([1, 2, 3, 5]), b["feats"], grad.reshape(B, T, -1), mu)
    np.testing.assert_allclose(o1, o2, atol=1e-5)  # int t, [L, 3] or flattened gradient
    o3 = apply(p, x_t, t, b["feats"], jnp.zeros_like(grad), mu)
    o4 = apply(p, x_t, t + 0.5, b["feats"], grad, mu)
    assert float(jnp.max(jnp.abs(o1 - o3))) > 1e-3 and float(jnp.max(jnp.abs(o1 - o4))) > 1e-3


def test_sampler_guidance_zero_equals_plain_and_no_retrace(setup, net, samplers):
    mu, sigma, f, params = setup["mu"], setup["sigma"], setup["batch"]["feats"], net["perturbed"]
    s0, s2 = samplers[0], samplers[2]
    key = jax.random.PRNGKey(7)
    plain, aux = s0(params, key, mu, sigma, f)
    assert plain.shape == (B, T, 147) and aux["grads"].shape == (3, B, T, dn.GRAD_DIM)
    np.testing.assert_array_equal(s0(params, key, mu, sigma, f, _ones)[0], plain)
    # Without grad_fn the guided sampler is the plain one; with it the result changes (the check above can fail).
    np.testing.assert_array_equal(s2(params, key, mu, sigma, f)[0], plain)
    assert float(jnp.max(jnp.abs(s2(params, key, mu, sigma, f, _ones)[0] - plain))) > 1e-4
    # No re-trace on new keys / values.
    s0(params, jax.random.PRNGKey(8), mu + 0.1, sigma, f)
    assert s0._cache_size() == 2  # one per grad_fn (None, _ones), not per call


def test_masked_frames_get_zero_gradient(setup, net, samplers):
    mu, sigma, f = setup["mu"], setup["sigma"], setup["batch"]["feats"]
    mask = jnp.ones((B, T)).at[:, :3].set(0.0).at[1, 5].set(0.0)
    _, aux = samplers[2](net["perturbed"], jax.random.PRNGKey(0), mu, sigma, f, _ones, mask)
    g = np.asarray(aux["grads"])  # [K = 3, B, T, G], step 3 first
    assert np.all(g[0] == 0.0)  # step 3: no guidance
    np.testing.assert_array_equal(g[1:], np.broadcast_to(np.asarray(mask)[None, ..., None], g[1:].shape))


def _zero_g(x):
    return jnp.zeros((*x.shape[:2], dn.GRAD_DIM)), x


def _moved(x):
    return jnp.zeros((*x.shape[:2], dn.GRAD_DIM)), x + 0.5


def test_tracked_motion_feeds_the_next_step(setup, net, samplers):
    mu, sigma, f, params = setup["mu"], setup["sigma"], setup["batch"]["feats"], net["perturbed"]
    key = jax.random.PRNGKey(0)
    a, aux_a = samplers[2](params, key, mu, sigma, f, _zero_g)
    b, aux_b = samplers[2](params, key, mu, sigma, f, _moved)
    np.testing.assert_array_equal(aux_a["x0"][0], aux_b["x0"][0])  # step 3 untouched
    assert float(jnp.max(jnp.abs(a - b))) > 1e-3  # steps 2, 1 see the re-noised tracked motion


def test_train_step_no_retrace(data, setup):
    d, _ = data
    cfg = _tiny_cfg()
    init_state, step = td.make_train_step(cfg, setup["vcfg"], setup["off"], setup["lm"])
    state = init_state(jax.random.PRNGKey(0))
    state, m1 = step(state, setup["vparams"], d, jax.random.PRNGKey(1))
    state, m2 = step(state, setup["vparams"], d, jax.random.PRNGKey(2))
    assert step._cache_size() == 1
    assert int(state.step) == 2 and np.isfinite(float(m2["loss"])) and float(m1["loss"]) != float(m2["loss"])


def test_overfits_a_few_windows(setup):
    cfg, b = setup["cfg"], setup["batch"]
    loss_fn = td.make_loss(cfg, setup["vcfg"], setup["off"], setup["lm"])
    init, _ = dn.make_denoiser(cfg.model)
    opt = optax.adam(3e-3)
    params = init(jax.random.PRNGKey(0))

    @jax.jit
    def run(params, key):
        def body(carry, k):
            p, s = carry
            (loss, _), g = jax.value_and_grad(loss_fn, has_aux=True)(p, setup["vparams"], b, k)
            u, s = opt.update(g, s, p)
            return (optax.apply_updates(p, u), s), loss

        (p, _), losses = jax.lax.scan(body, (params, opt.init(params)), jax.random.split(key, 300))
        return p, losses

    _, losses = run(params, jax.random.PRNGKey(1))
    losses = np.asarray(losses)
    assert np.all(np.isfinite(losses))
    first, last = losses[:5].mean(), losses[-20:].mean()
    assert last < first / 10, (first, last)


# -- physics-in-the-loop fine-tuning: tracked windows ----------------------------------------
def _tracked_windows(setup, n=6, seed=0):
    """A tracked-windows dict like models.tracked.build's: x_sim = x moved, a few failed frames."""
    b = setup["batch"]
    idx = np.arange(n) % B
    rng = np.random.default_rng(seed)
    x = np.asarray(b["x"])[idx]
    success = rng.uniform(size=(n, T)) > 0.2
    return {
        "x": x,
        "x_sim": (x + 0.05 * rng.normal(size=x.shape)).astype(np.float32),
        "success": success,
        "kp2d": np.asarray(b["kp2d"])[idx],
        "kp2d_clean": np.asarray(b["kp2d_clean"])[idx],
        "conf": np.asarray(b["conf"])[idx],
        "camera": jax.tree.map(lambda a: np.asarray(a)[idx], b["camera"]),
        "info": {"mode": "test"},
    }


def test_tracked_windows_file_round_trips_and_rejects_other_files(setup, tmp_path):
    from mjxmocap.models import tracked as trk

    d = _tracked_windows(setup)
    path = str(tmp_path / "tr.npz")
    trk.save(path, d)
    back = trk.load(path)
    for k in trk.KEYS:
        np.testing.assert_array_equal(back[k], d[k])
    np.testing.assert_array_equal(back["camera"].R, d["camera"].R)
    assert back["info"] == {"mode": "test"}
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a tracked-windows file"):
        trk.load(str(tmp_path / "other.npz"))


def test_tracked_loss_conditions_on_the_simulated_motion_and_masks_failures(setup, net):
    cfg = _tiny_cfg(tracked="x.npz", p_tracked=0.5)
    loss = td.make_tracked_loss(cfg, setup["vcfg"], setup["off"], setup["lm"])
    d = {k: v for k, v in _tracked_windows(setup).items() if k != "info"}
    p = net["perturbed"]
    l1, m = jax.jit(loss)(p, setup["vparams"], d, jax.random.PRNGKey(0))
    assert np.isfinite(float(l1)) and "tracked_joints" in m
    # the target is x, the input the tracked motion: a different x_sim changes the loss
    d2 = dict(d, x_sim=d["x"] + 0.3)
    l2, _ = jax.jit(loss)(p, setup["vparams"], d2, jax.random.PRNGKey(0))
    assert abs(float(l2) - float(l1)) > 1e-6
    # the condition is the simulated motion's projection gradient, zero on frames whose tracking failed
    assert float(m["tracked_grad_abs"]) > 0
    fail = dict(d, success=np.zeros_like(d["success"]))
    _, mf = jax.jit(loss)(p, setup["vparams"], fail, jax.random.PRNGKey(0))
    assert float(mf["tracked_grad_abs"]) == 0.0
    with pytest.raises(ValueError, match="p_tracked"):
        td.tracked_batch_size(_tiny_cfg(tracked="x.npz", p_tracked=1.0))


def test_fine_tuning_with_tracked_windows_from_initial_weights(data, setup, net, tmp_path):
    from mjxmocap.models import tracked as trk

    d, shape = data
    # a tiny VAE and a tiny denoiser checkpoint to start from: random non-zero weights, written
    # as td.train writes its checkpoints (params + config), far from any fresh initialisation
    vpath = str(tmp_path / "vae.msgpack")
    zero = jnp.zeros((), jnp.int32)
    tv.save_checkpoint(vpath, tv.TrainState(params=setup["vparams"], opt_state=(), step=zero),
                       jax.random.PRNGKey(0), {"config": {"model": setup["vcfg"].to_dict()}})  # fmt: skip
    base = _tiny_cfg()
    state0 = tv.TrainState(params=net["perturbed"], opt_state=(), step=zero)
    init = str(tmp_path / "base" / td.CKPT_NAME)
    tv.save_checkpoint(init, state0, jax.random.PRNGKey(0), {"config": base.to_dict(), "vae": vpath, "step": 0})
    trk.save(str(tmp_path / "tr.npz"), _tracked_windows(setup))
    cfg = _tiny_cfg(steps=4, log_every=1, ckpt_every=4, tracked=str(tmp_path / "tr.npz"), p_tracked=0.5, init=init)
    logs = []
    state, hist = td.train(cfg, vpath, str(tmp_path / "ft"), log=logs.append, data=d, shape=shape)
    assert any("starting from the weights" in s for s in logs) and any("tracked windows: 6" in s for s in logs)
    assert all(np.isfinite(h["tracked_loss"]) and np.isfinite(h["loss"]) for h in hist)
    assert int(state.step) == 4
    # it really started from the base weights: after 4 small steps it is nearer them than a fresh init is
    fresh = dn.make_denoiser(cfg.model)[0](jax.random.PRNGKey(0))
    dist = lambda a, b: float(optax.tree.norm(jax.tree.map(lambda x, y: x - y, a, b)))  # noqa: E731
    assert dist(state.params, state0.params) < dist(fresh, state0.params)
    bad = _tiny_cfg(steps=1, init=init)
    bad.unlock()
    bad.model.width = 32
    with pytest.raises(ValueError, match="model config differs"):
        td.train(bad, vpath, str(tmp_path / "bad"), log=lambda *_: None, data=d, shape=shape)
