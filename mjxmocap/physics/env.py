"""Tracking environment: an MJX humanoid follows reference clips (Brax Env API).

``reset(rng) -> State`` starts at a random frame of a random clip (reference
state initialisation); ``step(state, action) -> State`` sets PD targets =
(noisy) reference pose of the next frame + the policy's residual, runs
``substeps`` MJX steps (control at ``control_hz``), then scores the new state
against the *clean* reference. Observations are in the root's heading frame.
No non-physical helper forces exist in this env.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs import base as brax_base
from ml_collections import ConfigDict
from mujoco import mjx

from mjxmocap.body import humanoid as hu
from mjxmocap.body import kinematics as kin
from mjxmocap.body import rotations as rot
from mjxmocap.body import skeleton as sk
from mjxmocap.physics import noise as noise_lib
from mjxmocap.physics.reference import Reference

sole_lowest = kin.sole_lowest  # re-exported: the env, evaluation and capture read soles


def default_config() -> ConfigDict:
    c = ConfigDict()
    c.humanoid = hu.default_config()
    c.control_hz = 30.0
    # "mjx" (GPU, and what physics.evaluate uses) or "mujoco_c": MuJoCo C
    # through a host callback (cphysics.py): 12x MJX inside PPO on the 2-core
    # CPU (bench_train_cpu.json), and the capture's engine on a CPU; same
    # model, so a policy moves between them. c_threads 0 = every core.
    c.physics = "mjx"
    c.c_threads = 0
    # PD target = reference hinge angle + action_scale * a, a in [-1, 1].
    c.action_scale = 0.5  # a is clipped to [-1, 1]
    # Velocity feed-forward in the PD target (0 = off: every policy so far
    # trained without it). A position servo's torque is kp (target - q) - kv
    # qdot: it damps towards standing still, so it lags a moving reference by
    # about kv / kp (0.1 s, 3 frames, for every joint here). The target
    # q_ref + f (kv / kp) qdot_ref makes it kp (q_ref - q) + kv (f qdot_ref -
    # qdot): at f = 1 a PD on the reference's motion. qdot_ref is the
    # central difference of the (noisy) reference at the target frame.
    c.velocity_feedforward = 0.0
    c.ref_lookahead = 2  # reference frames t+1 .. t+k in the observation
    # Further reference frames, t+k for each k here (each > ref_lookahead, increasing), appended
    # after those: what the policy sees of the reference's next half second. Why: the policy loses
    # clips where they stop, turn or change pace (docs/MEASUREMENTS.md, "Where in a clip the policy
    # loses it"), and 2 frames (67 ms) ahead is too soon to brace for a stop. () = none, as every
    # policy so far; a checkpoint without them resumes with them through
    # physics.train.widen_observation (new inputs start at zero weight, so it acts as before).
    c.ref_lookahead_extra = ()
    c.termination_distance = 0.25  # m, any body (PHC training rule)
    c.init_hinge_noise = 0.02  # rad on the reference state at reset
    # Reward = sum_i w_i exp(-k_i err_i) - penalties. PHC's weights: positions
    # dominate (what a viewer sees and what the 2D loss reads), rotations keep
    # limb twist right, velocities damp jitter. err_pos is the mean squared
    # body distance (m^2), so exp(-100 err) = 0.37 at 10 cm average error.
    c.reward = ConfigDict()
    c.reward.w_pos, c.reward.k_pos = 0.5, 100.0
    c.reward.w_rot, c.reward.k_rot = 0.3, 10.0
    c.reward.w_vel, c.reward.k_vel = 0.1, 0.1
    c.reward.w_angvel, c.reward.k_angvel = 0.1, 0.1
    # Root drift (off by default; the shipped policy trained without it): the
    # pelvis's horizontal distance to the reference's, err_root (m^2), a term
    # of its own because the body mean dilutes it 24-fold. The shipped policy
    # loses held-out clips by drifting away from the reference's root (190 mm
    # off, median, when it fails: docs/MEASUREMENTS.md, "How it loses a
    # clip"); DeepMimic's centre-of-mass term has w 0.1, k 10 (exp(-10 err) =
    # 0.9 at 10 cm). A non-zero w_root raises the maximum reward by w_root.
    c.reward.w_root, c.reward.k_root = 0.0, 10.0
    # Power penalty (ProtoMotions' 1e-5 / W): discourages shaking without
    # forbidding the bursts a jump needs.
    c.reward.w_power = 1e-5
    # Foot penalties, so that "follows the reference" does not mean "skates
    # and stomps": the quantities physics.evaluate reports, per control step.
    # slide: xy travel (m) of each foot body (ankles, toes) over the step while
    # the clean reference's foot stays within slide_still_m (planted, the
    # metric's 1 cm rule), summed over the four bodies; 12 mm on one foot's
    # two bodies costs 3 * 0.024 = 0.07 of a ~0.8 step reward. sink: depth (m)
    # of the deepest sole box below the floor beyond sink_margin_m (a PD
    # stance rests 0.6-1.0 mm deep in MuJoCo's soft contact, measured): 1 cm
    # deeper costs 0.1. Both are 0 on a perfect track of a reference whose
    # feet rest on the floor, so the maximum reward is unchanged.
    c.reward.w_slide, c.reward.slide_still_m = 3.0, 0.01
    c.reward.w_sink, c.reward.sink_margin_m = 10.0, 0.002
    c.noise = noise_lib.default_noise_config()
    return c.lock()


def _heading_inv(rmat: jax.Array) -> jax.Array:
    """Rotation [3, 3] that removes the yaw of the root's forward (+x) axis."""
    yaw = rot.heading_angle(rmat)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, s, z]), jnp.stack([-s, c, z]), jnp.stack([z, z, o])])


