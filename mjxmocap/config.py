"""Experiment config files and dotted overrides, shared by every trainer.

Kept free of heavy imports (no brax / MJX) so any entry point can use it.
"""

from __future__ import annotations

import importlib.util

import ml_collections

# Simulators of the capture's humanoid (``capture.pipeline.resolve_physics``); here so that
# the CLI parsers can list them without importing the pipeline.
CAPTURE_PHYSICS = ("auto", "mjx", "mujoco_c")
# Which frames carry the offset when the output is eased across a reset jump (``capture.ease``).
EASE_SIDES = ("before", "after")


def load_config_file(path: str) -> ml_collections.ConfigDict:
    """``get_config()`` of a Python config file (experiments/*.py)."""
    spec = importlib.util.spec_from_file_location("_mjxmocap_cfg", path)
    if spec is None or spec.loader is None:
        raise ValueError(f"cannot load config file {path!r}")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.get_config()


def apply_overrides(cfg: ml_collections.ConfigDict, overrides: list[str]) -> ml_collections.ConfigDict:
    """Dotted overrides ``key.sub=value``, the value cast to the existing entry's type."""
    cfg = cfg.copy_and_resolve_references()
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"override {item!r} must look like key.sub=value")
        key, val = item.split("=", 1)
        *path, leaf = key.split(".")
        node = cfg
        for p in path:
            node = node[p]
        old = node[leaf]
        if isinstance(old, bool):
            node[leaf] = val.lower() in ("1", "true", "yes")
        elif isinstance(old, int | float):
            node[leaf] = type(old)(float(val))
        elif isinstance(old, tuple):  # "512,512,256"; elements keep the type of the old ones
            kind = type(old[0]) if old else str
            node[leaf] = tuple(kind(float(v)) if kind in (int, float) else kind(v) for v in val.split(",") if v)
        else:
            node[leaf] = val
    return cfg
