"""Optional: read a user's own SMPL model file to personalise the skeleton.

Nothing in the package needs SMPL; this only turns a user's licensed model
(``.npz`` or the official ``.pkl``) and shape coefficients ``betas`` into
rest joints, rest vertices and our skeleton offsets.

The official ``.pkl`` is a Python 2 pickle holding chumpy objects and a
scipy sparse matrix. It is read WITHOUT running pickled code and without
chumpy: :class:`_RestrictedUnpickler` resolves only a fixed whitelist of
globals (numpy array / dtype reconstruction; scipy csc/csr matrices and
chumpy ``Ch`` / ``reordering`` objects, both mapped to inert stand-ins that
only keep their state) and raises ValueError for anything else.

Frames: SMPL is y up, x to the person's left, z forward; ours is x forward,
y left, z up, so ``ours = (smpl_z, smpl_x, smpl_y)`` (a rotation, both are
right-handed). The joint order of SMPL's 24 joints equals ours
(``skeleton.JOINT_NAMES``), and both rest poses are the same T-pose.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse

from mjxmocap.body import skeleton as sk
from mjxmocap.safe_pickle import NUMPY_GLOBALS


class SMPLModel(NamedTuple):
    """SMPL arrays (numpy; static data), SMPL's own frame and units (m)."""

    v_template: np.ndarray  # [V, 3]
    shapedirs: np.ndarray  # [V, 3, B]
    posedirs: np.ndarray  # [V, 3, P] (P = 207 for SMPL)
    J_regressor: np.ndarray  # [24, V], dense
    parents: np.ndarray  # [24] int32, -1 for the root (from kintree_table)
    weights: np.ndarray  # [V, 24]
    faces: np.ndarray  # [F, 3] int32

    @property
    def num_betas(self) -> int:
        return self.shapedirs.shape[-1]


# ---------------------------------------------------------------------------
# Restricted unpickling
# ---------------------------------------------------------------------------
class _Inert:
    """Stand-in for a pickled object: keeps constructor args and state, runs nothing."""

    def __init__(self, *args, **kwargs):
        self._args = args

    def __setstate__(self, state):
        # (dict, slots) tuples come from classes with __slots__.
        if isinstance(state, tuple) and len(state) == 2 and isinstance(state[0], dict | None):
            state = {**(state[0] or {}), **(state[1] or {})}
        self._state = state if isinstance(state, dict) else {"_raw": state}


class _ChumpyStandIn(_Inert):
    """chumpy.ch.Ch and chumpy.reordering.* objects; the array is ``_state['x']``."""


class _SparseStandIn(_Inert):
    format = ""


class _CscStandIn(_SparseStandIn):
    format = "csc"


class _CsrStandIn(_SparseStandIn):
    format = "csr"


def _safe_reconstructor(cls, base, state):
    """copyreg._reconstructor limited to the stand-ins (protocol 0/1 pickles)."""
    if base is not object or not (isinstance(cls, type) and issubclass(cls, _Inert)):
        raise ValueError(f"refusing copyreg._reconstructor({cls!r}, {base!r})")
    return object.__new__(cls)


def _safe_codecs_encode(obj, encoding="utf-8", errors="strict"):
    """_codecs.encode as Python 3 uses it to pickle bytes at protocol 2 (latin1 only)."""
    if not isinstance(obj, str) or encoding.lower().replace("-", "") != "latin1":
        raise ValueError(f"refusing _codecs.encode with encoding {encoding!r}")
    return obj.encode("latin1", errors)


