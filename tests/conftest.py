import atexit
import os
import shutil
import tempfile

# Checked gotcha: batched MJX rollouts can deadlock on CPU with XLA's
# concurrency-optimised scheduler (TRACKING_NOTES). Set before jax imports.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# One persistent XLA compile cache for the session (and its subprocesses), as
# users get from mjxmocap.infer: a program that two tests build alike (the
# compiled capture and the CLI's) compiles once. Removed at exit.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="mjxmocap-test-xla-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "5")
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def shipped():
    """(Models, params) of the shipped weights."""
    from mjxmocap.capture import pipeline as P

    return P.load_models(**P.default_model_paths())


@pytest.fixture(scope="session")
def shipped_capture(shipped):
    """The compiled capture of capture_case on one device, called with key 0.

    Returns {"out", "cap", "args"}: ``cap`` is the jitted capture and
    ``args`` its batched inputs, for a test that calls it again (another key,
    a retrace check); test_parallel needs only ``out``.
    """
    from capture_case import batched, capture_case

    from mjxmocap.capture import pipeline as P

    models, params = shipped
    kw, cw, cam = capture_case(models)
    cap = jax.jit(P.make_capture(models))
    args = batched(kw, cw, cam)
    out = jax.block_until_ready(cap(params, jax.random.PRNGKey(0), *args))
    return {"out": jax.tree.map(jax.numpy.asarray, out), "cap": cap, "args": args}
