"""MuJoCo C physics inside a jitted JAX program, for training and capture on CPUs.

On a CPU, MJX is about 20x slower than MuJoCo C for the generated humanoid
(experiments/results/bench_sim_cpu.json: 585 vs 12,900 steps/s at batch 64
on 2 cores), so a CPU-only machine would spend nearly all of a PPO run in
MJX. ``make_stepper`` returns a pure JAX function whose physics is a
``jax.pure_callback`` into ``mujoco.rollout`` (MuJoCo C, multi-threaded over
the batch). Everything else of the env (observations, reward, noise, resets)
and Brax PPO stay JAX; the callback is the only host round trip per control
step.

The same MJCF, solver and options as the MJX env, so a policy trained on one
runs on the other. ``physics.evaluate`` uses MJX unless told otherwise (the
policy figures are MJX's); the capture uses this stepper when JAX runs on
the CPU (``capture.pipeline.resolve_physics``), still inside its one
compiled program.

Foot contacts: the stepper can also report, per listed geom, whether it
touches the floor in the last substep (a MuJoCo ``contact`` sensor per geom,
evaluated where MJX builds its contacts: at the start of that substep). The
sensor counts MuJoCo's contacts, which with zero margin exist only while
the geoms overlap; the MJX rule of ``capture.track`` (distance < 1 mm) also
counts a sole hovering within 1 mm. A standing foot sits about 1 mm deep,
so both flag it.

Differences from the MJX path, all small and documented:
- MJX's ``xpos`` / ``xmat`` after a step are those of the start of its last
  substep (MuJoCo computes kinematics before it integrates); the C state's
  are the skeleton's FK of the final qpos. So observations differ by one
  substep's motion (a few mm), and the trajectories part from the second
  control step on (tests/test_cphysics.py: the first step agrees to 1e-4);
- each control step starts the solver cold (no qacc warm start carried) and
  at simulation time 0 (the humanoid has nothing time-dependent);
- MuJoCo C resets a diverged state to the model's qpos0 (with a warning)
  instead of producing NaN; the env's 0.25 m termination then ends that
  episode.
"""

from __future__ import annotations

import collections
import contextlib
import os
import threading
from collections.abc import Iterator

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import rollout as mj_rollout


@struct.dataclass
class CState:
    """The part of a simulated state the tracking env reads (duck-types mjx.Data)."""

    qpos: jax.Array
    qvel: jax.Array
    xpos: jax.Array  # [nbody, 3]; only the tracked bodies are filled (FK)
    xmat: jax.Array  # [nbody, 3, 3]
    actuator_force: jax.Array  # [nu]
    ctrl: jax.Array  # [nu]
    touching: jax.Array  # [ncontact] bool: each contact geom of make_stepper touches the floor (last substep)


def with_step_sensors(model: mujoco.MjModel, xml: str, contact_geoms=(), floor_geom: int = -1) -> mujoco.MjModel:
    """The model compiled again from its XML with the sensors the stepper reads.

    An ``actuatorfrc`` sensor per actuator, then a ``contact`` sensor per
    contact geom.

    Sensors do not change the dynamics; they make the rollout return
    MuJoCo's own actuator_force of each step (computed, as in MJX, from the
    state at the start of the step). ``contact_geoms`` (geom ids) each get a
    ``contact`` sensor against ``floor_geom`` after those (found count and
    least distance).
    """
    if model.na:
        raise ValueError("C physics carries qpos / qvel only: actuators with activation states are not supported")
    if model.nsensor:
        raise ValueError("C physics expects a model without sensors (it adds its own)")
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)]
    if not all(names):
        raise ValueError("C physics needs named actuators")
    geom_names = []
    if len(contact_geoms):
        ids = (*contact_geoms, floor_geom)
        if not all(0 <= int(g) < model.ngeom for g in ids):
            raise ValueError(f"contact and floor geoms must be geom ids of the model, got {ids}")
        geom_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) for g in ids]
        if not all(geom_names):
            raise ValueError("C physics needs named contact and floor geoms")
    try:
        sp = mujoco.MjSpec.from_string(xml)
        for name in names:
            sp.add_sensor(type=mujoco.mjtSensor.mjSENS_ACTUATORFRC, objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=name)
        field = mujoco.mjtConDataField
        for name in geom_names[:-1]:
            se = sp.add_sensor(type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=name,
                               reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=geom_names[-1])  # fmt: skip
            # data: found, dist (the least, one reported); reduce 1 = by least distance
            se.intprm[0] = (1 << int(field.mjCONDATA_FOUND)) | (1 << int(field.mjCONDATA_DIST))
            se.intprm[1], se.intprm[2] = 1, 1
        m = sp.compile()
    except ValueError as e:
        raise ValueError(f"the XML does not compile to the given model: {e}") from None
    if (m.nq, m.nv, m.nu, m.nbody, m.ngeom) != (model.nq, model.nv, model.nu, model.nbody, model.ngeom):
        raise ValueError("the XML does not compile to the given model")
    return m


