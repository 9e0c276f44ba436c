"""Physics tracking of an estimated motion inside the compiled capture step.

``make_tracker`` returns ``track(policy_params, ref, start) -> Tracked``: one
simulated humanoid (MJX, or MuJoCo C through ``physics.cphysics``) follows
one window's reference (a :class:`Reference` built from the current estimate
with ``reference_from_motion``) with the trained tracking policy, as a
``lax.scan`` over the window's frames. vmap it over a
batch of windows / hypotheses: the policy then runs vmapped over the batch
of humanoids (with MuJoCo C, one host call per control step takes the
whole batch).

Start state: the reference's first frame (qpos, qvel), or a carried state
(``start``: qpos, qvel, use flag) from the previous window of the same clip.

Failure handling (METHOD_NOTES step 4): a frame counts as failed when the
mean body distance to the reference exceeds ``fail_distance`` or the state
is not finite. With ``reset_on_fail`` the humanoid is then re-initialised
on the reference at that frame (PhysDiff's reset), so one fall does not
ruin the rest of the window; the frame is flagged (``success`` False) and
the capture step zeroes its gradient condition. UHC / PHC judge success at
0.5 m; the capture resets at 0.2 m by default (``pipeline.default_config``):
more resets, but smaller jumps and an output nearer the estimate, measured
better in pose and smoothness (experiments/results/reset_distance.json).

Contacts (``contacts="sim"``, the default): a foot is in contact when the
simulator has one of its sole boxes touching the floor at that frame (a
contact of the box with the floor closer than ``CONTACT_DIST``: MuJoCo's
soft contact holds a standing foot about 1 mm deep). Frames the simulator
did not just step (the window's first frame when it starts on the
estimate, and re-initialised frames) fall back to the height rule, which
``contacts="height"`` uses everywhere: the lowest point of a foot's sole
boxes within ``contact_height`` of the floor (z = 0). The height rule also
flags a foot swinging low over the floor: on the demo clip, tracked feet
flagged so with a sole 5-30 mm up moved 28 mm per frame.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs import base as brax_base
from flax import struct
from mujoco import mjx

from mjxmocap.physics import cphysics
from mjxmocap.physics import env as envlib
from mjxmocap.physics import noise as noise_lib
from mjxmocap.physics import reference as reflib
from mjxmocap.physics import train as trainlib
from mjxmocap.physics.env import sole_lowest  # noqa: F401 (re-exported)

# m: a sole box closer to the floor than this is touching it (contact distance, < 0 inside)
CONTACT_DIST = 1e-3


def sim_foot_contacts(spec, d) -> jax.Array:
    """[2] bool (left, right): a sole box of the foot touches the floor in state ``d``.

    Reads the contacts of the last physics step (MJX: its contact pairs and
    distances; MuJoCo C: the stepper's contact sensors, ``cphysics``), so
    it is meaningful only for a state that step produced.
    """
    if isinstance(d, cphysics.CState):
        box = d.touching  # the stepper's contact_geoms are spec.foot_geom_ids (env)
        return jnp.stack([box[0] | box[2], box[1] | box[3]])
    con = d._impl.contact
    floor = int(spec.floor_geom)
    other = jnp.where(con.geom1 == floor, con.geom2, jnp.where(con.geom2 == floor, con.geom1, -1))
    active = con.dist < CONTACT_DIST
    box = jnp.stack([jnp.any(active & (other == int(g))) for g in np.asarray(spec.foot_geom_ids)])
    return jnp.stack([box[0] | box[2], box[1] | box[3]])  # foot_geom_ids: l_ankle, r_ankle, l_foot, r_foot


@struct.dataclass
class Tracked:
    qpos: jax.Array  # [W, nq] simulated state per frame (frame 0 = start state)
    qvel: jax.Array  # [W, nv]
    body_pos: jax.Array  # [W, 24, 3] world
    body_rot: jax.Array  # [W, 24, 3, 3] world
    success: jax.Array  # [W] bool: tracking held at this frame
    contacts: jax.Array  # [W, 2] bool: left, right foot on the floor
    sole_height: jax.Array  # [W, 2] m, lowest sole point per foot


def make_tracker(policy_cfg, spec, obs_size: int, action_size: int, *, fail_distance: float,
                 reset_on_fail: bool = True, contact_height: float = 0.03, contacts: str = "sim",
                 save_frame: int = -1, physics: str = "mjx"):  # fmt: skip
    """``(init_start, track)`` for one window (see module doc).

    - ``init_start(batch) -> start``: "no carried state" for ``batch`` humanoids;
    - ``track(policy_params, ref, start) -> (Tracked, next_start)``: ``start``
      is (mjx.Data, use [] bool); ``next_start`` holds the simulated state
      at window frame ``save_frame`` (-1 = the last), ready for the next
      window of the clip.

    ``policy_cfg``: the policy's training config (its env config is used,
    with reference noise and reset noise off). ``physics``: "mjx", or
    "mujoco_c" (the same humanoid in MuJoCo C through a host callback inside
    the same program, ``physics.cphysics``: several times faster on a CPU,
    no GPU).

    The program holds one ``mjx.step`` and no ``mjx.forward`` (CPU compile
    time): a start on the reference sets qpos / qvel, which is all the next
    step reads, and the body poses the first observation reads from the
    reference's FK, which equals MuJoCo's (tested in test_humanoid); a
    carried start is a whole simulated state.
    """
    if contacts not in ("sim", "height"):
        raise ValueError(f"contacts must be 'sim' or 'height', got {contacts!r}")
    ecfg = policy_cfg.env.copy_and_resolve_references()
    ecfg.noise.enabled = False
    ecfg.init_hinge_noise = 0.0
    ecfg.physics = physics  # the env checks the name; whatever the policy trained on, the same model
    ecfg.c_threads = 0  # every core for the capture's batch (a policy may have trained on one per run)
    dummy = reflib.layout_reference(spec, 4, fps=ecfg.control_hz)  # sizes the env; track() swaps in its own
    base_env = envlib.TrackingEnv(dummy, ecfg, spec)
    if base_env.observation_size != obs_size:
        raise ValueError(f"policy expects {obs_size} observations, the env gives {base_env.observation_size}")
    mx = base_env._mx
    body_ids = np.asarray(spec.body_ids)
    zero = jnp.zeros((), jnp.float32)
    k0 = jax.random.PRNGKey(0)

    def on_reference(d, ref, f):
        """State d moved onto the reference at frame f (qpos, qvel, body poses).

        A reference whose feet are under the floor (an estimate can be) is
        lifted until the lowest sole touches it: starting inside the floor
        would make the contact solver throw the humanoid out.
        """
        xpos = d.xpos.at[body_ids].set(ref.body_pos[f])
        xmat = d.xmat.at[body_ids].set(ref.body_rot[f])
        lift = jnp.maximum(-jnp.min(sole_lowest(spec, xpos, xmat)), 0.0)
        up = jnp.zeros(3).at[2].set(lift)
        return d.replace(qpos=ref.qpos[f].at[2].add(lift), qvel=ref.qvel[f], xpos=xpos.at[body_ids].add(up), xmat=xmat)

    def init_start(batch: int):
        if physics == "mjx":
            d = mjx.make_data(mx)
        else:
            d = base_env.data_at(jnp.asarray(spec.model.qpos0, jnp.float32), jnp.zeros(spec.model.nv, jnp.float32))
        return jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *a.shape)), d), jnp.zeros((batch,), bool)

    def measure(d, ok, stepped):
        """The frame's record; ``stepped``: d comes straight from ``mjx.step`` (its contacts are current)."""
        sole = sole_lowest(spec, d.xpos, d.xmat)
        sole = jnp.stack([jnp.minimum(sole[0], sole[2]), jnp.minimum(sole[1], sole[3])])
        contacts_ = sole < contact_height
        if contacts == "sim":
            contacts_ = jnp.where(stepped, sim_foot_contacts(spec, d), contacts_)
        return Tracked(qpos=d.qpos, qvel=d.qvel, body_pos=d.xpos[body_ids], body_rot=d.xmat[body_ids], success=ok,
                       contacts=contacts_, sole_height=sole)  # fmt: skip

    def track(policy_params, ref: reflib.Reference, start):
        env = copy.copy(base_env)
        env.ref = ref  # the env reads its reference by index: a traced one works
        policy = trainlib.make_policy_fn(policy_cfg, policy_params, obs_size, action_size, deterministic=True)
        W = ref.qpos.shape[0]
        save = W - 1 if save_frame < 0 else int(save_frame)
        d_start, use = start
        d0 = jax.tree.map(lambda a, b: jnp.where(use, a, b), d_start, on_reference(d_start, ref, 0))
        info = {"frame": jnp.zeros((), jnp.int32), "clip": jnp.zeros((), jnp.int32), "noise_key": k0,
                "noise_params": noise_lib.clean_params(), "rng": k0}  # fmt: skip
        s0 = brax_base.State(d0, env._observe(d0, info), zero, zero, {k: zero for k in envlib.METRIC_KEYS}, info)

        def body(carry, _):
            s, saved = carry
            a, _ = policy(s.obs, k0)
            s1 = env.step(s, a)
            f = s1.info["frame"]
            d = s1.pipeline_state
            dist = jnp.mean(jnp.linalg.norm(d.xpos[body_ids] - ref.body_pos[f], axis=-1))
            finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
            ok = finite & (dist <= fail_distance)
            stepped = ok
            if reset_on_fail:
                dr = on_reference(d, ref, f)
                fresh = s1.replace(pipeline_state=dr, obs=env._observe(dr, s1.info))
                s1 = jax.tree.map(lambda a_, b_: jnp.where(ok, a_, b_), s1, fresh)
            else:
                stepped = jnp.asarray(True)
            saved = jax.tree.map(lambda a_, b_: jnp.where(f == save, a_, b_), s1.pipeline_state, saved)
            return (s1, saved), measure(s1.pipeline_state, ok, stepped)

        (_, saved), rest = jax.lax.scan(body, (s0, d0), None, length=W - 1)
        first = measure(d0, jnp.asarray(True), use)  # a carried state's contacts are its last step's
        tracked = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)
        return tracked, (saved, jnp.ones((), bool))

    return init_start, track