def _rot_angle(r: jax.Array) -> jax.Array:
    """Angle of rotation matrices [..., 3, 3]."""
    tr = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    return jnp.arccos(jnp.clip((tr - 1.0) * 0.5, -1.0 + 1e-6, 1.0 - 1e-6))


def tracking_reward(w: ConfigDict, fps: float, pos0, rot0, pos1, rot1, ref_pos, ref_rot, ref_vel, ref_angvel, power):
    """PHC-style reward of one control step.

    pos/rot 0 and 1: simulated bodies [24, 3] / [24, 3, 3] before and after
    the step; ref_*: the clean reference after the step (velocities over the
    step). Returns (reward, per-term dict, per-body distance [24]). Perfect
    tracking with zero power scores w_pos + w_rot + w_vel + w_angvel + w_root.
    Body 0 is the root (pelvis).
    """
    dp = pos1 - ref_pos
    dist = jnp.linalg.norm(dp, axis=-1)
    err_pos = jnp.mean(jnp.sum(dp**2, -1))
    err_rot = jnp.mean(_rot_angle(jnp.einsum("bji,bjk->bik", rot1, ref_rot)) ** 2)
    vel = (pos1 - pos0) * fps
    err_vel = jnp.mean(jnp.sum((vel - ref_vel) ** 2, -1))
    angvel = rot.matrix_to_axis_angle(jnp.einsum("bij,bkj->bik", rot1, rot0)) * fps
    err_angvel = jnp.mean(jnp.sum((angvel - ref_angvel) ** 2, -1))
    terms = {
        "r_pos": w.w_pos * jnp.exp(-w.k_pos * err_pos),
        "r_rot": w.w_rot * jnp.exp(-w.k_rot * err_rot),
        "r_vel": w.w_vel * jnp.exp(-w.k_vel * err_vel),
        "r_angvel": w.w_angvel * jnp.exp(-w.k_angvel * err_angvel),
        "r_root": w.w_root * jnp.exp(-w.k_root * jnp.sum(dp[0, :2] ** 2)),
    }
    return sum(terms.values()) - w.w_power * power, terms, dist


# Every key of State.metrics (reset fills them with zeros; step sets them all).
# The capture's tracker builds its States with the same keys.
METRIC_KEYS = ("r_pos", "r_rot", "r_vel", "r_angvel", "r_root", "power", "slide", "sink", "mean_err", "max_err")


