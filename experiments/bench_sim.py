"""Throughput of the generated humanoid: MJX at several batch sizes vs MuJoCo C.

    python -m experiments.bench_sim [--batches 1024,4096,8192] [--steps 100]

Each variant of the model (solver iterations, Jacobian layout, contacts,
simulation rate) is timed with MJX (jit(vmap(scan(step)))) on the default JAX
device and with MuJoCo C's multi-threaded ``mujoco.rollout`` on every CPU core
of the same machine, in the same run, from the same initial states: standing
in the rest pose with small random joint offsets, PD servos holding rest.
Stability is part of the result: a variant whose final state is NaN or whose
pelvis fell below 0.5 m is reported as unstable. Writes
``experiments/results/bench_sim_<platform>.json``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco import rollout as mj_rollout

from mjxmocap.body import humanoid as hu
from mjxmocap.jsonio import dump_json

VARIANTS = {
    # name: overrides of humanoid.default_config()
    "default (newton, 4 it, auto jac, legs self-coll, 120 Hz)": {},
    "dense jacobian": {"jacobian": "dense"},
    "sparse jacobian": {"jacobian": "sparse"},
    "2 solver iterations, dense": {"iterations": 2, "ls_iterations": 4, "jacobian": "dense"},
    "no self-collision": {"self_collision": "none"},
    "no joint limits": {"joint_limits": False},
    "CG solver": {"solver": "cg"},
    "240 Hz": {"sim_hz": 240.0},
}


def _initial_qpos(spec, n, seed=0):
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(spec.model)
    q = np.tile(d.qpos.copy(), (n, 1))
    q[:, spec.hinge_qpos_adr.reshape(-1)] += rng.normal(scale=0.05, size=(n, hu.NUM_HINGES))
    return q


def bench_c(spec, qpos, nstep):
    m = spec.model
    n = len(qpos)
    nthread = os.cpu_count() or 1
    state = np.zeros((n, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    d = mujoco.MjData(m)
    for i in range(n):
        d.qpos[:] = qpos[i]
        d.qvel[:] = 0
        mujoco.mj_getState(m, d, state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.zeros((n, nstep, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with mj_rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, state[:2], ctrl[:2, :2])  # warm-up
        t = time.perf_counter()
        st, _ = r.rollout(m, datas, state, ctrl)
        dt = time.perf_counter() - t
    z = st[:, -1, 1 + 2]  # state = [time, qpos...]
    stable = bool(np.all(np.isfinite(st)) and np.all(z > 0.5))
    return {"steps_per_s": n * nstep / dt, "threads": nthread, "stable": stable}


def bench_mjx(spec, qpos, nstep):
    mx = mjx.put_model(spec.model)

    def rollout(q):
        d = mjx.make_data(mx).replace(qpos=q)
        d = mjx.forward(mx, d)
        d = jax.lax.fori_loop(0, nstep, lambda _, d: mjx.step(mx, d), d)
        return d.qpos

    f = jax.jit(jax.vmap(rollout))
    q = jnp.asarray(qpos, jnp.float32)
    t = time.perf_counter()
    f(q).block_until_ready()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    out = np.asarray(f(q).block_until_ready())
    dt = time.perf_counter() - t
    stable = bool(np.all(np.isfinite(out)) and np.all(out[:, 2] > 0.5))
    return {"steps_per_s": len(qpos) * nstep / dt, "compile_s": compile_s, "stable": stable}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    on_gpu = jax.default_backend() == "gpu"
    p.add_argument("--batches", default="1024,4096,8192" if on_gpu else "16,64")
    p.add_argument("--variant-batch", type=int, default=4096 if on_gpu else 64)
    p.add_argument("--steps", type=int, default=100 if on_gpu else 40)
    p.add_argument("--variants", default="all", help="'all', 'none' or comma-separated indices")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    batches = [int(b) for b in a.batches.split(",")]
    names = list(VARIANTS)
    if a.variants == "none":
        chosen = names[:1]
    elif a.variants == "all":
        chosen = names
    else:
        chosen = [names[int(i)] for i in a.variants.split(",")]

    results = {
        "command": " ".join(["python -m experiments.bench_sim", *(argv or sys.argv[1:])]),
        "device": str(jax.devices()[0].device_kind),
        "platform": jax.default_backend(),
        "cpu_cores": os.cpu_count(),
        "host": platform.node(),
        "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__},
        "steps_per_rollout": a.steps,
        "baseline": {},
        "variants": {},
    }
    out = a.out or os.path.join(os.path.dirname(__file__), "results", f"bench_sim_{jax.default_backend()}.json")
    os.makedirs(os.path.dirname(out), exist_ok=True)

    def dump():  # after every entry, so a run cut short still leaves its figures
        dump_json(out, results)

    base = hu.build()
    for b in batches:
        q = _initial_qpos(base, b)
        r = {"mjx": bench_mjx(base, q, a.steps), "c": bench_c(base, q, a.steps)}
        r["ratio_mjx_over_c"] = r["mjx"]["steps_per_s"] / r["c"]["steps_per_s"]
        results["baseline"][str(b)] = r
        print(f"batch {b:6d}: MJX {r['mjx']['steps_per_s']:10.0f} steps/s  C {r['c']['steps_per_s']:10.0f} "
              f"({r['c']['threads']} thr)  ratio {r['ratio_mjx_over_c']:.2f}  compile {r['mjx']['compile_s']:.1f}s",
              flush=True)  # fmt: skip
        dump()
    for name in chosen:
        cfg = hu.default_config().copy_and_resolve_references()
        for k, v in VARIANTS[name].items():
            setattr(cfg, k, v)
        spec = hu.build(cfg)
        q = _initial_qpos(spec, a.variant_batch)
        r = {"overrides": VARIANTS[name], "mjx": bench_mjx(spec, q, a.steps), "c": bench_c(spec, q, a.steps)}
        # Per simulated second, so 120 vs 240 Hz compare fairly.
        r["mjx_sim_seconds_per_s"] = r["mjx"]["steps_per_s"] / cfg.sim_hz
        results["variants"][name] = r
        print(f"{name:58s} MJX {r['mjx']['steps_per_s']:10.0f} C {r['c']['steps_per_s']:10.0f} "
              f"stable mjx={r['mjx']['stable']} c={r['c']['stable']}", flush=True)  # fmt: skip
        dump()
    print("wrote", out)


if __name__ == "__main__":
    main()