_SPARSE = {"csc_matrix": _CscStandIn, "csc_array": _CscStandIn, "csr_matrix": _CsrStandIn, "csr_array": _CsrStandIn}
_SPARSE_MODULES = ("scipy.sparse", "scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse.csr", "scipy.sparse._csr")
_WHITELIST = {
    **NUMPY_GLOBALS,  # the same numpy entries as the npz reader's (mjxmocap.safe_pickle)
    ("chumpy.ch", "Ch"): _ChumpyStandIn,
    ("copy_reg", "_reconstructor"): _safe_reconstructor,
    ("copyreg", "_reconstructor"): _safe_reconstructor,
    ("__builtin__", "object"): object,
    ("builtins", "object"): object,
    # chumpy's pickled state holds a set (_dirty_vars).
    ("__builtin__", "set"): set,
    ("builtins", "set"): set,
    ("__builtin__", "frozenset"): frozenset,
    ("builtins", "frozenset"): frozenset,
    ("_codecs", "encode"): _safe_codecs_encode,
    **{(m, n): c for m in _SPARSE_MODULES for n, c in _SPARSE.items()},
}


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if module == "chumpy.reordering":
            return _ChumpyStandIn
        try:
            return _WHITELIST[(module, name)]
        except KeyError:
            raise ValueError(
                f"refusing to unpickle global {module}.{name}: only numpy arrays, scipy csc/csr matrices and "
                "chumpy arrays are allowed in a SMPL model file"
            ) from None

    def persistent_load(self, pid):
        raise ValueError("refusing a pickle with persistent ids")


def safe_load_pickle(data: bytes):
    """Unpickle ``data`` with the whitelist above (latin1 for Python 2 pickles)."""
    try:
        return _RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except ValueError:
        raise
    except Exception as e:  # truncated / corrupt streams raise many types
        raise ValueError(f"not a readable pickle: {type(e).__name__}: {e}") from None


def _as_array(obj, key: str) -> np.ndarray:
    """Dense numpy array from an ndarray, a chumpy stand-in or a sparse matrix."""
    if isinstance(obj, _ChumpyStandIn):
        state = getattr(obj, "_state", {})
        if "x" not in state:
            raise ValueError(f"'{key}' is a chumpy expression without a stored value 'x'; cannot evaluate it")
        return _as_array(state["x"], key)
    if isinstance(obj, _SparseStandIn):
        st = getattr(obj, "_state", {})
        try:
            shape = tuple(st["_shape"] if "_shape" in st else st["shape"])
            cls = scipy.sparse.csc_matrix if obj.format == "csc" else scipy.sparse.csr_matrix
            mat = cls((_as_array(st["data"], key), _as_array(st["indices"], key), _as_array(st["indptr"], key)), shape)
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"'{key}': malformed sparse matrix in pickle ({e})") from None
        return mat.toarray()
    if scipy.sparse.issparse(obj):
        return obj.toarray()
    if isinstance(obj, np.ndarray | list | tuple | int | float):
        return np.asarray(obj)
    raise ValueError(f"'{key}' has unexpected type {type(obj).__name__}")


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------
_REQUIRED = ("v_template", "shapedirs", "J_regressor", "kintree_table", "weights", "posedirs", "f")


