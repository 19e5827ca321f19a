"""Atomic file writers: a result file is either the old one or the new one.

Each writer renders its content in full first (so an object that cannot be
serialised fails before any file is touched), writes it to a temporary file
in the destination's folder, flushes it to disk and renames it over the
destination with :func:`os.replace` (atomic on POSIX and Windows when both are
on one file system). On any error the temporary file is removed and the
destination is left as it was. A new file gets mode ``0o644`` (set
explicitly, since temporary files are created private); an existing file
keeps its mode.
"""

from __future__ import annotations

import io
import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "fsync_directory",
    "json_text",
    "npz_bytes",
    "write_bytes_atomic",
    "write_bytes_durably",
    "write_json_atomic",
    "write_npz_atomic",
    "write_text_atomic",
]

_NEW_FILE_MODE = 0o644


def fsync_directory(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (new names, renames) to disk; a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_durably(path: str | os.PathLike, data: bytes) -> Path:
    """Write a new file and flush it to disk (no rename: for files in a staging folder).

    Args:
        path: A file that does not exist yet.
        data: The whole content.

    Raises:
        FileExistsError: the file exists.
        OSError: the folder is not writable.
    """
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _NEW_FILE_MODE)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    return path


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write bytes to ``path`` atomically.

    Args:
        path: Destination file; its folder must exist.
        data: The whole content.

    Returns:
        The destination path.

    Raises:
        OSError: the folder does not exist or is not writable (the
            destination is unchanged).
    """
    path = Path(path)
    mode = stat.S_IMODE(path.stat().st_mode) if path.exists() else _NEW_FILE_MODE
    fd, temp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temp_name, mode)
        os.replace(temp_name, path)
    except BaseException:
        try:
            os.unlink(temp_name)
        except FileNotFoundError:
            pass
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write a string to ``path`` atomically (see :func:`write_bytes_atomic`)."""
    if not isinstance(text, str):
        raise TypeError(f"write_text_atomic needs a str, got {type(text).__name__}")
    return write_bytes_atomic(path, text.encode(encoding))


def _json_default(obj: Any) -> Any:
    """JSON form of numpy arrays and scalars (others raise TypeError)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def json_text(obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """``obj`` as JSON text (numpy arrays and scalars as lists and numbers), ending in a newline.

    Raises:
        TypeError: an object that JSON cannot hold.
    """
    return json.dumps(obj, indent=indent, sort_keys=sort_keys, default=_json_default) + "\n"


def write_json_atomic(path: str | os.PathLike, obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically.

    numpy arrays and scalars are written as lists and numbers; any other
    object that JSON cannot hold raises TypeError before the file is touched.

    Args:
        path: Destination file.
        obj: JSON-serialisable object.
        indent: Indentation (None: one line).
        sort_keys: Sort dictionary keys.

    Returns:
        The destination path.
    """
    return write_text_atomic(path, json_text(obj, indent=indent, sort_keys=sort_keys))


def npz_bytes(**arrays: Any) -> bytes:
    """The bytes of an ``.npz`` file of named arrays (``np.savez``).

    Raises:
        TypeError: an array of dtype object (the file would need pickle to load).
    """
    converted = {name: np.asarray(value) for name, value in arrays.items()}
    for name, value in converted.items():
        if value.dtype == object:
            raise TypeError(f"array '{name}' has dtype object; npz files here hold numeric/string arrays only")
    buffer = io.BytesIO()
    np.savez(buffer, **converted)
    return buffer.getvalue()


def write_npz_atomic(path: str | os.PathLike, /, **arrays: Any) -> Path:
    """Write named arrays to an ``.npz`` file atomically (``np.savez``).

    Args:
        path: Destination file (written exactly there: no ``.npz`` suffix is
            added).
        **arrays: name -> array-like; object arrays are refused, so that the
            file loads with ``np.load(path)`` (``allow_pickle=False``).

    Returns:
        The destination path.

    Raises:
        TypeError: an array of dtype object.
    """
    return write_bytes_atomic(path, npz_bytes(**arrays))
