"""BVH loader (standard Biovision hierarchy + motion).

Each JOINT has an OFFSET from its parent and CHANNELS; rotation channels
compose intrinsically in the listed order (``Zrotation Yrotation Xrotation``
-> R = Rz @ Ry @ Rx) and act on the children's offsets. ``End Site`` blocks
become joints named ``<parent>_end`` with no channels.

Units: the CMU BVH copies in /work/shared/mocap/cmu_bvh are *not* in metres
despite their SOURCE.md (femur ~7.3, hip height ~17): they are in CMU's ASF
units (value / 0.45 inches). ``units="auto"`` picks metres, centimetres or
CMU units from the rest leg length; pass a float scale to override.
The world is taken as y-up with the subject facing +z at rest (true of the
CMU conversions), converted to ours (z-up, facing +x).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.motion.source import (
    CMU_UNIT_M,
    W_YUP_FACING_Z,
    SourceMotion,
    change_axes,
    forward_kinematics_np,
    rest_from_offsets,
)

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


def parse_bvh(path) -> dict:
    """Parse a BVH file: names, parents, offsets [J,3], channels per joint, frame_time, motion [T, C]."""
    path = Path(path)
    try:
        tokens_lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file") from None
    it = iter(enumerate(tokens_lines, 1))
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[list[str]] = []
    stack: list[int] = []
    pending: tuple[str, int] | None = None
    motion_start = None
    seen_header = False

    def fail(lineno, msg):
        raise ValueError(f"{path}:{lineno}: {msg}")

    for lineno, raw in it:
        parts = raw.split()
        if not parts:
            continue
        key = parts[0]
        if key == "HIERARCHY":
            seen_header = True
        elif key in ("ROOT", "JOINT"):
            if len(parts) < 2:
                fail(lineno, f"{key} without a name")
            if (key == "ROOT") != (not stack and not names):
                fail(lineno, "ROOT must come first and only once")
            pending = (parts[1], stack[-1] if stack else -1)
        elif key == "End":
            if not stack:
                fail(lineno, "End Site outside a joint")
            pending = (names[stack[-1]] + "_end", stack[-1])
        elif key == "{":
            if pending is None:
                fail(lineno, "unexpected '{'")
            names.append(pending[0])
            parents.append(pending[1])
            offsets.append(np.zeros(3))
            channels.append([])
            stack.append(len(names) - 1)
            pending = None
        elif key == "}":
            if not stack:
                fail(lineno, "unbalanced '}'")
            stack.pop()
        elif key == "OFFSET":
            try:
                offsets[stack[-1]] = np.array([float(v) for v in parts[1:4]])
            except (ValueError, IndexError):
                fail(lineno, f"malformed OFFSET {raw.strip()!r}")
        elif key == "CHANNELS":
            try:
                n = int(parts[1])
            except (ValueError, IndexError):
                fail(lineno, "malformed CHANNELS")
            chans = parts[2 : 2 + n]
            if len(chans) != n or any(c not in _CHANNELS for c in chans):
                fail(lineno, f"bad channel list {chans}")
            channels[stack[-1]] = chans
        elif key == "MOTION":
            if stack:
                fail(lineno, "MOTION before the hierarchy is closed")
            motion_start = lineno
            break
    if not seen_header or not names:
        raise ValueError(f"{path}: no HIERARCHY / ROOT found (not a BVH file?)")
    if motion_start is None:
        raise ValueError(f"{path}: no MOTION section")
    num_frames = frame_time = None
    rows = []
    for lineno, raw in it:
        s = raw.strip()
        if not s:
            continue
        if s.startswith("Frames:"):
            num_frames = int(s.split()[1])
        elif s.startswith("Frame Time:"):
            frame_time = float(s.split()[2])
        else:
            try:
                rows.append(np.array(s.split(), dtype=np.float64))
            except ValueError:
                fail(lineno, "non-numeric motion data")
    n_ch = sum(len(c) for c in channels)
    if num_frames is None or frame_time is None or frame_time <= 0:
        raise ValueError(f"{path}: missing or bad 'Frames:' / 'Frame Time:'")
    if len(rows) != num_frames:
        raise ValueError(f"{path}: header says {num_frames} frames, found {len(rows)}")
    if any(r.size != n_ch for r in rows):
        raise ValueError(f"{path}: motion rows must have {n_ch} values (sum of CHANNELS)")
    return {
        "names": names,
        "parents": np.array(parents, np.int32),
        "offsets": np.array(offsets),
        "channels": channels,
        "frame_time": frame_time,
        "motion": np.stack(rows) if rows else np.zeros((0, n_ch)),
    }


def _leg_length(rest: np.ndarray) -> float:
    """Height span of the rest skeleton below the root (units of the file)."""
    return float(rest[:, 1].max() - rest[:, 1].min())


def infer_scale(offsets: np.ndarray, parents: np.ndarray) -> float:
    """Metres per file unit from the rest skeleton's height (~1.5-1.9 m for an adult)."""
    span = _leg_length(rest_from_offsets(offsets, parents))
    for scale in (1.0, 0.01, CMU_UNIT_M, 0.0254):
        if 1.2 < span * scale < 2.2:
            return scale
    raise ValueError(f"cannot infer BVH units: rest skeleton spans {span:.3g} units; pass units=<metres per unit>")


def _fps(frame_time: float) -> float:
    """1 / frame_time, snapped to an integer rate when files round it (.0083333 -> 120)."""
    fps = 1.0 / frame_time
    return float(round(fps)) if abs(fps - round(fps)) < 0.01 else fps


def load_bvh(path, units="auto", name: str | None = None) -> SourceMotion:
    path = Path(path)
    d = parse_bvh(path)
    if len(d["motion"]) < 2:
        raise ValueError(f"{path}: fewer than 2 frames")
    scale = infer_scale(d["offsets"], d["parents"]) if units == "auto" else float(units)
    t, j = len(d["motion"]), len(d["names"])
    local = np.tile(np.eye(3), (t, j, 1, 1))
    root_pos = np.zeros((t, 3))
    col = 0
    for i, chans in enumerate(d["channels"]):
        vals = d["motion"][:, col : col + len(chans)]
        col += len(chans)
        rot_k = [k for k, c in enumerate(chans) if c.endswith("rotation")]
        for k, c in enumerate(chans):
            if c.endswith("position"):
                if i != 0:
                    raise ValueError(f"{path}: position channels on non-root joint {d['names'][i]} are not supported")
                root_pos[:, "XYZ".index(c[0])] = vals[:, k]
        if rot_k:
            order = "".join(chans[k][0] for k in rot_k).upper()  # upper case = intrinsic
            local[:, i] = Rotation.from_euler(order, np.deg2rad(vals[:, rot_k])).as_matrix()
    offsets = d["offsets"] * scale
    root_pos = (root_pos + d["offsets"][0]) * scale
    pos, glob = forward_kinematics_np(local, root_pos, offsets, d["parents"])
    pos, glob = change_axes(W_YUP_FACING_Z, pos, glob)
    return SourceMotion(
        name=name or path.stem,
        joint_names=tuple(d["names"]),
        parents=d["parents"],
        positions=pos.astype(np.float32),
        fps=_fps(d["frame_time"]),
        rotations=glob.astype(np.float32),
        rest_positions=rest_from_offsets(offsets, d["parents"]) @ W_YUP_FACING_Z.T,
        meta={"format": "bvh", "file": str(path), "skeleton": "cmu_bvh", "unit_m": scale},
    )
