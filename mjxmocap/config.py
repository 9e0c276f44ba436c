"""Experiment config files and dotted overrides, shared by every trainer.

Kept free of heavy imports (no brax / MJX) so any entry point can use it.
"""

from __future__ import annotations

import importlib.util
import re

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


_INT = re.compile(r"[+-]?\d+")
_FLOAT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _tuple_of(parts: list[str]) -> tuple:
    """Elements for an empty tuple default: ints or floats when every one is written as such, else strings
    (a clip name like "01_01" stays a string, though Python's int() would take it)."""
    if parts and all(_INT.fullmatch(v) for v in parts):
        return tuple(int(v) for v in parts)
    if parts and all(_FLOAT.fullmatch(v) for v in parts):
        return tuple(float(v) for v in parts)
    return tuple(parts)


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
            parts = [v.strip() for v in val.strip("()").split(",") if v.strip()]
            if old:
                kind = type(old[0])
                node[leaf] = tuple(kind(float(v)) if kind in (int, float) else kind(v) for v in parts)
            else:  # an empty default (e.g. env.ref_lookahead_extra): numbers where they read as numbers
                node[leaf] = _tuple_of(parts)
        else:
            node[leaf] = val
    return cfg
