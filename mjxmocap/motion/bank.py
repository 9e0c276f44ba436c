"""The motion bank on disk (``assets/motion``), as :class:`Motion` clips.

    bank = MotionBank.load()                     # default: <repo>/assets/motion
    train = bank.clips("train", mirror=True)     # [(Motion, info), ...]

Mirrored augmentations are made here (``kinematics.mirror_motion``), not
stored; an augmented clip's info has ``mirrored: True`` and its name ends in
``@mirrored``. DeepMimic's own ``*_mirror`` files are ordinary clips.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from mjxmocap.body import kinematics as kin

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "assets" / "motion"
SPLITS = ("train", "heldout", "all")


def read_bank(path=None) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays of bank.npz and the parsed manifest.json, validated against each other."""
    path = Path(path) if path is not None else DEFAULT_PATH
    npz, man = path / "bank.npz", path / "manifest.json"
    if not npz.is_file() or not man.is_file():
        raise ValueError(
            f"no motion bank at {path} (need bank.npz and manifest.json; run python -m mjxmocap.motion.build)"
        )
    with np.load(npz, allow_pickle=False) as d:
        arrays = {k: d[k] for k in ("root_trans", "quat", "clip_start", "clip_len")}
    manifest = json.loads(man.read_text())
    n, c = arrays["root_trans"].shape[0], len(manifest["clips"])
    if arrays["quat"].shape != (n, 24, 4) or arrays["clip_start"].shape != (c,) or arrays["clip_len"].shape != (c,):
        raise ValueError(f"{path}: bank arrays do not match the manifest's {c} clips / {n} frames")
    starts = np.cumsum(arrays["clip_len"]) - arrays["clip_len"]
    if int(arrays["clip_len"].sum()) != n or np.any(arrays["clip_start"] != starts):
        raise ValueError(f"{path}: clip_start / clip_len do not tile the {n} frames")
    for i, info in enumerate(manifest["clips"]):
        if info["num_frames"] != int(arrays["clip_len"][i]):
            raise ValueError(
                f"{path}: clip {info['name']} has {arrays['clip_len'][i]} frames, manifest says {info['num_frames']}"
            )
    return arrays, manifest


@dataclasses.dataclass(frozen=True)
class MotionBank:
    arrays: dict
    manifest: dict

    @staticmethod
    def load(path=None) -> MotionBank:
        return MotionBank(*read_bank(path))

    @property
    def names(self) -> list[str]:
        return [c["name"] for c in self.manifest["clips"]]

    def info(self, name: str) -> dict:
        for c in self.manifest["clips"]:
            if c["name"] == name:
                return c
        raise ValueError(f"unknown clip {name!r}; available clips: {', '.join(self.names)}")

    def motion(self, name: str) -> kin.Motion:
        i = self.names.index(self.info(name)["name"])
        s, n = int(self.arrays["clip_start"][i]), int(self.arrays["clip_len"][i])
        # numpy conversion: eager JAX would compile its ops again for every clip length.
        q = self.arrays["quat"][s : s + n].reshape(-1, 4)
        mats = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix().reshape(n, 24, 3, 3)
        rot6d = np.concatenate([mats[..., :, 0], mats[..., :, 1]], axis=-1).astype(np.float32)
        return kin.Motion(
            root_trans=jnp.asarray(self.arrays["root_trans"][s : s + n]),
            rot6d=jnp.asarray(rot6d),
            shape=jnp.asarray(self.manifest["shape"], jnp.float32),
            fps=float(self.manifest["fps"]),
        )

    def clips(self, split: str = "train", mirror: bool = False) -> list[tuple[kin.Motion, dict]]:
        """(Motion, info) for a split ('train', 'heldout' or 'all'), optionally plus mirrored copies."""
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        out = []
        for info in self.manifest["clips"]:
            if split != "all" and info["split"] != split:
                continue
            m = self.motion(info["name"])
            out.append((m, dict(info, mirrored=False)))
            if mirror:
                out.append((kin.mirror_motion(m), dict(info, name=info["name"] + "@mirrored", mirrored=True)))
        return out


def load_bank(path=None, split: str = "all", mirror: bool = False) -> list[tuple[kin.Motion, dict]]:
    """List of (Motion, clip info) from the bank at path (default <repo>/assets/motion)."""
    return MotionBank.load(path).clips(split, mirror)