def foot_penalty(w: ConfigDict, foot0, foot1, ref_foot0, ref_foot1, sole):
    """Foot sliding and sinking penalties of one control step (see default_config).

    foot0 / foot1: simulated foot bodies [4, 3] before / after the step;
    ref_foot0 / ref_foot1: the clean reference's; sole: lowest z of each sole
    box after the step [4] (``sole_lowest``). Returns (penalty >= 0, terms).
    """
    planted = jnp.linalg.norm(ref_foot1 - ref_foot0, axis=-1) < w.slide_still_m
    slide = jnp.sum(jnp.where(planted, jnp.linalg.norm(foot1[:, :2] - foot0[:, :2], axis=-1), 0.0))
    sink = jnp.maximum(-jnp.min(sole) - w.sink_margin_m, 0.0)
    return w.w_slide * slide + w.w_sink * sink, {"slide": slide, "sink": sink}


def _clip_weights(reference: Reference, clip_weights) -> np.ndarray:
    """clip_weights as float64, checked: one per clip, finite, >= 0 (ValueError otherwise)."""
    w = np.asarray(clip_weights, np.float64)
    if w.shape != (reference.num_clips,):
        raise ValueError(f"clip_weights needs one weight per clip ({reference.num_clips}), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("clip_weights must be finite, >= 0 and not all zero")
    return w


def reset_probs(reference: Reference, clip_weights) -> np.ndarray:
    """Chance of a reset starting in each clip: weight x frames, normalised (float64).

    Equal weights give every frame the same chance, as the uniform reset does.
    ValueError for a weight vector of the wrong length, a negative or
    non-finite weight, or all zero.
    """
    w = _clip_weights(reference, clip_weights)
    if not w.sum() > 0:
        raise ValueError("clip_weights must be finite, >= 0 and not all zero")
    p = w * np.asarray(reference.clip_len, np.float64)
    return p / p.sum()


def lookahead_offsets(cfg: ConfigDict) -> tuple[int, ...]:
    """The reference frames t+k the observation holds: 1 .. ref_lookahead, then ref_lookahead_extra.
    ValueError when the extra ones are not whole, increasing and beyond ref_lookahead."""
    base = int(cfg.ref_lookahead)
    extra = tuple(cfg.ref_lookahead_extra) if "ref_lookahead_extra" in cfg else ()
    if base < 1:
        raise ValueError(f"ref_lookahead must be >= 1, got {base}")
    if any(int(k) != k for k in extra) or any(b <= a for a, b in zip((base, *extra), extra, strict=False)):
        raise ValueError(f"ref_lookahead_extra must be whole frames, increasing, each > ref_lookahead ({base}); "
                         f"got {extra}")  # fmt: skip
    return tuple(range(1, base + 1)) + tuple(int(k) for k in extra)


def reset_frame_probs(reference: Reference, frame_weights, clip_weights=None) -> np.ndarray:
    """Chance of a reset starting at each frame of the reference: frame weight x its clip's
    weight (1 when None), normalised (float64). ValueError for a vector of the wrong length, a
    negative or non-finite weight, or all zero."""
    w = np.asarray(frame_weights, np.float64)
    if w.shape != (reference.num_frames,):
        raise ValueError(f"frame_weights needs one weight per frame ({reference.num_frames}), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("frame_weights must be finite and >= 0")
    if clip_weights is not None:
        w = w * _clip_weights(reference, clip_weights)[np.asarray(reference.clip_of_frame)]
    if not w.sum() > 0:
        raise ValueError("frame_weights (times the clip weights) are all zero")
    return w / w.sum()


def reset_logits(reference: Reference, clip_weights) -> jax.Array:
    """``reset_probs`` as float32 log-probabilities (zero weight: -inf), for ``jax.random.categorical``."""
    with np.errstate(divide="ignore"):
        return jnp.asarray(np.log(reset_probs(reference, clip_weights)), jnp.float32)


class TrackingEnv(brax_base.Env):
    """Follow clips of a :class:`Reference` with the generated humanoid."""

    def __init__(self, reference: Reference, config: ConfigDict | None = None, spec: hu.HumanoidSpec | None = None,
                 clip_weights=None, frame_weights=None):  # fmt: skip
        """``clip_weights`` ([num_clips], >= 0): how often a reset starts in each clip, per frame of
        it (None: every frame alike, as every policy so far trained; equal weights are the same).
        ``frame_weights`` ([num_frames], >= 0): a weight per frame of the reference on top of its
        clip's (``reset_frame_probs``), e.g. the frames before the spots a policy loses
        (``physics.train.hard_frame_weights``); None: frames of a clip alike."""
        self.cfg = config or default_config()
        lookahead_offsets(self.cfg)  # a clear error for bad extra reference frames
        self._reset_logits = None if clip_weights is None else reset_logits(reference, clip_weights)
        self._reset_cdf = None
        if frame_weights is not None:  # inverse-CDF sampling: O(log frames) a reset, not a categorical over all
            cdf = np.cumsum(reset_frame_probs(reference, frame_weights, clip_weights))
            self._reset_cdf = jnp.asarray(cdf / cdf[-1], jnp.float32)
        if self.cfg.physics not in ("mjx", "mujoco_c"):
            raise ValueError(f"physics must be 'mjx' or 'mujoco_c', got {self.cfg.physics!r}")
        self.spec = spec or hu.build(self.cfg.humanoid)
        self.ref = reference
        self._mx = mjx.put_model(self.spec.model)
        sim_hz = float(self.cfg.humanoid.sim_hz)
        self._substeps = int(round(sim_hz / self.cfg.control_hz))
        if abs(self._substeps * self.cfg.control_hz - sim_hz) > 1e-6:
            raise ValueError(f"sim_hz ({sim_hz}) must be a multiple of control_hz ({self.cfg.control_hz})")
        if abs(reference.fps - self.cfg.control_hz) > 1e-6:
            raise ValueError(f"reference fps {reference.fps} must equal control_hz {self.cfg.control_hz}")
        # Names were resolved to ids once in HumanoidSpec; here only static arrays.
        s = self.spec
        self._body = np.asarray(s.body_ids)
        self._hinge_q = np.asarray(s.hinge_qpos_adr).reshape(-1)
        self._hinge_d = np.asarray(s.hinge_dof_adr).reshape(-1)
        act = np.asarray(s.actuator_ids).reshape(-1)
        # ctrl[act[i]] drives hinge i; inverse map for power.
        self._act_of_hinge = act
        self._dof_of_act = np.zeros(s.model.nu, np.int32)
        self._dof_of_act[act] = self._hinge_d
        self._lead = jnp.asarray(hu.servo_lead_s(s), jnp.float32)  # kv / kp of each hinge's servo
        rng = np.asarray(s.hinge_range).reshape(-1, 2)
        self._lo, self._hi = jnp.asarray(rng[:, 0]), jnp.asarray(rng[:, 1])
        self._offsets = jnp.asarray(sk.scaled_offsets(s.shape), jnp.float32)
        self._obs_size = int(self._observe_dummy())
        self._c_step = None
        if self.cfg.physics == "mujoco_c":
            from mjxmocap.physics import cphysics

            self._c_step = cphysics.make_stepper(s.model, s.xml, self._substeps, int(self.cfg.c_threads),
                                                 contact_geoms=np.asarray(s.foot_geom_ids),
                                                 floor_geom=int(s.floor_geom))  # fmt: skip

    # -- Brax Env API ---------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return hu.NUM_HINGES

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return 1.0 / self.cfg.control_hz

    def reset(self, rng: jax.Array) -> brax_base.State:
        k_frame, k_init, k_noise, k_next = jax.random.split(rng, 4)
        ref = self.ref
        # Uniform over frames; frames too close to a clip's end move back so
        # that at least two transitions remain.
        if self._reset_cdf is not None:  # a frame by its weight x its clip's
            u = jax.random.uniform(k_frame, ())
            f = jnp.minimum(jnp.searchsorted(self._reset_cdf, u, side="right"), ref.num_frames - 1)
            c = ref.clip_of_frame[f]
        elif self._reset_logits is None:
            f = jax.random.randint(k_frame, (), 0, ref.num_frames)
            c = ref.clip_of_frame[f]
        else:  # a clip by weight x length, then a frame of it
            k_clip, k_in = jax.random.split(k_frame)
            c = jax.random.categorical(k_clip, self._reset_logits)
            f = ref.clip_start[c] + jax.random.randint(k_in, (), 0, ref.clip_len[c])
        start, length = ref.clip_start[c], ref.clip_len[c]
        f = start + jnp.minimum(f - start, length - 3)
        qpos = ref.qpos[f].at[self._hinge_q].add(
            self.cfg.init_hinge_noise * jax.random.normal(k_init, (self._hinge_q.shape[0],))
        )
        data = self.data_at(qpos, ref.qvel[f])
        info = {
            "frame": f.astype(jnp.int32),
            "clip": c.astype(jnp.int32),
            "noise_key": k_noise,
            "noise_params": noise_lib.episode_params(self.cfg.noise, k_noise),
            "rng": k_next,
        }
        obs = self._observe(data, info)
        zero = jnp.zeros((), jnp.float32)
        metrics = {k: zero for k in METRIC_KEYS}
        return brax_base.State(data, obs, zero, zero, metrics, info)

    def step(self, state: brax_base.State, action: jax.Array) -> brax_base.State:
        info = state.info
        f = info["frame"]
        c = info["clip"]
        end = self.ref.clip_start[c] + self.ref.clip_len[c] - 1
        f_next = jnp.minimum(f + 1, end)
        target_q = self._noisy_qpos(info, f_next)
        action = jnp.clip(action, -1.0, 1.0)
        base = target_q[self._hinge_q]
        if self.cfg.velocity_feedforward:  # static: fixed when the env is built
            # the velocity of the reference the servos follow, noise and all (in a capture that is the
            # kinematic estimate's own): its central difference at f_next, one-sided at a clip's end
            f_after = jnp.minimum(f_next + 1, end)
            dq = self._noisy_qpos(info, f_after)[self._hinge_q] - self._noisy_qpos(info, f)[self._hinge_q]
            qdot = dq * self.ref.fps / jnp.maximum(f_after - f, 1)
            base = base + self.cfg.velocity_feedforward * self._lead * qdot
        target = jnp.clip(base + self.cfg.action_scale * action, self._lo, self._hi)
        ctrl = jnp.zeros(self.spec.model.nu).at[self._act_of_hinge].set(target)
        d0 = state.pipeline_state
        d = self._simulate(d0, ctrl)

        r = self.ref
        power = jnp.sum(jnp.abs(d.actuator_force * d.qvel[self._dof_of_act]))
        reward, terms, dist = tracking_reward(
            self.cfg.reward, self.cfg.control_hz, d0.xpos[self._body], d0.xmat[self._body], d.xpos[self._body],
            d.xmat[self._body], r.body_pos[f_next], r.body_rot[f_next], r.body_vel[f], r.body_angvel[f], power,
        )  # fmt: skip
        feet = self._body[sk.FOOT_JOINTS]
        pen, foot_terms = foot_penalty(
            self.cfg.reward, d0.xpos[feet], d.xpos[feet], r.body_pos[f][sk.FOOT_JOINTS],
            r.body_pos[f_next][sk.FOOT_JOINTS], sole_lowest(self.spec, d.xpos, d.xmat),
        )  # fmt: skip
        reward = reward - pen
        bad = jnp.logical_not(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)))
        fell = jnp.max(dist) > self.cfg.termination_distance
        done = (bad | fell | (f_next >= end)).astype(jnp.float32)
        # A NaN state must not poison the batch: keep the old one, score 0.
        d = jax.tree.map(lambda a, b: jnp.where(bad, a, b), d0, d)
        reward = jnp.where(bad, 0.0, reward).astype(jnp.float32)
        info = {**info, "frame": f_next.astype(jnp.int32)}
        obs = self._observe(d, info)
        metrics = {**terms, **foot_terms, "power": power, "mean_err": jnp.mean(dist), "max_err": jnp.max(dist)}
        metrics = {**state.metrics, **{k: jnp.where(bad, 0.0, v).astype(jnp.float32) for k, v in metrics.items()}}
        return state.replace(pipeline_state=d, obs=obs, reward=reward, done=done, metrics=metrics, info=info)

    def _simulate(self, d0, ctrl):
        """``substeps`` physics steps at constant ctrl (MJX, or MuJoCo C via cphysics)."""
        if self._c_step is None:
            d = d0.replace(ctrl=ctrl)
            return jax.lax.fori_loop(0, self._substeps, lambda _, x: mjx.step(self._mx, x), d)
        qpos, qvel, force, touching = self._c_step(d0.qpos, d0.qvel, ctrl)
        return self.data_at(qpos, qvel).replace(ctrl=ctrl, actuator_force=force, touching=touching)

    def data_at(self, qpos: jax.Array, qvel: jax.Array) -> mjx.Data:
        """A fresh state at (qpos, qvel) with the body poses the observation reads.

        Not ``mjx.forward``: the next ``mjx.step`` recomputes everything from
        qpos / qvel, so only xpos / xmat of the tracked bodies are needed
        before it, and the skeleton's FK gives them (equal to MuJoCo's,
        test_humanoid / test_physics_env). Measured on the 2-core CPU, 16
        envs, the training step (env step + auto-reset, which builds a reset
        state for every env on every step): compile 110 s with
        ``mjx.forward``, 99 s with ``mjx.kinematics``, 75 s with this; run
        174 / 139 / 128 ms (python -m experiments.bench_env_compile,
        experiments/results/reset_compile_cpu.json).
        """
        pos, rmat = self._ref_bodies(qpos)
        if self.cfg.physics == "mujoco_c":  # a slim state: what step and the observation read
            from mjxmocap.physics import cphysics

            nb, nu = self.spec.model.nbody, self.spec.model.nu
            return cphysics.CState(qpos=qpos, qvel=qvel, xpos=jnp.zeros((nb, 3)).at[self._body].set(pos),
                                   xmat=jnp.zeros((nb, 3, 3)).at[self._body].set(rmat),
                                   actuator_force=jnp.zeros(nu), ctrl=jnp.zeros(nu),
                                   touching=jnp.zeros(len(self.spec.foot_geom_ids), bool))  # fmt: skip
        d = mjx.make_data(self._mx)
        return d.replace(qpos=qpos, qvel=qvel, xpos=d.xpos.at[self._body].set(pos),
                         xmat=d.xmat.at[self._body].set(rmat))  # fmt: skip

    # -- internals --------------------------------------------------------------
    def _noisy_qpos(self, info, frame):
        in_clip = frame - self.ref.clip_start[info["clip"]]
        return noise_lib.corrupt_qpos(self.cfg.noise, info["noise_key"], info["noise_params"], self.ref.qpos[frame],
                                      in_clip, self._hinge_q, self.ref.fps)  # fmt: skip

    def _ref_bodies(self, qpos):
        rm, root = hu.pose_from_qpos(self.spec, qpos)
        return kin.forward_kinematics(rm, root, self._offsets)

    def _observe(self, d, info) -> jax.Array:
        pos = d.xpos[self._body]
        rmat = d.xmat[self._body]
        root = pos[0]
        hinv = _heading_inv(rmat[0])
        local = lambda v: v @ hinv.T  # noqa: E731
        parts = [
            root[2:3],
            local(pos - root).reshape(-1),
            rot.matrix_to_rot6d(hinv @ rmat).reshape(-1),
            local(d.qvel[0:3]),
            d.qvel[3:6],
            d.qvel[self._hinge_d] * 0.1,
            d.qpos[self._hinge_q],
        ]
        c = info["clip"]
        end = self.ref.clip_start[c] + self.ref.clip_len[c] - 1
        for k in lookahead_offsets(self.cfg):
            fk = jnp.minimum(info["frame"] + k, end)
            q = self._noisy_qpos(info, fk)
            rpos, rrot = self._ref_bodies(q)
            parts += [
                local(rpos - pos).reshape(-1),
                local(rpos - root).reshape(-1),
                rot.matrix_to_rot6d(jnp.einsum("bji,bjk->bik", rmat, rrot)).reshape(-1),
                q[self._hinge_q] - d.qpos[self._hinge_q],
                rpos[0, 2:3],
            ]
        return jnp.concatenate(parts).astype(jnp.float32)

    def _observe_dummy(self) -> int:
        # shapes only: make_data allocates every field forward fills (tracing mjx.forward
        # here cost ~15 s of Python per env on a CPU, for the same shapes)
        d = jax.eval_shape(lambda: mjx.make_data(self._mx))
        info = {"frame": jnp.zeros((), jnp.int32), "clip": jnp.zeros((), jnp.int32),
                "noise_key": jax.random.PRNGKey(0), "noise_params": noise_lib.clean_params()}  # fmt: skip
        out = jax.eval_shape(lambda dd: self._observe(dd, info), d)
        return out.shape[0]
