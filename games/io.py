"""File reads and atomic writes shared by every layer.

Writes never leave half a file: write to a temporary file in the target's directory, fsync it,
`os.replace` it over the target, then fsync the directory so the rename itself survives a crash.
Reads turn every failure (missing file, a directory, not UTF-8, empty, not JSON) into one line of
the caller's error type, starting with the file's path.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping


def read_text(path: str | os.PathLike[str], error: Callable[[str], Exception], what: str = "") -> str:
    """The UTF-8 text of a non-empty file; any problem raises `error("[what ]path: problem")`."""
    file = Path(path)
    where = f"{what} {path}" if what else f"{path}"
    if not file.exists():
        raise error(f"{where}: no such file")
    if not file.is_file():
        raise error(f"{where}: not a regular file")
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise error(f"{where}: not a UTF-8 text file") from None
    except OSError as e:
        raise error(f"{where}: cannot read the file ({e.strerror})") from None
    if not text.strip():
        raise error(f"{where}: the file is empty")
    return text


def read_json(path: str | os.PathLike[str], error: Callable[[str], Exception], what: str = "") -> Any:
    """The parsed JSON of a file; any problem (see `read_text`, or invalid JSON) raises `error`."""
    text = read_text(path, error, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        where = f"{what} {path}" if what else f"{path}"
        raise error(f"{where}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None


def _fsync_directory(directory: Path) -> None:
    # Not every filesystem lets a directory be opened or synced; the data file is synced anyway.
    try:
        handle = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(handle)
    except OSError:
        pass
    finally:
        os.close(handle)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace `path` with `data` atomically (temporary file, fsync, os.replace, directory fsync)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise
    _fsync_directory(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_safe(value: Any) -> Any:
    """`value` made JSON-safe: mapping keys to str, tuples to lists, numpy arrays and scalars to Python, non-finite floats to None."""
    import math

    import numpy as np

    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
