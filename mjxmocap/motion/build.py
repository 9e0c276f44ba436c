"""Build the motion bank: ``python -m mjxmocap.motion.build [--src DIR] [--out DIR]``.

Loads every clip of the shared mocap folder, retargets it onto our skeleton
(DEFAULT_SHAPE, 30 fps) and writes
- ``bank.npz`` (plain float32 / int arrays, no pickle): ``root_trans [N, 3]``,
  ``quat [N, 24, 4]`` local joint quaternions (w, x, y, z; joint 0 the global
  root orientation), ``clip_start [C]``, ``clip_len [C]``;
- ``manifest.json``: per clip its source, licence, split and retarget
  report, plus bank-level fields;
- the licence / acknowledgement files of the sources.
Mirrored augmentations are not stored (``bank.MotionBank`` makes them).

Split (fixed, see ``split_of``): held out are CMU subject 03 (all takes),
BVH 131_03 and one DeepMimic clip per motion type that has several
(``HELDOUT_DEEPMIMIC``; a ``*_mirror`` file goes with its original). The AMP
clips are CMU takes 01_01, 07_01, 08_02, 09_11, 49_08, 55_01 (which file is
which take is not recorded); the only one of our CMU subjects among them is
01_01, on the train side, so all AMP clips are train. AMP's backflip is
DeepMimic's backflip (same frames): both are train.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.body import skeleton as sk
from mjxmocap.motion import retarget as rt
from mjxmocap.motion.formats import amp_npz, asf_amc, bvh, deepmimic

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SRC = REPO_ROOT.parent / "shared" / "mocap"
DEFAULT_OUT = REPO_ROOT / "assets" / "motion"

CMU_ACK = (
    "The data used in this project was obtained from mocap.cs.cmu.edu. "
    "The database was created with funding from NSF EIA-0196217."
)
LICENCES = {
    "cmu_asfamc": "CMU Graphics Lab Motion Capture Database: free for research and commercial use; "
    "acknowledgement required (ACKNOWLEDGEMENT.txt)",
    "cmu_bvh": "CMU terms (ACKNOWLEDGEMENT.txt); BVH conversion MIT (LICENSE_CMU_BVH_MIT.txt)",
    "amp_cmu": "BSD-3-Clause, NVIDIA (LICENSE_AMP_BSD3.txt) + CMU acknowledgement (ACKNOWLEDGEMENT.txt)",
    "deepmimic": "MIT, Xue Bin Peng (LICENSE_DeepMimic_MIT.txt)",
}
HELDOUT_CMU_SUBJECTS = ("03",)
HELDOUT_BVH = ("131_03",)
# One clip per DeepMimic motion type with several clips:
#   run/jog -> jog; long walks -> long_walk3 (+ mirror); stealthy walks -> stealthy_walk1;
#   zombie walks -> zombie_walk; dances -> dance_b; get-ups -> getup_faceup.
HELDOUT_DEEPMIMIC = ("jog", "long_walk3", "stealthy_walk1", "zombie_walk", "dance_b", "getup_faceup")
AMP_CMU_TAKES = ("01_01", "07_01", "08_02", "09_11", "49_08", "55_01")


def discover(src: Path) -> list[dict]:
    """List the clips under the shared mocap folder (sorted, deterministic)."""
    if not src.is_dir():
        raise ValueError(f"mocap folder {src} does not exist (pass --src)")
    clips = []
    for amc in sorted(src.glob("cmu_asfamc/*/*.amc")):
        clips.append({"name": f"cmu_{amc.stem}", "dataset": "cmu_asfamc", "format": "asf_amc", "path": amc,
                      "cmu_take": amc.stem})
    for f in sorted(src.glob("cmu_bvh/*.bvh")):
        clips.append({"name": f"cmubvh_{f.stem}", "dataset": "cmu_bvh", "format": "bvh", "path": f, "cmu_take": f.stem})
    for f in sorted(src.glob("amp_cmu/*.npz")):
        clips.append({"name": f.stem, "dataset": "amp_cmu", "format": "amp_npz", "path": f, "cmu_take": None})
    for f in sorted(src.glob("deepmimic/*.txt")):
        clips.append({"name": f.stem, "dataset": "deepmimic", "format": "deepmimic", "path": f, "cmu_take": None})
    if not clips:
        raise ValueError(f"no clips found under {src}")
    for c in clips:
        c["mirror_of"] = c["name"][: -len("_mirror")] if c["name"].endswith("_mirror") else None
        c["same_motion_as"] = "humanoid3d_backflip" if c["name"] == "amp_humanoid_backflip" else None
    return clips


def split_of(clip: dict) -> str:
    if clip["dataset"] == "cmu_asfamc":
        return "heldout" if clip["cmu_take"].split("_")[0] in HELDOUT_CMU_SUBJECTS else "train"
    if clip["dataset"] == "cmu_bvh":
        return "heldout" if clip["cmu_take"] in HELDOUT_BVH else "train"
    if clip["dataset"] == "deepmimic":
        base = (clip["mirror_of"] or clip["name"]).removeprefix("humanoid3d_")
        return "heldout" if base in HELDOUT_DEEPMIMIC else "train"
    if clip["dataset"] == "amp_cmu":
        held = [t for t in AMP_CMU_TAKES if t.split("_")[0] in HELDOUT_CMU_SUBJECTS]
        if held:
            raise ValueError(f"AMP clips may be held-out CMU takes {held}: decide their split by hand")
        return "train"
    raise ValueError(f"unknown dataset {clip['dataset']}")


def check_split(clips: list[dict]) -> None:
    """Same take / mirrored pair / same motion -> same split side (raises otherwise)."""
    by_name = {c["name"]: c for c in clips}
    for c in clips:
        for other in (c["mirror_of"], c["same_motion_as"]):
            if other is not None and by_name[other]["split"] != c["split"]:
                raise ValueError(f"{c['name']} and {other} are the same motion but on different split sides")
    takes = {c["cmu_take"]: c["split"] for c in clips if c["dataset"] == "cmu_asfamc"}
    for t in AMP_CMU_TAKES:
        if takes.get(t, "train") != "train":
            raise ValueError(f"CMU take {t} is held out but also in the AMP (train) clips")


def load_clip(clip: dict):
    f = clip["format"]
    if f == "asf_amc":
        return asf_amc.load_amc(clip["path"], name=clip["name"])
    if f == "bvh":
        return bvh.load_bvh(clip["path"], name=clip["name"])
    if f == "amp_npz":
        return amp_npz.load_amp_npz(clip["path"], name=clip["name"])
    return deepmimic.load_deepmimic(clip["path"], name=clip["name"])


def copy_licences(src: Path, out: Path) -> None:
    shutil.copyfile(src / "deepmimic" / "LICENSE", out / "LICENSE_DeepMimic_MIT.txt")
    shutil.copyfile(src / "amp_cmu" / "LICENSE", out / "LICENSE_AMP_BSD3.txt")
    shutil.copyfile(src / "cmu_bvh" / "LICENSE", out / "LICENSE_CMU_BVH_MIT.txt")
    (out / "LICENSE_CMU.txt").write_text(
        "CMU Graphics Lab Motion Capture Database (http://mocap.cs.cmu.edu/)\n\n"
        "Terms of use (from mocap.cs.cmu.edu): this data is free for use in research projects and may be\n"
        "included in commercial products; it may not be resold or redistributed as-is as motion data.\n"
        "Please acknowledge the database in publications and products:\n\n" + CMU_ACK + "\n"
    )
    (out / "ACKNOWLEDGEMENT.txt").write_text(
        CMU_ACK + "\n\n"
        "Clips cmu_* come from the CMU ASF/AMC files (subjects 01, 02, 03); cmubvh_* from CMU subject 131\n"
        "(BVH conversion, MIT licence in LICENSE_CMU_BVH_MIT.txt); amp_humanoid_* are CMU takes retargeted by\n"
        "NVIDIA for IsaacGymEnvs AMP (BSD-3, LICENSE_AMP_BSD3.txt); humanoid3d_* are DeepMimic reference\n"
        "motions by Xue Bin Peng (MIT, LICENSE_DeepMimic_MIT.txt).\n\n"
        + (src / "amp_cmu" / "ACKNOWLEDGEMENT.txt").read_text()
    )


def _quats(rot6d: np.ndarray) -> np.ndarray:
    """[T, 24, 6] -> unit quaternions [T, 24, 4] (w, x, y, z), w >= 0 (numpy: no per-length JAX compiles)."""
    a1, a2 = rot6d[..., :3], rot6d[..., 3:]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - np.sum(b1 * a2, -1, keepdims=True) * b1
    b2 /= np.linalg.norm(b2, axis=-1, keepdims=True)
    mats = np.stack([b1, b2, np.cross(b1, b2)], axis=-1)
    q = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(rot6d.shape[:-1] + (4,)).astype(np.float32)


def build_bank(src: Path, out: Path, config=None, only=None, log=print) -> list[dict]:
    """Retarget every clip, write bank.npz / manifest.json / licences under out; return the manifest rows."""
    config = config or rt.default_config()
    t0 = time.time()
    clips = discover(src)
    if only:
        clips = [c for c in clips if any(o in c["name"] for o in only)]
    for c in clips:
        c["split"] = split_of(c)
    check_split(clips)
    srcs = []
    for c in clips:
        s = load_clip(c)
        c["original_fps"] = s.fps
        srcs.append(s)
    log(f"loaded {len(srcs)} clips in {time.time() - t0:.1f} s")
    results = rt.retarget(srcs, config)
    log(f"retargeted in {time.time() - t0:.1f} s")

    rows, roots, quats, start = [], [], [], 0
    for c, (motion, rep) in zip(clips, results, strict=True):
        n = motion.num_frames
        roots.append(np.asarray(motion.root_trans, np.float32))
        quats.append(_quats(np.asarray(motion.rot6d)))
        rows.append({
            "name": c["name"],
            "source_dataset": c["dataset"],
            "source_file": str(c["path"].relative_to(src)),
            "format": c["format"],
            "licence": LICENCES[c["dataset"]],
            "original_fps": c["original_fps"],
            "fps": config.fps,
            "num_frames": n,
            "start": start,
            "split": c["split"],
            "mirror_of": c["mirror_of"],
            "same_motion_as": c["same_motion_as"],
            "cmu_take": c["cmu_take"],
            "retarget_error_mm": round(rep["retarget_error_mm"], 2),
            "retarget_error_p95_mm": round(rep["retarget_error_p95_mm"], 2),
            "stance_foot_height_mm": round(rep["stance_foot_height_mm"], 2),
            "stance_fraction": round(rep["stance_fraction"], 3),
            "source_scale": round(rep["scale"], 4),
        })
        start += n
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        out / "bank.npz",
        root_trans=np.concatenate(roots),
        quat=np.concatenate(quats),
        clip_start=np.array([r["start"] for r in rows], np.int64),
        clip_len=np.array([r["num_frames"] for r in rows], np.int64),
    )
    manifest = {
        "shape": [float(v) for v in config.shape],
        "shape_names": list(sk.SHAPE_NAMES),
        "fps": config.fps,
        "joint_names": list(sk.JOINT_NAMES),
        "quat_convention": "local joint rotations (w, x, y, z); joint 0 = global root orientation",
        "creation_command": "python -m mjxmocap.motion.build " + " ".join(sys.argv[1:]),
        "retarget_config": config.to_dict(),
        "num_frames": start,
        "clips": rows,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    copy_licences(src, out)
    log(f"wrote {out} in {time.time() - t0:.1f} s")
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'clip':34s} {'source':10s} {'frames':>6s} {'sec':>6s} {'split':7s} {'err mm':>6s} {'stance mm':>9s}"]
    for r in rows:
        lines.append(
            f"{r['name']:34s} {r['source_dataset']:10s} {r['num_frames']:6d} {r['num_frames'] / r['fps']:6.1f} "
            f"{r['split']:7s} {r['retarget_error_mm']:6.1f} {r['stance_foot_height_mm']:9.1f}"
        )
    for ds in sorted({r["source_dataset"] for r in rows}):
        sel = [r for r in rows if r["source_dataset"] == ds]
        frames = sum(r["num_frames"] for r in sel)
        lines.append(
            f"mean {ds:29s} {len(sel):3d} clips {frames / 30:7.1f} s  "
            f"err {np.mean([r['retarget_error_mm'] for r in sel]):5.1f} mm"
            f"  stance {np.nanmedian([r['stance_foot_height_mm'] for r in sel]):5.1f} mm (median)"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", type=Path, default=DEFAULT_SRC, help="shared mocap folder (default ../shared/mocap)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default assets/motion)")
    ap.add_argument("--only", nargs="*", help="build only clips whose name contains one of these")
    args = ap.parse_args(argv)
    t0 = time.time()
    rows = build_bank(args.src.resolve(), args.out, only=args.only)
    print(format_table(rows))
    size = (args.out / "bank.npz").stat().st_size / 1e6
    print(f"bank.npz {size:.1f} MB, {sum(r['num_frames'] for r in rows)} frames, total {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
