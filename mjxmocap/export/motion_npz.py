"""The captured motion as one plain ``.npz`` (no pickle), with AMASS / SMPL keys where they apply.

Keys (T frames at the video's rate, world frame z up, metres, radians):

AMASS / SMPL-compatible
  ``poses``            [T, 72] axis-angle per joint in SMPL's joint order (= ours)
                       and SMPL's body-frame convention (x left, y up, z forward;
                       see :mod:`mjxmocap.motion.formats.amass`); joint 0 is the
                       global root orientation in the (z-up) world.
  ``trans``            [T, 3] SMPL's translation: a SMPL body model with betas = 0
                       puts its pelvis at ``trans + J0`` with J0 the neutral
                       template's pelvis (``amass.PELVIS_REST_SMPL``; SMPL turns
                       the root about J0, so J0 is *not* rotated). Our pelvis
                       itself is ``root_trans``.
  ``mocap_framerate``  scalar, frames per second (= ``fps``).
  There is deliberately no ``betas`` and no ``gender``: the capture fits our own
  5-parameter skeleton, not SMPL's PCA shape space. Our shape vector is stored
  under ``shape`` (names in ``shape_names``); SMPL tools that need betas should be
  given zeros, knowing that bone lengths then differ from ``joints``.

mjxmocap
  ``root_trans`` [T, 3] pelvis position; ``rotmats`` [T, 24, 3, 3] local joint
  rotations (joint 0 global), our body frame (x forward, y left, z up);
  ``joints`` [T, 24, 3] world joint positions; ``joint_names`` [24];
  ``parents`` [24]; ``shape`` [5]; ``shape_names`` [5]; ``success`` [T] bool
  (physics tracking held); ``observed`` [T] bool (the person was seen: False on
  the frames between the capture's segments, where the output holds the last
  pose; absent from files before 2026-12-19, read as all True); ``eased`` [T]
  bool (the frame was eased across a reset jump, ``capture.ease``, so it is not
  simulated; absent from files before 2026-12-21, read as all False);
  ``foot_locked`` [T, 2] bool (left, right foot held still by ``capture.footlock``,
  kinematic there; absent from files before 2026-12-22, read as all False);
  ``contacts`` [T, 2] bool (left, right foot on the floor), ``contact_names``
  [2]; ``fps``; ``up_axis`` = 'z'; ``units`` = 'm'; ``format_version``.

Strings are stored as fixed-width unicode arrays, so ``np.load(path,
allow_pickle=False)`` reads every key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.body import skeleton as sk
from mjxmocap.export import _checks
from mjxmocap.motion.formats.amass import B_SMPL_TO_OURS, PELVIS_REST_SMPL

FORMAT_VERSION = 1
CONTACT_NAMES = ("l_foot", "r_foot")
_REQUIRED = (
    "poses", "trans", "mocap_framerate", "root_trans", "rotmats", "joints", "joint_names", "parents", "shape",
    "shape_names", "success", "contacts", "contact_names", "fps", "up_axis", "units", "format_version",
)  # fmt: skip


def smpl_poses_from_rotmats(rotmats: np.ndarray) -> np.ndarray:
    """Our local rotations [T, 24, 3, 3] -> SMPL ``poses`` [T, 72] (axis-angle, SMPL body frame).

    Inverse of :func:`mjxmocap.motion.formats.amass.smpl_to_local_rotmats`:
    with B (v_ours = B v_smpl), L_smpl = B^T L_ours B for joints 1..23 and
    R_smpl = R_ours B for the root.
    """
    r = np.asarray(rotmats, np.float64)
    b = B_SMPL_TO_OURS
    smpl = np.empty_like(r)
    smpl[:, 0] = r[:, 0] @ b
    smpl[:, 1:] = b.T @ r[:, 1:] @ b
    t = r.shape[0]
    return Rotation.from_matrix(smpl.reshape(-1, 3, 3)).as_rotvec().reshape(t, 3 * sk.NUM_JOINTS)


def smpl_trans_from_pelvis(root_trans: np.ndarray) -> np.ndarray:
    """SMPL ``trans`` [T, 3] that puts a betas = 0 SMPL pelvis on our pelvis ``root_trans`` [T, 3]."""
    return np.asarray(root_trans, np.float64) - PELVIS_REST_SMPL


def write_motion_npz(
    path,
    rotmats,
    root_trans,
    joints,
    shape,
    fps: float,
    *,
    success,
    contacts,
    observed=None,
    eased=None,
    foot_locked=None,
) -> Path:
    """Write the motion npz described in the module docstring; returns the path.

    Args:
      rotmats: [T, 24, 3, 3] local rotations (joint 0 global).
      root_trans: [T, 3] pelvis positions, world, metres.
      joints: [T, 24, 3] world joint positions (the physics result).
      shape: [5] skeleton shape vector (``skeleton.SHAPE_NAMES``).
      fps: the video's frame rate.
      success: [T] bool, physics tracking held on that frame.
      contacts: [T, 2] bool, (left, right) foot in contact.
      observed: [T] bool, the person was seen (default: every frame).
      eased: [T] bool, the frame was eased across a reset jump (``capture.ease``), not
        simulated (default: none).
      foot_locked: [T, 2] bool, (left, right) foot held still by ``capture.footlock``
        (default: none).
    """
    rotmats = _checks.rotation_frames("rotmats", rotmats)
    t = rotmats.shape[0]
    root_trans = _checks.frames_array("root_trans", root_trans, (3,), t)
    joints = _checks.frames_array("joints", joints, (sk.NUM_JOINTS, 3), t)
    shape = sk.validate_shape(shape)
    fps = _checks.positive_fps(fps)
    success = _checks.bool_frames("success", success, (), t)
    contacts = _checks.bool_frames("contacts", contacts, (2,), t)
    observed = np.ones(t, bool) if observed is None else _checks.bool_frames("observed", observed, (), t)
    eased = np.zeros(t, bool) if eased is None else _checks.bool_frames("eased", eased, (), t)
    foot_locked = (np.zeros((t, 2), bool) if foot_locked is None
                   else _checks.bool_frames("foot_locked", foot_locked, (2,), t))  # fmt: skip
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:  # a file object: np.savez would append '.npz' to a str path without one
        np.savez_compressed(
            fh,
            poses=smpl_poses_from_rotmats(rotmats),
            trans=smpl_trans_from_pelvis(root_trans),
            mocap_framerate=np.float64(fps),
            root_trans=root_trans,
            rotmats=rotmats,
            joints=joints,
            joint_names=np.array(sk.JOINT_NAMES),
            parents=sk.PARENTS.copy(),
            shape=shape,
            shape_names=np.array(sk.SHAPE_NAMES),
            success=success,
            observed=observed,
            eased=eased,
            foot_locked=foot_locked,
            contacts=contacts,
            contact_names=np.array(CONTACT_NAMES),
            fps=np.float64(fps),
            up_axis=np.array("z"),
            units=np.array("m"),
            format_version=np.int64(FORMAT_VERSION),
        )
    return path


def read_motion_npz(path) -> dict:
    """Read a file of :func:`write_motion_npz` (``allow_pickle=False``).

    Returns a dict of the keys above: arrays as numpy arrays, ``fps`` and
    ``mocap_framerate`` as float, ``format_version`` as int, ``up_axis`` /
    ``units`` as str, ``joint_names`` / ``shape_names`` / ``contact_names`` as
    tuples of str. Raises ValueError for a file that is not one.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except ValueError as e:  # object arrays are refused, never unpickled
        raise ValueError(f"{path}: not a plain npz ({e})") from None
    missing = [k for k in _REQUIRED if k not in out]
    if missing:
        raise ValueError(f"{path}: not an mjxmocap motion npz, missing keys {missing}")
    version = int(out["format_version"])
    if version > FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {version} is newer than this reader ({FORMAT_VERSION})")
    for k in ("fps", "mocap_framerate"):
        out[k] = float(out[k])
    out["format_version"] = version
    for k in ("up_axis", "units"):
        out[k] = str(out[k])
    for k in ("joint_names", "shape_names", "contact_names"):
        out[k] = tuple(str(s) for s in out[k])
    t = out["rotmats"].shape[0]
    out.setdefault("observed", np.ones(t, bool))  # files before 2026-12-19
    out.setdefault("eased", np.zeros(t, bool))  # files before 2026-12-21
    out.setdefault("foot_locked", np.zeros((t, 2), bool))  # files before 2026-12-22
    for k, tail in (("poses", (72,)), ("trans", (3,)), ("root_trans", (3,)), ("joints", (sk.NUM_JOINTS, 3)),
                    ("success", ()), ("observed", ()), ("eased", ()), ("foot_locked", (2,)),
                    ("contacts", (2,))):  # fmt: skip
        if out[k].shape != (t, *tail):
            raise ValueError(f"{path}: {k} has shape {out[k].shape}, expected {(t, *tail)}")
    return out
