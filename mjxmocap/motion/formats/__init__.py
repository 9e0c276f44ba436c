"""One loader per mocap file format, each returning a :class:`SourceMotion`.

``load(path)`` picks the loader from the file name: ``.amc`` (needs the
``.asf`` of its subject, found next to it or passed explicitly), ``.bvh``,
``.npz`` (AMP humanoid or AMASS/SMPL, told apart by their keys) and ``.txt`` /
``.json`` (DeepMimic).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxmocap.motion.formats import amass, amp_npz, asf_amc, bvh, deepmimic
from mjxmocap.motion.source import SourceMotion


def load(path, **kwargs) -> SourceMotion:
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".amc":
        return asf_amc.load_amc(path, **kwargs)
    if suffix == ".bvh":
        return bvh.load_bvh(path, **kwargs)
    if suffix in (".txt", ".json"):
        return deepmimic.load_deepmimic(path, **kwargs)
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
        if "poses" in keys:
            return amass.load_amass(path, **kwargs)
        if "rotation" in keys:
            return amp_npz.load_amp_npz(path, **kwargs)
        raise ValueError(f"{path}: npz with keys {sorted(keys)} is neither AMP (rotation, ...) nor AMASS (poses, ...)")
    raise ValueError(f"{path}: unknown motion file type {suffix!r} (expected .amc, .bvh, .npz, .txt/.json)")


__all__ = ["load", "asf_amc", "bvh", "amp_npz", "deepmimic", "amass"]
