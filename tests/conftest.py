import os

# Checked gotcha: batched MJX rollouts can deadlock on CPU with XLA's
# concurrency-optimised scheduler (TRACKING_NOTES). Set before jax imports.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
