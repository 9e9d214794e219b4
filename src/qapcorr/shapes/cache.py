"""On-disk cache of stages 1--3 of one shape (what :func:`~qapcorr.shapes.prepare.prepare_shape`
computes).

Preparing a 28k-vertex TOSCA shape costs tens of seconds (1000 heat solves and an eigensolve);
re-running a match, a sweep or a notebook on the same meshes repeats exactly that work. The cache
keeps the arrays of a :class:`~qapcorr.shapes.prepare.ShapeData` keyed on everything that
determines them, in the user's cache folder (:func:`cache_dir`).

Why a small explicit store and not :class:`joblib.Memory`: Memory keys on the pickled arguments
(a :class:`~qapcorr.shapes.mesh.Mesh` includes its name, which must not count) and on the
function's source, stores pickles whose load failures it handles in version-dependent ways, and
gives no hook to check that the arrays it returns have the shapes the parameters imply. Here an
entry is one ``.npz`` file per key, written to a temporary file and moved into place with
:func:`os.replace` (a reader never sees half an entry), read with ``allow_pickle=False`` (no code
runs on load; a zip member's CRC catches flipped bytes) and checked field by field against what
the caller expects. Anything that does not pass -- truncated, garbage, another format or package
version, another key, arrays of the wrong shape or kind -- is deleted with a warning on the
``"qapcorr"`` logger and recomputed: an entry is never trusted, and a bad one never reaches the
user as an exception. Failing to write (read-only or full disk) is a warning too.

The module knows arrays, not shapes: :mod:`qapcorr.shapes.prepare` turns a ``ShapeData`` into
the arrays stored here and back (the heat solver is a factorisation that cannot be stored; it is
rebuilt on load).
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from .mesh import Mesh

__all__ = ["cache_dir", "clear_cache", "cache_info", "CACHE_FORMAT", "CACHE_ENV"]

#: Layout of an entry; bump it whenever :mod:`qapcorr.shapes.prepare` stores different arrays or
#: computes them differently, so that old entries miss instead of being read as new ones. 2: the
#: eigensolve runs on one BLAS thread (its last bits differ from the two-thread one's on large
#: meshes, 1e-14 on the 28k-vertex cat).
CACHE_FORMAT = 2

#: Environment variable that moves the cache folder.
CACHE_ENV = "QAPCORR_CACHE_DIR"

logger = logging.getLogger("qapcorr")

_SUFFIX = ".npz"
_TMP_PREFIX = "qapcorr-"
_TMP_SUFFIX = ".tmp"
# Only files named like this are entries: clear_cache must not delete anything else in a folder
# the user pointed QAPCORR_CACHE_DIR at.
_ENTRY = re.compile(r"[0-9a-f]{64}\.npz")

#: Libraries whose numbers end up in an entry: upgrading one of them may change the last bits of
#: a recomputed result, so an entry made with another version is not the computed result anymore.
_LIBRARIES = ("numpy", "scipy", "potpourri3d", "robust-laplacian")

#: ``(kind, shape)`` a caller expects of each stored array; ``kind`` is a numpy dtype kind.
Expected = Mapping[str, tuple[str, tuple[int, ...]]]


def cache_dir() -> Path:
    """The cache folder: ``$QAPCORR_CACHE_DIR`` if set, else the user's cache folder.

    The user's cache folder is the platform's (``platformdirs.user_cache_dir("qapcorr")``):
    ``$XDG_CACHE_HOME/qapcorr`` (default ``~/.cache/qapcorr``) on Linux,
    ``~/Library/Caches/qapcorr`` on macOS, ``%LOCALAPPDATA%\\qapcorr\\Cache`` on Windows. The
    folder is not created here (only when an entry is written).

    Returns
    -------
    Path
    """
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override).expanduser()
    import platformdirs

    # appauthor=False: no vendor folder on Windows (qapcorr\Cache, not qapcorr\qapcorr\Cache)
    return Path(platformdirs.user_cache_dir("qapcorr", appauthor=False))


def resolve_cache(cache: bool | str | os.PathLike | None) -> Path | None:
    """The folder a ``cache=`` argument designates, or None for no caching.

    Parameters
    ----------
    cache : bool, str, path-like or None
        True: :func:`cache_dir`; False or None: no cache; a path: that folder.

    Raises
    ------
    TypeError
        For anything else (a number, say).
    ValueError
        For an empty path.
    """
    if cache is None or cache is False:
        return None
    if cache is True:
        return cache_dir()
    if isinstance(cache, str | os.PathLike) and not isinstance(cache, bool):
        if not os.fspath(cache):
            raise ValueError("cache: an empty path (use cache=False to skip the cache)")
        return Path(os.fspath(cache)).expanduser()
    raise TypeError(f"cache must be True, False, None or a folder, got {type(cache).__name__}")


def _folder(path: str | os.PathLike | None) -> Path:
    return cache_dir() if path is None else Path(os.fspath(path)).expanduser()


def _entries(folder: Path) -> list[Path]:
    if not folder.exists():
        return []
    if not folder.is_dir():
        raise NotADirectoryError(f"cache folder {folder} is not a folder")
    return sorted(p for p in folder.iterdir() if _ENTRY.fullmatch(p.name) and p.is_file())


def clear_cache(path: str | os.PathLike | None = None) -> int:
    """Delete every entry of a cache folder.

    Parameters
    ----------
    path : str or path-like, optional
        The folder; default :func:`cache_dir`. Files that are not cache entries are left alone.

    Returns
    -------
    int
        Entries removed (0 when the folder does not exist).

    Raises
    ------
    NotADirectoryError
        When ``path`` is a file.
    """
    folder = _folder(path)
    removed = 0
    for p in _entries(folder):
        try:
            p.unlink()
            removed += 1
        except FileNotFoundError:  # another process removed it first
            pass
    # temporary files of writes that were killed half-way
    for p in folder.glob(f"{_TMP_PREFIX}*{_TMP_SUFFIX}"):
        try:
            p.unlink()
        except OSError:
            pass
    return removed


def cache_info(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """What a cache folder holds.

    Parameters
    ----------
    path : str or path-like, optional
        The folder; default :func:`cache_dir`.

    Returns
    -------
    dict
        ``folder`` (str), ``entries`` (int) and ``bytes`` (int, their total size).

    Raises
    ------
    NotADirectoryError
        When ``path`` is a file.
    """
    folder = _folder(path)
    sizes = []
    for p in _entries(folder):
        try:
            sizes.append(p.stat().st_size)
        except FileNotFoundError:
            pass
    return {"folder": str(folder), "entries": len(sizes), "bytes": int(sum(sizes))}


@functools.cache
def _library_versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for name in _LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def _normalise(value: Any) -> Any:
    """A JSON value for a parameter: equal parameters give equal keys, odd ones a key of their
    own (so a value the computation would reject can never hit an entry made for a valid one)."""
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return int(value)
    return f"{type(value).__name__}:{value!r}"


def entry_key(mesh: Mesh, params: Mapping[str, Any]) -> str:
    """The key of the entry for ``mesh`` prepared with ``params``.

    Parameters
    ----------
    mesh : Mesh
        Its vertices, faces and file-id map (dtype, shape and bytes of each) and ``n_original``
        count; its name does not (the same surface under another name is the same entry).
    params : mapping
        Every parameter that changes the result.

    Returns
    -------
    str
        64 hex digits (SHA-256 of the above, :data:`CACHE_FORMAT`, the package version and the
        versions of numpy, scipy, potpourri3d and robust-laplacian).
    """
    h = hashlib.sha256()
    head = {"format": CACHE_FORMAT, "qapcorr": __version__, "libraries": _library_versions(),
            "params": {k: _normalise(v) for k, v in sorted(params.items())},
            "n_original": int(mesh.n_original)}
    h.update(json.dumps(head, sort_keys=True).encode())
    for name in ("vertices", "faces", "vertex_map"):
        a = np.ascontiguousarray(getattr(mesh, name))
        h.update(f"|{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.data)
    return h.hexdigest()


def _path(folder: Path, key: str) -> Path:
    return folder / f"{key}{_SUFFIX}"


def _reject(path: Path, why: str) -> None:
    logger.warning("qapcorr cache: discarding entry %s (%s); recomputing", path, why)
    try:
        path.unlink()
    except OSError:
        pass  # gone already, or not ours to delete: it is recomputed either way


def _meta(key: str) -> dict[str, Any]:
    return {"format": CACHE_FORMAT, "qapcorr": __version__, "key": key}


def load_entry(folder: Path, key: str, expected: Expected) -> dict[str, np.ndarray] | None:
    """The arrays of entry ``key``, or None if there is none or it does not pass the checks.

    Parameters
    ----------
    folder : Path
    key : str
        From :func:`entry_key`.
    expected : mapping
        ``name -> (dtype kind, shape)`` of every array the caller needs.

    Returns
    -------
    dict or None
        None when the entry is absent; also when it is unreadable, of another format or
        version, made for another key or missing an array or holding one of the wrong kind or
        shape -- then it is deleted and a warning is logged.
    """
    path = _path(folder, key)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise ValueError("not an npz archive")
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:
        # A truncated zip (BadZipFile), bytes that are not one (ValueError), a pickled member
        # (refused, never unpickled: ValueError), a CRC mismatch, an unreadable file (OSError):
        # whatever the cause, the entry cannot be used -- and a bad file must never become the
        # user's exception, so every Exception counts.
        _reject(path, f"unreadable: {type(exc).__name__}: {exc}")
        return None
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (KeyError, ValueError, TypeError) as exc:
        _reject(path, f"no valid header ({type(exc).__name__})")
        return None
    if meta != _meta(key):
        _reject(path, f"made for another key, format or version: {meta}")
        return None
    for name, (kind, shape) in expected.items():
        a = arrays.get(name)
        if a is None:
            _reject(path, f"no array {name!r}")
            return None
        if a.dtype.kind != kind or a.shape != tuple(shape):
            _reject(path, f"{name} is {a.dtype} {a.shape}, expected kind {kind!r} {tuple(shape)}")
            return None
    return {name: arrays[name] for name in expected}


def store_entry(folder: Path, key: str, arrays: Mapping[str, np.ndarray]) -> bool:
    """Write entry ``key`` atomically (temporary file, then :func:`os.replace`).

    Parameters
    ----------
    folder : Path
        Created if missing.
    key : str
    arrays : mapping
        ``name -> array`` (numeric or string arrays: they are read back without pickle).

    Returns
    -------
    bool
        Whether the entry was written; a failure is logged as a warning, not raised (the result
        is still correct, only not cached).
    """
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=_TMP_SUFFIX, dir=folder)
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(_meta(key))), **arrays)
        os.replace(tmp, _path(folder, key))
        tmp = None
        return True
    except OSError as exc:
        logger.warning("qapcorr cache: cannot write an entry in %s (%s); continuing without it",
                       folder, exc)
        return False
    finally:
        if tmp is not None:  # never leave half an entry behind, whatever stopped the write
            try:
                os.unlink(tmp)
            except OSError:
                pass
