"""The optional clean-up after the capture, shared by ``mjxmocap.infer`` and ``mjxmocap.evaluate``.

Two steps, both off by default and both kinematic (the frames they change
are no longer simulated, and say so):

- ``make_ease_stage``: eases each reset jump out (``capture.ease``,
  ``config.ease_frames`` / ``ease_side``);
- ``make_lock_stage``: holds planted feet still (``capture.footlock``,
  ``config.foot_lock`` / ``foot_lock_blend``), after the easing.

Each factory compiles its programs once and returns a function over one
clip's output (numpy in, numpy out; the input dict is not changed):

    ease = make_ease_stage(spec, frames=4, side="before")
    out, eased, n_jumps = ease(out, observed)
    lock = make_lock_stage(spec, blend=3)
    out, locked, left_mm = lock(out, observed)
    ease, lock = make_stages(spec, cfg)  # the ones cfg turns on (else None), sharing one FK program

``out`` holds the capture's stitched per-frame arrays: ``qpos`` [T, nq],
``joints`` [T, 24, 3], ``success`` [T], ``contacts`` [T, 2] and optionally
``sole_height`` [T, 2]; the changed frames get their joints and soles from
the new ``qpos`` (the skeleton's FK), the others keep the simulator's.
``observed`` [T]: the person was seen (the capture holds the last pose
elsewhere). The foot lock runs on clips padded to a multiple of 64 frames,
so that clips of many lengths share a few programs (same output).
"""

from __future__ import annotations

import jax
import numpy as np

from mjxmocap.body import humanoid as hu
from mjxmocap.capture import ease as E
from mjxmocap.capture import footlock as FL


def _refresh(out: dict, q: np.ndarray, changed: np.ndarray, bodies) -> dict:
    """``out`` with ``qpos`` = q and, on the changed frames, joints and soles from q's FK."""
    j, sole = (np.asarray(a) for a in bodies(q))
    new = dict(out, qpos=np.asarray(q))
    new["joints"] = np.where(changed[:, None, None], j, out["joints"])
    if "sole_height" in out:
        new["sole_height"] = np.where(changed[:, None], sole, out["sole_height"])
    return new


def _jumps(out: dict, observed) -> np.ndarray:
    return E.reset_jumps(np.asarray(out["success"]).astype(bool), observed)


def make_ease_stage(spec: hu.HumanoidSpec, frames: int, side: str = "before", bodies=None):
    """``ease(out, observed) -> (out, eased [T] bool, n_jumps)``: reset jumps eased over ``frames`` frames.

    ``bodies``: a jitted ``ease.make_bodies(spec)`` to share with another stage (else its own)."""
    if frames < 0:
        raise ValueError(f"ease frames must be >= 0, got {frames}")
    ease_fn = jax.jit(E.make_ease(spec, int(frames), str(side)))
    bodies = bodies or jax.jit(E.make_bodies(spec))

    def ease(out: dict, observed):
        observed = np.asarray(observed, bool)
        jumps = _jumps(out, observed)
        q, eased = ease_fn(np.asarray(out["qpos"], np.float32), jumps, observed)
        eased = np.asarray(eased)
        return _refresh(out, np.asarray(q), eased, bodies), eased, int(jumps.sum())

    return ease


def make_lock_stage(spec: hu.HumanoidSpec, blend: int = 3, bodies=None):
    """``lock(out, observed) -> (out, locked [T, 2] bool, left_mm)``: planted feet held still.

    ``left_mm``: {"mean_mm", "max_mm"} over the locked frames, how far the legs
    left a point from where it was asked to be (0 where nothing was locked).
    ``bodies``: as for :func:`make_ease_stage`.
    """
    if blend < 0:
        raise ValueError(f"foot-lock blend must be >= 0 frames, got {blend}")
    lock_fn = jax.jit(FL.make_foot_lock(spec, int(blend)))
    bodies = bodies or jax.jit(E.make_bodies(spec))

    def lock(out: dict, observed):
        observed = np.asarray(observed, bool)
        qpos = np.asarray(out["qpos"], np.float32)
        q, locked, residual = FL.lock_padded(lock_fn, qpos, np.asarray(out["contacts"]).astype(bool), observed,
                                             _jumps(out, observed))  # fmt: skip
        changed = np.any(q != qpos, -1)  # locked, or holding a locked frame's pose
        left = np.asarray(residual)[locked.any(-1)]
        left_mm = {"mean_mm": float(1000 * left.mean()) if left.size else 0.0,
                   "max_mm": float(1000 * left.max()) if left.size else 0.0}  # fmt: skip
        return _refresh(out, q, changed, bodies), np.asarray(locked), left_mm

    return lock


def make_stages(spec: hu.HumanoidSpec, cfg):
    """(ease or None, lock or None): the stages a capture config turns on (``ease_frames`` > 0,
    ``ease_side``; ``foot_lock``, ``foot_lock_blend``), sharing one compiled FK (1.9 s each on the 2-core CPU)."""
    bodies = jax.jit(E.make_bodies(spec))
    ease = make_ease_stage(spec, int(cfg.ease_frames), str(cfg.ease_side), bodies) if int(cfg.ease_frames) > 0 else None
    lock = make_lock_stage(spec, int(cfg.foot_lock_blend), bodies) if bool(cfg.foot_lock) else None
    return ease, lock
