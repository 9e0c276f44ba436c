"""Params-only float16 copies of lifting checkpoints (for the device's 16 MB return limit and assets/).

    python experiments/gpu/export_params.py IN_DIR OUT_DIR

For each ``*_latest.msgpack`` in IN_DIR writes OUT_DIR/<same name> holding
``{"state": {"params": ...}}`` in float16 (the loaders cast back to float32)
and copies the JSON beside it with ``"params_dtype": "float16"`` added.
"""

import json
import os
import sys

import numpy as np
from flax import serialization


def export(src: str, dst: str) -> None:
    with open(src, "rb") as f:
        blob = serialization.msgpack_restore(f.read())
    params = blob["state"]["params"]

    def half(t):
        if isinstance(t, dict):
            return {k: half(v) for k, v in t.items()}
        a = np.asarray(t)
        return a.astype(np.float16) if a.dtype == np.float32 else a

    with open(dst, "wb") as f:
        f.write(serialization.msgpack_serialize({"state": {"params": half(params)}}))
    with open(os.path.splitext(src)[0] + ".json") as f:
        meta = json.load(f)
    meta["params_dtype"] = "float16"
    with open(os.path.splitext(dst)[0] + ".json", "w") as f:
        json.dump(meta, f, indent=2)
    print(f"{dst}: {os.path.getsize(dst) / 1e6:.1f} MB")


if __name__ == "__main__":
    src_dir, dst_dir = sys.argv[1], sys.argv[2]
    os.makedirs(dst_dir, exist_ok=True)
    for name in sorted(os.listdir(src_dir)):
        if name.endswith("_latest.msgpack"):
            export(os.path.join(src_dir, name), os.path.join(dst_dir, name))
