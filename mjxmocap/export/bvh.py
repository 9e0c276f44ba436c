"""BVH writer that Blender's importer reads at the right size, the right way up, at default settings.

Conventions of the file (chosen for Blender's ``bpy.ops.import_anim.bvh``,
whose defaults are ``axis_forward='-Z', axis_up='Y', global_scale=1.0,
rotate_mode='NATIVE', use_fps_scale=False, update_scene_fps=False``):

- Y up, the person facing +Z at rest, +X the person's left; in terms of our
  world (x forward, y left, z up): ``(X, Y, Z)_bvh = (y, z, x)_ours``, i.e.
  ``v_ours = W v_bvh`` with ``W = source.W_YUP_FACING_Z``. Blender's default
  axis conversion maps BVH -Z to Blender +Y and BVH +Y to Blender +Z, so the
  person stands along Blender +Z, faces Blender -Y (towards the front view)
  and has their left at Blender +X: Blender's own character convention.
- Metres: Blender's unit is the metre and ``global_scale`` defaults to 1, so a
  1.70 m person is 1.70 m tall after a default import (the head's End Site is
  the top of the head). Many BVH files are in centimetres and come in 100x too
  big; this one does not.
- The root's OFFSET is zero and its position channels are the absolute pelvis
  position. Readers disagree on whether root positions add to the root OFFSET
  (Blender subtracts it: its pose location is ``position - OFFSET``); with a
  zero OFFSET both readings agree.
- Rotation channels per joint are intrinsic Euler angles in degrees, listed in
  the order they compose: ``Xrotation Zrotation Yrotation`` means
  ``R = Rx Rz Ry`` acting on column vectors (Blender reads the listed order the
  same way). Each joint's order is the hinge order of the MuJoCo humanoid
  (``humanoid.EULER_ORDER``) with its axes renamed to BVH's, which puts the
  axis of smallest range of motion in the middle slot, away from the +-90 deg
  singularity: legs and spine ``Xrotation Zrotation Yrotation`` (flexion
  first), shoulders / collars / wrists / hands ``Zrotation Xrotation
  Yrotation``, elbows ``Yrotation Zrotation Xrotation``. The root has
  ``Yrotation Zrotation Xrotation``: heading first, then sideways tilt (usually
  small), then forward pitch (larger when bending or lying down).
- End Sites close the five leaf chains: top of the head, finger tips
  (``l_hand`` landmark), toe tips (``l_toe`` landmark), so Blender draws
  leaf bones of the right length instead of zero-length stubs.

Blender maps one BVH frame to one scene frame and leaves the scene at its own
rate (24 fps by default): tick "Update Scene FPS" on import (or call the
operator with ``update_scene_fps=True``) to play at the video's speed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.body import humanoid
from mjxmocap.body import skeleton as sk
from mjxmocap.export import _checks
from mjxmocap.motion.source import W_YUP_FACING_Z

# v_ours = W v_bvh; our axis letter -> BVH axis letter.
W = W_YUP_FACING_Z
OURS_TO_BVH_AXIS = {"x": "Z", "y": "X", "z": "Y"}
ROOT_ORDER = "YZX"  # BVH axes: heading, tilt, pitch (see module doc)


def _bvh_order(joint: int) -> str:
    if joint == 0:
        return ROOT_ORDER
    name = sk.JOINT_NAMES[joint]
    left = "l_" + name[2:] if name.startswith("r_") else name
    return "".join(OURS_TO_BVH_AXIS[a] for a in humanoid.EULER_ORDER[left])


ROTATION_ORDERS: tuple[str, ...] = tuple(_bvh_order(j) for j in range(sk.NUM_JOINTS))


def end_sites(shape=sk.DEFAULT_SHAPE) -> dict[int, np.ndarray]:
    """End Site offsets {leaf joint: [3] metres, our axes} for the five leaves of the skeleton."""
    lo = sk.landmark_offsets(shape)
    head = sk.JOINT_ID["head"]
    head_top = sk.rest_head_top(shape) - sk.rest_positions(shape)[head, 2]
    out = {head: np.array([0.0, 0.0, head_top])}
    for side in ("l_", "r_"):
        out[sk.JOINT_ID[side + "hand"]] = lo[sk.LANDMARK_ID[side + "hand"]]
        out[sk.JOINT_ID[side + "foot"]] = lo[sk.LANDMARK_ID[side + "toe"]]
    return out


def to_bvh_frame(v: np.ndarray) -> np.ndarray:
    """Vectors [..., 3] from our axes to the file's (X left, Y up, Z forward)."""
    return np.asarray(v) @ W  # (W^T v) for row vectors


def _fmt(v) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def _hierarchy(shape) -> list[str]:
    offsets = to_bvh_frame(sk.scaled_offsets(shape))
    offsets[0] = 0.0  # see module doc: absolute root positions
    ends = {j: to_bvh_frame(o) for j, o in end_sites(shape).items()}
    children = {j: sk.children(j) for j in range(sk.NUM_JOINTS)}
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'} {sk.JOINT_NAMES[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {_fmt(offsets[j])}")
        rot = " ".join(f"{a}rotation" for a in ROTATION_ORDERS[j])
        chans = f"6 Xposition Yposition Zposition {rot}" if j == 0 else f"3 {rot}"
        lines.append(f"{pad}  CHANNELS {chans}")
        for c in children[j]:
            emit(c, depth + 1)
        if j in ends:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_fmt(ends[j])}", f"{pad}  }}"])
        lines.append(pad + "}")

    emit(0, 0)
    return lines


def _channel_joint_order() -> list[int]:
    """Joints in the depth-first order their channels appear in each motion row."""
    order: list[int] = []

    def walk(j: int) -> None:
        order.append(j)
        for c in sk.children(j):
            walk(c)

    walk(0)
    return order


def motion_rows(rotmats: np.ndarray, root_trans: np.ndarray) -> np.ndarray:
    """Motion data [T, 6 + 3 * 23]: root position (m) then Euler angles (deg) per joint, file order."""
    t = rotmats.shape[0]
    r_bvh = W.T @ rotmats @ W  # same rotation, expressed in the file's axes
    cols = [to_bvh_frame(root_trans)]
    for j in _channel_joint_order():
        order = ROTATION_ORDERS[j]
        cols.append(Rotation.from_matrix(r_bvh[:, j]).as_euler(order, degrees=True).reshape(t, 3))
    return np.concatenate(cols, axis=1)


def write_bvh(path, rotmats, root_trans, shape, fps: float) -> Path:
    """Write the motion as BVH (conventions in the module docstring); returns the path.

    Args:
      rotmats: [T, 24, 3, 3] local rotations (joint 0 global), our body frame.
      root_trans: [T, 3] pelvis positions, world (z up), metres.
      shape: [5] skeleton shape; bone offsets are ``skeleton.scaled_offsets(shape)``.
      fps: frames per second (written as ``Frame Time: 1 / fps``).
    """
    rotmats = _checks.rotation_frames("rotmats", rotmats)
    root_trans = _checks.frames_array("root_trans", root_trans, (3,), rotmats.shape[0])
    shape = sk.validate_shape(shape)
    fps = _checks.positive_fps(fps)
    rows = motion_rows(rotmats, root_trans)
    lines = _hierarchy(shape)
    lines += ["MOTION", f"Frames: {rows.shape[0]}", f"Frame Time: {1.0 / fps:.8f}"]
    lines += [_fmt(r) for r in rows]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path
