"""Average the weights of several checkpoints of one training run (stochastic weight averaging).

    python -m experiments.gpu.average_policies CKPT.msgpack [CKPT.msgpack ...] --out AVG.msgpack

Why: a shipped-or-not decision between checkpoints of one recipe has been a
coin toss on `make demo`'s foot sliding, which moved 20 % in 12.8 M env
steps of the same recipe (docs/MEASUREMENTS.md, "The calm-jitter A/B"):
the policy's weights wander around a basin at the fixed learning rate, and
the demo figure follows the wander. The mean of checkpoints a few million
steps apart sits nearer the basin's centre (SWA, Izmailov et al. 2018; for
policies, Nikishin et al. 2018), which may judge steadier than any one of them.

What is averaged: the policy and value networks (leaf by leaf, in float32,
whatever the files' dtypes). The observation normaliser is the LAST
checkpoint's, not a mean: each network was trained against its own, the
statistics have run over hundreds of millions of steps and barely move
between checkpoints (the script prints how far they did), and a mean of
``std`` is not the ``std`` of any data. The checkpoints must come from one
run (the same networks); the script refuses other shapes and prints each
one's distance from the mean, relative to the mean's norm.

Writes AVG.msgpack (the trainer's checkpoint layout: normaliser, policy,
value) and AVG.json (the last checkpoint's JSON, with ``averaged_from``),
so ``physics.train.export_policy`` and ``--resume`` take it as they take any
checkpoint.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import jax
import numpy as np
from flax import serialization


def _load(path: str) -> dict:
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such checkpoint")
    with open(path, "rb") as f:
        data = f.read()
    try:
        state = serialization.msgpack_restore(data)
    except Exception as e:  # msgpack raises several types for a file that is not one
        raise ValueError(f"{path}: not a msgpack checkpoint ({type(e).__name__})") from None
    if not isinstance(state, dict) or not {"0", "1"} <= set(state):
        raise ValueError(f"{path}: not a policy checkpoint (no normaliser / policy entries)")
    return state


def _meta(path: str) -> dict:
    """The JSON the trainer writes beside a checkpoint ({} if there is none)."""
    src = os.path.splitext(path)[0] + ".json"
    if not os.path.isfile(src):
        return {}
    with open(src) as f:
        return json.load(f)


def _structure(tree) -> list:
    return [(jax.tree_util.keystr(p), np.shape(leaf)) for p, leaf in jax.tree_util.tree_leaves_with_path(tree)]


def average_states(states: list[dict]) -> tuple[dict, dict]:
    """(averaged state, report): networks "1" (and "2" where every state has it) averaged in
    float32; normaliser "0" from the last state. Raises ValueError on mismatched networks."""
    if not states:
        raise ValueError("average_states needs at least one checkpoint")
    nets = ["1"] + (["2"] if all("2" in s for s in states) else [])
    for k in nets:
        ref = _structure(states[0][k])
        for i, s in enumerate(states[1:], 1):
            if _structure(s[k]) != ref:
                raise ValueError(f"checkpoint {i} has other network shapes than checkpoint 0 (entry {k}): "
                                 "average checkpoints of one run only")  # fmt: skip
    out = {"0": states[-1]["0"]}
    report = {"networks": nets, "normaliser_from": len(states) - 1, "relative_distance_to_mean": []}
    for k in nets:
        leaves = [s[k] for s in states]
        out[k] = jax.tree.map(lambda *ls: np.mean([np.asarray(x, np.float32) for x in ls], axis=0), *leaves)
    mean_flat = np.concatenate([np.ravel(x) for x in jax.tree.leaves(out["1"])])
    for s in states:
        flat = np.concatenate([np.ravel(np.asarray(x, np.float32)) for x in jax.tree.leaves(s["1"])])
        report["relative_distance_to_mean"].append(float(np.linalg.norm(flat - mean_flat) / np.linalg.norm(mean_flat)))
    last_mean = np.asarray(states[-1]["0"]["mean"], np.float32)
    first_mean = np.asarray(states[0]["0"]["mean"], np.float32)
    last_std = np.asarray(states[-1]["0"]["std"], np.float32)
    report["normaliser_mean_shift_in_std"] = float(np.max(np.abs(last_mean - first_mean) / np.maximum(last_std, 1e-6)))
    return out, report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", help="msgpack checkpoints of one run, oldest first")
    ap.add_argument("--out", required=True, help="the averaged checkpoint (.msgpack); its JSON goes beside it")
    a = ap.parse_args(argv)
    try:
        if len(a.checkpoints) < 2:
            raise ValueError("give two or more checkpoints to average")
        if not a.out.endswith(".msgpack"):
            raise ValueError(f"--out {a.out!r}: expected a .msgpack path")
        states = [_load(p) for p in a.checkpoints]
        avg, report = average_states(states)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "wb") as f:
        f.write(serialization.msgpack_serialize(avg))
    meta = _meta(a.checkpoints[-1])
    meta["averaged_from"] = [{"path": p, "env_steps": _meta(p).get("total_env_steps")} for p in a.checkpoints]
    meta["averaging"] = report
    with open(os.path.splitext(a.out)[0] + ".json", "w") as f:
        json.dump(meta, f, indent=2, default=str)
    d = ", ".join(f"{x:.4f}" for x in report["relative_distance_to_mean"])
    shift = report["normaliser_mean_shift_in_std"]
    print(f"averaged {len(states)} checkpoints ({'+'.join(report['networks'])}); distance to the mean / its norm: "
          f"{d}; normaliser (last) mean moved <= {shift:.3f} std since the first")  # fmt: skip
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
