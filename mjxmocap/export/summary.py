"""Physical-plausibility numbers of a capture and their JSON file.

Feet are read from joint centres, which sit above the sole (ankle ~8 cm, toe
joint ~3 cm for the average adult). Each foot joint's *sole clearance* is its
height above the floor minus its height above the floor in the rest pose
(``skeleton.rest_positions(shape)``, feet flat): 0 when that part of a flat
foot touches the floor, negative when it is under it. A foot's clearance is
the lower of its ankle's and its toe joint's, so a heel strike and a push-off
on the toes both read ~0 on contact.

Metrics of :func:`motion_quality` (lengths in mm):

- ``penetration_mean_mm`` / ``penetration_max_mm`` / ``penetration_share``:
  per frame, depth = max(0, -lowest sole clearance of both feet);
  mean over all frames (0 where nothing penetrates, as PhysDiff), max, and
  share of frames deeper than 5 mm (``eval.metrics.ground_penetration``).
- ``foot_sliding_mm``: mean horizontal displacement per frame of the foot
  joints (ankle and toe) of a foot that is in contact in both frames of the
  pair, pooled over both feet (``eval.metrics.foot_sliding`` with each foot's
  contact as the mask). ``foot_sliding_left_mm`` / ``_right_mm`` per foot.
  ``foot_sliding_tracked_mm`` (when ``success`` is given): the same over the
  pairs whose two frames were both tracked, leaving out the jumps where the
  humanoid was re-initialised on the kinematic motion.
- ``floating_mm``: mean lowest sole clearance (of both feet, clipped at 0) on
  frames where at least one foot is labelled in contact: should be ~0; large
  values mean the body hovers while the capture says it stands
  (``eval.metrics.floating``).
- ``airborne_height_mm``: the same height on frames where no foot is in
  contact (jumps, or contacts the capture missed); ``airborne_share`` is the
  share of such frames.
- ``contact_share_left`` / ``contact_share_right``; ``jitter_m_s3`` (mean norm
  of the third difference x fps^3, ``eval.metrics.jitter``); ``success_share``
  when ``success`` is given; ``frames``, ``fps``, ``duration_s``.
- With ``observed`` (the frames inside the capture's segments, where the person
  was seen), every metric counts observed frames only and ``observed_share``
  says how many; shares are of the observed frames.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxmocap.body import skeleton as sk
from mjxmocap.eval import metrics
from mjxmocap.export import _checks
from mjxmocap.jsonio import dump_json

# Foot joints per side, in the order of skeleton.FOOT_JOINTS (l_ankle, r_ankle, l_foot, r_foot).
LEFT_FOOT = (sk.JOINT_ID["l_ankle"], sk.JOINT_ID["l_foot"])
RIGHT_FOOT = (sk.JOINT_ID["r_ankle"], sk.JOINT_ID["r_foot"])


def sole_heights(shape=sk.DEFAULT_SHAPE) -> np.ndarray:
    """Rest height above the floor [24] of every joint (feet flat on z = 0)."""
    return sk.rest_positions(shape)[:, 2]


def sole_clearance(joints: np.ndarray, floor_z: float = 0.0, shape=sk.DEFAULT_SHAPE) -> np.ndarray:
    """Sole clearance [T, 2] (m) of the left and right foot (see module doc)."""
    c = joints[..., 2] - floor_z - sole_heights(shape)
    return np.stack([c[:, list(LEFT_FOOT)].min(-1), c[:, list(RIGHT_FOOT)].min(-1)], -1)


def motion_quality(joints, fps: float, contacts, floor_z: float = 0.0, *, shape=None, success=None,
                   observed=None) -> dict:  # fmt: skip
    """Plausibility metrics of world joints [T, 24, 3] with foot contacts [T, 2] (see module doc).

    ``shape`` (default the average adult) sets the rest sole heights;
    ``success`` [T] bool adds ``success_share``. ``observed`` [T] bool: only these
    frames count (a frame pair or a jitter stretch only if all its frames are
    observed); the frames between a capture's segments, where the person was not
    seen and the output holds a pose, are left out. It adds ``observed_share``.
    """
    joints = _checks.frames_array("joints", joints, (sk.NUM_JOINTS, 3))
    t = joints.shape[0]
    if t < 2:
        raise ValueError(f"motion_quality needs at least 2 frames, got {t}")
    fps = _checks.positive_fps(fps)
    contacts = _checks.bool_frames("contacts", contacts, (2,), t)
    shape = sk.DEFAULT_SHAPE if shape is None else sk.validate_shape(shape)
    floor_z = float(floor_z)

    # Foot joints lowered by their rest heights: their z is the sole clearance above floor_z.
    feet = np.array(LEFT_FOOT + RIGHT_FOOT)
    soles = joints[:, feet].copy()
    soles[..., 2] -= sole_heights(shape)[feet]

    if success is not None:
        success = _checks.bool_frames("success", success, (), t)
    obs = np.ones(t, bool) if observed is None else _checks.bool_frames("observed", observed, (), t)
    if not obs.any():
        raise ValueError("motion_quality needs at least one observed frame")
    pen_mean, pen_max, pen_share = metrics.ground_penetration(soles, obs, foot_joints=None, ground_z=floor_z)
    contacts = contacts & obs[:, None]

    def sliding(mask_of_foot):
        """Pooled sliding (mm) and per foot, each foot's frames masked by mask_of_foot(col)."""
        total, pairs, per = 0.0, 0, []
        for foot, col in ((LEFT_FOOT, 0), (RIGHT_FOOT, 1)):
            m = mask_of_foot(col)
            # contact_threshold = inf: every pair counts as planted; the mask selects the frames.
            s = float(metrics.foot_sliding(joints, joints, m, foot_joints=foot, contact_threshold=np.inf))
            n = int(np.sum(m[1:] & m[:-1]))
            per.append(s)
            total, pairs = total + s * n, pairs + n
        return (total / pairs if pairs else 0.0), per

    slide, (slide_l, slide_r) = sliding(lambda col: contacts[:, col])
    per_foot = {"foot_sliding_left_mm": slide_l, "foot_sliding_right_mm": slide_r}
    if success is not None:
        per_foot["foot_sliding_tracked_mm"] = sliding(lambda col: contacts[:, col] & success)[0]

    any_contact = contacts.any(-1)
    airborne = ~any_contact & obs
    out = {
        "frames": t,
        "fps": fps,
        "duration_s": t / fps,
        "observed_share": float(np.mean(obs)),
        "floor_z_m": floor_z,
        "penetration_mean_mm": float(pen_mean),
        "penetration_max_mm": float(pen_max),
        "penetration_share": float(pen_share),
        "foot_sliding_mm": slide,
        **per_foot,
        "floating_mm": float(metrics.floating(soles, any_contact, ground_z=floor_z)),
        "airborne_height_mm": float(metrics.floating(soles, airborne, ground_z=floor_z)),
        "airborne_share": float(airborne.sum() / obs.sum()),
        "contact_share_left": float(contacts[:, 0].sum() / obs.sum()),
        "contact_share_right": float(contacts[:, 1].sum() / obs.sum()),
        "jitter_m_s3": float(metrics.jitter(joints, fps, mask=obs)) if t >= 4 else 0.0,
    }
    if success is not None:
        out["success_share"] = float((success & obs).sum() / obs.sum())
    return out


def write_summary(path, summary: dict) -> Path:
    """Write ``summary`` as indented JSON (numpy types converted, NaN / inf as null); returns the path."""
    return dump_json(path, summary)
