"""Acclaim ASF (skeleton) / AMC (motion) loader, as used by the CMU database.

ASF describes bones: a unit ``direction`` and ``length`` in the world frame at
rest, an ``axis`` (Euler angles, in the order given, of the bone's local
frame C) and the ``dof`` it rotates about. AMC gives, per frame, the dof values
of every bone. Forward kinematics (the Acclaim convention, e.g. CMU's own
``amc_to_matrix``):

    M_b = M_parent(b) @ C_b @ R_b @ C_b^T,    R_b = Euler(dofs, extrinsic, dof order)
    end(b) = start(b) + length_b * M_b @ direction_b,  start(b) = end(parent(b))

We expose one SourceMotion joint per bone, placed at the bone's *start* and
carrying the bone's rotation M_b, plus the root and an ``<bone>_end`` site for
every leaf bone. Units: the ASF's ``length`` unit means value / length inches
(CMU's 0.45 -> metres = value / 0.45 * 0.0254).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.motion.source import W_YUP_FACING_Z, SourceMotion, change_axes, forward_kinematics_np, rest_from_offsets

_ROT_DOFS = ("rx", "ry", "rz")


def _euler(order: str, angles_rad: np.ndarray) -> np.ndarray:
    """Extrinsic Euler rotations in the given axis order; angles [..., len(order)]."""
    return Rotation.from_euler(order.lower(), angles_rad).as_matrix()


def _lines(path: Path) -> list[str]:
    try:
        text = path.read_text(errors="strict")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text file ({e})") from None
    return [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def parse_asf(path) -> dict:
    """Parse an ASF file into a plain dict (bones, hierarchy, units, root)."""
    path = Path(path)
    lines = _lines(path)
    units = {"length": 1.0, "angle": "deg"}
    root = {"order": ["TX", "TY", "TZ", "RX", "RY", "RZ"], "axis": "XYZ", "orientation": np.zeros(3)}
    bones: dict[str, dict] = {}
    hierarchy: dict[str, list[str]] = {}
    section = None
    cur: dict | None = None
    for ln in lines:
        if ln.startswith(":"):
            parts = ln.split()
            section = parts[0][1:]
            continue
        parts = ln.split()
        key = parts[0]
        try:
            if section == "units":
                if key == "length":
                    units["length"] = float(parts[1])
                elif key == "angle":
                    units["angle"] = parts[1]
            elif section == "root":
                if key == "order":
                    root["order"] = [p.upper() for p in parts[1:]]
                elif key == "axis":
                    root["axis"] = parts[1].upper()
                elif key == "orientation":
                    root["orientation"] = np.array([float(v) for v in parts[1:4]])
            elif section == "bonedata":
                if key == "begin":
                    cur = {"dof": [], "axis": np.zeros(3), "axis_order": "XYZ"}
                elif key == "end":
                    if cur is None or "name" not in cur or "direction" not in cur or "length" not in cur:
                        raise ValueError("bone without name/direction/length")
                    bones[cur["name"]] = cur
                    cur = None
                elif cur is not None:
                    if key == "name":
                        cur["name"] = parts[1]
                    elif key == "direction":
                        cur["direction"] = np.array([float(v) for v in parts[1:4]])
                    elif key == "length":
                        cur["length"] = float(parts[1])
                    elif key == "axis":
                        cur["axis"] = np.array([float(v) for v in parts[1:4]])
                        cur["axis_order"] = parts[4].upper() if len(parts) > 4 else "XYZ"
                    elif key == "dof":
                        cur["dof"] = [p.lower() for p in parts[1:]]
            elif section == "hierarchy":
                if key in ("begin", "end"):
                    continue
                hierarchy.setdefault(key, []).extend(parts[1:])
        except (IndexError, ValueError) as e:
            raise ValueError(f"{path}: malformed ASF line {ln!r} in :{section} ({e})") from None
    if not bones:
        raise ValueError(f"{path}: no :bonedata bones found (not an ASF file?)")
    if "root" not in hierarchy:
        raise ValueError(f"{path}: :hierarchy has no 'root' entry")
    for b in bones.values():
        bad = [d for d in b["dof"] if d not in _ROT_DOFS]
        if bad:
            raise ValueError(f"{path}: bone {b['name']} has unsupported dofs {bad} (only rx, ry, rz)")
    for parent, kids in hierarchy.items():
        for k in kids:
            if k not in bones:
                raise ValueError(f"{path}: hierarchy names unknown bone {k!r} (child of {parent})")
    return {"units": units, "root": root, "bones": bones, "hierarchy": hierarchy}


def parse_amc(path) -> list[dict[str, np.ndarray]]:
    """Parse an AMC file: list over frames of {bone: dof values}."""
    path = Path(path)
    frames: list[dict[str, np.ndarray]] = []
    cur: dict[str, np.ndarray] | None = None
    for ln in _lines(path):
        if ln.startswith(":"):
            continue
        parts = ln.split()
        if len(parts) == 1 and parts[0].isdigit():
            cur = {}
            frames.append(cur)
            continue
        if cur is None:
            raise ValueError(f"{path}: data line {ln!r} before the first frame number")
        try:
            cur[parts[0]] = np.array([float(v) for v in parts[1:]])
        except ValueError:
            raise ValueError(f"{path}: malformed AMC line {ln!r} (frame {len(frames)})") from None
    if len(frames) < 2:
        raise ValueError(f"{path}: fewer than 2 frames")
    return frames


def load_amc(amc_path, asf_path=None, fps: float = 120.0, name: str | None = None) -> SourceMotion:
    """Load an AMC motion with its ASF skeleton (default: the one .asf in the AMC's folder)."""
    amc_path = Path(amc_path)
    if asf_path is None:
        cands = sorted(amc_path.parent.glob("*.asf"))
        if len(cands) != 1:
            raise ValueError(f"{amc_path}: pass asf_path (found {len(cands)} .asf files next to it)")
        asf_path = cands[0]
    asf = parse_asf(asf_path)
    frames = parse_amc(amc_path)
    unit = 0.0254 / asf["units"]["length"]
    to_rad = np.pi / 180.0 if asf["units"]["angle"].lower().startswith("deg") else 1.0

    # Joint list: root, then bones breadth-first from the hierarchy, then end sites.
    names, parents, offsets, bone_of = ["root"], [-1], [np.zeros(3)], [None]
    queue = [("root", 0)]
    while queue:
        parent_bone, parent_idx = queue.pop(0)
        for b in asf["hierarchy"].get(parent_bone, []):
            if b in names:
                raise ValueError(f"{asf_path}: bone {b} appears twice in the hierarchy")
            bone = asf["bones"][b]
            # A bone starts where its parent bone ends (the root has no length).
            pb = asf["bones"].get(parent_bone)
            off = np.zeros(3) if parent_bone == "root" else pb["direction"] * pb["length"]
            names.append(b)
            parents.append(parent_idx)
            offsets.append(off * unit)
            bone_of.append(bone)
            queue.append((b, len(names) - 1))
    for i in range(1, len(names)):
        if not asf["hierarchy"].get(names[i]):
            bone = asf["bones"][names[i]]
            names.append(names[i] + "_end")
            parents.append(i)
            offsets.append(bone["direction"] * bone["length"] * unit)
            bone_of.append(None)
    missing = set(asf["bones"]) - set(names)
    if missing:
        raise ValueError(f"{asf_path}: bones {sorted(missing)} are not reachable from the root in :hierarchy")

    t, j = len(frames), len(names)
    local = np.tile(np.eye(3), (t, j, 1, 1))
    root_pos = np.zeros((t, 3))
    order = asf["root"]["order"]
    try:
        root_vals = np.stack([f["root"] for f in frames])
    except KeyError:
        raise ValueError(f"{amc_path}: a frame has no 'root' line") from None
    except ValueError:
        raise ValueError(f"{amc_path}: root lines have inconsistent lengths") from None
    if root_vals.shape[1] != len(order):
        raise ValueError(f"{amc_path}: root has {root_vals.shape[1]} values, ASF order {order} needs {len(order)}")
    for k, ch in enumerate(order):
        if ch[0] == "T":
            root_pos[:, "XYZ".index(ch[1])] = root_vals[:, k] * unit
    rot_ch = [k for k, ch in enumerate(order) if ch[0] == "R"]
    c_root = _euler(asf["root"]["axis"], asf["root"]["orientation"] * to_rad)
    r_root = _euler("".join(order[k][1] for k in rot_ch), root_vals[:, rot_ch] * to_rad)
    local[:, 0] = c_root @ r_root @ c_root.T
    for i in range(1, j):
        bone = bone_of[i]
        if bone is None or not bone["dof"]:
            continue
        n = len(bone["dof"])
        vals = np.zeros((t, n))
        for fi, f in enumerate(frames):
            v = f.get(names[i])
            if v is None:
                continue  # Acclaim: a bone absent from a frame keeps zero angles.
            if v.shape != (n,):
                raise ValueError(f"{amc_path}: frame {fi + 1} bone {names[i]} has {v.size} values, ASF dof needs {n}")
            vals[fi] = v
        c = _euler(bone["axis_order"], bone["axis"] * to_rad)
        r = _euler("".join(d[1] for d in bone["dof"]), vals * to_rad)
        local[:, i] = c @ r @ c.T
    parents = np.asarray(parents, np.int32)
    offsets = np.asarray(offsets)
    pos, glob = forward_kinematics_np(local, root_pos, offsets, parents)
    pos, glob = change_axes(W_YUP_FACING_Z, pos, glob)
    rest = rest_from_offsets(offsets, parents) @ W_YUP_FACING_Z.T
    return SourceMotion(
        name=name or amc_path.stem,
        joint_names=tuple(names),
        parents=parents,
        positions=pos.astype(np.float32),
        fps=float(fps),
        rotations=glob.astype(np.float32),
        rest_positions=rest,
        meta={"format": "asf_amc", "file": str(amc_path), "skeleton": "cmu_asf", "unit_m": unit},
    )