def _read_raw(path: Path) -> dict:
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (ValueError, OSError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: cannot read npz ({e})") from None
    if path.suffix == ".pkl":
        data = safe_load_pickle(path.read_bytes())
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a dict of arrays, got {type(data).__name__}")
        return data
    raise ValueError(f"{path}: unknown SMPL model format '{path.suffix}' (use .npz or .pkl)")


def _validate(raw: dict, path: Path) -> SMPLModel:
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise ValueError(f"{path}: missing keys {missing} (need {list(_REQUIRED)})")
    a = {k: _as_array(raw[k], k) for k in _REQUIRED}
    vt = a["v_template"].astype(np.float64)
    if vt.ndim != 2 or vt.shape[1] != 3:
        raise ValueError(f"{path}: v_template must be [V, 3], got {vt.shape}")
    V, J = vt.shape[0], sk.NUM_JOINTS

    def check(name, arr, shape):
        if arr.shape != shape:
            raise ValueError(f"{path}: {name} must have shape {shape}, got {arr.shape}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: {name} has non-finite values")

    check("v_template", vt, (V, 3))
    sd = a["shapedirs"].astype(np.float64)
    if sd.ndim != 3:
        raise ValueError(f"{path}: shapedirs must be [V, 3, B], got {sd.shape}")
    check("shapedirs", sd, (V, 3, sd.shape[2]))
    pd = a["posedirs"].astype(np.float64)
    if pd.ndim == 2:  # some exports flatten to [V * 3, P]
        pd = pd.reshape(V, 3, -1) if pd.shape[0] == V * 3 else pd
    check("posedirs", pd, (V, 3, pd.shape[-1]))
    jr = a["J_regressor"].astype(np.float64)
    if jr.ndim == 2 and jr.shape[0] != J and jr.shape[1] == V:
        raise ValueError(f"{path}: J_regressor has {jr.shape[0]} joints; only SMPL's 24 (not SMPL-H/X) are supported")
    check("J_regressor", jr, (J, V))
    kt = a["kintree_table"]
    check("kintree_table", kt, (2, J))
    parents = kt[0].astype(np.int64)
    parents[0] = -1  # stored as 2**32 - 1 in the official files
    if not np.array_equal(parents, sk.PARENTS):
        raise ValueError(f"{path}: kintree_table parents {parents.tolist()} differ from SMPL's / ours")
    check("weights", a["weights"], (V, J))
    f = a["f"]
    if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu" or (f.size and (f.min() < 0 or f.max() >= V)):
        raise ValueError(f"{path}: f must be integer faces [F, 3] indexing {V} vertices")
    return SMPLModel(
        v_template=vt,
        shapedirs=sd,
        posedirs=pd,
        J_regressor=jr,
        parents=parents.astype(np.int32),
        weights=a["weights"].astype(np.float64),
        faces=f.astype(np.int32),
    )


def load_smpl_model(path: str | Path) -> SMPLModel:
    """Read a SMPL ``.npz`` or official ``.pkl`` (no pickled code is run)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such SMPL model file")
    return _validate(_read_raw(path), path)


# ---------------------------------------------------------------------------
# Shape -> joints, vertices, offsets
# ---------------------------------------------------------------------------
def _betas(model: SMPLModel, betas) -> jax.Array:
    betas = jnp.asarray(betas, jnp.float32)
    if betas.ndim != 1 or betas.shape[0] > model.num_betas:
        raise ValueError(f"betas must be a vector of at most {model.num_betas} entries, got shape {betas.shape}")
    return betas


def smpl_rest_vertices(model: SMPLModel, betas) -> jax.Array:
    """Shaped rest vertices [V, 3] in SMPL's frame: v_template + shapedirs . betas."""
    b = _betas(model, betas)
    sd = jnp.asarray(model.shapedirs[..., : b.shape[0]], jnp.float32)
    return jnp.asarray(model.v_template, jnp.float32) + jnp.einsum("vcb,b->vc", sd, b)


def smpl_joints(model: SMPLModel, betas) -> jax.Array:
    """Rest joints [24, 3] in SMPL's frame: J_regressor @ (v_template + shapedirs . betas).

    ``betas`` may be shorter than the model's shape space (missing ones are 0).
    Differentiable in betas.
    """
    return jnp.asarray(model.J_regressor, jnp.float32) @ smpl_rest_vertices(model, betas)


def smpl_to_body_frame(points: jax.Array) -> jax.Array:
    """SMPL (x left, y up, z fwd) -> ours (x fwd, y left, z up), [..., 3]."""
    return points[..., jnp.array([2, 0, 1])]


def skinned_vertices_rest(model: SMPLModel, betas) -> jax.Array:
    """Shaped rest-pose vertices [V, 3] in OUR frame, origin as SMPL's (not on the floor)."""
    return smpl_to_body_frame(smpl_rest_vertices(model, betas))


def skeleton_offsets_from_smpl(model: SMPLModel, betas) -> jax.Array:
    """Rest offsets [24, 3] in our frame and joint order (root offset 0), metres.

    Drop-in for ``skeleton.scaled_offsets(shape)`` in ``forward_kinematics``.
    """
    j = smpl_to_body_frame(smpl_joints(model, betas))
    par = np.maximum(model.parents, 0)
    off = j - j[par]
    return off.at[0].set(0.0)
