"""Physics tracking of an estimated motion inside the compiled capture step.

``make_tracker`` returns ``track(policy_params, ref, start) -> Tracked``: one
MJX humanoid follows one window's reference (a :class:`Reference` built from
the current estimate with ``reference_from_motion``) with the trained
tracking policy, as a ``lax.scan`` over the window's frames. vmap it over a
batch of windows / hypotheses: the policy then runs vmapped over the batch
of MJX humanoids.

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

Re-anchoring (``reanchor_max`` > 0). On a flat floor the physics does not
change when the whole scene moves sideways, so a humanoid that has kept the
pose but drifted sideways from the estimate need not be teleported back:
when a frame fails, the reference the policy follows is shifted in xy so
that its pelvis is over the humanoid's (``anchor_update``). If the pose
then lies within ``reanchor_pose`` and the shift within ``reanchor_max``,
the frame counts as tracked and nothing jumps; the shift then eases back
to zero by at most ``reanchor_speed`` per frame, so the humanoid walks back
onto the estimate's path. Only a humanoid that lost the pose itself (or
drifted further) is reset. The output stays the simulation; its distance
from the estimate's ground track is the per-frame ``offset``.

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
import functools

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs import base as brax_base
from flax import struct
from mujoco import mjx

from mjxmocap.physics import env as envlib
from mjxmocap.physics import noise as noise_lib
from mjxmocap.physics import reference as reflib
from mjxmocap.physics import train as trainlib
from mjxmocap.physics.env import sole_lowest  # noqa: F401 (re-exported)

# m: a sole box closer to the floor than this is touching it (contact distance, < 0 inside)
CONTACT_DIST = 1e-3


def sim_foot_contacts(spec, d) -> jax.Array:
    """[2] bool (left, right): a sole box of the foot touches the floor in MJX state ``d``.

    Reads the contacts of the last ``mjx.step`` (pairs and distances), so it
    is meaningful only for a state that step produced.
    """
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
    success: jax.Array  # [W] bool: tracking held at this frame (not reset)
    reanchored: jax.Array  # [W] bool: the reference was shifted onto the humanoid here
    offset: jax.Array  # [W, 2] m: xy shift of the followed reference from the estimate
    contacts: jax.Array  # [W, 2] bool: left, right foot on the floor
    sole_height: jax.Array  # [W, 2] m, lowest sole point per foot


def anchor_update(pos, ref_pos, offset, finite, *, fail_distance: float, reanchor_max: float,
                  reanchor_speed: float, reanchor_pose: float):  # fmt: skip
    """One frame's judgement: (held, reanchored, offset for the next frame, distance).

    pos, ref_pos [24, 3] world (simulated bodies, the estimate's), offset [2]:
    the xy shift of the reference the policy followed. The frame holds when
    the mean body distance to the shifted reference is within
    ``fail_distance``. If not, and ``reanchor_max`` > 0, the shift that puts
    the reference's pelvis under the humanoid's is tried: it holds if the
    pose is then within ``reanchor_pose`` (mean body distance) and the shift
    within ``reanchor_max`` (reanchored). A held frame's shift then shrinks toward
    zero by ``reanchor_speed`` (m). A frame that does not hold returns a zero
    shift (the caller resets onto the estimate). ``distance`` is the mean
    body distance to the reference as shifted before this frame.
    """
    lift = lambda o: jnp.concatenate([o, jnp.zeros(1, o.dtype)])  # noqa: E731
    dist = jnp.mean(jnp.linalg.norm(pos - (ref_pos + lift(offset)), axis=-1))
    ok = finite & (dist <= fail_distance)
    re = jnp.zeros((), bool)
    if reanchor_max > 0:
        cand = pos[0, :2] - ref_pos[0, :2]
        d_c = jnp.mean(jnp.linalg.norm(pos - (ref_pos + lift(cand)), axis=-1))
        re = ~ok & finite & (d_c <= reanchor_pose) & (jnp.linalg.norm(cand) <= reanchor_max)
        offset = jnp.where(re, cand, offset)
    held = ok | re
    n = jnp.linalg.norm(offset)
    eased = offset * jnp.maximum(0.0, 1.0 - reanchor_speed / jnp.maximum(n, 1e-9))
    return held, re, jnp.where(held, eased, jnp.zeros_like(offset)), dist


def make_tracker(policy_cfg, spec, obs_size: int, action_size: int, *, fail_distance: float,
                 reanchor_max: float, reanchor_speed: float, reanchor_pose: float, reset_on_fail: bool = True,
                 contact_height: float = 0.03, contacts: str = "sim", save_frame: int = -1):  # fmt: skip
    """``(init_start, track)`` for one window (see module doc).

    - ``init_start(batch) -> start``: "no carried state" for ``batch`` humanoids;
    - ``track(policy_params, ref, start) -> (Tracked, next_start)``: ``start``
      is (mjx.Data, use [] bool, offset [2]); ``next_start`` holds the
      simulated state and the reference shift at window frame
      ``save_frame`` (-1 = the last), ready for the next window of the clip.

    ``policy_cfg``: the policy's training config (its env config is used,
    with reference noise and reset noise off).

    The program holds one ``mjx.step`` and no ``mjx.forward`` (CPU compile
    time): a start on the reference sets qpos / qvel, which is all the next
    step reads, and the body poses the first observation reads from the
    reference's FK, which equals MuJoCo's (tested in test_humanoid); a
    carried start is a whole simulated state.
    """
    if contacts not in ("sim", "height"):
        raise ValueError(f"contacts must be 'sim' or 'height', got {contacts!r}")
    if min(reanchor_max, reanchor_speed, reanchor_pose) < 0:
        raise ValueError(f"reanchor_max, _speed and _pose must be >= 0, got {reanchor_max}, {reanchor_speed}, "
                         f"{reanchor_pose}")  # fmt: skip
    judge = functools.partial(anchor_update, fail_distance=fail_distance, reanchor_max=float(reanchor_max),
                              reanchor_speed=float(reanchor_speed), reanchor_pose=float(reanchor_pose))  # fmt: skip
    ecfg = policy_cfg.env.copy_and_resolve_references()
    ecfg.noise.enabled = False
    ecfg.init_hinge_noise = 0.0
    ecfg.physics = "mjx"  # the capture is one XLA program (a policy may have trained on MuJoCo C)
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
        d = mjx.make_data(mx)
        d = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *a.shape)), d)
        return d, jnp.zeros((batch,), bool), jnp.zeros((batch, 2), jnp.float32)

    def shifted(ref, off):
        """The reference moved by ``off`` [2] in xy (what the policy follows)."""
        return ref.replace(qpos=ref.qpos.at[:, 0:2].add(off),
                           body_pos=ref.body_pos + jnp.concatenate([off, jnp.zeros(1, off.dtype)]))  # fmt: skip

    def measure(d, ok, stepped, re, off):
        """The frame's record; ``stepped``: d comes straight from ``mjx.step`` (its contacts are current)."""
        sole = sole_lowest(spec, d.xpos, d.xmat)
        sole = jnp.stack([jnp.minimum(sole[0], sole[2]), jnp.minimum(sole[1], sole[3])])
        contacts_ = sole < contact_height
        if contacts == "sim":
            contacts_ = jnp.where(stepped, sim_foot_contacts(spec, d), contacts_)
        return Tracked(qpos=d.qpos, qvel=d.qvel, body_pos=d.xpos[body_ids], body_rot=d.xmat[body_ids], success=ok,
                       reanchored=re, offset=off, contacts=contacts_, sole_height=sole)  # fmt: skip

    def track(policy_params, ref: reflib.Reference, start):
        policy = trainlib.make_policy_fn(policy_cfg, policy_params, obs_size, action_size, deterministic=True)

        def env_on(off):  # the env reads its reference by index: a traced one works
            env = copy.copy(base_env)
            env.ref = shifted(ref, off)
            return env

        W = ref.qpos.shape[0]
        save = W - 1 if save_frame < 0 else int(save_frame)
        d_start, use, off_start = start
        d0 = jax.tree.map(lambda a, b: jnp.where(use, a, b), d_start, on_reference(d_start, ref, 0))
        off0 = jnp.where(use, off_start, jnp.zeros_like(off_start))
        info = {"frame": jnp.zeros((), jnp.int32), "clip": jnp.zeros((), jnp.int32), "noise_key": k0,
                "noise_params": noise_lib.clean_params(), "rng": k0}  # fmt: skip
        s0 = brax_base.State(d0, env_on(off0)._observe(d0, info), zero, zero, {k: zero for k in envlib.METRIC_KEYS},
                             info)  # fmt: skip

        def body(carry, _):
            s, off, saved = carry
            a, _ = policy(s.obs, k0)
            s1 = env_on(off).step(s, a)
            f = s1.info["frame"]
            d = s1.pipeline_state
            finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
            held, re, off1, _ = judge(d.xpos[body_ids], ref.body_pos[f], off, finite)
            stepped = held
            if reset_on_fail:
                d = jax.tree.map(lambda a_, b_: jnp.where(held, a_, b_), d, on_reference(d, ref, f))
            else:
                stepped, off1 = jnp.asarray(True), jnp.where(held, off1, off)
            # the next observation reads the reference as it is shifted now
            s1 = s1.replace(pipeline_state=d, obs=env_on(off1)._observe(d, s1.info))
            saved = jax.tree.map(lambda a_, b_: jnp.where(f == save, a_, b_), (d, off1), saved)
            return (s1, off1, saved), measure(d, held, stepped, re, off1)

        (_, _, (saved, off_saved)), rest = jax.lax.scan(body, (s0, off0, (d0, off0)), None, length=W - 1)
        # a carried state's contacts are its last step's
        first = measure(d0, jnp.asarray(True), use, jnp.asarray(False), off0)
        tracked = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)
        return tracked, (saved, jnp.ones((), bool), off_saved)

    return init_start, track
