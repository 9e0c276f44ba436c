"""Strict JSON for results files: numpy / JAX values made plain, NaN and inf written as null.

Python's ``json`` writes ``NaN``, which strict readers (``jq``, JavaScript,
most JSON libraries) refuse; a figure that is undefined (a ratio to zero, a
statistic over no frames) is ``null`` in every results file the project
writes (the evaluations, the benchmarks, the experiment sweeps, a capture's
``summary.json``).
Light on purpose (numpy only): the experiment scripts that only compare
JSON files import it without jax.
"""

import json
import math
from pathlib import Path

import numpy as np


def to_jsonable(x):
    """Plain Python for JSON: numpy / JAX scalars and arrays, tuples, Paths; non-finite floats -> None."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, str | bool | int) or x is None:
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if hasattr(x, "__array__"):
        a = np.asarray(x)
        if a.dtype.kind in "biuf":
            return to_jsonable(a.tolist() if a.ndim else a.item())
        if a.dtype.kind == "U":
            return a.tolist()
    raise TypeError(f"cannot write {type(x).__name__} to JSON: {x!r:.80}")


def dump_json(path, obj, indent: int = 2) -> Path:
    """Write ``obj`` as strict, indented JSON (see :func:`to_jsonable`); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(obj), indent=indent, allow_nan=False) + "\n")
    return path