@contextlib.contextmanager
def collect_warnings() -> Iterator[collections.Counter]:
    """Count MuJoCo's warnings for the block instead of printing each one.

    MuJoCo's default handler prints every warning to stderr and appends it
    to ``MUJOCO_LOG.TXT`` in the current directory: a clip whose reference
    makes the humanoid diverge (``Nan, Inf or huge value in QACC``; the C
    state is then reset to qpos0, see the module doc) would print one line
    per env and step and leave a log file in the user's folder. Inside the
    block they are counted by kind (the message up to " at " / " Time ="),
    from the rollout's worker threads too; the previous handler is restored
    on exit. Yields the Counter, filled as warnings arrive.
    """
    counts: collections.Counter = collections.Counter()
    lock = threading.Lock()

    def on_warning(msg: str) -> None:
        kind = msg.split(" at ")[0].split(" Time =")[0].strip()
        with lock:
            counts[kind] += 1

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(on_warning)
    try:
        yield counts
    finally:
        mujoco.set_mju_user_warning(previous)


def warnings_line(counts: collections.Counter) -> str:
    """One line for a user: how many of each MuJoCo warning (empty when none)."""
    if not counts:
        return ""
    kinds = "; ".join(f"{n} x {k}" for k, n in counts.most_common())
    return f"MuJoCo warned {sum(counts.values())} times ({kinds}); a diverged state is reset to the model's qpos0"


def default_threads() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def make_stepper(model: mujoco.MjModel, xml: str, substeps: int, nthread: int = 0, contact_geoms=(),
                 floor_geom: int = -1):  # fmt: skip
    """``step(qpos, qvel, ctrl) -> (qpos, qvel, actuator_force, touching)``: ``substeps`` C steps at constant ctrl.

    ``xml`` is the model's MJCF (HumanoidSpec.xml); actuator_force is that
    of the last substep, as MJX's after ``mjx.step``; touching [len(contact_geoms)]
    bool: each of ``contact_geoms`` is in contact with ``floor_geom`` in the
    last substep (module doc).

    A pure JAX function (works under jit, vmap and lax.scan); a vmapped call
    reaches the host once with the whole batch, which ``mujoco.rollout``
    splits over ``nthread`` threads (0 = every core this process may use).
    """
    model = with_step_sensors(model, xml, tuple(int(g) for g in contact_geoms), int(floor_geom))
    nc = len(contact_geoms)
    nthread = int(nthread) or default_threads()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(model, spec)
    nq, nv, nu = model.nq, model.nv, model.nu
    q0 = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)  # qpos follows time
    v0 = q0 + nq
    data = mujoco.MjData(model)
    template = np.empty(nstate)
    mujoco.mj_getState(model, data, template, spec)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    pool = mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0)

    def host_step(qpos, qvel, ctrl):
        lead = qpos.shape[:-1]
        q = np.asarray(qpos, np.float64).reshape(-1, nq)
        v = np.asarray(qvel, np.float64).reshape(-1, nv)
        u = np.asarray(ctrl, np.float64).reshape(-1, 1, nu)
        b = q.shape[0]
        state = np.tile(template, (b, 1))
        state[:, q0 : q0 + nq] = q
        state[:, v0 : v0 + nv] = v
        out, sens = pool.rollout(model, datas, state, u, nstep=substeps)
        last, sens = out[:, -1], sens[:, -1]
        found = sens[:, nu : nu + 2 * nc : 2] > 0  # [b, nc]: the sensor's found count per geom
        return (last[:, q0 : q0 + nq].reshape(*lead, nq).astype(np.float32),
                last[:, v0 : v0 + nv].reshape(*lead, nv).astype(np.float32),
                sens[:, :nu].reshape(*lead, nu).astype(np.float32), found.reshape(*lead, nc))  # fmt: skip

    def step(qpos, qvel, ctrl):
        shapes = (jax.ShapeDtypeStruct(qpos.shape, jnp.float32), jax.ShapeDtypeStruct(qvel.shape, jnp.float32),
                  jax.ShapeDtypeStruct(ctrl.shape, jnp.float32),
                  jax.ShapeDtypeStruct((*qpos.shape[:-1], nc), jnp.bool_))  # fmt: skip
        return jax.pure_callback(host_step, shapes, qpos, qvel, ctrl, vmap_method="broadcast_all")

    return step
