"""Data parallelism over devices: a 1-D ``Mesh`` over the batch axis.

The capture is a pure function of a batch of independent clips, so running it
on N devices is a matter of where the arrays live: ``shard_batched`` jits it
with the batched arguments and every output split along axis 0 over the
mesh, and XLA's partitioner runs each device's share of clips (no hand-made
process pool, no per-device Python). JAX's random numbers do not depend on
how an array is sharded (``jax_threefry_partitionable``), so the result is
the same, to float tolerance, on 1 or N devices.

    mesh = parallel.batch_mesh()                      # all devices (all hosts)
    fn = parallel.shard_batched(capture, mesh, batched=(2, 3, 4))
    kp = parallel.put_batch(kp_host, mesh)            # global array, split on axis 0
    out = parallel.to_host(fn(params, key, kp, cf, cam))

Several hosts: launch one process per host with ``JAX_COORDINATOR_ADDRESS``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` set (or under SLURM / Open MPI,
which JAX detects) and call ``initialize_distributed()`` first; every process
passes the same full host batch and ``put_batch`` keeps its own devices'
rows. Policy training uses Brax PPO's own multi-device path (``pmap`` over
each host's devices, gradients averaged across hosts), see
``physics.train.check_devices``.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

AXIS = "batch"
_DIST_ENV = ("JAX_COORDINATOR_ADDRESS", "SLURM_JOB_ID", "OMPI_COMM_WORLD_SIZE")


def initialize_distributed(force: bool = False) -> bool:
    """``jax.distributed.initialize()`` when launched as several processes.

    Called before any other JAX work. Does nothing (returns False) for a plain
    single-process launch, so the CLIs can always call it.
    """
    if not force and not any(k in os.environ for k in _DIST_ENV):
        return False
    if jax.distributed.is_initialized():
        return True
    jax.distributed.initialize()
    return True


def batch_mesh(num_devices: int | None = None) -> Mesh:
    """A 1-D mesh named ``batch`` over the first ``num_devices`` devices (all by default)."""
    devices = jax.devices()
    n = len(devices) if num_devices is None else int(num_devices)
    if not 1 <= n <= len(devices):
        raise ValueError(f"asked for {n} devices, {len(devices)} available ({devices[0].platform})")
    if jax.process_count() > 1 and n != len(devices):
        raise ValueError("with several processes the mesh must span every device")
    return Mesh(np.asarray(devices[:n]), (AXIS,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, P(AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, P())


def padded_size(n: int, mesh: Mesh) -> int:
    """The batch size rounded up to a multiple of the mesh's device count."""
    d = mesh.devices.size
    return -(-int(n) // d) * d


def pad_batch(tree, size: int):
    """Pad every leaf's axis 0 to ``size`` by repeating its last row (host arrays)."""

    def pad(a):
        a = np.asarray(a)
        if a.shape[0] > size:
            raise ValueError(f"batch of {a.shape[0]} is larger than {size}")
        if a.shape[0] == size:
            return a
        return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], 0)], 0)

    return jax.tree.map(pad, tree)


def _single(mesh: Mesh) -> bool:
    """One device of the default kind in one process: nothing to split.

    ``put_batch`` / ``put_replicated`` then make plain (uncommitted) arrays and
    ``shard_batched`` a plain ``jax.jit``: sharding annotations, even trivial
    ones, change the lowered program, and without them it is the program that
    unsharded callers (``mjxmocap.infer``, the tests) compile, so the
    persistent compile cache serves both.
    """
    return mesh.devices.size == 1 and jax.process_count() == 1 and mesh.devices.flat[0] == jax.devices()[0]


def put_batch(tree, mesh: Mesh):
    """Host arrays (the full batch, the same on every process) -> global arrays split on axis 0.

    Axis 0 must be a multiple of the device count (``pad_batch`` +
    ``padded_size``). Each process only transfers its own devices' rows.
    """
    if _single(mesh):
        return jax.tree.map(jnp.asarray, tree)
    sh = batch_sharding(mesh)
    d = mesh.devices.size

    def put(a):
        a = np.asarray(a)
        if a.shape[0] % d:
            raise ValueError(f"batch axis {a.shape[0]} is not a multiple of the {d} devices; pad it (pad_batch)")
        return jax.make_array_from_callback(a.shape, sh, lambda idx: a[idx])

    return jax.tree.map(put, tree)


def put_replicated(tree, mesh: Mesh):
    """Host arrays -> global arrays with a full copy on every device (weights, keys)."""
    if _single(mesh):
        return jax.tree.map(jnp.asarray, tree)
    sh = replicated(mesh)
    return jax.tree.map(lambda a: jax.make_array_from_callback(np.shape(a), sh, lambda idx: np.asarray(a)[idx]), tree)


def shard_batched(fn, mesh: Mesh, batched: tuple[int, ...], num_args: int | None = None):
    """``jax.jit(fn)`` with the ``batched`` positional args and all outputs split on axis 0.

    The other arguments (weights, PRNG key) are replicated. ``num_args``
    defaults to ``max(batched) + 1``.
    """
    if _single(mesh):
        return jax.jit(fn)
    n = max(batched) + 1 if num_args is None else int(num_args)
    ins = tuple(batch_sharding(mesh) if i in batched else replicated(mesh) for i in range(n))
    return jax.jit(fn, in_shardings=ins, out_shardings=batch_sharding(mesh))


def to_host(tree):
    """Global arrays -> numpy on this process (gathers across processes when there are several)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)
