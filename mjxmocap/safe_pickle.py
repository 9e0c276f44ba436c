"""Read npz files whose members are pickled object arrays, without trusting them.

Some public preprocessed datasets (VideoPose3D's Human3.6M files among them)
store python dicts inside ``.npz`` files as 0-d object arrays. numpy writes
such an array into its ``.npy`` member as a pickle, and
``np.load(..., allow_pickle=True)`` hands that pickle to ``pickle.load``,
which will call any importable function the file names: opening an untrusted
file can run arbitrary code. This module never calls ``pickle.load``.

How it stays safe:

- The npz is opened as a zip archive and each requested ``KEY.npy`` member
  is read here. Members without objects go through
  ``np.lib.format.read_array(..., allow_pickle=False)`` (plain bytes).
- For an object member, the ``.npy`` header is parsed by numpy's header
  reader (a literal parser, no code), and only a plain object dtype ``|O``
  is accepted (structured dtypes with object fields are refused). The rest
  of the member is then read by :class:`RestrictedUnpickler`.
- :class:`RestrictedUnpickler` overrides ``find_class``, the only way a
  pickle can reach a callable or a class (GLOBAL, STACK_GLOBAL, INST, OBJ and
  the copyreg extension codes all go through it), with a strict allow-list:
  numpy's ``_reconstruct`` (under both ``numpy.core`` and numpy 2's
  ``numpy._core`` paths), ``numpy.ndarray``, ``numpy.dtype``, numpy's
  ``scalar`` and ``collections.OrderedDict``. Anything else (``os.system``,
  ``builtins.eval``, ``subprocess.Popen``, ...) raises
  :class:`UnsafePickleError` before it is called. Dicts, lists, tuples,
  strings, bytes, numbers, booleans and None are built by pickle opcodes and
  need no global at all.
- Every allowed callable only builds data from its arguments: ``_reconstruct``
  makes an empty array that BUILD then fills through
  ``ndarray.__setstate__``, which copies raw bytes for plain dtypes and
  takes already-built python objects for object dtypes (numpy refuses raw
  bytes for object dtypes); ``numpy.dtype`` parses a type description;
  ``scalar`` makes a numpy scalar from a dtype and its bytes (numpy refuses it
  for dtypes holding objects). Persistent ids are refused (pickle's default).

Not supported, deliberately: pickles written by Python 2 (they need
``encoding='latin1'`` and ``_codecs`` globals) and protocol-5 out-of-band
buffers (numpy never writes those into ``.npy`` files). The loaded objects
are data only; callers still validate their structure and shapes.
"""

from __future__ import annotations

import collections
import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

# The functions numpy's pickles name, taken from numpy itself so that the
# same objects are used whatever numpy's private module layout is.
_RECONSTRUCT = np.zeros(1).__reduce__()[0]
_SCALAR = np.float64(0.0).__reduce__()[0]

# numpy's array, dtype and scalar reconstruction: the allow-list every restricted unpickler of the
# package starts from (body.smpl adds its inert stand-ins for a SMPL model file's objects).
NUMPY_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy.core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy._core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy.core.multiarray", "scalar"): _SCALAR,
    ("numpy._core.multiarray", "scalar"): _SCALAR,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
_ALLOWED: dict[tuple[str, str], Any] = {
    **NUMPY_GLOBALS,
    ("collections", "OrderedDict"): collections.OrderedDict,
}
ALLOWED_GLOBALS: tuple[str, ...] = tuple(sorted(f"{m}.{n}" for m, n in _ALLOWED))


class UnsafePickleError(pickle.UnpicklingError, ValueError):
    """A pickle asked for a global outside the allow-list (it was not called)."""


class RestrictedUnpickler(pickle.Unpickler):
    """``pickle.Unpickler`` that resolves only the globals in ``ALLOWED_GLOBALS``."""

    def find_class(self, module: str, name: str) -> Any:
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                f"refusing to load the pickled global {module}.{name}: only numpy array data is allowed "
                f"({', '.join(ALLOWED_GLOBALS)})"
            ) from None


def restricted_loads(data: bytes) -> Any:
    """Unpickle bytes with :class:`RestrictedUnpickler`; ValueError if malformed or refused."""
    return _restricted_load(io.BytesIO(data), "pickle")


def _restricted_load(fh, where: str) -> Any:
    try:
        return RestrictedUnpickler(fh, fix_imports=False).load()
    except UnsafePickleError as e:
        raise UnsafePickleError(f"{where}: {e}") from None
    except (pickle.UnpicklingError, EOFError, TypeError, ValueError, AttributeError, IndexError, KeyError) as e:
        raise ValueError(f"{where}: malformed pickle ({type(e).__name__}: {e})") from None


_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


def _read_member(zf: zipfile.ZipFile, name: str, where: str) -> np.ndarray:
    with zf.open(name) as fh:
        version = np.lib.format.read_magic(fh)
        # numpy writes object arrays with a version 1.0 (or, for huge
        # headers, 2.0) header; version 3.0 members go to read_array below,
        # which refuses objects.
        if version in _HEADER_READERS:
            shape, _, dtype = _HEADER_READERS[version](fh)
            if dtype.hasobject:
                if dtype != np.dtype(object):
                    raise ValueError(f"{where}: refusing dtype {dtype} (only plain object arrays are unpickled)")
                arr = _restricted_load(fh, where)
                if not isinstance(arr, np.ndarray) or arr.dtype != np.dtype(object) or arr.shape != tuple(shape):
                    raise ValueError(f"{where}: the pickle does not hold the object array its header describes")
                return arr
    with zf.open(name) as fh:
        return np.lib.format.read_array(fh, allow_pickle=False)


def npz_keys(path: str | Path) -> list[str]:
    """Array names in an npz file (its ``*.npy`` members without the suffix)."""
    path = Path(path)
    with _open_zip(path) as zf:
        return [n[: -len(".npy")] for n in zf.namelist() if n.endswith(".npy")]


def _open_zip(path: Path) -> zipfile.ZipFile:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        return zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise ValueError(f"{path}: not an .npz file (not a zip archive)") from None


def load_npz(path: str | Path, keys: list[str] | tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Arrays of an npz file by name, object arrays unpickled with the allow-list.

    Args:
      path: the ``.npz`` file. keys: the arrays to read (default all).
    Raises:
      FileNotFoundError for a missing file; :class:`UnsafePickleError` (a
      ValueError) when a member's pickle names a global outside the
      allow-list; ValueError for a missing key or a malformed file.
    """
    path = Path(path)
    out: dict[str, np.ndarray] = {}
    with _open_zip(path) as zf:
        names = {n[: -len(".npy")]: n for n in zf.namelist() if n.endswith(".npy")}
        wanted = list(names) if keys is None else list(keys)
        for key in wanted:
            if key not in names:
                raise ValueError(f"{path}: no array {key!r} (has {sorted(names)})")
            where = f"{path}[{key}]"
            try:
                out[key] = _read_member(zf, names[key], where)
            except UnsafePickleError:
                raise
            except ValueError as e:
                raise ValueError(e if str(e).startswith(where) else f"{where}: {e}") from None
            except (zipfile.BadZipFile, OSError, EOFError) as e:
                raise ValueError(f"{where}: unreadable member ({e})") from None
    return out
